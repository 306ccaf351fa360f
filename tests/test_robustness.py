"""The robustness benchmark: scaling, model variations, cases and seeds, scoring, the CLI."""

import json
import math

import numpy as np
import pytest

from acrobot_mj import ParameterError
from acrobot_mj.arm import paper_model as dynamics
from acrobot_mj.studies.robustness.cases import CATEGORIES, DAMPING_MAX, Case, cases, levels, model_variation
from acrobot_mj.studies.robustness.report import score_table
from acrobot_mj.studies.robustness.runs import (ControllerFactory, build_controller, check_controller, delay_steps,
                                                disturbed_run, run_benchmark, run_case)
from acrobot_mj.studies.robustness.scores import DP_EPS, BenchmarkResult, final_within, score_category
from acrobot_mj.studies.robustness.setup import DAMPING_SCALE, DEFAULT_SETUP, MODEL_VARIABLES, TORQUE_SCALE, Setup
from acrobot_mj.cli import main
from acrobot_mj.arm.params import PAPER


def test_torque_scale_is_the_ratio_of_the_largest_gravity_torques():
    # ours: (m1 l1 + m2 L1 + m2 l2) g = (0.5 + 1 + 1) 9.8; theirs (design C.1): (m1 r1 + m2 l1 + m2 r2) g
    theirs = (0.5234602302310271 * 0.2 + 0.6255677234174437 * (0.2 + 0.25569305436052964)) * 9.81
    assert theirs == pytest.approx(3.8235, abs=1e-4)
    assert TORQUE_SCALE == pytest.approx(24.5 / theirs, rel=1e-12)
    assert round(TORQUE_SCALE, 3) == 6.408
    assert DAMPING_SCALE == pytest.approx(TORQUE_SCALE * math.sqrt(6.0))


@pytest.mark.parametrize("f", [0.75, 0.9, 1.1, 1.25])
def test_model_variations_change_the_equations_of_motion_as_stated(f):
    a, b, c, d1, d2 = dynamics.coefficients(PAPER)
    g = PAPER.g
    pivot1, pivot2 = 0.0833 + 0.25, 0.33 + 1.0  # J + m l^2 of (21)
    expected = {
        "m1l1": (a, b, c, (0.5 * f + 1.0) * g, d2),
        "J1": (a + (f - 1) * pivot1, b, c, d1, d2),
        "m2l2": (a, f * b, c, d1, f * d2),
        "m2": (a + (f - 1), f * b, c, (0.5 + f) * g, f * d2),
        "J2": (a + (f - 1) * pivot2, b, c + (f - 1) * pivot2, d1, d2),
    }
    for var, coeffs in expected.items():
        p, damping, friction = model_variation(var, f)
        np.testing.assert_allclose(dynamics.coefficients(p), coeffs, rtol=1e-12, err_msg=var)
        assert (p.L1, p.L2, p.g) == (PAPER.L1, PAPER.L2, PAPER.g)
        assert damping == (0.0, 0.0) and friction == (0.0, 0.0)
    # m1 l1 is the mass of link 1 (l1 kept) and m2 is the mass of link 2 (l2 kept) where that is a valid arm
    assert model_variation("m1l1", f)[0].m1 == pytest.approx(f) and model_variation("m1l1", f)[0].l1 == 0.5
    assert model_variation("m2", f)[0].m2 == pytest.approx(f) and model_variation("m2", f)[0].l2 == pytest.approx(1.0)


def test_damping_and_friction_go_to_the_named_joint_only():
    assert model_variation("b1", 0.5) == (PAPER, (0.5, 0.0), (0.0, 0.0))
    assert model_variation("c2", 0.7) == (PAPER, (0.0, 0.0), (0.0, 0.7))
    np.testing.assert_allclose(levels("model", 21, variable="b2")[[0, -1]], [0.0, 0.1 * DAMPING_SCALE])
    np.testing.assert_allclose(levels("model", 21, variable="c1")[[0, -1]], [0.0, 0.2 * TORQUE_SCALE])
    with pytest.raises(ParameterError, match="unknown model variable 'I1'; allowed"):
        model_variation("I1", 1.0)


def test_cases_count_and_seed_like_the_leaderboard():
    assert len(cases("model")) == 9 * 21
    vel = cases("velocity_noise")
    assert len(vel) == 21 * 10 and len({c.seed for c in vel}) == 210
    assert len(cases("torque_noise", n_levels=5, reps=3)) == 15
    assert len(cases("delay")) == 21 and len(cases("perturbation")) == 50
    np.testing.assert_allclose([c.value for c in cases("torque_response")], np.linspace(0.1, 2.0, 21))
    assert [c.seed for c in cases("perturbation", seed=3)] == [c.seed for c in cases("perturbation", seed=3)]
    assert cases("perturbation", seed=3)[0].seed != cases("perturbation", seed=4)[0].seed
    with pytest.raises(ParameterError, match="unknown category 'noise'; allowed"):
        cases("noise")


def test_success_is_strict_and_wraps_angles():
    eps = DP_EPS
    assert final_within((2 * math.pi + 0.3, -2 * math.pi, 0.9, -0.9), eps)
    assert not final_within((0.35, 0.0, 0.0, 0.0), eps)  # strict, as theirs
    assert not final_within((0.0, 0.0, 0.0, 1.0), eps)
    assert not final_within((math.pi, 0.0, 0.0, 0.0), eps)


def test_scoring_rules():
    cs = cases("velocity_noise", n_levels=3, reps=4)
    # level 0: 4/4, level 1: 2/4 (not > half), level 2: 3/4
    ok = [True] * 4 + [True, True, False, False] + [True, False, True, True]
    s = score_category("velocity_noise", cs, [(x, False, None, None) for x in ok])
    assert s.score == pytest.approx(2 / 3) and s.strict_score == 0.0
    assert s.curves[""]["success"] == [1.0, 0.5, 0.75]
    cs = cases("delay", n_levels=4)
    s = score_category("delay", cs, [(x, x, None, None) for x in (True, True, True, False)])
    assert s.score == 0.75 and s.strict_score == 0.75
    # the peak torques: median and max over the successful runs (a failure's or a divergence's left out)
    s = score_category("delay", cs, [(True, True, [0.0] * 4, 10.0), (True, True, [0.0] * 4, 30.0),
                                        (False, False, [1.0] * 4, 900.0), (False, False, None, None)])
    assert s.peak_torque == (20.0, 30.0) and s.as_dict()["peak_torque"] == [20.0, 30.0]
    none = score_category("delay", cs, [(False, False, None, None)] * 4)
    assert none.peak_torque == (None, None)
    both = BenchmarkResult("x", {"delay": s, "torque_response": none}, 0.0, 0.0)
    assert both.peak_torque == (20.0, 30.0) and "| 20 / 30 |" in score_table({"x": both})
    assert score_table({"y": BenchmarkResult("y", {"delay": none}, 0.0, 0.0)}).endswith("| - |")


def test_nominal_and_delayed_runs_of_the_baseline():
    from acrobot_mj.controllers.energy import SpongController

    c = SpongController()
    nominal = Case("delay", "", 0, 0.0, 0, ())
    ok, strict, err, peak = run_case(c, nominal)
    assert ok and strict and max(abs(x) for x in err) < 1e-3
    assert 19.0 < peak <= c.torque_limit  # the baseline saturates at its 20 N m during the swing-up
    # a delayed run differs from the nominal one only after the delay has acted
    r0 = disturbed_run(c, nominal, duration=1.0)
    r1 = disturbed_run(c, Case("delay", "", 1, 0.02, 0, ()), duration=1.0)
    diff = np.flatnonzero(np.any(r0.log.z != r1.log.z, axis=1))
    assert diff.size and r0.log.t[diff[0]] > 0.0


def test_cli_robustness_json(capsys, tmp_path):
    rc = main(["robustness", "--controllers", "spong", "--categories", "delay", "torque_response", "--levels", "2",
               "--jobs", "1", "--json", "--no-progress", "--out-dir", str(tmp_path)])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    s = out["controllers"]["spong"]
    assert set(s["categories"]) == {"delay", "torque_response"}
    assert s["overall"] == pytest.approx(np.mean([v["score"] for v in s["categories"].values()]))
    assert (tmp_path / "robustness.png").read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    assert not (tmp_path / "robustness_model.png").exists()  # no model category run, no model figure
    saved = json.loads((tmp_path / "robustness.json").read_text())
    assert saved["controllers"]["spong"]["overall"] == s["overall"]


def test_cli_errors_are_one_line(capsys):
    assert main(["robustness", "--controllers", "pd"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "unknown controller 'pd'; allowed" in err
    assert main(["robustness", "--categories", "noise"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "unknown category 'noise'; allowed" in err


def test_controllers_by_name():
    from acrobot_mj.controllers.paper import HybridController
    from acrobot_mj.controllers.tvlqr import TVLQRController
    from acrobot_mj.studies.search import BEST_KNOWN

    assert isinstance(build_controller("robust"), TVLQRController)
    best = build_controller("search-best")
    assert isinstance(best, HybridController)
    assert (best.trajectory.p1, best.trajectory.p2, best.trajectory.p3) == pytest.approx(BEST_KNOWN)


def test_readme_robustness_table_is_the_committed_full_run():
    """docs/robustness.md's tables are docs/robustness/{,seed1/,variants/,torque_limit/,torque_limit_280/,
    leave_sweep/}robustness.md, the outputs of the
    full-size runs (`acrobot-mj robustness --jobs 2 --out-dir docs/robustness`; with `--seed 1 --controllers
    robust2 --out-dir docs/robustness/seed1`; with `--controllers robust2:balancer=lqr,identify=false,leave=3e4
    robust2:identify=false,leave=3e4 robust2:identify_damping=false,retune_every=none,leave=3e4 robust2:leave=3e4
    robust2 --out-dir docs/robustness/variants`; with `--controllers robust2:torque_limit=1000
    robust2:torque_limit=500 --out-dir docs/robustness/torque_limit`; with `--controllers robust2:torque_limit=280
    --out-dir docs/robustness/torque_limit_280`; the leave sweep with `--controllers
    robust2:leave=3e4 robust2:leave=1e5 robust2:leave=3e5 robust2 robust2:leave=3e6 --categories perturbation
    --profiles 200 --seed 11 --out-dir docs/robustness/leave_sweep`), and those files' numbers are their JSON's;
    the variants' last row is the main table's robust2 row (the same run)."""
    import json
    from pathlib import Path

    from test_readme import marked_block

    root = Path(__file__).resolve().parents[1]
    for block, folder in (("robustness", root / "docs" / "robustness"),
                          ("robustness-seed1", root / "docs" / "robustness" / "seed1"),
                          ("robustness-variants", root / "docs" / "robustness" / "variants"),
                          ("robustness-torque-limit", root / "docs" / "robustness" / "torque_limit"),
                          ("robustness-torque-limit-280", root / "docs" / "robustness" / "torque_limit_280"),
                          ("robustness-leave-sweep", root / "docs" / "robustness" / "leave_sweep")):
        table = marked_block(root / "docs" / "robustness.md", block)
        md = (folder / "robustness.md").read_text()
        assert table.strip() == md.strip()
        payload = json.loads((folder / "robustness.json").read_text())
        data = payload["controllers"]
        seed = {"robustness-seed1": 1, "robustness-leave-sweep": 11}.get(block, 0)
        assert payload["settings"]["seed"] == seed
        assert payload["settings"]["profiles"] == (200 if seed == 11 else 50)
        for row in md.strip().splitlines()[2:]:
            cells = [c.strip().strip("*") for c in row.strip("|").split("|")]
            name, overall, strict = cells[0], float(cells[-3]), float(cells[-2])
            assert round(data[name]["overall"], 3) == overall and round(data[name]["strict_overall"], 3) == strict
            if cells[-1] != "-":
                median, top = (float(x) for x in cells[-1].split("/"))
                assert (median, top) == tuple(round(x) for x in data[name]["peak_torque"])
    sweep = json.loads((root / "docs" / "robustness" / "leave_sweep" / "robustness.json").read_text())["controllers"]
    assert max(sweep, key=lambda name: sweep[name]["overall"]) == "robust2"  # the default is the sweep's best
    assert build_controller("robust2").leave == 1e6 and "robust2:leave=3e4" in sweep
    main = (root / "docs" / "robustness" / "robustness.md").read_text().strip().splitlines()
    variants = (root / "docs" / "robustness" / "variants" / "robustness.md").read_text().strip().splitlines()
    assert variants[-1] == [row for row in main if row.startswith("| robust2 |")][0]


def test_readme_expected_overall_uses_the_committed_200_profile_run():
    """docs/robustness.md's expected overall score of robust2: the perturbation score of the committed 200-profile run
    (`acrobot-mj robustness --controllers robust2 --categories perturbation --profiles 200 --seed 12 --out-dir
    docs/robustness/perturbation_seed12`; seed 12 was not used to choose anything, seed 11 chose the leave
    threshold) in place of the main run's, with the main run's other categories."""
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    readme = " ".join((root / "docs" / "robustness.md").read_text().split())
    extra = json.loads((root / "docs" / "robustness" / "perturbation_seed12" / "robustness.json").read_text())
    assert extra["settings"]["profiles"] == 200 and extra["settings"]["seed"] == 12
    p = extra["controllers"]["robust2"]["categories"]["perturbation"]
    assert p["runs"] == 200
    main = json.loads((root / "docs" / "robustness" / "robustness.json").read_text())["controllers"]["robust2"]
    cats = {k: v["score"] for k, v in main["categories"].items()}
    cats["perturbation"] = p["score"]
    expected = sum(cats.values()) / len(cats)
    assert (f"over 200 further profiles (seed 12) robust2's perturbation score is {p['score']:.2f}, which with the"
            f" other categories gives an expected overall score of about {expected:.3f}") in readme


def test_robustness_starts_no_more_workers_than_runs(monkeypatch):
    """--jobs 8 for 2 runs: the local Dask cluster gets 2 workers, not 8 idle ones."""
    import distributed

    started = []

    class Asked(Exception):
        pass

    def cluster(n_workers, **kw):  # records how many workers were asked for, and starts none
        started.append(n_workers)
        raise Asked

    monkeypatch.setattr(distributed, "LocalCluster", cluster)
    with pytest.raises(Asked):
        run_benchmark({"paper": ControllerFactory("paper")}, categories=["delay"], n_levels=2, jobs=8,
                      duration=1.0)
    assert started == [2]


# --- other arms, their unscaled levels ----------------------------------------------------------------------------


def test_the_default_setup_is_the_paper_arm_scaled():
    s = Setup.of("paper")
    assert s == DEFAULT_SETUP and s.params == PAPER and s.torque_limit is None
    assert (s.torque_scale, s.damping_scale) == (TORQUE_SCALE, DAMPING_SCALE)
    for cat in CATEGORIES:
        for var in (MODEL_VARIABLES if cat == "model" else (None,)):
            np.testing.assert_array_equal(levels(cat, 21, variable=var, setup=s), levels(cat, 21, variable=var))
    np.testing.assert_array_equal(levels("model", 21, variable="b2"), np.linspace(0.0, DAMPING_MAX, 21))
    np.testing.assert_array_equal(levels("torque_noise", 21), np.linspace(0.0, 1.1 * TORQUE_SCALE, 21))


def test_unscaled_levels_are_theirs():
    u = Setup.of("paper", unscaled=True)
    n = 21  # benchmark_controller.py @ 699c9349: every list is np.linspace(..., N_var = 21)
    theirs = {("model", "b1"): (-0.1, 0.1), ("model", "c2"): (-0.2, 0.2), ("model", "m2"): (0.75, 1.25),
              ("velocity_noise", None): (0.0, 0.5), ("torque_noise", None): (0.0, 1.1),
              ("torque_response", None): (0.1, 2.0), ("delay", None): (0.0, 0.04)}
    for (cat, var), (lo, hi) in theirs.items():
        np.testing.assert_array_equal(levels(cat, n, variable=var, setup=u), np.linspace(lo, hi, n))
    assert (u.torque_scale, u.damping_scale) == (1.0, 1.0)
    # their delay: int(delay / dt) steps, truncated; at their 21 levels and 2 ms the same as rounded
    assert delay_steps(0.0059, 0.002, unscaled=True) == 2 and delay_steps(0.0059, 0.002) == 3
    for d in levels("delay", n, setup=u):
        assert delay_steps(d, 0.002, unscaled=True) == delay_steps(d, 0.002)


class _Sum:
    """Two friction laws on two joints as one state-dependent perturbation."""

    needs_state = True

    def __init__(self, *laws):
        self.laws = laws

    def __call__(self, t, z):
        return tuple(sum(x) for x in zip(*(law(t, z) for law in self.laws)))


def test_their_friction_law_matches_mujoco_damping_and_is_signed():
    from acrobot_mj.sim.disturb import JointFriction
    from acrobot_mj.sim.runner import simulate

    f = JointFriction(1, damping=-0.1, coulomb=0.2)
    assert f(0.0, (0.0, 0.0, 5.0, 0.3)) == (0.0, pytest.approx(0.1 * 0.3 - 0.2 * math.atan(30.0), rel=1e-15))

    def free(t, z):
        return 0.0

    kw = dict(arm=PAPER, initial_state=(math.pi - 0.5, 0.3, 0.0, 0.0), duration=1.0, timestep=0.002)
    mujoco_damping = simulate(free, damping=(0.3, 0.2), **kw).log.z
    law = simulate(free, perturbation=_Sum(JointFriction(0, damping=0.3), JointFriction(1, damping=0.2)), **kw).log.z
    undamped = simulate(free, **kw).log.z
    assert np.max(np.abs(law - undamped)) > 1e-3  # the damping acts
    np.testing.assert_allclose(law, mujoco_damping, atol=1e-9)  # as MuJoCo's own joint damping, stage by stage


def test_an_arm_with_a_torque_limit_clips_the_applied_torque(tmp_path):
    from acrobot_mj.arm.builtin import ARMS
    from acrobot_mj.arm.description import to_toml

    path = tmp_path / "limited.toml"
    path.write_text(to_toml(ARMS["paper"]).replace('joint = "active"', 'joint = "active"\ntorque_limit = 7.5'))
    s = Setup.of(str(path))
    assert s.torque_limit == 7.5 and s.params == PAPER and s != DEFAULT_SETUP

    def push(t, z):
        return 100.0

    r = disturbed_run(push, Case("delay", "", 0, 0.0, 0, ()), duration=0.2, setup=s)
    np.testing.assert_array_equal(r.log.tau[:-1], 7.5)  # clipped, as their simulator clips to the limit


def test_model_friction_unscaled_uses_their_law_on_the_named_joint():
    from acrobot_mj.controllers.energy import SpongController

    u = Setup.of("paper", unscaled=True)
    c = SpongController()
    runs = {v: disturbed_run(c, Case("model", "c1", 0, v, 0, ()), duration=1.0, setup=u).log.z
            for v in (-0.2, 0.0, 0.2)}
    assert np.max(np.abs(runs[0.2] - runs[0.0])) > 1e-4 and np.max(np.abs(runs[-0.2] - runs[0.0])) > 1e-4
    np.testing.assert_array_equal(runs[0.0], disturbed_run(c, Case("delay", "", 0, 0.0, 0, ()), duration=1.0,
                                                               setup=u).log.z)  # cf = 0: the nominal run


def test_cli_robustness_on_another_arm_unscaled(capsys, tmp_path):
    from acrobot_mj.arm.builtin import ARMS
    from acrobot_mj.arm.description import to_toml

    path = tmp_path / "copy.toml"
    path.write_text(to_toml(ARMS["paper"].replace(name="a copy of the paper's arm")))
    assert main(["robustness", "--arm", str(path), "--unscaled", "--controllers", "spong", "--categories", "delay",
                 "--levels", "2", "--jobs", "1", "--json", "--no-progress"]) == 0
    out = json.loads(capsys.readouterr().out)
    st = out["settings"]
    assert st["arm"] == "a copy of the paper's arm" and st["unscaled"] is True and st["torque_scale"] == 1.0
    assert out["controllers"]["spong"]["categories"]["delay"]["runs"] == 2
    for argv, what in ((["--arm", "three-link-passive-first"], "two-link Acrobot"),
                       (["--arm", "nosuch"], "built-in name"),
                       (["--arm", "pendubot", "--unscaled"], "two-link Acrobot")):
        assert main(["robustness", *argv, "--controllers", "spong", "--no-progress"]) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and what in err, err


def test_a_controller_for_another_arm_is_refused():
    s = Setup.of("paper-printed")
    with pytest.raises(ParameterError, match="designed for another arm"):
        check_controller(build_controller("spong"), "spong", s)
    check_controller(build_controller("spong", s.arm), "spong", s)


def test_the_readme_robustness_paragraph_quotes_the_committed_runs():
    """The front page's paragraph on the price in torque: robust2's largest peak over all successes and over the
    pushes, the paper's nominal peak (the claims table's run), and the 280 N m limit's overall score and peak, each
    from the committed JSON of its run (docs/robustness/, docs/robustness/torque_limit_280/)."""
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    text = " ".join((root / "README.md").read_text().split("**Robustness**", 1)[1].split("<!--", 1)[0].split())
    main = json.loads((root / "docs" / "robustness" / "robustness.json").read_text())["controllers"]
    r2 = main["robust2"]
    limited = json.loads((root / "docs" / "robustness" / "torque_limit_280" / "robustness.json").read_text())
    lim = limited["controllers"]["robust2:torque_limit=280"]
    assert max(lim["categories"], key=lambda c: lim["categories"][c]["peak_torque"][1]) == "torque_response"
    nominal = build_controller("paper")
    from acrobot_mj.sim.runner import simulate

    peak = simulate(nominal, duration=10.0).summary.peak_torque[0]
    assert (f"robust2 applies up to {r2['peak_torque'][1]:,.0f} N m on a varied arm and"
            f" {r2['categories']['perturbation']['peak_torque'][1]:,.0f} N m against the pushes, where the paper's"
            f" nominal run peaks at {peak:.0f} N m. With every torque limited to 280 N m, robust2 still scores"
            f" {lim['overall']:.3f} (its {lim['peak_torque'][1]:.0f} N m is the torque response's overshoot") in text
