"""robust2: the TVLQR swing-up along the paper's plan (:class:`acrobot_mj.controllers.tvlqr.TVLQRController`) fed
by a state estimator, with a balancer on the partially feedback-linearized arm redesigned on the model identified
during the run (:class:`ModelIdentifier`), and an energy-based recovery.

The measurements behind the defaults, and what was tried and dropped, are in ``docs/research/log.md``.
"""

from __future__ import annotations

import math
from collections import deque
from itertools import islice
from dataclasses import dataclass, field

import numba
import numpy as np

from acrobot_mj._jit import jitable
from acrobot_mj.arm import paper_model as dynamics
from acrobot_mj.arm.params import PAPER, AcrobotParams
from acrobot_mj.controllers.paper import (PAPER_POLES, SwitchEvent, damped_pfl_torque, place_gain,
                                          pole_placement_torque, validate_poles, wrap_angle)
from acrobot_mj.controllers.tvlqr import TVLQRController, diag_weights, positive_value, pfl_linearize
from acrobot_mj.errors import ParameterError
from acrobot_mj.controllers.energy import SpongController

__all__ = ["RobustController", "StateEstimator", "ModelIdentifier", "Identification", "regressor",
           "critical_shoulder_damping", "ROBUST_BALANCERS"]

#: balancers of :class:`RobustController`: pole placement on the feedback-linearized arm, or the torque LQR
ROBUST_BALANCERS = ("pfl", "lqr")


def critical_shoulder_damping(params: AcrobotParams = PAPER) -> tuple[float, float]:
    """``(beta, s)``: the viscous shoulder damping beta [N m s/rad] at which the upright can be stabilized by no
    controller of the elbow, and the unstable mode s [1/s] that it leaves.

    Linearized at the upright, the shoulder row of (1) with damping beta reads
    ``N11 s^2 q1 + beta s q1 - (d1 + d2) q1 = (d2 - N12 s^2) q2``: the elbow acts on the shoulder through a
    transfer function with the zero ``s = sqrt(d2 / N12)`` in the right half plane, and the falling shoulder has
    the unstable pole ``p(beta)``, the positive root of ``N11 p^2 + beta p - (d1 + d2)``. Where the two meet,
    ``beta = (d1 + d2 - N11 s^2) / s``, the unstable mode is uncontrollable from the elbow (PBH rank test on
    :func:`pfl_linearize`): every gain leaves it in place, and no single gain is stable on both sides of it
    (the sign of the elbow's gain has to flip). Coulomb friction on the shoulder acts like a damping that takes
    every value as the shoulder velocity goes through zero, which is why no linear balancer removes the
    limit cycle it causes. For the paper's (21): beta = 2.38 N m s/rad, s = 2.05 1/s.
    """
    k = dynamics.coefficients(params)
    n11, n12, _ = dynamics.inertia_terms(0.0, k)
    s = math.sqrt(k.d2 / n12)
    return float((k.d1 + k.d2 - n11 * s * s) / s), float(s)


@jitable
def _accel(z, tau, k):
    """Nominal joint accelerations ``qddot = g + h tau`` (6)-(8) [rad/s^2] at state z under elbow torque tau [N m]."""
    g1, g2, h1, h2 = dynamics.drift_input_terms(z[0], z[1], z[2], z[3], k)
    return g1 + h1 * tau, g2 + h2 * tau


@jitable
def _rk4_step(z, tau, h, k):
    """One RK4 step of length h [s] of the nominal arm (6) under a constant elbow torque tau [N m]; z a 4-tuple."""
    a1, a2 = _accel(z, tau, k)
    k1 = (z[2], z[3], a1, a2)
    x = (z[0] + 0.5 * h * k1[0], z[1] + 0.5 * h * k1[1], z[2] + 0.5 * h * k1[2], z[3] + 0.5 * h * k1[3])
    a1, a2 = _accel(x, tau, k)
    k2 = (x[2], x[3], a1, a2)
    x = (z[0] + 0.5 * h * k2[0], z[1] + 0.5 * h * k2[1], z[2] + 0.5 * h * k2[2], z[3] + 0.5 * h * k2[3])
    a1, a2 = _accel(x, tau, k)
    k3 = (x[2], x[3], a1, a2)
    x = (z[0] + h * k3[0], z[1] + h * k3[1], z[2] + h * k3[2], z[3] + h * k3[3])
    a1, a2 = _accel(x, tau, k)
    k4 = (x[2], x[3], a1, a2)
    c = h / 6.0
    return (z[0] + c * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]), z[1] + c * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
            z[2] + c * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]), z[3] + c * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]))


@numba.njit(cache=True, error_model="numpy")
def _predict(z0, z1, z2, z3, taus, h, k):
    """The state z after one :func:`_rk4_step` of h [s] under each torque of ``taus`` [N m] in turn."""
    z = (z0, z1, z2, z3)
    for tau in taus:
        z = _rk4_step(z, tau, h, k)
    return z


@numba.njit(cache=True, error_model="numpy")
def _nominal_rate(z0, z1, z2, z3, tau, k):
    """``(q1dot, q2dot, q1ddot, q2ddot)``: the state's rate on the nominal model under the torque tau [N m]."""
    a1, a2 = _accel((z0, z1, z2, z3), tau, k)
    return z2, z3, a1, a2


@numba.njit(cache=True, error_model="numpy")
def _balancing_torque(q1, q2, qd1, qd2, K0, K1, K2, K3, pfl, k, b1, b2):
    """:meth:`RobustController.balancing_torque` compiled (the same operations)."""
    u = pole_placement_torque(q1, q2, qd1, qd2, K0, K1, K2, K3)
    if not pfl:
        return u
    return damped_pfl_torque(q1, q2, qd1, qd2, u, k, b1, b2)


@dataclass
class StateEstimator:
    """Estimates the current state from delayed measurements with noisy velocities, on the nominal model.

    Called once per physics step (:meth:`update`) with the measured state and the step length. Three parts:

    1. Velocities from the measured angles (which carry no noise): the measured angle increment over one step plus
       the nominal model's acceleration, ``qdot_k = (q_k - q_{k-1}) / h + (h / 2) qddot(z_{k-1}, tau)``, exact to
       O(h^2) for a smooth motion; ``velocity_weight`` in [0, 1] blends in the measured velocity (0: none).
    2. The measurement delay, in whole steps: the arm starts at rest and the controller's first torque moves it at
       once, so the first measurement whose angles differ from the initial ones arrives ``delay + 1`` steps in.
       Until then the measured state has not changed and the estimate is the nominal open-loop prediction.
       Capped at ``max_delay_steps``.
    3. Delay compensation: the (delayed) estimate is integrated forward over the delay with the nominal model
       (RK4, one step per physics step) under the torques the controller commanded in those steps.

    Attributes after each update: ``z`` the estimate of the current state [rad, rad/s], ``delay_steps`` the
    detected delay (None until detected).
    """

    params: AcrobotParams = PAPER
    velocity_weight: float = 0.0
    max_delay_steps: int = 40
    move_tol: float = 1e-12  # smallest angle change [rad] that counts as motion

    def __post_init__(self) -> None:
        self._k = dynamics.coefficients(self.params)
        self.reset()

    def reset(self) -> None:
        """Forget every measurement and torque."""
        self.z = None
        self.delay_steps = None
        self._first = None  # the first measurement
        self._last_q = None  # previous measured angles
        self._delayed = None  # estimate at the measurement's (delayed) time
        self._torques: list = []  # commanded torque of each step so far [N m]
        self._steps = 0

    def record_torque(self, tau: float) -> None:
        """The torque [N m] commanded for the current step (call once per step, after :meth:`update`)."""
        self._torques.append(float(tau))
        del self._torques[:-(self.max_delay_steps + 2)]

    def _torque_at(self, back: int) -> float:
        """The torque commanded ``back`` steps before the current one (0 before the first)."""
        t = self._torques
        return t[-back] if 0 < back <= len(t) else 0.0

    def update(self, zm, h: float) -> tuple:
        """Fold in the measurement zm of this step (step length h [s]); returns the current-state estimate."""
        zm = tuple(float(x) for x in zm)
        k = self._steps
        self._steps += 1
        if self._first is None:
            self._first = zm
            self._last_q = zm[:2]
            self._delayed = zm
            self.z = zm
            return zm
        if self.delay_steps is None:
            moved = max(abs(zm[0] - self._first[0]), abs(zm[1] - self._first[1])) > self.move_tol
            if moved:
                self.delay_steps = min(k - 1, self.max_delay_steps)
            elif k > self.max_delay_steps:
                self.delay_steps = self.max_delay_steps
        d = k if self.delay_steps is None else self.delay_steps
        if self.delay_steps is None:
            # nothing has arrived yet: the nominal prediction from the first measurement
            self.z = _predict(*self.z, np.array([self._torque_at(1)]), h, self._k)
            self._last_q = zm[:2]
            return self.z
        # the delayed estimate: velocities from the angle increment (the torque that acted: d + 1 steps back)
        tau_prev = self._torque_at(d + 1)
        a1, a2 = _nominal_rate(*self._delayed, tau_prev, self._k)[2:]
        dq1, dq2 = wrap_angle(zm[0] - self._last_q[0]), wrap_angle(zm[1] - self._last_q[1])
        v1, v2 = dq1 / h + 0.5 * h * a1, dq2 / h + 0.5 * h * a2
        w = self.velocity_weight
        if w:
            v1, v2 = (1 - w) * v1 + w * zm[2], (1 - w) * v2 + w * zm[3]
        self._delayed = (zm[0], zm[1], v1, v2)
        self._last_q = zm[:2]
        z = self._delayed
        if d:  # forward over the delay under the torques commanded d, ..., 1 steps back
            t = self._torques
            z = _predict(*z, np.array([0.0] * (d - len(t)) + t[-d:]), h, self._k)
        self.z = z
        return z


_UNIT = tuple(dynamics.Coefficients(*row) for row in np.eye(5))  # one lumped coefficient at a time


def regressor(q1, q2, qd1, qd2, qdd1, qdd2):
    """The equations of motion written linear in the unknowns: ``Y x = (0, tau)`` [N m].

    x = (a, b, c, d1, d2, b1, c1, b2, c2): the lumped coefficients of :class:`acrobot_mj.arm.paper_model.Coefficients`
    and the joints' viscous damping [N m s/rad] and Coulomb friction [N m] (MuJoCo's ``damping`` and
    ``frictionloss``: ``N qddot + M + P + b qdot + c sign(qdot) = (0, tau)``). The columns of the coefficients are
    (3)-(5) evaluated with one coefficient set to 1 and the others to 0 (the equations are linear in them), so the
    formulas are not written twice. Arguments broadcast; returns ``(Y1, Y2)``, the shoulder's and the elbow's
    rows, each of shape ``(..., 9)``.
    """
    cols1, cols2 = [], []
    for k in _UNIT:
        n11, n12, n22 = dynamics.inertia_terms(q2, k)
        m1, m2 = dynamics.coriolis_terms(q2, qd1, qd2, k)
        p1, p2 = dynamics.gravity_terms(q1, q2, k)
        cols1.append(n11 * qdd1 + n12 * qdd2 + m1 + p1)
        cols2.append(n12 * qdd1 + n22 * qdd2 + m2 + p2)
    zero = 0.0 * (q1 + qd1 + qdd1)
    cols1 += [qd1 + zero, np.sign(qd1) + zero, zero, zero]
    cols2 += [zero, zero, qd2 + zero, np.sign(qd2) + zero]
    return np.stack(np.broadcast_arrays(*cols1), -1), np.stack(np.broadcast_arrays(*cols2), -1)


@dataclass(frozen=True)
class Identification:
    """Result of :meth:`ModelIdentifier.solve`.

    Attributes:
      coefficients: identified (a, b, c, d1, d2) as :class:`acrobot_mj.arm.paper_model.Coefficients`.
      damping, friction: identified (b1, b2) [N m s/rad] and (c1, c2) [N m].
      residual, nominal_residual: RMS equation error [N m] of the fit and of the nominal model (no damping, no
        friction) on the same samples.
      samples: number of samples used.
      accepted: the fit is physically valid (positive-definite inertia, positive gravity moments), its RMS
        error is at most the nominal model's divided by ``improvement``, and the nominal model's RMS error is above
        the identifier's ``floor`` (below it the nominal model explains the motion to the accuracy of the
        difference formulas and is kept).
    """

    coefficients: dynamics.Coefficients
    damping: tuple
    friction: tuple
    residual: float
    nominal_residual: float
    samples: int
    accepted: bool


@dataclass
class ModelIdentifier:
    """Least-squares identification of the arm from its measured motion (:func:`regressor`).

    Fed once per physics step with the measured angles (exact in the benchmark; the velocities and accelerations
    are central differences of three consecutive samples, O(h^2) at a constant step; the velocity is first order
    when the steps differ) and the elbow torque that acted at that
    sample. Samples where the torque jumps (a mode switch, a saturation) break the difference formulas; they are
    removed by one trimming pass (equation errors above ``trim`` times the median absolute error are dropped)
    before the final fit.

    Args:
      params: the nominal model the fit is compared with.
      improvement: a fit is accepted when its RMS error is below the nominal model's divided by this (> 1).
      min_samples: fewest samples for a fit (an integer >= 9, the number of unknowns); max_samples: the most
        recent samples kept (an integer >= min_samples).
      trim: the trimming threshold (> 1).
      floor: RMS equation error [N m] of the nominal model below which no fit is accepted (> 0; the difference
        formulas' own error on an exact model is about 1e-3 N m at a 2 ms step).
    """

    params: AcrobotParams = PAPER
    improvement: float = 4.0
    min_samples: int = 200
    max_samples: int = 20000
    trim: float = 10.0
    floor: float = 1e-2

    def __post_init__(self) -> None:
        if not isinstance(self.params, AcrobotParams):
            raise ParameterError(f"params must be an AcrobotParams, got {type(self.params).__name__}")
        for name in ("improvement", "trim"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 1.0 or not math.isfinite(v):
                raise ParameterError(f"{name} must be a finite number > 1, got {v!r}")
        if isinstance(self.floor, bool) or not isinstance(self.floor, (int, float)) or not self.floor > 0.0 \
                or not math.isfinite(self.floor):
            raise ParameterError(f"floor must be a finite number > 0, got {self.floor!r}")
        for name, lo in (("min_samples", 9), ("max_samples", self.min_samples)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ParameterError(f"{name} must be an integer >= {lo}, got {v!r}")
        self._nominal = np.array(list(dynamics.coefficients(self.params)) + [0.0] * 4)
        self.reset()

    def reset(self) -> None:
        """Forget every sample."""
        n = self.max_samples + 2  # the most recent samples and their two neighbours
        self._q: deque = deque(maxlen=n)  # measured angles per sample
        self._tau: deque = deque(maxlen=n)  # the torque that acted at each sample [N m]
        self._h: deque = deque(maxlen=n)  # time since the previous sample [s]
        self._seg: deque = deque(maxlen=n)  # segment number of each sample (a window never straddles two)
        self._segment = 0
        self._added = 0  # samples added so far
        self._usable = 0  # of those, samples with both neighbours in the same segment
        # the regressor rows of the samples so far (while none has left the window), and their normal equations
        self._done = 1  # rows are stored for the samples before this one (counted from the first)
        self._Y = np.empty((0, 2, 9))  # (shoulder row, elbow row) of each stored sample
        self._T = np.empty(0)  # the torque of each stored sample [N m]
        self._n = 0  # stored samples
        self._G = np.zeros((9, 9))  # sum of Y1 Y1' + Y2 Y2' over the stored samples
        self._b = np.zeros(9)  # sum of Y2 tau

    def gap(self) -> None:
        """The next sample does not follow the previous one (samples were left out in between)."""
        self._segment += 1

    @property
    def samples(self) -> int:
        """Samples with both neighbours known in the same segment (usable in a fit)."""
        if self._added <= self._seg.maxlen:
            return self._usable
        g = np.array(self._seg)
        return int(np.count_nonzero(g[:-2] == g[2:]))

    def add(self, q, h: float, tau: float) -> None:
        """The angles q (q1, q2) [rad], sampled h [s] after the previous ones, and the torque [N m] that acted at
        that sample."""
        if len(self._seg) >= 2 and self._seg[-2] == self._segment:  # the previous sample now has both neighbours
            self._usable += 1
        self._q.append((float(q[0]), float(q[1])))
        self._tau.append(float(tau))
        self._h.append(float(h))
        self._seg.append(self._segment)
        self._added += 1

    def _rows(self, start: int = 0):
        """Regressor rows ``(Y1, Y2, tau)`` of the usable samples from the ``start``-th sample kept on (counted
        from 0: the rows of samples start + 1, ... that have both neighbours)."""
        if start:
            q, h = (np.array(list(islice(d, start, None))) for d in (self._q, self._h))
            tau, g = (np.array(list(islice(d, start, None))) for d in (self._tau, self._seg))
        else:
            q, h, tau, g = np.array(self._q), np.array(self._h), np.array(self._tau), np.array(self._seg)
        d = wrap_angle(q[1:] - q[:-1])  # wrapped increments
        h0, h1 = h[1:-1, None], h[2:, None]
        qd = (d[:-1] + d[1:]) / (h0 + h1)
        qdd = 2.0 * (d[1:] / h1 - d[:-1] / h0) / (h0 + h1)
        qm = q[1:-1]
        Y1, Y2 = regressor(qm[:, 0], qm[:, 1], qd[:, 0], qd[:, 1], qdd[:, 0], qdd[:, 1])
        ok = g[:-2] == g[2:]
        return Y1[ok], Y2[ok], tau[1:-1][ok]

    def _stored(self) -> bool:
        """Bring the stored rows and their normal equations up to date with the samples added since the last call
        (only the new rows are computed); False once samples have left the window (then nothing is stored)."""
        if self._added > self._q.maxlen:
            return False
        if self._added - 1 > self._done:
            Y1, Y2, tau = self._rows(self._done - 1)
            self._done = self._added - 1
            n, k = self._n, len(tau)
            if n + k > len(self._T):  # grow the stores geometrically
                cap = max(2 * len(self._T), n + k, 256)
                self._Y = np.concatenate([self._Y[:n], np.empty((cap - n, 2, 9))])
                self._T = np.concatenate([self._T[:n], np.empty(cap - n)])
            self._Y[n:n + k, 0], self._Y[n:n + k, 1], self._T[n:n + k] = Y1, Y2, tau
            self._n = n + k
            self._G += Y1.T @ Y1 + Y2.T @ Y2
            self._b += Y2.T @ tau
        return True

    def solve(self, *, batch: bool = False) -> Identification | None:
        """The least-squares fit of the samples so far, or None with fewer than ``min_samples``.

        The fit solves the normal equations of the rows accumulated since the start (each sample's rows computed
        once), refined on the rows themselves to the accuracy of an orthogonal factorization; ``batch=True``, or
        an ill-conditioned fit, or samples that have left the window, solve the least-squares problem of all
        samples from scratch instead (the reference: both agree to rounding).
        """
        if self.samples < self.min_samples:
            return None
        if batch or not self._stored():
            return self._solve_batch()
        n = self._n
        Y, T = self._Y[:n], self._T[:n]
        scale = np.maximum(np.sqrt(np.diag(self._G) / (2 * n)), 1e-12)
        ok, x = self._normal_fit(self._G, self._b, scale, Y, T)
        if not ok:
            return self._solve_batch()
        err = np.abs(Y[:, 0] @ x) + np.abs(Y[:, 1] @ x - T)  # each sample's shoulder plus elbow equation error
        keep = err <= self.trim * max(float(np.median(err)), 1e-12)
        drop = ~keep
        Yd, Td = Y[drop], T[drop]
        G = self._G - (Yd[:, 0].T @ Yd[:, 0] + Yd[:, 1].T @ Yd[:, 1])
        b = self._b - Yd[:, 1].T @ Td
        Yk, Tk = Y[keep], T[keep]
        ok, x = self._normal_fit(G, b, scale, Yk, Tk)
        if not ok:
            return self._solve_batch()

        def rms(v):
            r1, r2 = Yk[:, 0] @ v, Yk[:, 1] @ v - Tk
            return float(np.sqrt((r1 @ r1 + r2 @ r2) / (2 * len(Tk))))

        return self._identification(x, rms(x), rms(self._nominal), len(Tk))

    @staticmethod
    def _normal_fit(G, b, scale, Y, tau, max_cond: float = 1e10):
        """``(ok, x)``: the least-squares solution of the rows ``Y`` (shoulder rows = 0, elbow rows = tau) from their
        normal equations ``G x = b``, column-scaled by ``scale``, with two steps of iterative refinement on the
        residual of the rows; not ok when the scaled G has a condition number above ``max_cond``."""
        Gs = G / np.outer(scale, scale)
        w = np.linalg.eigvalsh(Gs)
        if not (w[0] > 0 and w[-1] <= max_cond * w[0]):
            return False, None
        c = np.linalg.cholesky(Gs)

        def solve(r):
            return np.linalg.solve(c.T, np.linalg.solve(c, r / scale)) / scale

        x = solve(b)
        for _ in range(2):
            r1, r2 = -(Y[:, 0] @ x), tau - Y[:, 1] @ x
            x = x + solve(Y[:, 0].T @ r1 + Y[:, 1].T @ r2)
        return True, x

    def _identification(self, x, res: float, nom: float, samples: int) -> Identification:
        k = dynamics.Coefficients(*(float(v) for v in x[:5]))
        # N(q) positive definite for every q2 (det = a c - c^2 - b^2 cos^2 q2), positive moments
        valid = k.c > 0 and k.a * k.c - k.c * k.c - k.b * k.b > 0 and k.b > 0 and k.d1 > 0 and k.d2 > 0
        return Identification(k, (float(x[5]), float(x[7])), (float(x[6]), float(x[8])), res, nom, samples,
                              bool(valid and res * self.improvement < nom and nom > self.floor))

    def _solve_batch(self) -> Identification:
        """:meth:`solve` by an orthogonal least-squares solve of every kept sample's rows, computed afresh."""
        Y1, Y2, tau = self._rows()
        A = np.concatenate([Y1, Y2])
        y = np.concatenate([np.zeros_like(tau), tau])
        scale = np.maximum(np.sqrt(np.mean(A * A, axis=0)), 1e-12)

        def fit(rows):
            return np.linalg.lstsq(A[rows] / scale, y[rows], rcond=1e-10)[0] / scale

        x = fit(slice(None))
        e = np.abs(A @ x - y)
        n = len(tau)
        keep = np.tile(e[:n] + e[n:], 2) <= self.trim * max(float(np.median(e[:n] + e[n:])), 1e-12)
        x = fit(keep)
        rms = lambda v: float(np.sqrt(np.mean((A[keep] @ v - y[keep]) ** 2)))  # noqa: E731
        return self._identification(x, rms(x), rms(self._nominal), int(keep.sum() // 2))


@dataclass
class RobustController:
    """robust2: the TVLQR swing-up along the paper's plan (:class:`TVLQRController`) fed by a state estimator,
    with a balancer on the feedback-linearized arm redesigned on the model identified during the run, and an
    energy-based recovery swing-up (benchmark name ``robust2``).

    Parts added to :class:`TVLQRController` (what each was measured to do: ``docs/research/log.md``):

    * a :class:`StateEstimator` (``estimate``): the current state from delayed measurements with noisy
      velocities, on the nominal model;
    * the balancer: ``balancer="pfl"`` places ``balance_poles`` on the partially feedback-linearized arm (input
      v = q2ddot, :func:`pfl_linearize`) and makes it exact on the model by ``tau = (v - g2) / h2``
      (:meth:`balancing_torque`); "lqr" is the torque LQR with ``Q_balance``, ``R_balance``;
    * identification (``identify``): a :class:`ModelIdentifier` fits (a, b, c, d1, d2) and the joint friction to
      the measured motion; each entry into balancing redesigns the "pfl" balancer (gain and cancellation) on an
      accepted fit, with ``identify_damping`` also for the identified joint damping (placed on the damped arm,
      cancelled by :func:`acrobot_mj.controllers.paper.damped_pfl_torque`); while no fit is accepted it is retried every
      ``retune_every`` seconds of balancing;
    * a recovery: when balancing leaves the region ``x' S x > leave`` (S the cost-to-go of the LQR with
      ``Q_balance``, ``R_balance``), the energy-shaping swing-up of :class:`acrobot_mj.controllers.energy.SpongController`
      (limited to ``recovery_limit``) takes over until ``x' S x < enter``; a planned swing-up whose TVLQR asks
      for more than ``abort_torque`` hands over to it at once.

    Args:
      params: the controller's nominal model. tvlqr: keyword arguments of the :class:`TVLQRController` plan.
      estimate: use the :class:`StateEstimator`; False feeds the measured state through.
      velocity_weight: weight of the measured velocities in the estimate, in [0, 1] (0: angle increments only).
      balancer: "pfl" (pole placement on the feedback-linearized arm, the default) or "lqr" (the torque LQR with
        Q_balance, R_balance).
      balance_poles: closed-loop poles of the "pfl" balancer [1/s] (default: the paper's (-3, -4, -5, -6)).
      identify: redesign the "pfl" balancer on the identified model at each entry into balancing (the "lqr"
        balancer is never redesigned).
      identify_damping: include the identified joint damping in that design (and cancel it in the torque).
      retune_every: while no fit is accepted, retry it every this many seconds of balancing [s]; None: only at
        each entry.
      Q_balance, R_balance: LQR weights (on q1, q2, q1dot, q2dot [1/rad^2, s^2/rad^2] and on the torque
        [1/(N m)^2]) of the recovery law's balancing LQR; its cost-to-go ``x' S x`` [-] decides the mode.
      leave: cost-to-go above which balancing gives up for the recovery [-]; None: never.
      enter: cost-to-go below which the recovery hands back to balancing [-].
      recovery_limit: torque limit of the recovery swing-up [N m]; k_e [s], k_p [1/s^2], k_d [1/s]: its
        energy-shaping and collocated-PFL gains.
      abort_torque: planned-swing-up torque [N m] above which the plan is abandoned for the recovery; None: never.
      torque_limit: saturation of every torque [N m], or None.
      timestep: the physics step assumed before the second step is seen [s].

    Modes (``phases``): 0 the planned swing-up (t < t_f), 1 balancing, 2 recovery. The mode is chosen once per
    physics step (in :meth:`begin_step`, or at a call with a new time when no runner calls it). ``recoveries``
    counts the hand-overs to the recovery. At the nominal model it is the paper's run: switch at t_f = 4.108 s,
    inside (13) from 4.356 s, peak 282 N m.
    """

    params: AcrobotParams = PAPER
    tvlqr: dict = field(default_factory=dict)
    estimate: bool = True
    velocity_weight: float = 0.0
    balancer: str = "pfl"
    balance_poles: tuple = PAPER_POLES
    identify: bool = True
    identify_damping: bool = True
    retune_every: float | None = 0.2
    Q_balance: tuple = (10.0, 10.0, 1.0, 1.0)
    R_balance: float = 1.0
    leave: float | None = 1e6
    enter: float = 1e3
    recovery_limit: float = 280.0
    k_e: float = 5.0
    k_p: float = 50.0
    k_d: float = 5.0
    abort_torque: float | None = 500.0
    torque_limit: float | None = None
    timestep: float = 2e-3

    phases = ("swing-up", "balancing", "recovery")

    def __post_init__(self) -> None:
        for name in ("R_balance", "enter", "recovery_limit", "k_e", "k_p", "k_d", "timestep"):
            setattr(self, name, positive_value(name, getattr(self, name)))
        for name in ("leave", "abort_torque", "torque_limit", "retune_every"):
            if getattr(self, name) is not None:
                setattr(self, name, positive_value(name, getattr(self, name)))
        if not 0.0 <= float(self.velocity_weight) <= 1.0:
            raise ParameterError(f"velocity_weight must be in [0, 1], got {self.velocity_weight!r}")
        for name in ("estimate", "identify", "identify_damping"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"{name} must be True or False, got {getattr(self, name)!r}")
        self.balance_poles = tuple(complex(x) if complex(x).imag else float(complex(x).real)
                                   for x in validate_poles(self.balance_poles))
        self.plan = TVLQRController(params=self.params, **self.tvlqr)
        # the recovery law's LQR (Q_balance, R_balance) is the balancer; its cost-to-go decides the mode
        self.recovery = SpongController(params=self.params, torque_limit=self.recovery_limit, k_e=self.k_e,
                                        k_p=self.k_p, k_d=self.k_d, Q=tuple(diag_weights("Q_balance", self.Q_balance)),
                                        R=self.R_balance)
        self.S = self.recovery.S
        if self.balancer not in ROBUST_BALANCERS:
            raise ParameterError(f"balancer must be one of {ROBUST_BALANCERS}, got {self.balancer!r}")
        if self.balancer == "pfl":  # v = q2ddot = -K_v (z - z*), tau = (v - g2) / h2
            self.K_balance = place_gain(*pfl_linearize(self.params, np.zeros(4), 0.0), self.balance_poles)
        else:  # tau = -K_b (z - z*), the recovery law's LQR
            self.K_balance = self.recovery.K
        self._Kb_nominal = tuple(float(x) for x in self.K_balance)
        self.estimator = StateEstimator(self.params, velocity_weight=self.velocity_weight)
        self.identifier = ModelIdentifier(self.params)
        self._k = dynamics.coefficients(self.params)
        self.t_f = self.plan.t_f
        self.reset()

    @property
    def switch(self):
        return self.plan.switch

    @property
    def trajectory(self):
        return self.plan.trajectory

    def reset(self) -> None:
        """A new run: swing-up mode, empty estimator."""
        self.plan.reset()
        self.estimator.reset()
        self.mode = 0
        self.recoveries = 0  # hand-overs to the recovery (from balancing or an aborted plan)
        self._t0 = None  # start time of the current step [s]
        self._z0 = None  # state estimate at the step start
        self._dz = None  # its nominal rate under the step's torque
        self._tau0 = None
        self._hooked = False
        self.identifier.reset()
        self.identification = None  # the fit in use by the balancer (None: the nominal model)
        self._Kb, self._k_bal = self._Kb_nominal, self._k
        self._damping = (0.0, 0.0)  # joint damping [N m s/rad] the balancer is designed on and cancels
        self._unfit = 0.0  # time balanced [s] since the last attempt at a fit, while none is accepted
        self._taus: deque = deque(maxlen=64)  # first-stage torque of the most recent steps [N m]
        self._modes: deque = deque(maxlen=64)  # and the mode that computed it
        self._zm = None  # the previous step's measurement

    def cost_to_go(self, z) -> float:
        """The balancing LQR's cost-to-go ``x' S x`` of the wrapped state [-]."""
        return self.recovery.cost_to_go(z)

    def balancing_torque(self, z) -> float:
        """The balancer's torque [N m] at state z: "pfl" ``tau = (v - g2) / h2`` with ``v = -K (z - z*)``, "lqr"
        ``tau = -K (z - z*)``; z* the nearest upright equilibrium, K = :attr:`K_balance`."""
        K, (b1, b2) = self._Kb, self._damping  # -K (z - z*), then the damped PFL
        return _balancing_torque(float(z[0]), float(z[1]), float(z[2]), float(z[3]), K[0], K[1], K[2], K[3],
                                 self.balancer == "pfl", self._k_bal, b1, b2)

    def begin_step(self, t: float, z) -> None:
        """Once per physics step with the measured state: update the estimate and the mode."""
        self._hooked = True
        self._start_step(t, z)

    def _start_step(self, t: float, z) -> None:
        h = self.timestep if self._t0 is None else max(t - self._t0, 1e-12)
        if self._tau0 is not None:
            self._taus.append(self._tau0)
            self._modes.append(self._mode0)
        ze = self.estimator.update(z, h) if self.estimate else tuple(float(x) for x in z)
        self._observe(z, h)
        if self.mode == 0 and t >= self.t_f:
            self.plan.switch = SwitchEvent(float(t), tuple(float(x) for x in ze))
            self.mode = 1 if self.leave is None or self.cost_to_go(ze) <= self.leave else 2
            if self.mode == 1:
                self._retune()
        elif self.mode == 1 and self.leave is not None and self.cost_to_go(ze) > self.leave:
            self.mode, self.recoveries = 2, self.recoveries + 1
        elif self.mode == 2 and self.cost_to_go(ze) < self.enter:
            self.mode = 1
            self._retune()
        elif self.mode == 1 and self.retune_every is not None and self.identification is None:
            self._unfit += h
            if self._unfit >= self.retune_every - 1e-9:
                self._retune()
        self._t0, self._z0, self._tau0 = t, ze, None

    def _observe(self, z, h: float) -> None:
        """Give the identifier the previous measurement with the torque that acted at its (delayed) time, if that
        torque came from the swing-up or the balancer (the recovery's saturated, fast-switching torque is left
        out: within a step it varies too much for the difference formulas)."""
        if not (self.identify and self.balancer == "pfl"):
            return
        d = self.estimator.delay_steps if self.estimate else 0
        if self._zm is not None and d is not None and len(self._modes) >= d + 1:
            if self._modes[-(d + 1)] == 2:
                self.identifier.gap()
            else:
                self.identifier.add(self._zm[:2], self._hm, self._taus[-(d + 1)])
        self._zm, self._hm = tuple(float(x) for x in z), h

    def _retune(self) -> None:
        """On entering balancing (and every ``retune_every`` s of balancing while no fit is accepted): redesign the
        balancer on the identified model -- coefficients and, with ``identify_damping``, the joint damping (the
        gain placed on the damped shoulder, the damping cancelled in the torque) -- when the fit is accepted."""
        if not (self.identify and self.balancer == "pfl"):
            return
        self._unfit = 0.0
        fit = self.identifier.solve()
        if fit is None or not fit.accepted:
            return
        damping = tuple(max(float(b), 0.0) for b in fit.damping) if self.identify_damping else (0.0, 0.0)
        try:
            K = place_gain(*pfl_linearize(fit.coefficients, np.zeros(4), 0.0, damping[0]), self.balance_poles)
        except ParameterError:  # the identified arm is not controllable enough for these poles: keep the last
            return
        self.identification, self._k_bal, self._damping = fit, fit.coefficients, damping
        self._Kb = tuple(float(x) for x in K)

    def _torque(self, t: float, z) -> float:
        if self.mode == 0:
            return self.plan.swing_up_torque(t, z)
        if self.mode == 1:
            return self.balancing_torque(z)
        # the elbow angle wrapped: the PFL part drives q2 to the nearest multiple of 2 pi, not to 0
        u = self.recovery.swing_up_torque((z[0], wrap_angle(z[1]), z[2], z[3]))
        return min(max(u, -self.recovery_limit), self.recovery_limit)

    def __call__(self, t: float, z) -> tuple[float, int]:
        """Torque [N m] and mode at time t [s]; z the measured state (used through the estimator)."""
        if not self._hooked and t != self._t0:
            self._start_step(t, z)
        if not self.estimate:
            ze = z
        elif self._tau0 is None or t == self._t0:
            ze = self._z0
        else:  # a later RK4 stage of the step: the step-start estimate moved on at its nominal rate
            s, z0, dz = t - self._t0, self._z0, self._dz
            ze = (z0[0] + s * dz[0], z0[1] + s * dz[1], z0[2] + s * dz[2], z0[3] + s * dz[3])
        tau = self._torque(t, ze)
        if self.mode == 0 and self._tau0 is None and self.abort_torque is not None and abs(tau) > self.abort_torque:
            self.mode, self.recoveries = 2, self.recoveries + 1
            tau = self._torque(t, ze)
        if self.torque_limit is not None:
            tau = min(max(tau, -self.torque_limit), self.torque_limit)
        if self._tau0 is None:
            self._tau0, self._mode0 = tau, self.mode
            if self.estimate:
                self.estimator.record_torque(tau)
                self._dz = _nominal_rate(*self._z0, tau, self._k)
        return tau, self.mode
