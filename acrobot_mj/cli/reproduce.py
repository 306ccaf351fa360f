"""``acrobot-mj reproduce``: the paper's runs, figures, claims table and video."""

from __future__ import annotations

def _cmd_reproduce(args) -> int:
    from acrobot_mj.viz.gl import require_rendering
    from acrobot_mj.studies.reproduce import claims_markdown, reproduce, write_outputs

    require_rendering()  # the video is written last: fail before the runs, not after them
    rep = reproduce(check_mass_matrix=args.check_mass_matrix, progress=True)
    paths = write_outputs(rep, args.out_dir, video=True, progress=True, fmt=args.fmt)
    print(claims_markdown(rep))
    s = rep.run26.summary
    print(f"(26): switched at {s.switch_time:.4f} s, peak torque {s.peak_torque:.1f} N m, balanced {s.balanced}")
    for name, path in paths.items():
        print(f"wrote {path}")
    return 0


def _reproduce_outputs(args) -> list:
    from pathlib import Path

    from acrobot_mj.studies.reproduce import output_names

    return [Path(args.out_dir) / name for name in output_names(args.fmt).values()]


def register(sub) -> None:
    from acrobot_mj.cli._common import add_format_arg

    p = sub.add_parser("reproduce", help="reproduce the paper: runs (23) and (26), figures, claims table",
                       description="Runs the paper's (23) and (26), the scipy reference, and writes Fig. 2, 4, 5, 6"
                       " (PNG, PDF or SVG: --format), the claims table (Markdown, JSON) and the video of (26) (swingup_p26.mp4, with its"
                       " frame at 0.5 s as swingup_p26.png) into --out-dir.")
    p.add_argument("--out-dir", default="results", help="output folder (default ./results)")
    p.add_argument("--check-mass-matrix", action="store_true",
                   help="compare MuJoCo's mass matrix with N(q) at every controller call")
    add_format_arg(p)
    p.set_defaults(func=_cmd_reproduce, outputs=_reproduce_outputs)
