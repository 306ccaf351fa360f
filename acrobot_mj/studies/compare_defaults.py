"""The defaults of the comparison (:mod:`acrobot_mj.studies.compare`, ``acrobot-mj compare``): its controllers,
starts, seed, timesteps and duration. No MuJoCo: the CLI's parser reads it for its defaults and help."""

from __future__ import annotations

__all__ = ["DEFAULT_CONTROLLERS", "DURATION", "STARTS", "MAX_STARTS", "SEED", "TIMESTEPS"]

DEFAULT_CONTROLLERS = ("paper", "spong", "search-best", "spong-peak")
DURATION = 20.0  #: simulated time of each run [s]: the baseline needs longer than the paper's method
STARTS = 20  #: number of seeded starts near (22)
MAX_STARTS = 1000  #: largest number of starts
SEED = 0  #: seed of the starts
TIMESTEPS = (1e-3, 5e-4, 2.5e-4)  #: MuJoCo RK4 timesteps of every run [s]; the tables use the finest
