"""The analytic n-link model: equal to the paper's (1)-(8) at n = 2, and physical identities for any n."""

import dataclasses

import mujoco
import numba
import numpy as np
import pytest

from acrobot_mj import PAPER, ParameterError
from acrobot_mj.arm import paper_model as paper
from acrobot_mj.arm import ARMS
from acrobot_mj.arm import dynamics as nlink
from acrobot_mj.arm.check import random_arm, random_states
from acrobot_mj.arm.model import load

ROUND_OFF = 1e-12  # largest relative difference allowed where both sides compute the same quantity


def _rel(a, b):
    """Largest per-sample relative difference: max-abs difference over max-abs of the reference b."""
    axes = tuple(range(1, np.ndim(a)))
    return float(np.max(np.max(np.abs(a - b), axis=axes) / np.max(np.abs(b), axis=axes)))


def test_two_link_model_is_the_papers_closed_form_1_to_8(rng):
    """1000 random states and torques: N (3), bias (4)-(5), qacc (6)-(8), energy, and (A, B) (18)."""
    arm = ARMS["paper"]
    z, tau = random_states(arm, 1000, rng)
    q, qd = z[:, :2], z[:, 2:]
    diffs = {
        "N": _rel(nlink.mass_matrix(arm, q), paper.mass_matrix(q)),
        "bias": _rel(nlink.bias(arm, q, qd), paper.bias(q, qd)),
        "gravity": _rel(nlink.gravity(arm, q), paper.bias(q, 0 * qd)),
        "qacc": _rel(nlink.qacc(arm, z, tau), paper.qacc(z, tau[:, 0])),
        "energy": float(np.max(np.abs(nlink.energy(arm, z) - paper.energy(z))) / np.max(np.abs(paper.energy(z)))),
    }
    lin = []
    for z0, t0 in [(np.zeros(4), 0.0)] + [(z[i], tau[i, 0]) for i in range(50)]:
        A, B = nlink.linearize(arm, z0, t0)
        A0, B0 = paper.linearize(PAPER, z0, t0)
        lin.append(max(np.max(np.abs(A - A0)) / np.max(np.abs(A0)), np.max(np.abs(B - B0)) / np.max(np.abs(B0))))
    diffs["A, B"] = max(lin)
    assert max(diffs.values()) < ROUND_OFF, diffs


def test_pendubot_is_the_papers_links_driven_at_the_shoulder(rng):
    arm = ARMS["pendubot"]
    z, tau = random_states(arm, 300, rng)
    q, qd = z[:, :2], z[:, 2:]
    force = np.stack([tau[:, 0], np.zeros(300)], -1) - paper.bias(q, qd)
    ref = np.linalg.solve(paper.mass_matrix(q), force[..., None])[..., 0]
    assert _rel(nlink.qacc(arm, z, tau), ref) < ROUND_OFF
    np.testing.assert_array_equal(nlink.input_matrix(arm), [[1.0], [0.0]])


@pytest.mark.parametrize("n", [2, 3, 4, 5, 7])
def test_mass_matrix_is_symmetric_positive_definite_and_gravity_is_the_gradient_of_v(n, rng):
    arm = random_arm(n, rng)
    q = rng.uniform(-np.pi, np.pi, (100, n))
    N = nlink.mass_matrix(arm, q)
    np.testing.assert_array_equal(N, np.swapaxes(N, -1, -2))
    assert np.all(np.linalg.eigvalsh(N) > 0)
    h = 1e-6
    grad = np.stack([(nlink.potential_energy(arm, q + h * e) - nlink.potential_energy(arm, q - h * e)) / (2 * h)
                     for e in np.eye(n)], -1)
    np.testing.assert_allclose(nlink.gravity(arm, q), grad, rtol=0, atol=1e-7 * np.abs(grad).max())
    # kinetic energy is qdot' N qdot / 2 with the same N
    qd = rng.uniform(-5, 5, (100, n))
    ke = 0.5 * np.einsum("bi,bij,bj->b", qd, N, qd)
    np.testing.assert_allclose(nlink.kinetic_energy(arm, np.concatenate([q, qd], -1)), ke, rtol=1e-13)


@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_power_balance_dE_dt_is_the_power_of_torques_and_damping(n, rng):
    """Along the dynamics, dE/dt = qdot' (B tau - D qdot): the energy and the forward dynamics agree."""
    arm = random_arm(n, rng)
    z, tau = random_states(arm, 200, rng)
    h = 1e-30  # complex-step gradient of the energy, exact to rounding
    grad = np.stack([nlink.energy(arm, z + 1j * h * e).imag / h for e in np.eye(2 * n)], -1)
    dEdt = np.sum(grad * nlink.state_derivative(arm, z, tau), -1)
    qd = z[:, n:]
    D = np.array([link.damping for link in arm.links])
    power = np.sum(qd * (tau @ nlink.input_matrix(arm).T - D * qd), -1)
    scale = np.max(np.abs(grad * nlink.state_derivative(arm, z, tau)), -1)
    assert np.max(np.abs(dEdt - power) / scale) < 1e-12


def test_linearization_at_a_hanging_equilibrium_is_minus_n_inverse_dg_dq():
    """At q = (0, pi, 0) (link 1 up, links 2 and 3 down) no joint needs torque; A and B from N and dG/dq."""
    arm = ARMS["three-link-passive-first"]
    q0 = np.array([0.0, np.pi, 0.0])
    np.testing.assert_allclose(nlink.gravity(arm, q0), 0.0, atol=1e-14)
    A, B = nlink.linearize(arm, np.concatenate([q0, np.zeros(3)]))
    N = nlink.mass_matrix(arm, q0)
    h = 1e-6
    dG = np.stack([(nlink.gravity(arm, q0 + h * e) - nlink.gravity(arm, q0 - h * e)) / (2 * h) for e in np.eye(3)], -1)
    np.testing.assert_array_equal(A[:3], np.hstack([np.zeros((3, 3)), np.eye(3)]))
    np.testing.assert_allclose(A[3:, :3], -np.linalg.solve(N, dG), rtol=0, atol=1e-8)
    np.testing.assert_allclose(A[3:, 3:], 0.0, atol=1e-15)
    np.testing.assert_allclose(B[3:], np.linalg.solve(N, nlink.input_matrix(arm)), rtol=1e-13)
    assert B.shape == (6, 2) and not B[:3].any()


def test_batches_broadcast_and_agree_with_single_states(rng):
    arm = ARMS["four-link-mixed"]
    z, tau = random_states(arm, 12, rng)
    zb, taub = z.reshape(3, 4, 8), tau.reshape(3, 4, 2)
    acc = nlink.qacc(arm, zb, taub)
    assert acc.shape == (3, 4, 4)
    for i in range(12):
        np.testing.assert_array_equal(acc.reshape(12, 4)[i], nlink.qacc(arm, z[i], tau[i]))
    assert nlink.mass_matrix(arm, zb[..., :4]).shape == (3, 4, 4, 4)
    assert nlink.bias(arm, zb[..., :4], zb[..., 4:]).shape == (3, 4, 4)
    assert nlink.energy(arm, zb).shape == (3, 4) and nlink.energy(arm, z[0]).shape == ()
    assert nlink.state_derivative(arm, zb, taub).shape == (3, 4, 8)
    # one torque vector for many states; a scalar for every motor
    np.testing.assert_array_equal(nlink.qacc(arm, z, tau[0]), nlink.qacc(arm, z, np.broadcast_to(tau[0], (12, 2))))
    np.testing.assert_array_equal(nlink.qacc(arm, z, 3.0), nlink.qacc(arm, z, np.full((12, 2), 3.0)))
    np.testing.assert_array_equal(nlink.qacc(arm, z), nlink.qacc(arm, z, np.zeros(2)))
    # complex states give the real model in their real part
    np.testing.assert_allclose(nlink.qacc(arm, z + 0j, tau).real, nlink.qacc(arm, z, tau), rtol=1e-15, atol=0)


def test_bad_shapes_are_refused():
    arm = ARMS["three-link-passive-first"]
    with pytest.raises(ParameterError, match="last axis of length 2n = 6"):
        nlink.qacc(arm, np.zeros(4))
    with pytest.raises(ParameterError, match="last axis of length nu = 2"):
        nlink.qacc(arm, np.zeros(6), np.zeros(3))
    with pytest.raises(ParameterError, match="must be an Arm"):
        nlink.qacc(PAPER, np.zeros(4))
    with pytest.raises(ParameterError, match="steps must be an integer"):
        nlink.rollout(arm, np.zeros(6), steps=1.5)


def test_rollout_follows_mujocos_rk4(rng):
    """500 RK4 steps of 1 ms, damping and constant torques included: the analytic rollout stays on MuJoCo's."""
    base = random_arm(3, rng, damping=False, limits=False)
    arm = base.replace(links=tuple(dataclasses.replace(link, damping=0.3) for link in base.links))
    z0, tau = random_states(arm, 4, rng)
    z0[:, 3:] = rng.uniform(-1, 1, (4, 3))
    tau = 0.05 * tau
    m = load(arm)
    d = mujoco.MjData(m)
    for i in range(4):
        d.qpos[:], d.qvel[:], d.ctrl[:] = z0[i, :3], z0[i, 3:], tau[i]
        d.time = 0.0
        for _ in range(500):
            mujoco.mj_step(m, d)
        ours = nlink.rollout(arm, z0[i], tau[i], steps=500)
        np.testing.assert_allclose(ours, np.concatenate([d.qpos, d.qvel]), rtol=0, atol=1e-10)
    assert np.array_equal(nlink.rollout(arm, z0, tau, steps=0), z0)


@numba.njit(cache=True)
def _user_kernel(k, q, qd, tau, out, work):
    nlink.qacc_kernel(k, q, qd, tau, out, work)
    return out


def test_kernels_are_callable_from_numba_code_per_state():
    """The per-step use: a user's njit function calls qacc_kernel with preallocated arrays."""
    arm = ARMS["three-link-passive-middle"]
    k = nlink.terms(arm)
    step_accel = _user_kernel
    z = np.array([0.3, -1.2, 2.0, 0.5, -0.7, 1.1])
    tau = np.array([3.0, -2.0])
    out = np.empty(3)
    work = np.empty(nlink.work_shape(3))
    np.testing.assert_array_equal(step_accel(k, z[:3], z[3:], tau, out, work), nlink.qacc(arm, z, tau))


def test_terms_are_the_arms_and_read_only():
    k = nlink.terms(ARMS["paper"])
    c = paper.coefficients(PAPER)
    assert k.H[0, 0] + k.H[1, 1] == pytest.approx(c.a, rel=1e-15) and k.H[0, 1] == c.b and k.H[1, 1] == c.c
    assert tuple(k.gbeta) == (c.d1, c.d2)
    assert nlink.terms(ARMS["paper"]) is k
    with pytest.raises(ValueError):
        k.H[0, 0] = 1.0
    pos = nlink.joint_positions(ARMS["four-link-mixed"], np.zeros(4))
    np.testing.assert_allclose(pos, [[0, 0], [0, 0.75], [0, 1.5], [0, 2.25], [0, 3.0]])
