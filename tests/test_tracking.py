"""TrajectoryTVLQR: time-varying LQR along a state and torque trajectory of any arm, then the LQR at the upright."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicHermiteSpline

from acrobot_mj import ParameterError
from acrobot_mj.arm import ARMS, dynamics
from acrobot_mj.controllers.planned import Plan, PlannedController, hanging_state
from acrobot_mj.controllers.tracking import TrajectoryTVLQR
from acrobot_mj.sim.runner import simulate

PLAN_26 = Plan.from_dict({"joints": [{"joint": 2, "p1": 0.5, "p2": 9.0, "p3": 5.0, "start": 0.0, "end_turns": -1}]})


def sampled_swing_up(arm, plan, every: int = 10, timestep: float = 1e-3):
    """A nominal trajectory made without a planner: the paper's method run in MuJoCo, its state and applied torque
    every ``every`` steps before the switch, and the switch (time, state, tracking torque) as the last node."""
    pc = PlannedController(arm, plan)
    log = simulate(pc, duration=10.0, timestep=timestep).log
    assert pc.switch is not None
    keep = np.flatnonzero(log.t < pc.switch.time)[::every]
    z_f = np.array(pc.switch.state)
    times = np.append(log.t[keep], pc.switch.time)
    states = np.vstack([log.z[keep], z_f])
    torques = np.vstack([log.tau[keep], pc.tracking_torque(pc.switch.time, z_f)])
    return pc, times, states, torques


def heavier(arm, link: int, factor: float):
    """``arm`` with link ``link``'s (0-based) mass times ``factor``."""
    links = list(arm.links)
    links[link] = dataclasses.replace(links[link], mass=links[link].mass * factor)
    return arm.replace(links=tuple(links))


def open_loop(tv: TrajectoryTVLQR) -> TrajectoryTVLQR:
    """The same controller with K(t) = 0: the torques replayed open loop, then the same final LQR."""
    ol = TrajectoryTVLQR(tv.arm, tv.times, tv.states, tv.torques)
    ol.gains[:] = 0.0
    return ol


@pytest.fixture(scope="module")
def paper_case():
    arm = ARMS["paper"]
    pc, times, states, torques = sampled_swing_up(arm, PLAN_26)
    return arm, pc, TrajectoryTVLQR(arm, times, states, torques)


# --- the Riccati solution ---------------------------------------------------------------------------------------


def test_riccati_solution_matches_a_tight_solve_ivp_and_the_gain_is_r_inv_b_s(paper_case):
    """S(t) of the fixed-step RK4 grid against DOP853 at 1e-11 on the vectorised S ODE, node interval by node
    interval (A, B linear in t on each, from dynamics.linearize at the nodes); K = R^-1 B' S on the grid."""
    arm, _, tv = paper_case
    lin = [dynamics.linearize(arm, z, u) for z, u in zip(tv.states, tv.torques)]
    Q, R_inv = tv.Q, np.linalg.inv(tv.R)
    m = Q.shape[0]
    S = tv.S_final.ravel()
    checked = 0
    worst = 0.0
    for i in range(len(tv.times) - 2, -1, -1):
        ta, tb = tv.times[i], tv.times[i + 1]
        (A0, B0), (A1, B1) = lin[i], lin[i + 1]

        def rate(t, s):
            w = (t - ta) / (tb - ta)
            A, B = A0 + w * (A1 - A0), B0 + w * (B1 - B0)
            Sm = s.reshape(m, m)
            return -(A.T @ Sm + Sm @ A - Sm @ B @ R_inv @ B.T @ Sm + Q).ravel()

        on = (tv.grid_t >= ta) & (tv.grid_t <= tb)
        sol = solve_ivp(rate, (tb, ta), S, method="DOP853", rtol=1e-11, atol=1e-11, dense_output=True)
        for k in np.flatnonzero(on):
            ref = sol.sol(tv.grid_t[k]).reshape(m, m)
            worst = max(worst, np.max(np.abs(tv.grid_S[k] - ref)) / np.max(np.abs(ref)))
            B = lin[i][1] + (tv.grid_t[k] - ta) / (tb - ta) * (lin[i + 1][1] - lin[i][1])
            np.testing.assert_allclose(tv.gains[k], R_inv @ B.T @ tv.grid_S[k], rtol=1e-12, atol=1e-9)
            checked += 1
        S = sol.y[:, -1]
    assert checked >= len(tv.grid_t)  # every grid point
    assert worst < 1e-6


@pytest.mark.parametrize("name", sorted(set(ARMS) - {"paper-printed"}))
def test_holding_the_upright_keeps_the_lqr_cost_to_go(name):
    """Along a constant trajectory at an upright equilibrium (a whole turn on the last joint), S(t) stays the
    steady-state LQR solution, K(t) the LQR gain, and the tracking law is the LQR law (with Q_final = Q)."""
    import control

    arm = ARMS[name]
    n = arm.n
    z = np.zeros(2 * n)
    z[n - 1] = -2 * math.pi
    nu = len(arm.active)
    tv = TrajectoryTVLQR(arm, np.linspace(0.0, 2.0, 11), np.tile(z, (11, 1)), np.zeros((11, nu)), grid_step=5e-3)
    K, S, _ = control.lqr(*dynamics.linearize(arm), tv.Q, tv.R)
    np.testing.assert_allclose(tv.grid_S, np.broadcast_to(S, tv.grid_S.shape), rtol=1e-7, atol=1e-7 * np.abs(S).max())
    np.testing.assert_allclose(tv.gains, np.broadcast_to(K, tv.gains.shape), rtol=1e-7, atol=1e-7 * np.abs(K).max())
    dz = np.random.default_rng(3).normal(0, 0.05, 2 * n)
    tau, phase = tv(1.0, z + dz)
    assert phase == 0
    np.testing.assert_allclose(tau, -K @ dz, rtol=1e-7, atol=1e-9)


# --- the law ----------------------------------------------------------------------------------------------------


def test_call_is_the_law_on_the_hermite_interpolant(paper_case, rng):
    """tau = u*(t) - K(t) (z - z*(t)), angle errors not wrapped, against scipy's CubicHermiteSpline with the
    model's derivatives and numpy's interpolation of the gain grid; then the latched balancing LQR."""
    arm, _, tv = paper_case
    spline = CubicHermiteSpline(tv.times, tv.states, dynamics.state_derivative(arm, tv.states, tv.torques))
    tv.reset()
    for t in rng.uniform(tv.times[0], tv.t_f, 200):
        z = spline(t) + rng.normal(0, 1.0, 4) + [0.0, 2 * math.pi * rng.integers(-1, 2), 0.0, 0.0]
        u = np.interp(t, tv.times, tv.torques[:, 0])
        K = np.array([np.interp(t, tv.grid_t, tv.gains[:, 0, k]) for k in range(4)])
        tau, phase = tv(t, z)
        assert phase == 0
        assert tau[0] == pytest.approx(u - K @ (z - spline(t)), rel=1e-9, abs=1e-7)
    z = np.array([0.01, -2 * math.pi + 0.02, 0.1, -0.1])
    tau, phase = tv(tv.t_f, z)
    assert phase == 1 and tv.switch.time == tv.t_f
    np.testing.assert_allclose(tau, -tv.K_final @ np.array([0.01, 0.02, 0.1, -0.1]), rtol=1e-9)
    assert tv(0.0, z)[1] == 1  # latched
    tv.reset()
    assert tv(0.0, z)[1] == 0 and tv.switch is None


def test_nominal_interpolates_the_sampled_run(paper_case):
    """Between 10 ms nodes z*(t) reproduces the 1 ms MuJoCo log of the same run, far better than linear
    interpolation of the states would; at the nodes it is the node."""
    arm, pc, tv = paper_case
    log = simulate(pc, duration=4.0).log
    inside = log.t < tv.times[-2]
    hermite = np.array([tv.nominal(t)[0] for t in log.t[inside]])
    linear = np.column_stack([np.interp(log.t[inside], tv.times, tv.states[:, k]) for k in range(4)])
    e_h, e_l = np.abs(hermite - log.z[inside]).max(), np.abs(linear - log.z[inside]).max()
    assert e_h < 1e-3 and e_h < e_l / 30
    for k in (0, 7, len(tv.times) - 1):
        np.testing.assert_array_equal(tv.nominal(tv.times[k])[0], tv.states[k])


def test_torque_limit_saturates_both_phases():
    arm = ARMS["paper"]
    z = np.zeros(4)
    tv = TrajectoryTVLQR(arm, [0.0, 1.0], [z, z], [0.0, 0.0], torque_limit=2.0)
    big = np.array([0.5, 0.5, 0.0, 0.0])
    assert tv(0.5, big)[0][0] == pytest.approx(-2.0 * np.sign(tv.gain(0.5) @ big)[0])
    assert np.abs(tv(1.5, -big)[0][0]) == pytest.approx(2.0)


# --- in MuJoCo --------------------------------------------------------------------------------------------------


@pytest.mark.xdist_group("tracking-paper-runs")  # shares the module fixture: one worker
def test_it_swings_up_and_balances_where_open_loop_replay_and_the_paper_fail(paper_case):
    """The paper's arm, (26) sampled every 10 ms: from the same start TVLQR arrives at the plan's end (every entry
    within 0.05 at t_f) and balances, the open-loop replay of the same torques misses it by more than 1 (rad or
    rad/s) even there; from a start 0.02 rad off, on an arm whose link 1 is 2 % heavier and with the torque held
    over 2 ms (a 500 Hz controller) TVLQR still does, the replay misses, and the paper's method does not balance
    (its box (13) is not reached within 8 s)."""
    arm, pc, tv = paper_case
    start = hanging_state(arm) + [0.02, 0.0, 0.0, 0.0]
    runs = {"same start": {}, "start 0.02 rad off": {"initial_state": start},
            "link 1 2 % heavier": {"simulated_arm": heavier(arm, 0, 1.02)},
            "torque held 2 ms": {"control_period": 2e-3}}

    def miss(result):
        return np.max(np.abs(result.log.z[np.searchsorted(result.log.t, tv.t_f)] - tv.states[-1]))

    for what, kw in runs.items():
        r = simulate(tv, duration=8.0, **kw)
        assert r.summary.balanced and r.summary.switch_time == pytest.approx(tv.t_f, abs=1e-3), what
        assert miss(r) < 0.05, what
        assert miss(simulate(open_loop(tv), duration=4.2, **kw)) > 1.0, what
        if kw:
            assert not simulate(pc, duration=8.0, **kw).summary.balanced, what


@pytest.mark.xdist_group("tracking-three-link-run")
def test_three_link_arm_balances_with_a_heavier_link_where_the_paper_diverges():
    """The three-link arm with a passive first joint (its fastest plan of docs/claim3, sampled every 10 ms, two
    motors): TVLQR balances from the same start, 0.02 rad off and with link 1 2 % heavier; the replay
    and the paper's method fail both perturbed runs."""
    from acrobot_mj.errors import DivergenceError

    arm = ARMS["three-link-passive-first"]
    plan = Plan.load("docs/claim3/plans/three-link-passive-first.json")
    pc, times, states, torques = sampled_swing_up(arm, plan)
    tv = TrajectoryTVLQR(arm, times, states, torques)
    start = hanging_state(arm) + np.r_[0.02, np.zeros(5)]
    for what, kw in {"same start": {}, "start": {"initial_state": start},
                     "mass": {"simulated_arm": heavier(arm, 0, 1.02)}}.items():
        assert simulate(tv, duration=6.0, **kw).summary.balanced, what
        if kw:
            for other in (open_loop(tv), pc):
                try:
                    assert not simulate(other, duration=6.0, **kw).summary.balanced, what
                except DivergenceError:
                    pass


@pytest.mark.parametrize("name, offset, kw", [
    ("four-link-mixed", 0.01, {}),  # 0.03 rad is outside its LQR's region of attraction
    ("double-pendulum-c1", 0.03, {"timestep": 5e-4, "control_period": 2e-3}),  # its benchmark's 500 Hz
])
def test_held_upright_in_mujoco(name, offset, kw):
    """Along a trajectory that holds the upright, from a start ``offset`` rad off on every passive joint: tracking
    (here the LQR law, with Q_final = Q) then balancing; on the four-link arm (two passive joints) and, with the
    torque held over 2 ms, on the double_pendulum arm (whose motor is 15 times lighter than the paper's elbow)."""
    arm = ARMS[name]
    tv = TrajectoryTVLQR(arm, [0.0, 1.0, 2.0], np.zeros((3, 2 * arm.n)), np.zeros((3, len(arm.active))))
    z0 = np.zeros(2 * arm.n)
    z0[list(arm.passive)] = offset
    r = simulate(tv, duration=5.0, initial_state=z0, **kw)
    assert r.summary.balanced and r.summary.switch_time == pytest.approx(2.0, abs=2.5e-3)  # one control period


# --- bad input ----------------------------------------------------------------------------------------------------


def _good():
    z = np.zeros((3, 4))
    z[0, 0] = math.pi
    return dict(arm=ARMS["paper"], times=[0.0, 1.0, 2.0], states=z, torques=np.zeros((3, 1)))


@pytest.mark.parametrize("change, message", [
    ({"arm": "paper"}, "arm must be an Arm"),
    ({"times": [0.0, 1.0]}, r"states must have shape \(2, 4\)"),
    ({"times": [[0.0, 1.0, 2.0]]}, "times must be a 1-D array"),
    ({"times": [0.0]}, "at least 2 node times"),
    ({"times": [0.0, 1.0, 1.0]}, r"strictly increasing: times\[2\] = 1.0 s follows times\[1\] = 1.0 s"),
    ({"times": [0.0, float("nan"), 2.0]}, "times must be finite"),
    ({"states": np.zeros((3, 6))}, r"states must have shape \(3, 4\)"),
    ({"states": np.full((3, 4), np.nan)}, "states must be finite"),
    ({"torques": np.zeros((3, 2))}, r"torques must have shape \(3, 1\) \(one torque per active joint \[2\]"),
    ({"torques": [0.0, None, 0.0]}, "torques must be finite"),
    ({"states": np.array([[0, 0, 0, 0], [1, 0, 0, 0], [0.2, 0, 0, 0]])}, "its last state has q1 \\+0.2 rad"),
    ({"states": np.array([[0, 0, 0, 0], [1, 0, 0, 0], [0, 2 * math.pi, 0, 0.5]])}, "q2dot \\+0.5 rad/s"),
    ({"Q": np.ones((3, 3))}, "Q must be a finite 4 x 4 matrix"),
    ({"Q": [[1, 2, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}, "Q must be symmetric"),
    ({"Q": [1, -1, 1, 1]}, "Q must be positive semidefinite"),
    ({"R": 0.0}, "R must be positive definite"),
    ({"R": "big"}, "R must be a matrix of numbers"),
    ({"Q_final": -np.eye(4)}, "Q_final must be positive semidefinite"),
    ({"torque_limit": -1.0}, "torque_limit must be a number > 0"),
    ({"torque_limit": (1.0, 2.0)}, "torque_limit must be a number > 0 or 1 of them"),
    ({"end_tol": (0.1,)}, "end_tol must be 2n = 4 numbers"),
    ({"grid_step": 0.0}, "grid_step must be a finite number > 0"),
])
def test_bad_input_is_one_line_naming_the_problem(change, message):
    with pytest.raises(ParameterError, match=message) as err:
        TrajectoryTVLQR(**{**_good(), **change})
    assert "\n" not in str(err.value)
