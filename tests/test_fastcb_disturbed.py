"""The compiled callback under disturbances, with the energy baseline and TVLQR: the same runs as the Python
callback, bit for bit (every log column compared with ``np.array_equal``)."""

import mujoco
import numpy as np
import pytest

from acrobot_mj import ParameterError
from acrobot_mj.arm.model import Handles, load
from acrobot_mj.controllers.adaptive import SWITCHED, RobustController
from acrobot_mj.controllers.energy import SpongController
from acrobot_mj.controllers.paper import HybridController
from acrobot_mj.controllers.tvlqr import TVLQRController
from acrobot_mj.sim import runner
from acrobot_mj.sim.disturb import Disturbed, JointFriction, MotorInertia, random_pulses, their_pulses
from acrobot_mj.sim.fastcb import refusal, supports
from acrobot_mj.sim.runner import installed, simulate

DT = 2e-3
DURATION = 3.0


@pytest.fixture(scope="module")
def controllers():
    """One of each compiled kind (simulate resets them), TVLQR with a torque limit that binds."""
    return {"paper": HybridController(), "spong": SpongController(), "robust": TVLQRController(torque_limit=150.0),
            "robust2": RobustController(torque_limit=200.0)}


DISTURBANCES = {
    "none": {},
    "delay": {"delay_steps": 6},
    "velocity_noise": {"velocity_noise": 0.3},
    "torque_noise": {"torque_noise": 4.0},
    "slow_response": {"responsiveness": 0.3},
    "fast_response": {"responsiveness": 1.8},
    "torque_limit": {"torque_limit": 25.0},
    "all": {"delay_steps": 3, "velocity_noise": 0.1, "torque_noise": 2.0, "responsiveness": 0.7, "torque_limit": 60.0},
}


def assert_same_run(make, **kw):
    """Run ``make()`` compiled and in Python; the logs and the latched switches are equal bit for bit."""
    runs = {}
    for compiled in (True, False):
        c = make()
        r = simulate(c, duration=DURATION, timestep=DT, compiled=compiled, **kw)
        runs[compiled] = (r, getattr(c, "switch", None))
    (rc, switch_c), (rp, switch_p) = runs[True], runs[False]
    for name in ("t", "z", "tau", "tau_cmd", "phase"):
        assert np.array_equal(getattr(rc.log, name), getattr(rp.log, name)), name
    assert rc.callback_calls == rp.callback_calls
    assert switch_c == switch_p
    return rc


def pulses(kind):
    rng = np.random.default_rng(11)
    if kind == "gauss":
        return random_pulses(rng, t_max=DURATION, min_gap=0.3, amplitude_range=(5.0, 40.0))
    return their_pulses(rng, t_max=DURATION, min_gap=0.3, timestep=DT, amplitude_range=(5.0, 40.0))


@pytest.mark.parametrize("protocol", ["acrobot-mj", "double_pendulum"])
@pytest.mark.parametrize("disturbance", list(DISTURBANCES))
@pytest.mark.parametrize("name", ["paper", "spong", "robust", "robust2"])
def test_disturbed_compiled_run_equals_the_python_run(controllers, name, disturbance, protocol):
    period = DT if protocol == "double_pendulum" else None  # their step: once per step, held over its stages
    kw = DISTURBANCES[disturbance]
    make = lambda: Disturbed(controllers[name], seed=np.random.SeedSequence(7), protocol=protocol, **kw)  # noqa: E731
    assert supports(make(), control_steps=None if period is None else 1, steps=1, hooks=True)
    r = assert_same_run(make, control_period=period)
    if kw.get("torque_limit"):
        assert np.max(np.abs(r.log.tau)) <= kw["torque_limit"]


@pytest.mark.parametrize("perturbation", ["gauss", "array", "both"])
@pytest.mark.parametrize("name", ["paper", "spong", "robust", "robust2"])
def test_perturbed_compiled_run_equals_the_python_run(controllers, name, perturbation):
    p = (pulses("gauss"), pulses("array")) if perturbation == "both" else pulses(perturbation)
    assert supports(controllers[name], perturbation=p, hooks=True)
    assert_same_run(lambda: controllers[name], perturbation=p)
    # and under their step, disturbed
    assert_same_run(lambda: Disturbed(controllers[name], seed=3, protocol="double_pendulum", velocity_noise=0.05,
                                      torque_noise=1.0), perturbation=p, control_period=DT)


@pytest.mark.parametrize("steps", [1, 3, 10])
@pytest.mark.parametrize("name", ["paper", "spong", "robust", "robust2"])
def test_control_period_compiled_run_equals_the_python_run(controllers, name, steps):
    r = assert_same_run(lambda: controllers[name], control_period=steps * DT)
    held = r.log.tau[:-1].reshape(-1, steps)  # the torque is held over each period
    assert np.all(held == held[:, :1])


def test_the_other_controller_kinds_run_compiled_by_default(controllers):
    for name in ("spong", "robust"):
        c = controllers[name]
        assert supports(c)
        calls = []
        original = type(c).__call__
        try:  # a Python call during the run would show the run is not compiled
            type(c).__call__ = lambda self, t, z: calls.append(t) or original(self, t, z)
            r = simulate(c, duration=0.5, timestep=DT)
        finally:
            type(c).__call__ = original
        assert len(calls) == 1  # the final row only, after the run
        assert r.callback_calls == 4 * 250


def test_noise_is_drawn_in_the_protocols_order():
    """draw_noise takes the generator's numbers as each protocol's per-step calls of numpy's ``normal`` do."""
    v, u, steps = 0.3, 2.5, 50
    for protocol in ("acrobot-mj", "double_pendulum"):
        for sv, su in ((v, u), (v, 0.0), (0.0, u), (0.0, 0.0)):
            d = Disturbed(HybridController(), velocity_noise=sv, torque_noise=su, seed=5, protocol=protocol)
            rng = np.random.default_rng(5)
            expected = np.zeros((steps, 3))
            for i in range(steps):
                if protocol == "double_pendulum":  # their get_measurement, get_real_applied_u, process noise
                    expected[i, :2] = rng.normal(0.0, (0.0, 0.0, sv, sv), 4)[2:]
                    expected[i, 2] = rng.normal(0.0, (0.0, su), 2)[1]
                    rng.normal(0.0, (0.0, 0.0, 0.0, 0.0), 4)
                else:
                    if sv:
                        expected[i, :2] = rng.normal(0.0, sv, 2)
                    if su:
                        expected[i, 2] = rng.normal(0.0, su)
            assert np.array_equal(d.draw_noise(steps), expected)
            assert d._rng.random() == rng.random()  # the generators stand at the same place


@pytest.mark.parametrize("category", ["model", "velocity_noise", "torque_noise", "torque_response", "delay",
                                      "perturbation"])
def test_robustness_cases_score_the_same_on_both_paths(category, monkeypatch):
    from acrobot_mj.studies.robustness.cases import cases
    from acrobot_mj.studies.robustness.runs import run_case
    from acrobot_mj.studies.spec import build

    sample = cases(category, n_levels=3, reps=1, profiles=2)[-2:]
    for spec in ("paper", "spong", "robust", "robust2"):
        c = build(spec)
        fast = [run_case(c, case, duration=4.0) for case in sample]
        monkeypatch.setattr(runner, "supports", lambda *a, **k: False)
        slow = [run_case(c, case, duration=4.0) for case in sample]
        monkeypatch.undo()
        assert fast == slow, (spec, category)


class Lagging:
    """A user's controller: a PD law on the elbow (not a compiled kind)."""

    phases = ("pd",)

    def __init__(self):
        self.calls = 0

    def reset(self):
        self.calls = 0

    def __call__(self, t, z):
        self.calls += 1
        return -20.0 * z[1] - 2.0 * z[3], 0


def test_robust2_runs_compiled_with_python_only_for_the_events_of_a_step_start(controllers):
    """simulate runs robust2 compiled, steps and their starts included: Python sees only the events a step's start
    leaves (the switch, the redesigns, room for samples) and the final row's call; a binding for a caller that does
    not step through it (the live viewer, ``installed``), and robust2 without its estimator, keep the Python path."""
    c = controllers["robust2"]
    assert supports(c, hooks=True) and not supports(c)
    assert "steps through the binding" in refusal(Disturbed(c, delay_steps=2))
    assert "estimator" in refusal(RobustController(estimate=False), hooks=True)
    calls, begins, events = [], [], []
    call, begin, handle = RobustController.__call__, RobustController.begin_step, RobustController.handle
    try:
        RobustController.__call__ = lambda self, t, z: calls.append(t) or call(self, t, z)
        RobustController.begin_step = lambda self, t, z: begins.append(t) or begin(self, t, z)
        RobustController.handle = lambda self, flags, t: events.append((flags, t)) or handle(self, flags, t)
        r = simulate(c, duration=5.0, timestep=DT)
    finally:
        RobustController.__call__, RobustController.begin_step, RobustController.handle = call, begin, handle
    assert len(calls) == 1 and not begins  # the final row's call only
    assert r.callback_calls == 4 * 2500
    switched = [t for flags, t in events if flags & SWITCHED]
    assert switched == [pytest.approx(c.t_f, abs=DT)] and c.switch.time == switched[0]  # the switch, at t_f
    assert all(t in r.log.t for _, t in events) and len(events) < 2500 // 50  # at step starts, rarely
    m = load()
    d = mujoco.MjData(m)
    with pytest.raises(ParameterError, match="steps through the binding"):
        with installed(m, d, c, compiled=True, log_capacity=3):
            pass


def test_a_users_controller_under_disturbed_runs_on_the_python_path():
    inner = Lagging()
    d = Disturbed(inner, delay_steps=2, torque_noise=0.5, seed=1)
    assert not supports(d) and "PlannedController" in refusal(d)
    r = simulate(d, duration=0.2, timestep=DT, initial_state=[0.1, 0.2, 0.0, 0.0])
    assert inner.calls == 4 * 100 + 1  # every RK4 stage, then the final row: Python calls
    assert np.all(np.isfinite(r.log.z))
    with pytest.raises(ParameterError, match="no compiled callback for Disturbed"):
        simulate(d, duration=0.2, timestep=DT, compiled=True)


def test_perturbations_without_a_compiled_form_keep_the_python_path(controllers):
    c = controllers["paper"]
    for p in (MotorInertia(1e-4), JointFriction(0, damping=0.1), lambda t: (0.0, 0.1)):
        assert not supports(c, perturbation=p)
    assert not supports(c, perturbation=(pulses("array"), pulses("array")))
    r = simulate(c, duration=0.1, timestep=DT, perturbation=JointFriction(1, damping=0.5))
    assert r.callback_calls == 200


def test_a_noisy_binding_refuses_steps_it_drew_no_noise_for():
    m = load()
    d = mujoco.MjData(m)
    Handles.of(m).set_state(m, d, [np.pi, 0, 0, 0])
    c = Disturbed(HybridController(), velocity_noise=0.1, seed=0)
    assert not supports(c)  # unbounded: e.g. the live viewer keeps the Python path
    with pytest.raises(ParameterError, match="more steps than the 3"):
        with installed(m, d, c, compiled=True, log_capacity=3):
            for _ in range(5):
                mujoco.mj_step(m, d)
