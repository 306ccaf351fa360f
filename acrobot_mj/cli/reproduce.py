"""``acrobot-mj reproduce``: the paper's runs, figures, claims table and video."""

from __future__ import annotations

from acrobot_mj.cli._format import show_progress, quantity
from acrobot_mj.cli._common import add_format_arg
from acrobot_mj.viz.gl import require_rendering

def _cmd_reproduce(args) -> int:
    import shlex

    from acrobot_mj.studies.reproduce import claims_markdown, reproduce, write_outputs  # CLI start-up: mujoco loads when the command runs, not for --help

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


def _reproduce_outputs(args) -> list:
    from pathlib import Path

    from acrobot_mj.studies.reproduce import output_names  # CLI start-up: mujoco loads when the command runs, not for --help

    return [Path(args.out_dir) / name for name in output_names(args.fmt).values()]


def register(sub) -> None:
    p = sub.add_parser("reproduce", help="reproduce the paper: runs p = (0.5, 4, 8) (23) and p = (0.5, 9, 5) (26),"
                       " figures, claims table",
                       description="Runs the paper's trajectories p = (0.5, 4, 8) (23) and p = (0.5, 9, 5) (26), the scipy reference, and writes Fig. 2, 4, 5, 6"
                       " (PNG, PDF or SVG: --format), the claims table (Markdown, JSON) and the video of p = (0.5, 9, 5) (26) (swingup_p26.mp4, with its"
                       " frame at 0.5 s as swingup_p26.png) and index.html, one page of them all that opens from disk in a"
                       " browser, into --out-dir.")
    p.add_argument("--out-dir", default="results", help="output folder (default ./results)")
    p.add_argument("--check-mass-matrix", action="store_true",
                   help="compare MuJoCo's mass matrix with N(q) at every controller call")
    add_format_arg(p)
    p.set_defaults(func=_cmd_reproduce, outputs=_reproduce_outputs)
