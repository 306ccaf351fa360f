"""Watch a controller swing an arm up live, in MuJoCo's interactive viewer, in real time.

:func:`watch` opens ``mujoco.viewer.launch_passive`` on the arm's model and steps the closed loop itself, paced
to the wall clock (``speed`` simulated seconds per second), with the controller as MuJoCo's control callback of
this run's MjData only (:func:`acrobot_mj.sim.runner.bound`), called at every RK4 stage, through the same
binding :func:`acrobot_mj.sim.runner.simulate` uses (the compiled one for the paper's method), so a run
of ``duration`` seconds ends in the state ``simulate`` logs at that time. Keys (:data:`KEYS`): pause, restart
from the initial state, select a joint and push it (a torque pulse through ``qfrc_applied``). The overlay shows
the time, the phase, the motor torques and the selected joint.

Divergence (a MuJoCo warning, a non-finite state, or MuJoCo's silent reset to ``qpos = 0``, the upright target)
stops the run and is reported (:attr:`LiveReport.diverged`), with the last good state on screen.

The viewer needs a window: :func:`check_display` refuses, with a one-line :class:`~acrobot_mj.errors.RenderError`,
a missing display and an offscreen ``MUJOCO_GL``. This module imports ``mujoco`` (only the ``acrobot-mj view``
handler imports it; its keys and default push are :mod:`acrobot_mj.viz.live_keys`, re-exported here).
"""

from __future__ import annotations

import contextlib
import math
import os
import queue
import threading
import time as _time
from dataclasses import dataclass

import mujoco
import numpy as np

from acrobot_mj.errors import ParameterError, RenderError, positive_number
from acrobot_mj.arm.description import Arm
from acrobot_mj.controllers.planned import hanging_state
from acrobot_mj.controllers.protocol import as_controller, phases_of
from acrobot_mj.viz.gl import BACKENDS, DISABLED_VALUES, check_variable
from acrobot_mj.viz.live_keys import KEYS, PUSH_DURATION, PUSH_TORQUE
from acrobot_mj.arm.model import Handles, captured_mujoco_warnings, load
from acrobot_mj.sim import fastcb
from acrobot_mj.sim.runner import Binding, bound, divergence_reason

__all__ = ["KEYS", "PUSH_TORQUE", "PUSH_DURATION", "LiveReport", "LiveRun", "check_display", "watch"]

#: GLFW key codes (``glfw.KEY_*``) of the viewer's actions
_SPACE, _R, _BACKSPACE, _RIGHT, _LEFT, _DOWN, _UP = 32, 82, 259, 262, 263, 264, 265
_FRAME = 1.0 / 60.0  # wall time between viewer syncs [s]
_MAX_LAG = 0.25  # largest lag behind the wall clock [s of wall time] before the clock is reset (slower than real time)


@dataclass(frozen=True)
class LiveReport:
    """How a viewer run ended.

    Attributes:
      time: simulated time of the last run [s] (``steps * timestep``); steps: its physics steps;
      state: its final state z = (q, qdot) [rad, rad/s], q = 0 upright, angles not wrapped;
      phase: the controller's phase name at the last step; torque: the motor torques of the last step [N m];
      restarts, pushes: how often the run was restarted and a joint pushed;
      wall_time: wall-clock time of the last run [s], pauses excluded; diverged: None, or why the last run
      stopped (the message of a DivergenceError); arm: the arm's name.
    """

    time: float
    steps: int
    state: tuple
    phase: str
    torque: tuple
    restarts: int
    pushes: int
    wall_time: float
    diverged: str | None
    arm: str

    def as_dict(self) -> dict:
        return {"time": self.time, "steps": self.steps, "state": list(self.state), "phase": self.phase,
                "torque": list(self.torque), "restarts": self.restarts, "pushes": self.pushes,
                "wall_time": self.wall_time, "diverged": self.diverged, "arm": self.arm}


class LiveRun:
    """The closed loop of a viewer run, without the window: an arm's model and data, a controller bound to
    them, restart, pushes and divergence checks. :func:`watch` drives it; it works without a display.

    Args:
      controller: a :class:`~acrobot_mj.controllers.protocol.Controller` or a plain function.
      arm: the arm simulated (and the one the controller is designed for).
      initial_state: z at t = 0 (2n values) [rad, rad/s]; default hanging at rest.
      timestep: [s]; the integrator is RK4.
      push_torque, push_duration: the torque pulse of :meth:`push` [N m, s].
    """

    def __init__(self, controller, *, arm, initial_state=None, timestep: float = 1e-3,
                 push_torque: float = PUSH_TORQUE, push_duration: float = PUSH_DURATION):
        if not isinstance(arm, Arm):
            raise ParameterError("arm must be an Arm")
        self.controller = as_controller(controller, motors=len(arm.active))
        self.arm = arm
        self.phases = phases_of(self.controller)
        self.timestep = positive_number("timestep", timestep)
        self.push_torque = positive_number("push_torque", push_torque)
        self.push_steps = max(1, int(round(positive_number("push_duration", push_duration) / self.timestep)))
        z0 = hanging_state(arm) if initial_state is None else np.asarray(initial_state, dtype=float)
        if z0.shape != (2 * arm.n,) or not np.all(np.isfinite(z0)):
            raise ParameterError(f"initial_state must be {2 * arm.n} finite numbers (q, qdot), got {initial_state!r}")
        self.z0 = z0
        self.model = load(arm, timestep=self.timestep, integrator="RK4")
        self.data = mujoco.MjData(self.model)
        self.h = Handles.of(self.model, arm)
        self.joint = 0  # the joint that pushes act on (0-based)
        self.restarts = self.pushes = 0
        self._stack = contextlib.ExitStack()
        self._binding = None
        self._started = False

    # --- the run ---------------------------------------------------------------------------------------------

    def start(self, *, counted: bool = True) -> None:
        """(Re)start: the initial state at t = 0, the controller reset, a fresh binding installed. A restart
        adds one to :attr:`restarts` unless ``counted`` is False."""
        self._stack.close()
        if self._started and counted:
            self.restarts += 1
        self._started = True
        mujoco.mj_resetData(self.model, self.data)
        self.h.set_state(self.model, self.data, self.z0)
        self.controller.reset()
        if fastcb.supports(self.controller):
            binding = fastcb.CompiledBinding(self.model, self.data, self.controller, qpos=self.h.qpos,
                                             dof=self.h.dof, actuators=self.h.actuators, log_capacity=1)
        else:
            binding = Binding(self.model, self.data, self.controller, arm=self.arm)
        self._binding = self._stack.enter_context(bound(binding))
        self.steps = 0
        self.diverged = None
        self.last = (np.zeros(len(self.arm.active)), 0)  # torques [N m] and phase index of the last step
        self._push_left = 0
        self._good = (self.z0.copy(), 0.0)

    def close(self) -> None:
        """Remove the controller from MuJoCo's control callback (the previous callback is restored)."""
        self._stack.close()
        self._binding = None

    @property
    def time(self) -> float:
        """Simulated time since the start of the run [s]."""
        return self.steps * self.timestep

    def state(self) -> np.ndarray:
        """z = (q, qdot) [rad, rad/s] now."""
        return self.h.state(self.data)

    def push(self, sign: int) -> None:
        """Push the selected joint: ``sign * push_torque`` [N m] for ``push_duration`` (from the next step)."""
        self.data.qfrc_applied[:] = 0.0
        self.data.qfrc_applied[self.h.dof[self.joint]] = math.copysign(self.push_torque, sign)
        self._push_left = self.push_steps
        self.pushes += 1

    def select(self, delta: int) -> None:
        """Select the next (+1) or previous (-1) joint for :meth:`push`."""
        self.joint = (self.joint + delta) % self.arm.n

    def advance(self, steps: int) -> bool:
        """Step the closed loop ``steps`` physics steps (fewer if it diverges); returns False once it has diverged.

        A push ends exactly after its steps. Divergence is checked after every batch of steps, as the runners do;
        on divergence the controller is unbound and the last good state is put back (MuJoCo has reset it).
        """

        if self.diverged is not None:
            return False
        while steps > 0 and self.diverged is None:
            k = min(steps, self._push_left) if self._push_left else steps
            self._step(k)
            steps -= k
            if self._push_left:
                self._push_left -= k
                if self._push_left == 0:
                    self.data.qfrc_applied[:] = 0.0
            reason = divergence_reason(self.data, self.time, self.h)
            if reason is None and hasattr(self._binding, "stages") and self._binding.calls != self._binding.stages * self.steps:
                reason = (f"the callback ran {self._binding.calls} times in {self.steps} steps (expected"
                          f" {self._binding.stages * self.steps})")
            if reason is not None:
                z, t = self._good
                self.diverged = (f"simulation diverged between t = {t:.6g} s and {self.time:.6g} s: {reason}; state"
                                 f" at {t:.6g} s z = {z.tolist()}. Try a smaller timestep or check the controller's"
                                 " torque")
                self.close()
                self.data.qfrc_applied[:] = 0.0
                self.h.set_state(self.model, self.data, z, time=t)
                return False
            self._good = (self.state(), self.time)
        return True

    def _step(self, k: int) -> None:
        b = self._binding
        if hasattr(b, "stages"):  # compiled: k steps in C; the torques are in ctrl, the latched phase is synced
            mujoco.mj_step(self.model, self.data, nstep=k)
            b.sync()
            self.last = (self.data.ctrl[self.h.actuators].copy(), int(b.controller.switch is not None))
        else:
            if k > 1:
                mujoco.mj_step(self.model, self.data, nstep=k - 1)
            b.record = True
            mujoco.mj_step(self.model, self.data)
            tau, phase = b.recorded
            self.last = (np.asarray(tau, dtype=float).reshape(-1), int(phase))
        self.steps += k

    def phase_name(self) -> str:
        i = self.last[1]
        return self.phases[i] if 0 <= i < len(self.phases) else str(i)

    def status(self, *, paused: bool = False, speed: float = 1.0, lagging: bool = False) -> tuple[str, str]:
        """The overlay: (names, values), one line each."""
        tau = ", ".join(f"{x:+.3g}" for x in self.last[0])
        names = ["time", "phase", "torque", "push", "speed"]
        values = [f"{self.time:.3f} s", self.phase_name(), f"{tau} N m",
                  f"joint {self.joint + 1} ({self.push_torque:g} N m, {self.push_steps * self.timestep:g} s)",
                  f"{speed:g}x" + (" (slower: the loop cannot keep up)" if lagging else "")]
        if paused:
            names.append("PAUSED")
            values.append("space resumes")
        if self.diverged is not None:
            names.append("DIVERGED")
            values.append("R restarts")
        return "\n".join(names), "\n".join(values)

    def report(self, *, wall_time: float) -> LiveReport:
        return LiveReport(self.time, self.steps, tuple(float(x) for x in self.state()), self.phase_name(),
                          tuple(float(x) for x in self.last[0]), self.restarts, self.pushes, float(wall_time),
                          self.diverged, self.arm.name)


def check_display() -> None:
    """Refuse, with one line, what cannot open the viewer's window: an offscreen or disabled ``MUJOCO_GL``, no
    display, or a display where GLFW cannot make an OpenGL window. Imports no ``mujoco``.

    Raises:
      RenderError: the message says what is missing and what to do instead.
    """
    value = check_variable()
    if value in BACKENDS or value in DISABLED_VALUES:
        raise RenderError(f"MUJOCO_GL={value!r} selects offscreen or no rendering; the viewer opens a window: unset"
                          " MUJOCO_GL or set it to glfw (for a video without a display use `acrobot-mj render`)")
    hint = ("the viewer needs a display: run it on a desktop, over `ssh -X`, or under a virtual X server"
            " (`xvfb-run -a acrobot-mj view ...`); for a video without a display use `acrobot-mj render`")
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise RenderError(f"no display (DISPLAY is unset); {hint}")
    try:
        import glfw
    except ImportError as exc:  # pragma: no cover - glfw is a dependency of mujoco
        raise RenderError(f"the viewer needs the glfw package ({exc}); reinstall mujoco") from None
    errors: list = []
    previous = glfw.set_error_callback(lambda code, text: errors.append(
        text.decode(errors="replace") if isinstance(text, bytes) else str(text)))
    try:
        if not glfw.init():
            raise RenderError(f"cannot open the display ({'; '.join(errors) or 'GLFW cannot start'}); {hint}")
        glfw.window_hint(glfw.VISIBLE, glfw.FALSE)
        window = glfw.create_window(16, 16, "acrobot-mj", None, None)
        if not window:
            raise RenderError(f"cannot open an OpenGL window on this display ({'; '.join(errors) or 'unknown'});"
                              " install the OpenGL libraries (`apt-get install libgl1 libglx-mesa0"
                              f" libgl1-mesa-dri`), or {hint.split(': ', 1)[1]}")
        glfw.destroy_window(window)
        glfw.default_window_hints()
    finally:
        glfw.set_error_callback(previous)


def watch(controller, *, arm, initial_state=None, duration: float | None = None, timestep: float = 1e-3,
          speed: float = 1.0, push_torque: float = PUSH_TORQUE, push_duration: float = PUSH_DURATION,
          camera: bool = True, on_start=None) -> LiveReport:
    """Run ``controller`` on ``arm`` in MuJoCo's interactive viewer, paced to the wall clock, until the window is
    closed or, with ``duration``, for ``duration`` simulated seconds; then close the window.

    Args:
      controller, arm, initial_state, timestep, push_torque, push_duration: as :class:`LiveRun`.
      duration: simulated time of the run [s], a whole number of timesteps; None: until the window is closed.
        A run that diverges ends the run when ``duration`` is given, else it waits for a restart.
      speed: simulated seconds per wall-clock second (1 = real time).
      camera: start from the model's first camera (the videos' view); Esc frees it.
      on_start: called with no argument once the window is open (e.g. to print the key help).

    Returns the :class:`LiveReport` of the last run. Raises RenderError when the viewer cannot open
    (:func:`check_display`).
    """
    speed = positive_number("speed", speed)
    total = None
    if duration is not None:
        duration = positive_number("duration", duration)
        total = int(round(duration / timestep))
        if total < 1 or abs(total * timestep - duration) > 1e-9 * max(1.0, duration):
            raise ParameterError(f"duration ({duration} s) must be a whole, positive number of timesteps"
                                 f" ({timestep} s)")
    run = LiveRun(controller, arm=arm, initial_state=initial_state, timestep=timestep, push_torque=push_torque,
                  push_duration=push_duration)
    check_display()
    import mujoco.viewer  # GLFW's window: loaded by the viewer only


    keys: queue.SimpleQueue = queue.SimpleQueue()
    before = set(threading.enumerate())
    handle = mujoco.viewer.launch_passive(run.model, run.data, key_callback=keys.put, show_left_ui=False,
                                          show_right_ui=False)
    viewer_threads = set(threading.enumerate()) - before  # the viewer's render thread
    try:
        with captured_mujoco_warnings():
            if camera and run.model.ncam:
                with handle.lock():
                    handle.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
                    handle.cam.fixedcamid = 0
            run.start()
            if on_start is not None:
                on_start()
            paused, lagging = False, False
            wall = prev = _time.perf_counter()  # the clock's anchor: at wall time `wall` the run was at `anchor`
            anchor, wall_run = 0, 0.0  # ... steps; wall time of this run so far [s], pauses excluded
            # backspace is also the viewer's own reset key: it zeroes the data during a sync, which is detected
            # below; the key and the detected reset, whichever comes first, make one restart
            BOTH = 0.5  # [s] of wall time
            backspace_at = reset_at = -math.inf
            while handle.is_running():
                restart = False
                while not keys.empty():
                    key = keys.get()
                    if key == _SPACE:
                        paused = not paused
                    elif key == _R:
                        restart = True
                    elif key == _BACKSPACE:
                        backspace_at = _time.perf_counter()
                        restart = restart or backspace_at - reset_at > BOTH
                    elif key in (_UP, _DOWN):
                        run.select(+1 if key == _UP else -1)
                    elif key in (_RIGHT, _LEFT) and run.diverged is None:
                        run.push(+1 if key == _RIGHT else -1)
                now = _time.perf_counter()
                if restart:
                    run.start()
                    wall, anchor, wall_run, paused = now, 0, 0.0, False
                elif paused or run.diverged is not None:
                    wall, anchor = now, run.steps
                else:
                    wall_run += now - prev
                    due = anchor + int((now - wall) * speed / timestep + 1e-9)
                    lagging = due - run.steps > _MAX_LAG * speed / timestep
                    if lagging:  # the loop cannot keep up: the clock restarts here (slower than real time)
                        due = run.steps + int(_FRAME * speed / timestep) + 1
                        wall, anchor = now, due
                    if total is not None:
                        due = min(due, total)
                    run.advance(due - run.steps)
                prev = now
                _show(handle, run, paused, speed, lagging)
                if total is not None and (run.steps >= total or run.diverged is not None):
                    break
                if run.diverged is None and abs(run.data.time - run.time) > 1e-9 * max(1.0, run.time):
                    reset_at = _time.perf_counter()  # the viewer's own reset (backspace, its Reset button)
                    run.start(counted=reset_at - backspace_at > BOTH)
                    wall, anchor, wall_run = reset_at, 0, 0.0
                _time.sleep(max(0.0, _FRAME - (_time.perf_counter() - now)))
            return run.report(wall_time=wall_run)
    finally:
        run.close()
        handle.close()
        for thread in viewer_threads:  # let it finish before the interpreter exits: its last steps and GLFW's
            thread.join(timeout=10.0)  # atexit terminate must not overlap (a crash at exit)


def _show(handle, run: LiveRun, paused: bool, speed: float, lagging: bool) -> None:
    """Send the state and the overlay to the viewer."""
    names, values = run.status(paused=paused, speed=speed, lagging=lagging)
    handle.set_texts([(mujoco.mjtFontScale.mjFONTSCALE_150, mujoco.mjtGridPos.mjGRID_TOPLEFT, names, values)])
    handle.sync()
