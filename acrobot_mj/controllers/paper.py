"""The paper's controllers: PD tracking (16), pole-placement stabilizer (19)-(25), switching rule (13).

Every controller in acrobot-mj is a callable ``controller(t, z) -> (tau, phase)`` with a ``reset()`` method:
``t`` [s], ``z = (q1, q2, q1dot, q2dot)`` [rad, rad/s] in the paper's convention (q = 0 upright), ``tau`` the
elbow torque [N m] and ``phase`` an int index into ``controller.phases``. The same object is usable as a plain
function and as MuJoCo's control callback (:func:`acrobot_mj.sim.runner.installed`).

Angles near the upright target are wrapped: the stabilizer acts on the error to the nearest upright
equilibrium ``(2 n1 pi, 2 n2 pi, 0, 0)``; the switching rule uses MATLAB's ``rem`` as the paper prints it
(``rem(a, b)`` has the sign of a, so ``rem(2 pi - 0.01, 2 pi) = 2 pi - 0.01``), or a symmetric wrap on request.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from acrobot_mj.arm import paper_model, dynamics as arm_dynamics
from acrobot_mj._jit import jitable
from acrobot_mj.errors import ParameterError, positive_number, positive_vector
from acrobot_mj.arm.params import PAPER, AcrobotParams
from acrobot_mj.controllers.base import (MAX_POLE, MIN_POLE, PAPER_ALPHA, PAPER_KD, PAPER_KP, PAPER_POLES,
                                        SWITCHING_RULES, TWO_PI, SwitchEvent, place_gain, rem, validate_poles,
                                        wrap_angle)
from acrobot_mj.controllers.planned import Plan, PlannedController
from acrobot_mj.controllers.trajectory import PAPER_26, Trajectory
from acrobot_mj.arm.description import Arm

__all__ = [
    "PAPER_POLES",
    "PAPER_ALPHA",
    "PAPER_KP",
    "PAPER_KD",
    "TWO_PI",
    "wrap_angle",
    "rem",
    "validate_poles",
    "stabilizer_gain",
    "place_gain",
    "closed_loop_eigenvalues",
    "pd_tracking_torque",
    "pfl_torque",
    "damped_pfl_torque",
    "pole_placement_torque",
    "box_errors",
    "in_box",
    "SwitchEvent",
    "HybridController",
]



@jitable
def pfl_torque(q1, q2, qd1, qd2, v, k):
    """The elbow torque that makes ``q2ddot = v`` [rad/s^2] on the model with coefficients k (collocated partial
    feedback linearization, the structure of (16)): ``tau = (v - g2(z)) / h2(z)`` [N m]; broadcasts.

    h2 = N11 / det N > 0 for every q, so there is no singularity.
    """
    _, g2, _, h2 = paper_model.drift_input_terms(q1, q2, qd1, qd2, k)
    return (v - g2) / h2


@jitable
def damped_pfl_torque(q1, q2, qd1, qd2, v, k, b1, b2):
    """:func:`pfl_torque` for an arm whose joints also have viscous damping b1, b2 [N m s/rad] (MuJoCo's
    ``damping``: torques ``-b qdot``): the elbow torque that makes ``q2ddot = v`` exactly on that arm [N m].

    From the rows of ``N qddot + M + P + b qdot = (0, tau)`` with ``q2ddot = v``: the shoulder row gives
    ``q1ddot = -(N12 v + M1 + P1 + b1 q1dot) / N11`` and the elbow row ``tau = N12 q1ddot + N22 v + M2 + P2 +
    b2 q2dot``, i.e. the undamped torque plus ``-(N12 / N11) b1 q1dot + b2 q2dot``. Broadcasts.
    """
    n11, n12, _ = paper_model.inertia_terms(q2, k)
    return pfl_torque(q1, q2, qd1, qd2, v, k) - n12 / n11 * b1 * qd1 + b2 * qd2


@jitable
def pd_tracking_torque(q1, q2, qd1, qd2, ref, ref_d, ref_dd, Kp, Kd, k):
    """(16): ``tau = -(g2 + Kp e - q2bar_dd + Kd e_dot) / h2`` [N m], ``e = q2 - q2bar``; k: model coefficients.

    With this torque the elbow obeys ``e_dd = -Kp e - Kd e_dot`` exactly when the model is exact. It is
    :func:`pfl_torque` with ``v = q2bar_dd - Kp e - Kd e_dot``, kept in the paper's printed order of operations:
    calling pfl_torque changes the last bit of a quarter of the torques, and with it the committed runs.
    """
    _, g2, _, h2 = paper_model.drift_input_terms(q1, q2, qd1, qd2, k)
    return -(g2 + Kp * (q2 - ref) - ref_dd + Kd * (qd2 - ref_d)) / h2


@jitable
def pole_placement_torque(q1, q2, qd1, qd2, K0, K1, K2, K3):
    """(19): ``tau = -K (z - z*)`` [N m], z* the nearest upright equilibrium (2 n1 pi, 2 n2 pi, 0, 0)."""
    return -(K0 * wrap_angle(q1) + K1 * wrap_angle(q2) + K2 * qd1 + K3 * qd2)


@jitable
def box_errors(q1, q2, q1e, q2e, use_rem):
    """The folded angle errors of (13) [rad]: MATLAB ``rem(q - qe, 2 pi)`` (use_rem) or wrapped to [-pi, pi)."""
    if use_rem:
        return np.fmod(q1 - q1e, TWO_PI), np.fmod(q2 - q2e, TWO_PI)
    return wrap_angle(q1 - q1e), wrap_angle(q2 - q2e)


@jitable
def in_box(q1, q2, qd1, qd2, q1e, q2e, a0, a1, a2, a3, use_rem):
    """(13): the switching box; angles folded by :func:`box_errors` (MATLAB ``rem`` or wrapped to [-pi, pi))."""
    e1, e2 = box_errors(q1, q2, q1e, q2e, use_rem)
    return (np.abs(e1) <= a0) & (np.abs(e2) <= a1) & (np.abs(qd1) <= a2) & (np.abs(qd2) <= a3)


def stabilizer_gain(params: AcrobotParams = PAPER, poles=PAPER_POLES) -> np.ndarray:
    """(19)-(20): the gain K (shape (4,)) [N m/rad, N m s/rad] with eig(A - B K) = poles.

    A, B are the n-link model's linearization (:func:`acrobot_mj.arm.dynamics.linearize`, which equals the
    paper's (18) to round-off) at the upward target; K is python-control's ``place`` (the counterpart of MATLAB's
    PLACE the paper uses). For :data:`~acrobot_mj.arm.params.PAPER` and :data:`PAPER_POLES` this is (25) to
    every printed digit.
    """
    A, B = _linearization(params)
    try:
        return place_gain(A, B, poles)
    except ParameterError as exc:
        if params == PAPER:
            raise
        ours, theirs = params.as_dict(), PAPER.as_dict()
        changed = [k for k in ours if ours[k] != theirs[k]]
        import control

        c = np.linalg.cond(control.ctrb(A, B))
        why = str(exc).split("; choose poles")[0]
        raise ParameterError(
            f"the stabilizer (19) cannot be designed for this arm ({', '.join(f'{k} = {ours[k]:g}' for k in changed)};"
            f" (21) has {', '.join(f'{k} = {theirs[k]:g}' for k in changed)}): its upright linearization (18) has a"
            f" controllability matrix of condition number {c:.1e}, and {why}") from None


def _linearization(params: AcrobotParams):
    """(18) of ``params`` from the n-link model: (A (4, 4), B (4, 1))."""
    return arm_dynamics.linearize(Arm.from_params(params))


def closed_loop_eigenvalues(params: AcrobotParams, K) -> np.ndarray:
    """Eigenvalues of ``A - B K`` (sorted by real part)."""
    A, B = _linearization(params)
    ev = np.linalg.eigvals(A - B @ np.asarray(K, dtype=float).reshape(1, 4))
    return ev[np.argsort(ev.real)]


@dataclass
class HybridController:
    """The paper's method: track the planned elbow trajectory with (16) until (13) holds, then stabilize with (19).

    The two-link case of :class:`acrobot_mj.controllers.planned.PlannedController` (which it runs, as
    :attr:`planned`): the same kernels on the n-link model at n = 2, the same compiled callback.

    Args:
      trajectory: the planned trajectory (9) (default the paper's working choice (26)).
      params: the arm the controller is designed for (its g2, h2 and A, B); :func:`acrobot_mj.sim.runner.simulate`
        simulates this arm unless asked for a model error.
      Kp, Kd: PD gains of (16) [1/s^2, 1/s], > 0.
      alpha: half-widths of the box (13) [rad, rad, rad/s, rad/s], > 0.
      poles: closed-loop poles for (19).
      q1e: end angle of the passive link [rad] used in (13) (0: the paper's runs end at q1 = 0).
      switching: "rem" (the paper's (13), MATLAB rem) or "wrap" (distance to the nearest 2 n pi).

    The switch is latched: it happens once, at the first call whose state satisfies (13), and is recorded in
    :attr:`switch`. Under MuJoCo's RK4 the controller is called at every stage, so the switch can occur at a
    stage time (``t + h/2`` or ``t + h``) -- the finest time resolution the integrator offers.
    """

    trajectory: Trajectory = PAPER_26
    params: AcrobotParams = PAPER
    Kp: float = PAPER_KP
    Kd: float = PAPER_KD
    alpha: tuple = PAPER_ALPHA
    poles: tuple = PAPER_POLES
    q1e: float = 0.0
    switching: str = "rem"

    phases = ("tracking", "balancing")

    def __post_init__(self) -> None:
        if not isinstance(self.trajectory, Trajectory):
            raise ParameterError(f"trajectory must be a Trajectory, got {type(self.trajectory).__name__}")
        if not isinstance(self.params, AcrobotParams):
            raise ParameterError(f"params must be an AcrobotParams, got {type(self.params).__name__}")
        self.Kp = positive_number("Kp", self.Kp)
        self.Kd = positive_number("Kd", self.Kd)
        self.alpha = positive_vector("alpha", self.alpha, 4, "q1, q2, q1dot, q2dot")
        if self.switching not in SWITCHING_RULES:
            raise ParameterError(f"switching must be one of {SWITCHING_RULES}, got {self.switching!r}")
        self.q1e = float(self.q1e)
        self.K = stabilizer_gain(self.params, self.poles)  # the paper's design, with its error messages
        self.planned = PlannedController(Arm.from_params(self.params), Plan((self.trajectory,), (1,)), Kp=self.Kp,
                                         Kd=self.Kd, alpha=self.alpha, poles=self.poles, switching=self.switching,
                                         gain=self.K.reshape(1, 4), passive_end=(self.q1e,))

    @property
    def switch(self) -> SwitchEvent | None:
        """The latched switch (time and state at which (13) first held), or None."""
        return self.planned.switch

    @switch.setter
    def switch(self, value: SwitchEvent | None) -> None:
        self.planned.switch = value

    # -- the pieces -------------------------------------------------------------------------------------------

    def tracking_torque(self, t: float, z) -> float:
        """(16) at time t [s] and state z [N m]: the elbow torque that makes ``q2ddot = q2bar_dd - Kp e - Kd e_dot``
        exactly on the model (``e = q2 - q2bar``)."""
        return float(self.planned.tracking_torque(t, z)[0])

    def balancing_torque(self, z) -> float:
        """(19): ``tau = -K (z - z*)`` with z* the nearest upright equilibrium (2 n1 pi, 2 n2 pi, 0, 0) [N m]."""
        return float(self.planned.balancing_torque(z)[0])

    def in_switch_box(self, z) -> bool:
        """(13): |rem(q1 - q1e, 2 pi)| <= a1, |rem(q2 - q2e, 2 pi)| <= a2, |q1dot| <= a3, |q2dot| <= a4."""
        return self.planned.in_box(z)

    # -- the controller interface ----------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget the switch (start a new run in the tracking phase)."""
        self.planned.reset()

    @property
    def phase(self) -> int:
        """Current phase: 0 tracking, 1 balancing."""
        return self.planned.phase

    def __call__(self, t: float, z) -> tuple[float, int]:
        """Torque [N m] and phase at time t [s] and state z; latches the switch when (13) first holds."""
        tau, phase = self.planned(t, z)
        return float(tau[0]), phase
