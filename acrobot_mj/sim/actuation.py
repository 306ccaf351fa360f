"""What the package's torque motors apply for a control: the commanded torque after MuJoCo's clamps.

A run logs the control its callback wrote (``tau_cmd``) and the torque that reached the plant (``tau``); this
module is the one place that maps the first to the second, for the Python and the compiled callbacks alike.
"""

from __future__ import annotations

import mujoco
import numpy as np

from acrobot_mj.errors import ParameterError

__all__ = ["applied_torque"]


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

