"""What the package's torque motors apply for a control: the commanded torque after MuJoCo's clamps; and the
inertia of a geared motor's rotor that a MuJoCo arm lacks (:class:`MotorInertia`).

A run logs the control its callback wrote (``tau_cmd``) and the torque that reached the plant (``tau``); this
module is the one place that maps the first to the second, for the Python and the compiled callbacks alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from acrobot_mj.errors import ParameterError

__all__ = ["applied_torque", "MotorInertia"]


def applied_torque(model: mujoco.MjModel, actuators, ctrl) -> np.ndarray:
    """The force [N m] MuJoCo's motors ``actuators`` (ids) apply for the controls ``ctrl`` [N m], shape (..., nu):
    ``data.actuator_force`` of ``mj_fwdActuation``, i.e. each control clamped to the motor's ``ctrlrange`` (when
    ``ctrllimited``), times its gain, clamped to its ``forcerange`` (when ``forcelimited``). For the package's
    motors (gear 1) that is the joint torque. Only fixed-gain, bias-free motors (``<motor>``) are accepted."""
    ids = np.asarray(actuators, dtype=int).reshape(-1)
    u = np.array(ctrl, dtype=float)  # a copy: the result
    if u.shape[-1:] != ids.shape:
        raise ParameterError(f"ctrl must have {ids.size} values in its last axis (one per motor), got {u.shape}")
    if (np.any(model.actuator_gaintype[ids] != mujoco.mjtGain.mjGAIN_FIXED)
            or np.any(model.actuator_biastype[ids] != mujoco.mjtBias.mjBIAS_NONE)):
        raise ParameterError("applied_torque needs torque motors (fixed gain, no bias)")
    clamp_ctrl = not model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL
    for k, i in enumerate(ids):
        x = u[..., k]
        if clamp_ctrl and model.actuator_ctrllimited[i]:
            x = np.clip(x, *model.actuator_ctrlrange[i])
        x = model.actuator_gainprm[i, 0] * x
        if model.actuator_forcelimited[i]:
            x = np.clip(x, *model.actuator_forcerange[i])
        u[..., k] = x
    return u


@dataclass(frozen=True)
class MotorInertia:
    """double_pendulum's motor inertia on a two-link arm: their mass matrix's ``Ir [[gr^2 + 1, -gr], [-gr, gr^2]]``
    (``model/plant.py``, ``mass_matrix``), as generalized forces MuJoCo adds.

    MuJoCo solves ``M qdd = F`` (M its mass matrix, F the sum of its actuator, passive, bias and applied forces);
    with the force ``x = -D (M + D)^-1 F`` added (D the matrix above) it gives ``qdd = (M + D)^-1 F``, their
    equations exactly (to rounding): the kinetic energy of a rotor of inertia Ir turning at ``gr q1dot`` and one
    turning at ``q1dot - gr q2dot``. Usable as a ``perturbation`` of :func:`acrobot_mj.sim.runner.simulate`
    (``needs_data``; list it after the other perturbations of a run, whose forces F includes).

    Attributes:
      inertia: Ir [kg m^2], >= 0; gear_ratio: gr [-].
    """

    inertia: float
    gear_ratio: float = 6.0
    needs_data = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.inertia) and self.inertia >= 0 and math.isfinite(self.gear_ratio)):
            raise ParameterError(f"motor inertia must be a finite number >= 0 [kg m^2] and the gear ratio finite,"
                                 f" got Ir = {self.inertia!r}, gr = {self.gear_ratio!r}")

    def matrix(self) -> np.ndarray:
        """D = Ir [[gr^2 + 1, -gr], [-gr, gr^2]] [kg m^2]."""
        g, r = self.gear_ratio, self.inertia
        return r * np.array([[g * g + 1.0, -g], [-g, g * g]])

    def __call__(self, model, data, dof) -> np.ndarray:
        mujoco.mj_fwdActuation(model, data)  # the actuator forces of the controls just written
        full = np.empty((model.nv, model.nv))
        mujoco.mj_fullM(model, data, full)
        m = full[np.ix_(dof, dof)]
        f = (data.qfrc_actuator + data.qfrc_passive - data.qfrc_bias + data.qfrc_applied)[dof]
        d = self.matrix()
        return -d @ np.linalg.solve(m + d, f)
