"""The double_pendulum simulation leaderboard v2 criteria and score: a hand computation, their published scores,
the formula's limits, the table beside theirs and the ``score`` command."""

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from acrobot_mj.arm.params import PAPER
from acrobot_mj.cli import main
from acrobot_mj.studies import leaderboard as lb


def synthetic_log(n=1001, dt=0.002, m=300, a=2.0, s=0.01):
    """n + 1 samples: hanging (q1 = pi) before sample m, upright after; q2 = s t; rates (1, s); elbow torque
    a (-1)^k."""
    t = dt * np.arange(n + 1)
    z = np.zeros((n + 1, 4))
    z[:m, 0] = math.pi
    z[:, 1] = s * t
    z[:, 2], z[:, 3] = 1.0, s
    tau = a * (-1.0) ** np.arange(n + 1)
    return SimpleNamespace(t=t, z=z, tau=tau)


def test_criteria_of_a_synthetic_log_match_a_hand_computation():
    n, dt, m, a, s = 1001, 0.002, 300, 2.0, 0.01
    c = lb.log_criteria(synthetic_log(n, dt, m, a, s), PAPER)
    # their rows: samples 0 .. n - 1; sums over rows 0 .. n - 2 (n - 1 intervals of dt)
    intervals = n - 1
    assert c.success and c.swingup_time == pytest.approx(m * dt, abs=1e-12)  # the tip is above 2.7 m from m on
    assert c.energy == pytest.approx(a * s * dt * intervals, rel=1e-12)  # |dq2 u| each interval, dq1 u1 = 0
    assert c.max_tau == a
    assert c.integ_tau == pytest.approx(a * dt * intervals, rel=1e-12)
    assert c.tau_cost == pytest.approx(a * a * dt * intervals, rel=1e-12)
    # torque changes +-2a, as many of each (n - 1 even): population std 2a; the shoulder's is 0
    assert c.tau_smoothness == pytest.approx(2 * a, rel=1e-12)
    assert c.velocity_cost == pytest.approx((1.0 + s * s) * dt * intervals, rel=1e-12)


def test_swingup_time_skips_the_last_sample_and_needs_the_tip_to_stay_up():
    t = np.arange(6.0)
    assert lb.swingup_time(t, [0, 0, 1, 1, 1, 0], 0.5) == 2.0  # the last sample is never tested
    assert lb.swingup_time(t, [0, 1, 1, 1, 0, 1], 0.5) == 5.0  # down at the second-to-last: never up (T[-1])
    assert lb.swingup_time(t, [1, 1, 0, 1, 1, 1], 0.5) == 3.0  # the final stretch only
    assert lb.swingup_time(t, [1, 1, 1, 1, 1, 1], 0.5) == 1.0  # the first sample is never reached


def test_score_v2_reproduces_their_published_scores():
    entries = lb.their_entries()["simulation"]
    assert len(entries) == 7
    for e in entries:
        c = lb.Criteria(True, e["swingup_time"], e["energy"], 0.0, 0.0, e["tau_cost"], e["tau_smoothness"],
                        e["velocity_cost"])
        assert lb.score_v2(c) == pytest.approx(e["score"], rel=1e-12, abs=1e-15), e["name"]


def test_score_v2_limits():
    zero = lb.Criteria(True, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert lb.score_v2(zero) == 1.0  # a success at no cost
    assert lb.score_v2(lb.Criteria(False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)) == 0.0  # a failure scores 0
    huge = lb.Criteria(True, *[1e300] * 7)
    assert lb.score_v2(huge) == 0.0  # every tanh -> 1: 1 - 5/5
    one = lb.Criteria(True, 1e300, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert lb.score_v2(one) == pytest.approx(0.8)  # each of the 5 weighted criteria costs at most 1/5
    # max_tau and integ_tau have weight 0: they do not count
    assert lb.score_v2(lb.Criteria(True, 0.0, 0.0, 1e300, 1e300, 0.0, 0.0, 0.0)) == 1.0
    # a criterion at its normaliser costs tanh(pi) / 5
    at_norm = lb.Criteria(True, 20.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert lb.score_v2(at_norm) == pytest.approx(1 - math.tanh(math.pi) / 5, rel=1e-15)


def test_table_puts_our_rows_beside_theirs_sorted_by_score():
    ours = {"spong": {"label": "ours", "score": 0.6, "criteria": {"success": True, "swingup_time": 1.0, "energy": 1.0,
                                                                 "tau_cost": 1.0, "tau_smoothness": 0.01,
                                                                 "velocity_cost": 10.0}}}
    rob = {"robust2": {"overall": 0.7, "categories": {"model": {"score": 0.5}, "delay": {"score": 1.0}}}}
    text = lb.leaderboard_markdown(lb.their_entries(), ours_simulation=ours, ours_robustness=rob, arm_name="c1")
    sim, robust = text.split("### Robustness")
    rows = [r for r in sim.splitlines() if r.startswith("| ") and "controller" not in r]
    assert len(rows) == 8 and "ours (acrobot-mj, c1)" in rows[2]  # below 0.655 and 0.633, above 0.524
    assert "| robust2 (acrobot-mj, c1) | 50.0 | - | - | - | 100.0 | - | **0.700** |" in robust
    assert robust.index("History SAC") < robust.index("robust2") < robust.index("evolsac")


def test_cli_score_json_and_bad_input(capsys, tmp_path):
    assert main(["score", "--controllers", "spong", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    e = out["controllers"]["spong"]
    assert e["criteria"]["success"] and 0.0 < e["score"] < 1.0
    assert e["score"] == pytest.approx(lb.score_v2(lb.Criteria(**e["criteria"])))
    assert main(["score", "--arm", "pendubot", "--controllers", "spong"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "two-link Acrobot" in err
    bad = tmp_path / "bad.json"
    bad.write_text('{"controllers": {"x": {"overall": 1}}}')
    assert main(["score", "--controllers", "spong", "--robustness-json", str(bad)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "not a robustness.json" in err


def test_splice_replaces_only_the_generated_block():
    page = f"intro\n\n{lb.TABLE_BEGIN}\n\nold\n\n{lb.TABLE_END}\n\nafter\n"
    new = lb.splice_table(page, "| new |")
    assert new == f"intro\n\n{lb.TABLE_BEGIN}\n\n| new |\n\n{lb.TABLE_END}\n\nafter\n"
    assert lb.splice_table(None, "| t |") == f"{lb.TABLE_BEGIN}\n\n| t |\n\n{lb.TABLE_END}\n"


def test_docs_page_lists_every_published_entry():
    from pathlib import Path

    page = (Path(__file__).resolve().parents[1] / "docs" / "double-pendulum-leaderboard.md").read_text()
    block = page.partition(lb.TABLE_BEGIN)[2].partition(lb.TABLE_END)[0]
    theirs = lb.their_entries()
    for e in theirs["simulation"]:
        assert f"| {e['name']} |" in block and f"**{e['score']:.3f}**" in block
    for e in theirs["robustness"]:
        assert f"| {e['name']} |" in block and f"**{e['overall']:.3f}**" in block


def test_score_runs_clip_to_the_arms_torque_limit(tmp_path):
    from acrobot_mj.arm.builtin import ARMS
    from acrobot_mj.arm.description import to_toml

    arm = tmp_path / "limited.toml"
    arm.write_text(to_toml(ARMS["paper"]).replace('joint = "active"', 'joint = "active"\ntorque_limit = 7.5'))
    user = tmp_path / "push.py"
    user.write_text("def push(t, z):\n    return 100.0\n")
    e = lb.score_runs([f"{user}:push"], arm=str(arm), duration=0.2)[f"{user}:push"]
    assert e["criteria"]["max_tau"] == 7.5 and e["peak_torque"] == 7.5
    assert not e["criteria"]["success"] and e["score"] == 0.0


def test_the_docs_leaderboard_is_the_committed_c1_runs_and_the_plan_row_reproduces():
    """docs/double-pendulum-leaderboard.md's generated block is their entries with our rows from the committed
    outputs (`acrobot-mj score --arm double-pendulum-c1 ... --json > docs/double-pendulum/score.json` and the
    full-size `acrobot-mj robustness --arm double-pendulum-c1 --unscaled ... --out-dir
    docs/double-pendulum/robustness`; docs/double-pendulum.md gives both commands), and a fresh score run of the
    paper's method (the 6 N m plan) gives the committed criteria."""
    import json
    from pathlib import Path

    from acrobot_mj.cli.run.score import _robustness_rows
    from acrobot_mj.studies.leaderboard import leaderboard_markdown, score_runs, splice_table, their_entries

    root = Path(__file__).resolve().parents[1]
    page = (root / "docs" / "double-pendulum-leaderboard.md").read_text(encoding="utf-8")
    score = json.loads((root / "docs" / "double-pendulum" / "score.json").read_text())
    rob = _robustness_rows(root / "docs" / "double-pendulum" / "robustness" / "robustness.json")
    assert set(score["controllers"]) == set(rob) and score["torque_limit"] == 6.0
    table = leaderboard_markdown(their_entries(), ours_simulation=score["controllers"], ours_robustness=rob,
                                 arm_name="double-pendulum-c1")
    assert splice_table(page, table) == page
    from test_readme import marked_block

    shown = marked_block(root / "docs" / "double-pendulum.md", "double-pendulum-robustness")
    assert shown.strip() == (root / "docs" / "double-pendulum" / "robustness" / "robustness.md").read_text().strip()
    spec = "plan:docs/double-pendulum/plan-6Nm-held.json"
    import os

    cwd = os.getcwd()
    os.chdir(root)  # the spec names the plan by its path in the repository
    try:
        fresh = score_runs([spec], arm="double-pendulum-c1")[spec]
    finally:
        os.chdir(cwd)
    committed = score["controllers"][spec]
    assert fresh["score"] == pytest.approx(committed["score"], abs=1e-9)
    for k, v in committed["criteria"].items():
        assert fresh["criteria"][k] == pytest.approx(v, rel=1e-9, abs=1e-12), k


def _ordinal(n: int) -> str:
    return f"{n}{'th' if 10 <= n % 100 <= 20 else {1: 'st', 2: 'nd', 3: 'rd'}.get(n % 10, 'th')}"


def test_the_readme_verdict_on_the_c1_arm_is_the_committed_runs():
    """The README's paragraph on the double_pendulum arm: each score and rank it gives is that of the committed
    runs (docs/double-pendulum/score.json, robustness/robustness.json, both by their simulator's step) among their
    published entries."""
    import json
    from pathlib import Path

    from acrobot_mj.studies.leaderboard import their_entries

    root = Path(__file__).resolve().parents[1]
    readme = " ".join((root / "README.md").read_text().split())
    ours_sim = json.loads((root / "docs" / "double-pendulum" / "score.json").read_text())["controllers"]
    rob_json = json.loads((root / "docs" / "double-pendulum" / "robustness" / "robustness.json").read_text())
    ours_rob = rob_json["controllers"]
    assert rob_json["settings"]["protocol"] == "double_pendulum" and rob_json["settings"]["unscaled"] is True
    theirs = their_entries()
    sim = sorted([e["score"] for e in theirs["simulation"]] + [e["score"] for e in ours_sim.values()], reverse=True)
    rob = sorted([e["overall"] for e in theirs["robustness"]] + [e["overall"] for e in ours_rob.values()],
                 reverse=True)
    held, stage = "plan:docs/double-pendulum/plan-6Nm-held.json", "plan:docs/double-pendulum/plan-6Nm.json"
    robust2 = next(k for k in ours_sim if k.startswith("robust2"))
    p_sim, p_rob = ours_sim[held]["score"], ours_rob[held]["overall"]
    assert (f"with it it scores {p_sim:.3f} in their simulation score v2, {_ordinal(sim.index(p_sim) + 1)} of the"
            f" {len(sim)} entries beside their {len(theirs['simulation'])} published ones, and {p_rob:.3f} in their"
            f" robustness benchmark v2, {_ordinal(rob.index(p_rob) + 1)} of {len(rob)}") in readme
    assert ours_sim[stage]["score"] == 0.0 and not ours_sim[stage]["criteria"]["success"]
    assert f"never switches under their step (score v2 0, robustness {ours_rob[stage]['overall']:.3f})" in readme
    r_rob, r_sim = ours_rob[robust2]["overall"], ours_sim[robust2]["score"]
    assert (f"robust2 scores {r_rob:.3f} in robustness, {_ordinal(rob.index(r_rob) + 1)} of {len(rob)}, and"
            f" {r_sim:.3f} in the simulation score, {_ordinal(sim.index(r_sim) + 1)} of {len(sim)}") in readme
    spong = ours_sim["spong:6"]
    assert (f"swings it up fastest ({spong['criteria']['swingup_time']:.2f} s) but scores {spong['score']:.3f} and"
            f" {ours_rob['spong:6']['overall']:.3f}") in readme
    planned = "plan:docs/double-pendulum/plan-trajopt.json"
    t_sim, t_rob = ours_sim[planned]["score"], ours_rob[planned]["overall"]
    best_sim = max(theirs["simulation"], key=lambda e: e["score"])
    assert (f"scores {t_sim:.3f} in their simulation score v2, {_ordinal(sim.index(t_sim) + 1)} of {len(sim)}"
            f" ({best_sim['name']}, the best published entry, {best_sim['score']:.3f}), and {t_rob:.3f} in"
            f" robustness, {_ordinal(rob.index(t_rob) + 1)} of {len(rob)}") in readme


# --- score --table and --robustness-json: bad inputs are refused before any run -------------------------------

_TRACER = '''
from pathlib import Path


def traced(arm=None):
    Path(__file__).with_name("ran").write_text("a controller was built")
    return lambda t, z: [0.0]
'''


@pytest.fixture
def traced_controller(tmp_path):
    """A controller spec that leaves a file ``ran`` beside it when it is built: a run started."""
    (tmp_path / "tracer.py").write_text(_TRACER)
    return f"{tmp_path / 'tracer.py'}:traced", tmp_path / "ran"


@pytest.mark.parametrize("content", [
    "# My notes\n\nwritten by hand; no generated table here.\n".encode(),
    f"only the end marker\n{lb.TABLE_END}\n".encode(),
    f"markers the wrong way round\n{lb.TABLE_END}\n\n{lb.TABLE_BEGIN}\n".encode(),
    "caf\xe9 latin-1, not UTF-8\n".encode("latin-1"),
    b"\xff\xfe\x00\x00binary",
], ids=["no-markers", "one-marker", "reversed-markers", "latin-1", "binary"])
def test_score_table_refuses_a_page_it_cannot_splice_and_leaves_it_unchanged(tmp_path, traced_controller, content,
                                                                             main_cli, request):
    """The binary page runs the console script as a fresh process, the others ``main`` here (``main_cli``)."""
    from test_cli import cli

    spec, ran = traced_controller
    page = tmp_path / "notes.md"
    page.write_bytes(content)
    run = cli if request.node.callspec.id == "binary" else main_cli
    rc, out, err = run("score", "--controllers", spec, "--table", page, cwd=tmp_path)
    assert rc == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err and "notes.md" in err
    assert page.read_bytes() == content
    assert not ran.exists()  # refused before any run


@pytest.mark.parametrize("rows", [
    {"x": {"overall": "0.5", "categories": {"model": {"score": 0.5}}}},
    {"x": {"overall": 0.5, "categories": {"model": {"score": "0.5"}}}},
    {"x": {"overall": 0.5, "categories": {"model": {"score": True}}}},
    {"x": {"overall": 0.5, "categories": {"model": {"score": 1e400}}}},
    {"x": {"overall": 0.5, "categories": ["model"]}},
    ["x"],
], ids=["overall-string", "score-string", "score-bool", "score-inf", "categories-list", "controllers-list"])
def test_score_refuses_a_robustness_json_without_numbers_before_any_run(tmp_path, traced_controller, rows, main_cli,
                                                                        request):
    """The infinite score runs the console script as a fresh process, the others ``main`` here (``main_cli``)."""
    from test_cli import cli

    spec, ran = traced_controller
    bad = tmp_path / "robustness.json"
    bad.write_text(json.dumps({"controllers": rows}).replace("Infinity", "1e400"))
    run = cli if request.node.callspec.id == "score-inf" else main_cli
    rc, out, err = run("score", "--controllers", spec, "--table", tmp_path / "new.md", "--robustness-json", bad,
                       cwd=tmp_path)
    assert rc == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err and "robustness.json" in err
    assert not ran.exists() and not (tmp_path / "new.md").exists()
