"""The paper's method on any arm (acrobot_mj.controllers.planned): tracking law, stabilizer, plan files, and the
paper's arm through the general code path."""

import json
import math

import numpy as np
import pytest

from acrobot_mj.arm import dynamics
from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.arm.check import random_arm
from acrobot_mj.controllers.paper import HybridController
from acrobot_mj.controllers.planned import Plan, PlannedController, default_poles, hanging_state
from acrobot_mj.controllers.trajectory import PAPER_23, PAPER_26, Trajectory
from acrobot_mj.errors import ParameterError
from acrobot_mj.sim.runner import simulate

MULTI = ("pendubot", "three-link-passive-first", "three-link-passive-middle", "four-link-mixed")


def _plan(arm, rows=None):
    rows = rows or [[0.5, 9.0, 5.0, -1]] * len(arm.active)
    return Plan.for_arm(arm, rows)


@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_tracking_law_gives_the_active_joints_their_commanded_accelerations_exactly(n):
    """On the model, the tracking torques make every active joint's acceleration equal to the PD-corrected
    planned acceleration v = qbar'' - Kp e - Kd e' (to round-off), for random arms (damped ones too), states and
    times; v is computed here from the plan directly. (The law does not read the stabilizer (19): its gain is
    given, not designed for each arm.)"""
    rng = np.random.default_rng(n)
    worst = 0.0
    for _ in range(10):
        arm = random_arm(n, rng)
        c = PlannedController(arm, _plan(arm, [[rng.uniform(0.1, 0.9), rng.uniform(1, 15), rng.uniform(1, 10),
                                                int(rng.integers(-1, 2))] for _ in arm.active]),
                              gain=np.zeros((len(arm.active), 2 * n)))
        for _ in range(20):
            z, t = rng.uniform(-3, 3, 2 * n), rng.uniform(0, 5)
            tau = c.tracking_torque(t, z)
            acc = dynamics.qacc(arm, z, tau)
            for a, j in enumerate(arm.active):
                r, rd, rdd = c.plan.trajectories[a].evaluate(t)
                v = rdd - c.Kp * (z[j] - r) - c.Kd * (z[n + j] - rd)
                worst = max(worst, abs(acc[j] - v) / max(1.0, abs(v)))
    assert worst < 1e-11


def test_tracking_law_for_the_paper_arm_is_16():
    """For the paper's Acrobot the general law is (16) of the closed-form model (1)-(8), to round-off."""
    c, h = PlannedController(ARMS["paper"], Plan((PAPER_26,), (1,))), HybridController(PAPER_26)
    rng = np.random.default_rng(0)
    for _ in range(500):
        z, t = rng.uniform(-3, 3, 4), rng.uniform(0, 6)
        assert c.tracking_torque(t, z)[0] == pytest.approx(h.tracking_torque(t, z), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("name", MULTI + ("paper",))
def test_stabilizer_places_the_requested_poles(name):
    """eig(A - B K) of the n-link linearization (an independent complex-step derivative of the model) are the
    requested poles, for the default ones and for another set."""
    arm = ARMS[name]
    A, B = dynamics.linearize(arm)
    for poles in (None, tuple(-1.5 - 0.7 * i for i in range(2 * arm.n))):
        c = PlannedController(arm, _plan(arm), poles=poles)
        assert c.design == "place"
        want = np.sort(np.array(default_poles(arm.n) if poles is None else poles))
        got = np.sort(np.linalg.eigvals(A - B @ c.K).real)
        assert np.allclose(got, want, rtol=1e-6)
        assert np.max(np.abs(np.linalg.eigvals(A - B @ c.K).imag)) < 1e-6


def test_paper_stabilizer_is_25():
    """For the paper's arm the general design is the paper's gain (25) (the same python-control placement)."""
    c = PlannedController(ARMS["paper"], Plan((PAPER_26,), (1,)))
    assert np.allclose(c.K.ravel(), HybridController().K, rtol=1e-12)


@pytest.fixture(scope="module")
def paper_runs():
    return {name: (simulate(PlannedController(ARMS["paper"], Plan((tr,), (1,)))), simulate(HybridController(tr)))
            for name, tr in (("26", PAPER_26), ("23", PAPER_23))}


@pytest.mark.xdist_group("planned-paper-runs")  # shares the module fixture's run: one worker
def test_paper_arm_through_the_general_path_switches_at_4108_for_26(paper_runs):
    new, old = paper_runs["26"]
    assert new.summary.switched and new.summary.balanced
    assert new.summary.switch_time == pytest.approx(4.108, abs=5e-4)
    assert new.summary.switch_time == old.summary.switch_time
    assert np.max(np.abs(new.log.z - old.log.z)) < 1e-9  # round-off of the two models, not of the method
    assert np.max(np.abs(new.log.tau - old.log.tau)) < 1e-6


@pytest.mark.xdist_group("planned-paper-runs")  # shares the module fixture's run: one worker
def test_paper_arm_through_the_general_path_does_not_switch_for_23(paper_runs):
    new, old = paper_runs["23"]
    assert not new.summary.switched and not old.summary.switched
    assert np.max(np.abs(new.log.z - old.log.z)) < 1e-9


@pytest.mark.parametrize("name", ["three-link-passive-middle", "four-link-mixed"])
def test_compiled_and_python_callbacks_log_the_same_run(name):
    arm = ARMS[name]
    c = PlannedController(arm, _plan(arm))
    a, b = simulate(c, duration=1.0, compiled=True), simulate(c, duration=1.0, compiled=False)
    for x, y in ((a.log.z, b.log.z), (a.log.tau, b.log.tau), (a.log.phase, b.log.phase)):
        assert np.array_equal(x, y)


def test_the_switch_latches_once_and_the_box_covers_all_joints():
    arm = ARMS["three-link-passive-first"]
    c = PlannedController(arm, _plan(arm))
    upright = np.zeros(6)
    upright[1] = -2 * math.pi  # the plan's end angle of joint 2
    off = upright.copy()
    off[0] = 0.2  # the passive joint outside the box
    assert c(0.0, off)[1] == 0 and c.switch is None
    assert c(0.1, upright)[1] == 1 and c.switch.time == 0.1
    assert c(0.2, off)[1] == 1 and c.switch.time == 0.1  # latched
    c.reset()
    assert c.switch is None and c(0.3, off)[1] == 0


def test_plan_json_round_trip_and_file(tmp_path):
    arm = ARMS["four-link-mixed"]
    plan = _plan(arm, [[0.3, 7.25, 4.5, -1], [0.6, 11.0, 2.0, 1]])
    assert Plan.loads(plan.dumps()) == plan
    path = plan.save(tmp_path / "p.json")
    assert Plan.load(path) == plan
    assert json.loads(path.read_text())["joints"][1] == {"joint": 4, "p1": 0.6, "p2": 11.0, "p3": 2.0, "start": 0.0,
                                                         "end_turns": 1}
    assert plan.trajectories[1].q2e == 2 * math.pi and plan.joints == arm.active


BAD_PLANS = [
    ("[]", "a plan is an object"),
    ('{"joints": [{"joint": 2, "p1": 0.5, "p2": 9, "p3": 5}]}', "entry 1: missing 'end_turns'"),
    ('{"joints": [{"joint": 2, "p1": 0.5, "p2": 9, "p3": 5, "end_turns": -1, "speed": 1}]}', "entry 1: unknown key 'speed'"),
    ('{"joints": [{"joint": 2, "p1": 1.5, "p2": 9, "p3": 5, "end_turns": -1}]}', "entry 1: p1 must lie in the open interval"),
    ('{"joints": [{"joint": 2, "p1": 0.5, "p2": -9, "p3": 5, "end_turns": -1}]}', "entry 1: p2 must be > 0"),
    ('{"joints": [{"joint": 2, "p1": 0.5, "p2": 9, "p3": 5, "end_turns": 0.5}]}', "end_turns must be a whole number"),
    ('{"joints": [{"joint": 0, "p1": 0.5, "p2": 9, "p3": 5, "end_turns": -1}]}', "joint must be a joint number >= 1"),
    ('{"joints": [{"joint": 2, "p1": "a", "p2": 9, "p3": 5, "end_turns": -1}]}', "p1 must be a finite number"),
    ("{", "not JSON"),
]


@pytest.mark.parametrize("text, message", BAD_PLANS)
def test_bad_plans_are_refused_naming_the_entry_and_field(text, message):
    with pytest.raises(ParameterError, match=message.replace("(", r"\(")):
        Plan.loads(text)


def test_a_plan_for_other_joints_is_refused():
    arm = ARMS["three-link-passive-first"]
    with pytest.raises(ParameterError, match=r"drives joints \[2\].*active joints \[2, 3\]"):
        PlannedController(arm, Plan((PAPER_26,), (1,)))
    with pytest.raises(ParameterError, match="whole number of turns"):
        Plan((Trajectory(0.5, 9, 5, 0.0, 1.0),), (1,))


@pytest.mark.slow
def test_cli_simulate_with_a_plan_runs_any_arm_and_refuses_bad_input(tmp_path, main_cli):
    """``main`` in this process (the pages' `simulate --plan` commands run as processes: tests/test_readme.py)."""
    good = Plan((PAPER_26,), (1,)).save(tmp_path / "p.json")
    rc, stdout, stderr = main_cli("simulate", "--plan", good, "--json", "--save", tmp_path / "log.csv")
    assert rc == 0, stderr
    out = json.loads(stdout)
    assert out["switched"] and out["balanced"] and abs(out["switch_time"] - 4.108) < 5e-4
    assert Plan.from_dict(out["plan"]) == Plan.load(good)
    header = (tmp_path / "log.csv").read_text().splitlines()[0]
    assert header == "t,q1,q2,q1dot,q2dot,tau2,phase,q2bar,q2bar_dot,q2bar_ddot,tau2_cmd"  # applied torque, plan, command
    bad = tmp_path / "bad.json"
    bad.write_text('{"joints": [{"joint": 2, "p1": 0.5, "p2": 9, "p3": 5}]}')
    for args, message in (
            (("--arm", "three-link-passive-first"), "needs --plan FILE.json"),
            (("--arm", "three-link-passive-first", "--plan", str(good)), "p.json' drives joints [2]"),
            (("--plan", str(bad)), "entry 1: missing 'end_turns'"),
            (("--plan", str(tmp_path / "none.json")), "cannot read the plan"),
            (("--plan", str(good), "--param", "m2=1.1"), "--param and --model-error")):
        rc, stdout, stderr = main_cli("simulate", *args)
        assert rc == 2, args
        assert message in stderr and len(stderr.strip().splitlines()) == 1, (args, stderr)
        assert stdout == ""


def test_hanging_state():
    assert hanging_state(ARMS["four-link-mixed"]).tolist() == [math.pi] + [0.0] * 7


#: a three-link plan that swings up and balances (found by a random search over the search box)
THREE_LINK_PLAN = [[0.496, 6.46, 16.184, 1], [0.585, 19.069, 17.601, 0]]


@pytest.fixture(scope="module")
def three_link_run():
    arm = ARMS["three-link-passive-first"]
    c = PlannedController(arm, Plan.for_arm(arm, THREE_LINK_PLAN))
    return arm, c, simulate(c, duration=4.0)


@pytest.mark.slow
@pytest.mark.xdist_group("planned-three-link-run")  # shares the module fixture's run: one worker
def test_mujoco_agrees_with_the_scipy_reference_for_a_three_link_closed_loop(three_link_run):
    """MuJoCo (RK4 at 1 ms, the controller at every stage) against DOP853 on the n-link model (no MuJoCo): the
    switch time within 1 ms and the state before the switch to 1e-5."""
    from acrobot_mj.sim.reference import reference_run

    arm, c, run = three_link_run
    assert run.summary.switched and run.summary.balanced
    ref = reference_run(PlannedController(arm, c.plan), params=arm, t_end=run.summary.switch_time + 0.5)
    (t_switch, phase), = ref.phase_changes
    assert phase == 1 and abs(t_switch - run.summary.switch_time) <= 1e-3
    before = run.log.t < min(t_switch, run.summary.switch_time) - 1e-3
    assert np.max(np.abs(ref(run.log.t[before]) - run.log.z[before])) < 1e-5


@pytest.mark.xdist_group("planned-three-link-run")  # shares the module fixture's run: one worker
def test_render_draws_any_arm_to_an_mp4(three_link_run, tmp_path):
    """The MP4 of a three-link run has its frames; a frame shows the third link (green: only arms of three or
    more links have one) and the two-link Acrobot's frame does not."""
    from acrobot_mj.viz.frames import FrameRenderer
    from acrobot_mj.viz.video import probe_video, render_video

    arm, c, run = three_link_run
    info = render_video(run.log, tmp_path / "three.mp4", width=320, height=240, arm=arm, title="three links")
    probe = probe_video(info.path)
    assert probe["codec"] == "h264" and probe["size"] == (320, 240) and probe["frames"] == info.frames

    def green(pixels):
        p = pixels.astype(int)
        return int(np.sum((p[..., 1] > p[..., 0] + 40) & (p[..., 1] > p[..., 2] + 40)))

    with FrameRenderer(run.log, width=320, height=240, arm=arm, overlay=False, trail=0) as fr:
        assert green(fr.render(0.0)) > 20
    two = simulate(PlannedController(ARMS["paper"], Plan((PAPER_26,), (1,))), duration=0.1)
    with FrameRenderer(two.log, width=320, height=240, arm=ARMS["paper"], overlay=False, trail=0) as fr:
        assert green(fr.render(0.0)) == 0


_ENTRY = '"joint": 2, "p1": 0.5, "p2": 9, "p3": 5'
HOSTILE_PLANS = {
    "end-turns-10**400": '{"joints": [{%s, "end_turns": 1%s}]}' % (_ENTRY, "0" * 400),
    "end-turns-5000-digits": '{"joints": [{%s, "end_turns": %s}]}' % (_ENTRY, "1" * 5000),
    "end-turns-beyond-range": '{"joints": [{%s, "end_turns": 1001}]}' % _ENTRY,
    "p1-10**400": '{"joints": [{"joint": 2, "p1": 1%s, "p2": 9, "p3": 5, "end_turns": 0}]}' % ("0" * 400),
    "start-10**400": '{"joints": [{%s, "start": 1%s, "end_turns": 0}]}' % (_ENTRY, "0" * 400),
    "nested-100000-deep": "[" * 100_000 + "]" * 100_000,
    "nested-objects": '{"joints": ' + '{"a": ' * 50_000 + "1" + "}" * 50_001,
    "no-joints": '{"joints": []}',
}


@pytest.mark.parametrize("text", HOSTILE_PLANS.values(), ids=HOSTILE_PLANS.keys())
def test_hostile_plans_are_refused_in_one_line_naming_the_file(text):
    with pytest.raises(ParameterError) as info:
        Plan.loads(text, source="hostile.json")
    message = str(info.value)
    assert message.startswith("hostile.json: ") and message.count("hostile.json") == 1
    assert len(message.splitlines()) == 1 and len(message) < 400


@pytest.mark.parametrize("how, name", [(("--plan", "{}"), "end-turns-10**400"),
                                       (("--plan", "{}"), "nested-100000-deep"),
                                       (("--controller", "plan:{}"), "end-turns-5000-digits"),
                                       (("--controller", "robust2:plan={}"), "end-turns-10**400"),
                                       (("--controller", "robust:plan={}"), "nested-100000-deep")],
                         ids=["--plan", "--plan-nested", "plan:", "robust2:plan=", "robust:plan="])
def test_cli_refuses_hostile_plans_every_way_a_plan_is_given(tmp_path, how, name, main_cli):
    """The deeply nested plans run the console script as a fresh process (a recursion as deep as the interpreter
    allows); the others run ``main`` here (conftest's ``main_cli``)."""
    from test_cli import cli

    path = tmp_path / "hostile.json"
    path.write_text(HOSTILE_PLANS[name])
    run = cli if name.startswith("nested") else main_cli
    rc, out, err = run("simulate", how[0], how[1].format(path), "--duration", "0.1", cwd=tmp_path)
    assert rc == 2 and out == "" and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1 and "hostile.json" in err


@pytest.mark.parametrize("spec", ["plan:{}", "robust2:plan={}", "robust:plan={}"])
def test_a_plan_for_other_joints_names_its_file(tmp_path, spec):
    from acrobot_mj.studies.spec import build

    path = Plan((Trajectory(0.5, 9, 5, math.pi, 0.0),), (0,)).save(tmp_path / "shoulder.json")
    with pytest.raises(ParameterError, match=r"shoulder\.json.*drives joints \[1\]"):
        build(spec.format(path))
