"""MuJoCo against the analytic n-link model, for every built-in arm and for random arms, at the check's bounds."""

import dataclasses

import mujoco
import numpy as np
import pytest

from acrobot_mj import ParameterError
from acrobot_mj.arm import ARMS
from acrobot_mj.studies.bench import nlink_benchmark as benchmark
from acrobot_mj.arm.check import ArmCheckReport, mujoco_linearization, random_arm, run_arm_checks
from acrobot_mj.arm.model import load
from acrobot_mj.arm.paper_check import BOUNDS, CheckReport, run_checks



def _within(rep: dict) -> dict:
    return {k: rep[k] for k, bound in BOUNDS.items() if not rep[k] <= bound}


def test_report_has_the_keys_of_the_two_link_check():
    report = run_arm_checks(ARMS["paper"], samples=20, seed=0, energy_duration=0.5)
    assert isinstance(report, ArmCheckReport) and isinstance(report, CheckReport)
    rep = report.as_dict()
    assert set(CheckReport.__dataclass_fields__) <= set(rep)
    assert (rep["arm"], rep["links"], rep["joints"]) == (ARMS["paper"].name, 2, ("passive", "active"))


@pytest.mark.parametrize("name", list(ARMS))
def test_every_builtin_arm_passes_the_check(name):
    rep = run_arm_checks(ARMS[name], samples=1000, seed=1).as_dict()
    assert rep["energy_duration_s"] == 20.0
    assert not _within(rep), _within(rep)


def test_paper_arm_check_agrees_with_the_two_link_check():
    """Same random states (same seed and box): the general check finds what the 2-link check finds."""
    ours = run_arm_checks(ARMS["paper"], samples=200, seed=3, energy_duration=2.0).as_dict()
    theirs = run_checks(samples=200, seed=3, energy_duration=2.0).as_dict()
    assert ours["energy_drift"] == pytest.approx(theirs["energy_drift"], rel=1e-6)
    for key in BOUNDS:
        assert ours[key] <= max(10 * theirs[key], 1e-13), key


@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_random_arms_with_random_joint_patterns_pass_the_check(n):
    """Three seeded random arms per n: random joint kinds, damping, friction and torque limits (see random_arm);
    the energy drift over 5 s."""
    rng = np.random.default_rng(1000 + n)
    for _ in range(3):
        arm = random_arm(n, rng)
        rep = run_arm_checks(arm, samples=200, seed=int(rng.integers(2**31)), energy_duration=5.0).as_dict()
        assert not _within(rep), (arm, _within(rep))


def test_the_check_fails_when_mujocos_arm_differs(monkeypatch):
    """Not vacuous: MuJoCo given link 1 1 % heavier than the analytic model's arm is far outside the bounds."""
    import acrobot_mj.arm.check as chk

    def heavier(arm, **kw):
        first = dataclasses.replace(arm.links[0], mass=1.01 * arm.links[0].mass)
        return load(arm.replace(links=(first,) + arm.links[1:]), **kw)

    monkeypatch.setattr(chk, "load", heavier)
    rep = run_arm_checks(ARMS["three-link-passive-first"], samples=50, seed=0, energy_duration=0.5).as_dict()
    failed = _within(rep)
    assert {"max_mass_matrix_error", "max_bias_error", "max_qacc_error", "max_energy_error",
            "max_linearization_error"} <= set(failed), rep
    assert min(failed[k] / BOUNDS[k] for k in failed) > 100


def test_linearization_needs_eulerdamp_disabled_and_arguments_are_checked():
    arm = ARMS["pendubot"]
    m = load(arm, integrator="Euler", timestep=1.0)
    with pytest.raises(ParameterError, match="eulerdamp"):
        mujoco_linearization(m, mujoco.MjData(m), arm, np.zeros(4), np.zeros(1))
    with pytest.raises(ParameterError, match="samples"):
        run_arm_checks(arm, samples=0)
    with pytest.raises(ParameterError, match="seed"):
        run_arm_checks(arm, seed=-1)
    with pytest.raises(ParameterError, match="n must be"):
        random_arm(1, np.random.default_rng(0))


def test_random_arm_draws_every_joint_pattern_kind():
    rng = np.random.default_rng(0)
    patterns = {random_arm(3, rng).joints for _ in range(200)}
    assert len(patterns) == 6  # 2^3 minus all-passive and all-active


def test_bench_smoke():
    r = benchmark("three-link-passive-first", batch=4, steps=5, bare_steps=10, repeats=1)
    assert r["links"] == 3 and r["batched_state_steps_per_s"] > 0 and r["bare_mj_steps_per_s"] > 0


def test_mujoco_warnings_are_reported_once_per_kind_with_their_count():
    from acrobot_mj.arm.paper_check import distinct_warnings

    flood = [f"Nan, Inf or huge value in QACC at DOF 0. The simulation is unstable. Time = {0.001 * i:.4f}."
             for i in range(40_000)] + ["Nan, Inf or huge value in QVEL at DOF 1. Time = 0.0000."]
    kinds, count = distinct_warnings(flood)
    assert count == 40_001 and kinds == (flood[0], flood[-1])


def test_the_report_is_standard_json_even_for_a_non_finite_error():
    import json

    report = run_arm_checks(ARMS["paper"], samples=5, seed=0, energy_duration=0.1)
    broken = dataclasses.replace(report, max_bias_error=float("nan"), energy_drift=float("inf"))
    rep = broken.as_dict()
    json.dumps(rep, allow_nan=False)
    assert rep["max_bias_error"] is None and rep["energy_drift"] is None and rep["passed"] is False
