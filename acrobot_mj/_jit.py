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
    from numba.core import types as _types
    from numba.core.targetconfig import ConfigStack as _ConfigStack
    from numba.core.typing.templates import infer as _infer
    from numba.core.typing.templates import infer_global as _infer_global
    from numba.core.typing.templates import make_overload_template as _make_overload_template
except ImportError:  # pragma: no cover
    _types = None

#: the compiler flags a called function takes from its caller (numba's CPU target: ``inherit_if_not_set``)
_INHERITED_FLAGS = ("nrt", "fastmath", "error_model", "forceinline")


def _register(fn, inline: bool):
    """Register ``fn`` with numba as an overload of itself (what ``register_jitable`` does), compiled once per
    argument types and inherited flags, and an inlined one typed for the inlining only.

    numba's own template compiles a function anew for every distinct set of its callers' compiler flags, though
    only :data:`_INHERITED_FLAGS` reach its code (a kernel called from an ``@njit`` and from another ``@jitable``
    was compiled twice, to the same code); and it compiles an inlined function to machine code of its own (to
    catch ``numba.literally`` before typing it for the inlining), code no caller uses: those standalone compiles,
    each of the function's whole inlined subtree, were most of the compile time of the kernels that call them.
    The callers' machine code is the same either way (the inlined IR is typed afresh for each caller). A kernel
    here must not use ``numba.literally``."""
    base = _make_overload_template(fn, lambda *args, **kwargs: fn, {"no_cpython_wrapper": True, "nopython": True},
                                   False, "always" if inline else "never")

    class Template(base):
        def _get_impl(self, args, kws):
            flags = _ConfigStack.top_or_none()
            key = (self.context, tuple(args), tuple(kws.items()),
                   None if flags is None else tuple(repr(getattr(flags, name)) for name in _INHERITED_FLAGS))
            if key in self._impl_cache:
                return self._impl_cache[key]
            return self._build_impl(key, args, kws)

        def _get_jit_decorator(self):
            jitter = super()._get_jit_decorator()
            if not inline:
                return jitter

            def typed_only(**options):
                def make(pyfunc):
                    disp = jitter(**options)(pyfunc)
                    disp._can_compile = False  # its get_call_template then only folds the argument types
                    return disp

                return make

            return typed_only

    _infer(Template)
    _infer_global(fn, _types.Function(Template))
    return fn


def jitable(fn=None, *, inline: bool = False):
    """Mark ``fn`` numba-callable (``@jitable``), or with ``@jitable(inline=True)`` also inlined into its callers
    at numba's IR level. A call that is not inlined passes every array as a reference-counted struct, which made
    the small per-state kernels of :mod:`acrobot_mj.arm.dynamics` several times slower than their arithmetic
    (two-link mass matrix: 120 ns called, 13 ns inlined). Inline only straight-line kernels: numba 0.6x
    miscompiles some inlined control flow (a latch inside an inlined controller kernel was lost in a ``cfunc``).
    """
    def mark(f):
        if _types is None:  # pragma: no cover
            return f
        return _register(f, inline)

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
