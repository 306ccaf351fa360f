"""The TVLQR variant of the paper's method: the planned swing-up (9) stabilized in the full state by a time-varying
LQR (TVLQR) on the partially feedback-linearized arm, then a balancing controller.

The paper tracks the planned elbow angle (9) with the PD law (16) and lets the passive shoulder follow; nothing
feeds the shoulder's state back until the switching box (13), so any model error moves the shoulder off its
planned path and (13) is never reached (with (26), link 1 one percent lighter is enough). This controller keeps
the plan and adds the missing feedback:

1. Plan (nominal model, offline): the paper's closed loop with (16) and (26) is integrated on the controller's
   nominal model (:func:`acrobot_mj.controllers.paper_reference.reference_swingup`) up to the time t_f where it enters (13).
   That gives the planned state z*(t) (the elbow follows (9)) and the planned elbow acceleration v*(t).
2. Swing-up, t < t_f: the elbow acceleration command ``v = v*(t) - K(t) (z - z*(t))`` (angle errors wrapped
   to [-pi, pi)) is made exact on the nominal model as in (16): ``tau = (v - g2(z)) / h2(z)``. With the input v
   the elbow is a double integrator and the shoulder obeys (1); K(t) = R^-1 B(t)' S(t) is the TVLQR of that
   system linearized along z*(t), S from the Riccati differential equation integrated backwards from
   the LQR cost-to-go at the upright (fixed-step RK4 on the plan's grid, :func:`riccati_sweep`). With K = (0, Kp, 0, Kd) this is exactly (16); the TVLQR adds feedback from
   the shoulder's error.
3. Balancing, t >= t_f: ``tau = -K_b (z - z*)``, z* the nearest upright, with K_b from LQR or the paper's pole
   placement (19).

The measurements behind the defaults, and what was tried and dropped, are in ``docs/research/log.md``. The
second robust variant, built on this one, is :mod:`acrobot_mj.controllers.adaptive`.

At the nominal model the closed loop follows the paper's (26) run (switch at t_f = 4.108 s, the same peak torque).
The switch is taken at the planned time t_f (latched, recorded in :attr:`TVLQRController.switch`), not by the box
(13): with a model error the state at t_f is near the upright but not inside the tight box.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from acrobot_mj._jit import jitable
from acrobot_mj.arm import paper_model
from acrobot_mj.arm.params import PAPER, AcrobotParams
from acrobot_mj.controllers import designs
from acrobot_mj.controllers.base import saturate
from acrobot_mj.controllers.paper import (PAPER_ALPHA, PAPER_KD, PAPER_KP, PAPER_POLES, HybridController, SwitchEvent,
                                          pfl_torque, pole_placement_torque, wrap_angle)
from acrobot_mj.controllers.paper_reference import reference_swingup
from acrobot_mj.controllers.trajectory import PAPER_26, Trajectory
from acrobot_mj.errors import ParameterError

__all__ = ["TVLQRController", "pfl_linearize", "BALANCERS", "tvlqr_kernel", "swing_up_kernel", "riccati_sweep"]

BALANCERS = ("lqr", "poles")
#: RK4 steps of the Riccati sweep per grid interval (:func:`riccati_sweep`): 4 gives the gains to 7e-10 relative of a
#: DOP853 solution at 1e-13 on the paper's plan (1 step: 1.4e-7; the adaptive solver at 1e-8 gave 1.5e-6)
RICCATI_SUBSTEPS = 4
_H = 1e-30  # complex-step size


def _pfl_derivative(z, v, params: AcrobotParams, shoulder_damping: float = 0.0):
    """State derivative (6) when the elbow torque makes q2ddot = v on the model ``params``: tau = (v - g2) / h2.

    With a shoulder damping b1 [N m s/rad] the elbow torque of :func:`acrobot_mj.controllers.paper.damped_pfl_torque` still
    makes q2ddot = v, and the shoulder row ``N11 q1ddot + N12 v + M1 + P1 + b1 q1dot = 0`` gains
    ``-b1 q1dot / N11`` (the elbow's damping is cancelled by that torque and does not appear)."""
    k = paper_model.coefficients(params)
    tau = pfl_torque(z[..., 0], z[..., 1], z[..., 2], z[..., 3], v, k)
    d = paper_model.state_derivative(z, tau, params)
    if shoulder_damping:
        d[..., 2] = d[..., 2] - shoulder_damping * z[..., 2] / paper_model.inertia_terms(z[..., 1], k)[0]
    return d


def pfl_linearize(params: AcrobotParams, z0, v0: float, shoulder_damping: float = 0.0):
    """(A, B) of the partially feedback-linearized arm (input v = q2ddot [rad/s^2]) at (z0, v0).

    Complex-step derivatives of :func:`acrobot_mj.arm.paper_model.state_derivative` composed with the exact elbow
    linearization, exact to rounding. Shapes (4, 4) and (4, 1); for states z0 (..., 4) and v0 (...), a batch:
    (..., 4, 4) and (..., 4, 1), in one pass of numpy. ``shoulder_damping`` [N m s/rad]: viscous damping of the
    passive shoulder in the arm (the elbow torque cancels the elbow's own damping, see
    :func:`acrobot_mj.controllers.paper.damped_pfl_torque`).
    """
    z0 = np.asarray(z0, dtype=float)
    v0 = np.asarray(v0, dtype=float)
    A = np.swapaxes(_pfl_derivative(z0[..., None, :] + 1j * _H * np.eye(4), v0[..., None] + 0j, params,
                                    shoulder_damping).imag / _H, -1, -2)
    B = (_pfl_derivative(z0 + 0j, v0 + 1j * _H, params, shoulder_damping).imag / _H)[..., None]
    return A, B


@jitable
def grid_point(t, t_f, dt, n):
    """``(i, w)``: the plan's grid interval i (0 ... n - 1) holding t [s] (clamped to [0, t_f]) and the weight w of
    its right end in the linear interpolation, ``t = (i + w) dt``."""
    x = min(max(t, 0.0), t_f) / dt
    i = min(int(x), n - 1)
    return i, x - i


@numba.njit(cache=True, error_model="numpy")
def _swing_up_torque(t, q1, q2, qd1, qd2, plan_z, plan_v, gains, t_f, dt, n, k):
    """:meth:`TVLQRController.swing_up_torque` compiled: the plan and the gain interpolated as in
    :meth:`TVLQRController.planned`, the same operations in the same order (the same numbers)."""
    i, w = grid_point(t, t_f, dt, n)
    z0, z1 = plan_z[i], plan_z[i + 1]
    K0, K1 = gains[i], gains[i + 1]
    zs = (z0[0] + w * (z1[0] - z0[0]), z0[1] + w * (z1[1] - z0[1]), z0[2] + w * (z1[2] - z0[2]),
          z0[3] + w * (z1[3] - z0[3]))
    K = (K0[0] + w * (K1[0] - K0[0]), K0[1] + w * (K1[1] - K0[1]), K0[2] + w * (K1[2] - K0[2]),
         K0[3] + w * (K1[3] - K0[3]))
    vs = plan_v[i] + w * (plan_v[i + 1] - plan_v[i])
    e1, e2 = wrap_angle(q1 - zs[0]), wrap_angle(q2 - zs[1])
    v = vs - (K[0] * e1 + K[1] * e2 + K[2] * (qd1 - zs[2]) + K[3] * (qd2 - zs[3]))
    return pfl_torque(q1, q2, qd1, qd2, v, k)


#: :meth:`TVLQRController.swing_up_torque` compiled (:func:`_swing_up_torque`), for other kernels to call
swing_up_kernel = _swing_up_torque


@jitable
def tvlqr_kernel(t, q1, q2, qd1, qd2, switched, plan_z, plan_v, gains, t_f, dt, n, k, Kb, limit):
    """:meth:`TVLQRController.__call__`: ``(tau [N m], phase)``, the TVLQR swing-up before t_f [s] unless
    ``switched``, else the balancer ``-Kb (z - z*)`` (Kb (4,)); clipped to +-limit (inf: none)."""
    if not switched and t < t_f:
        tau, phase = _swing_up_torque(t, q1, q2, qd1, qd2, plan_z, plan_v, gains, t_f, dt, n, k), 0
    else:
        tau, phase = pole_placement_torque(q1, q2, qd1, qd2, Kb[0], Kb[1], Kb[2], Kb[3]), 1
    return saturate(tau, limit), phase


@numba.njit(cache=True, error_model="numpy")
def _control(t, q1, q2, qd1, qd2, switched, plan_z, plan_v, gains, t_f, dt, n, k, Kb, limit):
    return tvlqr_kernel(t, q1, q2, qd1, qd2, switched, plan_z, plan_v, gains, t_f, dt, n, k, Kb, limit)


@jitable
def _riccati_rate(A, B, Q, r_inv, S, out):
    """``out = -dS/dt = A' S + S A - r_inv (S B)(B' S) + Q`` for 4x4 S and A, B (4, 1), Q (4,) the diagonal;
    every sum in index order (no BLAS, whose kernels sum in a CPU-dependent order)."""
    sb = np.zeros(4)
    for i in range(4):
        acc = 0.0
        for k in range(4):
            acc += S[i, k] * B[k, 0]
        sb[i] = acc
    for i in range(4):
        for j in range(4):
            acc = 0.0
            for k in range(4):
                acc += A[k, i] * S[k, j]
            for k in range(4):
                acc += S[i, k] * A[k, j]
            acc -= r_inv * sb[i] * sb[j]
            if i == j:
                acc += Q[i]
            out[i, j] = acc


@numba.njit(cache=True, error_model="numpy")
def riccati_sweep(A, B, Q, r_inv, S_f, dt, substeps):
    """S on the grid (n + 1, 4, 4): the Riccati differential equation ``-dS/dt = A' S + S A - r_inv S B B' S + Q``
    integrated backwards from ``S(t_n) = S_f`` by classic RK4, ``substeps`` steps per grid interval of dt [s], with
    A, B (n + 1, 4, 4) and (n + 1, 4, 1) linear in t between grid points. Fixed steps and index-order sums: the same
    numbers on every machine (an adaptive solver's step choice turns the last bits of a BLAS product into
    differences of its tolerance)."""
    n = A.shape[0] - 1
    out = np.empty((n + 1, 4, 4))
    out[n] = S_f
    S = S_f.copy()
    Ai, Bi, X = np.empty((4, 4)), np.empty((4, 1)), np.empty((4, 4))
    k1, k2, k3, k4 = np.empty((4, 4)), np.empty((4, 4)), np.empty((4, 4)), np.empty((4, 4))
    h = 1.0 / substeps  # the step as a fraction of the grid interval
    ht = dt / substeps  # and in time [s]: going back by ht adds ht * (-dS/dt)
    for i in range(n - 1, -1, -1):
        for m in range(substeps):
            s0 = 1.0 - m * h  # fraction through interval i at the substep's start, going backwards
            for stage in range(4):
                frac = s0 if stage == 0 else (s0 - 0.5 * h if stage < 3 else s0 - h)
                for a in range(4):
                    Bi[a, 0] = B[i, a, 0] + frac * (B[i + 1, a, 0] - B[i, a, 0])
                    for b in range(4):
                        Ai[a, b] = A[i, a, b] + frac * (A[i + 1, a, b] - A[i, a, b])
                if stage == 0:
                    _riccati_rate(Ai, Bi, Q, r_inv, S, k1)
                    for a in range(4):
                        for b in range(4):
                            X[a, b] = S[a, b] + 0.5 * ht * k1[a, b]
                elif stage == 1:
                    _riccati_rate(Ai, Bi, Q, r_inv, X, k2)
                    for a in range(4):
                        for b in range(4):
                            X[a, b] = S[a, b] + 0.5 * ht * k2[a, b]
                elif stage == 2:
                    _riccati_rate(Ai, Bi, Q, r_inv, X, k3)
                    for a in range(4):
                        for b in range(4):
                            X[a, b] = S[a, b] + ht * k3[a, b]
                else:
                    _riccati_rate(Ai, Bi, Q, r_inv, X, k4)
            for a in range(4):
                for b in range(4):
                    S[a, b] += ht / 6.0 * (k1[a, b] + 2.0 * k2[a, b] + 2.0 * k3[a, b] + k4[a, b])
        out[i] = S
    return out


def positive_value(name: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v) \
            or v <= 0:
        raise ParameterError(f"{name} must be a finite number > 0, got {v!r}")
    return float(v)


def diag_weights(name: str, q) -> np.ndarray:
    a = np.asarray(q, dtype=float)
    if a.shape != (4,) or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ParameterError(f"{name} must be 4 finite numbers > 0 (weights of q1, q2, q1dot, q2dot), got {q!r}")
    return a


@dataclass
class TVLQRController:
    """The paper's planned swing-up, stabilized by TVLQR on the feedback-linearized arm; then balancing.

    Args:
      trajectory: the planned elbow trajectory (9) (default (26)); the nominal closed loop with (16) must enter
        (13) within ``horizon``.
      params: the controller's nominal model (the simulated arm may differ).
      Kp, Kd, alpha: (16)'s gains [1/s^2, 1/s] and the box (13) that define the nominal plan and t_f.
      Q: TVLQR weights on the state error (q1, q2, q1dot, q2dot) [1/rad^2, 1/rad^2, s^2/rad^2, s^2/rad^2].
      R: TVLQR weight on the elbow acceleration command [s^4/rad^2].
      balance: "lqr" (continuous LQR of the upright with ``Q_balance``, ``R_balance`` on the torque) or "poles"
        (the paper's pole placement (19) with ``poles``).
      torque_limit: saturation of the elbow torque [N m], or None for none.
      grid_step: time step of the tabulated plan and gains [s] (linear interpolation in between).
      horizon: longest plan searched for the switch [s].

    Implements ``controller(t, z) -> (tau, phase)``, phase 0 swing-up, 1 balancing; ``reset()``.
    """

    trajectory: Trajectory = PAPER_26
    params: AcrobotParams = PAPER
    Kp: float = PAPER_KP
    Kd: float = PAPER_KD
    alpha: tuple = PAPER_ALPHA
    Q: tuple = (10.0, 10.0, 1.0, 1.0)
    R: float = 1e-2
    balance: str = "lqr"
    Q_balance: tuple = (10.0, 10.0, 1.0, 1.0)
    R_balance: float = 1.0
    poles: tuple = PAPER_POLES
    torque_limit: float | None = None
    grid_step: float = 1e-3
    horizon: float = 10.0
    switch: SwitchEvent | None = field(default=None, init=False)

    phases = ("swing-up", "balancing")

    def __post_init__(self) -> None:
        if self.balance not in BALANCERS:
            raise ParameterError(f"balance must be one of {BALANCERS}, got {self.balance!r}")
        self.R = positive_value("R", self.R)
        self.R_balance = positive_value("R_balance", self.R_balance)
        self.grid_step = positive_value("grid_step", self.grid_step)
        if self.torque_limit is not None:
            self.torque_limit = positive_value("torque_limit", self.torque_limit)
        Q, Qb = diag_weights("Q", self.Q), diag_weights("Q_balance", self.Q_balance)
        self.Q, self.Q_balance = tuple(Q), tuple(Qb)
        paper = HybridController(self.trajectory, params=self.params, Kp=self.Kp, Kd=self.Kd, alpha=self.alpha,
                                 poles=self.poles)
        plan = reference_swingup(paper, params=self.params, t_end=self.horizon, rtol=1e-10, atol=1e-10)
        if plan.switch_time is None:
            tr = self.trajectory
            raise ParameterError(f"the plan (p1, p2, p3) = ({tr.p1:g}, {tr.p2:g}, {tr.p3:g}) does not reach the box"
                                 f" (13) within {self.horizon:g} s at the nominal model of this arm; give a"
                                 " trajectory of the elbow that does (in a controller spec: plan=FILE.json, e.g."
                                 " robust:plan=FILE.json; the paper's (26) does on the paper's arm)")
        t_f = float(plan.switch_time)
        n = max(2, int(math.ceil(t_f / self.grid_step)))
        tg = np.linspace(0.0, t_f, n + 1)
        zg = plan(tg)
        tau = np.array([paper.tracking_torque(t, z) for t, z in zip(tg, zg)])
        vg = np.ascontiguousarray(paper_model.qacc(zg, tau, self.params)[:, 1])  # C-contiguous: one kernel signature
        A, B = pfl_linearize(self.params, zg, vg)  # along the plan, (n + 1, 4, 4) and (n + 1, 4, 1)
        Qm, r_inv = np.diag(Q), 1.0 / self.R
        A0, B0 = pfl_linearize(self.params, np.zeros(4), 0.0)
        _, S_f, _ = designs.lqr(A0, B0, Qm, np.array([[self.R]]))
        dt = tg[1] - tg[0]

        S = riccati_sweep(A, B, np.asarray(Q, dtype=float), r_inv, np.ascontiguousarray(S_f, dtype=float), dt,
                          RICCATI_SUBSTEPS)
        self.gains = r_inv * np.einsum("kji,kjl->kl", B, S)  # K(t) on the grid, shape (n + 1, 4)
        if self.balance == "lqr":
            Ab, Bb = paper_model.linearize(self.params)
            Kb, _, _ = designs.lqr(Ab, Bb, np.diag(Qb), np.array([[self.R_balance]]))
            self.K_balance = np.asarray(Kb, dtype=float).ravel()
        else:
            self.K_balance = paper.K
        self.t_f, self.plan_t, self.plan_z, self.plan_v = t_f, tg, zg, vg
        self._dt, self._n = dt, n
        self._k = paper_model.coefficients(self.params)
        self._Kb = tuple(float(x) for x in self.K_balance)

    def reset(self) -> None:
        """Forget the switch (a new run starts in the swing-up)."""
        self.switch = None

    def planned(self, t: float):
        """Planned state z*(t) [rad, rad/s], elbow acceleration v*(t) [rad/s^2] and gain K(t) (interpolated)."""
        i, w = grid_point(t, self.t_f, self._dt, self._n)
        z, v, K = self.plan_z, self.plan_v, self.gains
        return z[i] + w * (z[i + 1] - z[i]), v[i] + w * (v[i + 1] - v[i]), K[i] + w * (K[i + 1] - K[i])

    def swing_up_torque(self, t: float, z) -> float:
        """``tau = (v - g2) / h2`` with ``v = v*(t) - K(t) (z - z*(t))`` on the nominal model [N m]."""
        return _swing_up_torque(float(t), float(z[0]), float(z[1]), float(z[2]), float(z[3]), self.plan_z,
                                self.plan_v, self.gains, self.t_f, self._dt, self._n, self._k)

    def balancing_torque(self, z) -> float:
        """``tau = -K_b (z - z*)``, z* the nearest upright equilibrium [N m]."""
        K = self._Kb
        return float(pole_placement_torque(z[0], z[1], z[2], z[3], K[0], K[1], K[2], K[3]))

    def __call__(self, t: float, z) -> tuple[float, int]:
        """Torque [N m] and phase at time t [s] and measured state z."""
        tau, phase = _control(float(t), float(z[0]), float(z[1]), float(z[2]), float(z[3]), self.switch is not None,
                              self.plan_z, self.plan_v, self.gains, self.t_f, self._dt, self._n, self._k, self._Kb,
                              self.limit)
        if phase and self.switch is None:
            self.switch = SwitchEvent(float(t), tuple(float(x) for x in z))
        return tau, phase

    @property
    def limit(self) -> float:
        """The torque limit [N m], inf for none."""
        return math.inf if self.torque_limit is None else self.torque_limit
