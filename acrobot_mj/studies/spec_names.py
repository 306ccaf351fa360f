"""The names of the controller-spec grammar (:mod:`acrobot_mj.studies.spec`): every form of built-in spec and
the options of ``robust2:KEY=VALUE,...``. No MuJoCo: the CLI's parser reads it for its help and choices."""

from __future__ import annotations

__all__ = ["BUILTIN_SPECS", "ROBUST2_OPTIONS"]

#: every form of built-in spec (``--help`` lists these)
BUILTIN_SPECS = ("paper", "traj:P1,P2,P3", "search-best", "spong", "spong:LIMIT", "spong-peak", "robust",
                 "robust:KEY=VALUE,...", "robust2", "robust2:KEY=VALUE,...", "plan:FILE.json")

#: options of "robust2:KEY=VALUE,..." and their types
ROBUST2_OPTIONS = {"balancer": str, "identify": bool, "identify_damping": bool, "retune_every": float,
                   "estimate": bool, "enter": float, "leave": float, "recovery_limit": float, "abort_torque": float,
                   "torque_limit": float, "plan": str}
