"""``jitable``: mark a plain-Python physics function as callable from numba-compiled code.

Functions decorated with :func:`jitable` stay ordinary Python functions when called from Python (no
overhead, floats, arrays and complex numbers all work), and numba's ``@njit`` code -- the batched search
evaluator and the compiled control callback -- can call them too. So every formula exists once, in
:mod:`acrobot_mj.arm.paper_model`, :mod:`acrobot_mj.controllers.trajectory` and :mod:`acrobot_mj.controllers.paper`, for the per-step
controller, the batched search and the compiled kernels alike. :func:`entry_point` calls a compiled kernel from
Python without numba's per-call type dispatch (the per-step kernels of robust2).
"""

from __future__ import annotations

try:  # numba is a dependency; the fallback keeps the pure-Python package importable without it
    from numba.extending import register_jitable as _register_jitable
except ImportError:  # pragma: no cover
    _register_jitable = None


def jitable(fn=None, *, inline: bool = False):
    """Mark ``fn`` numba-callable (``@jitable``), or with ``@jitable(inline=True)`` also inlined into its callers
    at numba's IR level. A call that is not inlined passes every array as a reference-counted struct, which made
    the small per-state kernels of :mod:`acrobot_mj.arm.dynamics` several times slower than their arithmetic
    (two-link mass matrix: 120 ns called, 13 ns inlined). Inline only straight-line kernels: numba 0.6x
    miscompiles some inlined control flow (a latch inside an inlined controller kernel was lost in a ``cfunc``).
    """
    def mark(f):
        if _register_jitable is None:  # pragma: no cover
            return f
        return _register_jitable(inline="always")(f) if inline else _register_jitable(f)

    return mark if fn is None else mark(fn)


def entry_point(dispatcher, *example):
    """The machine code of the numba function ``dispatcher`` for the argument types of ``example`` (compiled or
    loaded from the cache now), callable from Python without numba's per-call type dispatch: the same numbers,
    at a fraction of the call's cost (a namedtuple argument makes the dispatch ~3 us). Call it only with
    arguments of the example's types (floats, bools, C-contiguous float arrays, the same namedtuples); a plain
    Python function (numba missing) is returned as is."""
    if not hasattr(dispatcher, "overloads"):  # pragma: no cover
        return dispatcher
    dispatcher(*example)
    return dispatcher.overloads[tuple(dispatcher.typeof_pyval(a) for a in example)].entry_point


__all__ = ["jitable", "entry_point"]
