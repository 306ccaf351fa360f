"""``acrobot-mj bench``: speed figures measured side by side."""

from __future__ import annotations

from acrobot_mj.studies.bench import run
from acrobot_mj.cli._common import print_json, int_in
from acrobot_mj.cli._format import quantity, fields
from acrobot_mj.errors import ParameterError

#: the unit of a figure, by the end of its key (the first pattern that matches)
_UNITS = ((r"_steps_per_s$", "steps/s"), (r"_candidates_per_s(_\d+_workers?)?$", "candidates/s"),
          (r"_runs_per_s$", "runs/s"), (r"_stages_per_s$", "stages/s"), (r"_fps$", "frames/s"),
          (r"_s_per_task$", "s per task"), (r"_s$", "s"),
          (r"_speedup$", "x"))


def _row(key: str, value) -> tuple[str, str]:
    """A figure as ``(key, value with its unit)``, to 3 significant digits (the repeats vary in the 2nd or 3rd)."""
    import re

    if not isinstance(value, float):
        return key, "not measured (--size below 1)" if value is None else str(value)
    unit = next((u for pattern, u in _UNITS if re.search(pattern, key)), "")
    return key, quantity(value, unit, sig=3).replace(" x", "x")


def _flat(res: dict, prefix: str = ""):
    """``(key, value)`` of every figure, a nested dict's as ``outer.inner`` (its per-repeat lists left out)."""
    for k, v in res.items():
        if isinstance(v, dict):
            if k != "per_repeat":
                yield from _flat(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def _cmd_bench(args) -> int:
    if not (0 < args.size <= 100):
        raise ParameterError(f"--size must be in (0, 100], got {args.size}")
    res = run(size=args.size, repeats=args.repeats)
    if args.json:
        print_json(res)
    else:
        print(fields(_row(k, v) for k, v in _flat(res)), end="")
    return 0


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
    p.set_defaults(func=_cmd_bench)
