"""A Gymnasium environment of any arm: ``acrobot_mj/VerticalAcrobot-v0`` (install the ``gym`` extra).

``import acrobot_mj.gym`` registers it, then ``gymnasium.make("acrobot_mj/VerticalAcrobot-v0", arm=...)``; or,
with no import, ``gymnasium.make("acrobot_mj.gym:acrobot_mj/VerticalAcrobot-v0")`` (Gymnasium 1.x imports the
module named before the colon; it has no plugin entry points). Registered with ``max_episode_steps=1000``: 10 s
at the default ``frame_skip`` of 10 steps of 1 ms; pass ``max_episode_steps=`` to ``gymnasium.make`` with another
``frame_skip``, since Gymnasium's ``TimeLimit`` counts steps (it then sets ``truncated``).

The physics is the package's MuJoCo model of the arm (:func:`acrobot_mj.arm.model.load`, RK4, 1 ms); one env
step holds the action for ``frame_skip`` MuJoCo steps. Conventions (the paper's, :mod:`acrobot_mj.controllers.protocol`):
``q = 0`` is the upright position, q_1 is link 1's angle from the upward vertical, q_j (j > 1) link j's angle
relative to link j - 1, angles grow counterclockwise seen from the camera; the arm hangs at ``q = (pi, 0, ...)``.

* **action**: the torques of the active joints [N m], in joint order, a float64 Box of shape (nu,) bounded by
  each motor's ``torque_limit`` (:class:`~acrobot_mj.arm.description.Link`), or by ``torque_bound`` (default
  :data:`TORQUE_BOUND` = 1000 N m, above the paper's peak of about 282 N m) where the arm sets none; actions
  outside the Box are clipped to it. For learning, rescale with ``gymnasium.wrappers.RescaleAction(env, -1, 1)``.
  An action that is not real numbers (a string, complex numbers, None) raises :class:`SpaceTypeError` (a
  ``TypeError``), one of another size or not finite a :class:`~acrobot_mj.errors.ParameterError` (a ``ValueError``).
* **observation**: float64, 3n values ``(cos q_1, sin q_1, ..., cos q_n, sin q_n, qdot_1, ..., qdot_n)``
  [-, rad/s]; the rates are bounded by ``max_speed`` (default :data:`MAX_SPEED` = 100 rad/s).
* **info**: ``state`` = z = (q, qdot), unwrapped [rad, rad/s] (the input of a
  :class:`~acrobot_mj.controllers.protocol.Controller`), ``time`` [s] since the reset, ``torque`` the torques
  applied in the step [N m] (after clipping), ``tip_height`` [m] above the shoulder; ``termination`` (a
  reason) when the episode ends in failure.
* **reward** after each step: ``-(sum wrap(q_i)^2 + 0.1 sum qdot_i^2 + 0.001 sum (tau_k / bound_k)^2)`` of the
  state reached and the torque applied (Pendulum-v1's weights; wrap into [-pi, pi)); 0 only upright at rest
  with no torque. Each step's reward is at least ``-max_step_cost`` (attribute).
* **terminated** when a rate exceeds ``max_speed`` or MuJoCo diverges (a warning, a non-finite state, or
  MuJoCo's silent reset of ``qpos`` to 0, which is the upright and must not count as success). The state is
  then put back to the one before the step, and the reward is ``-max_step_cost * 1000``: worse than any whole
  registered episode, so ending early never pays.
* **reset**: seeded, near hanging: ``z = (pi, 0, ..., 0) + U(-reset_noise, reset_noise)`` elementwise (default
  0.01 rad, rad/s), or exactly ``options["initial_state"]``, the only option (options that are not a dict raise
  :class:`SpaceTypeError`, another key or a bad state a ``ParameterError``).
* **copies**: ``pickle`` and ``copy.deepcopy`` copy an env whole (the MuJoCo state, the random generator, the step
  count, the render trail), so a copy given the same actions continues the original's trajectory bit for bit;
  the renderer is not copied, a copy makes its own when it first renders.
* **the paper's controller as a policy**: ``c = build("paper")`` (:func:`acrobot_mj.studies.spec.build`),
  ``c.reset()``, then ``action = c(info["time"], info["state"])[0]`` at every step. With ``frame_skip=1`` it
  swings the paper's arm up and balances it; held for the default 10 ms it does not balance within 8 s. The
  runner (:func:`~acrobot_mj.sim.runner.simulate`) calls a controller at every RK4 stage, the env once per step,
  so their closed loops differ slightly; with ``integrator="Euler"`` (one call per step) they are the same.
* **render** (``render_mode="rgb_array"``): the current state drawn by the renderer of the package's MP4s
  (:class:`~acrobot_mj.viz.frames.FrameRenderer`: side camera, the videos' scene, the tip's fading trail, time
  and torque), 640 x 480. It needs an offscreen OpenGL backend, chosen before ``mujoco`` is first imported, since
  MuJoCo reads ``MUJOCO_GL`` then. So the first env of a process chooses one, whatever its ``render_mode``, as an
  env made later may render (``check_env`` makes one): :func:`acrobot_mj.viz.gl.ensure_backend`, a probe in a
  subprocess of a second or two (this module imports ``mujoco`` only inside the env). A set ``MUJOCO_GL`` is
  respected; if ``mujoco`` was imported first, rendering needs a display or ``MUJOCO_GL``. Without a working
  backend the envs that do not render work, and one that renders raises :class:`~acrobot_mj.errors.RenderError`
  saying what to install.

Gymnasium's ``Acrobot-v1`` differs: its angles are measured from hanging down (theta = 0 hangs; ours q = 0
stands upright), its action is one of three elbow torques {-1, 0, +1} N m (ours: continuous torques on the
active joints of any arm), its observation is float32 with rates clipped to 4 pi and 9 pi rad/s, and its
reward is -1 per step until the tip rises one link length above the shoulder, which ends the episode (ours
rewards closeness to the upright at rest and never ends on success).
"""

from __future__ import annotations

import math
import sys
from collections import deque
from collections.abc import Mapping

import gymnasium
import numpy as np

from acrobot_mj.arm.builtin import DEFAULT, arm_from
from acrobot_mj.errors import AcrobotError, ParameterError, RenderError, positive_number
from acrobot_mj.controllers.base import wrap_angle
from acrobot_mj.controllers.planned import hanging_state
from acrobot_mj.sim.logfile import SimLog, log_columns
from acrobot_mj.viz.gl import check_variable, ensure_backend, require_rendering
from acrobot_mj.viz.frames import FrameRenderer
from acrobot_mj.viz.options import TRAIL

__all__ = ["ENV_ID", "TORQUE_BOUND", "MAX_SPEED", "RESET_NOISE", "FRAME_SKIP", "MAX_EPISODE_STEPS",
           "REWARD_WEIGHTS", "SpaceTypeError", "VerticalAcrobotEnv"]

ENV_ID = "acrobot_mj/VerticalAcrobot-v0"
TORQUE_BOUND = 1000.0  #: action bound [N m] of a motor whose link sets no torque_limit
MAX_SPEED = 100.0  #: largest |joint rate| [rad/s] before the episode ends (the paper's swing-up peaks at 30)
RESET_NOISE = 0.01  #: half-width of the uniform reset offset of every angle [rad] and rate [rad/s]
FRAME_SKIP = 10  #: MuJoCo steps per env step
MAX_EPISODE_STEPS = 1000  #: env steps per episode of the registered env (10 s at the defaults)
REWARD_WEIGHTS = (1.0, 0.1, 0.001)  #: weights of the squared wrapped angles, rates and normalized torques
_OPTIONS = ("initial_state",)  #: the keys ``reset(options=...)`` takes
_NO_BACKEND: list = []  # why no offscreen backend could be chosen before mujoco's first import, if none could


class SpaceTypeError(AcrobotError, TypeError):
    """An action that is not real numbers, or reset options that are not a dict."""


def _choose_backend() -> None:
    """Choose the offscreen OpenGL backend (:func:`acrobot_mj.viz.gl.ensure_backend`) while MuJoCo, which reads
    ``MUJOCO_GL`` at its first import, is not imported yet and ``MUJOCO_GL`` is unset: an env made later in the
    process may render. A failure is kept for the first env that renders; the others do not need a backend."""
    if "mujoco" in sys.modules or check_variable():
        return
    try:
        ensure_backend()
    except RenderError as exc:
        _NO_BACKEND.append(str(exc))


def _real_numbers(value) -> np.ndarray | None:
    """``value`` as a float array if it holds only real numbers (int or float), else None; a ragged sequence
    gives an empty array."""
    try:
        a = np.asarray(value)
    except ValueError:  # ragged: not an array of any shape
        return np.empty(0)
    return a.astype(float) if a.dtype.kind in "iuf" else None


class VerticalAcrobotEnv(gymnasium.Env):
    """An underactuated planar arm to swing up and balance at ``q = 0`` (q = 0 upright, the paper's convention).

    Action: the active joints' torques [N m] within the arm's limits (or ``torque_bound``). Observation:
    ``(cos q_1, sin q_1, ..., cos q_n, sin q_n, qdot)`` [-, rad/s]; ``info["state"]`` and ``info["time"]`` give
    the unwrapped z [rad, rad/s] and t [s] a :class:`~acrobot_mj.controllers.protocol.Controller` takes. Reward:
    ``-(|wrap(q)|^2 + 0.1 |qdot|^2 + 0.001 |tau / bound|^2)``. Terminated on MuJoCo's divergence or a rate beyond
    ``max_speed``. Unlike Gymnasium's ``Acrobot-v1``: q = 0 is upright, not hanging, and the torques are
    continuous. Details in the module doc.

    Args:
      arm: an :class:`~acrobot_mj.arm.description.Arm`, a built-in arm name (default ``"paper"``) or the path
        of an arm's ``.toml`` file (:func:`acrobot_mj.arm.builtin.arm_from`).
      render_mode: None or ``"rgb_array"``.
      frame_skip: MuJoCo steps per env step (int >= 1); the env step lasts ``dt = frame_skip * timestep`` [s].
      timestep: MuJoCo's timestep [s]; integrator: a MuJoCo integrator name.
      torque_bound: action bound [N m] of motors without a ``torque_limit``.
      max_speed: largest |qdot_i| [rad/s]: the observation's bound; beyond it the episode terminates.
      reset_noise: half-width of the uniform offset from hanging at reset [rad, rad/s], >= 0.
      width, height: rendered frame size [pixels].

    Attributes:
      arm, dt [s], torque_limits (nu,) [N m], max_step_cost: the largest cost (negative reward) of one step.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100.0}

    def __init__(self, arm=DEFAULT, *, render_mode: str | None = None, frame_skip: int = FRAME_SKIP,
                 timestep: float = 1e-3, integrator: str = "RK4", torque_bound: float = TORQUE_BOUND,
                 max_speed: float = MAX_SPEED, reset_noise: float = RESET_NOISE, width: int = 640,
                 height: int = 480):
        if render_mode not in (None, "rgb_array"):
            raise ParameterError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if isinstance(frame_skip, bool) or not isinstance(frame_skip, (int, np.integer)) or frame_skip < 1:
            raise ParameterError(f"frame_skip must be an integer >= 1, got {frame_skip!r}")
        if isinstance(reset_noise, bool) or not isinstance(reset_noise, (int, float)) \
                or not 0 <= reset_noise < math.inf:
            raise ParameterError(f"reset_noise must be a finite number >= 0 [rad, rad/s], got {reset_noise!r}")
        self.arm = arm_from(arm)
        self.render_mode = render_mode
        _choose_backend()
        if render_mode is not None:
            if _NO_BACKEND:
                raise RenderError(_NO_BACKEND[0])
            require_rendering()
        import mujoco

        from acrobot_mj.arm.model import Handles, load  # MUJOCO_GL: mujoco loads when the scene is made, after the OpenGL backend is chosen

        self.frame_skip, self.timestep = int(frame_skip), positive_number("timestep", timestep)
        self.dt = self.frame_skip * self.timestep
        self.max_speed, self.reset_noise = positive_number("max_speed", max_speed), float(reset_noise)
        bound = positive_number("torque_bound", torque_bound)
        self.torque_limits = np.array([self.arm.links[j].torque_limit or bound for j in self.arm.active])
        self.model = load(self.arm, timestep=self.timestep, integrator=integrator)
        self.data = mujoco.MjData(self.model)
        self._h = Handles.of(self.model, self.arm)
        self._hanging = hanging_state(self.arm)
        n, nu = self.arm.n, len(self.arm.active)
        w_q, w_v, w_u = REWARD_WEIGHTS
        self.max_step_cost = w_q * n * math.pi ** 2 + w_v * n * self.max_speed ** 2 + w_u * nu
        self.action_space = gymnasium.spaces.Box(-self.torque_limits, self.torque_limits, dtype=np.float64)
        high = np.concatenate([np.ones(2 * n), np.full(n, self.max_speed)])
        self.observation_space = gymnasium.spaces.Box(-high, high, dtype=np.float64)
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.dt}
        self.width, self.height = width, height
        self._renderer = None
        self._steps = 0
        self._history: deque = deque()  # (t, z, tau) of the last TRAIL seconds, for render()
        self._h.set_state(self.model, self.data, self._hanging)

    def __getstate__(self) -> dict:
        """Everything but the renderer (an OpenGL context): a copy makes its own when it first renders."""
        return {**self.__dict__, "_renderer": None}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.model = self.data.model  # one MjModel, the one the copied MjData was made for, as in the original

    # --- the state -----------------------------------------------------------------------------------------

    def _observation(self, z: np.ndarray) -> np.ndarray:
        n = self.arm.n
        obs = np.empty(3 * n)
        obs[0:2 * n:2], obs[1:2 * n:2], obs[2 * n:] = np.cos(z[:n]), np.sin(z[:n]), z[n:]
        return obs

    def _info(self, z: np.ndarray, tau: np.ndarray) -> dict:
        return {"state": z.copy(), "time": float(self.data.time), "torque": tau.copy(),
                "tip_height": float(self.data.site_xpos[self._h.tip][2])}

    def _remember(self, z: np.ndarray, tau: np.ndarray) -> None:
        self._history.append((float(self.data.time), z.copy(), tau.copy()))
        while self._history and self._history[0][0] < self.data.time - TRAIL - 1e-9:
            self._history.popleft()

    # --- the Gymnasium API ---------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start near hanging (module doc); ``options={"initial_state": z}`` starts at z [rad, rad/s] instead."""
        import mujoco

        if options is not None and not isinstance(options, Mapping):
            raise SpaceTypeError(f"options must be None or a dict with the key 'initial_state', got {options!r}")
        unknown = [key for key in options or {} if key not in _OPTIONS]
        if unknown:
            raise ParameterError(f"unknown option {', '.join(map(repr, unknown))}; the only option is 'initial_state'")
        super().reset(seed=seed)
        n = self.arm.n
        given = (options or {}).get("initial_state")
        if given is None:
            z0 = self._hanging + self.np_random.uniform(-self.reset_noise, self.reset_noise, size=2 * n)
        else:
            z0 = _real_numbers(given)
            if (z0 is None or z0.shape != (2 * n,) or not np.all(np.isfinite(z0))
                    or np.any(np.abs(z0[n:]) > self.max_speed)):
                raise ParameterError(f"initial_state must be {2 * n} finite numbers (q, qdot) [rad, rad/s],"
                                     f" rates within max_speed = {self.max_speed:g} rad/s, got {given!r}")
        mujoco.mj_resetData(self.model, self.data)  # also clears MuJoCo's warning counters
        self._h.set_state(self.model, self.data, z0)
        self._steps = 0
        z, tau = self._h.state(self.data), np.zeros(len(self.arm.active))
        self._history.clear()
        self._remember(z, tau)
        return self._observation(z), self._info(z, tau)

    def step(self, action):
        """Hold the torques ``action`` [N m] (clipped to the Box) for ``frame_skip`` MuJoCo steps."""
        import mujoco

        from acrobot_mj.arm.model import captured_mujoco_warnings  # MUJOCO_GL: mujoco loads when the scene is made, after the OpenGL backend is chosen
        from acrobot_mj.sim.runner import divergence_reason  # MUJOCO_GL: mujoco loads when the scene is made, after the OpenGL backend is chosen

        nu, n = len(self.arm.active), self.arm.n
        a = _real_numbers(action)
        if a is None:
            raise SpaceTypeError("action must be real numbers (int or float), one torque [N m] per active joint"
                                 f" ({nu} in all), got {action!r}")
        a = a.reshape(-1)
        if a.shape != (nu,) or not np.all(np.isfinite(a)):
            raise ParameterError(f"action must be {nu} finite torques [N m] (one per active joint), got {action!r}")
        tau = np.clip(a, -self.torque_limits, self.torque_limits)
        before, t_before = self._h.state(self.data), float(self.data.time)
        self.data.ctrl[self._h.actuators] = tau
        with captured_mujoco_warnings():
            mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)
            self._steps += 1
            reason = divergence_reason(self.data, self._steps * self.dt, self._h)
        z = self._h.state(self.data)
        if reason is None and np.any(np.abs(z[n:]) > self.max_speed):
            reason = f"a joint rate exceeds max_speed = {self.max_speed:g} rad/s: qdot = {z[n:].tolist()}"
        if reason is not None:
            mujoco.mj_resetData(self.model, self.data)
            self._h.set_state(self.model, self.data, before, time=t_before)
            self._steps -= 1
            info = {**self._info(before, tau), "termination": reason}
            return self._observation(before), -self.max_step_cost * MAX_EPISODE_STEPS, True, False, info
        w_q, w_v, w_u = REWARD_WEIGHTS
        cost = (w_q * float(np.sum(wrap_angle(z[:n]) ** 2)) + w_v * float(np.sum(z[n:] ** 2))
                + w_u * float(np.sum((tau / self.torque_limits) ** 2)))
        self._remember(z, tau)
        mujoco.mj_kinematics(self.model, self.data)  # mj_step leaves the positions of its last stage start
        return self._observation(z), -cost, False, False, self._info(z, tau)

    def render(self):
        """The current state as a (height, width, 3) uint8 RGB frame (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array":
            return None
        t = np.array([h[0] for h in self._history])
        z = np.array([h[1] for h in self._history])
        tau = np.array([h[2] for h in self._history])
        nu = tau.shape[1]
        log = SimLog(t, z, tau, np.zeros(len(t), dtype=int), np.full((len(t), nu, 3), np.nan), ("policy",),
                     log_columns(self.arm.n, self.arm.active, commanded=False))
        if self._renderer is None:
            self._renderer = FrameRenderer(log, width=self.width, height=self.height, arm=self.arm)
        self._renderer.set_log(log, peak_torque=float(np.max(self.torque_limits)))
        return self._renderer.render(float(t[-1]))

    def close(self) -> None:
        """Free the renderer's OpenGL context (idempotent)."""
        renderer, self._renderer = self._renderer, None
        if renderer is not None:
            renderer.close()


if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="acrobot_mj.gym:VerticalAcrobotEnv",
                       max_episode_steps=MAX_EPISODE_STEPS)
