"""The benchmark runs end to end (a smoke test at a tiny size; no timing is asserted)."""

import json
import subprocess
import sys

KEYS = {"bare_steps_per_s", "closed_loop_steps_per_s", "closed_loop_ratio", "search_candidates_per_s",
        "search_speedup", "render_fps", "reproduce_s", "three_link_bare_steps_per_s",
        "three_link_batched_state_steps_per_s", "three_link_batched_ratio"}


def test_bench_json_smoke():
    p = subprocess.run([sys.executable, "-m", "acrobot_mj.cli", "bench", "--json", "--size", "0.01", "--repeats", "1"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    assert KEYS <= set(r)
    for key in KEYS - {"reproduce_s"}:
        assert r[key] > 0
    assert r["closed_loop_ratio"] == r["closed_loop_steps_per_s"] / r["bare_steps_per_s"]
    assert r["three_link_arm"].startswith("three-link")


def test_bench_rejects_bad_size():
    p = subprocess.run([sys.executable, "-m", "acrobot_mj.cli", "bench", "--size", "0"], capture_output=True, text=True)
    assert p.returncode == 2 and "--size must be in (0, 100]" in p.stderr and len(p.stderr.splitlines()) == 1
