"""Simulation: the runner and callback installation, the compiled callback, the ODE reference, disturbances, logs."""

from __future__ import annotations

__all__ = ["load_log"]


def load_log(path):
    """The log saved at ``path`` (``.npz`` or ``.csv``, :mod:`acrobot_mj.sim.logfile`) as the class that wrote it:
    a :class:`~acrobot_mj.sim.runner.SimLog` or an :class:`~acrobot_mj.sim.arm_runner.ArmLog`, with its
    metadata in ``meta`` (arm, controller, plan, timestep, integrator, versions ...; {} for a log saved without).

    Raises:
      ParameterError: one line naming the file and what is wrong (not a log, malformed, unreadable).
    """
    from acrobot_mj.sim.arm_runner import ArmLog  # mujoco loads with a log, not with every acrobot_mj.sim module (the CLI's parser reads sim.disturb)
    from acrobot_mj.sim.logfile import build, read_log  # mujoco loads with a log, not with every acrobot_mj.sim module (the CLI's parser reads sim.disturb)
    from acrobot_mj.sim.runner import SimLog  # mujoco loads with a log, not with every acrobot_mj.sim module (the CLI's parser reads sim.disturb)

    raw = read_log(path)
    return build({"SimLog": SimLog, "ArmLog": ArmLog}[raw["kind"]], raw)
