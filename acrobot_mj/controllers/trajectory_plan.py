"""A planned swing-up as data: a state and torque trajectory of any arm (the plan files of ``acrobot-mj plan``,
:mod:`acrobot_mj.controllers.trajopt`), its check against scipy's ``solve_ivp`` and its tracking controller.

Conventions (:mod:`acrobot_mj.arm.dynamics`): ``z = (q, qdot)`` of length 2n [rad, rad/s], ``q = 0`` upright;
``tau`` (nu,) [N m] the torques of the active joints ``arm.active`` in joint order. A plan holds the points of a
Hermite-Simpson collocation, nodes and midpoints interleaved: torques quadratic through a node, its midpoint and
the next node. As a file: JSON with ``"kind": "trajectory"`` (a plan of the paper's family,
:class:`~acrobot_mj.controllers.planned.Plan`, has ``"joints"`` instead).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from acrobot_mj.arm import dynamics
from acrobot_mj.arm.description import Arm
from acrobot_mj.controllers.tracking import TrajectoryTVLQR
from acrobot_mj.errors import ParameterError
from acrobot_mj.files import atomic_write

__all__ = ["KIND", "TrajectoryPlan", "is_trajectory_file", "verify"]

KIND = "trajectory"


@dataclass(frozen=True)
class TrajectoryPlan:
    """A planned swing-up of ``arm`` on the grid of nodes and midpoints (2N + 1 points).

    times: (M,) [s] from 0 to T; states: (M, 2n) [rad, rad/s]; torques: (M, nu) [N m] of the active joints
    (quadratic between a node, its midpoint and the next node). cost: the settings' cost name, ``objective`` its
    value [s]; ``solver``: IPOPT's status, iterations, wall times [s], the guess; ``defect``: the verified defect
    [rad, rad/s] (:func:`verify`); ``settings``: :meth:`~acrobot_mj.controllers.trajopt.Settings.as_dict` with
    the torque limits [N m] used.
    """

    arm: Arm
    times: np.ndarray
    states: np.ndarray
    torques: np.ndarray
    cost: str
    objective: float
    defect: float
    solver: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def as_dict(self) -> dict:
        return {"kind": KIND, "method": "hermite-simpson", "arm": self.arm.as_dict(), "cost": self.cost,
                "objective": self.objective, "duration": self.duration, "defect": self.defect,
                "solver": self.solver, "settings": self.settings, "times": self.times.tolist(),
                "states": self.states.tolist(), "torques": self.torques.tolist()}

    def dumps(self) -> str:
        return json.dumps(self.as_dict(), indent=1) + "\n"

    def save(self, path):
        """Write :meth:`dumps` to ``path`` atomically (never a partial file)."""
        text = self.dumps()
        return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))

    @classmethod
    def from_dict(cls, data, *, source: str = "plan") -> "TrajectoryPlan":
        """The plan of :meth:`as_dict`'s layout; anything else is a one-line ParameterError naming ``source``."""
        if not isinstance(data, dict) or data.get("kind") != KIND:
            raise ParameterError(f"{source}: not a trajectory plan (needs \"kind\": \"{KIND}\")")
        missing = [k for k in ("arm", "times", "states", "torques", "cost", "objective", "defect") if k not in data]
        if missing:
            raise ParameterError(f"{source}: a trajectory plan needs {missing[0]!r}")
        try:
            arm = Arm.from_dict(data["arm"])
        except (ParameterError, TypeError, KeyError, AttributeError) as exc:
            raise ParameterError(f"{source}: its arm: {exc}") from None
        try:
            t, z, u = (np.array(data[k], dtype=float) for k in ("times", "states", "torques"))
        except (TypeError, ValueError):
            raise ParameterError(f"{source}: times, states and torques must be arrays of numbers") from None
        nu = len(arm.active)
        if (t.ndim != 1 or t.size < 3 or z.shape != (t.size, 2 * arm.n) or u.shape != (t.size, nu)
                or not all(np.isfinite(a).all() for a in (t, z, u))):
            raise ParameterError(f"{source}: times (M,), states (M, {2 * arm.n}) and torques (M, {nu}) must be"
                                 " finite arrays of one length M >= 3")
        if t[0] != 0.0 or np.any(np.diff(t) <= 0):
            raise ParameterError(f"{source}: times must start at 0 and increase")
        return cls(arm, t, z, u, str(data["cost"]), float(data["objective"]), float(data["defect"]),
                   dict(data.get("solver", {})), dict(data.get("settings", {})))

    def controller(self, **options) -> TrajectoryTVLQR:
        """The plan tracked by :class:`~acrobot_mj.controllers.tracking.TrajectoryTVLQR` (TVLQR along every point
        of the grid, then the LQR at the upright), saturated at the torque limits the plan was made with;
        ``options`` go to it (Q, R, Q_final, ...)."""
        limits = self.settings.get("torque_limits")
        options.setdefault("torque_limit", None if limits is None else tuple(limits))
        return TrajectoryTVLQR(self.arm, self.times, self.states, self.torques, **options)

    @classmethod
    def load(cls, path, *, arm: Arm | None = None) -> "TrajectoryPlan":
        """Read a plan file; with ``arm``, it must have been planned for that arm."""
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except OSError as exc:
            raise ParameterError(f"cannot read the plan {str(path)!r}: {exc.strerror or exc}") from None
        except (ValueError, RecursionError) as exc:
            raise ParameterError(f"{path}: not JSON ({str(exc)[:80]})") from None
        plan = cls.from_dict(data, source=str(path))
        if arm is not None and plan.arm.as_dict() != arm.as_dict():
            raise ParameterError(f"the plan {str(path)!r} was planned for the arm {plan.arm.name!r}, not for"
                                 f" {arm.name!r}; plan for this arm with `acrobot-mj plan`")
        return plan


def is_trajectory_file(path) -> bool:
    """Whether ``path`` holds a JSON object with ``"kind": "trajectory"`` (a :class:`TrajectoryPlan`); any
    other content, or a file that cannot be read, is not (its loader then says what is wrong)."""
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError, RecursionError):
        return False
    return isinstance(data, dict) and data.get("kind") == KIND


def verify(arm: Arm, times, states, torques) -> float:
    """The largest |error| [rad, rad/s] between the planned states and scipy's ``solve_ivp`` (DOP853,
    rtol = atol = 1e-10) of the same model driven by the planned torques (quadratic through each interval's node,
    midpoint and next node), each interval integrated from its planned start."""
    from scipy.integrate import solve_ivp  # scipy.integrate costs ~0.8 s to import; running a plan needs none of it

    k = dynamics.terms(arm)
    worst = 0.0
    for i in range(0, len(times) - 2, 2):
        t0, h = times[i], times[i + 2] - times[i]
        u0, um, u1 = torques[i], torques[i + 1], torques[i + 2]

        def rhs(t, z, t0=t0, h=h, u0=u0, um=um, u1=u1):
            s = (t - t0) / h  # the quadratic through (0, u0), (1/2, um), (1, u1)
            tau = u0 * (1 - s) * (1 - 2 * s) + um * 4 * s * (1 - s) + u1 * s * (2 * s - 1)
            return dynamics.state_derivative(k, z, tau)

        sol = solve_ivp(rhs, (t0, t0 + h), states[i], method="DOP853", rtol=1e-10, atol=1e-10,
                        t_eval=[times[i + 1], t0 + h])
        if not sol.success:
            return math.inf
        worst = max(worst, float(np.max(np.abs(sol.y.T - states[i + 1:i + 3]))))
    return worst
