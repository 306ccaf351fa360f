"""The analytic model (1)-(8), (18) against MuJoCo and against independent mathematical facts."""

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from acrobot_mj import PAPER
from acrobot_mj.arm import paper_check as check, paper_model as dynamics, model

TOL = 1e-9  # relative: "near machine precision"; the measured errors are ~1e-14


@pytest.fixture(scope="module")
def report():
    return check.run_checks(samples=1000, seed=7, energy_duration=20.0)


def test_mass_matrix_matches_mj_fullM(report):
    assert report.samples == 1000
    assert report.max_mass_matrix_error <= TOL


def test_bias_matches_qfrc_bias(report):
    assert report.max_bias_error <= TOL


def test_qacc_matches_forward_dynamics(report):
    assert report.max_qacc_error <= TOL


def test_energy_matches_mujoco_energy(report):
    assert report.max_energy_error <= TOL


def test_linearization_matches_mjd_transitionFD(report):
    assert report.max_linearization_error <= 1e-8
    assert report.max_linearization_error_random_states <= 1e-6


def test_unforced_energy_drift_is_bounded(report):
    """tau = 0 for 20 s of RK4 at 1 ms from a large swing: energy is conserved to 1e-8 (measured ~2e-10)."""
    assert report.energy_duration_s == 20.0
    assert 0 < report.energy_drift <= 1e-8


@pytest.mark.parametrize("field", ["m2", "l2", "J1", "L1", "g"])
def test_the_cross_checks_detect_a_disagreeing_model(field):
    """The same checks, with the analytic side 1e-6 off in one parameter, must fail the bounds."""
    off = PAPER.replace(**{field: getattr(PAPER, field) * (1 + 1e-6)})
    r = check.run_checks(samples=50, seed=1, energy_duration=0.01, analytic_params=off)
    worst = max(r.max_mass_matrix_error, r.max_bias_error, r.max_qacc_error)
    assert worst > 100 * TOL


def test_printed_7_has_the_wrong_sign(mj, rng):
    """Errata E1: MuJoCo's qacc is -N^-1 (M + P) + h tau, not +N^-1 (M + P) + h tau as (7) prints."""
    m, d, h = mj
    z, tau = check.random_states(200, rng)
    N = dynamics.mass_matrix(z[:, :2])
    MP = dynamics.bias(z[:, :2], z[:, 2:])
    _, hvec = dynamics.drift_and_input(z)
    printed = np.linalg.solve(N, MP[..., None])[..., 0] + hvec * tau[:, None]
    ours = dynamics.qacc(z, tau)
    mj_acc = np.empty_like(ours)
    for i in range(len(z)):
        h.set_state(m, d, z[i])
        d.ctrl[h.actuators[0]] = tau[i]
        mujoco.mj_forward(m, d)
        mj_acc[i] = d.qacc[h.dof]
    assert np.max(np.abs(mj_acc - ours)) <= 1e-10 * np.max(np.abs(ours))
    assert np.median(np.abs(mj_acc - printed)) > 1.0  # the printed sign is off by O(1) rad/s^2


def test_mass_matrix_symmetric_positive_definite_and_h_is_its_inverse_column(rng):
    z, _ = check.random_states(1000, rng)
    N = dynamics.mass_matrix(z[:, :2])
    assert np.all(np.linalg.eigvalsh(N) > 0)
    _, hvec = dynamics.drift_and_input(z)
    np.testing.assert_allclose(hvec, np.linalg.inv(N)[..., :, 1], rtol=1e-13, atol=0)
    assert np.all(hvec[:, 1] > 0)  # h2 > 0: (16) has no singular value


def test_gravity_terms_are_the_gradient_of_the_potential(rng):
    k = dynamics.coefficients(PAPER)
    q = rng.uniform(-7, 7, size=(500, 2))
    step = 1e-30
    dV1 = dynamics.potential_energy(q[:, 0] + 1j * step, q[:, 1], k).imag / step
    dV2 = dynamics.potential_energy(q[:, 0], q[:, 1] + 1j * step, k).imag / step
    P1, P2 = dynamics.gravity_terms(q[:, 0], q[:, 1], k)
    np.testing.assert_allclose(np.column_stack([P1, P2]), np.column_stack([dV1, dV2]), rtol=1e-13, atol=1e-12)


def test_linearize_matches_central_differences_of_the_nonlinear_model(rng):
    for z0 in [np.zeros(4), *rng.normal(size=(5, 4))]:
        tau0 = float(rng.normal() * 10)
        A, B = dynamics.linearize(PAPER, z0, tau0)
        eps = 1e-6
        fd_A = np.column_stack([(dynamics.state_derivative(z0 + eps * e, tau0) - dynamics.state_derivative(z0 - eps * e, tau0))
                                / (2 * eps) for e in np.eye(4)])
        fd_B = (dynamics.state_derivative(z0, tau0 + eps) - dynamics.state_derivative(z0, tau0 - eps)) / (2 * eps)
        np.testing.assert_allclose(A, fd_A, rtol=1e-7, atol=1e-7)
        np.testing.assert_allclose(B[:, 0], fd_B, rtol=1e-7, atol=1e-7)


def test_upright_linearization_structure():
    A, B = dynamics.linearize()
    np.testing.assert_array_equal(A[:2], [[0, 0, 1, 0], [0, 0, 0, 1]])
    np.testing.assert_array_equal(A[2:, 2:], 0.0)  # no velocity terms at rest
    np.testing.assert_array_equal(B[:2], 0.0)
    assert np.max(np.linalg.eigvals(A).real) > 0  # the upright position is unstable


def test_scalar_and_batched_calls_agree(rng):
    z, tau = check.random_states(100, rng)
    batched = dynamics.qacc(z, tau)
    k = dynamics.coefficients(PAPER)
    for i in range(100):
        g1, g2, h1, h2 = dynamics.drift_input_terms(*(float(x) for x in z[i]), k)
        assert isinstance(g1, float)
        np.testing.assert_array_equal([g1 + h1 * tau[i], g2 + h2 * tau[i]], batched[i])


def test_unforced_motion_matches_scipy_and_conserves_energy():
    """The analytic model integrated by DOP853 conserves its energy (independent of MuJoCo)."""
    z0 = np.array([np.pi - 1.0, 1.0, 0.0, 0.0])
    sol = solve_ivp(lambda t, z: dynamics.state_derivative(z, 0.0), (0, 5), z0, method="DOP853", rtol=1e-12,
                    atol=1e-12, dense_output=True)
    E = dynamics.energy(sol.y.T)
    assert np.max(np.abs(E - E[0])) < 1e-8


def test_tip_position_matches_mujoco_site(mj, rng):
    m, d, h = mj
    for q in rng.uniform(-7, 7, size=(200, 2)):
        h.set_state(m, d, [q[0], q[1], 0, 0])
        np.testing.assert_allclose(dynamics.tip_position(q), d.site(model.TIP).xpos[[0, 2]], rtol=0, atol=1e-12)


def test_state_shape_is_checked():
    with pytest.raises(ValueError, match="last axis of length 4"):
        dynamics.qacc(np.zeros(3), 0.0)
