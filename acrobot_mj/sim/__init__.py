"""Simulation: the runner and callback installation, the compiled callback, the ODE reference, disturbances, logs."""

from __future__ import annotations

from acrobot_mj.sim.logfile import SimLog

__all__ = ["load_log"]


def load_log(path):
    """The log saved at ``path`` (``.npz`` or ``.csv``, any layout of :mod:`acrobot_mj.sim.logfile`) as a
    :class:`~acrobot_mj.sim.logfile.SimLog`, with its metadata in ``meta`` (arm, controller, plan, timestep,
    integrator, versions ...; {} for a log saved without).

    Raises:
      ParameterError: one line naming the file and what is wrong (not a log, malformed, unreadable).
    """
    return SimLog.load(path)
