"""The robust variant: TVLQR on the feedback-linearized arm along the paper's plan, then balancing."""

import numpy as np
import pytest

from acrobot_mj import ParameterError
from acrobot_mj.arm import paper_model as dynamics
from acrobot_mj.controllers.paper import HybridController
from acrobot_mj.arm.params import PAPER
from acrobot_mj.controllers.tvlqr import TVLQRController, pfl_linearize
from acrobot_mj.sim.runner import simulate
from acrobot_mj.controllers.trajectory import PAPER_23

#: each plan designed once for the module (conftest.py); the tests read or change their own copy
pytestmark = pytest.mark.usefixtures("shared_tvlqr_designs")


@pytest.fixture(scope="module")
def tv(shared_tvlqr_designs):
    return TVLQRController()


def test_with_pd_gains_it_is_the_papers_tracking_law(tv, rng):
    """K = (0, Kp, 0, Kd) turns the TVLQR law into (16) exactly, at any state, along the plan."""
    paper = HybridController()
    tv2 = TVLQRController()
    tv2.gains = np.tile([0.0, paper.Kp, 0.0, paper.Kd], (tv2.gains.shape[0], 1))
    for i in rng.integers(0, tv2.plan_t.size, 50):
        t = float(tv2.plan_t[i])
        z = tv2.plan_z[i] + rng.normal(0, 0.3, 4)
        assert tv2.swing_up_torque(t, z) == pytest.approx(paper.tracking_torque(t, z), rel=1e-9, abs=1e-8)


def test_compiled_swing_up_torque_is_the_law_on_the_interpolated_plan(tv, rng):
    """The compiled swing_up_torque equals, to the last bit, v = v*(t) - K(t) (z - z*(t)) made exact by the
    Python pfl_torque on planned(t)'s numpy interpolation, at random states and times (before 0 and after t_f
    too, where the plan is held)."""
    from acrobot_mj.controllers.paper import pfl_torque, wrap_angle

    for t in np.concatenate([rng.uniform(-0.5, tv.t_f + 0.5, 300), tv.plan_t[[0, 1, -2, -1]]]):
        z = tuple(rng.normal(0.0, 4.0, 4))
        zs, vs, K = tv.planned(t)
        v = vs - (K[0] * wrap_angle(z[0] - zs[0]) + K[1] * wrap_angle(z[1] - zs[1]) + K[2] * (z[2] - zs[2])
                  + K[3] * (z[3] - zs[3]))
        assert tv.swing_up_torque(t, z) == float(pfl_torque(*z, v, dynamics.coefficients(PAPER)))


def test_final_gain_is_the_lqr_of_the_linearized_arm_at_the_upright(tv):
    import control

    A, B = pfl_linearize(PAPER, np.zeros(4), 0.0)
    K, _, _ = control.lqr(A, B, np.diag(tv.Q), np.array([[tv.R]]))
    np.testing.assert_allclose(tv.gains[-1], np.ravel(K), rtol=1e-6)
    # the PFL input matrix: v drives q2ddot directly
    np.testing.assert_allclose(B.ravel()[[1, 3]], [0.0, 1.0], atol=1e-12)


def test_pfl_linearization_against_finite_differences(rng):
    from acrobot_mj.controllers.tvlqr import _pfl_derivative

    for _ in range(5):
        z, v = rng.normal(0, 1, 4), rng.normal(0, 5)
        A, B = pfl_linearize(PAPER, z, v)
        h = 1e-6
        num = np.column_stack([(_pfl_derivative(z + h * e, v, PAPER) - _pfl_derivative(z - h * e, v, PAPER)) / (2 * h)
                               for e in np.eye(4)])
        np.testing.assert_allclose(A, num, rtol=1e-6, atol=1e-6)
        assert (_pfl_derivative(z, v, PAPER)[3]) == pytest.approx(v, rel=1e-12)


def test_nominal_run_is_the_papers_swing_up(tv):
    r = simulate(tv, duration=6.0, timestep=2e-3)
    p = simulate(HybridController(), duration=6.0, timestep=2e-3)
    s = r.summary
    assert s.switched and s.switch_time == pytest.approx(tv.t_f, abs=2e-3)
    assert tv.t_f == pytest.approx(p.summary.switch_time, abs=2e-3)
    assert s.peak_torque == pytest.approx(p.summary.peak_torque, rel=0.01)
    before = r.log.t < tv.t_f - 0.01
    assert np.max(np.abs(r.log.z[before] - p.log.z[before])) < 1e-3
    assert np.max(np.abs(s.final_error)) < 1e-2


def test_it_recovers_where_the_paper_fails():
    """Link 1 one percent lighter: (26) never reaches (13); the TVLQR still balances."""
    arm = PAPER.replace(m1=0.99, J1=0.0833 * 0.99)
    assert not simulate(HybridController(), model_error=arm, duration=10.0, timestep=2e-3).summary.switched
    r = simulate(TVLQRController(), model_error=arm, duration=10.0, timestep=2e-3)
    assert np.max(np.abs(r.summary.final_error)) < 1e-3


def test_options_are_checked():
    with pytest.raises(ParameterError, match="balance must be one of"):
        TVLQRController(balance="pid")
    with pytest.raises(ParameterError, match="R must be a finite number > 0"):
        TVLQRController(R=0.0)
    with pytest.raises(ParameterError, match="does not reach the box"):
        TVLQRController(trajectory=PAPER_23, horizon=5.0)
    assert np.array_equal(TVLQRController(balance="poles").K_balance, HybridController().K)


def _plan_linearization(tv):
    lin = [pfl_linearize(tv.params, z, v) for z, v in zip(tv.plan_z, tv.plan_v)]
    return np.array([a for a, _ in lin]), np.array([b for _, b in lin])


def test_riccati_sweep_is_a_tight_dop853_solution_of_the_riccati_equation(tv):
    """The gains on the grid from the fixed-step sweep equal R^-1 B' S of scipy's DOP853 at rtol = atol = 1e-13 on
    the same equation (A, B linear between the grid points) to 1e-8 relative. DOP853 is restarted at each grid
    point, where A and B have kinks (across one, its error control forces steps of a fraction of the interval)."""
    import control
    from scipy.integrate import solve_ivp

    A, B = _plan_linearization(tv)
    dt, n, Q, r_inv = tv._dt, tv._n, np.diag(tv.Q), 1.0 / tv.R
    assert np.allclose(tv.plan_t, np.arange(n + 1) * dt, rtol=0.0, atol=1e-12)
    A0, B0 = pfl_linearize(PAPER, np.zeros(4), 0.0)
    S = np.empty((n + 1, 4, 4))
    S[n] = control.lqr(A0, B0, Q, np.array([[tv.R]]))[1]

    def rate(t, s, i):
        w = t / dt - i
        Ai, Bi = A[i] + w * (A[i + 1] - A[i]), B[i] + w * (B[i + 1] - B[i])
        S = s.reshape(4, 4)
        return -(Ai.T @ S + S @ Ai - r_inv * (S @ Bi) @ (Bi.T @ S) + Q).ravel()

    for i in range(n - 1, -1, -1):  # from t_f back to 0, one grid interval at a time
        S[i] = solve_ivp(rate, ((i + 1) * dt, i * dt), S[i + 1].ravel(), method="DOP853", rtol=1e-13, atol=1e-13,
                         args=(i,)).y[:, -1].reshape(4, 4)
    K = r_inv * np.einsum("kji,kjl->kl", B, S)
    assert np.abs(tv.gains - K).max() <= 1e-8 * np.abs(K).max()


_GAINS = ("import sys, numpy as np; from acrobot_mj.controllers.tvlqr import TVLQRController; "
          "np.save(sys.argv[1], TVLQRController().gains)")


def test_the_gains_hardly_depend_on_the_cpus_blas_kernel(tmp_path):
    """OpenBLAS picks its kernels by CPU, and they sum in different orders: the last bits of a matrix product
    differ. Forced to two x86 kernels (OPENBLAS_CORETYPE; one kernel where it is not x86 or not OpenBLAS), the
    gains agree to 1e-9 relative: the fixed-step sweep in index order adds nothing to the differences of the
    plan's and the LQR's last bits (an adaptive solver's step choice made them 1e-5)."""
    import os
    import subprocess
    import sys

    gains = []
    for kernel in ("Haswell", "Sandybridge"):
        out = tmp_path / f"{kernel}.npy"
        env = {**os.environ, "OPENBLAS_CORETYPE": kernel}
        subprocess.run([sys.executable, "-c", _GAINS, str(out)], env=env, check=True, timeout=600)
        gains.append(np.load(out))
    assert np.abs(gains[0] - gains[1]).max() <= 1e-9 * np.abs(gains[0]).max()


def test_a_batch_linearization_is_each_states_bit_for_bit(tv, rng):
    """pfl_linearize of the plan's states in one batch equals the one-state calls exactly (with shoulder damping
    too): the controller's design along its grid uses the batch."""
    A1, B1 = _plan_linearization(tv)
    A, B = pfl_linearize(tv.params, tv.plan_z, tv.plan_v)
    assert np.array_equal(A, A1) and np.array_equal(B, B1)
    z, v = rng.normal(0, 1, (7, 4)), rng.normal(0, 5, 7)
    A, B = pfl_linearize(PAPER, z, v, 0.7)
    for i in range(7):
        a, b = pfl_linearize(PAPER, z[i], v[i], 0.7)
        assert np.array_equal(A[i], a) and np.array_equal(B[i], b)
