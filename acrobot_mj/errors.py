"""Exceptions of acrobot-mj.

Every error the package raises on purpose derives from :class:`AcrobotError`, and also from the builtin a
caller would naturally catch (``ValueError`` for bad input, ``RuntimeError`` for a failed run), in the way
python-control's ``ControlDimension(ValueError)`` does. The CLI turns any :class:`AcrobotError` into one line
on stderr and exit status 2.
"""

from __future__ import annotations


class AcrobotError(Exception):
    """Base class of all errors raised on purpose by acrobot-mj."""


class ParameterError(AcrobotError, ValueError):
    """A physical, trajectory, controller or simulation parameter is out of its allowed range."""


class ControllerError(ParameterError, RuntimeError):
    """A user's controller failed: it raised (the exception is the ``__cause__``) or returned what is not a
    controller's output; a bad input and a failed run, hence both a ValueError and a RuntimeError. The message
    names the controller, the time or the call, and what it raised or returned; ``context`` holds the traceback
    frames of the user's own code (no frames of acrobot-mj), "" if none."""

    def __init__(self, message: str, context: str = ""):
        super().__init__(message)
        self.context = context

    def __reduce__(self):  # picklable with its context (Dask sends it from the workers)
        return type(self), (self.args[0], self.context)


class ModelMismatchError(AcrobotError, RuntimeError):
    """MuJoCo's model disagrees with the analytic model (a consistency check failed)."""


class DivergenceError(AcrobotError, RuntimeError):
    """A simulation diverged: non-finite state, a MuJoCo warning, or MuJoCo's silent reset of the state."""


class RenderError(AcrobotError, RuntimeError):
    """Offscreen rendering is not available or failed."""


def shown(value, limit: int = 80) -> str:
    """``repr(value)`` for an error message, shortened to about ``limit`` characters (its start, its end and the
    length of the whole) when it is longer."""
    text = repr(value)
    if len(text) <= limit:
        return text
    size = f"{len(value)} characters" if isinstance(value, str) else f"{len(text)} characters shown"
    return f"{text[:limit * 2 // 3]}...{text[-(limit // 6):]} ({size})"


def positive_number(name: str, value) -> float:
    """``value`` as a float if it is a finite real number > 0, else a :class:`ParameterError` naming ``name``."""
    import math
    import numbers

    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or value <= 0:
        raise ParameterError(f"{name} must be a finite number > 0, got {value!r}")
    return value


def control_steps_of(control_period, timestep: float) -> int | None:
    """A control period [s] as a whole number of physics steps of ``timestep`` [s] (None stays None).

    Raises:
      ParameterError: a period that is not positive or not a whole number of timesteps.
    """
    if control_period is None:
        return None
    period = positive_number("control_period", control_period)
    k = int(round(period / timestep))
    if k < 1 or abs(k * timestep - period) > 1e-9 * period:
        raise ParameterError(f"control_period ({period} s) must be a whole number of timesteps ({timestep} s), or"
                             " None for a controller called at every integrator stage")
    return k


def positive_vector(name: str, value, n: int, what: str) -> tuple:
    """``value`` as a tuple of ``n`` finite floats > 0 (``what`` names the entries), else a ParameterError."""
    import numpy as np

    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        a = np.array([])
    if a.shape != (n,) or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ParameterError(f"{name} must be {n} finite numbers > 0 ({what}), got {value!r}")
    return tuple(float(x) for x in a)
