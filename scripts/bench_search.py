#!/usr/bin/env python3
"""Benchmark of the batched search evaluator against bare mj_step, side by side.

Usage: .venv/bin/python scripts/bench_search.py [--candidates 2000] [--repeats 5]
Prints one JSON object (medians over the repeats); see acrobot_mj.studies.bench.search_benchmark.
"""

import argparse

from acrobot_mj.cli._common import print_json
from acrobot_mj.studies.bench import search_benchmark as benchmark

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--candidates", type=int, default=2000, help="candidates per repeat (default 2000)")
    ap.add_argument("--repeats", type=int, default=5, help="repeats; medians are reported (default 5)")
    ap.add_argument("--bare-steps", type=int, default=20000, help="mj_step calls per repeat (default 20000)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    print_json(benchmark(candidates=a.candidates, repeats=a.repeats, bare_steps=a.bare_steps, seed=a.seed))
