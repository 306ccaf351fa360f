"""The handler of ``acrobot-mj bench``: speed figures measured side by side."""

from __future__ import annotations

from acrobot_mj.cli._common import print_json
from acrobot_mj.cli._format import quantity, fields
from acrobot_mj.errors import ParameterError
from acrobot_mj.studies.bench import run as run_benchmarks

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


def run(args) -> int:
    if not (0 < args.size <= 100):
        raise ParameterError(f"--size must be in (0, 100], got {args.size}")
    res = run_benchmarks(size=args.size, repeats=args.repeats)
    if args.json:
        print_json(res)
    else:
        print(fields(_row(k, v) for k, v in _flat(res)), end="")
    return 0
