"""The batched evaluator for any arm against the 2-link evaluator and MuJoCo; optimize, robustness, map, verify, CLI."""

import dataclasses
import json

import numpy as np
import pytest

from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.cli import main
from acrobot_mj.controllers.planned import Plan, PlannedController
from acrobot_mj.sim.runner import simulate
from acrobot_mj.studies import arm_search, search

THREE = "three-link-passive-first"
PAPER_26, PAPER_23 = (0.5, 9.0, 5.0), (0.5, 4.0, 8.0)


def as_plans(p):
    """2-link candidates (m, 3) as plans of the paper's arm (m, 1, 4), end angle -2 pi as in (12)."""
    p = np.asarray(p, float)
    return np.concatenate([p[:, None, :], -np.ones((len(p), 1, 1))], axis=2)


def test_paper_arm_agrees_with_the_two_link_kernel():
    p = np.array([PAPER_26, PAPER_23])
    new, old = arm_search.evaluate(ARMS["paper"], as_plans(p)), search.evaluate(p)
    assert new.switched.tolist() == old.switched.tolist() == [True, False]
    assert abs(new.switch_time[0] - old.switch_time[0]) <= 1e-9 and abs(new.switch_time[0] - 4.108) <= 1e-9
    np.testing.assert_allclose(new.peak_torque[:, 0], old.peak_torque, rtol=1e-9)
    np.testing.assert_allclose(new.margin, old.margin, rtol=0, atol=1e-9)  # in box half-widths
    assert new.steps.tolist() == old.steps.tolist()


def test_paper_arm_verdicts_agree_with_the_two_link_kernel_on_random_candidates():
    rng = np.random.default_rng(7)
    lo, hi = np.array(search.SEARCH_BOUNDS).T
    p = lo + (hi - lo) * rng.random((200, 3))
    new, old = arm_search.evaluate("paper", as_plans(p)), search.evaluate(p)
    sure = np.abs(new.margin) >= 1e-6
    assert sure.sum() >= 190 and new.switched.sum() >= 3 and (~new.switched).sum() >= 100
    assert (new.switched[sure] == old.switched[sure]).all()
    both = new.switched & old.switched
    np.testing.assert_allclose(new.switch_time[both], old.switch_time[both], atol=1e-9, rtol=0)
    np.testing.assert_allclose(new.peak_torque[both, 0], old.peak_torque[both], rtol=1e-9)
    assert (new.status == old.status)[sure].all()


@pytest.fixture(scope="module")
def three_link_sample():
    """A small random search on the three-link arm: candidates the evaluator calls sure successes and failures."""
    arm = ARMS[THREE]
    ev = arm_search.optimize(arm, budget=200, top=0, horizon=4.0, max_torque=1e3).evaluations  # no verification
    return arm, ev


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


def test_three_link_peak_torque_and_margin_are_those_of_the_tracking_only_mujoco_run(three_link_sample):
    """peak = max |tau| of each motor up to the switch; margin = 1 - min box ratio over the window, both read
    off a MuJoCo run of the tracker alone."""
    from acrobot_mj.controllers.planned import box_ratio_kernel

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


def test_robustness_is_the_two_link_robustness_on_the_paper_arm():
    for p in (PAPER_26, PAPER_23):
        a = arm_search.robustness("paper", as_plans([p])[0], samples=64, horizon=6.0)
        b = search.robustness(list(p), samples=64, horizon=6.0)
        assert a == b
    assert arm_search.robustness("paper", as_plans([PAPER_26])[0], samples=64)["switched_fraction"] == 1.0


@pytest.mark.parametrize("cands, match", [
    (np.ones((2, 1, 4)), r"candidate 0, joint 2: .* must be p1 in the open interval"),
    ([[[0.5, 9.0, 5.0, -0.5]]], r"whole number of end turns"),
    ([[[0.5, -9.0, 5.0, -1]]], r"p2 > 0"),
    (np.ones((2, 2, 4)), r"shape \(m, 1, 4\)"),
])
def test_bad_candidates_are_refused(cands, match):
    from acrobot_mj.errors import ParameterError

    with pytest.raises(ParameterError, match=match):
        arm_search.evaluate("paper", cands)


def test_optimize_cli_finds_plans_that_simulate_switches_and_balances(tmp_path, capsys):
    # measured: budget 300, limit 100 N m gives 5 verified plans (switch ~1.57 s, peaks ~86 and ~22 N m) in ~30 s
    assert main(["search", "optimize", "--arm", THREE, "--json", "--budget", "300", "--out-dir", str(tmp_path)]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["max_torque"] == arm_search.DEFAULT_MAX_TORQUE and rep["evaluated"] == 300
    cands = rep["candidates"]
    assert cands and [c["rank"] for c in cands] == list(range(1, len(cands) + 1))
    times = [c["switch_time"] for c in cands]
    assert times == sorted(times)
    first = cands[0]
    assert max(first["mujoco_peak_torque"]) <= rep["max_torque"] and first["mujoco_balanced"]
    path = tmp_path / "p.json"
    path.write_text(json.dumps(first["plan"]))
    plan = Plan.load(path)
    assert plan == Plan.load(tmp_path / "plan_1.json") == Plan.load(first["plan_file"])
    arm = ARMS[THREE]
    s = simulate(PlannedController(arm, plan), duration=search.whole_steps(first["switch_time"] + 4.0)).summary
    assert s.switched and s.balanced and abs(s.switch_time - first["switch_time"]) <= search.SWITCH_TIME_TOL
    assert max(s.peak_torque) < 1e3
    assert (tmp_path / "optimize_candidates_three-link-passive-first.csv").is_file()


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
    ev = arm_search.evaluate(THREE, [[[0.5, 9.0, 5.0, -1], [0.6, 9.0, 6.0, -1]]])  # joint 3 mapped, joint 2 (26)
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


def test_verify_for_an_arm_reports_agreement():
    rep = arm_search.verify(THREE, 4, seed=1, horizon=3.0, pool=40)
    assert rep["samples"] == 4 and len(rep["rows"]) == 4
    for r in rep["rows"]:
        if abs(r["margin"]) >= search.MARGIN_THRESHOLD:
            assert r["agrees"], r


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
def test_bad_arm_search_input_is_one_line(argv, message, capsys, tmp_path, monkeypatch):
    import re

    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and re.search(message, err), err
    assert not list(tmp_path.iterdir())


def test_optimize_in_a_used_folder_leaves_exactly_this_run_s_plans(tmp_path):
    """A folder holding a previous run's plan_1.json ... plan_5.json: after a run that confirms no plan (a torque
    limit nothing meets), no plan file is left to pass for this run's; files the command does not write stay."""
    import subprocess
    import sys
    from pathlib import Path

    old = {"joints": [{"joint": j, "p1": 0.5, "p2": 9.0, "p3": 5.0, "start": 0.0, "end_turns": -1} for j in (2, 3)]}
    for rank in range(1, 6):
        (tmp_path / f"plan_{rank}.json").write_text(json.dumps(old))
    mine = {"plan_final.json": json.dumps(old), "plan_x.json": "mine", "notes.json": "{}"}
    for name, text in mine.items():
        (tmp_path / name).write_text(text)
    run = subprocess.run([Path(sys.executable).parent / "acrobot-mj", "search", "optimize", "--arm", THREE,
                          "--budget", "100", "--max-torque", "0.001", "--json", "--out-dir", str(tmp_path)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    rep = json.loads(run.stdout)
    written = {Path(c["plan_file"]).name for c in rep["candidates"]}
    left = {p.name for p in tmp_path.glob("plan_*.json")} - set(mine)
    assert left == written == set()
    assert all((tmp_path / name).read_text() == text for name, text in mine.items())


def test_optimize_cli_takes_the_arm_files_torque_limit_as_its_default(tmp_path):
    """`search optimize --arm FILE` without --max-torque: the search's torque limit is the smallest torque_limit of
    the file's motors (every motor's peak is held to it), not the default for arms without one."""
    from test_cli import cli

    from acrobot_mj.arm.description import to_toml

    arm = ARMS["three-link-passive-first"]
    links = [dataclasses.replace(link, torque_limit=limit) if link.active else link
             for link, limit in zip(arm.links, (None, 60.0, 45.0))]
    (tmp_path / "arm.toml").write_text(to_toml(arm.replace(links=tuple(links))))
    rc, out, err = cli("search", "optimize", "--arm", "arm.toml", "--json", "--budget", "100", "--out-dir", "o",
                       cwd=tmp_path)
    assert rc == 0, err
    rep = json.loads(out)
    assert rep["max_torque"] == 45.0
    assert all(max(c["mujoco_peak_torque"]) <= 45.0 for c in rep["candidates"])
