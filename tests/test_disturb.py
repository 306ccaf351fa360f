"""The disturbance wrapper and the pulses do what they say, and are an exact passthrough at zero."""

import math

import numpy as np
import pytest

from acrobot_mj import ParameterError
from acrobot_mj.controllers.energy import SpongController
from acrobot_mj.controllers.paper import HybridController
from acrobot_mj.sim.disturb import Disturbed, GaussPulses, random_pulses
from acrobot_mj.sim.runner import simulate


class Recorder:
    """A controller that returns a fixed torque and records what it is shown."""

    phases = ("constant",)

    def __init__(self, tau=1.5):
        self.tau, self.seen = tau, []

    def reset(self):
        self.seen = []

    def __call__(self, t, z):
        self.seen.append((t, tuple(z)))
        return self.tau, 0


def _drive(wrapper, states, stages=4):
    """Call the wrapper like the runner: begin_step with the step's state, then `stages` calls."""
    out = []
    wrapper.reset()
    for i, z in enumerate(states):
        wrapper.begin_step(0.002 * i, z)
        out.append([wrapper(0.002 * i, z)[0] for _ in range(stages)])
    return np.array(out)


STATES = [(0.1 * i, -0.2 * i, 1.0 + i, 2.0 - i) for i in range(30)]


@pytest.mark.parametrize("controller", [HybridController(), SpongController()])
def test_zero_disturbance_equals_the_plain_run_exactly(controller):
    plain = simulate(controller, duration=2.0, timestep=2e-3, compiled=False)
    wrapped = simulate(Disturbed(controller, seed=1), duration=2.0, timestep=2e-3, compiled=False)
    np.testing.assert_array_equal(wrapped.log.z, plain.log.z)
    np.testing.assert_array_equal(wrapped.log.tau, plain.log.tau)
    np.testing.assert_array_equal(wrapped.log.phase, plain.log.phase)


def test_delay_shows_the_state_k_steps_old_and_the_initial_state_before():
    rec = Recorder()
    k = 3
    w = Disturbed(rec, delay_steps=k)
    _drive(w, STATES)
    seen = [z for _, z in rec.seen]
    for i in range(len(STATES)):
        expected = STATES[max(i - k, 0)]
        assert all(s == expected for s in seen[4 * i:4 * i + 4]), i


def test_velocity_noise_has_the_stated_spread_and_is_held_over_the_stages():
    rec = Recorder()
    sigma = 0.3
    w = Disturbed(rec, velocity_noise=sigma, seed=7)
    z = (0.1, 0.2, 0.5, -0.5)
    _drive(w, [z] * 4000)
    seen = np.array([s for _, s in rec.seen]).reshape(4000, 4, 4)
    assert np.all(seen == seen[:, :1, :])  # held over the 4 stage calls of a step
    noise = seen[:, 0, 2:] - np.array(z[2:])
    np.testing.assert_array_equal(seen[:, 0, :2], np.tile(z[:2], (4000, 1)))  # angles untouched
    assert abs(noise.mean()) < 4 * sigma / math.sqrt(8000)
    assert noise.std() == pytest.approx(sigma, rel=0.05)
    assert abs(np.corrcoef(noise[:, 0], noise[:, 1])[0, 1]) < 0.05  # independent per joint


def test_torque_noise_has_the_stated_spread():
    sigma = 2.0
    w = Disturbed(Recorder(tau=10.0), torque_noise=sigma, seed=3)
    taus = _drive(w, [STATES[0]] * 4000)
    assert np.all(taus == taus[:, :1])
    assert taus.mean() == pytest.approx(10.0, abs=4 * sigma / math.sqrt(4000))
    assert taus[:, 0].std() == pytest.approx(sigma, rel=0.05)


def test_noise_is_reproducible_by_seed_and_restarts_on_reset():
    a = _drive(Disturbed(Recorder(), torque_noise=1.0, seed=11), STATES)
    b = _drive(Disturbed(Recorder(), torque_noise=1.0, seed=11), STATES)
    c = _drive(Disturbed(Recorder(), torque_noise=1.0, seed=12), STATES)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize("k", [0.1, 0.5, 2.0])
def test_torque_response_is_the_first_order_recursion(k):
    w = Disturbed(Recorder(tau=4.0), responsiveness=k)
    taus = _drive(w, STATES[:10])[:, 0]
    expected, last = [], 0.0
    for _ in range(10):  # tau_i = tau_{i-1} + k (4 - tau_{i-1}), tau_{-1} = 0
        last = last + k * (4.0 - last)
        expected.append(last)
    np.testing.assert_allclose(taus, expected, rtol=1e-14)


def test_pulses_have_the_stated_size_width_and_joint():
    p = GaussPulses(centres=(2.0, 5.0), widths=(0.1, 0.05), amplitudes=(-7.0, 3.0), joints=(0, 1))
    assert p(2.0) == pytest.approx((-7.0, 0.0), abs=1e-12)
    assert p(5.0) == pytest.approx((0.0, 3.0), abs=1e-12)
    assert p(2.1)[0] == pytest.approx(-7.0 * math.exp(-0.5), rel=1e-12)  # one sigma off the centre
    assert p(0.0) == (0.0, 0.0)
    dt = 1e-4
    area = sum(p(x)[0] for x in np.arange(0.0, 10.0, dt)) * dt
    assert area == pytest.approx(-7.0 * 0.1 * math.sqrt(2 * math.pi), rel=1e-6)


def test_random_pulses_follow_the_double_pendulum_generator():
    rng = np.random.default_rng(5)
    for _ in range(200):
        p = random_pulses(rng, t_max=10.0, amplitude_range=(3.2, 32.0))
        a = np.abs(p.amplitudes)
        assert np.all((3.2 <= a) & (a <= 32.0))
        assert np.all((0.05 <= np.array(p.widths)) & (np.array(p.widths) <= 0.1))
        mu = np.sort(p.centres)
        assert mu[0] >= 1.0 and np.all(np.diff(mu) >= 1.0) and mu[-1] <= 10.0
        assert sorted(p.joints) == [0, 0, 0, 1, 1, 1]


def test_pulse_perturbation_enters_simulate_as_joint_torque():
    """A shoulder pulse on the arm hanging at rest: early on, q1dot equals the impulse / pivot inertia N11."""
    from acrobot_mj.arm import paper_model as dynamics
    from acrobot_mj.arm.params import PAPER

    p = GaussPulses(centres=(0.05,), widths=(0.01,), amplitudes=(50.0,), joints=(0,))
    zero = Recorder(tau=0.0)
    r = simulate(zero, duration=0.1, timestep=1e-4, perturbation=p, compiled=False)
    impulse = 50.0 * 0.01 * math.sqrt(2 * math.pi)
    n11, n12, n22 = dynamics.inertia_terms(0.0, dynamics.coefficients(PAPER))
    # generalized momentum of the shoulder, N11 q1dot + N12 q2dot, gains the impulse (gravity ~0 near hanging)
    z = r.log.z[-1]
    assert n11 * z[2] + n12 * z[3] == pytest.approx(impulse, rel=0.02)


def test_bad_options_are_refused_with_the_allowed_range():
    with pytest.raises(ParameterError, match="delay_steps must be an integer >= 0"):
        Disturbed(Recorder(), delay_steps=-1)
    with pytest.raises(ParameterError, match="velocity_noise must be a finite number >= 0"):
        Disturbed(Recorder(), velocity_noise=-0.1)
    with pytest.raises(ParameterError, match="responsiveness must be > 0"):
        Disturbed(Recorder(), responsiveness=0.0)


def test_a_one_motor_array_torque_is_disturbed_as_its_number_and_two_motors_are_refused():
    """Controllers may return a numpy scalar or a (1,) array: Disturbed applies the same number as for the float;
    a torque of two motors is refused in one line (the wrapper disturbs one motor)."""

    class Fixed:
        def __init__(self, tau):
            self.tau = tau

        def __call__(self, t, z):
            return self.tau, 0

        def reset(self):
            pass

    z = np.array([np.pi - 0.1, 0.1, 0.0, 0.0])
    as_float = Disturbed(Fixed(1.25), responsiveness=0.5, torque_limit=1.0)
    as_array = Disturbed(Fixed(np.array([1.25])), responsiveness=0.5, torque_limit=1.0)
    for w in (as_float, as_array):
        w.begin_step(0.0, z)
    first = as_array(0.0, z)
    assert first == as_float(0.0, z) and isinstance(first[0], float)
    two = Disturbed(Fixed(np.array([1.0, 2.0])))
    with pytest.raises(ParameterError, match="one motor"):
        two(0.0, z)
