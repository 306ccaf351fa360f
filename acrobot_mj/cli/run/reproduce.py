"""The handler of ``acrobot-mj reproduce``: the paper's runs, figures, claims table and video."""

from __future__ import annotations

import shlex
from pathlib import Path

from acrobot_mj.cli._format import show_progress, quantity
from acrobot_mj.studies.reproduce import claims_markdown, output_names, reproduce, write_outputs
from acrobot_mj.viz.gl import require_rendering


def run(args) -> int:
    require_rendering()  # the video is written last: fail before the runs, not after them
    rep = reproduce(check_mass_matrix=args.check_mass_matrix, progress=show_progress(args))
    command = f"acrobot-mj reproduce --out-dir {shlex.quote(args.out_dir)}" + (
        " --check-mass-matrix" if args.check_mass_matrix else "")
    paths = write_outputs(rep, args.out_dir, video=True, progress=show_progress(args), command=command, fmt=args.fmt)
    s = rep.run26.summary
    verdicts = [c.holds for c in rep.claims]
    print(f"claims of the paper: {verdicts.count(True)} hold, {verdicts.count(False)} fail, {verdicts.count(None)}"
          f" without a pass/fail reading (of {len(verdicts)}). (26): switched at"
          f" {quantity(s.switch_time, 's', resolution=1e-3)}, peak torque {quantity(s.peak_torque[0], 'N m', sig=4)},"
          f" balanced {s.balanced}\n")
    print(claims_markdown(rep))
    for name, path in paths.items():
        print(f"wrote {path}")
    return 0


def outputs(args) -> list:
    return [Path(args.out_dir) / name for name in output_names(args.fmt).values()]
