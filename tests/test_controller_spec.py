"""The controller interface (controllers.protocol) and the one spec grammar (studies.spec): built-ins, plain
functions and a user's own classes from a file, through Python and every command that runs controllers."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.arm.dynamics import linearize, state_space
from acrobot_mj.controllers.protocol import Controller, FunctionController, as_controller
from acrobot_mj.studies.spec import build, make, parse_options
from acrobot_mj.errors import ParameterError
from acrobot_mj.sim.runner import simulate
from test_readme import run_group

REPO = Path(__file__).resolve().parents[1]
LQR_COMMAND = next(x.strip() for x in (REPO / "docs" / "controllers.md").read_text().splitlines()
                   if "LQRBalancer --initial-state 0.1,-0.1,0,0" in x)
EXAMPLE = REPO / "examples" / "lqr_balancer.py"

USER_FILE = '''
import numpy as np
from acrobot_mj.controllers.paper import HybridController
from acrobot_mj.controllers.trajectory import Trajectory


class Paper(HybridController):
    """The paper's controller, as a user's subclass (so it runs the Python callback)."""


class Traj:
    """A factory: keyword options and the arm."""
    def __init__(self, arm, p2=9.0, fast=False, note="x"):
        self.arm, self.p2, self.fast, self.note = arm, p2, fast, note
        self.inner = HybridController(Trajectory(0.5, p2, 5.0), params=arm.to_params())
        self.phases = self.inner.phases

    def reset(self):
        self.inner.reset()

    def __call__(self, t, z):
        return self.inner(t, z)


def pd(t, z):
    return -30.0 * z[1] - 3.0 * z[3]


def broken():
    raise ValueError("no gain given")
'''


@pytest.fixture
def user_file(tmp_path):
    path = tmp_path / "mine.py"
    path.write_text(USER_FILE)
    return path


@pytest.fixture(scope="module")
def built():
    """``build`` with each spec's controller built once for this module (the TVLQR design of ``robust`` takes
    seconds): the tests below that only read a default controller share it."""
    import functools

    return functools.cache(build)


@pytest.mark.parametrize("spec", ["paper", "traj:0.5,8,6", "search-best", "spong", "spong:55", "robust",
                                  "robust2", "robust2:balancer=lqr,identify=false"])
def test_every_builtin_spec_is_a_controller(spec, built):
    c = built(spec)
    assert isinstance(c, Controller) and c.spec == spec
    c.reset()
    tau, phase = c(0.0, np.array([np.pi, 0.0, 0.0, 0.0]))
    assert np.isfinite(np.asarray(tau, dtype=float)).all() and 0 <= phase < len(c.phases)


def test_a_plain_function_is_a_controller_on_the_default_arm_and_on_the_arm_given():
    def pd(t, z):
        return -30.0 * z[1] - 3.0 * z[3]

    assert isinstance(as_controller(pd), FunctionController) and as_controller(pd).phases == ("control",)
    z0 = (np.pi, 0.3, 0.0, 0.0)
    a = simulate(pd, initial_state=z0, duration=0.5)
    b = simulate(pd, arm=ARMS["paper"], initial_state=z0, duration=0.5)
    # the default arm and the arm given are the same MuJoCo model and the same callback (python path)
    np.testing.assert_allclose(a.log.z, b.log.z, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.log.tau[:, 0], -30.0 * a.log.z[:, 1] - 3.0 * a.log.z[:, 3], rtol=1e-12, atol=1e-12)
    assert set(a.log.phase) == {0}

    def with_phase(t, z):
        return np.array([-30.0 * z[1] - 3.0 * z[3]]), int(t > 0.25)

    c = simulate(with_phase, initial_state=z0, duration=0.5)
    np.testing.assert_array_equal(c.log.z, a.log.z)  # an array of one torque is the elbow's torque
    assert c.log.phases == ("tracking", "balancing") and c.summary.switched 
    assert c.summary.switch_time == c.log.t[c.log.t > 0.25][0]
    with pytest.raises(ParameterError, match="callable"):
        as_controller(42)


def test_a_controller_with_two_torques_on_the_acrobot_is_refused():
    def two(t, z):
        return np.zeros(2)

    with pytest.raises(ParameterError, match="returned 2 torques at t = 0 s; the arm has 1 motor"):
        simulate(two, duration=0.01)


def test_a_users_class_from_a_file_gets_its_options_and_the_arm(user_file):
    c = build(f"{user_file}:Traj:p2=8.5,fast=true,note=hi")
    assert (c.p2, c.fast, c.note) == (8.5, True, "hi") and c.arm == ARMS["paper"]
    three = ARMS["three-link-passive-first"]
    assert make(f"{user_file}:pd", arm=three)[1].fn.__name__ == "pd"
    ref = simulate(build("traj:0.5,8.5,5"), duration=6.0)
    mine = simulate(c, duration=6.0)
    assert mine.summary.switch_time == ref.summary.switch_time
    np.testing.assert_allclose(mine.log.z, ref.log.z, rtol=0, atol=1e-9)


@pytest.mark.parametrize("spec, message", [
    ("nofile.py:X", "no Python file 'nofile.py'"),
    ("{f}:Nope", "has no 'Nope'"),
    ("{f}:Traj:p2", "bad {f}:Traj option 'p2'; use KEY=VALUE"),
    ("{f}:Traj:speed=3", "raised TypeError in Traj(speed, arm)"),
    ("{f}:broken", "raised ValueError in broken(): no gain given"),
    ("{f}:pd:k=1", "is a function f(t, z); it takes no options"),
    ("no_such_module_xyz:C", "cannot import module 'no_such_module_xyz'"),
    ("spong:abc", "bad controller spec 'spong:abc'"),
    ("robust2:bogus=1", "bad robust2 option 'bogus=1'"),
    ("plan:", "needs the plan's file"),
    ("", "non-empty string"),
])
def test_bad_specs_are_refused_by_name(user_file, spec, message):
    spec = spec.format(f=user_file)
    with pytest.raises(ParameterError, match=re.escape(message.format(f=user_file))):
        build(spec)


def test_an_acrobot_controller_is_refused_for_another_arm():
    with pytest.raises(ParameterError, match="designed for a two-link Acrobot"):
        build("spong", arm="three-link-passive-first")


def test_parse_options_reads_numbers_booleans_none_and_text():
    assert parse_options("a=1, b=2.5,c=true,d=none,e=lqr") == {"a": 1, "b": 2.5, "c": True, "d": None, "e": "lqr"}


def test_the_example_lqr_balancer_is_lqr_on_the_linearization():
    """K of examples/lqr_balancer.py against scipy's Riccati solution on linearize's (A, B), for every arm, and the
    docs/controllers.md shows the file as it is."""
    for name in ("paper", "pendubot", "three-link-passive-middle", "four-link-mixed"):
        arm = ARMS[name]
        c = build(f"{EXAMPLE}:LQRBalancer:q=3,r=0.5", arm=arm)
        A, B = linearize(arm)
        P = scipy.linalg.solve_continuous_are(A, B, 3.0 * np.eye(len(A)), 0.5 * np.eye(B.shape[1]))
        np.testing.assert_allclose(c.K, B.T @ P / 0.5, rtol=1e-7, atol=1e-9)
        assert np.linalg.eigvals(A - B @ c.K).real.max() < 0
        np.testing.assert_array_equal(state_space(arm).A, A)
    assert EXAMPLE.read_text().strip() in (REPO / "docs" / "controllers.md").read_text()


def test_the_commands_run_a_users_controller(user_file, main_cli, tmp_path):
    """simulate --controller FILE:Class runs the Python callback of a user's subclass of the paper's controller
    and gives the built-in's summary; conflicting flags are one line, exit 2."""
    rc, out, err = main_cli("simulate", "--controller", f"{user_file}:Paper", "--json", "--duration", "6")
    assert rc == 0, err
    rc2, out2, _ = main_cli("simulate", "--json", "--duration", "6")
    mine, ref = json.loads(out), json.loads(out2)
    assert mine["switch_time"] == ref["switch_time"] and mine["balanced"] == ref["balanced"]
    np.testing.assert_allclose(mine["final_error"], ref["final_error"], rtol=0, atol=1e-9)
    for args, message in [
        (["--controller", "paper", "--plan", "x.json"], "give --controller or --plan, not both"),
        (["--controller", "paper", "--p2", "8"], "with --controller, give the trajectory in the spec"),
        (["--controller", "paper", "--initial-state", "1,2"], "--initial-state needs 4 numbers"),
        (["--controller", "spong", "--arm", "pendubot"], "designed for a two-link Acrobot"),
        (["--initial-state", "1,x,0,0"], "must be comma-separated numbers"),
    ]:
        rc, out, err = main_cli("simulate", *args)
        assert rc == 2 and out == "" and len(err.strip().splitlines()) == 1 and message in err, (args, err)


@pytest.mark.render
@pytest.mark.usefixtures("gl_backend")
@pytest.mark.xdist_group(run_group(LQR_COMMAND))  # the README run's worker
def test_the_readme_lqr_command_balances_as_it_says(readme_runs):
    """docs/controllers.md's first LQR command says it balances: its own run (shared with tests/test_readme.py)
    prints so."""
    line = LQR_COMMAND
    assert '"balanced: True"' in line
    run, _ = readme_runs(line)
    assert run.returncode == 0 and re.search(r"^\s*balanced: True$", run.stdout, re.M), run.stdout


def test_the_reference_solver_takes_plain_functions_and_one_torque_arrays():
    from acrobot_mj.sim.reference import reference_run

    z0 = (np.pi, 0.3, 0.0, 0.0)
    a = reference_run(lambda t, z: -30.0 * z[1] - 3.0 * z[3], initial_state=z0, t_end=0.5).log(1e-3)
    b = reference_run(lambda t, z: (np.array([-30.0 * z[1] - 3.0 * z[3]]), 0), initial_state=z0, t_end=0.5).log(1e-3)
    np.testing.assert_array_equal(a.z, b.z)
    np.testing.assert_array_equal(a.tau, b.tau)
    mujoco = simulate(lambda t, z: -30.0 * z[1] - 3.0 * z[3], initial_state=z0, duration=0.5, timestep=2.5e-4)
    np.testing.assert_allclose(mujoco.log.z[::4], a.z, rtol=0, atol=1e-6)  # RK4 at 0.25 ms against DOP853


def test_the_robust_controllers_take_an_elbow_plan_file_for_another_arm(tmp_path, built):
    """robust:plan=FILE and robust2:plan=FILE replan the robust variants on the plan's trajectory (here the double
    pendulum C.1 arm's 6 N m plan), and keep its file name's case; a plan of several joints is refused."""
    import json
    from pathlib import Path

    from acrobot_mj.studies import spec
    from acrobot_mj.controllers.planned import Plan

    root = Path(__file__).resolve().parents[1]
    path = root / "docs" / "double-pendulum" / "plan-6Nm.json"
    want = Plan.load(path).trajectories[0]
    robust = spec.build(f"robust:plan={path},torque_limit=6", arm="double-pendulum-c1")
    assert robust.trajectory == want and robust.torque_limit == 6.0
    robust2 = spec.build(f"robust2:plan={path},torque_limit=6,recovery_limit=6", arm="double-pendulum-c1")
    assert robust2.plan.trajectory == want and robust2.torque_limit == 6.0
    assert built("robust").trajectory != want
    two = tmp_path / "two.json"
    two.write_text(json.dumps({"joints": [{"joint": 2, "p1": 0.5, "p2": 9, "p3": 5, "start": 0.0, "end_turns": -1},
                                          {"joint": 3, "p1": 0.5, "p2": 9, "p3": 5, "start": 0.0, "end_turns": 0}]}))
    with pytest.raises(ParameterError):
        spec.build(f"robust:plan={two}", arm="three-link-passive-first")
    with pytest.raises(ParameterError, match="robust option"):
        spec.build("robust:leave=3")


def test_simulate_runs_robust2_replanned_on_the_c1_arm(main_cli):
    """robust2 carries a TVLQR plan in ``.plan``: simulate on another arm must not read it as a PlannedController's
    Plan (it raised AttributeError), and the replanned variant swings the C.1 arm up within its 6 N m."""
    plan = REPO / "docs" / "double-pendulum" / "plan-6Nm.json"
    rc, out, err = main_cli("simulate", "--arm", "double-pendulum-c1", "--timestep", "0.002", "--json", "--controller",
                            f"robust2:plan={plan},torque_limit=6,recovery_limit=6,identify=false")
    assert rc == 0, err
    res = json.loads(out)
    assert res["balanced"] and max(abs(x) for x in np.ravel(res["peak_torque"])) <= 6.0
