"""``acrobot-mj claim3``: the paper's claim (3), measured on arms with more links and passive joints."""

from __future__ import annotations

from acrobot_mj.cli._common import SEED_MAX, float_arg, int_in
from acrobot_mj.studies.claim3_defaults import STUDIED, VARIANTS


def register(sub) -> None:
    p = sub.add_parser("claim3", help="the paper's method and the trajectory-optimization planner on the Pendubot"
                       " and three- and four-link arms",
                       description="For each arm, the paper's method: the fraction of random plans (uniform over the"
                       " search box) that swing up and balance, the fastest swing-up verified in MuJoCo under"
                       " --max-torque per motor with its peak torques, and how many of --perturbed copies still work"
                       " with the plan's parameters, or the arm's masses and inertias, changed at random by up to"
                       " 1 %; and the planner (`acrobot-mj plan` under --max-torque, tracked by TVLQR): its swing-up"
                       " in MuJoCo and peak torques. For both, how many of --variants arms with every link's mass,"
                       " length, centre of mass and inertia changed at random by up to 1 %, 5 % and 10 % still swing"
                       " up and balance. Writes claim3.json, claim3.md (the tables), the plans and an MP4 of each"
                       " arm's swing-up.")
    p.add_argument("--arms", nargs="+", choices=STUDIED, default=list(STUDIED), metavar="ARM",
                   help=f"arms to study (default all: {', '.join(STUDIED)})")
    p.add_argument("--samples", type=int_in(10, 1_000_000), default=1000,
                   help="random plans per arm, 10 to 1000000 (default 1000)")
    p.add_argument("--budget", type=int_in(100, 1_000_000), default=6000,
                   help="candidates the search evaluates per arm, 100 to 1000000 (default 6000)")
    p.add_argument("--max-torque", type=float_arg, default=100.0, help="torque limit per motor [N m] (default 100)")
    p.add_argument("--perturbed", type=int_in(1, 10_000), default=24,
                   help="perturbed copies for each 1 %% robustness figure, 1 to 10000 (default 24)")
    p.add_argument("--variants", type=int_in(1, 10_000), default=VARIANTS,
                   help=f"arm variants per level (1 %%, 5 %%, 10 %%) for both methods, 1 to 10000 (default {VARIANTS})")
    p.add_argument("--seed", type=int_in(0, SEED_MAX), default=0, help="random seed (default 0)")
    p.add_argument("--out-dir", default="results/claim3", help="output folder (default results/claim3)")
    p.add_argument("--no-video", action="store_true", help="skip the MP4s")
    p.add_argument("--json", action="store_true", help="print the report as one JSON object")
    p.set_defaults(handler="claim3")  # acrobot_mj.cli.run.claim3 runs it
