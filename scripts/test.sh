#!/usr/bin/env bash
# The test suite: set up (first time only), then run pytest on every core of this machine (pytest-xdist, one worker
# per core, --dist loadgroup: tests that share a run are in one xdist_group; tests/conftest.py fills numba's cache
# before the workers start). Extra arguments go to pytest after these, so they win: `-n 0` runs serially,
# `-k foo`, `-x` work as usual; with `-p no:xdist` no -n or --dist is added.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
parallel=(-n "$(.venv/bin/python -c 'import os; print(len(os.sched_getaffinity(0)))')" --dist loadgroup)
prev=
for arg in "$@"; do
  if [ "$arg" = "-pno:xdist" ] || { [ "$prev" = "-p" ] && [ "$arg" = "no:xdist" ]; }; then
    parallel=()
  fi
  prev=$arg
done
exec .venv/bin/python -m pytest "${parallel[@]}" "$@"
