"""The planned trajectory (9)-(12) in its self-consistent reading (docs/paper-errata.md E2-E4)."""

import math

import numpy as np
import pytest

from acrobot_mj import ParameterError
from acrobot_mj.controllers.trajectory import PAPER_23, PAPER_26, Trajectory


def random_trajectories(rng, n=200):
    for p1, p2, p3, q2s, q2e in zip(rng.uniform(0.01, 0.99, n), rng.uniform(0.1, 20, n), rng.uniform(0.1, 20, n),
                                    rng.uniform(-3, 3, n), rng.uniform(-7, 7, n)):
        yield Trajectory(p1, p2, p3, q2s, q2e)


def test_starts_at_q2s_and_ends_at_q2e(rng):
    for tr in [PAPER_23, PAPER_26, *random_trajectories(rng)]:
        q0, _, _ = tr.evaluate(0.0)
        assert abs(q0 - tr.q2s) <= 1e-12 * max(1.0, abs(tr.q2e - tr.q2s))
        q, qd, qdd = tr.evaluate(40.0 / tr.p3)  # e^-40 = 4e-18 of the initial amplitude is left
        scale = max(1.0, abs(tr.q2e - tr.q2s)) * max(1.0, tr.p2, tr.p3) ** 2 / math.sqrt(1 - tr.p1**2)
        assert abs(q - tr.q2e) <= 1e-14 * scale
        assert abs(qd) <= 1e-14 * scale and abs(qdd) <= 1e-14 * scale


def test_velocity_and_acceleration_are_the_derivatives_of_the_angle(rng):
    t = np.linspace(0.0, 3.0, 301)
    eps = 1e-5
    for tr in [PAPER_23, PAPER_26, *random_trajectories(rng, 50)]:
        q_p, qd_p, _ = tr.evaluate(t + eps)
        q_m, qd_m, _ = tr.evaluate(t - eps)
        _, qd, qdd = tr.evaluate(t)
        scale = max(1.0, np.max(np.abs(qd)))
        np.testing.assert_allclose((q_p - q_m) / (2 * eps), qd, rtol=0, atol=1e-7 * scale)
        scale = max(1.0, np.max(np.abs(qdd)))
        np.testing.assert_allclose((qd_p - qd_m) / (2 * eps), qdd, rtol=0, atol=1e-7 * scale)


def test_initial_velocity_is_span_times_p3_minus_p1_p2(rng):
    """(12) claims zero initial velocity; it holds only when p3 = p1 p2 (errata E4)."""
    for tr in [PAPER_23, PAPER_26, *random_trajectories(rng)]:
        _, qd0, _ = tr.evaluate(0.0)
        expected = (tr.q2e - tr.q2s) * (tr.p3 - tr.p1 * tr.p2)
        assert qd0 == pytest.approx(expected, rel=1e-12, abs=1e-12)
        assert tr.initial_velocity == pytest.approx(expected, rel=1e-15, abs=1e-15)
    assert Trajectory(0.5, 10.0, 5.0).evaluate(0.0)[1] == pytest.approx(0.0, abs=1e-12)
    assert PAPER_26.evaluate(0.0)[1] == pytest.approx(-math.pi)
    assert PAPER_23.evaluate(0.0)[1] == pytest.approx(-12 * math.pi)


def test_printed_9_and_10_are_inconsistent():
    """(9) as printed misses q2s at t = 0; (10) as printed is not the derivative of the corrected (9)."""
    tr = PAPER_26
    s = math.sqrt(1 - tr.p1**2)
    span = tr.q2e - tr.q2s

    def printed_9(t):
        return tr.q2e - span * np.exp(-tr.p3 * t) * np.sin(tr.p2 * t * s + math.acos(tr.p1))

    def printed_10(t):
        th = tr.p2 * t * s + math.acos(tr.p1)
        return tr.p3 / s * np.sin(th) * span * np.exp(-tr.p3 * t) - np.cos(th) * span * np.exp(-tr.p3 * t)

    assert abs(printed_9(0.0) - tr.q2s) > 0.8  # printed (9) starts at -0.84 rad, not at q2s = 0
    t = np.linspace(0, 2, 201)
    assert np.max(np.abs(printed_10(t) - tr.evaluate(t)[1])) > 1.0


def test_vectorized_over_t_with_shape_kept():
    t = np.linspace(0, 1, 12).reshape(3, 4)
    for out in PAPER_26.evaluate(t):
        assert out.shape == (3, 4)


@pytest.mark.parametrize("kw, match", [
    (dict(p1=0.0), r"p1 must lie in the open interval \(0, 1\)"),
    (dict(p1=1.0), r"p1 must lie in the open interval \(0, 1\)"),
    (dict(p2=0.0), "p2 must be > 0"),
    (dict(p2=-1.0), "p2 must be > 0"),
    (dict(p3=0.0), "p3 must be > 0"),
    (dict(p3=float("nan")), "p3 must be finite"),
    (dict(p2=float("inf")), "p2 must be finite"),
    (dict(q2e=float("nan")), "q2e must be finite"),
    (dict(p1="0.5"), "p1 must be a real number"),
])
def test_bad_parameters_refused(kw, match):
    args = dict(p1=0.5, p2=9.0, p3=5.0) | kw
    with pytest.raises(ParameterError, match=match):
        Trajectory(**args)


def test_p3_of_5_is_accepted_although_the_paper_says_p3_gt_5():
    assert Trajectory(0.5, 9.0, 5.0).p3 == 5.0
    assert Trajectory(0.5, 9.0, 0.5).p3 == 0.5
