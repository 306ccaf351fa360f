"""The study of the paper's claim (3) (acrobot_mj.studies.claim3, claim3_planner): the committed outputs are the
command's, the pages show them (docs/more-links.md; the front page's headline rows are checked in
tests/test_readme.py), the committed fastest plans and the planner's plans reproduce in MuJoCo, and so do the
first arm variants of each level."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.controllers.planned import Plan, PlannedController
from acrobot_mj.controllers.trajectory_plan import TrajectoryPlan
from acrobot_mj.sim.runner import simulate
from acrobot_mj.studies import claim3, claim3_planner
from acrobot_mj.studies.search import HORIZON, whole_steps

from test_readme import marked_block

REPO = Path(__file__).resolve().parents[1]
PAGE = REPO / "docs" / "more-links.md"
DOCS = REPO / "docs" / "claim3"
REPORT = json.loads((DOCS / "claim3.json").read_text())


def test_the_committed_table_is_the_reports_and_the_readme_shows_it():
    """docs/claim3/claim3.md is table() of docs/claim3/claim3.json (both written by `acrobot-mj claim3 --out-dir
    docs/claim3`), and docs/more-links.md holds that table verbatim."""
    table = (DOCS / "claim3.md").read_text()
    assert table == claim3.table(REPORT)
    assert marked_block(PAGE, "claim3") + "\n" + marked_block(PAGE, "claim3-planner") == table
    assert [a["arm"] for a in REPORT["arms"]] == list(claim3.STUDIED)


def test_the_readme_verdict_quotes_only_numbers_of_the_table():
    readme = PAGE.read_text()
    verdict = readme.split("**Verdict on claim (3).**", 1)[1].split("\n\n", 1)[0]
    table = (DOCS / "claim3.md").read_text()
    for number in re.findall(r"\d+\.\d+ s|\d+/\d+|\d+(?:\.\d+)? %", verdict):
        assert number in table, number


@pytest.mark.parametrize("entry", [a for a in REPORT["arms"] if a["fastest"]], ids=lambda a: a["arm"])
def test_each_committed_fastest_plan_reproduces_in_mujoco(entry):
    """The fastest plan of each arm, as committed in docs/claim3/plans, switches at the reported time with the
    reported peak torques (within the torque limit) and balances, in a fresh MuJoCo run."""
    arm = ARMS[entry["arm"]]
    f = entry["fastest"]
    plan = Plan.load(DOCS / "plans" / f"{entry['arm']}.json")
    assert plan.as_dict() == f["plan"]
    r = simulate(PlannedController(arm, plan), duration=whole_steps(f["switch_time"] + claim3.SETTLE))
    s = r.summary
    assert s.switched and s.balanced and s.switch_time == pytest.approx(f["switch_time"], abs=1e-9)
    tracking = r.log.phase == 0
    peak = np.max(np.abs(r.log.tau[tracking]), axis=0)
    np.testing.assert_allclose(peak, f["peak_torque"], rtol=1e-9)
    assert max(peak) <= f["max_torque"]


def test_the_report_is_consistent():
    for a in REPORT["arms"]:
        r = a["random"]
        assert 0 <= r["mujoco_balanced"] <= r["mujoco_checked"] <= r["switched"] <= r["samples"]
        assert 0 <= r["works_fraction"] <= r["switched_fraction"] <= 1
        for key in ("plan_1pct", "model_1pct"):
            if a[key]:
                assert 0 <= a[key]["works"] <= a[key]["samples"] == REPORT["perturbed"]
        for variants in (a["arm_variants"], a["planner"].get("arm_variants")):
            if variants:
                assert list(variants) == [f"{100 * r:g} %" for r in claim3_planner.LEVELS] == [
                    f"{100 * r:g} %" for r in REPORT["levels"]]
                assert all(len(v) == REPORT["variants"] for v in variants.values())
        assert (a["arm_variants"] is None) == (a["fastest"] is None)
    assert any(a["passive_joints"] >= 2 for a in REPORT["arms"])  # the paper's future work is in the study


PLANNED = [a for a in REPORT["arms"] if a["planner"].get("plan")]


@pytest.mark.parametrize("entry", PLANNED, ids=lambda a: a["arm"])
def test_each_committed_planner_plan_reproduces_in_mujoco(entry):
    """The planner's plan of each arm, as committed in docs/claim3/plans/ARM-trajopt.json (planned for that arm
    within the study's torque limit), tracked by its TVLQR in a fresh MuJoCo run: the reported switch, settle
    time, peak torques and balance."""
    arm, p = ARMS[entry["arm"]], entry["planner"]
    plan = TrajectoryPlan.load(DOCS / p["plan"], arm=arm)
    assert p["plan"] == f"plans/{entry['arm']}-trajopt.json"
    assert plan.duration == p["duration"] and plan.defect == p["defect"] <= p["max_defect"]
    assert max(plan.settings["torque_limits"]) <= REPORT["max_torque"]
    run = claim3_planner.outcome(plan.controller(), duration=plan.duration + claim3_planner.SETTLE)
    assert run["switched"] and run["balanced"] == p["balanced"]
    assert run["switch_time"] == pytest.approx(p["switch_time"], abs=1e-9)
    assert run["switch_time"] == pytest.approx(plan.duration, abs=1e-3)  # TVLQR hands over at the plan's end
    assert run["settle_time"] == pytest.approx(p["settle_time"], abs=1e-9) if p["settle_time"] else True
    np.testing.assert_allclose(run["peak_torque"], p["peak_torque"], rtol=1e-9)
    assert max(run["peak_torque"]) <= REPORT["max_torque"] + 1e-9


@pytest.mark.parametrize("entry", PLANNED, ids=lambda a: a["arm"])
def test_the_first_arm_variants_reproduce(entry):
    """A reduced re-run of the robustness to the arm: the first variant of each level, for the planner and for
    the paper's method's fastest plan, swings up and balances exactly where the report says it does."""
    arm = ARMS[entry["arm"]]
    plan = TrajectoryPlan.load(DOCS / entry["planner"]["plan"], arm=arm)
    checks = [(plan.controller(), plan.duration + claim3_planner.SETTLE, entry["planner"]["arm_variants"])]
    if entry["fastest"]:
        checks.append((PlannedController(arm, Plan.load(DOCS / "plans" / f"{entry['arm']}.json")),
                       HORIZON, entry["arm_variants"]))
    for controller, duration, committed in checks:
        rerun = claim3_planner.variant_outcomes(controller, arm, duration=duration, count=1, seed=REPORT["seed"])
        assert rerun == {level: works[:1] for level, works in committed.items()}


@pytest.mark.parametrize("rel", claim3_planner.LEVELS)
def test_arm_variants_change_every_link_quantity_within_the_level(rel):
    """Each variant keeps the joints, changes every mass, length, com and inertia by a factor within 1 +- rel
    (each its own: no two equal), and the variants are the same for the same seed and differ for another."""
    arm = ARMS["four-link-passive-middle-pair"]
    variants = claim3_planner.variant_arms(arm, rel, 6, 0)
    for v in variants:
        assert v.joints == arm.joints and v.gravity == arm.gravity
        factors = np.array([[getattr(a, k) / getattr(b, k) for k in ("mass", "length", "com", "inertia")]
                            for a, b in zip(v.links, arm.links)])
        assert np.all(np.abs(factors - 1) <= rel) and np.unique(factors).size == factors.size
        assert all(0 <= link.com <= link.length for link in v.links)
    assert variants == claim3_planner.variant_arms(arm, rel, 6, 0) != claim3_planner.variant_arms(arm, rel, 6, 1)


@pytest.mark.slow
def test_a_small_study_runs_end_to_end(tmp_path, main_cli):
    """`acrobot-mj claim3` with tiny sizes: exit 0, the files it names, a table row per arm."""
    rc, out, err = main_cli("claim3", "--arms", "paper", "pendubot", "--samples", "10", "--budget", "100",
                            "--perturbed", "2", "--variants", "1", "--no-video", "--out-dir", str(tmp_path))
    assert rc == 0, err
    rep = json.loads((tmp_path / "claim3.json").read_text())
    assert [a["arm"] for a in rep["arms"]] == ["paper", "pendubot"]
    assert (tmp_path / "claim3.md").read_text() == claim3.table(rep)
    assert out.count("| `") == 4  # a row per arm in each table
    for a in rep["arms"]:
        if a["fastest"]:
            assert Plan.load(tmp_path / "plans" / f"{a['arm']}.json").as_dict() == a["fastest"]["plan"]
        if a["planner"].get("plan"):
            TrajectoryPlan.load(tmp_path / a["planner"]["plan"], arm=ARMS[a["arm"]])
    rc, out, err = main_cli("claim3", "--arms", "nobody")
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "invalid choice" in err
