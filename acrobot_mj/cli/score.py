"""``acrobot-mj score``: the double_pendulum simulation leaderboard v2 criteria and score of controllers on an arm."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("score", help="double_pendulum simulation leaderboard v2 criteria and score",
                       description="Run each controller for 10 s at a 2 ms step from hanging at rest on the arm (its"
                       " elbow torque limit clips the applied torque) and compute the double_pendulum simulation"
                       " leaderboard v2 criteria (swing-up time with the tip above 0.9 (L1 + L2) to the end, energy,"
                       " torque cost, torque smoothness, velocity cost) and their score v2. --table writes their"
                       " published acrobot entries and these rows as Markdown.")
    p.add_argument("--arm", default=None, metavar="NAME|FILE.toml",
                   help="the two-link Acrobot: a built-in arm or a TOML file (default: the paper's)")
    p.add_argument("--controllers", nargs="+", default=["paper", "spong", "robust", "robust2"], metavar="SPEC",
                   help="controller specs, as --controller of simulate (default: paper spong robust robust2)")
    p.add_argument("--json", action="store_true", help="print the criteria and scores as one JSON object")
    p.add_argument("--table", default=None, metavar="FILE.md",
                   help="write their published leaderboard entries with these rows beside them (Markdown); in an"
                   " existing page, only the block between its generated-table markers is replaced (a page without them is"
                   " refused)")
    p.add_argument("--robustness-json", default=None, metavar="FILE",
                   help="a robustness.json (acrobot-mj robustness --out-dir) whose scores join the robustness"
                   " table of --table")
    p.set_defaults(handler="score")  # acrobot_mj.cli.run.score runs it
