"""What a controller is: the interface every runner, study, viewer and environment of acrobot-mj calls.

A controller is a callable ``controller(t, z) -> (tau, phase)`` with a ``reset()`` method:

* ``t``: simulated time [s] since the start of the run (reset sets it back to 0);
* ``z``: the state, a sequence of 2n floats (a tuple in the two-link runner, an array elsewhere: use
  ``np.asarray(z)`` for array arithmetic) ``(q_1 .. q_n, qdot_1 .. qdot_n)`` [rad, rad/s] in the paper's
  convention: ``q = 0`` is the upright position, angles grow counterclockwise seen from the camera, ``q_1`` is the
  first link's angle from the vertical and ``q_j`` (j > 1) link j's angle relative to link j-1; for the Acrobot
  ``z = (q1, q2, q1dot, q2dot)`` and the arm hangs at ``(pi, 0, 0, 0)``, (22). Angles are not wrapped.
* ``tau``: the torques of the arm's motors [N m], one per active joint in joint order (a float for the Acrobot's
  elbow, or an array of shape (nu,));
* ``phase``: an int, an index into the controller's ``phases`` (names, e.g. ``("tracking", "balancing")``);
  a controller without ``phases`` is read with :data:`DEFAULT_PHASES`.

``reset()`` forgets everything a run left behind (switch records, estimator state); the runners call it before
every run. The runner calls the controller at every MuJoCo control callback, which with RK4 is every stage of
every step: a controller must be a function of its arguments and of state it updates deliberately.

A plain function ``f(t, z)`` that returns ``tau`` or ``(tau, phase)`` is a controller too once wrapped by
:func:`as_controller` (its phase is 0, "control", unless it returns one).
"""

from __future__ import annotations

from typing import Callable, Protocol, runtime_checkable

import numpy as np

from acrobot_mj.errors import ParameterError

__all__ = ["Controller", "DEFAULT_PHASES", "FunctionController", "as_controller", "phases_of", "acrobot_torque"]

#: the phase names of a controller that has no ``phases`` attribute (the paper's two)
DEFAULT_PHASES = ("tracking", "balancing")


@runtime_checkable
class Controller(Protocol):
    """The controller interface (see the module docstring for units and conventions)."""

    def __call__(self, t: float, z: np.ndarray) -> tuple[float | np.ndarray, int]:
        """The motor torques [N m] and the phase index at time t [s] and state z [rad, rad/s]."""
        ...

    def reset(self) -> None:
        """Forget the previous run (called by the runners before each run)."""
        ...


def phases_of(controller) -> tuple[str, ...]:
    """The phase names of ``controller``: its ``phases``, else :data:`DEFAULT_PHASES`."""
    return tuple(getattr(controller, "phases", DEFAULT_PHASES))


class FunctionController:
    """A plain function ``f(t, z) -> tau`` or ``-> (tau, phase)`` as a :class:`Controller` (reset does nothing).

    A function that returns only ``tau`` runs in the single phase "control"; one that returns ``(tau, phase)``
    names its phases with ``phases`` (default :data:`DEFAULT_PHASES`).
    """

    def __init__(self, fn: Callable, *, phases: tuple[str, ...] | None = None, name: str | None = None):
        if not callable(fn):
            raise ParameterError(f"a controller must be callable as f(t, z), got {type(fn).__name__}")
        self.fn = fn
        self._phases = None if phases is None else tuple(phases)
        self.name = name or getattr(fn, "__qualname__", type(fn).__name__)
        self._pairs: bool | None = None

    @property
    def phases(self) -> tuple[str, ...]:
        if self._phases is not None:
            return self._phases
        return DEFAULT_PHASES if self._pairs else ("control",)

    def reset(self) -> None:
        reset = getattr(self.fn, "reset", None)
        if callable(reset):
            reset()

    def __call__(self, t, z):
        out = self.fn(t, z)
        if isinstance(out, tuple):
            if len(out) != 2:
                raise ParameterError(f"controller {self.name} returned a tuple of {len(out)}; return tau or"
                                     " (tau, phase)")
            self._pairs = True
            return out[0], int(out[1])
        self._pairs = False if self._pairs is None else self._pairs
        return out, 0

    def __repr__(self) -> str:
        return f"FunctionController({self.name})"


def as_controller(obj) -> Controller:
    """``obj`` if it is a :class:`Controller` (callable with ``reset``), else a plain function wrapped in
    :class:`FunctionController`; anything else is refused with :class:`~acrobot_mj.errors.ParameterError`."""
    if callable(obj) and callable(getattr(obj, "reset", None)):
        return obj
    if callable(obj) and not isinstance(obj, type):
        return FunctionController(obj)
    raise ParameterError(f"a controller is a callable f(t, z) -> tau or (tau, phase), optionally with reset();"
                         f" got {obj!r}")


def acrobot_torque(tau) -> float:
    """The Acrobot's one motor torque [N m] from a controller's output: a number or an array of one value."""
    a = np.asarray(tau, dtype=float).reshape(-1)
    if a.shape != (1,):
        raise ParameterError(f"the controller returned {a.size} torques; the Acrobot has one motor (the elbow)")
    return float(a[0])
