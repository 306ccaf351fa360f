"""Disturbances for robustness studies: a controller wrapper (measurement delay and noise, torque lag and noise)
and random torque pulses, in the form of the double_pendulum project's simulator.

Followed source: dfki-ric-underactuated-lab/double_pendulum ``src/python/double_pendulum/simulation/simulation.py``
(``get_measurement``, ``get_real_applied_u``) and ``simulation/perturbations.py``
(``get_random_gauss_perturbation_array``); notes in ``docs/research/baselines.md`` section 2.2.

Control semantics. MuJoCo calls the controller at every RK4 stage (times t, t + h/2, t + h/2, t + h). The
runner calls :meth:`Disturbed.begin_step` once per physics step with the true state at the step start. Sampled
quantities (the noises) are drawn there, once per step, and held over the 4 stage calls of the step. The
delayed measurement is the state at the start of an earlier step, held over the stage calls. With every
disturbance at zero the wrapper passes every call through unchanged (a run then equals the plain run exactly).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from acrobot_mj.errors import ParameterError

__all__ = ["Disturbed", "GaussPulses", "random_pulses", "JointFriction"]


def _nonneg(name: str, value, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(f"{name} must be a real number >= 0 [{unit}], got {value!r}")
    value = float(value)
    if not math.isfinite(value) or value < 0:
        raise ParameterError(f"{name} must be a finite number >= 0 [{unit}], got {value!r}")
    return value


class Disturbed:
    """A controller of the common interface that wraps another and disturbs what it sees and what it applies.

    Args:
      controller: the wrapped controller ``controller(t, z) -> (tau, phase)`` with ``reset()``.
      delay_steps: measurement delay as a whole number of physics steps, >= 0. The controller sees, at every
        stage of step i, the true state at the start of step ``i - delay_steps`` (the initial state before
        the first ``delay_steps`` steps), like double_pendulum's ``delay_mode="posvel"``. Its clock ``t`` is
        not delayed.
      velocity_noise: standard deviation of Gaussian noise added to the measured q1dot and q2dot [rad/s].
      torque_noise: standard deviation of Gaussian noise added to the applied elbow torque [N m].
      responsiveness: k of the first-order torque response ``tau_applied = tau_last + k (tau - tau_last)``,
        where tau_last is the torque applied in the previous step (0 before the first) [-], > 0; 1 = ideal.
      seed: seed of the noise generator (``numpy.random.default_rng``); :meth:`reset` restarts it.
      torque_limit: the motor's limit [N m], > 0: the applied torque is clipped to +-limit; None: no limit.

    Order, as in double_pendulum's ``get_real_applied_u``: delay, then measurement noise, then the controller,
    then the torque response, then the torque noise, then the clip to the torque limit; the torque response's
    tau_last is the torque applied (clipped).
    """

    def __init__(self, controller, *, delay_steps: int = 0, velocity_noise: float = 0.0,
                 torque_noise: float = 0.0, responsiveness: float = 1.0, seed=None, torque_limit=None):
        if isinstance(delay_steps, bool) or not isinstance(delay_steps, (int, np.integer)) or delay_steps < 0:
            raise ParameterError(f"delay_steps must be an integer >= 0 (physics steps), got {delay_steps!r}")
        self.controller = controller
        self.delay_steps = int(delay_steps)
        self.velocity_noise = _nonneg("velocity_noise", velocity_noise, "rad/s")
        self.torque_noise = _nonneg("torque_noise", torque_noise, "N m")
        self.responsiveness = _nonneg("responsiveness", responsiveness, "-")
        if self.responsiveness == 0:
            raise ParameterError("responsiveness must be > 0 (1 = ideal torque response), got 0")
        self.torque_limit = None if torque_limit is None else _nonneg("torque_limit", torque_limit, "N m")
        if self.torque_limit == 0:
            raise ParameterError("torque_limit must be > 0 N m (None: no limit), got 0")
        self.seed = seed
        self.reset()

    # attributes of the wrapped controller the runner and the figures read
    @property
    def phases(self):
        return self.controller.phases

    @property
    def switch(self):
        return getattr(self.controller, "switch", None)

    @property
    def trajectory(self):
        return getattr(self.controller, "trajectory", None)

    @property
    def params(self):
        """The arm the wrapped controller is designed for (None if it does not say)."""
        return getattr(self.controller, "params", None)

    def reset(self) -> None:
        """Reset the wrapped controller, the noise generator, the delay buffer and the torque memory."""
        self.controller.reset()
        self._rng = np.random.default_rng(self.seed)
        self._history: list = []  # true states at the start of each step so far
        self._noise_v = (0.0, 0.0)
        self._noise_u = 0.0
        self._tau_last = 0.0  # torque applied in the previous step [N m]
        self._tau_step = None  # torque applied in the current step (its first stage)
        self._first = False

    def begin_step(self, t: float, z) -> None:
        """Once per physics step, with the true state z at the step start: buffer z, draw this step's noise."""
        if self._tau_step is not None:
            self._tau_last = self._tau_step
        if self.delay_steps:
            self._history.append(np.array(z, dtype=float))  # a copy: z is the caller's
            if len(self._history) > self.delay_steps + 1:
                del self._history[0]
        if self.velocity_noise:
            n = self._rng.normal(0.0, self.velocity_noise, 2)
            self._noise_v = (float(n[0]), float(n[1]))
        if self.torque_noise:
            self._noise_u = float(self._rng.normal(0.0, self.torque_noise))
        self._first = True
        begin = getattr(self.controller, "begin_step", None)
        if begin is not None:
            begin(t, self.measure(z))

    def measure(self, z):
        """What the controller sees for the true state z (delay, then velocity noise), a float array of 4 values."""
        if self.delay_steps:
            h = self._history
            z = (h[0] if len(h) <= self.delay_steps else h[-1 - self.delay_steps]).copy()
        if self.velocity_noise:
            z = np.array(z, dtype=float)
            z[2] += self._noise_v[0]
            z[3] += self._noise_v[1]
        return z

    def __call__(self, t: float, z) -> tuple[float, int]:
        tau, phase = self.controller(t, self.measure(z))
        if self.responsiveness != 1.0:
            tau = self._tau_last + self.responsiveness * (tau - self._tau_last)
        if self.torque_noise:
            tau = tau + self._noise_u
        if self.torque_limit is not None:
            tau = min(max(tau, -self.torque_limit), self.torque_limit)
        if self._first:
            self._tau_step = tau
            self._first = False
        return tau, phase


@dataclass(frozen=True)
class GaussPulses:
    """External joint torques made of Gaussian pulses ``a exp(-(t - mu)^2 / (2 sigma^2))``, summed per joint.

    Attributes:
      centres: pulse centres mu [s], shape (n,).
      widths: standard deviations sigma [s], > 0, shape (n,).
      amplitudes: signed peak torques a [N m], shape (n,).
      joints: joint of each pulse, 0 shoulder (passive) or 1 elbow, shape (n,).

    ``pulses(t) -> (f1, f2)`` [N m] is usable as the ``perturbation`` of :func:`acrobot_mj.sim.runner.simulate`
    (added to the joints as external torques, on top of the motor torque).
    """

    centres: tuple
    widths: tuple
    amplitudes: tuple
    joints: tuple

    def __call__(self, t: float) -> tuple[float, float]:
        f = [0.0, 0.0]
        for mu, s, a, j in zip(self.centres, self.widths, self.amplitudes, self.joints):
            x = (t - mu) / s
            if abs(x) < 12.0:  # exp(-72) ~ 5e-32: nothing below rounding further out
                f[j] += a * math.exp(-0.5 * x * x)
        return f[0], f[1]

    def as_dict(self) -> dict:
        return {"centres": list(self.centres), "widths": list(self.widths), "amplitudes": list(self.amplitudes),
                "joints": list(self.joints)}


def random_pulses(rng, *, t_max: float = 10.0, per_joint: int = 3, min_gap: float = 1.0,
                  width_range=(0.05, 0.1), amplitude_range=(0.5, 5.0)) -> GaussPulses:
    """Random pulses as double_pendulum's ``get_random_gauss_perturbation_array`` draws them.

    ``n = 2 per_joint`` centres: ``mu_0 = min_gap + U wiggle``, ``mu_i = mu_{i-1} + min_gap + U wiggle`` with
    ``wiggle = (t_max - (n + 1) min_gap) / n`` [s]; shuffled and dealt ``per_joint`` to each joint (both the
    passive shoulder and the elbow). Widths sigma ~ U(width_range) [s]; amplitudes with |a| ~ U(amplitude_range)
    [N m] and a random sign (theirs: ``a ~ U(-(max - min), max - min)``, then ``a += min sign(a)``).

    Args:
      rng: a ``numpy.random.Generator``.
    """
    n = 2 * per_joint
    wiggle = (t_max - (n + 1) * min_gap) / n
    if wiggle < 0:
        raise ParameterError(f"{n} pulses {min_gap} s apart do not fit into t_max = {t_max} s")
    mu = np.cumsum(min_gap + rng.uniform(0.0, 1.0, n) * wiggle)
    rng.shuffle(mu)
    lo, hi = float(amplitude_range[0]), float(amplitude_range[1])
    a = rng.uniform(-(hi - lo), hi - lo, n)
    a = a + lo * np.sign(a)
    sigma = rng.uniform(width_range[0], width_range[1], n)
    joints = tuple([0] * per_joint + [1] * per_joint)
    return GaussPulses(tuple(float(x) for x in mu), tuple(float(x) for x in sigma), tuple(float(x) for x in a),
                       joints)


@dataclass(frozen=True)
class JointFriction:
    """double_pendulum's joint friction law on one joint, as an external torque: ``-(b qdot + cf atan(100 qdot))``.

    Their plant (``model/plant.py``, ``coulomb_vector``) subtracts ``b_i qdot_i + cf_i arctan(100 qdot_i)`` from
    the joint torques; b [N m s/rad] and cf [N m] may be negative (an energy source), as their robustness benchmark
    sets them. Usable as the ``perturbation`` of :func:`acrobot_mj.sim.runner.simulate` (``needs_state``: called
    with the true state at every RK4 stage, as their friction enters their equations of motion).

    Attributes:
      joint: 0 shoulder or 1 elbow; damping: b [N m s/rad]; coulomb: cf [N m].
    """

    joint: int
    damping: float = 0.0
    coulomb: float = 0.0
    needs_state = True

    def __post_init__(self) -> None:
        if self.joint not in (0, 1):
            raise ParameterError(f"joint must be 0 (shoulder) or 1 (elbow), got {self.joint!r}")

    def __call__(self, t: float, z) -> tuple[float, float]:
        qd = z[2 + self.joint]
        f = -(self.damping * qd + self.coulomb * math.atan(100.0 * qd))
        return (f, 0.0) if self.joint == 0 else (0.0, f)
