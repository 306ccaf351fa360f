"""The classic energy-based swing-up as a baseline: Spong's energy shaping with collocated partial feedback
linearization (PFL), switching to LQR -- a port of Drake's ``AcrobotSpongController``.

Followed source: RobotLocomotion/drake ``examples/acrobot/spong_controller.h`` (CalcControlTorque; gains from
``spong_controller_params_named_vector.yaml``: k_e = 5, k_p = 50, k_d = 5, balancing_threshold = 1e3), with the
plant conventions of ``examples/acrobot/acrobot_plant.cc`` (``MassMatrix``, ``DynamicsBiasTerm``). Notes:
``docs/research/baselines.md``.

Drake measures theta1 from the hanging position; here ``theta1 = q1 + pi``, ``theta2 = q2``. The law, in our
coordinates and with our analytic model (:mod:`acrobot_mj.arm.paper_model`, the controller's nominal model):

* swing-up: ``u = u_e + u_p`` with ``u_e = -k_e (E - E_des) q2dot``, ``E_des = (m1 l1 + m2 L1 + m2 l2) g`` (the
  energy at rest upright), and the collocated PFL ``u_p = (a2 b1 + y) / a3 + b2`` that makes
  ``q2ddot = y = -k_p q2 - k_d q2dot`` exact, where ``a2 = (N^-1)_12``, ``a3 = (N^-1)_22`` and ``(b1, b2) = M + P``;
* balancing: ``u = -K x~`` with the continuous LQR of the upright linearization, ``Q = diag(10, 10, 1, 1)``,
  ``R = 1``, whenever the cost-to-go ``x~' S x~ < 1000``, x~ the state with angles wrapped to [-pi, pi)
  (Drake: ``wrap_to(theta1, 0, 2 pi) - pi``, ``wrap_to(theta2, -pi, pi)``);
* the torque is clipped to +-``torque_limit`` (Drake: a hard-coded 20 N m) after either law;
* like Drake's, the mode is recomputed at every call (no latch, no hysteresis).

Damping: Drake's plant has b1 = b2 = 0.1 N m s by default and adds ``b q_dot`` to the bias, so its PFL and its
A matrix contain the damping; our arm has none, so both use the undamped model (with damping the energy rate
would gain ``-b1 q1dot^2 - b2 q2dot^2``). Drake's gravity is 9.81, ours 9.8 (PAPER).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numba
import numpy as np

from acrobot_mj._jit import entry_point, jitable
from acrobot_mj.arm import paper_model
from acrobot_mj.controllers import designs
from acrobot_mj.controllers.base import saturate
from acrobot_mj.controllers.paper import wrap_angle
from acrobot_mj.errors import positive_number, positive_vector
from acrobot_mj.arm.params import PAPER, AcrobotParams

__all__ = ["SpongController", "DRAKE_GAINS", "cost_to_go_kernel", "spong_kernel"]

DRAKE_GAINS = {"k_e": 5.0, "k_p": 50.0, "k_d": 5.0, "balancing_threshold": 1e3}


@numba.njit(cache=True, error_model="numpy")
def _swing_up_torque(q1, q2, qd1, qd2, k, k_e, k_p, k_d, E_desired):
    """:meth:`SpongController.swing_up_torque` (compiled): energy shaping plus collocated PFL [N m]."""
    n11, n12, n22 = paper_model.inertia_terms(q2, k)
    m1, m2 = paper_model.coriolis_terms(q2, qd1, qd2, k)
    p1, p2 = paper_model.gravity_terms(q1, q2, k)
    det = n11 * n22 - n12 * n12
    a2, a3 = -n12 / det, n11 / det  # (N^-1)_12, (N^-1)_22
    energy = 0.5 * (n11 * qd1 * qd1 + 2.0 * n12 * qd1 * qd2 + n22 * qd2 * qd2) + paper_model.potential_energy(q1, q2, k)
    u_e = -k_e * (energy - E_desired) * qd2
    y = -k_p * q2 - k_d * qd2
    u_p = (a2 * (m1 + p1) + y) / a3 + (m2 + p2)
    return u_e + u_p


@jitable
def cost_to_go_kernel(x0, x1, x2, x3, S):
    """The LQR cost-to-go ``x' S x`` of x = (x0, x1, x2, x3), S (4, 4): ``y = x' S`` then ``y x``, each sum in index
    order (the same numbers on every machine, where numpy's matmul takes its BLAS kernel's order)."""
    y0 = x0 * S[0, 0] + x1 * S[1, 0] + x2 * S[2, 0] + x3 * S[3, 0]
    y1 = x0 * S[0, 1] + x1 * S[1, 1] + x2 * S[2, 1] + x3 * S[3, 1]
    y2 = x0 * S[0, 2] + x1 * S[1, 2] + x2 * S[2, 2] + x3 * S[3, 2]
    y3 = x0 * S[0, 3] + x1 * S[1, 3] + x2 * S[2, 3] + x3 * S[3, 3]
    return y0 * x0 + y1 * x1 + y2 * x2 + y3 * x3


@jitable
def spong_kernel(q1, q2, qd1, qd2, K, S, threshold, limit, k, k_e, k_p, k_d, E_desired):
    """:meth:`SpongController.__call__`: ``(tau [N m], phase)``, the LQR ``-K x~`` (K (4,)) where the cost-to-go of
    the wrapped state x~ is below ``threshold``, else the swing-up; clipped to +-limit."""
    x0, x1 = wrap_angle(q1), wrap_angle(q2)
    if cost_to_go_kernel(x0, x1, qd1, qd2, S) < threshold:
        u, phase = -(K[0] * x0 + K[1] * x1 + K[2] * qd1 + K[3] * qd2), 1
    else:
        u, phase = _swing_up_torque(q1, q2, qd1, qd2, k, k_e, k_p, k_d, E_desired), 0
    return saturate(u, limit), phase


@numba.njit(cache=True, error_model="numpy")
def _control(q1, q2, qd1, qd2, K, S, threshold, limit, k, k_e, k_p, k_d, E_desired):
    return spong_kernel(q1, q2, qd1, qd2, K, S, threshold, limit, k, k_e, k_p, k_d, E_desired)


@functools.cache
def _control_entry():
    """:func:`_control` for floats, C-contiguous K (4,) and S (4, 4) and a
    :class:`~acrobot_mj.arm.paper_model.Coefficients`, without numba's per-call dispatch
    (:func:`acrobot_mj._jit.entry_point`)."""
    return entry_point(_control, 0.0, 0.0, 0.0, 0.0, np.zeros(4), np.zeros((4, 4)), 1.0, 1.0,
                       paper_model.coefficients(PAPER), 1.0, 1.0, 1.0, 1.0)


@dataclass
class SpongController:
    """Energy shaping + collocated PFL swing-up with an LQR balancer (Drake's AcrobotSpongController).

    Args:
      params: the controller's nominal model.
      torque_limit: saturation of the elbow torque [N m] (Drake: 20), > 0.
      k_e [s], k_p [1/s^2], k_d [1/s]: the swing-up gains; balancing_threshold: the LQR cost-to-go that selects
        balancing; Q, R: LQR weights on (q1, q2, q1dot, q2dot) and tau.

    Implements the controller interface ``controller(t, z) -> (tau, phase)`` (phase 0 swing-up, 1 balancing).
    """

    params: AcrobotParams = PAPER
    torque_limit: float = 20.0
    k_e: float = DRAKE_GAINS["k_e"]
    k_p: float = DRAKE_GAINS["k_p"]
    k_d: float = DRAKE_GAINS["k_d"]
    balancing_threshold: float = DRAKE_GAINS["balancing_threshold"]
    Q: tuple = (10.0, 10.0, 1.0, 1.0)
    R: float = 1.0
    switch: object = field(default=None, init=False)

    phases = ("swing-up", "balancing")

    def __post_init__(self) -> None:
        for name in ("torque_limit", "k_e", "k_p", "k_d", "balancing_threshold", "R"):
            setattr(self, name, positive_number(name, getattr(self, name)))
        self.Q = positive_vector("Q", self.Q, 4, "the diagonal")
        q = np.array(self.Q)
        A, B = paper_model.linearize(self.params)
        K, S, _ = designs.lqr(A, B, np.diag(q), np.array([[self.R]]))
        self.K = np.ascontiguousarray(np.asarray(K, dtype=float).ravel())
        self.S = np.ascontiguousarray(S, dtype=float)
        self._k = paper_model.coefficients(self.params)
        self.E_desired = self._k.d1 + self._k.d2  # potential energy at rest upright [J]

    def reset(self) -> None:
        self.switch = None

    def cost_to_go(self, z):
        """The LQR cost-to-go ``x~' S x~`` of the wrapped state: a float for z of shape (4,), an array of shape
        ``z.shape[:-1]`` for states of shape (..., 4)."""
        if np.ndim(z) == 1:
            return float(cost_to_go_kernel(wrap_angle(z[0]), wrap_angle(z[1]), z[2], z[3], self.S))
        z = np.asarray(z, dtype=float)
        return cost_to_go_kernel(wrap_angle(z[..., 0]), wrap_angle(z[..., 1]), z[..., 2], z[..., 3], self.S)

    def swing_up_torque(self, z) -> float:
        """Energy shaping plus collocated PFL (unsaturated) [N m]."""
        return _swing_up_torque(float(z[0]), float(z[1]), float(z[2]), float(z[3]), self._k, self.k_e, self.k_p,
                                self.k_d, self.E_desired)

    def __call__(self, t: float, z) -> tuple[float, int]:
        return _control_entry()(float(z[0]), float(z[1]), float(z[2]), float(z[3]), self.K, self.S,
                                self.balancing_threshold, self.torque_limit, self._k, self.k_e, self.k_p, self.k_d,
                                self.E_desired)
