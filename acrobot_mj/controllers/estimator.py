"""The state estimator of ``robust2`` (:class:`acrobot_mj.controllers.adaptive.RobustController`): the current
state of the paper's two-link arm from delayed measurements with noisy velocities, on the nominal model (6)-(8).

:func:`nominal_rate` and the RK4 prediction it integrates with (one step per physics step) are numba kernels of the
nominal model. Units: rad, rad/s, N m, s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from acrobot_mj._jit import entry_point, jitable
from acrobot_mj.arm import paper_model
from acrobot_mj.arm.params import PAPER, AcrobotParams
from acrobot_mj.controllers.paper import wrap_angle

__all__ = ["StateEstimator", "nominal_rate", "float_tuple"]


_FLOAT = np.dtype(float)


def float_tuple(z) -> tuple:
    """The values of z (a float array or a sequence of numbers) as a tuple of Python floats."""
    if z.__class__ is np.ndarray and z.dtype is _FLOAT:
        return tuple(z.tolist())
    return tuple(map(float, z))


@jitable
def _accel(z, tau, k):
    """Nominal joint accelerations ``qddot = g + h tau`` (6)-(8) [rad/s^2] at state z under elbow torque tau [N m]."""
    g1, g2, h1, h2 = paper_model.drift_input_terms(z[0], z[1], z[2], z[3], k)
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
def nominal_rate(z0, z1, z2, z3, tau, k):
    """``(q1dot, q2dot, q1ddot, q2ddot)``: the state's rate on the nominal model under the torque tau [N m]."""
    a1, a2 = _accel((z0, z1, z2, z3), tau, k)
    return z2, z3, a1, a2


#: the machine code of the kernels, called without numba's type dispatch (:func:`acrobot_mj._jit.entry_point`);
#: filled by the first :class:`StateEstimator` (at module level it would compile at import)
_COMPILED: dict = {}


def _compiled(k) -> dict:
    if not _COMPILED:
        _COMPILED["rate"] = entry_point(nominal_rate, 0.0, 0.0, 0.0, 0.0, 0.0, k)
        _COMPILED["predict"] = entry_point(_predict, 0.0, 0.0, 0.0, 0.0, np.zeros(1), 1e-3, k)
    return _COMPILED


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
        self._k = paper_model.coefficients(self.params)
        _compiled(self._k)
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

    def rate(self, z, tau: float) -> tuple:
        """:func:`nominal_rate` of the 4-tuple of floats z under the torque tau [N m] (a float)."""
        return _COMPILED["rate"](z[0], z[1], z[2], z[3], tau, self._k)

    def update(self, zm, h: float) -> tuple:
        """Fold in the measurement zm of this step (step length h [s]); returns the current-state estimate."""
        zm = float_tuple(zm)
        h = float(h)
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
            z = self.z
            self.z = _COMPILED["predict"](z[0], z[1], z[2], z[3], np.array([self._torque_at(1)]), h, self._k)
            self._last_q = zm[:2]
            return self.z
        # the delayed estimate: velocities from the angle increment (the torque that acted: d + 1 steps back)
        tau_prev = self._torque_at(d + 1)
        a1, a2 = self.rate(self._delayed, tau_prev)[2:]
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
            z = _COMPILED["predict"](z[0], z[1], z[2], z[3], np.array([0.0] * (d - len(t)) + t[-d:]), h, self._k)
        self.z = z
        return z
