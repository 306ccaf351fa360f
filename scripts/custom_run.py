"""A swing-up with your own trajectory parameters and arm, saving the log.

    python scripts/custom_run.py [OUT_DIR]      (default: results/)

The controller is designed for the paper's arm (21); the simulated arm has link 2 one percent heavier (a model
error; (26) still switches and balances).
Change the numbers below to explore.
"""

import sys
from pathlib import Path

from acrobot_mj import PAPER
from acrobot_mj.controllers.paper import HybridController
from acrobot_mj.sim.runner import simulate
from acrobot_mj.controllers.trajectory import Trajectory


def main(out_dir: str = "results") -> None:
    trajectory = Trajectory(p1=0.5, p2=9.0, p3=5.0)  # the paper's (26)
    controller = HybridController(trajectory, params=PAPER, Kp=25.0, Kd=10.0)
    result = simulate(controller, model_error={"m2": 1.01 * PAPER.m2}, duration=10.0, timestep=1e-3)
    out = Path(out_dir)
    for suffix in (".npz", ".csv"):
        print("log:", result.log.save(out / f"custom_run{suffix}"))
    for key, value in result.as_dict().items():
        print(f"{key:>13s}: {value}")


if __name__ == "__main__":
    main(*sys.argv[1:2])
