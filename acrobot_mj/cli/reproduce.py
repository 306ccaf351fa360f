"""``acrobot-mj reproduce``: the paper's runs, figures, claims table and video."""

from __future__ import annotations

from acrobot_mj.cli._common import add_format_arg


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
    p.set_defaults(handler="reproduce")  # acrobot_mj.cli.run.reproduce runs it
