"""The paper's method for any arm: a planned trajectory (9)-(11) per active joint, tracked by collocated partial
feedback linearization (the generalization of (16)), a stabilizer (19) designed on the arm's linearization with
python-control, and the switching box (13) over all joints.

Conventions (:mod:`acrobot_mj.arm.dynamics`): ``z = (q, qdot)`` of length 2n [rad, rad/s], ``q = 0`` upright;
``tau`` (nu,) [N m] the torques of the active joints ``arm.active`` in joint order.

* **Plan** (:class:`Plan`): one :class:`~acrobot_mj.controllers.trajectory.Trajectory` per active joint, from
  its start angle to an end angle ``2 pi * end_turns`` (a whole number of turns from the upright), with its own
  (p1, p2, p3). As data: a JSON object ``{"joints": [{"joint": 2, "p1": .., "p2": .., "p3": .., "start": ..,
  "end_turns": ..}, ...]}`` (``joint`` 1-based, as in the arm's TOML file).
* **Tracking**: ``v_a = qbar_a'' - Kp (q_a - qbar_a) - Kd (q_a' - qbar_a')`` and the torques that make the active
  accelerations equal v exactly on the model (:func:`~acrobot_mj.arm.kernels.active_torque_kernel`; the
  matrix it inverts, the passive block N_pp of the mass matrix, is positive definite for every arm and state).
  For the paper's Acrobot this is (16): ``tau = (v - g2) / h2``.
* **Balancing**: ``tau = -K (z - z*)``, z* the nearest upright equilibrium (every angle wrapped to [-pi, pi)),
  K by pole placement on the upright linearization (python-control's ``place``, several inputs where there are
  several motors), or LQR (Q = I, R = I) where placement cannot reach the poles accurately; :attr:`design` says
  which, and why.
* **Switching** (13): at the first call with ``|rem(q_i - qe_i, 2 pi)| <= alpha_i`` and ``|q_i'| <= alpha_{n+i}``
  for every joint i, latched; ``qe`` is the plan's end angle on an active joint, 0 on a passive one.

The pieces are ``@jitable`` kernels, shared by the Python controller, the compiled MuJoCo callback
(:mod:`acrobot_mj.sim.fastcb`) and the batched search (:mod:`acrobot_mj.studies.search`).
"""

from __future__ import annotations

import json
import math
import numbers
from dataclasses import dataclass, field
from pathlib import Path

import numba
import numpy as np

from acrobot_mj._jit import jitable
from acrobot_mj.arm import dynamics, kernels
from acrobot_mj.arm.description import Arm
from acrobot_mj.controllers import designs
from acrobot_mj.controllers.base import (PAPER_ALPHA, PAPER_KD, PAPER_KP, PAPER_POLES, SWITCHING_RULES, TWO_PI,
                                        SwitchEvent, place_gain, validate_poles, wrap_angle)
from acrobot_mj.controllers.trajectory import Trajectory, planned_terms
from acrobot_mj.errors import ParameterError, positive_number
from acrobot_mj.files import atomic_write

__all__ = [
    "Plan",
    "PlannedController",
    "default_alpha",
    "checked_alpha",
    "default_poles",
    "hanging_state",
    "design_stabilizer",
    "fold_kernel",
    "box_ratio_kernel",
    "in_box_kernel",
    "tracking_torque_kernel",
    "control_kernel",
    "balancing_torque_kernel",
]

PLAN_KEYS = ("joint", "p1", "p2", "p3", "start", "end_turns")
#: largest |end_turns| of a plan: the end angle 2 pi k [rad] of a joint, k from -MAX_END_TURNS to MAX_END_TURNS
MAX_END_TURNS = 1000


def hanging_state(arm: Arm) -> np.ndarray:
    """The arm hanging straight down at rest, ``q = (pi, 0, ..., 0)``, ``qdot = 0`` (the paper's (22) for n = 2)."""
    z = np.zeros(2 * arm.n)
    z[0] = math.pi
    return z


def default_alpha(n: int) -> tuple:
    """The box (13) for n joints in the paper's style (24): 0.05 rad on every angle, 0.1 rad/s on every rate."""
    return (PAPER_ALPHA[0],) * n + (PAPER_ALPHA[2],) * n


def checked_alpha(n: int, alpha) -> np.ndarray:
    """The switching box (13) for n joints: ``alpha`` (2n finite numbers > 0, n angles [rad] then n rates
    [rad/s]) as an array, or :func:`default_alpha` for None.

    Raises:
      ParameterError: anything else.
    """
    a = default_alpha(n) if alpha is None else alpha
    try:
        a = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        a = np.array([])
    if a.shape != (2 * n,) or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ParameterError(f"alpha must be {2 * n} finite numbers > 0 ({n} angles, then {n} rates), got {alpha!r}")
    return a


def default_poles(n: int) -> tuple:
    """Closed-loop poles for 2n states in the paper's style: (-3, -4, -5, -6) for n = 2, continued -7, -8, ..."""
    return tuple(PAPER_POLES) + tuple(-float(7 + i) for i in range(2 * n - 4))


# --- the plan as data ------------------------------------------------------------------------------------------


def _number(where: str, name: str, value) -> float:
    try:
        finite = not isinstance(value, bool) and isinstance(value, numbers.Real) and math.isfinite(float(value))
    except OverflowError:  # an integer beyond the float range
        finite = False
    if not finite:
        raise ParameterError(f"{where}: {name} must be a finite number, got {_short(value)}")
    return float(value)


def _short(value) -> str:
    """``repr(value)``, cut to 40 characters (a JSON number may have thousands of digits)."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**30:
        return f"an integer of {len(str(abs(value)))} digits"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


@dataclass(frozen=True)
class Plan:
    """One planned trajectory per active joint of an arm (in ``arm.active`` order).

    Attributes:
      trajectories: tuple of :class:`~acrobot_mj.controllers.trajectory.Trajectory`; ``q2s`` is the joint's
        start angle [rad], ``q2e`` its end angle [rad], a whole number of turns (``2 pi k``).
      joints: the 0-based joint index each trajectory drives (the arm's active joints).
    """

    trajectories: tuple
    joints: tuple

    def __post_init__(self) -> None:
        tr, joints = tuple(self.trajectories), tuple(int(j) for j in self.joints)
        if not tr or len(tr) != len(joints):
            raise ParameterError(f"a plan needs one trajectory per active joint, got {len(tr)} for joints {joints}")
        for j, t in zip(joints, tr):
            if not isinstance(t, Trajectory):
                raise ParameterError(f"joint {j + 1}: the plan must be a Trajectory, got {type(t).__name__}")
            turns = t.q2e / TWO_PI
            if abs(turns) > MAX_END_TURNS:
                raise ParameterError(f"joint {j + 1}: the end angle must be 2 pi k with k from -{MAX_END_TURNS} to"
                                     f" {MAX_END_TURNS}, got {t.q2e!r} rad")
            if abs(turns - round(turns)) > 1e-9:
                raise ParameterError(f"joint {j + 1}: the end angle must be a whole number of turns (2 pi k) from"
                                     f" the upright, got {t.q2e!r} rad")
        object.__setattr__(self, "trajectories", tr)
        object.__setattr__(self, "joints", joints)

    @classmethod
    def for_arm(cls, arm: Arm, params, *, start=None) -> "Plan":
        """A plan for ``arm`` from rows ``(p1, p2, p3, end_turns)``, one per active joint; the start angles are
        those of ``start`` (a state, default :func:`hanging_state`)."""
        z0 = hanging_state(arm) if start is None else np.asarray(start, dtype=float)
        rows = np.asarray(params, dtype=float).reshape(-1, 4)
        if rows.shape[0] != len(arm.active):
            raise ParameterError(f"need {len(arm.active)} plan rows (p1, p2, p3, end_turns), one per active joint"
                                 f" {[j + 1 for j in arm.active]}, got {rows.shape[0]}")
        return cls(tuple(Trajectory(r[0], r[1], r[2], float(z0[j]), TWO_PI * round(r[3]))
                         for j, r in zip(arm.active, rows)), arm.active)

    def check(self, arm: Arm, *, source: str = "the plan") -> "Plan":
        """Self if it drives exactly ``arm``'s active joints, else a ParameterError naming ``source`` and what
        differs."""
        if self.joints != tuple(arm.active):
            raise ParameterError(f"{source} drives joints {[j + 1 for j in self.joints]}, but the arm"
                                 f" {arm.name!r} has active joints {[j + 1 for j in arm.active]}")
        return self

    def table(self) -> np.ndarray:
        """The plan as a (nu, 5) array of rows ``(p1, p2, p3, start, end)`` (what the kernels take)."""
        return np.array([[t.p1, t.p2, t.p3, t.q2s, t.q2e] for t in self.trajectories])

    def evaluate(self, t) -> np.ndarray:
        """Planned angles, rates and accelerations at times t [s]: shape ``t.shape + (nu, 3)``."""
        return np.stack([np.stack(np.broadcast_arrays(*tr.evaluate(np.asarray(t, dtype=float))), -1)
                         for tr in self.trajectories], -2)

    def as_dict(self) -> dict:
        """``{"joints": [{"joint", "p1", "p2", "p3", "start", "end_turns"}, ...]}`` (joint 1-based)."""
        return {"joints": [{"joint": j + 1, "p1": t.p1, "p2": t.p2, "p3": t.p3, "start": t.q2s,
                            "end_turns": int(round(t.q2e / TWO_PI))} for j, t in zip(self.joints, self.trajectories)]}

    @classmethod
    def from_dict(cls, data, *, source: str = "plan") -> "Plan":
        """The plan of :meth:`as_dict`'s layout; a bad entry raises ParameterError naming the entry and field."""
        if (not isinstance(data, dict) or set(data) != {"joints"} or not isinstance(data["joints"], list)
                or not data["joints"]):
            raise ParameterError(f"{source}: a plan is an object {{\"joints\": [...]}}, one entry per active joint"
                                 " (at least one)")
        trs, joints = [], []
        for i, e in enumerate(data["joints"], 1):
            where = f"{source}: entry {i}"
            if not isinstance(e, dict):
                raise ParameterError(f"{where}: must be an object with keys {', '.join(PLAN_KEYS)}")
            unknown = sorted(set(e) - set(PLAN_KEYS))
            missing = [k for k in PLAN_KEYS if k not in e and k != "start"]
            if unknown or missing:
                raise ParameterError(f"{where}: {'unknown key ' + repr(unknown[0]) if unknown else 'missing ' + repr(missing[0])};"
                                     f" keys: {', '.join(PLAN_KEYS)}")
            j, turns = e["joint"], e["end_turns"]
            if isinstance(j, bool) or not isinstance(j, int) or j < 1:
                raise ParameterError(f"{where}: joint must be a joint number >= 1, got {_short(j)}")
            if isinstance(turns, bool) or not isinstance(turns, int) or abs(turns) > MAX_END_TURNS:
                raise ParameterError(f"{where}: end_turns must be a whole number of turns from -{MAX_END_TURNS} to"
                                     f" {MAX_END_TURNS}, got {_short(turns)}")
            start = _number(where, "start", e.get("start", math.pi if j == 1 else 0.0))
            shape = [_number(where, k, e[k]) for k in ("p1", "p2", "p3")]
            try:
                trs.append(Trajectory(*shape, start, TWO_PI * turns))
            except ParameterError as exc:
                raise ParameterError(f"{where}: {exc}") from None
            joints.append(j - 1)
        if sorted(set(joints)) != joints:
            raise ParameterError(f"{source}: joints must be distinct and ascending, got {[j + 1 for j in joints]}")
        return cls(tuple(trs), tuple(joints))

    def dumps(self) -> str:
        """The JSON text of :meth:`as_dict` (numbers written to round-trip exactly)."""
        return json.dumps(self.as_dict(), indent=2) + "\n"

    @classmethod
    def loads(cls, text: str, *, source: str = "plan") -> "Plan":
        """The plan of JSON ``text``; anything else is a one-line ParameterError starting ``source: ``."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ParameterError(f"{source}: not JSON ({exc.msg} at line {exc.lineno})") from None
        except RecursionError:
            raise ParameterError(f"{source}: not a plan: its JSON is nested too deeply (a plan is"
                                 " {\"joints\": [{...}, ...]})") from None
        except ValueError as exc:  # e.g. an integer of more digits than Python converts
            raise ParameterError(f"{source}: not a plan: {str(exc).split(';')[0]}") from None
        return cls.from_dict(data, source=source)

    @classmethod
    def load(cls, path, *, arm: Arm | None = None) -> "Plan":
        """Read a plan from a JSON file (checked to drive ``arm``'s active joints when given, :meth:`check`); a
        missing or bad file is a ParameterError naming it."""
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ParameterError(f"cannot read the plan {str(path)!r}: {getattr(exc, 'strerror', None) or exc}") from None
        plan = cls.loads(text, source=str(path))
        return plan if arm is None else plan.check(arm, source=f"the plan {str(path)!r}")

    def save(self, path) -> Path:
        """Write :meth:`dumps` to ``path`` atomically."""
        return atomic_write(Path(path), lambda tmp: Path(tmp).write_text(self.dumps(), encoding="utf-8"))


# --- kernels ---------------------------------------------------------------------------------------------------


@jitable
def fold_kernel(a, use_rem):
    """An angle error [rad] folded as (13) folds it: MATLAB ``rem(a, 2 pi)`` (use_rem) or wrapped to [-pi, pi)."""
    if use_rem:
        return np.fmod(a, TWO_PI)
    return wrap_angle(a)


@jitable
def box_ratio_kernel(q, qd, qe, alpha, use_rem):
    """``max_i |e_i| / alpha_i`` over the 2n errors of (13) [-]: how deep in (< 1) or far outside (> 1) the box a
    state is (:func:`in_box_kernel` decides membership by the comparisons themselves)."""
    n = q.shape[0]
    ratio = 0.0
    for i in range(2 * n):
        if i >= n:
            x = abs(qd[i - n]) / alpha[i]
        else:
            x = abs(fold_kernel(q[i] - qe[i], use_rem)) / alpha[i]
        if x > ratio:
            ratio = x
    return ratio


@jitable
def in_box_kernel(q, qd, qe, alpha, use_rem):
    """(13) over all joints: ``|fold(q_i - qe_i)| <= alpha_i`` and ``|q_i'| <= alpha_{n+i}`` for every i (the rates
    first: they cost no fmod). Exactly the comparisons of the paper's two-link ``in_box``. (No early return: an
    early return inside a loop of a function numba inlines is miscompiled in numba 0.6x.)"""
    n = q.shape[0]
    inside = True
    for i in range(n):
        inside = inside and abs(qd[i]) <= alpha[n + i]
    if inside:
        for i in range(n):
            inside = inside and abs(fold_kernel(q[i] - qe[i], use_rem)) <= alpha[i]
    return inside


@jitable
def tracking_torque_kernel(k, t, q, qd, plan, Kp, Kd, out, v, work, pwork):
    """The tracking torques (nu,) [N m] into out at time t [s]: PD-corrected planned accelerations made exact.

    plan: (nu, 5) rows (p1, p2, p3, start, end) of :meth:`Plan.table`; v: (nu,) scratch; work, pwork: scratch
    of :func:`~acrobot_mj.arm.kernels.work_shape` and :func:`~acrobot_mj.arm.kernels.active_work_shape`.
    """
    for tk_a in range(k.active.shape[0]):  # (local names unique: the kernel is inlined into its callers)
        tk_j = k.active[tk_a]
        tk_r, tk_rd, tk_rdd = planned_terms(t, plan[tk_a, 0], plan[tk_a, 1], plan[tk_a, 2], plan[tk_a, 3],
                                            plan[tk_a, 4])
        v[tk_a] = tk_rdd - Kp * (q[tk_j] - tk_r) - Kd * (qd[tk_j] - tk_rd)
    kernels.active_torque_kernel(k, q, qd, v, out, work, pwork)


@jitable
def balancing_torque_kernel(K, q, qd, out):
    """(19) ``tau = -K (z - z*)`` [N m] into out (nu,); K (nu, 2n); z* the nearest upright equilibrium."""
    bk_n = q.shape[0]  # (local names unique: the kernel is inlined into its callers)
    for bk_a in range(K.shape[0]):
        bk_s = 0.0
        for bk_i in range(bk_n):
            bk_s = bk_s + K[bk_a, bk_i] * wrap_angle(q[bk_i]) + K[bk_a, bk_n + bk_i] * qd[bk_i]
        out[bk_a] = -bk_s


@jitable
def control_kernel(k, t, q, qd, plan, Kp, Kd, K, qe, alpha, use_rem, phase, out, v, work, pwork):
    """One call of the controller: the phase after this call (1 if (13) holds or held before, else 0) and its
    torques [N m] into out (tracking (16), then balancing (19))."""
    if phase == 0 and in_box_kernel(q, qd, qe, alpha, use_rem):
        phase = 1
    if phase == 0:
        tracking_torque_kernel(k, t, q, qd, plan, Kp, Kd, out, v, work, pwork)
    else:
        balancing_torque_kernel(K, q, qd, out)
    return phase


@numba.njit(cache=True, error_model="numpy")
def _control(k, t, q, qd, plan, Kp, Kd, K, qe, alpha, use_rem, phase, out, v, work, pwork):
    """:func:`control_kernel`, compiled for the Python controller's calls."""
    return control_kernel(k, t, q, qd, plan, Kp, Kd, K, qe, alpha, use_rem, phase, out, v, work, pwork)


@numba.njit(cache=True, error_model="numpy")
def _tracking(k, t, q, qd, plan, Kp, Kd, out, v, work, pwork):
    tracking_torque_kernel(k, t, q, qd, plan, Kp, Kd, out, v, work, pwork)


@numba.njit(cache=True, error_model="numpy")
def _balancing(K, q, qd, out):
    balancing_torque_kernel(K, q, qd, out)


@numba.njit(cache=True, error_model="numpy")
def _in_box(q, qd, qe, alpha, use_rem):
    return in_box_kernel(q, qd, qe, alpha, use_rem)


# --- the stabilizer --------------------------------------------------------------------------------------------


def design_stabilizer(arm: Arm, poles=None) -> tuple[np.ndarray, str, str]:
    """The gain K (nu, 2n) of (19) for ``arm`` at the upright, the method ("place" or "lqr") and why.

    Pole placement on :func:`~acrobot_mj.arm.dynamics.linearize` with ``poles`` (default :func:`default_poles`);
    where placement fails or cannot reach the poles to relative 1e-6, LQR with Q = I (2n), R = I (nu).
    """
    n = arm.n
    poles = default_poles(n) if poles is None else tuple(validate_poles(poles, 2 * n))
    A, B = dynamics.linearize(arm)
    try:
        return place_gain(A, B, poles).reshape(B.shape[1], 2 * n), "place", f"pole placement at {list(poles)}"
    except ParameterError as exc:
        reason = str(exc)
    K, _, _ = designs.lqr(A, B, np.eye(2 * n), np.eye(B.shape[1]))
    return np.asarray(K, dtype=float), "lqr", f"LQR (Q = I, R = I): {reason}"


# --- the controller --------------------------------------------------------------------------------------------


@dataclass
class PlannedController:
    """The paper's method on any arm: track the plan until (13) holds over all joints, then stabilize with (19).

    Args:
      arm: the arm the controller is designed for (its model, linearization and active joints).
      plan: a :class:`Plan` driving exactly the arm's active joints.
      Kp, Kd: PD gains [1/s^2, 1/s], > 0 (the paper's (24) by default).
      alpha: half-widths of the box (13): n angles [rad] then n rates [rad/s] (default :func:`default_alpha`).
      poles: closed-loop poles of (19), 2n of them (default :func:`default_poles`).
      switching: "rem" (the paper's (13), MATLAB rem) or "wrap".
      gain: a stabilizer gain K (nu, 2n) to use instead of designing one (:attr:`design` is then "given").
      passive_end: the passive joints' angles [rad] in (13), in joint order (default 0 each).

    Calling it as ``controller(t, z)`` returns ``(tau, phase)``: tau (nu,) [N m], phase 0 tracking / 1 balancing.
    """

    arm: Arm
    plan: Plan
    Kp: float = PAPER_KP
    Kd: float = PAPER_KD
    alpha: tuple | None = None
    poles: tuple | None = None
    switching: str = "rem"
    gain: np.ndarray | None = None
    passive_end: tuple | None = None
    switch: SwitchEvent | None = field(default=None, init=False)

    phases = ("tracking", "balancing")

    def __post_init__(self) -> None:
        if not isinstance(self.arm, Arm):
            raise ParameterError(f"arm must be an Arm, got {type(self.arm).__name__}")
        if not isinstance(self.plan, Plan):
            raise ParameterError(f"plan must be a Plan, got {type(self.plan).__name__}")
        self.plan.check(self.arm)
        n = self.arm.n
        self.Kp = positive_number("Kp", self.Kp)
        self.Kd = positive_number("Kd", self.Kd)
        self.alpha = tuple(float(x) for x in checked_alpha(n, self.alpha))
        if self.switching not in SWITCHING_RULES:
            raise ParameterError(f"switching must be one of {SWITCHING_RULES}, got {self.switching!r}")
        nu = len(self.arm.active)
        if self.gain is None:
            K, self.design, self.design_note = design_stabilizer(self.arm, self.poles)
            self.K = np.ascontiguousarray(K, dtype=float)  # C-contiguous as a given gain: one kernel signature
        else:
            self.K = np.array(self.gain, dtype=float)
            if self.K.shape != (nu, 2 * n) or not np.all(np.isfinite(self.K)):
                raise ParameterError(f"gain must be a finite ({nu}, {2 * n}) array, got {self.gain!r}")
            self.design, self.design_note = "given", "the gain given"
        self.poles = default_poles(n) if self.poles is None else tuple(self.poles)
        self.terms = dynamics.terms(self.arm)
        self.qe = np.zeros(n)
        ends = (0.0,) * len(self.arm.passive) if self.passive_end is None else tuple(self.passive_end)
        if len(ends) != len(self.arm.passive) or not all(math.isfinite(float(x)) for x in ends):
            raise ParameterError(f"passive_end must be {len(self.arm.passive)} finite angles (one per passive joint)")
        for j, x in zip(self.arm.passive, ends):
            self.qe[j] = float(x)
        for j, tr in zip(self.plan.joints, self.plan.trajectories):
            self.qe[j] = tr.q2e
        self._plan = self.plan.table()
        self._alpha = np.array(self.alpha)
        self._out, self._v = np.zeros(nu), np.zeros(nu)
        self._work = np.zeros(kernels.work_shape(n))
        self._pwork = np.zeros(kernels.active_work_shape(n))

    @property
    def nu(self) -> int:
        return len(self.arm.active)

    def reset(self) -> None:
        """Forget the switch (start a new run in the tracking phase)."""
        self.switch = None

    @property
    def phase(self) -> int:
        return 0 if self.switch is None else 1

    def tracking_torque(self, t: float, z) -> np.ndarray:
        """The tracking torques (nu,) [N m] at time t [s] and state z, whatever the phase."""
        z = np.asarray(z, dtype=float)
        n = self.arm.n
        _tracking(self.terms, float(t), z[:n], z[n:], self._plan, self.Kp, self.Kd, self._out, self._v, self._work,
                  self._pwork)
        return self._out.copy()

    def balancing_torque(self, z) -> np.ndarray:
        """(19) ``tau = -K (z - z*)`` (nu,) [N m], z* the nearest upright equilibrium, whatever the phase."""
        z = np.asarray(z, dtype=float)
        n = self.arm.n
        _balancing(self.K, z[:n], z[n:], self._out)
        return self._out.copy()

    def in_box(self, z) -> bool:
        """Whether z is inside the switching box (13)."""
        z = np.asarray(z, dtype=float)
        n = self.arm.n
        return bool(_in_box(z[:n], z[n:], self.qe, self._alpha, self.switching == "rem"))

    def __call__(self, t: float, z) -> tuple[np.ndarray, int]:
        z = np.asarray(z, dtype=float)
        n = self.arm.n
        phase = _control(self.terms, float(t), z[:n], z[n:], self._plan, self.Kp, self.Kd, self.K, self.qe,
                         self._alpha, self.switching == "rem", self.phase, self._out, self._v, self._work, self._pwork)
        if phase and self.switch is None:
            self.switch = SwitchEvent(float(t), tuple(float(x) for x in z))
        return self._out.copy(), phase
