"""Planar arms of n >= 2 links with any pattern of passive and active joints.

:mod:`~acrobot_mj.arm.description` (the :class:`Arm`, its TOML file), :mod:`~acrobot_mj.arm.builtin` (named
arms), :mod:`~acrobot_mj.arm.mjcf` (its MuJoCo model), :mod:`~acrobot_mj.arm.dynamics` (the analytic model)
and :mod:`~acrobot_mj.arm.check` (MuJoCo against the analytic model).
"""

from .builtin import ARMS, DEFAULT, arm_from
from .description import ACTIVE, PASSIVE, Arm, Link, load_toml, loads_toml, to_toml

__all__ = ["ACTIVE", "ARMS", "Arm", "DEFAULT", "Link", "PASSIVE", "arm_from", "load_toml", "loads_toml", "to_toml"]
