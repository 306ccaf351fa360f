"""Two-link Acrobots whose joints have damping, friction or a motor limit: the built-in controllers are designed
on the arm's rigid-body model, and MuJoCo simulates the arm with its losses and limit."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.arm.description import to_toml
from acrobot_mj.arm.double_pendulum import BENCHMARK_NOMINAL, arm_from_parameters
from acrobot_mj.controllers.paper import stabilizer_gain
from acrobot_mj.studies.spec import make
from acrobot_mj.sim.logfile import SimLog

from test_cli import cli

C1 = ARMS["double-pendulum-c1"]
#: C.1 with its identified viscous damping (0.001 N m s/rad per joint)
DAMPED = arm_from_parameters({**BENCHMARK_NOMINAL, "b1": 0.001, "b2": 0.001}, name="C.1, identified damping")


@pytest.fixture
def damped_file(tmp_path):
    path = tmp_path / "c1_damped.toml"
    path.write_text(to_toml(DAMPED), encoding="utf-8")
    return path


#: a plan of C.1's elbow within its 6 N m
PLAN = Path(__file__).resolve().parents[1] / "docs" / "double-pendulum" / "plan-6Nm.json"


@pytest.mark.parametrize("spec", ["paper", "traj:0.5,9,5", "spong", "spong:6", f"robust:plan={PLAN}",
                                  f"robust2:plan={PLAN},torque_limit=6"])
def test_builtin_controllers_are_designed_on_the_rigid_body_model(spec):
    controller = make(spec, arm=DAMPED)[1]
    assert controller.params == DAMPED.to_params(inertial_only=True)


def test_a_robust_controller_without_a_plan_that_swings_the_arm_up_says_what_to_give(damped_file, main_cli):
    """The robust variants track a plan that must reach the box on the arm's model; (26) does not on C.1."""
    rc, out, err = main_cli("simulate", "--arm", damped_file, "--controller", "robust", "--duration", "0.1")
    assert rc == 2 and out == ""
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "does not reach the box" in err and "robust:plan=FILE.json" in err


def test_score_runs_an_arm_with_damping(damped_file):
    """As a process (the one `score` run as one; the other commands here run ``main`` in this process)."""
    rc, out, err = cli("score", "--arm", damped_file, "--controllers", "spong", "--json")
    assert rc == 0, err
    result = json.loads(out)["controllers"]["spong"]
    assert result["criteria"] is not None
    assert result["criteria"]["max_tau"] <= DAMPED.links[1].torque_limit


def test_simulate_runs_the_damped_arm_with_its_damping(damped_file, tmp_path, main_cli):
    path = tmp_path / "run.npz"
    rc, out, err = main_cli("simulate", "--arm", damped_file, "--controller", "spong", "--duration", "1", "--json",
                            "--save", path)
    assert rc == 0, err
    assert json.loads(out)["peak_torque"][0] <= DAMPED.links[1].torque_limit
    joints = SimLog.load(path).meta["arm"]["links"]
    assert [link.get("damping") for link in joints] == [0.001, 0.001]


def test_simulate_without_a_controller_runs_the_papers_method_on_the_arm(tmp_path, main_cli):
    """The help: the default controller is the paper's method with --p1 --p2 --p3, on the arm of --arm."""
    path = tmp_path / "run.npz"
    rc, out, err = main_cli("simulate", "--arm", "double-pendulum-c1", "--duration", "1", "--json", "--save", path)
    assert rc == 0, err
    summary = json.loads(out)
    assert summary["arm"] == C1.name
    assert summary["peak_torque"][0] <= C1.links[1].torque_limit
    meta = SimLog.load(path).meta
    assert meta["arm"] == C1.as_dict()
    assert (meta["plan"]["p1"], meta["plan"]["p2"], meta["plan"]["p3"]) == (0.5, 9.0, 5.0)


def test_gains_of_an_arm_with_a_motor_limit(main_cli):
    rc, out, err = main_cli("gains", "--arm", "double-pendulum-c1", "--json")
    assert rc == 0, err
    rigid = C1.to_params(inertial_only=True)
    got = json.loads(out)
    np.testing.assert_allclose(got["K"], stabilizer_gain(rigid, [-3.0, -4.0, -5.0, -6.0]), rtol=1e-12)
    assert got["params"] == rigid.as_dict()


@pytest.mark.parametrize("args", [["simulate", "--param", "m2=0.7"], ["simulate", "--model-error", "m2=x1.1"],
                                  ["simulate", "--controller", "spong", "--param", "m2=0.7"]])
def test_parameters_of_a_lossy_arm_are_changed_in_its_file(args, main_cli):
    rc, out, err = main_cli(*args, "--arm", "double-pendulum-c1")
    assert rc == 2
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "TOML" in err and "double-pendulum-c1" in err
