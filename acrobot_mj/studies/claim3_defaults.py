"""The arms of the claim (3) study (:mod:`acrobot_mj.studies.claim3`, ``acrobot-mj claim3``). No MuJoCo: the
CLI's parser reads it for its choices and help."""

from __future__ import annotations

__all__ = ["STUDIED", "VARIANTS"]

#: the arms studied, the paper's Acrobot first (the reference row)
STUDIED = ("paper", "pendubot", "three-link-passive-first", "three-link-passive-middle", "four-link-mixed",
           "three-link-passive-pair", "four-link-passive-middle-pair")
VARIANTS = 24  #: arm variants per level of the robustness to the arm (both methods)
