"""An LQR balancer for any arm: tau = -K (z - upright), K from python-control's lqr on the linearization."""
import control
import numpy as np

from acrobot_mj.arm.dynamics import state_space
from acrobot_mj.controllers.base import wrap_angle


class LQRBalancer:
    phases = ("balancing",)

    def __init__(self, arm, q=10.0, r=1.0):
        sys = state_space(arm)  # zdot = A z + B tau at the upright, a control.StateSpace
        self.K, _, _ = control.lqr(sys, q * np.eye(sys.nstates), r * np.eye(sys.ninputs))
        self.n = sys.nstates // 2

    def reset(self):
        pass

    def __call__(self, t, z):
        z = np.asarray(z, dtype=float)
        error = np.concatenate([wrap_angle(z[:self.n]), z[self.n:]])  # to the nearest upright
        return -self.K @ error, 0
