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

__all__ = ["StateEstimator", "nominal_rate", "float_tuple", "update_kernel", "record_kernel", "STATE_NAMES"]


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


#: the estimator's state array (:attr:`StateEstimator.state`, float64): its settings, then what it remembers
#: (steps so far, the first measurement, the previous measured angles, the delayed estimate, the current estimate,
#: the detected delay (-1: not yet), the torques recorded so far), then the ring of the most recent torques
STATE_NAMES = ("velocity_weight", "max_delay", "move_tol", "ka", "kb", "kc", "kd1", "kd2", "steps", "first_1",
               "first_2", "first_3", "first_4", "last_q1", "last_q2", "delayed_1", "delayed_2", "delayed_3",
               "delayed_4", "z_1", "z_2", "z_3", "z_4", "delay", "recorded")
_I = {name: i for i, name in enumerate(STATE_NAMES)}
_W, _MAXD, _TOL, _KA, _STEPS, _FIRST, _LASTQ, _DELAYED, _Z, _DELAY, _REC = (
    _I["velocity_weight"], _I["max_delay"], _I["move_tol"], _I["ka"], _I["steps"], _I["first_1"], _I["last_q1"],
    _I["delayed_1"], _I["z_1"], _I["delay"], _I["recorded"])
_RING = len(STATE_NAMES)  # the torque ring (max_delay + 2 torques) starts here


@jitable
def _model(s):
    """The nominal coefficients kept in the state array s."""
    return paper_model.Coefficients(s[_KA], s[_KA + 1], s[_KA + 2], s[_KA + 3], s[_KA + 4])


@jitable
def record_kernel(s, tau):
    """:meth:`StateEstimator.record_torque` on the state array s: the newest of the ring's torques."""
    cap = len(s) - _RING
    n = int(s[_REC])
    s[_RING + n % cap] = tau
    s[_REC] = n + 1


@jitable
def _torque_at(s, back):
    """The torque recorded ``back`` steps before the current one (0 before the first and past the ring)."""
    cap = len(s) - _RING
    n = int(s[_REC])
    if 0 < back <= min(n, cap):
        return s[_RING + (n - back) % cap]
    return 0.0


@jitable
def _keep(s, at, z0, z1, z2, z3):
    s[at], s[at + 1], s[at + 2], s[at + 3] = z0, z1, z2, z3


@jitable
def update_kernel(s, m0, m1, m2, m3, h):
    """:meth:`StateEstimator.update` on the state array s with the measurement (m0, m1, m2, m3) of a step of h
    [s]: the current-state estimate (a 4-tuple)."""
    k = int(s[_STEPS])
    s[_STEPS] = k + 1
    if k == 0:
        _keep(s, _FIRST, m0, m1, m2, m3)
        _keep(s, _DELAYED, m0, m1, m2, m3)
        _keep(s, _Z, m0, m1, m2, m3)
        s[_LASTQ], s[_LASTQ + 1] = m0, m1
        return m0, m1, m2, m3
    kc = _model(s)
    maxd = int(s[_MAXD])
    if s[_DELAY] < 0.0:
        a, b = abs(m0 - s[_FIRST]), abs(m1 - s[_FIRST + 1])
        if (b if b > a else a) > s[_TOL]:  # max(a, b) as Python takes it (the first of equals, NaN kept first)
            s[_DELAY] = min(k - 1, maxd)
        elif k > maxd:
            s[_DELAY] = maxd
    if s[_DELAY] < 0.0:  # nothing has arrived yet: the nominal prediction from the first measurement
        z = _rk4_step((s[_Z], s[_Z + 1], s[_Z + 2], s[_Z + 3]), _torque_at(s, 1), h, kc)
        _keep(s, _Z, z[0], z[1], z[2], z[3])
        s[_LASTQ], s[_LASTQ + 1] = m0, m1
        return z
    d = int(s[_DELAY])
    # the delayed estimate: velocities from the angle increment (the torque that acted: d + 1 steps back)
    a1, a2 = _accel((s[_DELAYED], s[_DELAYED + 1], s[_DELAYED + 2], s[_DELAYED + 3]), _torque_at(s, d + 1), kc)
    dq1, dq2 = wrap_angle(m0 - s[_LASTQ]), wrap_angle(m1 - s[_LASTQ + 1])
    v1, v2 = dq1 / h + 0.5 * h * a1, dq2 / h + 0.5 * h * a2
    w = s[_W]
    if w != 0.0:
        v1, v2 = (1 - w) * v1 + w * m2, (1 - w) * v2 + w * m3
    _keep(s, _DELAYED, m0, m1, v1, v2)
    s[_LASTQ], s[_LASTQ + 1] = m0, m1
    z = (m0, m1, v1, v2)
    for j in range(d):  # forward over the delay under the torques commanded d, ..., 1 steps back
        z = _rk4_step(z, _torque_at(s, d - j), h, kc)
    _keep(s, _Z, z[0], z[1], z[2], z[3])
    return z


@numba.njit(cache=True, error_model="numpy")
def _update(s, m0, m1, m2, m3, h):
    return update_kernel(s, m0, m1, m2, m3, h)


@numba.njit(cache=True, error_model="numpy")
def _record(s, tau):
    record_kernel(s, tau)


#: the machine code of the kernels, called without numba's type dispatch (:func:`acrobot_mj._jit.entry_point`);
#: filled by the first :class:`StateEstimator` (at module level it would compile at import)
_COMPILED: dict = {}


def _compiled(k) -> dict:
    if not _COMPILED:
        s = np.zeros(_RING + 2)
        _COMPILED["rate"] = entry_point(nominal_rate, 0.0, 0.0, 0.0, 0.0, 0.0, k)
        _COMPILED["predict"] = entry_point(_predict, 0.0, 0.0, 0.0, 0.0, np.zeros(1), 1e-3, k)
        _COMPILED["update"] = entry_point(_update, s, 0.0, 0.0, 0.0, 0.0, 1e-3)
        _COMPILED["record"] = entry_point(_record, s, 0.0)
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
    detected delay (None until detected). Everything it remembers is in ``state``, a float array laid out as
    :data:`STATE_NAMES` says (the compiled kernels :func:`update_kernel` and :func:`record_kernel` update it).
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
        s = np.zeros(_RING + self.max_delay_steps + 2)
        s[_W], s[_MAXD], s[_TOL] = self.velocity_weight, self.max_delay_steps, self.move_tol
        s[_KA:_KA + 5] = self._k
        s[_DELAY] = -1.0
        self.state = s

    @property
    def z(self) -> tuple | None:
        """The estimate of the current state (None before the first update)."""
        s = self.state
        return tuple(s[_Z:_Z + 4].tolist()) if s[_STEPS] else None

    @property
    def delay_steps(self) -> int | None:
        """The detected measurement delay [steps] (None until detected)."""
        d = self.state[_DELAY]
        return None if d < 0.0 else int(d)

    def record_torque(self, tau: float) -> None:
        """The torque [N m] commanded for the current step (call once per step, after :meth:`update`)."""
        _COMPILED["record"](self.state, float(tau))

    def rate(self, z, tau: float) -> tuple:
        """:func:`nominal_rate` of the 4-tuple of floats z under the torque tau [N m] (a float)."""
        return _COMPILED["rate"](z[0], z[1], z[2], z[3], tau, self._k)

    def update(self, zm, h: float) -> tuple:
        """Fold in the measurement zm of this step (step length h [s]); returns the current-state estimate."""
        z0, z1, z2, z3 = float_tuple(zm)
        return _COMPILED["update"](self.state, z0, z1, z2, z3, float(h))
