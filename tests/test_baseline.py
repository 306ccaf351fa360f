"""The energy-based baseline (a port of Drake's AcrobotSpongController) on the paper's arm."""

import math

import numpy as np
import pytest

from acrobot_mj import PAPER, ParameterError
from acrobot_mj.arm import paper_check as check, paper_model as dynamics
from acrobot_mj.controllers.energy import SpongController
from acrobot_mj.studies.metrics import time_to_box
from acrobot_mj.sim.runner import simulate


def test_lqr_gain_and_riccati_solution():
    c = SpongController()
    # independent check values (docs/research/baselines.md, section 1.5, solved separately)
    np.testing.assert_allclose(c.K, [-265.97, -107.30, -114.96, -54.32], atol=0.01)
    A, B = dynamics.linearize(PAPER)
    Q, R = np.diag([10.0, 10, 1, 1]), 1.0
    residual = c.S @ A + A.T @ c.S - c.S @ B @ B.T @ c.S / R + Q
    assert np.max(np.abs(residual)) < 1e-6 * np.max(np.abs(c.S))
    np.testing.assert_allclose(c.K, (B.T @ c.S / R).ravel(), rtol=1e-10)


def test_pfl_makes_the_elbow_follow_the_pd_law_plus_the_energy_term(rng):
    c = SpongController(torque_limit=1e9)
    k = dynamics.coefficients(PAPER)
    for z in check.random_states(300, rng)[0]:
        u = c.swing_up_torque(z)
        n11, n12, n22 = dynamics.inertia_terms(z[1], k)
        a3 = n11 / (n11 * n22 - n12**2)
        E = float(dynamics.energy(z))
        u_e = -c.k_e * (E - c.E_desired) * z[3]
        y = -c.k_p * z[1] - c.k_d * z[3]
        assert dynamics.qacc(z, u)[1] == pytest.approx(y + a3 * u_e, rel=1e-9, abs=1e-8)


def test_energy_target_is_the_upright_rest_energy():
    c = SpongController()
    assert c.E_desired == pytest.approx(float(dynamics.energy(np.zeros(4))))
    assert c.E_desired == pytest.approx(24.5)
    assert c(0.0, np.zeros(4)) == (0.0, 1)  # at the goal: balancing, no torque
    assert c(0.0, np.array([4 * math.pi, -2 * math.pi, 0, 0]))[1] == 1  # any upright equilibrium


def test_torque_is_saturated():
    c = SpongController(torque_limit=20.0)
    for z in np.random.default_rng(3).uniform(-5, 5, size=(200, 4)):
        assert abs(c(0.0, z)[0]) <= 20.0


def test_baseline_swings_up_and_balances_from_22():
    r = simulate(SpongController(torque_limit=20.0), duration=20.0)
    assert r.summary.balanced and max(r.summary.peak_torque) <= 20.0
    t_box = time_to_box(r.log)
    assert t_box is not None and t_box < 15.0
    assert np.max(np.abs(r.summary.final_error)) < 1e-6


@pytest.mark.parametrize("kw, match", [(dict(torque_limit=0), "torque_limit"), (dict(k_e=-1), "k_e"),
                                       (dict(Q=(1, 1, 1)), "Q must be 4"), (dict(R=float("nan")), "R must be")])
def test_bad_options(kw, match):
    with pytest.raises(ParameterError, match=match):
        SpongController(**kw)
