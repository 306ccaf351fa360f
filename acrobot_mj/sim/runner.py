"""Run a controller on any arm as MuJoCo's control callback, safely, and log the closed loop.

One runner for every :class:`~acrobot_mj.arm.description.Arm` (the paper's Acrobot is its n = 2 case):
:func:`simulate`. ``mujoco.set_mjcb_control`` is process-global and MuJoCo calls it at every RK4 stage (with
``d.time`` at the stage time) and at every ``mj_forward``. :func:`installed` therefore registers a controller for
one ``MjData`` only: a single dispatcher routes each call to the controller bound to the ``MjData`` it is called
for (other ``MjData`` fall through to whatever callback was installed before), and the previous callback is
restored when the last binding exits -- also when the body raises.
"""

from __future__ import annotations

import contextlib
import math
from typing import Callable, Iterator

import mujoco
import numpy as np

from acrobot_mj.arm import dynamics
from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.arm.description import Arm
from acrobot_mj.arm.model import (CALLBACK_LOCK, CCallback, Handles, captured_mujoco_warnings, load,
                                  served_while_compiling, skip_unused_stages, warning_messages, with_losses)
from acrobot_mj.arm.params import AcrobotParams
from acrobot_mj.controllers.planned import Plan, hanging_state
from acrobot_mj.controllers.protocol import acrobot_torque, as_controller, phases_of
from acrobot_mj.errors import (DivergenceError, ModelMismatchError, ParameterError, control_steps_of,
                               positive_number)
from acrobot_mj.files import atomic_write  # noqa: F401 - part of this module's API
from acrobot_mj.sim.actuation import applied_torque
from acrobot_mj.sim.arms import arm_of, described, resolve_arms
from acrobot_mj.sim.fastcb import CompiledBinding, supports
from acrobot_mj.sim.logfile import SimLog, log_columns, qualified_name, run_metadata
from acrobot_mj.sim.result import BALANCE_TOL, SimResult, Summary, final_error, summarize

__all__ = ["Binding", "installed", "bound", "SimLog", "Summary", "SimResult", "simulate", "arm_of", "described",
           "final_error", "summarize", "planned_reference", "control_steps_of", "atomic_write", "BALANCE_TOL",
           "MAX_STEPS"]

#: Largest number of physics steps of one run (every step is logged).
MAX_STEPS = 20_000_000

_concatenate, _zeros = np.concatenate, np.zeros  # per-call functions, looked up once


class Binding:
    """One controller bound to one (MjModel, MjData) of an arm: what the dispatcher calls for that MjData.

    The controller gets ``z = (q, qdot)`` as a new float array of 2n values at every call and writes the nu
    torques of the motors (a float for one motor).

    Optional hooks: a controller with a method ``begin_step(t, z)`` has it called once per physics step, on the
    step's first callback, with the true state at the step's start (the runner marks it) -- for controllers
    and wrappers with discrete-time state (delays, filters, sampled noise).

    ``control_steps`` k (None: every call): the controller is called on the first callback of every k-th physics
    step with the state at that step's start, and its torque is held over the k steps (a zero-order hold).

    ``perturbation``: one object or a sequence of them, each giving n external joint torques [N m] (from the
    base; ``(f1, f2)`` on the Acrobot's shoulder and elbow), summed into ``qfrc_applied`` at every call. By its
    attributes: plain, ``perturbation(t)`` at every call (stage times); ``held = True``, ``perturbation(t)``
    once per physics step at its start, held over its stages; ``needs_state = True``, ``perturbation(t, z)`` with
    the true state at every call (e.g. a friction law); ``needs_data = True``, ``perturbation(model, data, dof)``
    at every call after the motors' controls and the other perturbations are written (e.g. terms of the mass
    matrix MuJoCo's model lacks, :class:`acrobot_mj.sim.disturb.MotorInertia`).

    Attributes:
      calls: number of callback invocations so far.
      mass_matrix_checks, max_mass_matrix_error: with ``check_mass_matrix``, how often MuJoCo's ``mj_fullM``
        was compared with N(q) of :func:`acrobot_mj.arm.dynamics.mass_matrix` (the paper's (3) for the Acrobot),
        and the largest relative difference seen.
    """

    def __init__(self, model, data, controller, *, arm: Arm | AcrobotParams | None = None,
                 check_mass_matrix: bool = False, mass_matrix_rtol: float = 1e-12, perturbation=None,
                 control_steps: int | None = None):
        arm = None if arm is None else arm_of(arm)
        self.model, self.data, self.controller = model, data, controller
        self.handles = h = Handles.of(model, arm)
        self.arm = ARMS["paper"] if arm is None and check_mass_matrix else arm
        self.check_mass_matrix = check_mass_matrix
        self.mass_matrix_rtol = mass_matrix_rtol
        self.calls = 0
        self.mass_matrix_checks = 0
        self.max_mass_matrix_error = 0.0
        self.record = False  # set by the runner before a step: store the first call's output
        self.recorded = (0.0, 0)
        self._full = np.empty((model.nv, model.nv))
        self._n = len(h.qpos)
        # data's own buffers (fixed for its lifetime); whole views when the joints are all of qpos and qvel in order
        whole = h.qpos.tolist() == list(range(model.nq)) and h.dof.tolist() == list(range(model.nv))
        self._pair = (data.qpos, data.qvel) if whole else None  # z = their concatenation
        self._dofs = slice(None) if h.dof.tolist() == list(range(model.nv)) else h.dof  # qfrc_applied's entries
        self._one = len(h.actuators) == 1
        self._act = int(h.actuators[0]) if self._one else h.actuators
        self._ctrl, self._qfrc = data.ctrl, data.qfrc_applied
        self._begin_step = getattr(controller, "begin_step", None)
        self.perturbation = perturbation
        self._kinds = _perturbation_kinds(perturbation)
        self._held_force = None  # the held perturbations' sum in the current step
        self.control_steps = None if control_steps is None else int(control_steps)
        self._steps = 0  # physics steps begun
        self._held = (0.0, 0)  # the held controller output (control_steps)
        self.pending = None  # an exception of a call made while a model compiled, raised at the next call

    def state(self) -> np.ndarray:
        """z = (q, qdot) [rad, rad/s] of the data now, a new array."""
        if self._pair is not None:
            return _concatenate(self._pair)
        return self.handles.state(self.data)

    def __call__(self, model, data) -> None:
        if self.pending is not None:
            exc, self.pending = self.pending, None
            raise exc
        pair = self._pair
        z = _concatenate(pair) if pair is not None else self.handles.state(data)
        t = data.time
        first = self.record  # the first call of a physics step: z is the true state at the step start
        if first and self._begin_step is not None:
            self._begin_step(t, z.copy())
        if self.control_steps is None:
            tau, phase = self.controller(t, z)
        else:
            if first:
                if self._steps % self.control_steps == 0:
                    tau, phase = self.controller(t, z)
                    self._held = (tau if tau.__class__ is float else np.array(tau, dtype=float), phase)
                self._steps += 1
            tau, phase = self._held
        if self._one and tau.__class__ is not float:  # a user's controller may give an int or a shape-(1,) array
            tau = float(tau) if isinstance(tau, float) else acrobot_torque(tau)  # a numpy float: its value
        self._ctrl[self._act] = tau
        if self._kinds:
            self._perturb(model, data, t, first)
        self.calls += 1
        if first:  # a copy: a controller may return the same array at every call
            self.recorded = (tau if self._one else np.array(tau, dtype=float), phase)
            self.record = False
        if self.check_mass_matrix:
            self._check_mass_matrix(self.state()[:self._n])

    def _perturb(self, model, data, t: float, first: bool) -> None:
        """Sum the perturbations into ``qfrc_applied`` (the hooks' kinds: the class docstring)."""
        dof = self.handles.dof
        f = _zeros(len(dof))
        for kind, p in self._kinds:
            if kind == "plain":
                f += p(t)
            elif kind == "state":
                f += p(t, self.state())
            elif kind == "held" and first:
                self._held_force = np.array(p(t), dtype=float)
        if self._held_force is not None:
            f += self._held_force
        self._qfrc[self._dofs] = f
        for kind, p in self._kinds:
            if kind == "data":
                self._qfrc[dof] += p(model, data, dof)

    def _check_mass_matrix(self, q) -> None:
        mujoco.mj_fullM(self.model, self.data, self._full)
        ours = dynamics.mass_matrix(self.arm, q)
        theirs = self._full[np.ix_(self.handles.dof, self.handles.dof)]
        err = float(np.max(np.abs(theirs - ours)) / np.max(np.abs(ours)))
        self.mass_matrix_checks += 1
        self.max_mass_matrix_error = max(self.max_mass_matrix_error, err)
        if not err <= self.mass_matrix_rtol:
            raise ModelMismatchError(
                f"MuJoCo's mass matrix differs from N(q) of the arm's model (3) by {err:.3e} (relative) at q ="
                f" {q.tolist()}, t = {self.data.time}; allowed {self.mass_matrix_rtol:g}. Does the simulated arm"
                " use other parameters than the ones given for the check?"
            )


def _perturbation_kinds(perturbation) -> tuple:
    """``((kind, p), ...)`` of a perturbation or a sequence of them: kind "plain", "held", "state" or "data"
    (:class:`Binding`); ``()`` for None."""
    if perturbation is None:
        return ()
    items = tuple(perturbation) if isinstance(perturbation, (tuple, list)) else (perturbation,)
    out = []
    for p in items:
        if not callable(p):
            raise ParameterError(f"a perturbation must be callable, got {type(p).__name__}")
        flags = [k for k in ("held", "needs_state", "needs_data") if getattr(p, k, False)]
        if len(flags) > 1:
            raise ParameterError(f"a perturbation is held, needs_state or needs_data, not {' and '.join(flags)}")
        out.append(({"held": "held", "needs_state": "state", "needs_data": "data"}.get(flags[0], "plain")
                    if flags else "plain", p))
    return tuple(out)


_bindings: dict = {}  # id(MjData) -> Binding or fastcb.CompiledBinding
_previous: list = []  # the callback that was installed before ours, while any binding is active
_compiled_dispatcher: dict = {}  # C address of fastcb's dispatcher -> its CCallback


def _dispatch(model, data) -> None:
    binding = _bindings.get(id(data))
    if binding is not None:
        binding(model, data)
    elif _previous and _previous[0] is not None:
        _previous[0](model, data)


def _install_dispatcher() -> None:
    """Install the compiled dispatcher when every binding is compiled by the same one and no foreign callback
    must be served."""
    compiled = [b for b in _bindings.values() if hasattr(b, "register")]
    one = len({b.dispatch.address for b in compiled}) == 1
    if compiled and one and len(compiled) == len(_bindings) and _previous[0] is None:
        address = compiled[0].dispatch.address
        if _compiled_dispatcher.get(address) is None:
            _compiled_dispatcher[address] = CCallback(address)
            _compiled_dispatcher[address].python = _dispatch
        mujoco.set_mjcb_control(_compiled_dispatcher[address])
    else:
        mujoco.set_mjcb_control(_dispatch)


@contextlib.contextmanager
def installed(model, data, controller, *, arm: Arm | AcrobotParams | None = None, check_mass_matrix: bool = False,
              compiled: bool = False, log_capacity: int = 0, perturbation=None,
              control_steps: int | None = None) -> Iterator:
    """Install ``controller`` as MuJoCo's control callback for ``data`` only, for the ``with`` block.

    ``arm`` is the arm the model is compiled from (its joint and motor names; for ``check_mass_matrix``, which
    compares MuJoCo's ``mj_fullM`` with N(q) at every call; default the model's joints and motors in order and,
    for the check, the paper's arm). Bindings nest and interleave, also across threads: two
    simulations in one process each see only their own controller; on exit (normal or by exception) the
    callback that was installed before is restored once no binding is left. If the binding cannot be made
    (e.g. the compiled table is full), nothing is changed. :func:`acrobot_mj.arm.model.load` works inside the block.

    With ``compiled=True`` (only where :func:`acrobot_mj.sim.fastcb.supports` the controller, perturbation and
    control steps), the controller runs as a compiled C callback that also logs ``log_capacity`` steps (and
    draws a noisy disturbance's noise for as many); yields a :class:`~acrobot_mj.sim.fastcb.CompiledBinding`
    instead of a :class:`Binding`. ``perturbation`` and ``control_steps`` (a zero-order hold over that many
    physics steps): see :class:`Binding`.
    """
    if compiled:
        if check_mass_matrix:
            raise ParameterError("check_mass_matrix needs the Python callback (compiled=False)")
        binding = CompiledBinding(model, data, controller, log_capacity=log_capacity, perturbation=perturbation,
                                  control_steps=control_steps)
    else:
        binding = Binding(model, data, controller, arm=arm, check_mass_matrix=check_mass_matrix,
                          perturbation=perturbation, control_steps=control_steps)
    with bound(binding) as b:
        yield b


@contextlib.contextmanager
def bound(binding) -> Iterator:
    """Install a binding (an object with ``model``, ``data``, ``pending`` and ``__call__(model, data)``; compiled
    ones also ``register``/``unregister`` and ``dispatch``) as the control callback of its MjData: see
    :func:`installed`, which builds the bindings of :class:`Binding` and
    :class:`~acrobot_mj.sim.fastcb.CompiledBinding`."""
    data = binding.data
    key = id(data)
    compiled = hasattr(binding, "register")
    with CALLBACK_LOCK:
        if key in _bindings:
            raise ParameterError("this MjData already has a controller installed; exit that block first")
        if compiled:
            binding.register()  # may raise (the table is full): nothing has been changed yet
        try:
            if not _bindings:
                _previous[:] = [mujoco.get_mjcb_control()]
            _bindings[key] = binding
            served_while_compiling[data._address] = _serving(binding)
            _install_dispatcher()
        except BaseException:
            _remove(key, binding)
            raise
    try:
        yield binding
    finally:
        with CALLBACK_LOCK:
            _remove(key, binding)
    if binding.pending is not None:  # the controller raised while a model compiled, and was not called since
        raise binding.pending


def _remove(key, binding) -> None:
    """Undo one binding of :func:`installed` (with ``CALLBACK_LOCK`` held)."""
    if _bindings.get(key) is binding:
        del _bindings[key]
        del served_while_compiling[binding.data._address]
    if hasattr(binding, "unregister"):
        binding.unregister()
    if _bindings:
        _install_dispatcher()
    else:
        mujoco.set_mjcb_control(_previous[0] if _previous else None)
        _previous.clear()


def _serving(binding) -> Callable[[], None]:
    """``binding`` as MuJoCo calls it while a model compiles: an error is kept and raised at its next call."""
    def serve() -> None:
        if binding.pending is None:
            try:
                binding(binding.model, binding.data)
            except BaseException as exc:  # noqa: BLE001 - raised by the binding's next call or on exit
                binding.pending = exc
    return serve


def divergence_reason(data, t_expected: float, h: Handles) -> str | None:
    warnings = {mujoco.mjtWarning(i).name: int(data.warning[i].number) for i in range(len(data.warning))
                if data.warning[i].number > 0}
    if warnings:
        first = f" (first: {warning_messages[0]!r})" if warning_messages else ""
        return f"MuJoCo raised warnings {warnings}{first}"
    if abs(data.time - t_expected) > 1e-6 * max(1.0, t_expected):
        return f"time jumped from the expected {t_expected:.6g} s to {data.time:.6g} s (MuJoCo reset the state)"
    if not np.all(np.isfinite(h.state(data))):
        return "the state is not finite"
    return None


def simulate(
    controller,
    arm: Arm | AcrobotParams | None = None,
    *,
    simulated_arm: Arm | AcrobotParams | None = None,
    model_error=None,
    initial_state=None,
    duration: float = 10.0,
    timestep: float = 1e-3,
    integrator: str = "RK4",
    check_mass_matrix: bool = False,
    balance_tol: float = BALANCE_TOL,
    progress: bool = False,
    compiled: bool | None = None,
    damping=None,
    frictionloss=None,
    perturbation=None,
    control_period: float | None = None,
) -> SimResult:
    """Run ``controller`` on an arm in MuJoCo as its control callback and log every step.

    Args:
      controller: a :class:`~acrobot_mj.controllers.protocol.Controller` (``controller(t, z) -> (tau, phase)``
        with ``reset()``, reset before the run; z an array of 2n values) or a plain function ``f(t, z) -> tau``.
      arm: the arm the controller is designed for and the one simulated: an
        :class:`~acrobot_mj.arm.description.Arm` or an AcrobotParams (the two-link Acrobot); default the
        controller's own (``controller.arm``, or ``controller.params`` of the two-link controllers), else the
        paper's. One that differs from the controller's is refused.
      simulated_arm, model_error: the simulated arm differs from the controller's (one of the two): a whole Arm
        or AcrobotParams, or (model_error, two-link arms) a mapping name -> value, e.g. ``{"m2": 1.1}``.
      initial_state: z at t = 0 (2n values) [rad, rad/s]; default (None) hanging at rest, q = (pi, 0, ..., 0)
        ((22) for the Acrobot).
      duration: simulated time [s], > 0, a whole number of timesteps.
      timestep: physics timestep [s], > 0 (1 ms by default).
      integrator: MuJoCo integrator name (RK4 by default).
      check_mass_matrix: compare MuJoCo's mass matrix with N(q) of :func:`acrobot_mj.arm.dynamics.mass_matrix`
        at every callback (raises ModelMismatchError on mismatch).
      balance_tol: tolerance of ``Summary.balanced`` [rad, rad/s].
      progress: show a progress bar (tqdm) on stderr.
      compiled: run the controller as a compiled C callback (:mod:`acrobot_mj.sim.fastcb`); default: whenever
        :func:`acrobot_mj.sim.fastcb.supports` the controller (the package's controllers, also in
        :class:`~acrobot_mj.sim.disturb.Disturbed`), its perturbation and control period, and
        ``check_mass_matrix`` is off. Both paths compute the same log.
      damping, frictionloss: viscous [N m s/rad] and Coulomb [N m] friction of the n joints (from the base) in
        the simulated arm only (a model error too), replacing its own; None keeps them.
      perturbation: ``perturbation(t) -> n`` external joint torques [N m] (``(f1, f2)`` for the Acrobot), a
        sequence of them (summed), or None; one with ``held = True`` is evaluated once per step at its start,
        one with ``needs_state = True`` is called as ``perturbation(t, z)`` (z the true state), one with
        ``needs_data = True`` as ``perturbation(model, data, dof)`` (:class:`Binding`).
      control_period: the controller's sampling period [s], a whole number of timesteps: it sees the state at
        the start of every period and its torque is held over the period (a zero-order hold, as a motor driver
        running at 1 / control_period); None (the default): the continuous-time law, called at every integrator
        stage as the paper's ODE has it.

    Raises:
      ParameterError: bad arguments (one line).
      DivergenceError: NaN/inf, a MuJoCo warning (bad qacc etc.) or MuJoCo's silent reset of the state.
    """
    duration = positive_number("duration", duration)
    timestep = positive_number("timestep", timestep)
    balance_tol = positive_number("balance_tol", balance_tol)
    steps = int(round(duration / timestep))
    if steps < 1:
        raise ParameterError(f"duration ({duration} s) must be at least one timestep ({timestep} s)")
    if abs(steps * timestep - duration) > 1e-9 * max(1.0, duration):
        raise ParameterError(f"duration ({duration} s) must be a whole number of timesteps ({timestep} s)")
    control_steps = control_steps_of(control_period, timestep)
    controller = as_controller(controller)
    arm, simulated = resolve_arms(controller, arm, model_error, simulated_arm)
    simulated = with_losses(simulated, damping=damping, frictionloss=frictionloss)
    n, nu = arm.n, len(arm.active)
    if steps > MAX_STEPS:
        size = steps * 8 * (3 + 2 * n + 5 * nu) / 2**30
        raise ParameterError(f"duration / timestep = {steps} steps; at most {MAX_STEPS} steps per run (the log keeps"
                             f" every step: about {size:.1f} GiB); split the run or use a larger timestep")
    controller = as_controller(controller, motors=nu)
    z0 = hanging_state(arm) if initial_state is None else np.asarray(initial_state, dtype=float)
    if z0.shape != (2 * n,) or not np.all(np.isfinite(z0)):
        what = "q1, q2, q1dot, q2dot" if n == 2 else "q, qdot"
        raise ParameterError(f"initial_state must be {2 * n} finite numbers ({what}), got {initial_state!r}")

    model = skip_unused_stages(load(simulated, timestep=timestep, integrator=integrator))
    data = mujoco.MjData(model)
    h = Handles.of(model, simulated)
    h.set_state(model, data, z0)  # runs mj_forward before any controller is installed
    controller.reset()
    if compiled is None:
        compiled = not check_mass_matrix and supports(controller, perturbation=perturbation,
                                                      control_steps=control_steps, steps=steps, hooks=True)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, desc="simulate", unit="step", unit_scale=True, leave=False)
    try:
        with captured_mujoco_warnings():
            if compiled:
                if check_mass_matrix:
                    raise ParameterError("check_mass_matrix needs the Python callback (compiled=False)")
                t, z, tau, phase, calls = _run_compiled(model, data, h, controller, steps, timestep, bar,
                                                        perturbation, control_steps)
                checks, mm_err = 0, 0.0
            else:
                t, z, tau, phase, calls, checks, mm_err = _run_python(
                    model, data, h, simulated, controller, steps, timestep, check_mass_matrix, bar, perturbation,
                    control_steps)
    finally:
        if bar is not None:
            bar.close()

    tau_cmd, tau = tau, applied_torque(model, h.actuators, tau)
    meta = run_metadata(controller, arm=arm, simulated_arm=simulated, timestep=timestep, integrator=integrator,
                        duration=duration, initial_state=z0, control_period=control_period_of(control_steps, timestep),
                        **({} if perturbation is None else {"perturbation": _perturbation_names(perturbation)}))
    log = SimLog(t, z, tau, phase, planned_reference(controller, t, nu), phases_of(controller),
                 log_columns(n, arm.active), meta, tau_cmd)
    return SimResult(log, summarize(log, controller, balance_tol=balance_tol), arm, simulated, calls, checks, mm_err)


def control_period_of(control_steps: int | None, timestep: float) -> float | None:
    """The control period [s] of ``control_steps`` physics steps (None: every stage), as logs record it."""
    return None if control_steps is None else control_steps * float(timestep)


def _perturbation_names(perturbation) -> str:
    items = perturbation if isinstance(perturbation, (tuple, list)) else (perturbation,)
    return " + ".join(qualified_name(p) for p in items)


def planned_reference(controller, t: np.ndarray, nu: int) -> np.ndarray:
    """The planned angle, rate, acceleration of each motor at the times t, shape (T, nu, 3): a
    :class:`~acrobot_mj.controllers.planned.Plan`'s, else a two-link ``trajectory``'s (9)-(11), else NaN."""
    plan = getattr(controller, "plan", None)  # a PlannedController's Plan (robust2's .plan is its TVLQR plan)
    if isinstance(plan, Plan):
        return plan.evaluate(t)
    trajectory = getattr(controller, "trajectory", None)
    if trajectory is not None and nu == 1:
        return np.column_stack(trajectory.evaluate(t))[:, None, :]
    return np.full((t.shape[0], nu, 3), np.nan)


def _torques(tau, nu: int) -> np.ndarray:
    """A controller's output as nu torques [N m]."""
    return np.array([acrobot_torque(tau)]) if nu == 1 else np.asarray(tau, dtype=float).reshape(nu)


def divergence_error(data, t_last: float, i: int, n: int, reason: str):
    return DivergenceError(
        f"simulation diverged at t = {t_last:.6g} s (step {i} of {n}): {reason}. Try a smaller timestep or check"
        " the controller's torque."
    )


def _run_python(model, data, h, arm, controller, n, timestep, check_mass_matrix, bar, perturbation,
                control_steps=None):
    """The runner with the Python callback (:class:`Binding`): one mj_step per logged step."""
    k, nu = len(h.qpos), len(h.actuators)
    t = np.empty(n + 1)
    z = np.empty((n + 1, 2 * k))
    tau = np.empty(n + 1) if nu == 1 else np.empty((n + 1, nu))  # one motor: scalar stores, reshaped at the end
    phase = np.empty(n + 1, dtype=int)
    # the same checks as divergence_reason, on cached views (their buffers are fixed for the MjData's lifetime);
    # divergence_reason itself runs only to word the error
    warned, clean = data.warning.number, bytes(data.warning.number.nbytes)
    isfinite, step = math.isfinite, mujoco.mj_step
    q, v = (slice(0, k), slice(k, 2 * k))
    whole = h.qpos.tolist() == list(range(model.nq)) and h.dof.tolist() == list(range(model.nv))
    qpos, qvel = data.qpos, data.qvel
    qa, da = h.qpos, h.dof
    with installed(model, data, controller, arm=arm, check_mass_matrix=check_mass_matrix,
                   perturbation=perturbation, control_steps=control_steps) as b:
        z[0, q], z[0, v] = qpos[qa], qvel[da]
        now = data.time
        for i in range(n):
            t[i] = now
            b.record = True
            step(model, data)
            tau[i], phase[i] = b.recorded
            zi = z[i + 1]
            if whole:  # the buffers themselves: faster than index arrays or views of them
                zi[q], zi[v] = qpos, qvel
            else:
                zi[q], zi[v] = qpos[qa], qvel[da]
            now = data.time
            t_expected = (i + 1) * timestep
            if (warned.tobytes() != clean or abs(now - t_expected) > 1e-6 * max(1.0, t_expected)
                    or not isfinite(sum(zi.tolist()))):  # a ufunc's reduce costs several times more
                reason = divergence_reason(data, t_expected, h) or "the state is not finite"
                raise divergence_error(data, t[i], i + 1, n,
                                       f"{reason}; state at the start of the failing step z = {z[i].tolist()}")
            if bar is not None and (i + 1) % 1000 == 0:
                bar.update(1000)
        t[n] = now
        last, phase[n] = controller(data.time, z[n].copy())  # a copy: z stays the log's
        tau = tau.reshape(n + 1, nu)
        tau[n] = _torques(last, nu)
        return t, z, tau, phase, b.calls, b.mass_matrix_checks, b.max_mass_matrix_error


def step_compiled(model, data, h, b, n: int, timestep: float, bar=None, chunk: int = 1000) -> None:
    """Step ``n`` steps with the compiled binding ``b`` installed: ``mj_step(nstep=chunk)`` in C (the callback
    logs every step), divergence checks after each chunk (:class:`~acrobot_mj.errors.DivergenceError` names the
    first bad step and the state before it). ``h`` gives ``state(data)`` and the joint count (``h.qpos``). A
    binding with a ``stepper`` (a kind that begins each step before MuJoCo's step) steps through it
    (:func:`_step_hooked`)."""
    if b.stepper is not None:
        return _step_hooked(model, data, h, b, n, timestep, bar)
    done = 0
    while done < n:
        k = min(chunk, n - done)
        mujoco.mj_step(model, data, nstep=k)
        done += k
        _check_compiled(data, h, b, done, n, timestep)
        if bar is not None:
            bar.update(k)


def _step_hooked(model, data, h, b, n: int, timestep: float, bar=None, chunk: int = 1000) -> None:
    """:func:`step_compiled` of a binding with a ``stepper``: it runs ``chunk`` steps at a time and stops at the
    first step that leaves a bad state or a MuJoCo warning (its steps never start from a diverged state)."""
    done, ok = 0, True
    while ok and done < n:
        done, ok = b.stepper(done, min(n, done + chunk))
        if bar is not None:
            bar.update(done - bar.n)
    t = n * timestep  # the checks of the Python runner (the stepper's, for the last step)
    if n and not (ok and done == n and not data.warning.number.any() and abs(data.time - t) <= 1e-6 * max(1.0, t)
                  and math.isfinite(sum(data.qpos.tolist()) + sum(data.qvel.tolist()))):
        _check_compiled(data, h, b, done, n, timestep)
        raise divergence_error(data, (done - 1) * timestep, done, n, "the state is not finite")  # pragma: no cover


def _check_compiled(data, h, b, done: int, n: int, timestep: float) -> None:
    """Raise the DivergenceError of a compiled run diverged after ``done`` of ``n`` steps (first bad step, state)."""
    reason = divergence_reason(data, done * timestep, h)
    if reason is None and b.calls != b.stages * done:
        reason = f"the callback ran {b.calls} times in {done} steps (expected {b.stages * done})"
    if reason:
        dim = 2 * len(h.qpos)
        rows = b.log[:done]
        ok = np.all(np.isfinite(rows), axis=1) & (np.abs(rows[:, 0] - np.arange(done) * timestep)
                                                  <= 1e-6 * max(1.0, done * timestep))
        bad = np.flatnonzero(~ok)
        first = int(bad[0]) if bad.size else done - 1
        if b.bad_torque_time is not None:
            first = min(first, int(round(b.bad_torque_time / timestep)))
            reason += f"; the controller's torque was not finite or > 1e10 N m at t = {b.bad_torque_time:.6g} s"
        last_good = rows[max(first - 1, 0)]
        raise divergence_error(data, float(last_good[0]), first + 1, n,
                               f"{reason}; state at the start of the failing step z = {last_good[1:1 + dim].tolist()}")


def _run_compiled(model, data, h, controller, n, timestep, bar, perturbation=None, control_steps=None):
    """The runner with the compiled callback (:func:`step_compiled`)."""
    k, nu = len(h.qpos), len(h.actuators)
    binding = CompiledBinding(model, data, controller, qpos=h.qpos, dof=h.dof, actuators=h.actuators,
                              log_capacity=n, perturbation=perturbation, control_steps=control_steps, steps=n,
                              hooks=True)
    with bound(binding) as b:
        step_compiled(model, data, h, b, n, timestep, bar)
        calls = b.calls
    log = b.log
    t = np.empty(n + 1)
    z = np.empty((n + 1, 2 * k))
    tau = np.empty((n + 1, nu))
    phase = np.empty(n + 1, dtype=int)
    t[:n], z[:n] = log[:n, 0], log[:n, 1:1 + 2 * k]
    tau[:n], phase[:n] = log[:n, 1 + 2 * k:1 + 2 * k + nu], log[:n, -1].astype(int)
    t[n] = data.time
    z[n] = h.state(data)
    last, phase[n] = controller(data.time, z[n].copy())  # a copy: z stays the log's
    tau[n] = _torques(last, nu)
    return t, z, tau, phase, calls
