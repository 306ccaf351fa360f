"""PD tracking (16), pole placement (19)-(25) and the switching rule (13)."""

import math

import numpy as np
import pytest

from acrobot_mj import PAPER, PAPER_PRINTED, ParameterError
from acrobot_mj.arm import paper_check as check, paper_model as dynamics
from acrobot_mj.controllers.paper import (PAPER_ALPHA, HybridController, closed_loop_eigenvalues, rem, stabilizer_gain,
                                validate_poles, wrap_angle)
from acrobot_mj.controllers.trajectory import PAPER_26, Trajectory

PRINTED_K = np.array([-323.2457, -134.7809, -138.2825, -66.1075])  # (25)


def test_gain_reproduces_25_to_every_printed_digit():
    K = stabilizer_gain(PAPER)
    np.testing.assert_array_equal(np.round(K, 4), PRINTED_K)


def test_printed_J1_does_not_reproduce_25():
    """Errata E5: with J1 = 0.083 as printed K is off by up to 0.25; with 0.0833 it is exact."""
    K = stabilizer_gain(PAPER_PRINTED)
    assert np.max(np.abs(K - PRINTED_K)) > 0.2
    assert np.max(np.abs(stabilizer_gain(PAPER) - PRINTED_K)) < 5e-5
    # and no other common g does it with J1 = 0.0833
    for g in (9.81, 9.80665):
        assert np.max(np.abs(stabilizer_gain(PAPER.replace(g=g)) - PRINTED_K)) > 0.05


@pytest.mark.parametrize("poles", [(-3, -4, -5, -6), (-1, -2, -3, -4), (-2 + 1j, -2 - 1j, -5, -7)])
def test_closed_loop_eigenvalues_are_the_poles(poles):
    K = stabilizer_gain(PAPER, poles)
    A, B = dynamics.linearize(PAPER)
    ev = np.linalg.eigvals(A - B @ K.reshape(1, 4))
    np.testing.assert_allclose(np.sort_complex(ev), np.sort_complex(np.array(poles, dtype=complex)), atol=1e-7)
    np.testing.assert_allclose(np.sort_complex(closed_loop_eigenvalues(PAPER, K)), np.sort_complex(ev), atol=1e-12)


@pytest.mark.parametrize("poles, match", [
    ((-3, -3, -4, -5), "distinct"),
    ((-3, -4, -5), "exactly 4"),
    ((-3, -4, -5, 0), "open left half-plane"),
    ((-3, -4, -5, 1), "open left half-plane"),
    ((-3, -4, -1 + 1j, -2 - 1j), "conjugate pairs"),
    ((-3, -4, -5, float("nan")), "finite"),
    (("a", -4, -5, -6), "numbers"),
    ((-1e300, -2, -3, -4), "modulus <= 10000"),
    ((-1e-300, -2, -3, -4), r"real part <= -0.001"),
])
def test_bad_poles_refused(poles, match):
    with pytest.raises(ParameterError, match=match):
        validate_poles(poles)


def test_a_gain_is_returned_only_if_place_reached_the_poles(monkeypatch):
    import control

    monkeypatch.setattr(control, "place", lambda A, B, p: np.zeros((1, 4)))  # a silently wrong placement
    monkeypatch.setenv("ACROBOT_MJ_CACHE", "off")  # designed now, not read back from an earlier design
    with pytest.raises(ParameterError, match="cannot reach the poles"):
        stabilizer_gain(PAPER)


def test_h2_is_positive_everywhere(rng):
    z, _ = check.random_states(2000, rng)
    _, h = dynamics.drift_and_input(z)
    assert np.all(h[:, 1] > 0)
    q2 = np.linspace(-np.pi, np.pi, 10001)
    _, h = dynamics.drift_and_input(np.column_stack([0 * q2, q2, 0 * q2, 0 * q2]))
    assert h[:, 1].min() > 0.8


def test_tracking_torque_makes_the_elbow_error_obey_the_pd_law(rng):
    """With tau of (16) in the exact model: e_dd = -Kp e - Kd e_dot, e = q2 - q2bar (the sign that (15) needs)."""
    c = HybridController(PAPER_26)
    z, _ = check.random_states(500, rng)
    for t, zi in zip(rng.uniform(0, 5, 500), z):
        tau = c.tracking_torque(t, zi)
        qdd2 = dynamics.qacc(zi, tau)[1]
        ref, ref_d, ref_dd = PAPER_26.evaluate(t)
        e, e_d = zi[1] - ref, zi[3] - ref_d
        assert qdd2 - ref_dd == pytest.approx(-25 * e - 10 * e_d, rel=1e-10, abs=1e-9)


def test_lyapunov_function_14_decreases_with_minus_Kd(rng):
    """Errata E6: dV/dt = -Kd e_dot^2 <= 0 (the printed (17) has +Kd)."""
    c = HybridController(PAPER_26)
    for t, zi in zip(rng.uniform(0, 5, 200), check.random_states(200, rng)[0]):
        ref, ref_d, ref_dd = PAPER_26.evaluate(t)
        e, e_d = zi[1] - ref, zi[3] - ref_d
        e_dd = dynamics.qacc(zi, c.tracking_torque(t, zi))[1] - ref_dd
        vdot = e_d * e_dd + 25 * e * e_d
        assert vdot == pytest.approx(-10 * e_d**2, rel=1e-9, abs=1e-9)


def test_rem_is_matlab_rem():
    assert rem(2 * math.pi - 0.01) == pytest.approx(2 * math.pi - 0.01)
    assert rem(2 * math.pi + 0.01) == pytest.approx(0.01)
    assert rem(-0.01) == pytest.approx(-0.01)
    assert rem(-2 * math.pi + 0.01) == pytest.approx(-2 * math.pi + 0.01)
    assert wrap_angle(2 * math.pi - 0.01) == pytest.approx(-0.01)


def test_switching_box_13_with_rem_and_wrap():
    a = PAPER_ALPHA
    rem_c, wrap_c = HybridController(switching="rem"), HybridController(switching="wrap")
    inside = [0.04, -2 * math.pi + 0.04, -0.09, 0.09]
    assert rem_c.in_switch_box(inside) and wrap_c.in_switch_box(inside)
    for i in range(4):
        z = list(inside)
        z[i] = (a[i] * 1.01) if i >= 2 else (z[i] + math.copysign(a[i], z[i] - (0 if i == 0 else -2 * math.pi)))
        assert not rem_c.in_switch_box(z) and not wrap_c.in_switch_box(z)
    # q1 just below 2 pi: rem(q1, 2 pi) ~ 2 pi is outside the paper's box, the wrapped error is inside
    near = [2 * math.pi - 0.01, -2 * math.pi, 0, 0]
    assert not rem_c.in_switch_box(near) and wrap_c.in_switch_box(near)
    above = [2 * math.pi + 0.01, -2 * math.pi, 0, 0]
    assert rem_c.in_switch_box(above) and wrap_c.in_switch_box(above)


def test_switch_is_latched_once_and_stabilizer_targets_the_nearest_upright():
    c = HybridController()
    far = np.array([math.pi, 0, 0, 0])
    assert c(0.0, far)[1] == 0 and c.switch is None
    z_in = np.array([0.01, -2 * math.pi + 0.02, 0.05, -0.05])
    tau, phase = c(3.0, z_in)
    assert phase == 1 and c.switch.time == 3.0 and c.switch.state == tuple(z_in)
    assert c(4.0, far) == (c.balancing_torque(far), 1)  # stays in balancing
    assert c.switch.time == 3.0  # logged once
    # error to the nearest upright (0, -2 pi): same torque as for the wrapped state
    assert tau == pytest.approx(-float(c.K @ np.array([0.01, 0.02, 0.05, -0.05])), rel=1e-12)
    c.reset()
    assert c.switch is None and c.phase == 0


@pytest.mark.parametrize("kw, match", [
    (dict(Kp=0), "Kp must be"), (dict(Kd=-1), "Kd must be"), (dict(Kp=float("nan")), "Kp must be"),
    (dict(alpha=(0.1, 0.1, 0.1)), "alpha must be 4"), (dict(alpha=(0.1, 0.1, 0.1, 0)), "alpha must be 4"),
    (dict(switching="modulo"), "switching must be one of"), (dict(poles=(-1, -1, -2, -3)), "distinct"),
    (dict(trajectory=(0.5, 9, 5)), "trajectory must be a Trajectory"),
])
def test_bad_controller_options(kw, match):
    with pytest.raises(ParameterError, match=match):
        HybridController(**kw)


def test_controller_is_a_plain_function_of_t_and_state():
    c = HybridController(Trajectory(0.5, 9, 5))
    tau, phase = c(0.0, (math.pi, 0.0, 0.0, 0.0))
    assert isinstance(tau, float) and phase == 0
    assert c.phases[phase] == "tracking"


def test_place_gain_verifies_any_single_input_pair():
    """place_gain places n poles of a single-input pair and refuses a wrong count; stabilizer_gain is it on (18)."""
    from acrobot_mj.arm import paper_model as dynamics
    from acrobot_mj.controllers.paper import place_gain

    A = np.array([[0.0, 1.0], [2.0, 0.0]])
    B = np.array([0.0, 1.0])
    K = place_gain(A, B, (-1.0, -2.0))
    assert np.allclose(np.sort(np.linalg.eigvals(A - np.outer(B, K)).real), [-2.0, -1.0], atol=1e-9)
    with pytest.raises(ParameterError, match="exactly 2 closed-loop poles"):
        place_gain(A, B, (-1.0, -2.0, -3.0))
    with pytest.raises(ParameterError, match="square A"):
        place_gain(np.ones((2, 3)), B, (-1.0, -2.0))
    with pytest.raises(ParameterError, match="finite"):
        place_gain(np.array([[np.nan, 1.0], [2.0, 0.0]]), B, (-1.0, -2.0))
    with pytest.raises(ParameterError, match="pole placement failed"):  # uncontrollable: B does not reach x1
        place_gain(np.diag([1.0, 2.0]), np.array([0.0, 1.0]), (-1.0, -2.0))
    from acrobot_mj.arm import dynamics as arm_dynamics
    from acrobot_mj.arm.builtin import ARMS

    assert np.array_equal(place_gain(*arm_dynamics.linearize(ARMS["paper"]), (-3, -4, -5, -6)), stabilizer_gain(PAPER))
    # the paper's closed-form (18) gives the same gain to round-off
    assert np.allclose(place_gain(*dynamics.linearize(PAPER), (-3, -4, -5, -6)), stabilizer_gain(PAPER), rtol=1e-12)


def test_an_arm_the_stabilizer_cannot_be_placed_for_is_named_without_blaming_the_poles():
    """With the default poles, an arm whose upright pole placement fails names the parameters that differ from
    (21), not the poles nobody chose."""
    weak = PAPER.replace(g=0.001)
    with pytest.raises(ParameterError) as info:
        stabilizer_gain(weak)
    msg = str(info.value)
    assert "g = 0.001" in msg and "(21) has g = 9.8" in msg and "choose poles" not in msg
    assert "\n" not in msg
    K = stabilizer_gain(PAPER)  # the paper's arm is unaffected
    np.testing.assert_allclose(K, PRINTED_K, atol=5e-5)
