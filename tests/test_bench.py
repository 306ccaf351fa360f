"""The benchmark runs end to end (a smoke test at a tiny size; no timing is asserted)."""

import json
import math
import subprocess
import sys

import pytest

from test_readme import run_group, shown_command

KEYS = {"bare_steps_per_s", "closed_loop_steps_per_s", "closed_loop_ratio", "search_candidates_per_s",
        "search_speedup", "render_fps", "reproduce_s", "compare_s", "three_link_bare_steps_per_s",
        "three_link_batched_state_steps_per_s", "three_link_batched_ratio", "robustness_runs_per_s",
        "search_dask_candidates_per_s_1_worker", "search_dask_candidates_per_s_2_workers", "search_parallel_efficiency",
        "loop_s_per_task", "dask_s_per_task", "robustness_s", "drake",
        "bare_rollout_state_steps_per_s", "bare_rollout_ratio"}


#: the pages' `acrobot-mj bench --json` command (README.md or docs/*.md), if they show one
README_BENCH = shown_command(lambda words: words[0].endswith("acrobot-mj") and words[1:2] == ["bench"]
                             and "--json" in words)


def _bench_json(readme_runs) -> str:
    """stdout of an `acrobot-mj bench --json` run: the pages' own (tests/test_readme.py runs it anyway; the run is
    shared, not repeated) or, when no page shows one, one at size 0.01 here."""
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
    for key in KEYS - {"reproduce_s", "compare_s", "drake"}:
        assert r[key] > 0
    assert r["reproduce_s"] is None and r["compare_s"] is None  # full size only
    assert r["closed_loop_ratio"] == r["closed_loop_steps_per_s"] / r["bare_steps_per_s"]
    drake = r["drake"]
    try:
        import pydrake  # noqa: F401
    except ImportError:
        assert drake == {"absent": "pip install acrobot-mj[drake]"}
    else:  # Drake's third-order Runge-Kutta evaluates the derivative three times a step
        assert drake["drake_stages_per_step"] == 3.0
        assert drake["repeats"] == len(drake["per_repeat"]["drake_stages_per_s"])
        assert min(drake["per_repeat"]["acrobot_mj_stages_per_s"]) <= drake["acrobot_mj_stages_per_s"] <= max(
            drake["per_repeat"]["acrobot_mj_stages_per_s"])
        assert drake["ratio"] > 0 and all(map(math.isfinite, drake["drake_final_state"]))
        bare = drake["per_repeat"]["mujoco_bare_stages_per_s"]  # MuJoCo alone, the ceiling beside Drake
        assert len(bare) == drake["repeats"] and min(bare) <= drake["mujoco_bare_stages_per_s"] <= max(bare)
        assert drake["bare_ratio"] > 0 and drake["closed_loop_of_bare"] > 0
    assert r["three_link_arm"].startswith("three-link")


def test_bench_rejects_bad_size(main_cli):
    rc, _, err = main_cli("bench", "--size", "0")
    assert rc == 2 and "--size must be in (0, 100]" in err and len(err.splitlines()) == 1


@pytest.mark.xdist_group(run_group(README_BENCH) if README_BENCH else "bench")
def test_the_performance_page_is_the_committed_bench_run(readme_runs):
    """docs/performance.md's table is `performance_markdown` of docs/performance/bench.json, the committed output
    of a full-size `acrobot-mj bench --json`, and that file has every figure today's bench reports."""
    from pathlib import Path

    from acrobot_mj.studies.bench import performance_markdown
    from test_readme import marked_block

    root = Path(__file__).resolve().parents[1]
    committed = json.loads((root / "docs" / "performance" / "bench.json").read_text())
    assert set(json.loads(_bench_json(readme_runs))) == set(committed)
    assert committed["reproduce_s"] is not None and committed["compare_s"] is not None  # a full-size run
    assert marked_block(root / "docs" / "performance.md", "performance").strip() == \
        performance_markdown(committed).strip()
