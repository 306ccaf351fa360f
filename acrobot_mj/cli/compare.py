"""``acrobot-mj compare``: the paper's method against the energy-based baseline."""

from __future__ import annotations

from acrobot_mj.cli._common import SEED_MAX, float_arg, int_in, add_control_period_arg, add_format_arg, add_scheduler_arg
from acrobot_mj.studies.compare_defaults import DEFAULT_CONTROLLERS, DURATION, MAX_STARTS, SEED, STARTS, TIMESTEPS
from acrobot_mj.studies.parallel import LOCAL_WORTH


def register(sub) -> None:
    p = sub.add_parser("compare", help="the paper's method vs the energy-based baseline, by the field's metrics",
                       description="Runs controllers on the same MuJoCo arm from seeded starts near hanging at rest"
                       " (22) (and from hanging at rest (22) exactly) at several RK4 timesteps and through the scipy DOP853 reference, and writes"
                       " metrics tables (Markdown, JSON), an overlay plot and a side-by-side MP4 of the first two"
                       " controllers. Controllers: paper, search-best, spong (20 N m), spong-peak (the paper's peak"
                       " torque), traj:P1,P2,P3, spong:LIMIT, robust, robust2[:KEY=VALUE,...], or your own"
                       " MODULE:NAME or PATH.py:NAME[:KEY=VALUE,...] (see --controller of simulate).")
    p.add_argument("--controllers", nargs="+", default=list(DEFAULT_CONTROLLERS), metavar="SPEC",
                   help="controller specs (default: %(default)s)")
    p.add_argument("--starts", type=int_in(1, MAX_STARTS), default=STARTS, help=f"number of seeded starts near hanging at rest (22) (1 to {MAX_STARTS};"
                   f" default {STARTS})")
    p.add_argument("--seed", type=int_in(0, SEED_MAX), default=SEED, help=f"seed of the starts (>= 0; default {SEED})")
    p.add_argument("--timesteps", type=float_arg, nargs="+", default=list(TIMESTEPS), metavar="H",
                   help="RK4 timesteps [s]; the tables use the finest (default: %(default)s)")
    p.add_argument("--no-reference", action="store_true", help="skip the scipy reference runs")
    add_control_period_arg(p)
    p.add_argument("--jobs", type=int_in(1, 64), default=None,
                   help="worker processes, 1 to 64, never more than the runs (default: all cores, once the runs left"
                   f" would take more than {LOCAL_WORTH:g} s in this process)")
    add_scheduler_arg(p)
    p.add_argument("--duration", type=float_arg, default=DURATION, help="simulated time per run [s] (default 20)")
    p.add_argument("--out-dir", default="results/compare", help="output folder (default results/compare)")
    p.add_argument("--no-video", action="store_true", help="skip the side-by-side MP4")
    p.add_argument("--json", action="store_true", help="print one JSON object with every metric per controller")
    add_format_arg(p)
    p.add_argument("--replot", metavar="DIR", default=None,
                   help="only redraw the overlay figure of the compare.json in DIR, into DIR (re-simulates the one"
                   " run per controller that it shows, not the comparison); the other options are ignored")
    p.set_defaults(handler="compare")  # acrobot_mj.cli.run.compare runs it
