"""``acrobot-mj bench``: speed figures measured side by side."""

from __future__ import annotations

from acrobot_mj.studies.bench import run

def _cmd_bench(args) -> int:
    from acrobot_mj.cli._common import print_json
    from acrobot_mj.errors import ParameterError

    if not (0 < args.size <= 100):
        raise ParameterError(f"--size must be in (0, 100], got {args.size}")
    res = run(size=args.size, repeats=args.repeats)
    if args.json:
        print_json(res)
    else:
        for k, v in res.items():
            print(f"{k:>42s}: {v:.4g}" if isinstance(v, float) else f"{k:>42s}: {v}")
    return 0


def register(sub) -> None:
    from acrobot_mj.cli._common import _int_in

    p = sub.add_parser("bench", help="benchmarks: bare MuJoCo step vs closed loop, search, render, reproduce",
                       description="Measures, in one process and side by side (median of --repeats), MuJoCo's bare"
                       " mj_step rate, the closed-loop rate with the paper's controller and their ratio, and the wall"
                       " time of the reproduction.")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--size", type=float, default=1.0, help="scale of the work (default 1; 0.01 for a smoke test,"
                   " which also skips the reproduce timing)")
    p.add_argument("--repeats", type=_int_in(1, 100), default=5,
                   help="repeats per figure, at most 100; the median is reported (default 5)")
    p.set_defaults(func=_cmd_bench)
