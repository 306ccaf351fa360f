"""``acrobot-mj bench``: speed figures measured side by side (the handler: :mod:`acrobot_mj.cli.run.bench`)."""

from __future__ import annotations

from acrobot_mj.cli._common import int_in


def register(sub) -> None:
    p = sub.add_parser("bench", help="benchmarks: bare MuJoCo step vs closed loop, search, render, reproduce",
                       description="Measures, in one process and side by side (median of --repeats), MuJoCo's bare"
                       " mj_step rate, the closed-loop rate with the paper's controller and their ratio, and the wall"
                       " time of the reproduction.")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--size", type=float, default=1.0, help="scale of the work (default 1; 0.01 for a smoke test,"
                   " which also skips the reproduce timing)")
    p.add_argument("--repeats", type=int_in(1, 100), default=5,
                   help="repeats per figure, at most 100; the median is reported (default 5)")
    p.set_defaults(handler="bench")  # acrobot_mj.cli.run.bench runs it
