"""What a controller is: the interface every runner, study, viewer and environment of acrobot-mj calls.

A controller is a callable ``controller(t, z) -> (tau, phase)`` with a ``reset()`` method:

* ``t``: simulated time [s] since the start of the run (reset sets it back to 0);
* ``z``: the state, a float numpy array of 2n values ``(q_1 .. q_n, qdot_1 .. qdot_n)`` [rad, rad/s] (from every
  runner) in the paper's convention: ``q = 0`` is the upright position, angles grow counterclockwise seen from the
  camera, ``q_1`` is the first link's angle from the vertical and ``q_j`` (j > 1) link j's angle relative to link
  j-1; for the Acrobot ``z = (q1, q2, q1dot, q2dot)`` and the arm hangs at ``(pi, 0, 0, 0)``, (22). Angles are
  not wrapped. ``z`` is the controller's own: writing into it changes nothing in the run.
* ``tau``: the torques of the arm's motors [N m], one per active joint in joint order (a float for the Acrobot's
  elbow, or an array of shape (nu,));
* ``phase``: an int, an index into the controller's ``phases`` (names, e.g. ``("tracking", "balancing")``);
  a controller without ``phases`` is read with :data:`DEFAULT_PHASES`.

``reset()`` forgets everything a run left behind (switch records, estimator state); the runners call it before
every run. The runner calls the controller at every MuJoCo control callback, which with RK4 is every stage of
every step: a controller must be a function of its arguments and of state it updates deliberately.

A user's controller, a plain function ``f(t, z)`` or an object with ``reset()``, may return ``tau`` alone (its
phase is then 0, "control") or ``(tau, phase)``. The runners call it as a :class:`UserController`
(:func:`as_controller`): what it returns is checked, and what it raises or returns wrongly is a
:class:`~acrobot_mj.errors.ControllerError` naming it, the time and the exception or the value.
"""

from __future__ import annotations

import numbers
import os
import traceback
from typing import Callable, Protocol, runtime_checkable

import numpy as np

from acrobot_mj.errors import ControllerError, ParameterError, shown

__all__ = ["Controller", "DEFAULT_PHASES", "UserController", "FunctionController", "as_controller", "phases_of",
           "acrobot_torque", "user_frames", "controller_raised"]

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


#: the package's own source folder: traceback frames there are not a user's code
_PACKAGE = os.path.dirname(os.path.dirname(os.path.abspath(__file__))) + os.sep


def user_frames(exc: BaseException) -> str:
    """The traceback frames of ``exc`` in a user's code (outside acrobot-mj's own files), formatted as Python
    prints them; "" if there are none."""
    frames = [f for f in traceback.extract_tb(exc.__traceback__)
              if not f.filename.startswith(_PACKAGE) and not f.filename.startswith("<frozen ")]
    return "".join(traceback.format_list(frames)).rstrip("\n")


def controller_raised(name: str, exc: Exception, where: str) -> ControllerError:
    """The :class:`~acrobot_mj.errors.ControllerError` of controller ``name`` raising ``exc`` ``where`` (e.g.
    "at t = 1.2 s", "in reset()"), with the user's own frames as its context."""
    message = " ".join(str(exc).split())
    if len(message) > 400:
        message = f"{message[:300]}... ({len(message)} characters)"
    return ControllerError(f"controller {name} raised {type(exc).__name__} {where}: {message}", user_frames(exc))


def _at(t) -> str:
    try:
        return f"at t = {float(t):.6g} s"
    except (TypeError, ValueError):
        return f"at t = {shown(t)}"


#: attributes of a UserController itself; every other attribute is the wrapped controller's
_OWN = frozenset({"fn", "name", "motors", "spec", "_phases", "_pairs", "_count", "_scalar", "_shape"})
_FLOAT = np.dtype(float)


class UserController:
    """A user's controller as the runners call it: ``fn`` is a plain function ``f(t, z)`` or an object with
    ``reset()``, returning ``tau`` or ``(tau, phase)``; a call returns ``(tau, phase)``, checked.

    ``tau``: a real number (returned as a float), or one real number per motor (a float array; exactly
    ``motors`` of them when ``motors`` is given). ``phase``: an int index into :attr:`phases`, which are ``fn``'s
    own ``phases`` (a non-empty sequence of names), else ("control",) while it returns tau alone and
    :data:`DEFAULT_PHASES` once it returns (tau, phase). An exception of ``fn`` (in the call, ``reset()`` or
    ``begin_step()``) and any other output are a :class:`~acrobot_mj.errors.ControllerError` naming ``name``, the
    time and what it raised or returned. Every other attribute is ``fn``'s (read and set).
    """

    def __init__(self, fn: Callable, *, phases: tuple[str, ...] | None = None, name: str | None = None,
                 motors: int | None = None):
        if not callable(fn) or isinstance(fn, type):
            raise ParameterError(f"a controller is a callable f(t, z) -> tau or (tau, phase), optionally with"
                                 f" reset(); got {shown(fn)}")
        own = self.__dict__  # set directly: __setattr__ passes other names on to fn
        own["fn"] = fn
        own["name"] = name or getattr(fn, "__qualname__", None) or type(fn).__qualname__
        own.update(self._motors(motors))
        own["_pairs"] = None
        if phases is None:
            try:
                phases = getattr(fn, "phases", None)
            except Exception as exc:
                raise controller_raised(own["name"], exc, "reading its phases") from exc
        if phases is not None:
            if (not isinstance(phases, (tuple, list)) or not phases
                    or not all(isinstance(p, str) for p in phases)):
                raise ControllerError(f"controller {own['name']}: phases must be a non-empty tuple of names"
                                      f" (strings), got {shown(phases)}")
            phases = tuple(phases)
        own["_phases"] = phases
        own["_count"] = len(self.phases)  # how many phase indices are allowed

    @property
    def phases(self) -> tuple[str, ...]:
        if self._phases is not None:
            return self._phases
        return DEFAULT_PHASES if self._pairs else ("control",)

    def for_motors(self, motors: int | None) -> "UserController":
        """This controller for an arm of ``motors`` motors (the same ``fn``, name and spec)."""
        if motors == self.motors:
            return self
        other = object.__new__(UserController)
        other.__dict__.update(self.__dict__, **self._motors(motors))
        return other

    @staticmethod
    def _motors(motors: int | None) -> dict:
        """The attributes that follow from the number of motors."""
        return {"motors": motors, "_scalar": motors is None or motors == 1,
                "_shape": None if motors is None else (motors,)}

    def reset(self) -> None:
        reset = getattr(self.fn, "reset", None)
        if callable(reset):
            try:
                reset()
            except ControllerError:
                raise
            except Exception as exc:
                raise controller_raised(self.name, exc, "in reset()") from exc

    def __call__(self, t, z):
        own = self.__dict__  # one attribute lookup: this class's own are slow (it has __getattr__)
        try:
            out = own["fn"](t, z)
        except ControllerError:
            raise
        except Exception as exc:
            raise controller_raised(own["name"], exc, _at(t)) from exc
        if out.__class__ is tuple:
            if len(out) != 2:
                raise ControllerError(f"controller {own['name']} returned a tuple of {len(out)} {_at(t)}; return"
                                      " tau or (tau, phase)")
            tau, phase = out
            if not own["_pairs"]:
                self._returns_pairs(True)
        else:
            tau, phase = out, 0
            if own["_pairs"] is None:
                self._returns_pairs(False)
        if not (own["_scalar"] and isinstance(tau, float)):
            if tau.__class__ is np.ndarray and tau.dtype is _FLOAT and tau.shape == own["_shape"]:
                tau = tau.item() if own["_scalar"] else tau  # one float per motor, as given
            else:
                tau = self._torque(t, tau, out)
        if phase.__class__ is not int or not 0 <= phase < own["_count"]:
            phase = self._phase(t, phase)
        return tau, phase

    def _returns_pairs(self, pairs: bool) -> None:
        own = self.__dict__
        own["_pairs"] = pairs
        own["_count"] = len(self.phases)

    def _torque(self, t, tau, out):
        """``tau`` checked: a float, or a float array of one value per motor."""
        if tau.__class__ is np.ndarray:
            a = tau
        else:
            try:
                a = None if isinstance(tau, (str, bytes)) else np.asarray(tau)
            except (TypeError, ValueError):  # e.g. a ragged sequence
                a = None
        motors = self.motors
        if a is None or a.dtype.kind not in "iuf" or a.ndim > 1:
            count = "" if motors == 1 else ", or one per motor"
            raise ControllerError(f"controller {self.name} returned {shown(out)} {_at(t)}; return tau (a real"
                                  f" number{count} [N m]) or (tau, phase)")
        if motors is not None and a.size != motors:
            raise ControllerError(f"controller {self.name} returned {a.size} torque{'s' if a.size != 1 else ''}"
                                  f" {_at(t)}; the arm has {motors} motor{'s' if motors != 1 else ''}")
        if a.ndim == 0 or motors == 1:
            return float(a.item() if a.ndim == 0 else a[0])
        return a if a.dtype.kind == "f" and a.dtype.itemsize == 8 else a.astype(float)

    def _phase(self, t, phase) -> int:
        """``phase`` checked: an int index into :attr:`phases`."""
        phases = self.phases
        if isinstance(phase, numbers.Integral) and not isinstance(phase, bool) and 0 <= phase < len(phases):
            return int(phase)
        allowed = "0" if len(phases) == 1 else f"0 to {len(phases) - 1}"
        raise ControllerError(f"controller {self.name} returned the phase {shown(phase)} {_at(t)}; its phases are"
                              f" {phases}: return an index {allowed} (name more with a phases attribute)")

    def __getattr__(self, attr):
        if attr.startswith("__") or attr in _OWN:
            raise AttributeError(attr)
        value = getattr(self.fn, attr)
        if attr == "begin_step" and callable(value):
            name = self.name

            def begin_step(t, z):
                try:
                    value(t, z)
                except ControllerError:
                    raise
                except Exception as exc:
                    raise controller_raised(name, exc, f"in begin_step() {_at(t)}") from exc
            return begin_step
        return value

    def __setattr__(self, attr, value):
        if attr in _OWN:
            self.__dict__[attr] = value
        else:
            setattr(self.fn, attr, value)

    def __repr__(self) -> str:
        return f"UserController({self.name})"


#: the name of :class:`UserController` for a plain function
FunctionController = UserController


def _is_package_controller(obj) -> bool:
    return type(obj).__module__.partition(".")[0] == "acrobot_mj" and callable(getattr(obj, "reset", None))


def as_controller(obj, *, motors: int | None = None, name: str | None = None) -> Controller:
    """``obj`` as a :class:`Controller`: one of acrobot-mj's own controllers as it is, a user's (a plain function,
    or an object with ``reset()``) as a :class:`UserController` for ``motors`` motors (None: any number) named
    ``name``; anything else is refused with :class:`~acrobot_mj.errors.ParameterError`."""
    if isinstance(obj, UserController):
        return obj.for_motors(motors) if motors is not None else obj
    if _is_package_controller(obj) and callable(obj):
        return obj
    return UserController(obj, motors=motors, name=name)


def acrobot_torque(tau) -> float:
    """The Acrobot's one motor torque [N m] from a controller's output: a number or an array of one value."""
    a = np.asarray(tau, dtype=float).reshape(-1)
    if a.shape != (1,):
        raise ParameterError(f"the controller returned {a.size} torques; the Acrobot has one motor (the elbow)")
    return float(a[0])
