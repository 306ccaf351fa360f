"""python-control both ways: the package's linear facts -- controllability matrices, the elbow-to-shoulder zero and
the critical shoulder damping of robust2 -- against python-control's ctrb, zeros and poles, and
``control.lqr(state_space(arm))`` balancing every built-in arm."""

from __future__ import annotations

import re

import control
import numpy as np
import pytest

from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.arm.description import Arm
from acrobot_mj.arm.dynamics import linearize, state_space
from acrobot_mj.arm.params import PAPER
from acrobot_mj.controllers.paper import stabilizer_gain
from acrobot_mj.controllers.adaptive import critical_shoulder_damping
from acrobot_mj.controllers.tvlqr import pfl_linearize
from acrobot_mj.errors import ParameterError

SHOULDER = np.array([[1.0, 0.0, 0.0, 0.0]])  #: output q1 [rad]


def _krylov(A, B):
    """[B, AB, ..., A^(n-1) B], written out."""
    blocks, x = [], B
    for _ in range(A.shape[0]):
        blocks.append(x)
        x = A @ x
    return np.hstack(blocks)


def _random_acrobots(rng, count: int):
    """Two-link Acrobots with each of (21)'s parameters scaled by a factor in [0.7, 1.3]."""
    out = []
    for _ in range(count):
        scale = dict(zip(("m1", "m2", "L1", "L2", "J1", "J2"), rng.uniform(0.7, 1.3, 6)))
        changes = {k: getattr(PAPER, k) * v for k, v in scale.items()}
        changes["l1"], changes["l2"] = changes["L1"] * rng.uniform(0.3, 0.7), changes["L2"] * rng.uniform(0.3, 0.7)
        out.append(PAPER.replace(**changes))
    return out


def test_ctrb_is_the_krylov_matrix_and_every_builtin_arm_is_controllable_upright(rng):
    """python-control's ctrb equals [B, AB, ...] to round-off at random states of every built-in arm (and of
    random Acrobots); at the upright each arm's is of full rank (the balancers exist)."""
    arms = list(ARMS.values()) + [Arm.from_params(p) for p in _random_acrobots(rng, 5)]
    for arm in arms:
        for z0 in [None] + [rng.uniform(-np.pi, np.pi, 2 * arm.n) for _ in range(3)]:
            A, B = linearize(arm, z0)
            theirs, ours = control.ctrb(A, B), _krylov(A, B)
            assert np.max(np.abs(theirs - ours)) <= 1e-12 * np.max(np.abs(ours))
        A, B = linearize(arm)
        assert np.linalg.matrix_rank(control.ctrb(A, B)) == 2 * arm.n, arm.name


def test_the_stabilizers_error_names_the_condition_number_of_the_controllability_matrix():
    """An arm of the allowed range where (19)'s pole placement is not accurate: the message gives
    cond([B, AB, A^2 B, A^3 B])."""
    arm = PAPER.replace(m1=4.924, m2=0.2005, L1=962.19, L2=767.38, J1=12.979, J2=7.9938, l1=665.41, l2=303.14)
    A, B = linearize(Arm.from_params(arm))
    with pytest.raises(ParameterError, match=re.escape(f"condition number {np.linalg.cond(_krylov(A, B)):.1e}")):
        stabilizer_gain(arm)


def test_the_elbow_to_shoulder_zero_and_the_critical_damping_agree_with_python_control(rng):
    """robust2's closed forms against python-control on random Acrobots: the transfer from the elbow (torque, or
    acceleration of the feedback-linearized arm at any shoulder damping) to the shoulder angle has the zeros
    +-s (control.zeros); at the critical damping beta the linearization has the pole s (control.poles) and its
    controllability matrix loses rank (control.ctrb); either side of beta it has full rank."""
    for p in [PAPER] + _random_acrobots(rng, 8):
        beta, s = critical_shoulder_damping(p)
        A, B = linearize(Arm.from_params(p))
        np.testing.assert_allclose(np.sort(control.zeros(control.ss(A, B, SHOULDER, 0)).real), [-s, s], rtol=1e-9)
        for b in (0.0, rng.uniform(0.0, 2 * beta), beta):
            pfl = control.ss(*pfl_linearize(p, np.zeros(4), 0.0, b), SHOULDER, 0)
            zeros = control.zeros(pfl)
            assert np.max(np.abs(zeros.imag)) < 1e-9 * s
            np.testing.assert_allclose(np.sort(zeros.real), [-s, s], rtol=1e-9)

        def rank_margin(b):
            sv = np.linalg.svd(control.ctrb(*pfl_linearize(p, np.zeros(4), 0.0, b)), compute_uv=False)
            return sv[-1] / sv[0]

        assert np.min(np.abs(control.ss(*pfl_linearize(p, np.zeros(4), 0.0, beta), SHOULDER, 0).poles() - s)) \
            < 1e-9 * s
        assert rank_margin(beta) < 1e-12
        assert rank_margin(0.9 * beta) > 1e-4 and rank_margin(1.1 * beta) > 1e-4


@pytest.mark.parametrize("name", list(ARMS))
def test_lqr_on_the_state_space_balances_every_builtin_arm(name):
    """control.lqr of state_space(arm) at the upright: every eigenvalue of A - B K, computed here, is in the
    left half plane and they are the closed-loop eigenvalues python-control reports."""
    sys = state_space(ARMS[name])
    K, _, E = control.lqr(sys, np.eye(sys.nstates), np.eye(sys.ninputs))
    ev = np.linalg.eigvals(sys.A - sys.B @ K)
    assert np.max(ev.real) < 0
    np.testing.assert_allclose(np.sort_complex(ev), np.sort_complex(E), rtol=1e-8, atol=1e-10)
