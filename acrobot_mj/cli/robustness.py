"""``acrobot-mj robustness``: the double_pendulum robustness categories for any controllers."""

from __future__ import annotations

from acrobot_mj.cli._common import SEED_MAX, int_in, add_format_arg, add_scheduler_arg
from acrobot_mj.studies.parallel import LOCAL_WORTH, cores
from acrobot_mj.studies.robustness.cases import CATEGORIES, CONTROLLER_NAMES
from acrobot_mj.studies.robustness.setup import PROTOCOLS
from acrobot_mj.studies.spec_names import ROBUST2_OPTIONS


#: largest --levels, --reps and --profiles (ten times theirs) and --jobs (4 worker processes per core)
MAX_LEVELS, MAX_REPS, MAX_PROFILES = 201, 100, 500
MAX_JOBS = 4 * cores()


def register(sub) -> None:
    p = sub.add_parser("robustness", help="robustness benchmark (double_pendulum leaderboard v2 categories)",
                       description="Success fraction per category and level under a model error, velocity noise,"
                       " torque noise, torque response, time delay and torque pulses, in the form of the"
                       " double_pendulum robustness leaderboard v2; overall score = mean over the categories;"
                       " and the peak torque the successful runs needed (median / max)."
                       " The controllers are built for the arm (--arm, default the paper's parameters (21)); the model error"
                       " category simulates other arms (m1 l1, J1, m2 l2, m2, J2 x0.75 ... 1.25, joint damping and"
                       " friction). Torque levels are scaled to the arm's gravity torque unless --unscaled.")
    p.add_argument("--controllers", nargs="+", default=list(CONTROLLER_NAMES),
                   metavar="NAME",
                   help=f"controllers to run: {', '.join(CONTROLLER_NAMES)}, spong-peak, traj:P1,P2,P3 (the paper's"
                   " method with that plan), spong:LIMIT, robust2:KEY=VALUE,... with KEY of "
                   f"{', '.join(ROBUST2_OPTIONS)} (e.g. robust2:balancer=lqr,identify=false), or your own:"
                   " MODULE:NAME or PATH.py:NAME[:KEY=VALUE,...] (see --controller of simulate)"
                   f" (default: {' '.join(CONTROLLER_NAMES)})")
    p.add_argument("--arm", default=None, metavar="NAME|FILE.toml",
                   help="the two-link Acrobot to run on: a built-in arm (see `acrobot-mj arms`) or a TOML file; the"
                   " controllers are built for it and its elbow torque limit clips the applied torque (default: the"
                   " paper's arm)")
    p.add_argument("--unscaled", action="store_true",
                   help="double_pendulum's levels exactly (torque noise 0-1.1 N m, pulses 0.5-5 N m, damping -0.1-0.1"
                   " N m s/rad and friction -0.2-0.2 N m with their friction law, delay truncated to whole steps,"
                   " and their motor inertia Ir: 210 model runs) instead of levels scaled to the arm's gravity torque")
    p.add_argument("--protocol", choices=PROTOCOLS, default=None,
                   help="how a run steps: 'double_pendulum' = their simulator (the controller once per step, its"
                   " torque held over the step's RK4 stages, pulses only on the elbow as their input matrix has"
                   " it); 'acrobot-mj' = the controller at every RK4 stage, pulses on both joints at the stage"
                   " times. Default: double_pendulum with --unscaled, else acrobot-mj")
    p.add_argument("--categories", nargs="+", default=list(CATEGORIES), metavar="NAME",
                   help=f"categories to run, of {', '.join(CATEGORIES)} (default: all)")
    p.add_argument("--levels", type=int_in(2, MAX_LEVELS), default=21,
                   help=f"levels per category, 2 to {MAX_LEVELS} (default 21, as theirs)")
    p.add_argument("--reps", type=int_in(1, MAX_REPS), default=None,
                   help=f"runs per level of the noise categories, at most {MAX_REPS} (default 10)")
    p.add_argument("--profiles", type=int_in(1, MAX_PROFILES), default=50,
                   help=f"random pulse profiles, at most {MAX_PROFILES} (default 50, as theirs)")
    p.add_argument("--seed", type=int_in(0, SEED_MAX), default=0, help="root seed of every random run (default 0)")
    p.add_argument("--jobs", type=int_in(1, MAX_JOBS), default=None,
                   help=f"worker processes, at most {MAX_JOBS} (4 per core); never more than the runs (default: all"
                   f" cores, once the runs left would take more than {LOCAL_WORTH:g} s in this process)")
    add_scheduler_arg(p)
    p.add_argument("--out-dir", default=None, help="write robustness.json, robustness.md, robustness.png (a heatmap"
                   " per category) and, with the model category, robustness_model.png (a heatmap per quantity)")
    add_format_arg(p)
    p.add_argument("--replot", metavar="DIR", default=None,
                   help="only redraw the figures of the robustness.json in DIR, into DIR, without running anything;"
                   " the other options are ignored")
    p.add_argument("--json", action="store_true", help="print the scores as one JSON object")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(handler="robustness")  # acrobot_mj.cli.run.robustness runs it
