"""``acrobot-mj compare``: the paper's method against the energy-based baseline."""

from __future__ import annotations

from acrobot_mj.cli._format import show_progress, quantity

from acrobot_mj.studies.compare import DEFAULT_CONTROLLERS, DURATION, MAX_STARTS, Path, SEED, STARTS, TIMESTEPS, compare, output_names, replot, table_markdown, write_outputs
from acrobot_mj.cli._common import json, print_json, SEED_MAX, float_arg, int_in, add_format_arg, add_scheduler_arg
from acrobot_mj.viz.gl import require_rendering

def _outputs(args) -> list[Path]:
    """The files ``compare`` will write (checked by the CLI before the runs)."""
    names = output_names(args.fmt)
    if args.replot is not None:
        return [Path(args.replot) / names["overlay"]]
    return [Path(args.out_dir) / f for k, f in names.items() if k != "video" or not args.no_video]


def _summary(runs) -> str:
    """One line per controller before the long tables: the starts that reach the box and their median time."""
    import math

    import numpy as np

    lines = []
    for r in runs:
        t = np.array([math.inf if m["time_to_box"] is None else m["time_to_box"] for m in r.metrics])
        done = np.isfinite(t)
        peak = float(np.median([m["peak_torque"] for m in r.metrics]))
        when = f", median {quantity(float(np.median(t[done])), 's', resolution=1e-3)}" if done.any() else ""
        lines.append(f"{r.label}: {int(done.sum())} of {t.size} starts reach the box (13) and stay{when};"
                     f" median peak torque {quantity(peak, 'N m', sig=4)}")
    return "\n".join(lines)


def _cmd_compare(args) -> int:
    if args.replot is not None:
        path = replot(args.replot, fmt=args.fmt)
        print(f"wrote {path}")
        return 0
    if not args.no_video:
        require_rendering()  # the video is the last output: fail before the runs, not after them
    runs = compare(args.controllers, starts=args.starts, seed=args.seed, duration=args.duration,
                   timesteps=args.timesteps, reference=not args.no_reference, jobs=args.jobs, scheduler=args.scheduler,
                   progress=show_progress(args))
    paths = write_outputs(runs, args.out_dir, video=not args.no_video, progress=show_progress(args), fmt=args.fmt)
    if args.json:
        out = json.loads(paths["table_json"].read_text())
        out["files"] = {k: str(v) for k, v in paths.items()}
        print_json(out)
    else:
        print(_summary(runs))
        print()
        print(table_markdown(runs))
        for name, path in paths.items():
            print(f"wrote {path}")
    return 0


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
    p.add_argument("--jobs", type=int_in(1, 64), default=1,
                   help="worker processes, 1 to 64, never more than the runs (default 1)")
    add_scheduler_arg(p)
    p.add_argument("--duration", type=float_arg, default=DURATION, help="simulated time per run [s] (default 20)")
    p.add_argument("--out-dir", default="results/compare", help="output folder (default results/compare)")
    p.add_argument("--no-video", action="store_true", help="skip the side-by-side MP4")
    p.add_argument("--json", action="store_true", help="print one JSON object with every metric per controller")
    add_format_arg(p)
    p.add_argument("--replot", metavar="DIR", default=None,
                   help="only redraw the overlay figure of the compare.json in DIR, into DIR (re-simulates the one"
                   " run per controller that it shows, not the comparison); the other options are ignored")
    p.set_defaults(func=_cmd_compare, outputs=_outputs)
