"""A compiled MuJoCo control callback (numba ``cfunc``) for the package's own controllers, disturbed or not: the
paper's method on any arm (:class:`~acrobot_mj.controllers.planned.PlannedController`, and the paper's
:class:`~acrobot_mj.controllers.paper.HybridController`, its two-link case), Spong's energy swing-up
(:class:`~acrobot_mj.controllers.energy.SpongController`) and the TVLQR swing-up
(:class:`~acrobot_mj.controllers.tvlqr.TVLQRController`); each optionally wrapped in
:class:`~acrobot_mj.sim.disturb.Disturbed`, with Gaussian pulses or a held pulse array as the perturbation and a
control period (:func:`supports`).

Why: MuJoCo calls ``mjcb_control`` at each of the 4 RK4 stages. A Python callback pays the Python call, small
array reads and the controller arithmetic each time, which makes the closed loop ~7x slower than MuJoCo's bare
step on the Acrobot. This module compiles one C-ABI dispatcher from the *same* ``@jitable`` kernels the
Python classes use (the controllers' kernels, the n-link model :mod:`acrobot_mj.arm.dynamics`, the disturbance
kernels of :mod:`acrobot_mj.sim.disturb`), so the closed loop runs at nearly the bare rate and computes the same
numbers (``tests/test_fastcb.py`` and ``tests/test_fastcb_disturbed.py`` compare the logs bit for bit). The
random numbers of a disturbed run are drawn up front, from the wrapper's generator in the order its Python path
draws them (:meth:`~acrobot_mj.sim.disturb.Disturbed.draw_noise`); the wrapper's state (delay buffer, torque
memory) lives in its own arrays, which the callback updates in place.

How: the dispatcher receives ``(mjModel*, mjData*)``. It looks the ``mjData*`` up in a process-wide table of
bindings (at most :data:`MAX_BINDINGS`), each pointing to a float64 context array (the controller kind, the
arm's size, the gains, the latched phase, the disturbance and perturbation settings, and the addresses of the
arrays it reads and writes: :data:`acrobot_mj.sim._callback.ARRAYS`). The state and controls are read and
written at the element addresses of ``qpos``, ``qvel``, ``ctrl`` and ``qfrc_applied`` (fixed for an
``MjData``'s lifetime, stored in the context); ``time`` is read at its byte offset inside this MuJoCo build's
``mjData``, found once per process by locating a sentinel written to it (:func:`data_offsets`) and verified at
every binding. An ``mjData`` that is not in the table is left untouched. On the first (stage-1) call of every
step the dispatcher logs (t, z, tau, phase).
"""

from __future__ import annotations

import ctypes
import glob
import os
import threading

import numba
import numpy as np

from acrobot_mj.sim._callback import (ARRAYS, CTX_SIZE, KINDS, SLOT_NAMES, SPONG_PARAMS, TVLQR_PARAMS, call_pp, f64p,
                                      i32p, serve_c, step_start)
from acrobot_mj.arm import paper_model
from acrobot_mj.arm.model import Handles
from acrobot_mj.controllers.adaptive import RobustController, start_kernel
from acrobot_mj.controllers.energy import SpongController
from acrobot_mj.controllers.paper import HybridController, SwitchEvent
from acrobot_mj.controllers.planned import PlannedController
from acrobot_mj.controllers.protocol import UserController
from acrobot_mj.controllers.tvlqr import TVLQRController
from acrobot_mj.errors import ParameterError
from acrobot_mj.sim.disturb import Disturbed, GaussPulses, PulseArray

__all__ = ["MAX_BINDINGS", "CompiledBinding", "available", "arm_log_columns", "data_offsets", "supports",
           "refusal"]

MAX_BINDINGS = 16

_lock = threading.Lock()
_compiled = {}


def available() -> bool:
    """Whether numba is importable (the compiled callback needs it)."""
    try:
        import numba  # noqa: F401
    except ImportError:  # pragma: no cover
        return False
    return True


_offsets_cache: dict = {}
_SENTINEL = 8.125e17 + 0.5  # exactly representable in float64, never a real simulation time
_SCAN_CHUNK = 4096  # bytes
_SCAN_LIMIT = 1 << 20  # bytes; mjData's fixed part is ~161 kB in MuJoCo 4.0 to 4.2


def data_offsets(data) -> dict:
    """Byte offset of ``time`` inside this MuJoCo build's ``mjData`` struct (``{"time": offset}``).

    Found by writing a sentinel into ``data.time`` and scanning the struct from its start, chunk by chunk, up
    to the first match: every byte read lies before ``time``, i.e. inside the struct. Cached per MuJoCo
    version and verified against ``data`` at every call. (The array fields are not located by offset: their
    addresses are fixed for an ``MjData``'s lifetime and are passed to the callback in its context.)
    """
    import mujoco

    key = mujoco.__version__
    if key not in _offsets_cache:
        base = data._address
        saved = data.time
        data.time = _SENTINEL
        try:
            found = None
            for start in range(0, _SCAN_LIMIT, _SCAN_CHUNK):
                chunk = np.ctypeslib.as_array((ctypes.c_double * (_SCAN_CHUNK // 8)).from_address(base + start))
                hits = np.flatnonzero(chunk == _SENTINEL)
                if hits.size:
                    found = start + int(hits[0]) * 8
                    break
        finally:
            data.time = saved
        if found is None:
            raise RuntimeError(f"cannot locate mjData.time in MuJoCo {key}")
        _offsets_cache[key] = {"time": found}
    offsets = _offsets_cache[key]
    _verify(data, offsets)
    return offsets


def _verify(data, off: dict) -> None:
    saved = data.time
    data.time = _SENTINEL
    try:
        ok = ctypes.c_double.from_address(data._address + off["time"]).value == _SENTINEL
    finally:
        data.time = saved
    if not ok:
        raise RuntimeError("mjData.time is not at the expected offset; the compiled callback is unusable")


_table = np.zeros((MAX_BINDINGS, 2), dtype=np.int64)  # (mjData address, context address); fixed address
_S = {name: i for i, name in enumerate(SLOT_NAMES)}  # the context's scalar slots
_A_PTR = {name: len(SLOT_NAMES) + i for i, name in enumerate(ARRAYS)}  # the slots of the arrays' addresses
#: the controller classes with a compiled kind (:data:`acrobot_mj.sim._callback.KINDS`)
_KIND_OF = {PlannedController: "planned", HybridController: "planned", SpongController: "spong",
            TVLQRController: "tvlqr", RobustController: "robust2"}


def arm_log_columns(n: int, nu: int) -> int:
    """Columns of the compiled arm callback's log: t, q (n), qdot (n), tau (nu), phase."""
    return 2 + 2 * n + nu


def _parts(controller):
    """``(wrapper, inner)``: the :class:`~acrobot_mj.sim.disturb.Disturbed` (or None) and the controller it wraps,
    the paper's HybridController unwrapped to the PlannedController it runs."""
    wrapper = controller if type(controller) is Disturbed else None
    inner = controller.controller if wrapper is not None else controller
    if type(inner) is HybridController:
        inner = inner.planned
    return wrapper, inner


def _size(inner) -> tuple[int, int]:
    """(n joints, nu motors) of a supported controller."""
    if type(inner) is PlannedController:
        return inner.arm.n, len(inner.arm.active)
    return 2, 1


def _pulses(perturbation) -> tuple:
    """The perturbation's items (a sequence or one object; None: none)."""
    if perturbation is None:
        return ()
    return tuple(perturbation) if isinstance(perturbation, (tuple, list)) else (perturbation,)


def refusal(controller, *, perturbation=None, control_steps=None, steps: int | None = None,
            hooks: bool = False) -> str | None:
    """Why the compiled callback cannot run ``controller`` with this perturbation and control period (None: it
    can). ``steps``: how many physics steps the binding serves (None: unbounded; a disturbance that draws random
    numbers draws them up front and needs the bound). ``hooks``: the caller steps the simulation through the
    binding's ``stepper`` where it has one (:func:`acrobot_mj.sim.runner.step_compiled` does), which the robust2
    kind needs."""
    if not available():  # pragma: no cover
        return "numba is not installed"
    wrapper, inner = _parts(controller)
    kind = _KIND_OF.get(type(inner))
    if kind is None:
        return ("only the package's PlannedController, HybridController, SpongController, TVLQRController and"
                " RobustController have one, also wrapped in Disturbed")
    if kind == "robust2" and not hooks:
        return "robust2 begins each step before MuJoCo's step: only a runner that steps through the binding runs it"
    if kind == "robust2" and not inner.estimate:
        return "robust2 without its estimator reads the measurement at every stage"
    n, nu = _size(inner)
    if wrapper is not None:
        if (n, nu) != (2, 1):
            return "Disturbed wraps a two-link Acrobot's controller"
        if kind != "robust2" and getattr(inner, "begin_step", None) is not None:  # pragma: no cover - none has
            return "the wrapped controller has a begin_step hook"
        if steps is None and (wrapper.noisy_velocity or wrapper.noisy_torque):
            return "a noisy Disturbed draws its noise up front and needs the number of steps"
    items = _pulses(perturbation)
    held = [p for p in items if type(p) is PulseArray]
    for p in items:
        if type(p) is GaussPulses:
            if n != 2 or not all(j in (0, 1) for j in p.joints):
                return "GaussPulses act on the two joints of an Acrobot"
        elif type(p) is not PulseArray:
            return f"the perturbation {type(p).__name__} has no compiled form (GaussPulses and PulseArray have)"
    if len(held) > 1:
        return "at most one PulseArray"
    if held and held[0].values.shape[0] != n:
        return f"the PulseArray has {held[0].values.shape[0]} rows, the arm {n} joints"
    if control_steps is not None and int(control_steps) < 1:
        return "control_steps must be >= 1"
    return None


def supports(controller, *, perturbation=None, control_steps=None, steps: int | None = None,
             hooks: bool = False) -> bool:
    """Whether ``controller`` (with ``perturbation`` and a zero-order hold over ``control_steps`` physics steps)
    has a compiled callback: :func:`refusal` finds no reason against it."""
    return refusal(controller, perturbation=perturbation, control_steps=control_steps, steps=steps,
                   hooks=hooks) is None


def _dispatcher(off: dict):
    """Compile (once per process and layout) the C-ABI dispatcher ``void cb(mjModel*, mjData*)``: a wrapper that
    calls the cached C function :data:`acrobot_mj.sim._callback.serve_c` with this process's table address and
    time offset."""
    key = tuple(sorted(off.items()))
    if key in _compiled:
        return _compiled[key]
    import numba
    from numba import types

    serve = ctypes.CFUNCTYPE(None, ctypes.c_int64, ctypes.c_int64, ctypes.c_int64, ctypes.c_int64)(serve_c.address)
    table_addr = _table.ctypes.data
    n_bind = MAX_BINDINGS
    o_time = off["time"]

    @numba.cfunc(types.void(types.int64, types.int64))
    def dispatch(mp, dp):
        serve(dp, table_addr, n_bind, o_time)

    _compiled[key] = dispatch
    return dispatch



def _kind_context(inner, c, arrays: dict) -> None:
    """Fill the context and arrays of the controller kind of ``inner`` (a new kind: one more branch here and in
    :func:`acrobot_mj.sim._callback.control`)."""
    kind = _KIND_OF[type(inner)]
    c[_S["kind"]] = KINDS.index(kind)
    latch = inner.switch
    if kind == "planned":
        k = inner.terms
        c[_S["kp"]], c[_S["kd"]] = inner.Kp, inner.Kd
        c[_S["rem"]] = 1.0 if inner.switching == "rem" else 0.0
        n, nu = inner.arm.n, len(inner.arm.active)
        arrays.update(H=k.H, gbeta=k.gbeta, damping=k.damping, active=np.asarray(k.active, dtype=np.int64),
                      passive=np.asarray(k.passive, dtype=np.int64), K=inner.K, plan=inner._plan, qe=inner.qe,
                      alpha=inner._alpha, v=np.zeros(nu), work=np.zeros((n + 4, n)), pwork=np.zeros((n + 2, n)))
    elif kind == "spong":
        values = dict(zip(("a", "b", "c", "d1", "d2"), paper_model.coefficients(inner.params)), k_e=inner.k_e, k_p=inner.k_p, k_d=inner.k_d,
                      E_desired=inner.E_desired, threshold=inner.balancing_threshold, limit=inner.torque_limit)
        arrays.update(kpar=_params(SPONG_PARAMS, values), K=inner.K, S=inner.S)
    elif kind == "robust2":  # the controller's own arrays: the callback computes its calls on them
        state, est, S, plan_z, plan_v, gains = inner.kernel_arrays
        c[_S["est_size"]] = len(est)
        arrays.update(r2=state, r2est=est, S=S, plan_z=plan_z, plan_v=plan_v, gains=gains)
        return  # its mode lives in the controller: no latch
    else:  # tvlqr
        grid = inner.plan_t
        values = dict(zip(("a", "b", "c", "d1", "d2"), paper_model.coefficients(inner.params)), t_f=inner.t_f,
                      dt=grid[1] - grid[0], grid=len(grid) - 1, limit=inner.limit)
        arrays.update(kpar=_params(TVLQR_PARAMS, values), K=np.array(inner.K_balance, dtype=float), plan_z=inner.plan_z,
                      plan_v=inner.plan_v, gains=inner.gains)
    if latch is not None:
        c[_S["phase"]], c[_S["switch_t"]] = 1.0, latch.time
        arrays["swz"][:] = latch.state


def _params(names: tuple, values: dict) -> np.ndarray:
    out = np.zeros(11)  # the callback reads 11 (the longest list)
    out[:len(names)] = [float(values[name]) for name in names]
    return out


def _disturbance_context(wrapper, c, arrays: dict, steps: int) -> None:
    """The context of a :class:`~acrobot_mj.sim.disturb.Disturbed`: its settings, its state and delay buffer (the
    wrapper's own arrays) and the noise of ``steps`` steps, drawn now."""
    c[_S["dist"]] = 1.0
    c[_S["delay"]], c[_S["k"]], c[_S["limit"]] = wrapper.delay_steps, wrapper.responsiveness, wrapper.limit
    c[_S["respond"]], c[_S["noisy_v"]] = float(wrapper.respond), float(wrapper.noisy_velocity)
    c[_S["noisy_u"]] = float(wrapper.noisy_torque)
    if wrapper.noisy_velocity or wrapper.noisy_torque:
        arrays["noise"] = wrapper.draw_noise(steps)
        c[_S["noise_rows"]] = steps
    else:
        arrays["noise"] = np.zeros((1, 3))
    arrays.update(dstate=wrapper.state, hist=wrapper.history)


def _perturbation_context(items: tuple, c, arrays: dict, data, dof) -> None:
    """The context of the perturbations: the Gaussian pulses by group (one per GaussPulses, in order), the held
    pulse array and the elements of ``qfrc_applied`` they are written to."""
    gauss = [p for p in items if type(p) is GaussPulses]
    held = [p for p in items if type(p) is PulseArray]
    c[_S["pert"]], c[_S["groups"]] = 1.0, len(gauss)
    ptab = np.array([[x for p in gauss for x in getattr(p, f)] for f in ("centres", "widths", "amplitudes")],
                    dtype=float).reshape(3, -1)
    bounds = np.cumsum([0] + [len(p.centres) for p in gauss])
    arrays.update(ptab=ptab if ptab.size else np.zeros((3, 1)),
                  pjoints=np.array([j for p in gauss for j in p.joints] or [0], dtype=np.int64),
                  pgroups=bounds.astype(np.int64), gsum=np.zeros(2), force=np.zeros(len(dof)),
                  hforce=np.zeros(len(dof)),
                  qfrc=np.array([data.qfrc_applied.ctypes.data + 8 * int(i) for i in dof], dtype=np.int64))
    if held:
        c[_S["held"]], c[_S["held_cols"]], c[_S["held_dt"]] = 1.0, held[0].values.shape[1], held[0].timestep
        arrays["held_values"] = held[0].values


@numba.njit(cache=True, error_model="numpy")
def _robust2_steps(mj_step, model, data, ctx_addr, time_addr, warnings, z, zm, r2, est, counts, store, S, start,
                   stop, timestep, resume):
    """Physics steps ``start`` to ``stop - 1`` of a robust2 run whose binding (context at ``ctx_addr``) is installed.
    Before each step: :func:`~acrobot_mj.sim._callback.step_start` (the disturbance's part, the true state into
    ``z``, the measurement into ``zm``), the runner's checks of the step before (a finite state, the time read at
    ``time_addr`` on the step grid of ``timestep`` [s] to 1e-6 relative) and robust2's
    :func:`~acrobot_mj.controllers.adaptive.start_kernel` on its arrays; then MuJoCo's ``mj_step`` (the C function
    at address ``mj_step``) on the ``mjModel*``/``mjData*`` ``model``, ``data``; after it, MuJoCo's warning
    counters (int32 at the addresses ``warnings``). With ``resume``, step ``start`` has begun already.

    Returns ``(step, status, flags)``: status 0 every step done (step = stop); 1 the start of ``step`` left
    ``flags`` for Python (the step has begun); 2 the checks before ``step`` failed; 3 MuJoCo warned in step
    ``step - 1``."""
    n = len(z) // 2
    for step in range(start, stop):
        if not (resume and step == start):
            step_start(ctx_addr)
            t = f64p(time_addr)[0]
            if step > 0:
                q, qd = 0.0, 0.0
                for i in range(n):  # the sums the Python runner checks: sum(qpos) + sum(qvel)
                    q += z[i]
                    qd += z[n + i]
                total, expected = q + qd, step * timestep
                if total - total != 0.0 or abs(t - expected) > 1e-6 * max(1.0, expected):
                    return step, 2, 0
            flags = start_kernel(r2, est, counts, store, S, t, zm[0], zm[1], zm[2], zm[3])
            if flags != 0:
                return step, 1, flags
        call_pp(mj_step, model, data)
        for i in range(len(warnings)):
            if i32p(warnings[i])[0] != 0:
                return step + 1, 3, 0
    return stop, 0, 0


def _mj_step_address() -> int:
    """The address of MuJoCo's C ``mj_step`` in the library the ``mujoco`` module loaded."""
    if "mj_step" not in _compiled:
        import mujoco

        names = sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco.so*"))
                       + glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco*.dylib"))
                       + glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "mujoco.dll")))
        if not names:  # pragma: no cover - every wheel ships it beside the module
            raise RuntimeError("MuJoCo's shared library is not beside the mujoco module")
        _compiled["mj_step"] = ctypes.cast(ctypes.CDLL(names[0]).mj_step, ctypes.c_void_p).value
    return _compiled["mj_step"]


class CompiledBinding:
    """The compiled callback of one (controller, MjData) pair; see :func:`acrobot_mj.sim.runner.bound`.

    ``controller``: one that :func:`supports` accepts, on the arm of the model, whose joints and motors are at
    ``qpos``, ``dof``, ``actuators`` (default: :class:`~acrobot_mj.arm.model.Handles` of the model and the
    controller's arm). ``perturbation``, ``control_steps``: as :class:`acrobot_mj.sim.runner.Binding` takes them.
    ``steps``: the physics steps the binding serves (default ``log_capacity``); a noisy
    :class:`~acrobot_mj.sim.disturb.Disturbed` draws their noise now, and a step past them sets a control
    MuJoCo refuses and raises ParameterError when the binding is removed. ``hooks``: the caller steps through
    :attr:`stepper` when it is not None (a kind that begins each step before MuJoCo's step, robust2, needs it).

    Attributes:
      log: (capacity, :func:`arm_log_columns`) array filled by the callback, one row per step: t, q, qdot, tau,
        phase (for the Acrobot: t, q1, q2, q1dot, q2dot, tau, phase).
      controller: the controller that runs (a HybridController's PlannedController); its switch is kept in sync.
      stepper: None, or ``stepper(start, stop) -> (done, ok)`` that runs physics steps ``start`` to ``stop - 1``
        (counted from 0) with the binding installed, and stops early (ok False) when a step leaves a state that
        fails the runner's checks (not finite, a time off the step grid) or MuJoCo warns.
    """

    def __init__(self, model, data, controller, *, log_capacity: int, qpos=None, dof=None, actuators=None,
                 perturbation=None, control_steps: int | None = None, steps: int | None = None,
                 hooks: bool = False):
        import mujoco

        steps = max(1, log_capacity) if steps is None else int(steps)
        why = refusal(controller, perturbation=perturbation, control_steps=control_steps, steps=steps, hooks=hooks)
        if why is not None:
            what = controller.name if isinstance(controller, UserController) else type(controller).__name__
            raise ParameterError(f"no compiled callback for {what}: {why} (use compiled=False)")
        wrapper, inner = _parts(controller)
        if qpos is None:
            h = Handles.of(model, inner.arm if type(inner) is PlannedController else None)
            qpos, dof, actuators = h.qpos, h.dof, h.actuators
        self.dispatch = _dispatcher(data_offsets(data))
        self.pointer = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(self.dispatch.address)
        self.model, self.data, self.controller, self.wrapper = model, data, inner, wrapper
        self.pending = None
        n, nu = _size(inner)
        item = np.dtype(np.float64).itemsize
        addr = ([data.qpos.ctypes.data + item * int(i) for i in qpos] + [data.qvel.ctypes.data + item * int(i) for i in dof]
                + [data.ctrl.ctypes.data + item * int(i) for i in actuators])
        c = np.zeros(CTX_SIZE)
        arrays = {"addr": np.array(addr, dtype=np.int64), "z": np.zeros(2 * n), "zm": np.zeros(2 * n),
                  "out": np.zeros(nu), "hold": np.zeros(nu), "swz": np.zeros(2 * n),
                  "log": np.zeros((max(1, log_capacity), arm_log_columns(n, nu)))}
        c[_S["n"]], c[_S["nu"]] = n, nu
        _kind_context(inner, c, arrays)
        if wrapper is not None:
            _disturbance_context(wrapper, c, arrays, steps)
        items = _pulses(perturbation)
        if items:
            _perturbation_context(items, c, arrays, data, dof)
        c[_S["csteps"]] = 0 if control_steps is None else int(control_steps)
        dummy = {np.dtype(np.int64): np.zeros(1, dtype=np.int64), np.dtype(float): np.zeros(1)}
        int_arrays = ("active", "passive", "addr", "pjoints", "pgroups", "qfrc")
        self.arrays = {}  # kept alive (and at fixed addresses) as long as the binding
        for name in ARRAYS:
            dtype = np.dtype(np.int64) if name in int_arrays else np.dtype(float)
            a = arrays.get(name)
            a = dummy[dtype] if a is None else a
            if a.dtype != dtype or not a.flags.c_contiguous:
                if name in ("dstate", "hist"):  # pragma: no cover - the wrapper's own arrays are C float arrays
                    raise RuntimeError(f"the Disturbed array {name} is not a C-contiguous float64 array")
                a = np.ascontiguousarray(a, dtype=dtype)
            self.arrays[name] = a
            c[_A_PTR[name]] = float(a.ctypes.data)
            assert int(c[_A_PTR[name]]) == a.ctypes.data  # addresses are < 2**53, exact in float64
        self.log = self.arrays["log"]
        c[_S["stages"]] = 4.0 if model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 else 1.0
        self.stages = int(c[_S["stages"]])
        c[_S["cap"]] = self.log.shape[0]
        self.ctx = c
        self.slot = None
        self.stepper = self._robust2_steps if _KIND_OF[type(inner)] == "robust2" else None
        if self.stepper is not None:
            warnings = data.warning.number  # int32 counters, one per kind of MuJoCo warning
            self._warnings = warnings.ctypes.data + warnings.strides[0] * np.arange(len(warnings), dtype=np.int64)
            self._time, self._timestep = data._address + data_offsets(data)["time"], float(model.opt.timestep)

    def _robust2_steps(self, start: int, stop: int) -> tuple[int, bool]:
        """Physics steps ``start`` to ``stop - 1`` of robust2 (:func:`_robust2_steps`: each step's start and
        ``mj_step`` in compiled code; the events a step's start leaves -- the switch, a redesign, room for the
        identifier's next sample -- in Python, :meth:`~acrobot_mj.controllers.adaptive.RobustController.handle`).
        Returns ``(steps done, ok)``: not ok when the state a step left fails the runner's checks (not finite, a
        time off the step grid) or MuJoCo warned."""
        inner, step, resume = self.controller, start, False
        inner.hook()
        state, est, S = inner.kernel_arrays[:3]
        z, zm = self.arrays["z"], self.arrays["zm"]
        while True:
            step, status, flags = _robust2_steps(_mj_step_address(), self.model._address, self.data._address,
                                                 int(self.ctx.ctypes.data), self._time, self._warnings, z, zm,
                                                 state, est, inner.identifier.counts, inner.identifier.store, S,
                                                 step, stop, self._timestep, resume)
            if status != 1:
                return step, status == 0
            inner.handle(flags, self.data.time)  # may grow the identifier's store: read again
            resume = True

    @property
    def bad_torque_time(self) -> float | None:
        """Time [s] of the first torque that MuJoCo refuses (non-finite or huge), or None."""
        return float(self.ctx[_S["bad_t"]]) if self.ctx[_S["bad"]] != 0.0 else None

    @property
    def calls(self) -> int:
        return int(self.ctx[_S["calls"]])

    def register(self) -> None:
        with _lock:
            free = np.flatnonzero(_table[:, 0] == 0)
            if free.size == 0:
                raise RuntimeError(f"more than {MAX_BINDINGS} compiled controllers installed at once")
            self.slot = int(free[0])
            _table[self.slot, 1] = self.ctx.ctypes.data
            _table[self.slot, 0] = self.data._address

    def unregister(self) -> None:
        with _lock:
            if self.slot is not None:
                _table[self.slot] = 0
                self.slot = None
        self.sync()
        if self.ctx[_S["overrun"]] != 0.0 and self.pending is None:
            self.pending = ParameterError(f"the compiled callback served more steps than the {len(self.arrays['noise'])}"
                                          " its disturbance's noise was drawn for; give steps= (or log_capacity)")

    def __call__(self, model, data) -> None:
        """Run the compiled callback from Python (used when a Python dispatcher is installed)."""
        self.pointer(model._address, data._address)

    def sync(self) -> None:
        """Copy the latched switch back into the Python controller (a Disturbed's state is its own arrays)."""
        c = self.ctx
        if c[_S["phase"]] != 0.0 and self.controller.switch is None:
            self.controller.switch = SwitchEvent(float(c[_S["switch_t"]]), tuple(float(x) for x in self.arrays["swz"]))
