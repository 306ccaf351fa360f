"""The double_pendulum project's design C.1 acrobot (``double-pendulum-c1``) against their own equations.

The reference is their equations of motion ported here from ``symbolic_plant.py`` of
dfki-ric-underactuated-lab/double_pendulum (commit 699c93495257ef8aa0f55e424ac1d1f13e8d61d3, formulas
"UnderactuatedLecture"), written in their coordinates (q1 = 0 hanging) with their parameter meanings (I about the
joint, motor inertia Ir with gear ratio gr, damping b, Coulomb friction cf atan(100 qd)); nothing of this package's
physics is used to build it. Their LQR controller (``controller/lqr/lqr_controller.py``, ``lqr.py``) with the
costs of their C.1 acrobot leaderboard entries (``leaderboard/acrobot/robustness_v2/con_ilqr_riccati_lqr.py``:
Q = diag(0.97, 0.93, 0.39, 0.26), R = diag(0.11, 0.11)) and their simulator's step (``simulation/simulation.py``:
torque clipped to the limit, held over an RK4 step of 2 ms) are ported the same way.
"""

import math

import mujoco
import numpy as np
import pytest
import scipy.linalg

from acrobot_mj.arm import dynamics
from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.arm.double_pendulum import (BENCHMARK_NOMINAL, C1_MODEL_1_0, arm_from_parameters, state_from_theirs,
                                            state_to_theirs)
from acrobot_mj.errors import ParameterError
from acrobot_mj.arm.model import Handles, load
from acrobot_mj.sim.runner import SimLog, simulate

DT = 0.002  # their benchmarks' step [s]


# --- their equations, ported (their coordinates and parameter names) ------------------------------------------


def their_qacc(p, x, u2):
    """qdd of M qdd + C qd = G + B u - F for their state x = (q1, q2, qd1, qd2), elbow torque u2 (B u = (0, u2))."""
    q1, q2, qd1, qd2 = x
    m1, m2, l1, r1, r2, I1, I2 = (p[k] for k in ("m1", "m2", "l1", "r1", "r2", "I1", "I2"))
    Ir, gr, g = p["Ir"], p["gr"], p["g"]
    c2, s2 = np.cos(q2), np.sin(q2)
    M = np.array([[I1 + I2 + m2 * l1 ** 2 + 2 * m2 * l1 * r2 * c2 + gr ** 2 * Ir + Ir,
                   I2 + m2 * l1 * r2 * c2 - gr * Ir],
                  [I2 + m2 * l1 * r2 * c2 - gr * Ir, I2 + gr ** 2 * Ir]])
    C = np.array([[-2 * m2 * l1 * r2 * s2 * qd2, -m2 * l1 * r2 * s2 * qd2],
                  [m2 * l1 * r2 * s2 * qd1, 0.0 * qd1]])
    G = np.array([-m1 * g * r1 * np.sin(q1) - m2 * g * (l1 * np.sin(q1) + r2 * np.sin(q1 + q2)),
                  -m2 * g * r2 * np.sin(q1 + q2)])
    F = np.array([p["b1"] * qd1 + p["cf1"] * np.arctan(100 * qd1), p["b2"] * qd2 + p["cf2"] * np.arctan(100 * qd2)])
    force = np.array([0.0 * u2, u2]) - C @ np.array([qd1, qd2]) + G - F
    return np.linalg.solve(M, force)


def their_rhs(p, x, u2):
    return np.concatenate([x[2:], their_qacc(p, x, u2)])


def their_lqr_gain(p, Q, R):
    """Their LQRController.init_: continuous LQR on the linearization at (pi, 0, 0, 0), B = [[0, 0], [0, 1]]."""
    xd, h = np.array([math.pi, 0.0, 0.0, 0.0]), 1e-30
    A = np.stack([their_rhs(p, xd + 1j * h * e, 0j).imag / h for e in np.eye(4)], axis=1)
    b2 = their_rhs(p, xd + 0j, 1j * h).imag / h
    B = np.stack([np.zeros(4), b2], axis=1)
    X = scipy.linalg.solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ X), X  # K (2, 4), S (4, 4)


def their_lqr_torque(KS, x, limit, cost_to_go_cut=1000.0, failure_value=0.0):
    """Their LQRController.get_control_output_ for the goal (pi, 0, 0, 0): the elbow torque, clipped; the
    failure value where the cost-to-go exceeds the cut (their leaderboard entries' set_parameters)."""
    K, S = KS
    y = np.array(x, dtype=float)
    y[0] = (y[0] + math.pi - math.pi) % (2 * math.pi) - (math.pi - math.pi)
    y[1] = (y[1] + math.pi) % (2 * math.pi) - math.pi
    y -= np.array([math.pi, 0.0, 0.0, 0.0])
    u = failure_value if y @ S @ y > cost_to_go_cut else -(K @ y)[1]
    return float(np.clip(u, -limit, limit))


def their_simulation(p, KS, x0, steps, limit):
    """Their Simulator.simulate with runge_kutta: torque from the state at the step start, clipped, held."""
    xs, x = [np.array(x0, dtype=float)], np.array(x0, dtype=float)
    for _ in range(steps):
        u = their_lqr_torque(KS, x, limit)  # clipped again by their Simulator.step: the same value
        k1 = their_rhs(p, x, u)
        k2 = their_rhs(p, x + 0.5 * DT * k1, u)
        k3 = their_rhs(p, x + 0.5 * DT * k2, u)
        k4 = their_rhs(p, x + DT * k3, u)
        x = x + DT * (k1 + 2.0 * (k2 + k3) + k4) / 6.0
        xs.append(x)
    return np.array(xs)


# --- fixtures ------------------------------------------------------------------------------------------------


def _random_states(rng, n):
    x = np.empty((n, 4))
    x[:, :2] = rng.uniform(-2 * math.pi, 2 * math.pi, (n, 2))
    x[:, 2:] = rng.uniform(-15.0, 15.0, (n, 2))
    return x, rng.uniform(-5.9, 5.9, n)  # inside the 6 N m ctrlrange, which MuJoCo clamps to


def _mujoco_qacc(arm, z, tau):
    model = load(arm, timestep=DT)
    data = mujoco.MjData(model)
    h = Handles.of(model, arm)
    out = np.empty_like(z[:, :2])
    for i in range(z.shape[0]):
        data.ctrl[h.actuators] = tau[i]
        h.set_state(model, data, z[i])
        out[i] = data.qacc[h.dof]
    return out


@pytest.mark.parametrize("params", [BENCHMARK_NOMINAL, {**BENCHMARK_NOMINAL, "b1": 0.001, "b2": 0.001}],
                         ids=["benchmark-nominal", "identified-damping"])
def test_accelerations_match_their_equations(params):
    arm = arm_from_parameters(params)
    x, u = _random_states(np.random.default_rng(20), 100)
    theirs = np.array([their_qacc(params, xi, ui) for xi, ui in zip(x, u)])
    z = state_from_theirs(x)
    scale = np.abs(theirs).max(axis=1, keepdims=True) + 1.0
    np.testing.assert_array_less(np.abs(_mujoco_qacc(arm, z, u) - theirs) / scale, 1e-9)
    np.testing.assert_array_less(np.abs(dynamics.qacc(arm, z, u[:, None]) - theirs) / scale, 1e-9)


def test_builtin_arm_is_their_benchmark_arm():
    arm = ARMS["double-pendulum-c1"]
    assert arm.joints == ("passive", "active")
    assert arm.links[1].torque_limit == 6.0 and arm.links[0].torque_limit is None
    assert all(link.damping == 0.0 and link.friction == 0.0 for link in arm.links)
    assert arm == arm_from_parameters(BENCHMARK_NOMINAL, name=arm.name)
    # their goal (pi, 0) is our upright, their start (0, 0) our hanging arm
    np.testing.assert_allclose(state_from_theirs([math.pi, 0.0, 0.0, 0.0]), 0.0)
    np.testing.assert_allclose(state_to_theirs(state_from_theirs([0.3, -1.0, 2.0, 3.0])), [0.3, -1.0, 2.0, 3.0])
    # the tip of both pictures is at the same height
    x = np.array([0.7, -0.4])
    theirs_y = -C1_MODEL_1_0["l1"] * np.cos(x[0]) - C1_MODEL_1_0["l2"] * np.cos(x.sum())
    ours = dynamics.joint_positions(arm, state_from_theirs([*x, 0.0, 0.0])[:2])
    assert ours[-1, 1] == pytest.approx(theirs_y, abs=1e-12)


@pytest.mark.parametrize("key, message", [("Ir", "Ir = .* is not modelled"), ("cf2", "cf2 = .* is not modelled")])
def test_unmodelled_parameters_are_refused(key, message):
    with pytest.raises(ParameterError, match=message):
        arm_from_parameters({**BENCHMARK_NOMINAL, key: C1_MODEL_1_0[key]})


def test_inertia_about_the_joint_must_exceed_m_r_squared():
    with pytest.raises(ParameterError, match="I1 = 0.01 kg m\\^2 about the joint is not more than m1 r1\\^2"):
        arm_from_parameters({**BENCHMARK_NOMINAL, "I1": 0.01})
    with pytest.raises(ParameterError, match="missing 'gr'"):
        arm_from_parameters({k: v for k, v in BENCHMARK_NOMINAL.items() if k != "gr"})


# --- their LQR in their simulator and in ours ------------------------------------------------------------------

Q_LQR = np.diag((0.97, 0.93, 0.39, 0.26))
R_LQR = np.diag((0.11, 0.11))
X0_NEAR_UPRIGHT = (math.pi - 0.1, 0.15, 0.0, 0.0)  # their coordinates
STEPS = 5000  # 10 s


@pytest.fixture(scope="module")
def lqr_runs():
    p, arm = BENCHMARK_NOMINAL, ARMS["double-pendulum-c1"]
    KS = their_lqr_gain(p, Q_LQR, R_LQR)
    theirs = their_simulation(p, KS, X0_NEAR_UPRIGHT, STEPS, 6.0)
    # MuJoCo RK4 at 2 ms with their zero-order hold: ctrl set once per step, no control callback
    model = load(arm, timestep=DT)
    data = mujoco.MjData(model)
    h = Handles.of(model, arm)
    h.set_state(model, data, state_from_theirs(X0_NEAR_UPRIGHT))
    held = [state_from_theirs(X0_NEAR_UPRIGHT)]
    for _ in range(STEPS):
        data.ctrl[h.actuators] = their_lqr_torque(KS, state_to_theirs(h.state(data)), 6.0)
        mujoco.mj_step(model, data)
        held.append(h.state(data))
    # this package's runner: the controller at every RK4 stage
    run = simulate(lambda t, z: their_lqr_torque(KS, state_to_theirs(z), 6.0), arm=arm, duration=STEPS * DT,
                       timestep=DT, initial_state=state_from_theirs(X0_NEAR_UPRIGHT))
    return KS, theirs, state_to_theirs(np.array(held)), state_to_theirs(run.log.z), run


def test_their_lqr_gain_is_single_input(lqr_runs):
    K = lqr_runs[0][0]
    assert np.all(K[0] == 0.0) and np.all(np.abs(K[1]) > 0.0)  # B's shoulder column is zero: no shoulder torque


def test_mujoco_rk4_with_their_hold_reproduces_their_simulator(lqr_runs):
    _, theirs, held, _, _ = lqr_runs
    assert np.abs(held - theirs).max() < 1e-9
    assert np.abs(theirs[-1] - [math.pi, 0.0, 0.0, 0.0]).max() < 1e-6  # it balances


def test_runner_with_control_at_every_stage_stays_close(lqr_runs):
    _, theirs, _, ours, run = lqr_runs
    assert run.summary.balanced
    # the runner calls the controller at each RK4 stage, their simulator once per step: two discretizations of
    # the same feedback, which differ most in the first 0.05 s, where the gain (|K| up to 333 N m/rad) saturates
    # the 6 N m motor; within 5 % of each coordinate's excursion, not a different physics
    excursion = np.abs(theirs - theirs[-1]).max(axis=0)
    assert np.all(np.abs(ours - theirs).max(axis=0) < 0.05 * excursion)


# --- the Acrobot's controllers on an arm with a torque limit ------------------------------------------------------


def test_energy_baseline_runs_on_the_arm_and_its_motor_saturates(tmp_path, main_cli):
    """`simulate --arm double-pendulum-c1 --controller spong[:LIMIT]` runs the arm's own MJCF, whose 6 N m
    ctrlrange saturates what the controller commands: at 20 N m and at 6 N m the applied torque and the motion
    are the same."""
    logs = {}
    for spec in ("spong", "spong:6"):
        path = tmp_path / f"{spec.replace(':', '_')}.npz"
        rc, out, err = main_cli("simulate", "--arm", "double-pendulum-c1", "--controller", spec, "--duration", "0.5",
                                "--timestep", "0.002", "--save", path, "--json")
        assert rc == 0, err
        logs[spec] = SimLog.load(path)
    assert np.abs(logs["spong"].tau_cmd).max() > 6.0 and np.abs(logs["spong:6"].tau_cmd).max() == 6.0
    np.testing.assert_array_equal(logs["spong"].tau, logs["spong:6"].tau)
    np.testing.assert_array_equal(logs["spong"].z, logs["spong:6"].z)


def test_the_runner_still_runs_two_link_arms_that_are_no_builtin_acrobot():
    """simulate() names a two-link arm after the built-in Acrobot it is; the built-in arms it cannot be (this one
    has a torque limit, which AcrobotParams has not) are skipped, not an error."""
    from acrobot_mj.arm.params import PAPER
    from acrobot_mj.controllers.paper import HybridController
    from acrobot_mj.sim.runner import simulate

    params = PAPER.replace(m2=1.1)
    r = simulate(HybridController(params=params), params, duration=0.01)
    assert r.log.t[-1] == pytest.approx(0.01)


def test_the_viewer_runs_the_energy_baseline_on_the_arm():
    from acrobot_mj.studies.spec import build
    from acrobot_mj.viz.live import LiveRun

    arm = ARMS["double-pendulum-c1"]
    run = LiveRun(build("spong:6", arm=arm), arm=arm, timestep=DT)
    try:
        run.start()
        run.advance(50)
        assert run.time == pytest.approx(50 * DT) and np.all(np.isfinite(run.state()))
    finally:
        run.close()
