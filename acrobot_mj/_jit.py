"""``jitable``: mark a plain-Python physics function as callable from numba-compiled code.

Functions decorated with :func:`jitable` stay ordinary Python functions when called from Python (no
overhead, floats, arrays and complex numbers all work), and numba's ``@njit`` code -- the batched search
evaluator and the compiled control callback -- can call them too. So every formula exists once, in
:mod:`acrobot_mj.arm.paper_model`, :mod:`acrobot_mj.controllers.trajectory` and :mod:`acrobot_mj.controllers.paper`, for the per-step
controller, the batched search and the compiled kernels alike.
"""

from __future__ import annotations

try:  # numba is a dependency; the fallback keeps the pure-Python package importable without it
    from numba.extending import register_jitable as jitable
except ImportError:  # pragma: no cover
    def jitable(fn):
        return fn

__all__ = ["jitable"]
