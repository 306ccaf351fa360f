"""``acrobot-mj check``: MuJoCo's mass matrix, bias, accelerations, energy and linearization against the analytic model."""

from __future__ import annotations

from acrobot_mj.arm.check_bounds import MAX_SAMPLES
from acrobot_mj.cli._common import SEED_MAX, int_in, add_param_args


def register(sub) -> None:
    p = sub.add_parser("check", help="cross-check MuJoCo against the equations of motion (1)-(8), or any arm's",
                       description="Cross-check MuJoCo's mass matrix, bias forces, accelerations, linearization and"
                       " energy against the analytic model at fresh random states; prints the largest errors. The"
                       " paper's arm (and --param variants) against the paper's equations of motion (1)-(8); any --arm"
                       " against the n-link model. Exit status 1 if a bound is exceeded or MuJoCo warned.")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--samples", type=int_in(1, MAX_SAMPLES), default=1000,
                   help=f"random states and torques, at most {MAX_SAMPLES} (default 1000)")
    p.add_argument("--seed", type=int_in(0, SEED_MAX), default=None, help="random seed (default: fresh)")
    add_param_args(p)
    p.set_defaults(handler="check")  # acrobot_mj.cli.run.check runs it
