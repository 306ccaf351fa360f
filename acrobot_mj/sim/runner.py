"""Run a controller as MuJoCo's control callback, safely, and log the closed loop.

``mujoco.set_mjcb_control`` is process-global and MuJoCo calls it at every RK4 stage (with ``d.time`` at the
stage time) and at every ``mj_forward``. :func:`installed` therefore registers a controller for one
``MjData`` only: a single dispatcher routes each call to the controller bound to the ``MjData`` it is called
for (other ``MjData`` fall through to whatever callback was installed before), and the previous callback is
restored when the last binding exits -- also when the body raises.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

import mujoco
import numpy as np

from acrobot_mj.arm import paper_model as dynamics
from acrobot_mj.controllers.paper import wrap_angle
from acrobot_mj.controllers.protocol import acrobot_torque, as_controller, phases_of
from acrobot_mj.errors import DivergenceError, ModelMismatchError, ParameterError, positive_number
from acrobot_mj.files import atomic_write, check_writable  # noqa: F401 - part of this module's API
from acrobot_mj.sim.actuation import applied_torque
from acrobot_mj.sim.logfile import (TWO_LINK_COLUMNS, build, command_columns, qualified_name, read_log,  # noqa: F401
                                    run_metadata, save_log)
from acrobot_mj.arm.model import (CALLBACK_LOCK, CCallback, Handles, captured_mujoco_warnings, load,
                                  served_while_compiling, simulated_arm, warning_messages)
from acrobot_mj.arm.params import INITIAL_STATE, PAPER, AcrobotParams
from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.arm.description import ACTIVE, PASSIVE, Arm
from acrobot_mj.sim.fastcb import CompiledBinding, supports

__all__ = [
    "INITIAL_STATE",
    "Binding",
    "installed",
    "SimLog",
    "Summary",
    "SimResult",
    "simulate",
    "atomic_write",
]

#: Largest number of physics steps of one run (every step is logged: ~136 bytes a step).
MAX_STEPS = 20_000_000
#: Default tolerance for ``balanced``: every entry of the wrapped final error within this [rad, rad/s].
BALANCE_TOL = 1e-3


class Binding:
    """One controller bound to one (MjModel, MjData): what the dispatcher calls for that MjData.

    Optional hooks: a controller with a method ``begin_step(t, z)`` has it called once per physics step, on the
    step's first callback, with the true state at the step's start (the runner marks it) -- for controllers
    and wrappers with discrete-time state (delays, filters, sampled noise). ``perturbation(t) -> (f1, f2)``
    gives external joint torques [N m] applied to (shoulder, elbow) through ``qfrc_applied`` at every call; one
    with ``needs_state = True`` is called as ``perturbation(t, z)`` with the true state z (e.g. a friction law).

    Attributes:
      calls: number of callback invocations so far.
      mass_matrix_checks, max_mass_matrix_error: with ``check_mass_matrix``, how often MuJoCo's ``mj_fullM``
        was compared with N(q) of (3), and the largest relative difference seen.
    """

    def __init__(self, model, data, controller, *, params: AcrobotParams, check_mass_matrix: bool = False,
                 mass_matrix_rtol: float = 1e-12, perturbation=None):
        self.model, self.data, self.controller = model, data, controller
        self.handles = Handles.of(model)
        self.params = params
        self.check_mass_matrix = check_mass_matrix
        self.mass_matrix_rtol = mass_matrix_rtol
        self.calls = 0
        self.mass_matrix_checks = 0
        self.max_mass_matrix_error = 0.0
        self.record = False  # set by the runner before a step: store the first call's output
        self.recorded = (0.0, 0)
        self._full = np.empty((model.nv, model.nv))
        self._qadr = tuple(int(i) for i in self.handles.qpos)
        self._dadr = tuple(int(i) for i in self.handles.dof)
        self._act = self.handles.actuator
        self._qpos, self._qvel, self._ctrl, self._qfrc = data.qpos, data.qvel, data.ctrl, data.qfrc_applied
        self._begin_step = getattr(controller, "begin_step", None)
        self.perturbation = perturbation
        self._stateful = bool(getattr(perturbation, "needs_state", False))
        self.pending = None  # an exception of a call made while a model compiled, raised at the next call

    def __call__(self, model, data) -> None:
        if self.pending is not None:
            exc, self.pending = self.pending, None
            raise exc
        qpos, qvel = self._qpos, self._qvel  # data's own buffers (fixed for its lifetime), read as floats
        z = (qpos.item(self._qadr[0]), qpos.item(self._qadr[1]), qvel.item(self._dadr[0]), qvel.item(self._dadr[1]))
        t = data.time
        if self.record and self._begin_step is not None:
            self._begin_step(t, z)  # first call of a physics step: the true state at the step start
        tau, phase = self.controller(t, z)
        if not isinstance(tau, float):  # a user's controller may give an int or a shape-(1,) array
            tau = acrobot_torque(tau)
        self._ctrl[self._act] = tau
        if self.perturbation is not None:
            f1, f2 = self.perturbation(t, z) if self._stateful else self.perturbation(t)
            self._qfrc[self._dadr[0]] = f1
            self._qfrc[self._dadr[1]] = f2
        self.calls += 1
        if self.record:
            self.recorded = (tau, phase)
            self.record = False
        if self.check_mass_matrix:
            self._check_mass_matrix(z)

    def _check_mass_matrix(self, z) -> None:
        mujoco.mj_fullM(self.model, self.data, self._full)
        ours = dynamics.mass_matrix(np.array(z[:2]), self.params)
        theirs = self._full[np.ix_(self.handles.dof, self.handles.dof)]
        err = float(np.max(np.abs(theirs - ours)) / np.max(np.abs(ours)))
        self.mass_matrix_checks += 1
        self.max_mass_matrix_error = max(self.max_mass_matrix_error, err)
        if not err <= self.mass_matrix_rtol:
            raise ModelMismatchError(
                f"MuJoCo's mass matrix differs from N(q) of (3) by {err:.3e} (relative) at q = {z[:2]}, t ="
                f" {self.data.time}; allowed {self.mass_matrix_rtol:g}. Does the simulated arm use other"
                " parameters than the ones given for the check?"
            )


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
def installed(model, data, controller, *, params: AcrobotParams | None = None, check_mass_matrix: bool = False,
              compiled: bool = False, log_capacity: int = 0, perturbation=None) -> Iterator:
    """Install ``controller`` as MuJoCo's control callback for ``data`` only, for the ``with`` block.

    ``params`` are the parameters the simulated arm is built with (for ``check_mass_matrix``, which compares
    MuJoCo's ``mj_fullM`` with N(q) at every call). Bindings nest and interleave, also across threads: two
    simulations in one process each see only their own controller; on exit (normal or by exception) the
    callback that was installed before is restored once no binding is left. If the binding cannot be made
    (e.g. the compiled table is full), nothing is changed. :func:`acrobot_mj.arm.model.load` works inside the block.

    With ``compiled=True`` (only for controllers that :func:`acrobot_mj.sim.fastcb.supports`), the controller runs
    as a compiled C callback that also logs ``log_capacity`` steps; yields a
    :class:`~acrobot_mj.sim.fastcb.CompiledBinding` instead of a :class:`Binding`.
    """
    if compiled:
        if check_mass_matrix:
            raise ParameterError("check_mass_matrix needs the Python callback (compiled=False)")
        binding = CompiledBinding(model, data, controller, log_capacity=log_capacity)
    else:
        binding = Binding(model, data, controller, params=params or PAPER, check_mass_matrix=check_mass_matrix,
                          perturbation=perturbation)
    with bound(binding) as b:
        yield b


@contextlib.contextmanager
def bound(binding) -> Iterator:
    """Install a binding (an object with ``model``, ``data``, ``pending`` and ``__call__(model, data)``; compiled
    ones also ``register``/``unregister`` and ``dispatch``) as the control callback of its MjData: see
    :func:`installed`, which builds the bindings of the 2-link controllers; :mod:`acrobot_mj.sim.arm_runner`
    builds those of any arm."""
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


# --- logs --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SimLog:
    """Time series of one closed-loop run, sampled at every physics step (n + 1 samples).

    Attributes:
      t: time [s], shape (n + 1,).
      z: state (q1, q2, q1dot, q2dot) [rad, rad/s], shape (n + 1, 4).
      tau: elbow torque applied from each sample on [N m], shape (n + 1,): the motor's force (MuJoCo's
        ``actuator_force``, the command after the motor's clamps) at the step's first control call (its first RK4
        stage); the last sample's is what the controller gives at the final state, clamped alike.
      phase: controller phase index per sample, shape (n + 1,); names in ``phases``.
      ref: planned elbow angle, velocity, acceleration (9)-(11) at t [rad, rad/s, rad/s^2], shape (n + 1, 3);
        NaN for controllers without a planned trajectory.
      phases: names of the phase indices.
      meta: what made the run (:func:`acrobot_mj.sim.logfile.run_metadata`: arm, controller, plan, timestep,
        versions ...), saved and loaded with the log; {} if unknown.
      tau_cmd: the elbow control the callback wrote at the same calls (the controller's output, after any wrapper
        such as :class:`~acrobot_mj.sim.disturb.Disturbed`) [N m], shape (n + 1,); None if not recorded.
    """

    t: np.ndarray
    z: np.ndarray
    tau: np.ndarray
    phase: np.ndarray
    ref: np.ndarray
    phases: tuple
    meta: dict = field(default_factory=dict, compare=False, repr=False)
    tau_cmd: np.ndarray | None = field(default=None, compare=False, repr=False)

    COLUMNS = TWO_LINK_COLUMNS

    @property
    def columns(self) -> tuple:
        """The names of the columns of :meth:`table`: :attr:`COLUMNS`, then ``tau_cmd`` if the log has it."""
        return self.COLUMNS + (() if self.tau_cmd is None else command_columns(self.COLUMNS))

    def as_columns(self) -> dict:
        """Column name -> 1-D array of the samples, e.g. for ``pandas.DataFrame(log.as_columns())``."""
        return dict(zip(self.columns, self.table().T))

    def table(self) -> np.ndarray:
        """All :attr:`columns` as one (n + 1, 10 or 11) array."""
        extra = [] if self.tau_cmd is None else [self.tau_cmd]
        return np.column_stack([self.t, self.z, self.tau, self.phase, self.ref, *extra])

    def save(self, path) -> Path:
        """Save as ``.npz`` (arrays, phase names, metadata) or ``.csv`` (header row, metadata lines, one row per
        sample), atomically (:mod:`acrobot_mj.sim.logfile`)."""
        extra = {} if self.tau_cmd is None else {"tau_cmd": self.tau_cmd}
        return save_log(path, {"t": self.t, "z": self.z, "tau": self.tau, "phase": self.phase, "ref": self.ref,
                               "phases": np.array(self.phases), **extra}, self.columns, self.table, kind="SimLog",
                        phases=self.phases, meta=self.meta)

    @classmethod
    def load(cls, path) -> "SimLog":
        """Read a log written by :meth:`save` (either format), with its metadata.

        Raises:
          ParameterError: the file is not a SimLog (:func:`acrobot_mj.sim.logfile.read_log`: one line naming the
            file and what is wrong). A CSV written without phase names reads phases 0 and 1 as tracking and
            balancing, higher ones as "phase N".
        """
        raw = read_log(path)
        if raw["kind"] != "SimLog":
            raise ParameterError(f"cannot read the log {str(path)!r} as a SimLog: it is an {raw['kind']}; read it"
                                 " with acrobot_mj.sim.load_log")
        return build(cls, raw)


@dataclass(frozen=True)
class Summary:
    """What a run achieved.

    Attributes:
      switched: whether the controller left its first phase (for the paper's: whether (13) was reached).
      switch_time: time of the switch [s], or None.
      peak_torque: largest |tau| over the run [N m] (the applied torque, :attr:`SimLog.tau`).
      balanced: whether every entry of ``final_error`` is within ``balance_tol``.
      final_error: final state minus the nearest upright equilibrium, angles wrapped to [-pi, pi)
        [rad, rad, rad/s, rad/s].
      final_torque: torque at the final state [N m].
      balance_tol: the tolerance used for ``balanced`` [rad, rad/s].
    """

    switched: bool
    switch_time: float | None
    peak_torque: float
    balanced: bool
    final_error: tuple
    final_torque: float
    balance_tol: float

    def as_dict(self) -> dict:
        return {
            "switched": self.switched,
            "switch_time": self.switch_time,
            "peak_torque": self.peak_torque,
            "balanced": self.balanced,
            "final_error": list(self.final_error),
            "final_torque": self.final_torque,
        }


@dataclass(frozen=True)
class SimResult:
    """A run: its :class:`SimLog`, its :class:`Summary`, the callback statistics and the two arms.

    Attributes:
      params: the arm the controller is designed for.
      simulated_params: the arm MuJoCo simulated; it differs from ``params`` only under a model error.
    """

    log: SimLog
    summary: Summary
    callback_calls: int
    mass_matrix_checks: int
    max_mass_matrix_error: float
    params: AcrobotParams = PAPER
    simulated_params: AcrobotParams = PAPER

    @property
    def model_error(self) -> dict[str, float]:
        """The simulated arm's parameters that differ from the controller's arm, name -> simulated value ({}: none)."""
        design = self.params.as_dict()
        return {k: v for k, v in self.simulated_params.as_dict().items() if v != design[k]}

    def as_dict(self) -> dict:
        """:meth:`Summary.as_dict` with ``params`` (the controller's arm), ``model_error`` and ``simulated_params``."""
        return {**self.summary.as_dict(), "params": self.params.as_dict(), "model_error": self.model_error,
                "simulated_params": self.simulated_params.as_dict()}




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


def _arms(controller, params: AcrobotParams | None = None, model_error=None) -> tuple[AcrobotParams, AcrobotParams]:
    """``(arm, simulated arm)`` of a run: the arm the controller is designed for, and the one to simulate.

    The arm is ``params``, else the controller's own ``params`` (every controller of the package carries the arm
    it is designed for), else :data:`PAPER`; a ``params`` other than the controller's is refused. The simulated
    arm is the arm, unless ``model_error`` asks for another: a mapping name -> value of the parameters that differ
    (e.g. ``{"m2": 1.1}``) or a whole :class:`AcrobotParams`.
    """
    own = getattr(controller, "params", None)
    own = own if isinstance(own, AcrobotParams) else None
    if params is None:
        params = own or PAPER
    elif not isinstance(params, AcrobotParams):
        raise ParameterError(f"params must be an AcrobotParams, got {type(params).__name__}")
    elif own is not None and params != own:
        raise ParameterError("params differs from the arm the controller is designed for (controller.params); build"
                             " the controller for that arm, or pass model_error= to simulate a different arm")
    if model_error is None or isinstance(model_error, AcrobotParams):
        return params, params if model_error is None else model_error
    if not hasattr(model_error, "items"):
        raise ParameterError("model_error must be a mapping name -> value (e.g. {'m2': 1.1}) or an AcrobotParams,"
                             f" got {type(model_error).__name__}")
    try:
        return params, params.replace(**dict(model_error))
    except ParameterError as exc:
        raise ParameterError(f"model error: {exc}") from None


def _described(params: AcrobotParams):
    """The :class:`~acrobot_mj.arm.description.Arm` of ``params``: the built-in Acrobot it is, if any."""
    for arm in ARMS.values():
        if arm.joints == (PASSIVE, ACTIVE) and arm.lossless and arm.to_params() == params:
            return arm
    return Arm.from_params(params, name="two-link Acrobot")


def simulate(
    controller,
    *,
    params: AcrobotParams | None = None,
    model_error=None,
    initial_state=INITIAL_STATE,
    duration: float = 10.0,
    timestep: float = 1e-3,
    integrator: str = "RK4",
    check_mass_matrix: bool = False,
    balance_tol: float = BALANCE_TOL,
    progress: bool = False,
    compiled: bool | None = None,
    damping=(0.0, 0.0),
    frictionloss=(0.0, 0.0),
    perturbation=None,
) -> SimResult:
    """Run ``controller`` on the MuJoCo Acrobot as its control callback and log every step.

    Args:
      controller: a :class:`~acrobot_mj.controllers.protocol.Controller` (``controller(t, z) -> (tau, phase)``
        with ``reset()``, reset before the run) or a plain function ``f(t, z) -> tau``.
      params: the arm: the one the controller is designed for and the one simulated; default the controller's
        own ``params`` (else :data:`PAPER`). One that differs from the controller's is refused.
      model_error: the simulated arm differs from the controller's: a mapping name -> value (e.g.
        ``{"m2": 1.1}``) or a whole :class:`AcrobotParams`; default None (no model error).
      initial_state: z at t = 0 [rad, rad/s]; default (or None) (22), the downward position at rest.
      duration: simulated time [s], > 0.
      timestep: physics timestep [s], > 0 (1 ms by default).
      integrator: MuJoCo integrator name (RK4 by default).
      check_mass_matrix: compare MuJoCo's mass matrix with N(q) at every callback (raises on mismatch).
      balance_tol: tolerance of ``Summary.balanced`` [rad, rad/s].
      progress: show a progress bar (tqdm) on stderr.
      compiled: run the controller as a compiled C callback (:mod:`acrobot_mj.sim.fastcb`); default: whenever the
        controller supports it and ``check_mass_matrix`` and ``perturbation`` are off. Both paths compute the
        same log.
      damping, frictionloss: viscous [N m s/rad] and Coulomb [N m] friction of (shoulder, elbow) in the
        simulated arm only (a model error too: the controllers' arms have none; see :func:`acrobot_mj.arm.model.mjcf`).
      perturbation: ``perturbation(t) -> (f1, f2)``, external torques [N m] on (shoulder, elbow), or None; with
        an attribute ``needs_state = True`` it is called as ``perturbation(t, z)`` (z the true state).

    Raises:
      DivergenceError: NaN/inf, a MuJoCo warning (bad qacc etc.) or MuJoCo's silent reset of the state.
    """
    duration = positive_number("duration", duration)
    timestep = positive_number("timestep", timestep)
    balance_tol = positive_number("balance_tol", balance_tol)
    n = int(round(duration / timestep))
    if n < 1:
        raise ParameterError(f"duration ({duration} s) must be at least one timestep ({timestep} s)")
    if abs(n * timestep - duration) > 1e-9 * max(1.0, duration):
        raise ParameterError(f"duration ({duration} s) must be a whole number of timesteps ({timestep} s)")
    if n > MAX_STEPS:
        raise ParameterError(f"duration / timestep = {n} steps; at most {MAX_STEPS} steps per run (the log keeps"
                             f" every step: about {n * 136 / 2**30:.1f} GiB); split the run or use a larger timestep")
    controller = as_controller(controller, motors=1)
    params, simulated = _arms(controller, params, model_error)
    z0 = np.asarray(INITIAL_STATE if initial_state is None else initial_state, dtype=float)
    if z0.shape != (4,) or not np.all(np.isfinite(z0)):
        raise ParameterError(f"initial_state must be 4 finite numbers (q1, q2, q1dot, q2dot), got {initial_state!r}")

    model = load(simulated, timestep=timestep, integrator=integrator, damping=damping, frictionloss=frictionloss)
    data = mujoco.MjData(model)
    h = Handles.of(model)
    h.set_state(model, data, z0)  # runs mj_forward before any controller is installed
    controller.reset()
    if compiled is None:
        compiled = supports(controller) and not check_mass_matrix and perturbation is None
    elif compiled and perturbation is not None:
        raise ParameterError("perturbation needs the Python callback (compiled=False)")
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n, desc="simulate", unit="step", unit_scale=True, leave=False)
    try:
        run = _run_compiled if compiled else _run_python
        with captured_mujoco_warnings():
            t, z, tau, phase, calls, checks, mm_err = run(model, data, h, controller, n, timestep, simulated,
                                                          check_mass_matrix, bar, perturbation)
    finally:
        if bar is not None:
            bar.close()

    tau_cmd, tau = tau, applied_torque(model, [h.actuator], tau[:, None])[:, 0]
    trajectory = getattr(controller, "trajectory", None)
    ref = np.column_stack(trajectory.evaluate(t)) if trajectory is not None else np.full((n + 1, 3), np.nan)
    arm = _described(params)
    meta = run_metadata(controller, arm=arm, timestep=timestep, integrator=integrator, duration=duration,
                        initial_state=z0, simulated_arm=simulated_arm(simulated, damping=damping,
                                                                      frictionloss=frictionloss, name=arm.name),
                        **({} if perturbation is None else {"perturbation": qualified_name(perturbation)}))
    log = SimLog(t, z, tau, phase, ref, phases_of(controller), meta, tau_cmd)
    return SimResult(log, summarize(log, controller, balance_tol=balance_tol), calls, checks, mm_err, params,
                     simulated)


def divergence_error(data, t_last: float, i: int, n: int, reason: str):
    return DivergenceError(
        f"simulation diverged at t = {t_last:.6g} s (step {i} of {n}): {reason}. Try a smaller timestep or check"
        " the controller's torque."
    )


def _run_python(model, data, h, controller, n, timestep, params, check_mass_matrix, bar, perturbation):
    """The runner with the Python callback: one mj_step per logged step."""
    t = np.empty(n + 1)
    z = np.empty((n + 1, 4))
    tau = np.empty(n + 1)
    phase = np.empty(n + 1, dtype=int)
    # the same checks as divergence_reason, on cached views (their buffers are fixed for the MjData's lifetime);
    # divergence_reason itself runs only to word the error
    warned, clean = data.warning.number, bytes(data.warning.number.nbytes)
    qpos, qvel, (a1, a2), (v1, v2) = data.qpos, data.qvel, (int(i) for i in h.qpos), (int(i) for i in h.dof)
    isfinite = math.isfinite
    with installed(model, data, controller, params=params, check_mass_matrix=check_mass_matrix,
                   perturbation=perturbation) as b:
        zi = (qpos[a1], qpos[a2], qvel[v1], qvel[v2])
        for i in range(n):
            t[i] = data.time
            z[i] = zi
            b.record = True
            mujoco.mj_step(model, data)
            tau[i], phase[i] = b.recorded
            zi = (qpos[a1], qpos[a2], qvel[v1], qvel[v2])
            t_expected = (i + 1) * timestep
            if (warned.tobytes() != clean or abs(data.time - t_expected) > 1e-6 * max(1.0, t_expected)
                    or not (isfinite(zi[0]) and isfinite(zi[1]) and isfinite(zi[2]) and isfinite(zi[3]))):
                reason = divergence_reason(data, t_expected, h)
                raise divergence_error(data, t[i], i + 1, n, f"{reason}; state at the start of the failing step z = {z[i].tolist()}")
            if bar is not None and (i + 1) % 1000 == 0:
                bar.update(1000)
        t[n] = data.time
        z[n] = zi
        tau_n, phase[n] = controller(data.time, z[n].copy())  # a copy: z stays the log's
        tau[n] = tau_n if isinstance(tau_n, float) else acrobot_torque(tau_n)
        return t, z, tau, phase, b.calls, b.mass_matrix_checks, b.max_mass_matrix_error


def step_compiled(model, data, h, b, n: int, timestep: float, bar=None, chunk: int = 1000) -> None:
    """Step ``n`` steps with the compiled binding ``b`` installed: ``mj_step(nstep=chunk)`` in C (the callback
    logs every step), divergence checks after each chunk (:class:`~acrobot_mj.errors.DivergenceError` names the
    first bad step and the state before it). ``h`` gives ``state(data)`` and the joint count (``h.qpos``)."""
    dim = 2 * len(h.qpos)
    done = 0
    while done < n:
        k = min(chunk, n - done)
        mujoco.mj_step(model, data, nstep=k)
        done += k
        reason = divergence_reason(data, done * timestep, h)
        if reason is None and b.calls != b.stages * done:
            reason = f"the callback ran {b.calls} times in {done} steps (expected {b.stages * done})"
        if reason:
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
        if bar is not None:
            bar.update(k)


def _run_compiled(model, data, h, controller, n, timestep, params, check_mass_matrix, bar, perturbation):
    """The runner with the compiled callback (:func:`step_compiled`)."""
    with installed(model, data, controller, compiled=True, log_capacity=n) as b:
        step_compiled(model, data, h, b, n, timestep, bar)
        calls = b.calls
    log = b.log
    t = np.empty(n + 1)
    z = np.empty((n + 1, 4))
    tau = np.empty(n + 1)
    phase = np.empty(n + 1, dtype=int)
    t[:n], z[:n], tau[:n], phase[:n] = log[:, 0], log[:, 1:5], log[:, 5], log[:, 6].astype(int)
    t[n] = data.time
    z[n] = h.state(data)
    tau[n], phase[n] = controller(data.time, z[n].copy())  # a copy: z stays the log's
    return t, z, tau, phase, calls, 0, 0.0


def final_error(z) -> np.ndarray:
    """State minus the nearest upright equilibrium (2 n1 pi, 2 n2 pi, 0, 0), angles wrapped [rad, rad/s]."""
    z = np.asarray(z, dtype=float)
    return np.concatenate([wrap_angle(z[..., :2]), z[..., 2:]], axis=-1)


def summarize(log: SimLog, controller=None, *, balance_tol: float = BALANCE_TOL) -> Summary:
    """The :class:`Summary` of a log (switch from the controller's record if it has one, else from the phases)."""
    switch = getattr(controller, "switch", None)
    if switch is not None:
        switched, switch_time = True, float(switch.time)
    else:
        later = np.flatnonzero(log.phase != log.phase[0])
        switched = later.size > 0
        switch_time = float(log.t[later[0]]) if switched else None
    err = final_error(log.z[-1])
    return Summary(
        switched=bool(switched),
        switch_time=switch_time,
        peak_torque=float(np.max(np.abs(log.tau))),
        balanced=bool(np.all(np.abs(err) <= balance_tol)),
        final_error=tuple(float(x) for x in err),
        final_torque=float(log.tau[-1]),
        balance_tol=balance_tol,
    )
