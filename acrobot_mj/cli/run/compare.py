"""The handler of ``acrobot-mj compare``: the paper's method against the energy-based baseline."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from acrobot_mj.cli._common import print_json
from acrobot_mj.cli._format import show_progress, quantity
from acrobot_mj.studies.compare import compare, output_names, replot, table_markdown, write_outputs
from acrobot_mj.viz.gl import require_rendering


def outputs(args) -> list[Path]:
    """The files ``compare`` will write (checked by the CLI before the runs)."""
    names = output_names(args.fmt)
    if args.replot is not None:
        return [Path(args.replot) / names["overlay"]]
    return [Path(args.out_dir) / f for k, f in names.items() if k != "video" or not args.no_video]


def _summary(runs) -> str:
    """One line per controller before the long tables: the starts that reach the box and their median time."""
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


def run(args) -> int:
    if args.replot is not None:
        path = replot(args.replot, fmt=args.fmt)
        print(f"wrote {path}")
        return 0
    if not args.no_video:
        require_rendering()  # the video is the last output: fail before the runs, not after them
    runs = compare(args.controllers, starts=args.starts, seed=args.seed, duration=args.duration,
                   timesteps=args.timesteps, reference=not args.no_reference, jobs=args.jobs, scheduler=args.scheduler,
                   progress=show_progress(args), control_period=args.control_period)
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
