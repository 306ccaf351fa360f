"""The study of the paper's claim (3) (acrobot_mj.studies.claim3): the committed outputs are the command's, the
pages show them (docs/more-links.md; the front page's headline rows are checked in tests/test_readme.py), and the
committed fastest plans reproduce in MuJoCo."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.controllers.planned import Plan, PlannedController
from acrobot_mj.sim.runner import simulate
from acrobot_mj.studies import claim3
from acrobot_mj.studies.search import whole_steps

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
    assert marked_block(PAGE, "claim3") == table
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
    assert any(a["passive_joints"] >= 2 for a in REPORT["arms"])  # the paper's future work is in the study


@pytest.mark.slow
def test_a_small_study_runs_end_to_end(tmp_path, main_cli):
    """`acrobot-mj claim3` with tiny sizes: exit 0, the files it names, a table row per arm."""
    rc, out, err = main_cli("claim3", "--arms", "paper", "pendubot", "--samples", "10", "--budget", "100",
                            "--perturbed", "2", "--no-video", "--out-dir", str(tmp_path))
    assert rc == 0, err
    rep = json.loads((tmp_path / "claim3.json").read_text())
    assert [a["arm"] for a in rep["arms"]] == ["paper", "pendubot"]
    assert (tmp_path / "claim3.md").read_text() == claim3.table(rep)
    assert out.count("| `") == 2
    for a in rep["arms"]:
        if a["fastest"]:
            assert Plan.load(tmp_path / "plans" / f"{a['arm']}.json").as_dict() == a["fastest"]["plan"]
    rc, out, err = main_cli("claim3", "--arms", "nobody")
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "invalid choice" in err
