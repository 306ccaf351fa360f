"""The benchmark runs end to end (a smoke test at a tiny size; no timing is asserted)."""

import json
import shlex
import subprocess
import sys

import pytest

from test_readme import README, readme_commands, run_group

KEYS = {"bare_steps_per_s", "closed_loop_steps_per_s", "closed_loop_ratio", "search_candidates_per_s",
        "search_speedup", "render_fps", "reproduce_s", "three_link_bare_steps_per_s",
        "three_link_batched_state_steps_per_s", "three_link_batched_ratio", "robustness_runs_per_s",
        "search_dask_candidates_per_s_1_worker", "search_dask_candidates_per_s_2_workers", "search_parallel_efficiency",
        "loop_s_per_task", "dask_s_per_task"}


def _readme_bench_command() -> str | None:
    """The README's `acrobot-mj bench --json` command, if it shows one."""
    for _, command in readme_commands(README.read_text()):
        words = shlex.split(command.partition(" #")[0])
        if words[0].endswith("acrobot-mj") and words[1:2] == ["bench"] and "--json" in words:
            return command
    return None


README_BENCH = _readme_bench_command()


def _bench_json(readme_runs) -> str:
    """stdout of an `acrobot-mj bench --json` run: the README's own (tests/test_readme.py runs it anyway; the run is
    shared, not repeated) or, when the README shows none, one at size 0.01 here."""
    if README_BENCH is not None:
        run, _ = readme_runs(README_BENCH)
    else:
        run = subprocess.run([sys.executable, "-m", "acrobot_mj.cli", "bench", "--json", "--size", "0.01",
                              "--repeats", "1"], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    return run.stdout


@pytest.mark.xdist_group(run_group(README_BENCH) if README_BENCH else "bench")  # the README run's worker
def test_bench_json_smoke(readme_runs):
    r = json.loads(_bench_json(readme_runs))
    assert KEYS <= set(r)
    for key in KEYS - {"reproduce_s"}:
        assert r[key] > 0
    assert r["closed_loop_ratio"] == r["closed_loop_steps_per_s"] / r["bare_steps_per_s"]
    assert r["three_link_arm"].startswith("three-link")


def test_bench_rejects_bad_size(main_cli):
    rc, _, err = main_cli("bench", "--size", "0")
    assert rc == 2 and "--size must be in (0, 100]" in err and len(err.splitlines()) == 1
