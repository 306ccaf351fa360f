"""The search, one engine for every arm: the evaluator against MuJoCo (the paper's arm with simulate +
HybridController, any arm with PlannedController), its closed form against its n-link model, the margin, map,
optimize, verify, robustness, the CLI."""

import csv
import functools
import math
from pathlib import Path

import numba
import numpy as np
import pytest

from acrobot_mj import ParameterError
import dataclasses
import json

from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.studies import search
from acrobot_mj.studies.search import evaluator, verification
from acrobot_mj.studies.search.common import flat_row, paper_candidates
from acrobot_mj.cli import main
from acrobot_mj.arm import paper_model
from acrobot_mj.controllers.paper import PAPER_ALPHA, PAPER_KD, PAPER_KP, HybridController, in_box, pd_tracking_torque
from acrobot_mj.controllers.planned import Plan, PlannedController, box_ratio_kernel
from acrobot_mj.sim.runner import simulate
from acrobot_mj.controllers.trajectory import PAPER_23, PAPER_26, Trajectory, planned_terms
from test_readme import run_group, shown_command


class TrackingOnly:
    """The paper's tracker (16) without the switch: the reference trajectory of the margin."""

    phases = ("tracking",)

    def __init__(self, trajectory):
        self.hybrid = HybridController(trajectory)

    def reset(self):
        pass

    def __call__(self, t, z):
        return self.hybrid.tracking_torque(t, z), 0


def ratio_of_log(z, alpha=PAPER_ALPHA):
    """Box ratio of (13) with MATLAB rem, computed directly on logged states (shape (n, 4))."""
    e = np.column_stack([np.fmod(z[:, 0], 2 * math.pi), np.fmod(z[:, 1] + 2 * math.pi, 2 * math.pi), z[:, 2:]])
    return np.max(np.abs(e) / np.asarray(alpha), axis=1)


THREE = "three-link-passive-first"
PAPER_26_P, PAPER_23_P = (0.5, 9.0, 5.0), (0.5, 4.0, 8.0)


def paper_eval_of(p, **kw):
    """The one engine on the paper's arm for the paper's candidates (m, 3)."""
    return search.evaluate("paper", paper_candidates(p), **kw)


def n_link_paper_arm():
    """The paper's arm with a 1000 N m torque limit, which the evaluator does not apply: the same dynamics, evaluated
    by the n-link branch (the closed form serves only lossless two-link Acrobots)."""
    arm = ARMS["paper"]
    return arm.replace(links=(arm.links[0], dataclasses.replace(arm.links[1], torque_limit=1000.0)))


#: the tests reading a module fixture below are in its pytest-xdist group: it is made on one worker only
PAPER_EVAL = pytest.mark.xdist_group("search-paper-eval")
THREE_LINK_SAMPLE = pytest.mark.xdist_group("search-three-link-sample")


@pytest.fixture(scope="module")
def paper_eval():
    return paper_eval_of([[0.5, 9.0, 5.0], [0.5, 4.0, 8.0]])


@pytest.fixture(scope="module")
def mujoco26():
    c = HybridController(PAPER_26)
    return c, simulate(c, duration=10.0)


def test_box_ratio_is_the_box(rng):
    """in_box(z) <=> box_ratio(z) <= 1, for both folding rules, at random states around the box."""
    a = np.array(PAPER_ALPHA)
    n = 20000
    k = rng.integers(-2, 3, size=(n, 2)) * 2 * math.pi
    z = np.column_stack([k[:, 0] + rng.normal(0, 0.06, n), -2 * math.pi + k[:, 1] + rng.normal(0, 0.06, n),
                         rng.normal(0, 0.12, n), rng.normal(0, 0.12, n)])
    for use_rem in (True, False):
        box = in_box(z[:, 0], z[:, 1], z[:, 2], z[:, 3], 0.0, -2 * math.pi, *a, use_rem)
        qe = np.array([0.0, -2 * math.pi])
        r = np.array([box_ratio_kernel(row[:2], row[2:], qe, a, use_rem) for row in z])
        assert 300 < box.sum() < n - 300  # both sides of the boundary are exercised
        np.testing.assert_array_equal(box, r <= 1.0)


@PAPER_EVAL
def test_paper_runs_agree_with_mujoco(paper_eval, mujoco26):
    """(26) switches at MuJoCo's stage time with MuJoCo's peak torque; (23) never switches (as in MuJoCo)."""
    c, r = mujoco26
    row = paper_eval.row(0, flat=True)
    assert row["switched"] and row["switch_time"] == pytest.approx(c.switch.time, abs=1e-9)
    assert row["switch_time"] == pytest.approx(4.108, abs=5e-4) and row["peak_torque"] == pytest.approx(282, abs=1)
    tracking = r.log.phase == 0
    assert row["peak_torque"] == pytest.approx(np.max(np.abs(r.log.tau[tracking])), rel=1e-9)
    r23 = simulate(HybridController(PAPER_23), duration=10.0)
    assert not r23.summary.switched and not paper_eval.switched[1] and paper_eval.status[1] == 0
    assert paper_eval.peak_torque[1, 0] == pytest.approx(r23.summary.peak_torque[0], rel=1e-9)
    # early stop: (26) integrated up to the switch plus the margin window; (23) to the horizon
    # (26) switches at a stage-4 time, 4.108 s = the start of step 4108: the window runs from there
    assert paper_eval.steps[0] == round(4.108 / 1e-3) + round(search.WINDOW / 1e-3)
    assert paper_eval.steps[1] == 10000


@PAPER_EVAL
def test_margin_is_depth_on_the_tracking_only_mujoco_run(paper_eval):
    """margin = 1 - min box ratio over the window after entry (success) / over the horizon (failure)."""
    ts = paper_eval.switch_time[0]
    log = simulate(TrackingOnly(PAPER_26), duration=ts + search.WINDOW + 0.1).log
    win = (log.t >= ts - 1e-9) & (log.t <= ts + search.WINDOW + 1e-9)
    ref = 1.0 - np.min(ratio_of_log(log.z[win]))
    assert 0.3 < paper_eval.margin[0] <= 1.0
    assert paper_eval.margin[0] == pytest.approx(ref, abs=1e-8)
    log23 = simulate(TrackingOnly(PAPER_23), duration=10.0).log
    assert paper_eval.margin[1] == pytest.approx(1.0 - np.min(ratio_of_log(log23.z)), abs=1e-8)
    assert paper_eval.margin[1] < 0


@pytest.mark.slow
def test_verdicts_and_switch_times_agree_with_mujoco_on_random_candidates():
    """A stratified random sample (half switched, half not): verdicts and switch times as in MuJoCo."""
    rng = np.random.default_rng(7)
    lo, hi = np.array(search.SEARCH_BOUNDS).T
    horizon = 6.0
    ev = paper_eval_of(lo + (hi - lo) * rng.random((3000, 3)), horizon=horizon)
    pick = np.concatenate([rng.choice(np.flatnonzero(ev.switched), 6, replace=False),
                           rng.choice(np.flatnonzero(~ev.switched), 4, replace=False)])
    robust = 0
    for i in pick:
        c = HybridController(Trajectory(*ev.p[i]))
        s = simulate(c, duration=horizon).summary
        if abs(ev.margin[i]) >= search.MARGIN_THRESHOLD:
            robust += 1
            assert s.switched == ev.switched[i], ev.row(i, flat=True)
            if s.switched:
                assert abs(s.switch_time - ev.switch_time[i]) <= search.SWITCH_TIME_TOL
                assert abs(s.switch_time - ev.switch_time[i]) <= 1e-9  # the same integrator: the same stage
    assert robust >= 7


@pytest.mark.parametrize("arm, pool, seed", [("paper", 1500, 3), (THREE, 40, 1)])
def test_verify_reports_agreement(arm, pool, seed):
    rep = search.verify(arm, 4, seed=seed, horizon=3.0, pool=pool)
    assert rep["samples"] == 4 and len(rep["rows"]) == 4
    for row in rep["rows"]:
        if abs(row["margin"]) >= search.MARGIN_THRESHOLD:
            assert row["switched"] == row["mujoco_switched"] and row["agrees"], row
    if arm == "paper":
        assert rep["switched"] == 2 and rep["verdict_agreement_above_threshold"] == 1.0
        assert rep["max_switch_time_difference"] <= 1e-9
        assert all(row["switched"] == row["mujoco_switched"] and row["agrees"] for row in rep["rows"])


@pytest.mark.parametrize("p, match", [
    ([[1.0, 9, 5]], "p1 in the open interval"),
    ([[0.5, -1, 5]], "p2 > 0"),
    ([[0.5, 9, 0]], "p3 > 0"),
    ([[0.5, np.nan, 5]], "finite"),
    ([[0.5, 9]], r"shape \(n, 3\)"),
])
def test_bad_candidates_are_refused(p, match):
    with pytest.raises(ParameterError, match=match):
        paper_eval_of(p)


def test_pareto_front_is_the_non_dominated_set(rng):
    ts, pk = rng.random(300), rng.random(300)
    front = search.pareto_front(ts, pk)
    dominated = [any((ts[j] <= ts[i]) and (pk[j] <= pk[i]) and (ts[j] < ts[i] or pk[j] < pk[i]) for j in range(300))
                 for i in range(300)]
    assert sorted(front.tolist()) == [i for i in range(300) if not dominated[i]]
    assert np.all(np.diff(ts[front]) > 0) and np.all(np.diff(pk[front]) < 0)


def test_interrupt_keeps_what_was_evaluated(monkeypatch):
    real, calls = evaluator.evaluate, []

    def flaky(arm, p, **kw):
        calls.append(len(p))
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(arm, p, **kw)

    monkeypatch.setattr(evaluator, "evaluate", flaky)
    p = search.paper_grid(0.5, [8.0, 9.0, 10.0], [5.0, 6.0])
    ev, interrupted = search.evaluate_chunked("paper", p, chunk=2, horizon=5.0)
    assert interrupted and len(ev) == 2 and np.array_equal(ev.plans, p[:2])


def test_optimize_is_reproducible_and_reports_only_mujoco_confirmed():
    kw = dict(max_torque=300.0, budget=600, seed=11, top=1, front_size=2, horizon=6.0)
    a, b = search.optimize("paper", **kw), search.optimize("paper", **kw)
    assert np.array_equal(a.evaluations.p, b.evaluations.p) and a.candidates == b.candidates
    assert a.candidates, "600 candidates should find a robust swing-up under 300 N m"
    best = flat_row(a.candidates[0])
    s = simulate(HybridController(Trajectory(best["p1"], best["p2"], best["p3"])), duration=6.0).summary
    assert s.switched and abs(s.switch_time - best["switch_time"]) <= 1e-9
    assert best["peak_torque"] <= 300 and best["margin"] >= search.MARGIN_THRESHOLD
    feasible = a.evaluations.switched & (a.evaluations.peak_torque[:, 0] <= 300) & (a.evaluations.margin >= 0.05)
    assert best["switch_time"] == pytest.approx(np.min(a.evaluations.switch_time[feasible]))


@pytest.mark.parametrize("flag, value", [("--p2", "1:2"), ("--p2", "5:2:4"), ("--p3", "0:3:4"), ("--p3", "1:3:x"),
                                         ("--p1", "1.5")])
def test_map_range_errors_are_one_line(capsys, flag, value, tmp_path):
    assert main(["search", "map", flag, value, "--out-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "error" in err
    assert ("A:B:N" in err) if flag != "--p1" else ("open interval (0, 1)" in err)


@PAPER_EVAL
def test_map_cli_writes_png_and_csv(tmp_path, capsys, paper_eval):
    import matplotlib.image as mpimg

    assert main(["search", "map", "--p1", "0.5", "--p2", "8:10:3", "--p3", "4:6:3", "--out-dir", str(tmp_path)]) == 0
    with open(tmp_path / "search_map_p1_0.5.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 9 and rows[0].keys() >= {"p1", "p2", "p3", "switched", "switch_time", "margin"}
    r26 = next(r for r in rows if float(r["p2"]) == 9 and float(r["p3"]) == 5)
    assert float(r26["switch_time"]) == paper_eval.switch_time[0]
    img = mpimg.imread(tmp_path / "search_map_p1_0.5.png")
    assert img.shape[0] > 300 and img[..., :3].std() > 0.05


def test_benchmark_reports_side_by_side_figures():
    from acrobot_mj.studies.bench import search_benchmark

    b = search_benchmark(candidates=16, repeats=1, bare_steps=200, horizon=1.0)
    assert b["speedup"] == pytest.approx(b["candidate_steps_per_s"] / b["bare_steps_per_s"])
    assert b["model"] == {"integrator": "RK4", "timestep": 0.001} and b["threads"] >= 1


def test_robustness_separates_the_paper_choices():
    """(26) survives 1 % changes of p; (23) fails for all of them (it misses the box by far)."""
    r26, r23 = (paper_candidates(p)[0] for p in (PAPER_26_P, PAPER_23_P))
    assert search.robustness("paper", r26, rel=0.01, samples=64)["switched_fraction"] == 1.0
    assert search.robustness("paper", r23, rel=0.01, samples=64, horizon=6.0)["switched_fraction"] == 0.0
    # the same for any arm: a Plan and its rows are the same candidate
    plan = Plan.for_arm(ARMS["paper"], [list(PAPER_26_P) + [-1]])
    assert search.robustness("paper", plan, samples=64) == search.robustness("paper", r26, samples=64)


def test_best_known_candidate_is_confirmed_by_mujoco():
    """The search's answer (docs/search.md): a verified candidate that switches sooner than (26) with less torque
    than [11]."""
    from acrobot_mj.controllers.paper import HybridController
    from acrobot_mj.studies.search import BEST_KNOWN, best_known_candidate
    from acrobot_mj.sim.runner import simulate

    tr = best_known_candidate()
    assert (tr.p1, tr.p2, tr.p3) == BEST_KNOWN
    r = simulate(HybridController(tr), duration=10.0)
    s = r.summary
    assert s.switched and s.switch_time < 4.108 - 0.3 and s.balanced
    pre = r.log.t < s.switch_time
    assert np.max(np.abs(r.log.tau[pre])) <= 180.0
    ev = paper_eval_of(np.array([BEST_KNOWN]))
    assert abs(ev.switch_time[0] - s.switch_time) <= 1e-9 and ev.margin[0] >= search.MARGIN_THRESHOLD


# --- optimize: whole-step verification, the budget, Ctrl-C, bounded sizes ----------------------------------

def _on_whole_step(t, h=1e-3):
    return abs(t / h - round(t / h)) < 1e-6


def test_whole_steps_is_the_shortest_whole_step_duration_covering_the_request():
    """Stage-grid times (t += h accumulated, half steps) + a settle time, rounded up to whole steps."""
    h, t = 1e-3, 0.0
    for i in range(1, 9000):
        t += h  # how the evaluator and MuJoCo advance time: round-off accumulates
        for stage in (t, t + 0.5 * h):
            d = search.whole_steps(stage + 4.0, h)
            assert _on_whole_step(d, h) and stage + 4.0 - 1e-9 <= d < stage + 4.0 + h - 1e-9
    assert search.whole_steps(1e-6, h) == pytest.approx(h)  # at least one step


def test_simulate_accepts_round_off_but_not_a_half_step():
    """What verification hands to simulate(): an accumulated whole-step time runs; a half step is refused."""
    t = 0.0
    for _ in range(300):
        t += 1e-3
    assert t != 0.3
    log = simulate(HybridController(PAPER_26), duration=t).log
    assert len(log.t) == 301 and log.t[-1] == pytest.approx(0.3, abs=1e-12)
    with pytest.raises(ParameterError, match="whole number of timesteps"):
        simulate(HybridController(PAPER_26), duration=0.3005)


#: the searches of the whole-step tests, each run once per worker (:func:`_optimized`): every test reading them is
#: in this pytest-xdist group, so that they are made on one worker only
OPTIMIZED = pytest.mark.xdist_group("search-optimized")
OPTIMIZE_KW = dict(max_torque=180.0, top=2, front_size=4)


@functools.lru_cache(maxsize=None)
def _search(seed, budget):
    return search.optimize("paper", budget=budget, seed=seed, **OPTIMIZE_KW)


@functools.lru_cache(maxsize=None)
def _optimized(seed, budget):
    r = _search(seed, budget)
    return r._replace(candidates=[flat_row(c) for c in r.candidates], rejected=[flat_row(c) for c in r.rejected],
                      front=[flat_row(c) for c in r.front])


@pytest.mark.slow
@OPTIMIZED
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("budget", [200, 600])
def test_optimize_verifies_switches_between_whole_steps(seed, budget):
    """Candidates switching at a half step (RK4 stages 2, 3) are verified in MuJoCo for whole steps."""
    r = _optimized(seed, budget)
    assert not r.interrupted and len(r.evaluations) == budget
    assert r.candidates and r.front
    for row in r.candidates + r.rejected + r.front:
        assert row["mujoco_duration"] >= row["switch_time"] + 4.0 - 1e-9 and _on_whole_step(row["mujoco_duration"])
    for c in r.candidates:
        assert c["agrees"] and c["mujoco_switch_time"] == pytest.approx(c["switch_time"], abs=1e-9)
        assert c["mujoco_peak_torque"] <= 180.0 and c["mujoco_balanced"]


@OPTIMIZED
def test_optimize_seeds_include_half_step_switches():
    """The runs above do exercise half-step switch times (the case simulate() refuses as a duration)."""
    times = [row["switch_time"] for seed in (0, 1, 2) for budget in (200, 600)
             for row in _optimized(seed, budget).candidates + _optimized(seed, budget).front]
    assert sum(not _on_whole_step(t) for t in times) >= 3


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_optimize_cli_writes_its_outputs(tmp_path, capsys, seed):
    import json

    out = tmp_path / "o"
    assert main(["search", "optimize", "--max-torque", "180", "--seed", str(seed), "--budget", "300",
                 "--out-dir", str(out), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["evaluated"] == 300 and not rep["interrupted"] and rep["candidates"]
    with open(out / "optimize_candidates.csv") as f:
        assert len(list(csv.DictReader(f))) == len(rep["candidates"])
    with open(out / "pareto_front.csv") as f:
        assert len(list(csv.DictReader(f))) == rep["pareto_front"]["points"] > 0
    assert (out / "pareto_front.png").stat().st_size > 10000


@pytest.mark.parametrize("budget", [100, 101, 200, 255, 257, 999, 20000])
def test_optimize_evaluates_exactly_its_budget(budget):
    r = search.optimize("paper", budget=budget, seed=3, horizon=0.3, front_size=1)  # short runs: a cheap count
    assert len(r.evaluations) == budget
    assert len(np.unique(r.evaluations.p, axis=0)) == budget


@pytest.mark.parametrize("budget", [99, 0, -5, 1_000_001, 2.5, True, "200"])
def test_optimize_refuses_budgets_it_cannot_honour(budget):
    with pytest.raises(ParameterError, match="budget must be an integer from 100 to 1000000"):
        search.optimize("paper", budget=budget)


def test_optimize_cli_refuses_a_small_budget_in_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:  # refused by the parser, before any work
        main(["search", "optimize", "--budget", "50", "--out-dir", str(tmp_path / "o")])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--budget: must be an integer from 100 to 1000000" in err
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def _interrupt_after(monkeypatch, name, calls):
    """Make <name> (the evaluator's evaluate, verification's mujoco_run) raise KeyboardInterrupt at its
    ``calls``-th call (once); returns the call counter."""
    module = evaluator if name == "evaluate" else verification
    real, count = getattr(module, name), []

    def flaky(*args, **kw):
        count.append(1)
        if len(count) == calls:
            raise KeyboardInterrupt
        return real(*args, **kw)

    monkeypatch.setattr(module, name, flaky)
    return count


def _outputs(out):
    with open(out / "optimize_candidates.csv") as f:
        cands = list(csv.DictReader(f))
    with open(out / "pareto_front.csv") as f:
        front = list(csv.DictReader(f))
    import matplotlib.image as mpimg

    assert mpimg.imread(out / "pareto_front.png").shape[0] > 300
    assert not list(out.glob(".*"))  # no temporary file left
    return cands, front


@pytest.mark.slow
@pytest.mark.parametrize("stage, name, calls", [
    ("refinement", "evaluate", 4),      # call 1 is the sample, 2-9 the refinement rounds
    ("verification", "mujoco_run", 3),  # the 3rd MuJoCo run
])
def test_ctrl_c_keeps_what_was_found_and_writes_the_outputs(monkeypatch, tmp_path, capsys, stage, name, calls):
    """The CLI: exit 130, and the CSVs and the PNG are written, complete, with what was verified."""
    import json

    _interrupt_after(monkeypatch, name, calls)
    out = tmp_path / "o"
    assert main(["search", "optimize", "--max-torque", "180", "--seed", "1", "--budget", "600",
                 "--out-dir", str(out), "--json"]) == 130
    rep = json.loads(capsys.readouterr().out)
    assert rep["interrupted"]
    cands, front = _outputs(out)
    assert len(cands) == len(rep["candidates"]) and len(front) == rep["pareto_front"]["points"]
    assert [float(c["p1"]) for c in cands] == [c["p1"] for c in rep["candidates"]]
    for c in cands:  # every kept candidate is complete: verified and scored
        assert c["mujoco_switch_time"] and c["robustness_1pct"] and c["mujoco_balanced"] == "1"
    if stage == "refinement":  # the sample (300) and two rounds of 32 (2 per elite)
        assert rep["evaluated"] == 300 + 2 * 32 and rep["candidates"] and front
    else:  # MuJoCo runs 1 and 2 verified, the 3rd interrupted: what was verified is kept, the rest skipped
        assert rep["evaluated"] == 600 and len(rep["candidates"]) + rep["rejected_by_mujoco"] == 2
        assert rep["candidates"] and not front


def test_ctrl_c_during_sampling_keeps_the_chunks_evaluated(monkeypatch):
    _interrupt_after(monkeypatch, "evaluate", 2)  # the 2nd chunk of 1024 of the Latin-hypercube sample
    r = search.optimize("paper", max_torque=180.0, budget=2100, seed=1, top=2, front_size=4, horizon=5.0)
    assert r.interrupted and len(r.evaluations) == 1024 and r.candidates and r.front


@OPTIMIZED
def test_ctrl_c_during_the_front_keeps_the_candidates_and_the_front_so_far(monkeypatch):
    """Interrupted at the 3rd MuJoCo run of the front: the candidates and the first two front points of the same
    search uninterrupted (the whole-step tests' run, :func:`_search`; its front has 4 points)."""
    full = _search(0, 600)
    n = len(full.candidates) + len(full.rejected)
    _interrupt_after(monkeypatch, "mujoco_run", n + 3)
    r = search.optimize("paper", budget=600, seed=0, **OPTIMIZE_KW)
    assert r.interrupted and r.candidates == full.candidates and r.front == full.front[:2]


def test_map_refuses_an_oversized_axis_before_allocating(tmp_path, capsys):
    """--p2 1:20:100000000 is refused at once, naming the flag and the limit, without allocating its grid."""
    import tracemalloc

    for args, names in ((["--p2", "1:20:100000000"], ("--p2",)), (["--p3", "1:20:5000000"], ("--p3",)),
                        (["--p2", "1:20:2000", "--p3", "1:20:1000"], ("--p2", "--p3"))):
        tracemalloc.start()
        try:
            code = main(["search", "map", *args, "--out-dir", str(tmp_path / "m")])
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        err = capsys.readouterr().err.strip()
        assert code == 2 and "\n" not in err and str(search.MAX_GRID) in err
        assert all(n in err for n in names), err
        assert peak < 50e6, f"{args}: {peak / 1e6:.0f} MB allocated before refusing"
    assert not (tmp_path / "m").exists() or not any((tmp_path / "m").iterdir())


def _is_the_search_md_run(words):
    """``acrobot-mj search optimize --max-torque 180 ... --json`` on the paper's arm at the default budget."""
    if not (words[0].endswith("acrobot-mj") and words[1:3] == ["search", "optimize"]):
        return False
    torque = words[words.index("--max-torque") + 1] if "--max-torque" in words else None
    return torque == "180" and "--arm" not in words and "--json" in words and "--budget" not in words


#: the pages' run of docs/search.md's result (docs/cli.md), if they show one: its test reads that run
README_SEARCH_MD = shown_command(_is_the_search_md_run)


@pytest.mark.slow
@pytest.mark.xdist_group(run_group(README_SEARCH_MD) if README_SEARCH_MD else "search-optimize-180")
def test_readme_optimize_result_reproduces(readme_runs, capsys, tmp_path):
    """`acrobot-mj search optimize --max-torque 180 --seed 0` (budget 20000) finds BEST_KNOWN again, with the
    figures docs/search.md quotes and its table, whose (26) row is the evaluator's on (26) (about a minute on 2
    cores). The pages' run of it (docs/cli.md), else one here."""
    from pathlib import Path

    from test_readme import marked_block

    if README_SEARCH_MD is not None:
        run, _ = readme_runs(README_SEARCH_MD)
        assert run.returncode == 0, run.stderr[-2000:]
        rep = json.loads(run.stdout)
    else:
        assert main(["search", "optimize", "--max-torque", "180", "--seed", "0", "--json", "--out-dir",
                     str(tmp_path / "o")]) == 0
        rep = json.loads(capsys.readouterr().out)
    best = rep["candidates"][0]
    assert rep["seed"] == 0 and rep["max_torque"] == 180.0
    assert (best["p1"], best["p2"], best["p3"]) == search.BEST_KNOWN and rep["evaluated"] == rep["budget"] == 20000
    page = Path(__file__).resolve().parents[1] / "docs" / "search.md"
    readme = " ".join(page.read_text().split())
    p = f"p = ({best['p1']:.4f}, {best['p2']:.3f}, {best['p3']:.3f})"
    assert p in readme and f"switch at **{best['switch_time']:.3f} s**" in readme
    assert f"margin {best['margin']:.2f}" in readme and f"**{best['peak_torque']:.0f} N m**" in readme
    assert f"MuJoCo confirms it (switch {best['mujoco_switch_time']:.3f} s, {best['mujoco_peak_torque']:.1f} N m" \
        in readme
    assert f"only {best['robustness_1pct']:.0%} of the variants".replace("%", " %") in readme
    paper = paper_eval_of(np.array([[0.5, 9.0, 5.0]])).row(0, flat=True)
    paper["robustness_1pct"] = search.robustness("paper", paper_candidates(PAPER_26_P)[0], rel=0.01,
                                                 seed=0)["switched_fraction"]
    rows = [f"| {name} | {p} | {c['switch_time']:.3f} s | {c['peak_torque']:.0f} N m | {c['margin']:.2f} |"
            f" {c['robustness_1pct']:.0%} |".replace("%", " %")
            for name, p, c in (("the paper's (26)", "(0.5, 9, 5)", paper),
                               ("search best", f"({best['p1']:.4f}, {best['p2']:.3f}, {best['p3']:.3f})", best))]
    assert marked_block(page, "search").strip().splitlines()[2:] == rows  # the page's table, row by row


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="finds the worker processes in /proc")
def test_sigterm_stops_search_optimize_as_every_command_stops(tmp_path):
    """SIGTERM (or SIGHUP) is not Ctrl-C: the search does not keep and write what it found, it stops with the one
    line and exit status 128 + 15 of every command, and writes nothing. Sent while the candidates are evaluated
    (on two local Dask workers: their processes show that the evaluation has begun)."""
    import signal
    import subprocess
    import sys
    import time

    def workers(pid):
        found = []
        for entry in Path("/proc").iterdir():
            try:
                stat = (entry / "stat").read_text()
                if int(stat.rsplit(")", 1)[1].split()[1]) == pid and b"spawn_main" in (entry / "cmdline").read_bytes():
                    found.append(entry.name)
            except (OSError, ValueError):
                continue
        return found

    p = subprocess.Popen([Path(sys.executable).parent / "acrobot-mj", "search", "optimize", "--arm",
                          "three-link-passive-first", "--budget", "4000", "--jobs", "2", "--out-dir", "o"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        deadline = time.monotonic() + 120
        while len(workers(p.pid)) < 2:
            assert p.poll() is None and time.monotonic() < deadline, p.communicate()
            time.sleep(0.1)
        time.sleep(1.0)
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=60)
    finally:
        p.kill()
        p.wait()
    assert p.returncode == 128 + signal.SIGTERM, (p.returncode, out, err[-2000:])
    assert len(err.strip().splitlines()) == 1 and err.startswith("acrobot-mj search: terminated by SIGTERM"), err
    assert out == "" and not list((tmp_path / "o").glob("*"))


# --- any arm: the three-link arm beside the paper's ---------------------------------------------------------

def test_the_closed_form_agrees_with_the_n_link_model_on_the_paper_arm():
    """The engine's two models of the paper's arm: its closed form (1)-(8) and the n-link model."""
    p = np.array([PAPER_26_P, PAPER_23_P])
    new, old = search.evaluate(n_link_paper_arm(), paper_candidates(p)), paper_eval_of(p)
    assert new.switched.tolist() == old.switched.tolist() == [True, False]
    assert abs(new.switch_time[0] - old.switch_time[0]) <= 1e-9 and abs(new.switch_time[0] - 4.108) <= 1e-9
    np.testing.assert_allclose(new.peak_torque, old.peak_torque, rtol=1e-9)
    np.testing.assert_allclose(new.margin, old.margin, rtol=0, atol=1e-9)  # in box half-widths
    assert new.steps.tolist() == old.steps.tolist()


def test_the_closed_form_verdicts_agree_with_the_n_link_model_on_random_candidates():
    rng = np.random.default_rng(7)
    lo, hi = np.array(search.SEARCH_BOUNDS).T
    p = lo + (hi - lo) * rng.random((200, 3))
    new, old = search.evaluate(n_link_paper_arm(), paper_candidates(p)), paper_eval_of(p)
    sure = np.abs(new.margin) >= 1e-6
    assert sure.sum() >= 190 and new.switched.sum() >= 3 and (~new.switched).sum() >= 100
    assert (new.switched[sure] == old.switched[sure]).all()
    both = new.switched & old.switched
    np.testing.assert_allclose(new.switch_time[both], old.switch_time[both], atol=1e-9, rtol=0)
    np.testing.assert_allclose(new.peak_torque[both], old.peak_torque[both], rtol=1e-9)
    assert (new.status == old.status)[sure].all()


# The reference of the engine's array code on the paper's arm: the same loop on scalars, written out stage by stage
# (the RK4 stage and combination in MuJoCo's order, the latch at the first stage in the box (13), the margin over
# the step starts, the early stop after the window), with the same closed-form physics functions.


@numba.njit(error_model="numpy")
def _scalar_two_link(p1, p2, p3, nsteps, h, wsteps, Kp, Kd, a, k):
    q1, q2, v1, v2, q2s, q2e = math.pi, 0.0, 0.0, 0.0, 0.0, -2.0 * math.pi
    t, ts, peak, rmin, stop, steps, diverged, switched = 0.0, np.nan, 0.0, np.inf, nsteps, 0, False, False
    for i in range(nsteps):
        if i >= stop:
            break
        tau = 0.0
        y1, y2, w1, w2 = q1, q2, v1, v2
        kq1, kq2, kv1, kv2 = np.zeros(4), np.zeros(4), np.zeros(4), np.zeros(4)
        for s in range(4):
            if s > 0:
                c = 1.0 if s == 3 else 0.5
                y1, y2 = q1 + h * (c * kq1[s - 1]), q2 + h * (c * kq2[s - 1])
                w1, w2 = v1 + h * (c * kv1[s - 1]), v2 + h * (c * kv2[s - 1])
            ts_s = t if s == 0 else (t + 0.5 * h if s < 3 else t + h)
            e1, e2 = np.fmod(y1, 2.0 * math.pi), np.fmod(y2 - q2e, 2.0 * math.pi)
            r = max(max(max(abs(e1) / a[0], abs(e2) / a[1]), abs(w1) / a[2]), abs(w2) / a[3])
            if not switched and in_box(y1, y2, w1, w2, 0.0, q2e, a[0], a[1], a[2], a[3], True):
                switched, ts, stop = True, ts_s, i + wsteps + (1 if s == 3 else 0)
                rmin = min(rmin, r)
            if s == 0:
                rmin = min(rmin, r)
            ref, ref_d, ref_dd = planned_terms(ts_s, p1, p2, p3, q2s, q2e)
            tau = pd_tracking_torque(y1, y2, w1, w2, ref, ref_d, ref_dd, Kp, Kd, k)
            if s == 0 and not switched:
                peak = max(peak, abs(tau))
            g1, g2, h1, h2 = paper_model.drift_input_terms(y1, y2, w1, w2, k)
            kq1[s], kq2[s], kv1[s], kv2[s] = w1, w2, g1 + h1 * tau, g2 + h2 * tau
        b0, b1 = 1.0 / 6.0, 1.0 / 3.0
        q1 = q1 + h * (((b0 * kq1[0] + b1 * kq1[1]) + b1 * kq1[2]) + b0 * kq1[3])
        q2 = q2 + h * (((b0 * kq2[0] + b1 * kq2[1]) + b1 * kq2[2]) + b0 * kq2[3])
        v1 = v1 + h * (((b0 * kv1[0] + b1 * kv1[1]) + b1 * kv1[2]) + b0 * kv1[3])
        v2 = v2 + h * (((b0 * kv2[0] + b1 * kv2[1]) + b1 * kv2[2]) + b0 * kv2[3])
        t, steps = t + h, steps + 1
        if not (abs(v1) < 1e4 and abs(v2) < 1e4 and abs(q1) < 1e9 and abs(q2) < 1e9):
            diverged = True
            break
    if not diverged:
        if not switched and in_box(q1, q2, v1, v2, 0.0, q2e, a[0], a[1], a[2], a[3], True):
            switched, ts = True, t
        e1, e2 = np.fmod(q1, 2.0 * math.pi), np.fmod(q2 - q2e, 2.0 * math.pi)
        rmin = min(rmin, max(max(max(abs(e1) / a[0], abs(e2) / a[1]), abs(v1) / a[2]), abs(v2) / a[3]))
    return ts, peak, 1.0 - rmin, 2 if diverged else (1 if switched else 0), steps


@pytest.mark.slow
def test_the_engine_is_the_scalar_two_link_loop_bit_for_bit():
    """On the paper's arm the engine (arrays on the stack, any n) computes exactly the scalar loop: every figure of
    600 of 2000 random candidates (every one that switches, the others in draw order) is bit for bit that of
    :func:`_scalar_two_link` (a pure-Python loop, the test's cost: the candidates that run the whole horizon)."""
    rng = np.random.default_rng(11)
    lo, hi = np.array(search.SEARCH_BOUNDS).T
    p = lo + (hi - lo) * rng.random((2000, 3))
    ev = paper_eval_of(p)
    i = np.sort(np.concatenate([np.flatnonzero(ev.switched), np.flatnonzero(~ev.switched)[:600 - ev.switched.sum()]]))
    k, a = paper_model.coefficients(ARMS["paper"].to_params()), np.array(PAPER_ALPHA)
    ref = np.array([_scalar_two_link(*row, 10000, 1e-3, 500, PAPER_KP, PAPER_KD, a, k) for row in p[i]])
    assert ev.switched[i].sum() >= 20 and (ev.status[i] == 0).sum() >= 250 and len(i) == 600
    assert np.array_equal(ev.switch_time[i], ref[:, 0], equal_nan=True)
    assert np.array_equal(ev.peak_torque[i, 0], ref[:, 1]) and np.array_equal(ev.margin[i], ref[:, 2])
    assert ev.status[i].tolist() == ref[:, 3].astype(int).tolist()
    assert ev.steps[i].tolist() == ref[:, 4].astype(int).tolist()


@pytest.fixture(scope="module")
def three_link_sample():
    """A small random search on the three-link arm: candidates the evaluator calls sure successes and failures."""
    arm = ARMS[THREE]
    ev = search.optimize(arm, budget=200, top=0, front_size=0, horizon=4.0, max_torque=1e3).evaluations  # no MuJoCo
    return arm, ev


@THREE_LINK_SAMPLE
def test_three_link_evaluator_agrees_with_mujoco(three_link_sample):
    arm, ev = three_link_sample
    ok = np.flatnonzero(ev.switched & (ev.margin >= search.MARGIN_THRESHOLD))
    bad = np.flatnonzero(~ev.switched & (ev.margin <= -search.MARGIN_THRESHOLD))
    assert ok.size >= 10 and bad.size >= 10
    ok, bad = ok[np.linspace(0, ok.size - 1, 4).astype(int)], bad[:2]
    for i in np.concatenate([ok, bad]):
        plan = Plan.for_arm(arm, ev.plans[i])
        # a switched run stops just after the switch: the stabilizer (19) does not catch every switch state
        duration = search.whole_steps(ev.switch_time[i] + 0.01) if ev.switched[i] else 4.0
        s = simulate(PlannedController(arm, plan), duration=duration).summary
        assert s.switched == bool(ev.switched[i])
        if s.switched:
            assert abs(s.switch_time - ev.switch_time[i]) <= 1e-3


@THREE_LINK_SAMPLE
def test_three_link_peak_torque_and_margin_are_those_of_the_tracking_only_mujoco_run(three_link_sample):
    """peak = max |tau| of each motor up to the switch; margin = 1 - min box ratio over the window, both read
    off a MuJoCo run of the tracker alone."""
    arm, ev = three_link_sample
    i = int(np.flatnonzero(ev.switched & (ev.margin >= search.MARGIN_THRESHOLD))[0])
    ctrl = PlannedController(arm, Plan.for_arm(arm, ev.plans[i]))

    class TrackingOnly:
        arm, plan = ctrl.arm, ctrl.plan

        def reset(self):
            pass

        def __call__(self, t, z):
            return ctrl.tracking_torque(t, z), 0

    ts = ev.switch_time[i]
    log = simulate(TrackingOnly(), duration=search.whole_steps(ts + search.WINDOW + 0.1)).log
    before = log.t < ts - 1e-9
    np.testing.assert_allclose(np.abs(log.tau[before]).max(axis=0), ev.peak_torque[i], rtol=1e-9)
    win = (log.t >= ts - 1e-9) & (log.t <= ts + search.WINDOW + 1e-9)
    n = arm.n
    r = [box_ratio_kernel(z[:n], z[n:], ctrl.qe, np.array(ctrl.alpha), True) for z in log.z[win]]
    # the entry state may be a mid-step stage state, which the log does not hold: the log's minimum is an upper bound
    assert 1.0 - min(r) <= ev.margin[i] + 1e-9 and 1.0 - min(r) >= ev.margin[i] - 0.05


@pytest.mark.parametrize("cands, match", [
    (np.ones((2, 1, 4)), r"candidate 0, joint 2: .* must be p1 in the open interval"),
    ([[[0.5, 9.0, 5.0, -0.5]]], r"whole number of end turns"),
    ([[[0.5, -9.0, 5.0, -1]]], r"p2 > 0"),
    (np.ones((2, 2, 4)), r"shape \(m, 1, 4\)"),
])
def test_bad_plans_are_refused(cands, match):
    with pytest.raises(ParameterError, match=match):
        search.evaluate("paper", cands)


def _is_three_link_search(words):
    """``acrobot-mj search optimize --arm THREE --json --out-dir DIR`` at the default torque limit."""
    return (words[0].endswith("acrobot-mj") and words[1:3] == ["search", "optimize"] and "--arm" in words
            and words[words.index("--arm") + 1:][:1] == [THREE] and "--json" in words and "--out-dir" in words
            and "--max-torque" not in words)


#: the pages' three-link search (docs/more-links.md), if they show one: the test of its outputs reads that run
#: (tests/test_readme.py runs it anyway; the run is shared, not repeated)
README_THREE_LINK = shown_command(_is_three_link_search)


@pytest.mark.slow
@pytest.mark.xdist_group(run_group(README_THREE_LINK) if README_THREE_LINK else "search-three-link-cli")
def test_optimize_cli_finds_plans_that_simulate_switches_and_balances(tmp_path, capsys, readme_runs):
    """`search optimize --arm THREE --json`: ranked candidates whose plan files simulate, switch and balance; the
    pages' run of it (README_THREE_LINK), else one here at budget 300 (measured: limit 100 N m gives 5 verified
    plans, switch ~1.57 s, peaks ~86 and ~22 N m)."""
    import shlex

    if README_THREE_LINK is not None:
        run, work = readme_runs(README_THREE_LINK)
        assert run.returncode == 0, run.stderr[-2000:]
        rep, words = json.loads(run.stdout), shlex.split(README_THREE_LINK.partition(" #")[0])
        budget = int(words[words.index("--budget") + 1]) if "--budget" in words else 20000
        out = work / words[words.index("--out-dir") + 1]
    else:
        budget, work, out = 300, tmp_path, tmp_path / "o"
        assert main(["search", "optimize", "--arm", THREE, "--json", "--budget", "300", "--out-dir", str(out)]) == 0
        rep = json.loads(capsys.readouterr().out)
    assert rep["max_torque"] == search.DEFAULT_MAX_TORQUE and rep["evaluated"] == budget
    cands = rep["candidates"]
    assert cands and [c["rank"] for c in cands] == list(range(1, len(cands) + 1))
    times = [c["switch_time"] for c in cands]
    assert times == sorted(times)
    first = cands[0]
    assert max(first["mujoco_peak_torque"]) <= rep["max_torque"] and first["mujoco_balanced"]
    path = tmp_path / "p.json"
    path.write_text(json.dumps(first["plan"]))
    plan = Plan.load(path)
    assert plan == Plan.load(out / "plan_1.json") == Plan.load(work / first["plan_file"])
    arm = ARMS[THREE]
    s = simulate(PlannedController(arm, plan), duration=search.whole_steps(first["switch_time"] + 4.0)).summary
    assert s.switched and s.balanced and abs(s.switch_time - first["switch_time"]) <= search.SWITCH_TIME_TOL
    assert max(s.peak_torque) < 1e3
    assert (out / "optimize_candidates_three-link-passive-first.csv").is_file()


def test_map_cli_for_an_arm_writes_the_grid(tmp_path, capsys):
    argv = ["search", "map", "--arm", THREE, "--joint", "3", "--x", "p1", "--y", "p3", "--x-range", "0.3:0.6:2",
            "--y-range", "4:6:2", "--out-dir", str(tmp_path), "--json"]
    assert main(argv) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["evaluated"] == 4 and rep["grid"] == [2, 2]
    import csv

    with open(rep["csv"]) as f:
        rows = list(csv.DictReader(f))
    assert [(float(r["p1"]), float(r["p3"])) for r in rows] == [(0.3, 4.0), (0.3, 6.0), (0.6, 4.0), (0.6, 6.0)]
    ev = search.evaluate(THREE, [[[0.5, 9.0, 5.0, -1], [0.6, 9.0, 6.0, -1]]])  # joint 3 mapped, joint 2 (26)
    assert rows[3]["status"] == search.STATUS[int(ev.status[0])]
    assert float(rows[3]["margin"]) == pytest.approx(ev.margin[0], rel=1e-12)
    from pathlib import Path

    assert Path(rep["png"]).stat().st_size > 10_000


def test_paper_arm_map_is_the_two_link_map(tmp_path, capsys):
    outs = []
    for extra in ([], ["--arm", "paper"]):
        d = tmp_path / f"run{len(outs)}"
        assert main(["search", "map", *extra, "--p2", "8:10:3", "--p3", "4:6:3", "--out-dir", str(d), "--json"]) == 0
        rep = json.loads(capsys.readouterr().out)
        outs.append(((d / "search_map_p1_0.5.csv").read_text(), rep["fastest"], rep["paper"]))
    assert outs[0] == outs[1]


@pytest.mark.parametrize("argv, message", [
    (["search", "optimize", "--arm", "five-link"], r"arm must be a built-in name"),
    (["search", "map", "--arm", THREE, "--joint", "1"], r"--joint 1: not an active joint .*active joints: 2, 3"),
    (["search", "map", "--arm", THREE, "--x-range", "3:1:4"], r"--x-range must be A:B:N"),
    (["search", "map", "--arm", THREE, "--x", "p1", "--x-range", "0.5:2:3"], r"must be p1 in the open interval"),
    (["search", "map", "--arm", THREE, "--x", "p3"], r"two different ones of p1, p2, p3"),
    (["search", "map", "--arm", THREE, "--p2", "1:2:2"], r"--p2 is for the paper's arm"),
    (["search", "map", "--joint", "2"], r"--joint is for --arm other than the paper's"),
    (["search", "map", "--arm", THREE, "--plan", "missing.json"], r"cannot read the plan 'missing.json'"),
    (["search", "verify", "--arm", THREE, "--samples", "1000"], r"samples must be at most 400"),
])
def test_bad_search_input_for_an_arm_is_one_line(argv, message, capsys, tmp_path, monkeypatch):
    import re

    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and re.search(message, err), err
    assert not list(tmp_path.iterdir())


def test_optimize_in_a_used_folder_leaves_exactly_this_run_s_plans(tmp_path, main_cli):
    """A folder holding a previous run's plan_1.json ... plan_5.json: after a run that confirms no plan (a torque
    limit nothing meets), no plan file is left to pass for this run's; files the command does not write stay.
    (``main`` in this process: the files are the command's, not the process's; the command runs as a process in
    test_sigterm_stops_search_optimize_as_every_command_stops and the README's.)"""

    old = {"joints": [{"joint": j, "p1": 0.5, "p2": 9.0, "p3": 5.0, "start": 0.0, "end_turns": -1} for j in (2, 3)]}
    for rank in range(1, 6):
        (tmp_path / f"plan_{rank}.json").write_text(json.dumps(old))
    mine = {"plan_final.json": json.dumps(old), "plan_x.json": "mine", "notes.json": "{}"}
    for name, text in mine.items():
        (tmp_path / name).write_text(text)
    rc, out, err = main_cli("search", "optimize", "--arm", THREE, "--budget", "100", "--max-torque", "0.001", "--json",
                            "--out-dir", tmp_path)
    assert rc == 0, err[-2000:]
    rep = json.loads(out)
    written = {Path(c["plan_file"]).name for c in rep["candidates"]}
    left = {p.name for p in tmp_path.glob("plan_*.json")} - set(mine)
    assert left == written == set()
    assert all((tmp_path / name).read_text() == text for name, text in mine.items())


def test_optimize_cli_takes_the_arm_files_torque_limit_as_its_default(tmp_path, main_cli):
    """`search optimize --arm FILE` without --max-torque: the search's torque limit is the smallest torque_limit of
    the file's motors (every motor's peak is held to it), not the default for arms without one."""
    from acrobot_mj.arm.description import to_toml

    arm = ARMS["three-link-passive-first"]
    links = [dataclasses.replace(link, torque_limit=limit) if link.active else link
             for link, limit in zip(arm.links, (None, 60.0, 45.0))]
    (tmp_path / "arm.toml").write_text(to_toml(arm.replace(links=tuple(links))))
    rc, out, err = main_cli("search", "optimize", "--arm", "arm.toml", "--json", "--budget", "100", "--out-dir", "o",
                            cwd=tmp_path)
    assert rc == 0, err
    rep = json.loads(out)
    assert rep["max_torque"] == 45.0
    assert all(max(c["mujoco_peak_torque"]) <= 45.0 for c in rep["candidates"])
