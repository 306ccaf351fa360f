"""The runner's perturbation hooks (held, state, data, sequences) and the two benchmark protocols: which joints
their pulses act on, their random draws, their model category with the motor inertia."""

import json

import mujoco
import numpy as np
import pytest

from acrobot_mj import ParameterError, simulate
from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.arm.model import Handles, load
from acrobot_mj.sim.disturb import MotorInertia
from acrobot_mj.sim.disturb import Disturbed, JointFriction, PulseArray, their_pulses
from acrobot_mj.studies.robustness.cases import Case, cases
from acrobot_mj.studies.robustness.runs import disturbed_run
from acrobot_mj.studies.robustness.setup import MODEL_VARIABLES, Setup

C1 = ARMS["double-pendulum-c1"]


class Constant:
    """u(t, z) = u, counting its calls."""

    def __init__(self, u=0.0):
        self.u, self.calls = u, []

    def reset(self):
        self.calls = []

    def __call__(self, t, z):
        self.calls.append(t)
        return self.u, 0


def test_a_held_perturbation_is_evaluated_once_per_step_at_its_start():
    seen = []

    class Step:
        held = True

        def __call__(self, t):
            seen.append(t)
            return (0.0, float(round(t / 1e-3)))  # a different torque in every step

    r = simulate(Constant(), C1, duration=0.01, timestep=1e-3, perturbation=Step())
    assert seen == pytest.approx([i * 1e-3 for i in range(10)], abs=1e-12)
    # the same run with the torque as a plain function of the step index at the stage times: the held one is
    # constant over each step, the plain one changes at the step's last stage (t + h), so the runs differ
    plain = simulate(Constant(), C1, duration=0.01, timestep=1e-3,
                     perturbation=lambda t: (0.0, float(int(t / 1e-3 + 1e-9))))
    assert not np.array_equal(r.log.z, plain.log.z)


def test_a_sequence_of_perturbations_is_their_sum():
    a = lambda t: (0.3, -0.2)  # noqa: E731
    b = JointFriction(1, damping=0.05, coulomb=0.02)
    both = simulate(Constant(), C1, duration=0.2, timestep=1e-3, perturbation=(a, b))

    def summed(t, z):
        return np.add(a(t), b(t, z))
    summed.needs_state = True
    ref = simulate(Constant(), C1, duration=0.2, timestep=1e-3, perturbation=summed)
    np.testing.assert_allclose(both.log.z, ref.log.z, rtol=0, atol=1e-15)
    with pytest.raises(ParameterError, match="must be callable"):
        simulate(Constant(), C1, duration=0.01, perturbation=(a, 3.0))


def test_motor_inertia_gives_their_mass_matrix_at_random_states():
    """With MotorInertia MuJoCo's accelerations solve (M + D) qdd = F, D = Ir [[gr^2 + 1, -gr], [-gr, gr^2]], M
    MuJoCo's own mass matrix and F its forces without the correction (an independent solve of the same system)."""
    m = load(C1, timestep=2e-3)
    d = mujoco.MjData(m)
    h = Handles.of(m, C1)
    mi = MotorInertia(1e-4, 6.0)
    D = 1e-4 * np.array([[37.0, -6.0], [-6.0, 36.0]])
    np.testing.assert_array_equal(mi.matrix(), D)
    rng = np.random.default_rng(3)
    full = np.empty((2, 2))
    for _ in range(50):
        z, u = rng.uniform(-3, 3, 4), rng.uniform(-6, 6)
        h.set_state(m, d, z)
        d.ctrl[:] = u
        d.qfrc_applied[:] = 0.0
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, full)
        f = d.qfrc_actuator + d.qfrc_passive - d.qfrc_bias
        expected = np.linalg.solve(full + D, f)
        d.qfrc_applied[h.dof] = mi(m, d, h.dof)
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(d.qacc, expected, rtol=1e-12, atol=1e-12)
    with pytest.raises(ParameterError, match="motor inertia"):
        MotorInertia(-1.0)


def test_their_pulses_act_on_the_elbow_only_and_are_held_on_their_grid():
    p = their_pulses(np.random.default_rng(5), t_max=10.0, timestep=2e-3)
    assert p.values.shape == (2, 5000) and not p.values[0].any() and np.abs(p.values[1]).max() > 0.4
    both = their_pulses(np.random.default_rng(5), t_max=10.0, timestep=2e-3, acts=(True, True))
    np.testing.assert_array_equal(both.values[1], p.values[1])  # the same draws; the shoulder row only is zeroed
    assert np.abs(both.values[0]).max() > 0.4
    # their index int(t / dt): the step that starts at t = 3 dt (accumulated) reads column int(t / dt)
    t = 0.0
    for i in range(7):
        np.testing.assert_array_equal(p(t), p.values[:, int(t / 2e-3)])
        t += 2e-3
    np.testing.assert_array_equal(p(10.5), np.zeros(2))
    assert PulseArray.held


def test_their_protocol_draws_their_normals_every_step_and_always_computes_the_response():
    seed = np.random.SeedSequence(9)
    w = Disturbed(Constant(1.0), velocity_noise=0.1, seed=seed, protocol="double_pendulum")
    w.reset()
    w.begin_step(0.0, np.zeros(4))
    z = w.measure(np.zeros(4))
    rng = np.random.default_rng(np.random.SeedSequence(9))
    n = rng.normal(0.0, (0.0, 0.0, 0.1, 0.1), 4)
    np.testing.assert_array_equal(z, [0.0, 0.0, n[2], n[3]])
    assert w(0.0, np.zeros(4))[0] == 0.0 + 1.0 * (1.0 - 0.0) + 0.0
    # their step order: 4 measurement, 2 torque, 4 process-noise normals; the next step's measurement follows
    rng.normal(0.0, (0.0, 0.0), 2)
    rng.normal(0.0, (0.0, 0.0, 0.0, 0.0), 4)
    n = rng.normal(0.0, (0.0, 0.0, 0.1, 0.1), 4)
    w.begin_step(2e-3, np.zeros(4))
    np.testing.assert_array_equal(w.measure(np.zeros(4)), [0.0, 0.0, n[2], n[3]])
    with pytest.raises(ParameterError, match="protocol"):
        Disturbed(Constant(), protocol="theirs")


def test_setup_protocol_defaults_and_model_variables():
    assert Setup.of("double-pendulum-c1", unscaled=True).protocol == "double_pendulum"
    assert Setup.of("paper").protocol == "acrobot-mj"
    assert Setup.of("paper", protocol="double_pendulum").theirs
    u = Setup.of("double-pendulum-c1", unscaled=True)
    assert u.model_variables == ("Ir",) + MODEL_VARIABLES
    model = cases("model", setup=u)
    assert len(model) == 210 and [c.value for c in model if c.variable == "Ir"] == pytest.approx(
        np.linspace(0.0, 1e-4, 21).tolist(), abs=0)
    assert len(cases("model")) == 189
    with pytest.raises(ParameterError, match="protocol"):
        Setup.of("paper", protocol="nosuch")


def test_their_protocol_holds_the_controller_over_each_step_and_ours_calls_it_at_every_stage():
    c = Constant(0.5)
    theirs = disturbed_run(c, Case("nominal", "", 0, 0.0, 0, ()), duration=0.02,
                           setup=Setup.of("double-pendulum-c1", unscaled=True))
    assert len(c.calls) == 11 and theirs.log.meta["control_period"] == 2e-3  # 10 steps and the final sample
    disturbed_run(c, Case("nominal", "", 0, 0.0, 0, ()), duration=0.02,
                  setup=Setup.of("double-pendulum-c1", unscaled=True, protocol="acrobot-mj"))
    assert len(c.calls) == 41


def test_their_pulses_leave_the_shoulder_alone_and_ours_push_it():
    """A pulse profile of the perturbation category on a controller that applies nothing: their protocol's run
    moves only through the elbow's pulses; with the shoulder's rows of the same draws also applied it differs."""
    case = cases("perturbation", profiles=1, setup=Setup.of("double-pendulum-c1", unscaled=True))[0]
    r = disturbed_run(Constant(0.0), case, setup=Setup.of("double-pendulum-c1", unscaled=True))
    rng = np.random.default_rng(np.random.SeedSequence(case.seed))
    elbow = their_pulses(rng, t_max=10.0, timestep=2e-3, amplitude_range=(0.5, 5.0))
    ref = simulate(Constant(0.0), C1, duration=10.0, timestep=2e-3, perturbation=elbow, control_period=2e-3)
    np.testing.assert_allclose(r.log.z, ref.log.z, rtol=0, atol=1e-12)
    rng = np.random.default_rng(np.random.SeedSequence(case.seed))
    both = their_pulses(rng, t_max=10.0, timestep=2e-3, amplitude_range=(0.5, 5.0), acts=(True, True))
    pushed = simulate(Constant(0.0), C1, duration=10.0, timestep=2e-3, perturbation=both, control_period=2e-3)
    assert np.max(np.abs(pushed.log.z - ref.log.z)) > 0.1


def test_cli_robustness_protocol(main_cli):
    code, out, err = main_cli("robustness", "--arm", "double-pendulum-c1", "--unscaled", "--controllers", "spong:6",
                              "--categories", "delay", "--levels", "2", "--jobs", "1", "--json", "--no-progress")
    assert code == 0, err
    res = json.loads(out)
    st = res["settings"]
    assert st["protocol"] == "double_pendulum" and st["model_variables"][0] == "Ir" and len(st["model_variables"]) == 10
    assert res["controllers"]["spong:6"]["categories"]["delay"]["runs"] == 2
    code, out, err = main_cli("robustness", "--protocol", "theirs", "--no-progress")
    assert code == 2 and "\n" not in err.strip() and "protocol" in err


def test_compare_holds_the_torque_and_records_the_period(tmp_path):
    """compare with a control period: every run holds the torque (the same metrics as simulate's held run), the
    JSON records the period, and the continuous-time scipy reference is refused with it."""
    from acrobot_mj.studies.compare import compare, load_json, make_controller, write_outputs
    from acrobot_mj.studies.metrics import all_metrics

    runs = compare(["paper"], starts=1, duration=5.0, timesteps=(1e-3,), reference=False, exact=False,
                   control_period=2e-3)
    z0 = runs[0].starts[0]
    held = simulate(make_controller("paper")[1], duration=5.0, timestep=1e-3, initial_state=z0, control_period=2e-3)
    assert runs[0].metrics[0] == all_metrics(held.log)
    every = simulate(make_controller("paper")[1], duration=5.0, timestep=1e-3, initial_state=z0)
    assert all_metrics(every.log) != all_metrics(held.log)
    write_outputs(runs, tmp_path, video=False)
    assert load_json(tmp_path / "compare.json")[0].control_period == 2e-3
    assert json.loads((tmp_path / "compare.json").read_text())["settings"]["control_period_s"] == 2e-3
    with pytest.raises(ParameterError, match="reference"):
        compare(["paper"], starts=1, duration=5.0, timesteps=(1e-3,), control_period=2e-3)
    with pytest.raises(ParameterError, match="whole number"):
        compare(["paper"], starts=1, duration=5.0, timesteps=(1e-3,), reference=False, control_period=1.5e-3)
