"""robust2: the TVLQR swing-up fed by a state estimator, with a recovery swing-up (acrobot_mj.controllers.adaptive,
acrobot_mj.controllers.estimator, acrobot_mj.controllers.identifier)."""

import numpy as np
import pytest

from acrobot_mj import ParameterError
from acrobot_mj.errors import DivergenceError
from acrobot_mj.arm.params import PAPER
from acrobot_mj.controllers.paper import PAPER_ALPHA
from acrobot_mj.studies.robustness.cases import Case, model_variation
from acrobot_mj.studies.robustness.runs import build_controller, disturbed_run, run_case
from acrobot_mj.studies.robustness.scores import DP_EPS, final_within
from acrobot_mj.sim.disturb import Disturbed, GaussPulses
from acrobot_mj.studies.metrics import time_to_box
from acrobot_mj.controllers.adaptive import RobustController
from acrobot_mj.controllers.estimator import StateEstimator
from acrobot_mj.controllers.tvlqr import TVLQRController
from acrobot_mj.sim.runner import simulate

DT = 2e-3

#: each TVLQR plan designed once for the module (conftest.py): the controllers here differ in their other parts
pytestmark = pytest.mark.usefixtures("shared_tvlqr_designs")


@pytest.fixture(scope="module")
def nominal(shared_tvlqr_designs):
    """A plain nominal run (true states at each step start, first-stage torques)."""
    return simulate(TVLQRController(), duration=6.0, timestep=DT)


def test_nominal_run_is_the_papers_swing_up():
    c = RobustController()
    r = simulate(c, duration=10.0, timestep=DT)
    s = r.summary
    assert s.switch_time == pytest.approx(4.108, abs=2e-3)
    assert time_to_box(r.log) < 6.0
    assert max(s.peak_torque) <= 283.0
    assert c.recoveries == 0 and c.mode == 1
    assert np.max(np.abs(s.final_error)) < 1e-4
    assert c.identification is None  # the fit is no better than the nominal model: the nominal balancer stays


def _feed(est, z, tau, delay=0, noise=0.0, rng=None):
    """Feed the true step-start states z (with delay [steps] and velocity noise [rad/s]) and torques to est."""
    out = []
    for k in range(len(z)):
        m = np.array(z[max(k - delay, 0)], dtype=float)
        if noise:
            m[2:] += rng.normal(0.0, noise, 2)
        out.append(est.update(m, DT))
        est.record_torque(tau[k])
    return np.array(out)


def test_estimator_removes_velocity_noise(nominal, rng):
    """0.5 rad/s of velocity noise: the estimated velocities stay within 1 % of that spread of the true ones."""
    z, tau = nominal.log.z[:-1], nominal.log.tau[:-1, 0]
    zh = _feed(StateEstimator(), z, tau, noise=0.5, rng=rng)
    err = zh[5:, 2:] - z[5:, 2:]
    assert np.std(err) < 5e-3
    assert np.max(np.abs(zh[5:, :2] - z[5:, :2])) < 1e-9  # the angles pass through


def test_estimator_detects_and_compensates_a_delay(nominal):
    """A 20-step (40 ms) delay is detected exactly; the prediction is over 10x closer (RMS, each component) to the
    current state than the delayed measurement is."""
    z, tau = nominal.log.z[:-1], nominal.log.tau[:-1, 0]
    est = StateEstimator()
    zh = _feed(est, z, tau, delay=20)
    assert est.delay_steps == 20
    late = slice(100, None)
    delayed = np.vstack([np.repeat(z[:1], 20, axis=0), z[:-20]])
    rms = lambda e: np.sqrt(np.mean(e ** 2, axis=0))  # noqa: E731
    assert np.all(rms(zh[late] - z[late]) < 0.1 * rms(delayed[late] - z[late]))


@pytest.mark.slow
def test_delay_and_noise_runs_succeed_where_the_tvlqr_fails():
    """In MuJoCo through the benchmark's wrapper: 40 ms delay, and 0.5 rad/s velocity noise."""
    for kw in ({"delay_steps": 20}, {"velocity_noise": 0.5, "seed": 1}):
        r = simulate(Disturbed(RobustController(), **kw), duration=10.0, timestep=DT)
        assert final_within(r.log.z[-1], PAPER_ALPHA), kw
        try:
            old = simulate(Disturbed(TVLQRController(), **kw), duration=10.0, timestep=DT)
            assert not final_within(old.log.z[-1], DP_EPS), kw
        except DivergenceError:
            pass


def test_recovery_reenters_balancing_after_a_push():
    """A 30 N m shoulder pulse at 5 s throws the balancing arm out of the LQR region: with leave = 3e4 the
    recovery swings it up and balancing takes over again; with the default (1e6) the
    balancer absorbs the same push without a hand-over, its cost-to-go peaking between the two thresholds. The
    plain TVLQR variant falls."""
    push = GaussPulses((5.0,), (0.1,), (30.0,), (0,))
    c = RobustController(leave=3e4)
    r = simulate(c, duration=10.0, timestep=DT, perturbation=push)
    phase = np.asarray(r.log.phase)
    after = r.log.t > 5.0
    assert c.recoveries >= 1 and np.any(phase[after] == 2)
    assert phase[-1] == 1 and final_within(r.log.z[-1], DP_EPS)
    assert max(c.cost_to_go(z) for z in r.log.z[after]) > c.leave
    d = RobustController()
    assert d.leave == 1e6
    r = simulate(d, duration=10.0, timestep=DT, perturbation=push)
    assert d.recoveries == 0 and np.all(np.asarray(r.log.phase)[after] == 1)
    assert 3e4 < max(d.cost_to_go(z) for z in r.log.z[after]) < d.leave
    assert final_within(r.log.z[-1], DP_EPS)
    old = simulate(TVLQRController(), duration=10.0, timestep=DT, perturbation=push)
    assert not final_within(old.log.z[-1], DP_EPS)


def test_abort_hands_a_runaway_swing_up_to_the_recovery():
    """A very slow motor (k = 0.1): the planned swing-up is abandoned once it asks for more than 500 N m, and with
    leave = 3e4 the recovery brings the arm up. With the default leave (1e6) the balancer that catches it is not
    handed back to the recovery while the slow motor makes it run away (the cost-to-go's cheap directions hold
    speeds of hundreds of rad/s below 1e6): the run fails -- robust2's one torque-response failure in the
    benchmark (README). How it fails depends on round-off (the runaway is chaotic): it ends far from the upright
    at tens of rad/s, or overflows first."""
    c = RobustController(leave=3e4)
    r = simulate(Disturbed(c, responsiveness=0.1), duration=10.0, timestep=DT)
    phase = np.asarray(r.log.phase)
    first = int(np.argmax(phase == 2))
    assert phase[first] == 2 and r.log.t[first] < c.t_f
    assert np.max(np.abs(r.log.tau[:first])) <= 500.0 + 1e-9
    assert final_within(r.log.z[-1], DP_EPS)
    with np.errstate(over="ignore", invalid="ignore"):
        try:
            runaway = simulate(Disturbed(RobustController(), responsiveness=0.1), duration=10.0, timestep=DT)
        except DivergenceError:
            pass
        else:
            assert not final_within(runaway.log.z[-1], DP_EPS)
            assert np.max(np.abs(runaway.log.z[-1, 2:])) > 10.0  # still running away at the end


def test_reset_and_options():
    c = RobustController()
    simulate(c, duration=5.0, timestep=DT)
    c.reset()
    assert c.mode == 0 and c.recoveries == 0 and c.estimator.delay_steps is None and c.switch is None
    assert isinstance(build_controller("robust2"), RobustController)
    with pytest.raises(ParameterError, match="enter must be a finite number > 0"):
        RobustController(enter=0.0)
    with pytest.raises(ParameterError, match="velocity_weight"):
        RobustController(velocity_weight=2.0)


def test_pfl_balancer_places_the_papers_poles_on_the_feedback_linearized_arm(rng):
    """The default balancer: v = q2ddot = -K (z - z*) made exact by tau = (v - g2) / h2 on the nominal model.

    Independent checks: (a) the MuJoCo-free closed loop zdot = f(z, tau(z)) linearized at the upright by central
    differences has eig = the paper's poles (-3, -4, -5, -6); (b) at random states far from the upright the
    model's elbow acceleration under that torque equals -K (z - z*) to rounding (the cancellation is exact)."""
    from acrobot_mj.arm import paper_model as dynamics
    from acrobot_mj.controllers.paper import PAPER_POLES, wrap_angle

    c = RobustController()
    assert c.balancer == "pfl"

    def f(z):
        return dynamics.state_derivative(np.asarray(z), c.balancing_torque(z), c.params)

    h = 1e-6
    J = np.column_stack([(f(h * e) - f(-h * e)) / (2 * h) for e in np.eye(4)])
    assert np.allclose(np.sort(np.linalg.eigvals(J).real), np.sort(PAPER_POLES), atol=1e-5)
    assert np.max(np.abs(np.linalg.eigvals(J).imag)) < 1e-5
    K = c.K_balance
    for z in rng.uniform([-1.5, -2.5, -5, -10], [1.5, 2.5, 5, 10], (200, 4)):
        x = np.array([wrap_angle(z[0]), wrap_angle(z[1]), z[2], z[3]])
        q2dd = dynamics.qacc(z, c.balancing_torque(z), c.params)[1]
        assert q2dd == pytest.approx(-K @ x, rel=1e-9, abs=1e-9)
    # the torque-LQR balancer is still there
    old = RobustController(balancer="lqr")
    assert np.allclose(old.K_balance, old.recovery.K)
    x = np.array([0.1, -0.2, 0.3, -0.4])
    assert old.balancing_torque(x) == pytest.approx(-old.recovery.K @ x, rel=1e-12)
    with pytest.raises(ParameterError, match="balancer must be one of"):
        RobustController(balancer="mpc")
    with pytest.raises(ParameterError, match="identify must be True or False"):
        RobustController(identify="no")
    with pytest.raises(ParameterError, match="poles"):
        RobustController(balance_poles=(-3.0, -4.0, 5.0, -6.0))


def test_regressor_is_the_equations_of_motion(rng):
    """Y x = (0, tau) for the true unknowns x at random states and torques, with qddot from dynamics.qacc, and the
    damping / friction columns add b qdot + c sign(qdot) (independent of how Y is built)."""
    from acrobot_mj.arm import paper_model as dynamics
    from acrobot_mj.arm.params import PAPER
    from acrobot_mj.controllers.identifier import regressor

    p = PAPER.replace(m2=1.3, l2=0.8, J1=0.1)
    z = rng.uniform([-4, -4, -8, -8], [4, 4, 8, 8], (500, 4))
    tau = rng.uniform(-300, 300, 500)
    qdd = dynamics.qacc(z, tau, p)
    Y1, Y2 = regressor(z[:, 0], z[:, 1], z[:, 2], z[:, 3], qdd[:, 0], qdd[:, 1])
    x = np.array(list(dynamics.coefficients(p)) + [0.0] * 4)
    assert np.max(np.abs(Y1 @ x)) < 1e-10 and np.max(np.abs(Y2 @ x - tau)) < 1e-10
    b1, c1, b2, c2 = 0.3, 0.2, 0.4, 0.1
    xd = x + np.array([0, 0, 0, 0, 0, b1, c1, b2, c2])
    assert np.allclose(Y1 @ xd, b1 * z[:, 2] + c1 * np.sign(z[:, 2]), atol=1e-10)
    assert np.allclose(Y2 @ xd - tau, b2 * z[:, 3] + c2 * np.sign(z[:, 3]), atol=1e-10)


def test_identifier_recovers_the_simulated_arm():
    """From a MuJoCo swing-up (the first 4 s, the logged first-stage torques) of an arm with m2 l2 x 1.2 and
    0.5 N m of shoulder friction, the fit recovers (a, b, c, d1, d2) to 1 % and the friction to 5 %; it is accepted
    (far better than the nominal model). On the nominal arm it is not (no better than the nominal model)."""
    from acrobot_mj.arm import paper_model as dynamics
    from acrobot_mj.controllers.identifier import ModelIdentifier

    p, _, _ = model_variation("m2l2", 1.2)
    for params, friction, accept in ((p, (0.5, 0.0), True), (PAPER, (0.0, 0.0), False)):
        r = simulate(RobustController(identify=False), model_error=params, frictionloss=friction, duration=4.0,
                     timestep=DT, compiled=False)
        ident = ModelIdentifier()
        for q, tau in zip(r.log.z[:, :2], r.log.tau[:, 0]):
            ident.add(q, DT, tau)
        fit = ident.solve()
        assert fit.accepted is accept and fit.samples > 1800
        assert np.allclose(fit.coefficients, dynamics.coefficients(params), rtol=1e-2)
        assert fit.friction[0] == pytest.approx(friction[0], abs=0.025)
    # a fit that is not a physical arm is refused: the same motion with the torque's sign flipped
    flipped = ModelIdentifier()
    for q, tau in zip(r.log.z[:, :2], r.log.tau[:, 0]):
        flipped.add(q, DT, -tau)
    bad = flipped.solve()
    assert bad.coefficients.d1 < 0 and not bad.accepted
    for kw, msg in (({"improvement": 1.0}, "improvement must be"), ({"improvement": "x"}, "improvement must be"),
                    ({"min_samples": 0}, "min_samples must be an integer >= 9"),
                    ({"max_samples": 100}, "max_samples must be an integer >= 200"),
                    ({"params": "arm"}, "params must be an AcrobotParams")):
        with pytest.raises(ParameterError, match=msg):
            ModelIdentifier(**kw)
    assert ModelIdentifier().solve() is None  # too few samples


def test_compiled_kernels_are_the_python_formulas(rng):
    """The numba kernels of the estimator and the balancer give, to the last bit, what the jitable formulas give
    run as Python: d RK4 steps of the nominal model, its rate, and the damped PFL balancer; and one RK4 step
    agrees with scipy's tight ODE solve of paper_model.state_derivative to 1e-9."""
    from scipy.integrate import solve_ivp

    from acrobot_mj.arm import paper_model as dynamics
    from acrobot_mj.controllers import adaptive, estimator
    from acrobot_mj.controllers.paper import damped_pfl_torque, pole_placement_torque

    k = dynamics.coefficients(PAPER)
    for _ in range(50):
        z = tuple(float(x) for x in rng.normal(0.0, 2.0, 4))
        taus = rng.normal(0.0, 50.0, int(rng.integers(1, 21)))
        py = z
        for tau in taus:
            py = estimator._rk4_step(py, float(tau), DT, k)
        assert estimator._predict(*z, taus, DT, k) == py
        assert estimator.nominal_rate(*z, float(taus[0]), k) == (z[2], z[3], *estimator._accel(z, float(taus[0]), k))
        K, (b1, b2) = tuple(rng.normal(0.0, 100.0, 4)), rng.uniform(0.0, 2.0, 2)
        u = pole_placement_torque(*z, *K)
        assert adaptive.robust_balancing_kernel(*z, *K, True, k, b1, b2) == damped_pfl_torque(*z, u, k, b1, b2)
        assert adaptive.robust_balancing_kernel(*z, *K, False, k, b1, b2) == u
    ode = solve_ivp(lambda t, x: dynamics.state_derivative(x, float(taus[-1]), PAPER), (0.0, DT), z, rtol=1e-12,
                    atol=1e-13)
    np.testing.assert_allclose(estimator._predict(*z, taus[-1:], DT, k), ode.y[:, -1], rtol=0, atol=1e-9)


def test_incremental_identifier_equals_the_batch_least_squares():
    """solve() from the accumulated normal equations (each sample's rows computed once) against the orthogonal
    least-squares solve of every sample afresh (solve(batch=True)), at fits along a swing-up of m2 l2 x 1.2 with
    shoulder friction and three spikes in the angles (their samples trimmed), across a gap in the samples: the same samples kept and the same decision,
    every estimate equal to 1e-10 (relative for the coefficients and residuals, in N m s/rad and N m for the
    damping and the friction, which are near 0)."""
    from acrobot_mj.controllers.identifier import ModelIdentifier

    p, _, _ = model_variation("m2l2", 1.2)
    r = simulate(RobustController(identify=False), model_error=p, frictionloss=(0.5, 0.0), duration=2.0,
                 timestep=DT, compiled=False)
    q = r.log.z[:, :2].copy()
    q[[220, 500, 800], 0] += 1e-3
    ident = ModelIdentifier()
    fits = 0
    for i, (qi, tau) in enumerate(zip(q, r.log.tau[:, 0])):
        if i == 300:
            ident.gap()
        ident.add(qi, DT, tau)
        if i % 150 == 149 and ident.samples >= ident.min_samples:
            a, b = ident.solve(), ident.solve(batch=True)
            assert (a.samples, a.accepted) == (b.samples, b.accepted) and a.samples <= ident.samples - 3
            np.testing.assert_allclose([*a.coefficients, a.residual, a.nominal_residual],
                                       [*b.coefficients, b.residual, b.nominal_residual], rtol=1e-10, atol=0)
            np.testing.assert_allclose([*a.damping, *a.friction], [*b.damping, *b.friction], rtol=0, atol=1e-10)
            fits += 1
    assert fits >= 5 and ident.samples == len(q) - 4  # two samples at each end of the two segments
    window = ModelIdentifier(max_samples=300)  # samples leave the window: solved afresh, the batch solve
    for qi, tau in zip(q, r.log.tau[:, 0]):
        window.add(qi, DT, tau)
    assert window.samples == 300 and window.solve() == window.solve(batch=True)


def test_closed_loop_with_the_incremental_identifier_is_the_batch_one(monkeypatch):
    """A disturbed run (m2 l2 x 1.2, velocity noise) balanced on an identified model: with the incremental solve
    the log is the log with the batch least squares at every fit, to rounding as the loop carries it (1e-8 rad,
    rad/s), with the same fits accepted and the same phases. (With a measurement delay the balanced loop
    amplifies a 1e-12 difference in the fit e-fold every 0.05 s: no tolerance tells rounding from an error.)"""
    from acrobot_mj.controllers.identifier import ModelIdentifier

    p, _, _ = model_variation("m2l2", 1.2)

    def run():
        c = RobustController()
        r = simulate(Disturbed(c, velocity_noise=0.05, seed=7), model_error=p, duration=5.0, timestep=DT,
                     compiled=False)
        return r.log, c.identification

    (log, fit), solve = run(), ModelIdentifier.solve
    monkeypatch.setattr(ModelIdentifier, "solve", lambda self: solve(self, batch=True))
    ref, ref_fit = run()
    assert fit is not None and fit.accepted and ref_fit.samples == fit.samples
    np.testing.assert_array_equal(log.phase, ref.phase)
    assert np.max(np.abs(log.z - ref.z)) > 0.0  # the fits differ in rounding
    np.testing.assert_allclose(log.z, ref.z, rtol=0, atol=1e-8)
    np.testing.assert_allclose(log.tau, ref.tau, rtol=0, atol=1e-5)


def test_identification_in_the_controller_pairs_delayed_measurements_with_their_torques():
    """Through RobustController with a 10-step measurement delay (the benchmark's wrapper), on m2 l2 x 1.2: the
    delay is detected and the fit used by the balancer is accepted, its d2 within 1 % and its RMS error below
    0.2 N m (pairing each delayed measurement with the torque of one step earlier or later gives several times
    more)."""
    from acrobot_mj.arm import paper_model as dynamics

    p, _, _ = model_variation("m2l2", 1.2)
    c = RobustController()
    simulate(Disturbed(c, delay_steps=10), model_error=p, duration=5.0, timestep=DT, compiled=False)
    fit = c.identification
    assert c.estimator.delay_steps == 10 and fit is not None and fit.accepted
    assert fit.coefficients.d2 == pytest.approx(dynamics.coefficients(p).d2, rel=0.01)
    assert fit.residual < 0.2 < fit.nominal_residual


def test_identified_balancer_holds_an_arm_the_nominal_one_cannot():
    """m2 l2 x 1.2: the nominal balancing gain leaves the upright unstable (linearization); the balancer redesigned
    on the model identified during the run balances. Without identification the same run fails."""
    from acrobot_mj.arm import paper_model as dynamics

    case = Case("model", "m2l2", 18, 1.2, 0, ())
    p, _, _ = model_variation("m2l2", 1.2)
    c = RobustController()
    ok, _, err, _ = run_case(c, case)
    assert ok and c.identification is not None and c.identification.accepted
    assert c.identification.coefficients.d2 == pytest.approx(dynamics.coefficients(p).d2, rel=0.02)
    plain = RobustController(identify=False)
    assert not run_case(plain, case)[0]
    # the reason: the nominal balancer on the true arm is unstable at the upright

    def closed(z):
        return dynamics.state_derivative(z, plain.balancing_torque(z), p)
    h = 1e-6
    J = np.column_stack([(closed(h * e) - closed(-h * e)) / (2 * h) for e in np.eye(4)])
    assert np.max(np.linalg.eigvals(J).real) > 0


def test_robust2_options_by_name():
    """"robust2:KEY=VALUE,..." builds the variants the README compares; bad options are one clear error each."""
    old = build_controller("robust2:balancer=lqr,identify=false")
    assert old.balancer == "lqr" and old.identify is False
    c = build_controller("robust2:torque_limit=1000, leave=none, enter=2e3")
    assert c.torque_limit == 1000.0 and c.leave is None and c.enter == 2000.0 and c.balancer == "pfl"
    for spec, msg in (("robust2:identify=maybe", "must be true or false"), ("robust2:colour=red", "KEY one of"),
                      ("robust2:enter=lots", "must be a number"), ("robust2:enter", "KEY=VALUE"),
                      ("robust2:enter=none", "must be a number")):
        with pytest.raises(ParameterError, match=msg):
            build_controller(spec)


def test_damped_pfl_torque_makes_the_elbow_acceleration_exact_in_mujoco(rng):
    """On a MuJoCo arm with joint damping b1, b2 (dof_damping), damped_pfl_torque gives qacc[1] = v to rounding at
    random states; the undamped pfl_torque does not (independent reference: MuJoCo's forward dynamics)."""
    import mujoco

    from acrobot_mj.arm import paper_model as dynamics, model
    from acrobot_mj.controllers.paper import damped_pfl_torque, pfl_torque

    b = (0.9, 0.4)
    m = model.load()
    m.dof_damping[:] = b
    d = mujoco.MjData(m)
    k = dynamics.coefficients()
    worst_undamped = 0.0
    for z in rng.uniform([-3, -3, -6, -6], [3, 3, 6, 6], (200, 4)):
        v = rng.uniform(-50, 50)
        d.qpos[:], d.qvel[:] = z[:2], z[2:]
        d.ctrl[0] = damped_pfl_torque(*z, v, k, *b)
        mujoco.mj_forward(m, d)
        assert d.qacc[1] == pytest.approx(v, rel=1e-10, abs=1e-9)
        d.ctrl[0] = pfl_torque(*z, v, k)
        mujoco.mj_forward(m, d)
        worst_undamped = max(worst_undamped, abs(d.qacc[1] - v))
    assert worst_undamped > 0.1
    # zero damping is the undamped torque bit for bit
    z = rng.uniform(-2, 2, 4)
    assert damped_pfl_torque(*z, 3.0, k, 0.0, 0.0) == pfl_torque(*z, 3.0, k)


def test_pfl_linearize_with_shoulder_damping_matches_mujoco_finite_differences(rng):
    """(A, B) of the feedback-linearized arm with a damped shoulder against central differences of MuJoCo's
    accelerations under damped_pfl_torque, at the upright and at random states."""
    import mujoco

    from acrobot_mj.arm import paper_model as dynamics, model
    from acrobot_mj.controllers.paper import damped_pfl_torque
    from acrobot_mj.controllers.tvlqr import pfl_linearize

    b1 = 1.3
    m = model.load()
    m.dof_damping[:] = (b1, 0.0)
    d = mujoco.MjData(m)
    k = dynamics.coefficients()

    def f(z, v):
        d.qpos[:], d.qvel[:] = z[:2], z[2:]
        d.ctrl[0] = damped_pfl_torque(*z, v, k, b1, 0.0)
        mujoco.mj_forward(m, d)
        return np.concatenate([z[2:], d.qacc])

    h, params = 1e-6, RobustController().params
    for z0, v0 in [(np.zeros(4), 0.0)] + [(z, rng.uniform(-5, 5)) for z in rng.uniform(-2, 2, (5, 4))]:
        A, B = pfl_linearize(params, z0, v0, b1)
        Afd = np.column_stack([(f(z0 + h * e, v0) - f(z0 - h * e, v0)) / (2 * h) for e in np.eye(4)])
        Bfd = (f(z0, v0 + h) - f(z0, v0 - h)) / (2 * h)
        assert np.allclose(A, Afd, rtol=1e-6, atol=1e-6)
        assert np.allclose(B.ravel(), Bfd, rtol=1e-6, atol=1e-6)
    A0, _ = pfl_linearize(params, np.zeros(4), 0.0)
    assert not np.allclose(A0, pfl_linearize(params, np.zeros(4), 0.0, b1)[0])


def test_balancer_designed_on_the_identified_damping_holds_a_damped_shoulder():
    """Shoulder damping 1.2 N m s/rad: the undamped design (nominal or identified coefficients only) is unstable
    at the upright of that arm (linearization; its critical damping is below 1 N m s/rad), the design on the
    identified damping balances: the state is at the upright to 1e-3 over the last 2 s. Without damping in the
    design the same run fails."""
    from acrobot_mj.controllers.paper import wrap_angle
    from acrobot_mj.controllers.tvlqr import pfl_linearize

    b1 = 1.2
    case = Case("model", "b1", 16, b1, 0, ())
    c = RobustController()
    r = disturbed_run(c, case)
    assert c.identification is not None and c.identification.accepted
    assert c.identification.damping[0] == pytest.approx(b1, rel=0.05)
    assert c._damping[0] == pytest.approx(c.identification.damping[0])
    late = r.log.t >= r.log.t[-1] - 2.0
    z = r.log.z[late]
    err = np.abs(np.column_stack([wrap_angle(z[:, 0]), wrap_angle(z[:, 1]), z[:, 2], z[:, 3]])).max()
    assert err < 1e-3
    plain = RobustController(identify_damping=False)
    assert not run_case(plain, case)[0]
    # the reason: a gain placed without the damping is unstable on the damped feedback-linearized arm
    A, B = pfl_linearize(c.params, np.zeros(4), 0.0, b1)
    for K in (np.array(plain._Kb_nominal), np.array(plain._Kb)):
        assert np.max(np.linalg.eigvals(A - B @ K.reshape(1, 4)).real) > 0
    assert np.max(np.linalg.eigvals(A - B @ np.array(c._Kb).reshape(1, 4)).real) < 0
    with pytest.raises(ParameterError, match="identify_damping must be True or False"):
        RobustController(identify_damping=1)
    with pytest.raises(ParameterError, match="retune_every"):
        RobustController(retune_every=-1.0)
    assert RobustController(retune_every=None).retune_every is None
    from acrobot_mj.controllers.identifier import ModelIdentifier
    with pytest.raises(ParameterError, match="floor must be a finite number > 0"):
        ModelIdentifier(floor=0.0)


def test_critical_shoulder_damping_leaves_an_uncontrollable_unstable_mode():
    """At the critical shoulder damping the feedback-linearized arm (linearized with that damping, independently
    of the formula) has the eigenvalue s > 0 and rank [A - s I, B] < 4 (PBH): no gain moves it. Either side of it
    the mode is controllable, and gains placed at the paper's poles grow without bound as beta approaches it;
    a gain placed below it is unstable above it and vice versa."""
    from acrobot_mj.controllers.paper import PAPER_POLES, place_gain
    from acrobot_mj.controllers.adaptive import critical_shoulder_damping
    from acrobot_mj.controllers.tvlqr import pfl_linearize

    p = RobustController().params
    beta, s = critical_shoulder_damping(p)
    assert 2.0 < beta < 3.0 and s > 0

    def pbh(b, lam):
        A, B = pfl_linearize(p, np.zeros(4), 0.0, b)
        sv = np.linalg.svd(np.hstack([A - lam * np.eye(4), B]), compute_uv=False)
        return A, B, sv[-1] / sv[0]

    A, B, r = pbh(beta, s)
    assert np.min(np.abs(np.linalg.eigvals(A) - s)) < 1e-9
    assert r < 1e-12
    for b in (0.9 * beta, 1.1 * beta):
        A, B, _ = pbh(b, 0.0)
        lam = max(np.linalg.eigvals(A).real)
        assert pbh(b, lam)[2] > 1e-4
    norms = [np.linalg.norm(place_gain(*pfl_linearize(p, np.zeros(4), 0.0, beta * f), PAPER_POLES))
             for f in (0.5, 0.8, 0.95)]
    assert norms[0] < norms[1] < norms[2] and norms[2] > 5 * norms[0]
    below = place_gain(*pfl_linearize(p, np.zeros(4), 0.0, 0.8 * beta), PAPER_POLES)
    above = place_gain(*pfl_linearize(p, np.zeros(4), 0.0, 1.25 * beta), PAPER_POLES)
    for K, b in ((below, 1.25 * beta), (above, 0.8 * beta)):
        A, B = pfl_linearize(p, np.zeros(4), 0.0, b)
        assert np.max(np.linalg.eigvals(A - B @ K.reshape(1, 4)).real) > 0


def test_compiled_step_kernels_give_the_numbers_of_their_python_source(rng):
    """robust2's per-step kernels (estimator update and torque record, the controller's step start and call, the
    identifier's samples) compiled against the same functions run by the interpreter on copies of the state
    arrays, along a disturbed run of steps with a measurement delay, noisy velocities, NaN measurements and every
    mode: the same state arrays and outputs, bit for bit (a NaN where the interpreter gives one)."""
    from acrobot_mj.controllers import adaptive, estimator

    c = RobustController()
    c.reset()
    ref = {"c": c.state.copy(), "est": c.estimator.state.copy(), "counts": c.identifier.counts.copy(),
           "store": c.identifier.store.copy()}
    S, plan_z, plan_v, gains = c._arrays
    z = np.array([0.0, 0.0, 0.0, 0.0])
    seen = set()
    mode = adaptive.STATE_NAMES.index("mode")
    quiet = np.errstate(all="ignore")  # the interpreter's numpy scalars warn where the compiled code is silent
    quiet.__enter__()
    for i in range(1600):
        t = c.t_f - 0.6 + i * DT  # the switch at step 300
        if i == 700:  # into the recovery far from the upright, back to balancing near it
            c.state[mode] = ref["c"][mode] = 2.0
            z = z + (2.0, 1.0, 3.0, 3.0)
        if i == 1000:
            z = 0.1 * z
        z = z + rng.normal(0.0, 0.01, 4) if i > 3 else z  # the first steps show the measurement delay
        zm = np.array([np.nan, 0.0, 0.0, 0.0]) if i in (900, 901) else z
        if len(c.identifier.store) != len(ref["store"]):
            ref["store"] = np.concatenate([ref["store"], np.zeros((len(c.identifier.store) - len(ref["store"]), 5))])
        flags = adaptive.start_kernel(ref["c"], ref["est"], ref["counts"], ref["store"], S, t, *zm.tolist())
        c.begin_step(t, zm)
        if flags & adaptive.RETUNE:  # the redesign: the same numbers on both sides
            ref["c"][:] = c.state
        expected = adaptive.call_kernel(ref["c"], ref["est"], S, plan_z, plan_v, gains, t, *zm.tolist())
        got = c(t, zm)
        later = adaptive.call_kernel(ref["c"], ref["est"], S, plan_z, plan_v, gains, t + DT / 2, *zm.tolist())
        assert np.array_equal(got, expected, equal_nan=True)
        assert np.array_equal(c(t + DT / 2, zm), later, equal_nan=True)
        for a, b in ((c.state, ref["c"]), (c.estimator.state, ref["est"]), (c.identifier.counts, ref["counts"])):
            assert np.array_equal(a, b, equal_nan=True), i
        n = min(int(ref["counts"][1]), len(ref["store"]))
        assert np.array_equal(c.identifier.store[:n], ref["store"][:n], equal_nan=True)
        seen.add(c.mode)
    assert seen == {0, 1, 2} and c.estimator.delay_steps is not None and c.identifier.samples > 0
    est = StateEstimator(velocity_weight=0.3)
    s = est.state.copy()
    for i in range(60):
        zm = 0.01 * i + rng.normal(0.0, 1e-3, 4) if i > 5 else np.zeros(4)
        assert np.array_equal(est.update(zm, DT), estimator.update_kernel(s, *zm.tolist(), DT))
        est.record_torque(float(i))
        estimator.record_kernel(s, float(i))
    quiet.__exit__(None, None, None)
    assert np.array_equal(est.state, s) and np.all(np.isfinite(s)) and est.delay_steps == 5


def test_identifier_keeps_the_samples_a_bounded_queue_keeps():
    """The identifier's sample store against a deque of the window's length: the same samples, oldest first, and
    the usable samples (both neighbours in the same segment) counted from that deque, while the store grows and
    after samples have left the window."""
    from collections import deque

    from acrobot_mj.controllers.identifier import ModelIdentifier

    ident = ModelIdentifier(min_samples=9, max_samples=1500)
    window = deque(maxlen=1502)
    segment = 0
    for i in range(4000):
        if i % 700 == 699:
            ident.gap()
            segment += 1
        q, h, tau = (0.001 * i, -0.002 * i), DT * (1 + i % 3), float(i)
        ident.add(q, h, tau)
        window.append((*q, tau, h, segment))
        if i in (10, 1023, 1501, 1502, 1503, 3999):
            q_, h_, tau_, g_ = ident._series(0)
            expected = np.array(window)
            assert np.array_equal(np.column_stack([q_, tau_, h_, g_]), expected)
            g = expected[:, 4]
            usable = int(np.count_nonzero(g[:-2] == g[2:]))
            assert ident.samples == usable
