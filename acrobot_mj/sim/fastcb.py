"""A compiled MuJoCo control callback for the paper's method on any arm (numba ``cfunc``):
:class:`~acrobot_mj.controllers.planned.PlannedController`, and the paper's
:class:`~acrobot_mj.controllers.paper.HybridController`, its two-link case.

Why: MuJoCo calls ``mjcb_control`` at each of the 4 RK4 stages. A Python callback pays the Python call, small
array reads and the controller arithmetic each time, which makes the closed loop ~7x slower than MuJoCo's bare
step on the Acrobot. This module compiles one C-ABI dispatcher from the *same* ``@jitable`` kernels the
Python controller uses (:func:`~acrobot_mj.controllers.planned.tracking_torque_kernel`,
:func:`~acrobot_mj.controllers.planned.in_box_kernel`, :func:`~acrobot_mj.controllers.planned.balancing_torque_kernel`
on the n-link model :mod:`acrobot_mj.arm.dynamics`), so the closed loop runs at nearly the bare rate and computes
the same numbers (``tests/test_fastcb.py`` and ``tests/test_planned.py`` compare the logs).

How: the dispatcher receives ``(mjModel*, mjData*)``. It looks the ``mjData*`` up in a process-wide table of
bindings (at most :data:`MAX_BINDINGS`), each pointing to a float64 context array (the arm's size, the gains,
the latched phase, and the addresses of the arrays it reads and writes: the model's terms, the plan, scratch
space and the per-step log). The state and controls are read and written at the element addresses of
``qpos``, ``qvel`` and ``ctrl`` (fixed for an ``MjData``'s lifetime, stored in the context); ``time`` is read at
its byte offset inside this MuJoCo build's ``mjData``, found once per process by locating a sentinel written to
it (:func:`data_offsets`) and verified at every binding. An ``mjData`` that is not in the table is left
untouched. On the first (stage-1) call of every step the dispatcher logs (t, z, tau, phase).
"""

from __future__ import annotations

import ctypes
import math
import threading

import numpy as np

from acrobot_mj.sim._callback import ARRAYS as _A_ARRAYS, CTX_SIZE as ARM_CTX_SIZE, SLOTS, serve_c
from acrobot_mj.arm.model import Handles
from acrobot_mj.controllers.paper import HybridController, SwitchEvent
from acrobot_mj.controllers.planned import PlannedController
from acrobot_mj.controllers.protocol import UserController
from acrobot_mj.errors import ParameterError

__all__ = ["MAX_BINDINGS", "CompiledBinding", "available", "arm_log_columns", "data_offsets", "supports"]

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
# context slots (acrobot_mj.sim._callback): scalars, then the addresses of the arrays the callback reads and writes
(_A_N, _A_NU, _A_PHASE, _A_SWT, _A_CALLS, _A_CAP, _A_STAGES, _A_BAD, _A_BADT, _A_KP, _A_KD, _A_REM) = SLOTS
_A_PTR = {name: 12 + i for i, name in enumerate(_A_ARRAYS)}


def arm_log_columns(n: int, nu: int) -> int:
    """Columns of the compiled arm callback's log: t, q (n), qdot (n), tau (nu), phase."""
    return 2 + 2 * n + nu


def supports(controller) -> bool:
    """Whether ``controller`` has a compiled callback: exactly :class:`~acrobot_mj.controllers.planned.PlannedController`
    or the paper's :class:`~acrobot_mj.controllers.paper.HybridController` (which runs one)."""
    return type(controller) in (PlannedController, HybridController) and available()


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


class CompiledBinding:
    """The compiled callback of one (controller, MjData) pair; see :func:`acrobot_mj.sim.runner.bound`.

    ``controller``: a :class:`~acrobot_mj.controllers.planned.PlannedController` on the arm of the model, whose
    joints and motors are at ``qpos``, ``dof``, ``actuators`` (default: :class:`~acrobot_mj.arm.model.Handles`
    of the model and the controller's arm); or the paper's :class:`~acrobot_mj.controllers.paper.HybridController`
    (its :attr:`planned` runs).

    Attributes:
      log: (capacity, :func:`arm_log_columns`) array filled by the callback, one row per step: t, q, qdot, tau,
        phase (for the Acrobot: t, q1, q2, q1dot, q2dot, tau, phase).
      controller: the PlannedController that runs; its switch is kept in sync.
    """

    def __init__(self, model, data, controller, *, log_capacity: int, qpos=None, dof=None, actuators=None):
        import mujoco

        if not supports(controller):
            what = controller.name if isinstance(controller, UserController) else type(controller).__name__
            raise ParameterError(f"no compiled callback for {what}; only the paper's method"
                                 " (HybridController, PlannedController) has one (use compiled=False)")
        if isinstance(controller, HybridController):
            controller = controller.planned
        if qpos is None:
            h = Handles.of(model, controller.arm)
            qpos, dof, actuators = h.qpos, h.dof, h.actuators
        self.dispatch = _dispatcher(data_offsets(data))
        self.pointer = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(self.dispatch.address)
        self.model, self.data, self.controller = model, data, controller
        self.pending = None
        arm, k = controller.arm, controller.terms
        n, nu = arm.n, len(arm.active)
        item = np.dtype(np.float64).itemsize
        addr = ([data.qpos.ctypes.data + item * int(i) for i in qpos] + [data.qvel.ctypes.data + item * int(i) for i in dof]
                + [data.ctrl.ctypes.data + item * int(i) for i in actuators])
        self.arrays = {  # kept alive (and at fixed addresses) as long as the binding
            "H": np.ascontiguousarray(k.H, dtype=float), "gbeta": np.ascontiguousarray(k.gbeta, dtype=float),
            "damping": np.ascontiguousarray(k.damping, dtype=float),
            "active": np.ascontiguousarray(k.active, dtype=np.int64),
            "passive": np.ascontiguousarray(k.passive, dtype=np.int64),
            "K": np.ascontiguousarray(controller.K, dtype=float), "plan": np.ascontiguousarray(controller._plan),
            "qe": np.ascontiguousarray(controller.qe), "alpha": np.ascontiguousarray(controller._alpha),
            "addr": np.array(addr, dtype=np.int64), "q": np.zeros(n), "qd": np.zeros(n), "out": np.zeros(nu),
            "v": np.zeros(nu), "work": np.zeros((n + 4, n)), "pwork": np.zeros((n + 2, n)), "swz": np.zeros(2 * n),
            "log": np.zeros((max(1, log_capacity), arm_log_columns(n, nu))),
        }
        self.log = self.arrays["log"]
        c = np.zeros(ARM_CTX_SIZE)
        c[_A_N], c[_A_NU] = n, nu
        c[_A_KP], c[_A_KD] = controller.Kp, controller.Kd
        c[_A_REM] = 1.0 if controller.switching == "rem" else 0.0
        if controller.switch is not None:
            c[_A_PHASE], c[_A_SWT] = 1.0, controller.switch.time
            self.arrays["swz"][:] = controller.switch.state
        for name, a in self.arrays.items():
            c[_A_PTR[name]] = float(a.ctypes.data)
            assert int(c[_A_PTR[name]]) == a.ctypes.data  # addresses are < 2**53, exact in float64
        c[_A_STAGES] = 4.0 if model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 else 1.0
        self.stages = int(c[_A_STAGES])
        c[_A_CAP] = self.log.shape[0]
        self.ctx = c
        self.slot = None

    @property
    def bad_torque_time(self) -> float | None:
        """Time [s] of the first torque that MuJoCo refuses (non-finite or huge), or None."""
        return float(self.ctx[_A_BADT]) if self.ctx[_A_BAD] != 0.0 else None

    @property
    def calls(self) -> int:
        return int(self.ctx[_A_CALLS])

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

    def __call__(self, model, data) -> None:
        """Run the compiled callback from Python (used when a Python dispatcher is installed)."""
        self.pointer(model._address, data._address)

    def sync(self) -> None:
        """Copy the latched switch back into the Python controller."""
        c = self.ctx
        if c[_A_PHASE] != 0.0 and self.controller.switch is None:
            self.controller.switch = SwitchEvent(float(c[_A_SWT]), tuple(float(x) for x in self.arrays["swz"]))
