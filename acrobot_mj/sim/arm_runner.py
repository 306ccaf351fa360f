"""Run a controller on any arm (:class:`~acrobot_mj.arm.description.Arm`) in MuJoCo and log every step.

The n-link counterpart of :func:`acrobot_mj.sim.runner.simulate`, with the same guarantees: the controller is
MuJoCo's control callback for this run's MjData only (:func:`acrobot_mj.sim.runner.bound`), called at every RK4
stage; divergence (a MuJoCo warning, non-finite state, or MuJoCo's silent reset to ``qpos = 0``, which is the
upright target) raises :class:`~acrobot_mj.errors.DivergenceError`. A
:class:`~acrobot_mj.controllers.planned.PlannedController` runs as a compiled C callback
(:class:`~acrobot_mj.sim.fastcb.CompiledBinding`) unless ``compiled=False``; both paths log the same numbers.

Controllers: ``controller(t, z) -> (tau, phase)`` with ``reset()``; z = (q, qdot) of length 2n [rad, rad/s],
tau the nu torques of the active joints [N m] (a scalar is accepted for nu = 1).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from acrobot_mj.arm.description import Arm
from acrobot_mj.arm.mjcf import names
from acrobot_mj.arm.model import captured_mujoco_warnings, load_arm
from acrobot_mj.controllers.paper import wrap_angle
from acrobot_mj.errors import ParameterError, positive_number
from acrobot_mj.sim.actuation import applied_torque
from acrobot_mj.sim.logfile import arm_columns, build, command_columns, read_log, run_metadata, save_log
from acrobot_mj.sim.runner import BALANCE_TOL, MAX_STEPS, divergence_error, divergence_reason, bound, step_compiled
import acrobot_mj.sim.fastcb as fastcb
from acrobot_mj.controllers.planned import hanging_state, Plan
from acrobot_mj.controllers.protocol import as_controller, phases_of

__all__ = ["ArmHandles", "ArmBinding", "ArmLog", "ArmSummary", "ArmResult", "simulate_arm", "column_names"]


@dataclass(frozen=True)
class ArmHandles:
    """Model addresses of an arm's joints (qpos, dof) and motors (actuator ids, in ``arm.active`` order)."""

    qpos: np.ndarray
    dof: np.ndarray
    actuators: np.ndarray
    tip: int

    @classmethod
    def of(cls, model: mujoco.MjModel, arm: Arm) -> "ArmHandles":
        nm = names(arm)
        jnts = [model.joint(j) for j in nm.joints]
        return cls(qpos=np.array([int(j.qposadr[0]) for j in jnts]), dof=np.array([int(j.dofadr[0]) for j in jnts]),
                   actuators=np.array([int(model.actuator(m).id) for m in nm.motors]), tip=int(model.site(nm.tip).id))

    def state(self, data: mujoco.MjData) -> np.ndarray:
        """``z = (q, qdot)`` [rad, rad/s] of ``data``."""
        return np.concatenate([data.qpos[self.qpos], data.qvel[self.dof]])

    def set_state(self, model: mujoco.MjModel, data: mujoco.MjData, z, *, time: float = 0.0) -> None:
        """Set ``qpos, qvel`` from z and the time [s], and run ``mj_forward``."""
        n = self.qpos.shape[0]
        data.qpos[self.qpos], data.qvel[self.dof], data.time = z[:n], z[n:], time
        mujoco.mj_forward(model, data)


class ArmBinding:
    """A Python controller bound to one (MjModel, MjData) of an arm (for :func:`acrobot_mj.sim.runner.bound`)."""

    def __init__(self, model, data, controller, handles: ArmHandles):
        self.model, self.data, self.controller, self.h = model, data, controller, handles
        self.calls = 0
        self.pending = None
        self.record = False
        self.recorded = (None, 0)

    def __call__(self, model, data) -> None:
        if self.pending is not None:
            exc, self.pending = self.pending, None
            raise exc
        z = self.h.state(data)
        tau, phase = self.controller(data.time, z)
        data.ctrl[self.h.actuators] = tau
        self.calls += 1
        if self.record:
            self.recorded = (np.array(tau, dtype=float).reshape(-1), phase)
            self.record = False


def column_names(arm: Arm) -> tuple:
    """The log's columns: t, q1..qn, q1dot..qndot, one torque per active joint (tau2 for joint 2), phase."""
    return arm_columns(arm.n, arm.active)


@dataclass(frozen=True)
class ArmLog:
    """Time series of one run on an arm, one sample per physics step (steps + 1 samples).

    Attributes:
      t: time [s], shape (T,); z: state (q, qdot) [rad, rad/s], (T, 2n); tau: torques applied to the active
      joints [N m], (T, nu): the motors' forces (MuJoCo's ``actuator_force``: the commands after each motor's
      ``ctrlrange``/``forcerange`` clamp, :func:`acrobot_mj.sim.actuation.applied_torque`) at each step's first
      control call (its first RK4 stage), the last sample's for the controller's output at the final state;
      phase: phase index, (T,); ref: planned angle, rate, acceleration of each active joint, (T, nu, 3) (NaN
      without a plan); phases: phase names; columns: :func:`column_names` (then the commanded torques'
      ``tau2_cmd`` ..., when the log has ``tau_cmd``); meta: what made the run
      (:func:`acrobot_mj.sim.logfile.run_metadata`), saved and loaded with the log, {} if unknown; tau_cmd: the
      commands the callback wrote at the same calls [N m], (T, nu), or None if not recorded.
    """

    t: np.ndarray
    z: np.ndarray
    tau: np.ndarray
    phase: np.ndarray
    ref: np.ndarray
    phases: tuple
    columns: tuple
    meta: dict = field(default_factory=dict, compare=False, repr=False)
    tau_cmd: np.ndarray | None = field(default=None, compare=False, repr=False)

    def table(self) -> np.ndarray:
        """t, z, tau, phase (then tau_cmd, if the log has it) as one (T, len(columns)) array."""
        extra = [] if self.tau_cmd is None else [self.tau_cmd]
        return np.column_stack([self.t, self.z, self.tau, self.phase, *extra])

    def as_columns(self) -> dict:
        """Column name -> 1-D array of the samples, e.g. for ``pandas.DataFrame(log.as_columns())``."""
        return dict(zip(self.columns, self.table().T))

    def save(self, path) -> Path:
        """Save as ``.npz`` (with the reference and metadata) or ``.csv`` (header row of :attr:`columns`,
        metadata lines, no reference), atomically (:mod:`acrobot_mj.sim.logfile`)."""
        extra = {} if self.tau_cmd is None else {"tau_cmd": self.tau_cmd}
        return save_log(path, {"t": self.t, "z": self.z, "tau": self.tau, "phase": self.phase, "ref": self.ref,
                               "phases": np.array(self.phases), "columns": np.array(self.columns), **extra},
                        self.columns, self.table, kind="ArmLog", phases=self.phases, meta=self.meta)

    @classmethod
    def load(cls, path) -> "ArmLog":
        """Read a log written by :meth:`save` (either format; a CSV's ``ref`` is NaN), with its metadata.

        Raises:
          ParameterError: the file is not an ArmLog (one line naming the file and what is wrong).
        """
        raw = read_log(path)
        if raw["kind"] != "ArmLog":
            raise ParameterError(f"cannot read the log {str(path)!r} as an ArmLog: it is a {raw['kind']}; read it"
                                 " with acrobot_mj.sim.load_log")
        return build(cls, raw)


@dataclass(frozen=True)
class ArmSummary:
    """What a run achieved: the switch, the peak applied torque of each motor [N m] (of :attr:`ArmLog.tau`),
    whether it ended balanced (every entry of ``final_error``, the final state minus the nearest upright, angles
    wrapped, within ``balance_tol``)."""

    switched: bool
    switch_time: float | None
    peak_torque: tuple
    balanced: bool
    final_error: tuple
    final_torque: tuple
    balance_tol: float

    def as_dict(self) -> dict:
        return {"switched": self.switched, "switch_time": self.switch_time, "peak_torque": list(self.peak_torque),
                "balanced": self.balanced, "final_error": list(self.final_error),
                "final_torque": list(self.final_torque)}


@dataclass(frozen=True)
class ArmResult:
    """A run: log, summary, the arm the controller is designed for and the arm MuJoCo simulated."""

    log: ArmLog
    summary: ArmSummary
    arm: Arm
    simulated_arm: Arm
    callback_calls: int

    def as_dict(self) -> dict:
        return {**self.summary.as_dict(), "arm": self.arm.name}


def simulate_arm(controller, *, arm: Arm | None = None, simulated_arm: Arm | None = None, initial_state=None,
                 duration: float = 10.0, timestep: float = 1e-3, integrator: str = "RK4",
                 compiled: bool | None = None, balance_tol: float = BALANCE_TOL,
                 progress: bool = False) -> ArmResult:
    """Run ``controller`` on ``arm`` in MuJoCo for ``duration`` [s] and log every step.

    Args:
      controller: a :class:`~acrobot_mj.controllers.protocol.Controller` (``controller(t, z) -> (tau, phase)``
        with ``reset()``, reset before the run) or a plain function ``f(t, z) -> tau``.
      arm: the arm the controller is designed for; default ``controller.arm``.
      simulated_arm: the arm MuJoCo simulates (a model error); default ``arm``. Same joints and motors.
      initial_state: z at t = 0 (2n values) [rad, rad/s]; default hanging at rest, ``q = (pi, 0, ..., 0)``.
      duration, timestep: [s], duration a whole number of timesteps; integrator: a MuJoCo integrator name.
      compiled: the compiled callback (default: whenever the controller supports it).

    Raises:
      DivergenceError: NaN/inf, a MuJoCo warning, or MuJoCo's silent reset of the state.
    """
    controller = as_controller(controller)
    arm = getattr(controller, "arm", None) if arm is None else arm
    if not isinstance(arm, Arm):
        raise ParameterError("arm must be an Arm (or the controller must carry one as controller.arm)")
    controller = as_controller(controller, motors=len(arm.active))
    simulated_arm = arm if simulated_arm is None else simulated_arm
    if not isinstance(simulated_arm, Arm) or simulated_arm.joints != arm.joints:
        raise ParameterError("simulated_arm must be an Arm with the same joints as the controller's arm")
    duration, timestep = positive_number("duration", duration), positive_number("timestep", timestep)
    balance_tol = positive_number("balance_tol", balance_tol)
    steps = int(round(duration / timestep))
    if steps < 1 or abs(steps * timestep - duration) > 1e-9 * max(1.0, duration):
        raise ParameterError(f"duration ({duration} s) must be a whole, positive number of timesteps ({timestep} s)")
    if steps > MAX_STEPS:
        raise ParameterError(f"duration / timestep = {steps} steps; at most {MAX_STEPS} steps per run")
    n, nu = arm.n, len(arm.active)
    z0 = hanging_state(arm) if initial_state is None else np.asarray(initial_state, dtype=float)
    if z0.shape != (2 * n,) or not np.all(np.isfinite(z0)):
        raise ParameterError(f"initial_state must be {2 * n} finite numbers (q, qdot), got {initial_state!r}")
    model = load_arm(simulated_arm, timestep=timestep, integrator=integrator)
    data = mujoco.MjData(model)
    h = ArmHandles.of(model, simulated_arm)
    h.set_state(model, data, z0)
    controller.reset()
    if compiled is None:
        compiled = fastcb.supports(controller)
    if compiled:
        binding = fastcb.CompiledBinding(model, data, controller, qpos=h.qpos, dof=h.dof, actuators=h.actuators,
                                            log_capacity=steps)
    else:
        binding = ArmBinding(model, data, controller, h)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, desc="simulate", unit="step", unit_scale=True, leave=False)
    t = np.empty(steps + 1)
    z = np.empty((steps + 1, 2 * n))
    tau = np.empty((steps + 1, nu))
    phase = np.empty(steps + 1, dtype=int)
    try:
        with captured_mujoco_warnings(), bound(binding):
            if compiled:
                step_compiled(model, data, h, binding, steps, timestep, bar)
                cols = binding.log
                t[:steps], z[:steps] = cols[:steps, 0], cols[:steps, 1:1 + 2 * n]
                tau[:steps], phase[:steps] = cols[:steps, 1 + 2 * n:1 + 2 * n + nu], cols[:steps, -1].astype(int)
            else:
                for i in range(steps):
                    t[i], z[i] = data.time, h.state(data)
                    binding.record = True
                    mujoco.mj_step(model, data)
                    tau[i], phase[i] = binding.recorded
                    reason = divergence_reason(data, (i + 1) * timestep, h)
                    if reason:
                        raise divergence_error(data, t[i], i + 1, steps, f"{reason}; state at the start of the failing step"
                                                                  f" z = {z[i].tolist()}")
                    if bar is not None and (i + 1) % 1000 == 0:
                        bar.update(1000)
            calls = binding.calls
    finally:
        if bar is not None:
            bar.close()
    t[steps], z[steps] = data.time, h.state(data)
    last, phase[steps] = controller(data.time, z[steps].copy())  # a copy: z stays the log's
    tau[steps] = np.asarray(last, dtype=float).reshape(-1)
    tau_cmd, tau = tau, applied_torque(model, h.actuators, tau)
    plan = getattr(controller, "plan", None)  # a PlannedController's Plan (robust2's .plan is its TVLQR plan)
    ref = plan.evaluate(t) if isinstance(plan, Plan) else np.full((steps + 1, nu, 3), np.nan)
    meta = run_metadata(controller, arm=arm, simulated_arm=simulated_arm, timestep=timestep, integrator=integrator,
                        duration=duration, initial_state=z0)
    columns = column_names(arm)
    log = ArmLog(t, z, tau, phase, ref, phases_of(controller), columns + command_columns(columns), meta, tau_cmd)
    switch = getattr(controller, "switch", None)
    if switch is not None:
        switched, switch_time = True, float(switch.time)
    else:
        later = np.flatnonzero(phase != phase[0])
        switched, switch_time = bool(later.size), (float(t[later[0]]) if later.size else None)
    err = np.concatenate([wrap_angle(z[-1, :n]), z[-1, n:]])
    summary = ArmSummary(switched, switch_time, tuple(float(x) for x in np.max(np.abs(tau), axis=0)),
                         bool(np.all(np.abs(err) <= balance_tol)), tuple(float(x) for x in err),
                         tuple(float(x) for x in tau[-1]), balance_tol)
    return ArmResult(log, summary, arm, simulated_arm, calls)
