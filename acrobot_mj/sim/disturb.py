"""Disturbances for robustness studies: a controller wrapper (measurement delay and noise, torque lag and noise)
and random torque pulses, in the form of the double_pendulum project's simulator.

Followed source: dfki-ric-underactuated-lab/double_pendulum ``src/python/double_pendulum/simulation/simulation.py``
(``get_measurement``, ``get_real_applied_u``) and ``simulation/perturbations.py``
(``get_random_gauss_perturbation_array``); notes in ``docs/research/baselines.md`` section 2.2.

Control semantics. Without a control period MuJoCo calls the controller at every RK4 stage (times t, t + h/2,
t + h/2, t + h); with one (``simulate(control_period=...)``) once per period, its torque held. The runner calls
:meth:`Disturbed.begin_step` once per physics step with the true state at the step start. Sampled quantities
(the noises) are drawn there, once per step, and held over the stage calls of the step. The delayed measurement
is the state at the start of an earlier step, held over the stage calls.

Two protocols (:data:`PROTOCOLS`):

* ``"acrobot-mj"``: noise is drawn only where its sigma is > 0 (two velocity values, one torque value per step),
  the torque response is skipped at k = 1; with every disturbance at zero the wrapper passes every call through
  unchanged (a run then equals the plain run exactly).
* ``"double_pendulum"``: their ``Simulator.controller_step`` exactly, for a controller called once per step:
  every step draws four measurement, two torque and four process-noise normals (``normal(x, sigmas)``, sigma 0
  where nothing is disturbed; their benchmark's process noise is always 0), and the response
  ``u_last + k (u - u_last)`` is computed at every k.

Their pulses (:func:`their_pulses`) are sampled on the step grid and held over each step, and act only where
their plant's input matrix does; the motor inertia of their plant is
:class:`MotorInertia`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from acrobot_mj._jit import jitable
from acrobot_mj.controllers.base import saturate
from acrobot_mj.errors import ParameterError

__all__ = ["PROTOCOLS", "Disturbed", "GaussPulses", "random_pulses", "PulseArray", "their_pulses", "JointFriction",
           "MotorInertia", "STATE_SIZE", "begin_step_kernel", "measure_kernel", "applied_kernel", "gauss_pulses_kernel",
           "held_column"]

#: the disturbance protocols of :class:`Disturbed` (the module docstring)
PROTOCOLS = ("acrobot-mj", "double_pendulum")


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
      protocol: ``"acrobot-mj"`` or ``"double_pendulum"`` (the module docstring): which random numbers a step
        draws and whether the response is computed at k = 1.

    Order, as in double_pendulum's ``get_real_applied_u``: delay, then measurement noise, then the controller,
    then the torque response, then the torque noise, then the clip to the torque limit; the torque response's
    tau_last is the torque applied (clipped).

    Attributes:
      state: float array of :data:`STATE_SIZE` (steps begun, tau_last, the step's applied torque, the step's
        noise; the slots ``STEPS`` ... ``NOISE_U``) and history: the delay buffer, (delay_steps + 1, 4), the
        state at the start of step i in row ``i % (delay_steps + 1)``. The kernels (:func:`begin_step_kernel`,
        :func:`measure_kernel`, :func:`applied_kernel`) compute on them, here and in the compiled callback of
        :mod:`acrobot_mj.sim.fastcb`, which updates them in place.
    """

    def __init__(self, controller, *, delay_steps: int = 0, velocity_noise: float = 0.0,
                 torque_noise: float = 0.0, responsiveness: float = 1.0, seed=None, torque_limit=None,
                 protocol: str = "acrobot-mj"):
        if protocol not in PROTOCOLS:
            raise ParameterError(f"unknown disturbance protocol {protocol!r}; allowed: {', '.join(PROTOCOLS)}")
        self.protocol = protocol
        self._theirs = protocol == "double_pendulum"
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
        self.history = np.zeros((self.delay_steps + 1, 4))  # ring buffer: the state at the start of step i in row
        # i % (delay_steps + 1)
        self.state = np.zeros(STATE_SIZE)  # steps begun, the torque memory, this step's noise (:data:`STATE_SIZE`)

    @property
    def respond(self) -> bool:
        """Whether the torque response is computed (k != 1, or always by their protocol)."""
        return self.responsiveness != 1.0 or self._theirs

    @property
    def noisy_velocity(self) -> bool:
        """Whether the measured velocities get this step's noise (sigma > 0, or always by their protocol)."""
        return bool(self.velocity_noise) or self._theirs

    @property
    def noisy_torque(self) -> bool:
        """Whether the applied torque gets this step's noise (sigma > 0, or always by their protocol)."""
        return bool(self.torque_noise) or self._theirs

    @property
    def limit(self) -> float:
        """The torque limit [N m], inf for none."""
        return math.inf if self.torque_limit is None else self.torque_limit

    def draw_noise(self, steps: int) -> np.ndarray:
        """The noise of the next ``steps`` physics steps, shape (steps, 3): q1dot, q2dot [rad/s] and torque [N m]
        noise, drawn from the wrapper's generator in the protocol's order (the module docstring): per step, by
        ``"acrobot-mj"``, two velocity normals if velocity_noise > 0, then one torque normal if torque_noise > 0;
        by ``"double_pendulum"``, their ``normal(0, (0, 0, v, v), 4)``, ``normal(0, (0, u), 2)`` and process noise
        ``normal(0, (0, 0, 0, 0), 4)``: ten normals (``normal(0, s) = 0 + s * standard_normal()``, as numpy
        computes it). The compiled callback draws a whole run at once, the Python path one step at a time."""
        out = np.zeros((steps, 3))
        v, u = self.velocity_noise, self.torque_noise
        if self._theirs:
            x = self._rng.standard_normal((steps, 10))
            out[:, 0:2] = 0.0 + v * x[:, 2:4]
            out[:, 2] = 0.0 + u * x[:, 5]
        else:
            cols = 2 * (v > 0) + (u > 0)
            if cols:
                x = self._rng.standard_normal((steps, cols))
                if v:
                    out[:, 0:2] = 0.0 + v * x[:, 0:2]
                if u:
                    out[:, 2] = 0.0 + u * x[:, cols - 1]
        return out

    def begin_step(self, t: float, z) -> None:
        """Once per physics step, with the true state z at the step start: buffer z, draw this step's noise."""
        begin_step_kernel(self.state, self.history, np.asarray(z, dtype=float), self.delay_steps,
                          self.draw_noise(1)[0])
        begin = getattr(self.controller, "begin_step", None)
        if begin is not None:
            begin(t, self.measure(z))

    def measure(self, z):
        """What the controller sees for the true state z (delay, then velocity noise), a float array of 4 values."""
        out = np.empty(4)
        measure_kernel(self.state, self.history, np.asarray(z, dtype=float), self.delay_steps, self.noisy_velocity,
                       out)
        return out

    def __call__(self, t: float, z) -> tuple[float, int]:
        tau, phase = self.controller(t, self.measure(z))
        if not isinstance(tau, float):  # a numpy scalar or a one-motor array, as controllers may return
            arr = np.asarray(tau, dtype=float)
            if arr.size != 1:
                raise ParameterError(f"Disturbed disturbs one motor's torque; the controller returned {arr.size}")
            tau = float(arr.reshape(-1)[0])
        return float(applied_kernel(self.state, tau, self.responsiveness, self.respond, self.noisy_torque,
                                    self.limit)), phase


#: :attr:`Disturbed.state`: physics steps begun, the torque applied in the previous step (tau_last [N m]), the
#: torque applied in the current step and whether there is one yet, whether the current step's first call is still
#: to come, and the current step's noise (q1dot, q2dot [rad/s], torque [N m])
(STEPS, TAU_LAST, TAU_STEP, HAS_TAU_STEP, FIRST, NOISE_V1, NOISE_V2, NOISE_U) = range(8)
STATE_SIZE = 8


@jitable
def begin_step_kernel(s, history, z, delay, noise):
    """:meth:`Disturbed.begin_step` on the state ``s`` and the delay buffer: the previous step's applied torque
    becomes tau_last, the true state z (4,) at the step start is buffered, ``noise`` (3,) is the step's."""
    if s[HAS_TAU_STEP] != 0.0:
        s[TAU_LAST] = s[TAU_STEP]
    if delay:
        row = int(s[STEPS]) % (delay + 1)
        for i in range(4):
            history[row, i] = z[i]
    s[NOISE_V1] = noise[0]
    s[NOISE_V2] = noise[1]
    s[NOISE_U] = noise[2]
    s[STEPS] = s[STEPS] + 1.0
    s[FIRST] = 1.0


@jitable
def measure_kernel(s, history, z, delay, noisy, out):
    """What the controller sees for the true state z (4,), into out (4,): with a delay of d steps the state at the
    start of step ``max(i - d, 0)`` in step i (the true z before any step began), then the velocity noise."""
    i = int(s[STEPS]) - 1
    if delay and i >= 0:
        row = max(i - delay, 0) % (delay + 1)
        for j in range(4):
            out[j] = history[row, j]
    else:
        for j in range(4):
            out[j] = z[j]
    if noisy:
        out[2] = out[2] + s[NOISE_V1]
        out[3] = out[3] + s[NOISE_V2]


@jitable
def applied_kernel(s, tau, k, respond, noisy, limit):
    """The applied torque [N m] for the controller's tau: the response ``tau_last + k (tau - tau_last)``, the
    torque noise, the clip to +-limit (in this order, as double_pendulum's ``get_real_applied_u``); the first call
    of a step records it as the step's applied torque (the next step's tau_last)."""
    if respond:
        tau = s[TAU_LAST] + k * (tau - s[TAU_LAST])
    if noisy:
        tau = tau + s[NOISE_U]
    tau = saturate(tau, limit)
    if s[FIRST] != 0.0:
        s[TAU_STEP] = tau
        s[HAS_TAU_STEP] = 1.0
        s[FIRST] = 0.0
    return tau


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
        gauss_pulses_kernel(t, self.centres, self.widths, self.amplitudes, self.joints, f)
        return f[0], f[1]

    def as_dict(self) -> dict:
        return {"centres": list(self.centres), "widths": list(self.widths), "amplitudes": list(self.amplitudes),
                "joints": list(self.joints)}


@jitable
def gauss_pulses_kernel(t, centres, widths, amplitudes, joints, f):
    """Add the Gaussian pulses ``a exp(-(t - mu)^2 / (2 sigma^2))`` at time t [s] to the joint torques f [N m]
    (pulse i on joint ``joints[i]``), in the pulses' order."""
    for i in range(len(centres)):
        x = (t - centres[i]) / widths[i]
        if abs(x) < 12.0:  # exp(-72) ~ 5e-32: nothing below rounding further out
            f[joints[i]] += amplitudes[i] * math.exp(-0.5 * x * x)


@jitable
def held_column(t, timestep, count):
    """The column of a pulse array sampled every ``timestep`` [s] that holds over the step starting at t [s]
    (their ``int(t / dt)``), or -1 past its ``count`` columns (zero torque)."""
    i = int(t / timestep)
    return i if i < count else -1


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


@dataclass(frozen=True, eq=False)
class PulseArray:
    """Joint torques sampled on the step grid and held over each step, as double_pendulum's simulator applies its
    ``perturbation_array``: in the step that starts at time t the value at index ``int(t / timestep)`` (their
    ``get_real_applied_u``), zero past the array's end.

    Attributes:
      values: torques [N m], shape (n joints, N); column i is the value at ``t_i = i timestep`` (their
        ``np.arange(0, t_max, dt)``), already multiplied by the plant's input matrix (zero rows where it acts not).
      timestep: their dt [s].
      centres, widths, amplitudes: the drawn pulses, shape (2, per joint) [s, s, N m], for the record.

    Usable as the ``perturbation`` of :func:`acrobot_mj.sim.runner.simulate` (``held``).
    """

    values: np.ndarray
    timestep: float
    centres: tuple = ()
    widths: tuple = ()
    amplitudes: tuple = ()
    held = True

    def __call__(self, t: float) -> np.ndarray:
        i = held_column(t, self.timestep, self.values.shape[1])
        return self.values[:, i] if i >= 0 else np.zeros(self.values.shape[0])

    def as_dict(self) -> dict:
        return {"centres": np.asarray(self.centres).tolist(), "widths": np.asarray(self.widths).tolist(),
                "amplitudes": np.asarray(self.amplitudes).tolist(), "timestep": self.timestep}


def their_pulses(rng, *, t_max: float = 10.0, timestep: float = 2e-3, per_joint: int = 3, min_gap: float = 1.0,
                 width_range=(0.05, 0.1), amplitude_range=(0.5, 5.0), acts=(False, True)) -> PulseArray:
    """Random pulses as double_pendulum's ``get_random_gauss_perturbation_array`` draws and samples them.

    Draws, in their order from ``rng`` (a ``numpy.random.Generator``): the ``n = 2 per_joint`` centres one by one
    (``mu_0 = min_gap + U wiggle``, ``mu_i = mu_{i-1} + min_gap + U wiggle``, ``wiggle = (t_max - (n + 1)
    min_gap) / n``), shuffled, reshaped (2, per_joint) (row j on joint j); widths ``min + U (max - min)``, shape
    (2, per_joint); amplitudes ``U(-(max - min), max - min)`` with ``min sign(a)`` added. Sampled as theirs:
    ``a exp(-(t - mu)^2 / (2 sigma^2))`` summed per joint at ``t = arange(0, t_max, timestep)``. ``acts``: the
    joints their plant's input matrix lets a torque act on (their acrobot benchmark, ``torque_limit = [0, 6]``,
    B = diag(0, 1): the elbow only); the rows of the others are zeroed.
    """
    n = 2 * per_joint
    wiggle = (t_max - (n + 1) * min_gap) / n
    if wiggle < 0:
        raise ParameterError(f"{n} pulses {min_gap} s apart do not fit into t_max = {t_max} s")
    mu = []
    for i in range(n):
        mu.append((min_gap if i == 0 else mu[-1] + min_gap) + rng.random() * wiggle)
    rng.shuffle(mu)
    mu = np.reshape(mu, (2, per_joint))
    lo_w, hi_w = float(width_range[0]), float(width_range[1])
    sigma = lo_w + rng.random((2, per_joint)) * (hi_w - lo_w)
    lo, hi = float(amplitude_range[0]), float(amplitude_range[1])
    a = rng.uniform(-(hi - lo), hi - lo, size=(2, per_joint))
    a += lo * np.sign(a)
    t = np.arange(0, t_max, timestep)
    values = np.zeros((2, t.size))
    for j in range(2):
        if acts[j]:
            values[j] = np.sum([a[j, i] * np.exp(-np.power(t - mu[j, i], 2.0) / (2 * sigma[j, i] ** 2.0))
                                for i in range(per_joint)], axis=0)
    return PulseArray(values, float(timestep), tuple(map(tuple, mu)), tuple(map(tuple, sigma)), tuple(map(tuple, a)))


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


@dataclass(frozen=True)
class MotorInertia:
    """double_pendulum's motor inertia on a two-link arm: their mass matrix's ``Ir [[gr^2 + 1, -gr], [-gr, gr^2]]``
    (``model/plant.py``, ``mass_matrix``), as generalized forces MuJoCo adds.

    MuJoCo solves ``M qdd = F`` (M its mass matrix, F the sum of its actuator, passive, bias and applied forces);
    with the force ``x = -D (M + D)^-1 F`` added (D the matrix above) it gives ``qdd = (M + D)^-1 F``, their
    equations exactly (to rounding): the kinetic energy of a rotor of inertia Ir turning at ``gr q1dot`` and one
    turning at ``q1dot - gr q2dot``. Usable as a ``perturbation`` of :func:`acrobot_mj.sim.runner.simulate`
    (``needs_data``; list it after the other perturbations of a run, whose forces F includes).

    Attributes:
      inertia: Ir [kg m^2], >= 0; gear_ratio: gr [-].
    """

    inertia: float
    gear_ratio: float = 6.0
    needs_data = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.inertia) and self.inertia >= 0 and math.isfinite(self.gear_ratio)):
            raise ParameterError(f"motor inertia must be a finite number >= 0 [kg m^2] and the gear ratio finite,"
                                 f" got Ir = {self.inertia!r}, gr = {self.gear_ratio!r}")

    def matrix(self) -> np.ndarray:
        """D = Ir [[gr^2 + 1, -gr], [-gr, gr^2]] [kg m^2]."""
        g, r = self.gear_ratio, self.inertia
        return r * np.array([[g * g + 1.0, -g], [-g, g * g]])

    def __call__(self, model, data, dof) -> np.ndarray:
        import mujoco  # reason: CLI parsers import this module; mujoco loads with a run, after MUJOCO_GL is set

        mujoco.mj_fwdActuation(model, data)  # the actuator forces of the controls just written
        full = np.empty((model.nv, model.nv))
        mujoco.mj_fullM(model, data, full)
        m = full[np.ix_(dof, dof)]
        f = (data.qfrc_actuator + data.qfrc_passive - data.qfrc_bias + data.qfrc_applied)[dof]
        d = self.matrix()
        return -d @ np.linalg.solve(m + d, f)
