"""What the cross-checks of MuJoCo against the analytic models (:mod:`acrobot_mj.arm.paper_check`,
:mod:`acrobot_mj.arm.check`, ``acrobot-mj check``) sample and how closely they compare: the box of the random
states and torques, the largest sample, the bounds. No MuJoCo: the CLI's parser reads it."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["ANGLE_RANGE", "VELOCITY_RANGE", "TORQUE_RANGE", "MAX_SAMPLES", "BOUNDS", "EPS", "FD_STEP",
           "SOLVE_ROUND_OFF", "NOT_CHECKABLE"]

#: Sampling box of the random states: angles [rad], velocities [rad/s], torques [N m].
ANGLE_RANGE = 2.0 * math.pi
VELOCITY_RANGE = 10.0
TORQUE_RANGE = 300.0
MAX_SAMPLES = 1_000_000  #: largest sample of run_checks (memory and minutes)
#: the largest error each check may show (relative; the linearizations carry finite-difference error, the drift
#: RK4's): ``acrobot-mj check`` fails above them, for the paper's arm and for any arm
BOUNDS = {"max_mass_matrix_error": 1e-9, "max_bias_error": 1e-9, "max_qacc_error": 1e-9, "max_energy_error": 1e-9,
          "max_linearization_error": 1e-5, "max_linearization_error_random_states": 1e-5, "energy_drift": 1e-6}
#: machine epsilon of float64 [-]; the step of the finite differences of :func:`mujoco_linearization`
EPS, FD_STEP = float(np.finfo(float).eps), 1e-6
#: how many times EPS * cond(M) an acceleration of MuJoCo may differ from the analytic one by round-off alone
SOLVE_ROUND_OFF = 100.0
#: a bound this large or larger leaves no digit to compare: the check is reported as not checkable
NOT_CHECKABLE = 0.1
