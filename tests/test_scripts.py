"""The example scripts in scripts/ run headless and produce what they say."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from acrobot_mj.sim.runner import SimLog

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def run(name, *args, cwd):
    return subprocess.run([sys.executable, str(SCRIPTS / name), *map(str, args)], check=True, capture_output=True,
                          text=True, cwd=cwd)


@pytest.mark.slow
def test_reproduce_paper_script(tmp_path):
    out = run("reproduce_paper.py", tmp_path / "res", cwd=tmp_path)
    assert "(26) switched at 4.1" in out.stdout
    assert {p.name for p in (tmp_path / "res").iterdir()} >= {
        "fig2_planned_trajectory.png", "fig4_response_p23.png", "fig5_response_p26.png", "fig6_endpoint_p26.png",
        "claims.md", "claims.json", "swingup_p26.mp4", "swingup_p26.png"}


def test_custom_run_script_saves_its_log(tmp_path, monkeypatch, capsys):
    """Run as ``__main__`` in this process: the script renders nothing, so no fresh process is needed to choose
    an OpenGL backend before mujoco's import (reproduce_paper.py above needs one)."""
    import runpy

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", [str(SCRIPTS / "custom_run.py"), str(tmp_path / "res")])
    runpy.run_path(str(SCRIPTS / "custom_run.py"), run_name="__main__")
    assert "switched" in capsys.readouterr().out
    a, b = SimLog.load(tmp_path / "res" / "custom_run.npz"), SimLog.load(tmp_path / "res" / "custom_run.csv")
    np.testing.assert_array_equal(a.table(), b.table())
    assert a.t[-1] == pytest.approx(10.0, abs=1e-9) and len(a.t) == 10001


def _torque_law_every_eigenvalue(rl, arms, samples, seed=0):
    """scripts/robustness_limits.py's torque-law search as first written: every gain's eigenvalues on every
    variation."""
    import math

    import control

    A = np.array([rl.dynamics.linearize(p)[0] for p in arms])
    B = np.array([rl.dynamics.linearize(p)[1][:, 0] for p in arms])
    A0, B0 = rl.dynamics.linearize(rl.PAPER)
    K0 = np.asarray(control.lqr(A0, B0, np.diag((10.0, 10.0, 1.0, 1.0)), 1.0)[0]).ravel()
    rng = np.random.default_rng(seed)
    best_margin, best_count, centre = math.inf, 0, K0
    for i in range(30):
        K = centre * np.exp(rng.normal(0.0, 3.0 if i < 10 else 0.3, (samples // 30, 4)))
        abscissa = np.linalg.eigvals(A[None] - B[None, :, :, None] * K[:, None, None, :]).real.max(-1)
        worst = abscissa.max(-1)
        j = int(np.argmin(worst))
        best_count = max(best_count, int((abscissa < 0).sum(-1).max()))
        if worst[j] < best_margin:
            best_margin, centre = float(worst[j]), K[j]
    return {"gains": samples, "most_stable": best_count, "best_worst_abscissa": best_margin,
            "best_gain": [float(x) for x in centre]}


@pytest.mark.parametrize("levels, samples, seed", [(5, 3000, 0), (9, 6000, 2)])
def test_the_screened_torque_law_search_is_the_search_on_every_eigenvalue(levels, samples, seed):
    """The script's screen (eigenvalues on a few variations first) gives the plain search's result bit for bit."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("robustness_limits", SCRIPTS / "robustness_limits.py")
    rl = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rl)
    arms = rl.variations(levels)
    assert rl.torque_law_search(arms, samples, seed) == _torque_law_every_eigenvalue(rl, arms, samples, seed)


@pytest.mark.slow
def test_robustness_limits_script_backs_the_readme(shared_tvlqr_designs):
    """scripts/robustness_limits.py (full size, about 15 s) gives the numbers docs/robustness.md's "what caps the score"
    quotes: no gain holds all 105 variations (torque law: the best worst case is not stable; robust2's law: 96 of
    495 pole sets' best), a 7 N m, 70 ms shoulder pulse needs 1.7 to 2.3 rad of elbow swing, the nominal
    balancer's and the critical shoulder damping, and the friction limit cycle's size."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("robustness_limits", SCRIPTS / "robustness_limits.py")
    rl = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rl)
    out = rl.measure()
    readme = " ".join((SCRIPTS.parent / "docs" / "robustness.md").read_text().split())  # line breaks as spaces
    assert out["variations"] == 105
    t = out["torque_law"]
    assert t["gains"] == 90000 and t["most_stable"] < 105 and t["best_worst_abscissa"] > 0
    assert "90 000 gains found none" in readme
    p = out["pfl_law"]
    assert p["pole_sets"] == 495 and f"the best of {p['pole_sets']} pole sets holds {p['most_stable']}" in readme
    assert p["min_K1_over_K2"] > 2.0
    run = out["swingup_runaway_s"]
    assert (f"more than 10 kN m after {run['2 ms']:.3f} s at a 2 ms step and after {run['0.5 ms']:.3f} s at a"
            " 0.5 ms step") in readme
    peaks = out["impulse"]["peak_q2_rad"]
    assert len(peaks) == 5 and f"of {min(peaks.values()):.1f} to {max(peaks.values()):.1f} rad" in readme
    d = out["shoulder_damping"]
    assert 0.5 < d["nominal_pfl_unstable_above"] < d["critical"] and d["zero"] < d["unstable_pole_undamped"]
    assert f"turns unstable above {d['nominal_pfl_unstable_above']:.2f} N m s/rad" in readme
    assert (f"zero sqrt(d2 / N12) = {d['zero']:.2f} 1/s and the falling shoulder the unstable pole"
            f" {d['unstable_pole_undamped']:.2f} 1/s") in readme
    assert f"meet at beta = {d['critical']:.2f} N m s/rad" in readme
    cyc = out["friction_limit_cycle"]
    q2 = [v["max_q2"] for v in cyc.values()]
    assert len(q2) == 4 and all(a < b for a, b in zip(q2, q2[1:]))  # grows with the friction
    quoted = ", ".join(f"{v['max_q2']:.2f} rad at {c} N m" for c, v in cyc.items())
    assert quoted in readme


def test_bench_search_script_prints_its_measurements(tmp_path):
    """scripts/bench_search.py at a tiny size: one JSON object of the sizes asked for, every rate positive."""
    import json

    out = json.loads(run("bench_search.py", "--candidates", 16, "--repeats", 2, "--bare-steps", 200,
                         cwd=tmp_path).stdout)
    assert out["candidates"] == 16 and out["repeats"] == 2
    assert all(len(v) == 2 for v in out["per_repeat"].values())
    assert min(out["candidate_steps_per_s"], out["candidates_per_s"], out["bare_steps_per_s"], out["speedup"]) > 0


@pytest.mark.slow
def test_update_readme_script_finds_the_pages_as_it_would_write_them(tmp_path):
    """scripts/update_readme.py on a copy of the checkout's pages and committed outputs writes nothing: every
    generated table of README.md and the docs pages is already what the script makes of them."""
    import shutil

    root = SCRIPTS.parent
    shutil.copytree(root / "docs", tmp_path / "docs")
    shutil.copy(root / "README.md", tmp_path / "README.md")
    (tmp_path / "scripts").mkdir()
    shutil.copy(SCRIPTS / "update_readme.py", tmp_path / "scripts" / "update_readme.py")
    before = {p: p.read_bytes() for p in tmp_path.rglob("*.md")}
    out = subprocess.run([sys.executable, str(tmp_path / "scripts" / "update_readme.py")], check=True,
                         capture_output=True, text=True, cwd=tmp_path).stdout
    assert out == ""
    assert {p: p.read_bytes() for p in tmp_path.rglob("*.md")} == before
