"""A compiled MuJoCo control callback for :class:`~acrobot_mj.controllers.paper.HybridController` (numba ``cfunc``).

Why: MuJoCo calls ``mjcb_control`` at each of the 4 RK4 stages. A Python callback pays the Python call, small
array reads and the controller arithmetic each time, which makes the closed loop ~7x slower than MuJoCo's bare
step on this model. This module compiles one C-ABI dispatcher from the *same* ``@jitable`` functions the
Python controller uses (:func:`~acrobot_mj.controllers.trajectory.planned_terms`,
:func:`~acrobot_mj.controllers.paper.pd_tracking_torque`, :func:`~acrobot_mj.controllers.paper.in_box`,
:func:`~acrobot_mj.controllers.paper.pole_placement_torque`), so the closed loop runs at nearly the bare rate and computes
the same numbers (``tests/test_fastcb.py`` compares the logs).

How: the dispatcher receives ``(mjModel*, mjData*)``. It looks the ``mjData*`` up in a process-wide table of
bindings (at most :data:`MAX_BINDINGS`), each pointing to a float64 context array (controller parameters, the
latched phase and the per-step log). The state and control are read and written at the
element addresses of ``qpos``, ``qvel`` and ``ctrl`` (fixed for an ``MjData``'s lifetime, stored in the
context); ``time`` is read at its byte offset inside this MuJoCo build's ``mjData``, found once per process by
locating a sentinel written to it (:func:`data_offsets`) and verified at every binding. An ``mjData`` that is not in the
table is left untouched. On the first (stage-1) call of every step the dispatcher logs (t, z, tau, phase).
"""

from __future__ import annotations

import ctypes
import math
import threading

import numpy as np

__all__ = ["MAX_BINDINGS", "CompiledBinding", "available", "data_offsets", "supports"]

MAX_BINDINGS = 16

# context layout (float64 slots)
_K0, _KK0, _TR0, _KP, _KD, _AL0, _Q1E, _REM = 0, 5, 9, 14, 15, 16, 20, 21
_PHASE, _SWT, _SWZ0, _CALLS, _CAP, _LOG, _STAGES = 22, 23, 24, 28, 29, 30, 31
_BAD = 32  # 1 once the controller produced a torque MuJoCo will refuse (non-finite or > 1e10), then its time
_ADDR = 34  # addresses of qpos[shoulder], qpos[elbow], qvel[shoulder], qvel[elbow], ctrl[elbow motor]
CTX_SIZE = 39
LOG_COLUMNS = 7  # t, q1, q2, q1dot, q2dot, tau, phase

_table = np.zeros((MAX_BINDINGS, 2), dtype=np.int64)  # (mjData address, context address); fixed address
_lock = threading.Lock()
_compiled = {}


def available() -> bool:
    """Whether numba is importable (the compiled callback needs it)."""
    try:
        import numba  # noqa: F401
    except ImportError:  # pragma: no cover
        return False
    return True


def supports(controller) -> bool:
    """Whether ``controller`` has a compiled callback: exactly the paper's HybridController."""
    from acrobot_mj.controllers.paper import HybridController

    return type(controller) is HybridController and available()


_offsets_cache: dict = {}
_SENTINEL = 8.125e17 + 0.5  # exactly representable in float64, never a real simulation time
_SCAN_CHUNK = 4096  # bytes
_SCAN_LIMIT = 1 << 20  # bytes; mjData's fixed part is ~161 kB in MuJoCo 4.0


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


def _dispatcher(off: dict):
    """Compile (once per process and layout) the C-ABI dispatcher ``void cb(mjModel*, mjData*)``."""
    key = tuple(sorted(off.items()))
    if key in _compiled:
        return _compiled[key]
    import numba
    from numba import types
    from numba.extending import intrinsic

    from acrobot_mj.controllers.paper import in_box, pd_tracking_torque, pole_placement_torque
    from acrobot_mj.arm.paper_model import Coefficients
    from acrobot_mj.controllers.trajectory import planned_terms

    def pointer_from_int(dtype):
        """An intrinsic turning an integer address into a typed pointer (``dtype*``) in compiled code."""

        @intrinsic
        def to_pointer(typingctx, addr):
            sig = types.CPointer(dtype)(addr)

            def codegen(context, builder, signature, args):
                return builder.inttoptr(args[0], context.get_value_type(types.CPointer(dtype)))

            return sig, codegen

        return to_pointer

    f64p = pointer_from_int(types.float64)
    i64p = pointer_from_int(types.int64)

    table_addr = _table.ctypes.data
    n_bind = MAX_BINDINGS
    o_time = off["time"]

    @numba.cfunc(types.void(types.int64, types.int64))
    def dispatch(mp, dp):
        table = numba.carray(i64p(table_addr), (n_bind * 2,))
        ctx_addr = 0
        for i in range(n_bind):
            if table[2 * i] == dp:
                ctx_addr = table[2 * i + 1]
                break
        if ctx_addr == 0:
            return
        c = numba.carray(f64p(ctx_addr), (CTX_SIZE,))
        t = f64p(dp + o_time)[0]
        q1 = f64p(int(c[_ADDR]))[0]  # qpos[shoulder]
        q2 = f64p(int(c[_ADDR + 1]))[0]  # qpos[elbow]
        qd1 = f64p(int(c[_ADDR + 2]))[0]  # qvel[shoulder]
        qd2 = f64p(int(c[_ADDR + 3]))[0]  # qvel[elbow]
        u = f64p(int(c[_ADDR + 4]))  # ctrl[elbow motor]
        if c[_PHASE] == 0.0 and in_box(q1, q2, qd1, qd2, c[_Q1E], c[_TR0 + 4], c[_AL0], c[_AL0 + 1], c[_AL0 + 2],
                                       c[_AL0 + 3], c[_REM] != 0.0):
            c[_PHASE] = 1.0
            c[_SWT] = t
            c[_SWZ0], c[_SWZ0 + 1], c[_SWZ0 + 2], c[_SWZ0 + 3] = q1, q2, qd1, qd2
        if c[_PHASE] == 0.0:
            r, rd, rdd = planned_terms(t, c[_TR0], c[_TR0 + 1], c[_TR0 + 2], c[_TR0 + 3], c[_TR0 + 4])
            k = Coefficients(c[_K0], c[_K0 + 1], c[_K0 + 2], c[_K0 + 3], c[_K0 + 4])
            tau = pd_tracking_torque(q1, q2, qd1, qd2, r, rd, rdd, c[_KP], c[_KD], k)
        else:
            tau = pole_placement_torque(q1, q2, qd1, qd2, c[_KK0], c[_KK0 + 1], c[_KK0 + 2], c[_KK0 + 3])
        u[0] = tau
        if not abs(tau) < 1e10 and c[_BAD] == 0.0:  # MuJoCo's mjMAXVAL: it would zero ctrl and warn
            c[_BAD], c[_BAD + 1] = 1.0, t
        calls = int(c[_CALLS])
        c[_CALLS] = calls + 1.0
        stages = int(c[_STAGES])
        if calls % stages == 0:  # the first stage of a step: the state at the step's start time
            row = calls // stages
            if row < int(c[_CAP]):
                log = numba.carray(f64p(int(c[_LOG])), (int(c[_CAP]), LOG_COLUMNS))
                log[row, 0] = t
                log[row, 1], log[row, 2], log[row, 3], log[row, 4] = q1, q2, qd1, qd2
                log[row, 5] = tau
                log[row, 6] = c[_PHASE]

    _compiled[key] = dispatch
    return dispatch


class CompiledBinding:
    """The compiled callback state of one (controller, MjData) pair; see :func:`acrobot_mj.sim.runner.installed`.

    Attributes:
      log: (capacity, 7) array filled by the callback, one row per step: t, q1, q2, q1dot, q2dot, tau, phase.
      address: the C function pointer of the dispatcher (for ``mujoco.set_mjcb_control``).
    """

    def __init__(self, model, data, controller, *, log_capacity: int):
        import mujoco

        if not supports(controller):
            from acrobot_mj.errors import ParameterError

            raise ParameterError(f"no compiled callback for {type(controller).__name__}; only the paper's"
                                 " HybridController has one (use compiled=False)")
        off = data_offsets(data)
        self.dispatch = _dispatcher(off)
        self.pointer = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(self.dispatch.address)
        self.model, self.data = model, data
        self.controller = controller
        self.pending = None  # never set: the compiled callback does not raise
        self.log = np.zeros((max(1, log_capacity), LOG_COLUMNS))
        c = np.zeros(CTX_SIZE)
        c[_K0:_K0 + 5] = controller._k
        c[_KK0:_KK0 + 4] = controller._K
        tr = controller.trajectory
        c[_TR0:_TR0 + 5] = (tr.p1, tr.p2, tr.p3, tr.q2s, tr.q2e)
        c[_KP], c[_KD] = controller.Kp, controller.Kd
        c[_AL0:_AL0 + 4] = controller.alpha
        c[_Q1E] = controller.q1e
        c[_REM] = 1.0 if controller.switching == "rem" else 0.0
        if controller.switch is not None:
            c[_PHASE], c[_SWT] = 1.0, controller.switch.time
            c[_SWZ0:_SWZ0 + 4] = controller.switch.state
        from acrobot_mj.arm.model import Handles

        h = Handles.of(model)
        item = np.dtype(np.float64).itemsize
        addresses = [data.qpos.ctypes.data + item * int(h.qpos[0]), data.qpos.ctypes.data + item * int(h.qpos[1]),
                     data.qvel.ctypes.data + item * int(h.dof[0]), data.qvel.ctypes.data + item * int(h.dof[1]),
                     data.ctrl.ctypes.data + item * int(h.actuator)]
        c[_ADDR:_ADDR + 5] = addresses
        assert [int(x) for x in c[_ADDR:_ADDR + 5]] == addresses  # addresses are < 2**53, exact in float64
        c[_STAGES] = 4.0 if model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 else 1.0
        self.stages = int(c[_STAGES])
        c[_CAP] = self.log.shape[0]
        c[_LOG] = float(self.log.ctypes.data)
        assert int(c[_LOG]) == self.log.ctypes.data  # addresses are < 2**53, exact in float64
        self.ctx = c
        self.slot = None

    @property
    def bad_torque_time(self) -> float | None:
        """Time [s] of the first torque that MuJoCo refuses (non-finite or huge), or None."""
        return float(self.ctx[_BAD + 1]) if self.ctx[_BAD] != 0.0 else None

    @property
    def calls(self) -> int:
        return int(self.ctx[_CALLS])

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
        from acrobot_mj.controllers.paper import SwitchEvent

        c = self.ctx
        if c[_PHASE] != 0.0 and self.controller.switch is None:
            self.controller.switch = SwitchEvent(float(c[_SWT]), tuple(float(x) for x in c[_SWZ0:_SWZ0 + 4]))


# --- the compiled callback of the paper's method on any arm (acrobot_mj.controllers.planned) -------------------

_arm_table = np.zeros((MAX_BINDINGS, 2), dtype=np.int64)  # (mjData address, context address)
# context slots: scalars, then the addresses of the arrays the callback reads and writes
_A_N, _A_NU, _A_PHASE, _A_SWT, _A_CALLS, _A_CAP, _A_STAGES, _A_BAD, _A_BADT, _A_KP, _A_KD, _A_REM = range(12)
_A_ARRAYS = ("H", "gbeta", "damping", "active", "passive", "K", "plan", "qe", "alpha", "addr", "q", "qd", "out",
             "v", "work", "pwork", "swz", "log")
_A_PTR = {name: 12 + i for i, name in enumerate(_A_ARRAYS)}
ARM_CTX_SIZE = 12 + len(_A_ARRAYS)


def arm_log_columns(n: int, nu: int) -> int:
    """Columns of the compiled arm callback's log: t, q (n), qdot (n), tau (nu), phase."""
    return 2 + 2 * n + nu


def supports_arm(controller) -> bool:
    """Whether ``controller`` has a compiled arm callback: exactly :class:`~acrobot_mj.controllers.planned.PlannedController`."""
    from acrobot_mj.controllers.planned import PlannedController

    return type(controller) is PlannedController and available()


def _arm_dispatcher(off: dict):
    """Compile (once per process and layout) the C-ABI dispatcher of :class:`ArmCompiledBinding`."""
    key = ("arm",) + tuple(sorted(off.items()))
    if key in _compiled:
        return _compiled[key]
    import numba
    from numba import types
    from numba.extending import intrinsic

    from acrobot_mj.arm.dynamics import ArmTerms
    from acrobot_mj.controllers.planned import balancing_torque_kernel, in_box_kernel, tracking_torque_kernel

    def pointer_from_int(dtype):
        @intrinsic
        def to_pointer(typingctx, addr):
            sig = types.CPointer(dtype)(addr)

            def codegen(context, builder, signature, args):
                return builder.inttoptr(args[0], context.get_value_type(types.CPointer(dtype)))

            return sig, codegen

        return to_pointer

    f64p = pointer_from_int(types.float64)
    i64p = pointer_from_int(types.int64)
    table_addr = _arm_table.ctypes.data
    n_bind = MAX_BINDINGS
    o_time = off["time"]
    _p_H = _A_PTR["H"]
    _p_K = _A_PTR["K"]
    _p_active = _A_PTR["active"]
    _p_addr = _A_PTR["addr"]
    _p_alpha = _A_PTR["alpha"]
    _p_damping = _A_PTR["damping"]
    _p_gbeta = _A_PTR["gbeta"]
    _p_log = _A_PTR["log"]
    _p_out = _A_PTR["out"]
    _p_passive = _A_PTR["passive"]
    _p_plan = _A_PTR["plan"]
    _p_pwork = _A_PTR["pwork"]
    _p_q = _A_PTR["q"]
    _p_qd = _A_PTR["qd"]
    _p_qe = _A_PTR["qe"]
    _p_swz = _A_PTR["swz"]
    _p_v = _A_PTR["v"]
    _p_work = _A_PTR["work"]
    size = ARM_CTX_SIZE

    @numba.cfunc(types.void(types.int64, types.int64), error_model="numpy")
    def dispatch(mp, dp):
        table = numba.carray(i64p(table_addr), (n_bind * 2,))
        ctx_addr = 0
        for i in range(n_bind):
            if table[2 * i] == dp:
                ctx_addr = table[2 * i + 1]
                break
        if ctx_addr == 0:
            return
        c = numba.carray(f64p(ctx_addr), (size,))
        n, nu = int(c[_A_N]), int(c[_A_NU])
        t = f64p(dp + o_time)[0]
        k = ArmTerms(numba.carray(f64p(int(c[_p_H])), (n, n)), numba.carray(f64p(int(c[_p_gbeta])), (n,)),
                     numba.carray(f64p(int(c[_p_damping])), (n,)), numba.carray(i64p(int(c[_p_active])), (nu,)),
                     numba.carray(i64p(int(c[_p_passive])), (n - nu,)))
        addr = numba.carray(i64p(int(c[_p_addr])), (2 * n + nu,))
        q = numba.carray(f64p(int(c[_p_q])), (n,))
        qd = numba.carray(f64p(int(c[_p_qd])), (n,))
        out = numba.carray(f64p(int(c[_p_out])), (nu,))
        for i in range(n):
            q[i] = f64p(addr[i])[0]
            qd[i] = f64p(addr[n + i])[0]
        if c[_A_PHASE] == 0.0:
            qe = numba.carray(f64p(int(c[_p_qe])), (n,))
            alpha = numba.carray(f64p(int(c[_p_alpha])), (2 * n,))
            if in_box_kernel(q, qd, qe, alpha, c[_A_REM] != 0.0):
                c[_A_PHASE] = 1.0
                c[_A_SWT] = t
                swz = numba.carray(f64p(int(c[_p_swz])), (2 * n,))
                for i in range(n):
                    swz[i] = q[i]
                    swz[n + i] = qd[i]
        if c[_A_PHASE] == 0.0:
            plan = numba.carray(f64p(int(c[_p_plan])), (nu, 5))
            v = numba.carray(f64p(int(c[_p_v])), (nu,))
            work = numba.carray(f64p(int(c[_p_work])), (n + 4, n))
            pwork = numba.carray(f64p(int(c[_p_pwork])), (n + 2, n))
            tracking_torque_kernel(k, t, q, qd, plan, c[_A_KP], c[_A_KD], out, v, work, pwork)
        else:
            K = numba.carray(f64p(int(c[_p_K])), (nu, 2 * n))
            balancing_torque_kernel(K, q, qd, out)
        for a in range(nu):
            f64p(addr[2 * n + a])[0] = out[a]
            if not abs(out[a]) < 1e10 and c[_A_BAD] == 0.0:  # MuJoCo's mjMAXVAL: it would zero ctrl and warn
                c[_A_BAD], c[_A_BADT] = 1.0, t
        calls = int(c[_A_CALLS])
        c[_A_CALLS] = calls + 1.0
        stages = int(c[_A_STAGES])
        if calls % stages == 0:  # the first stage of a step: the state at the step's start time
            row = calls // stages
            if row < int(c[_A_CAP]):
                cols = 2 + 2 * n + nu
                log = numba.carray(f64p(int(c[_p_log])), (int(c[_A_CAP]), cols))
                log[row, 0] = t
                for i in range(n):
                    log[row, 1 + i] = q[i]
                    log[row, 1 + n + i] = qd[i]
                for a in range(nu):
                    log[row, 1 + 2 * n + a] = out[a]
                log[row, cols - 1] = c[_A_PHASE]

    _compiled[key] = dispatch
    return dispatch


class ArmCompiledBinding:
    """The compiled callback of one (:class:`~acrobot_mj.controllers.planned.PlannedController`, MjData) pair.

    Attributes:
      log: (capacity, :func:`arm_log_columns`) array filled by the callback, one row per step.
      qpos, dof, actuators: the model addresses of the arm's joints and motors.
    """

    def __init__(self, model, data, controller, *, qpos, dof, actuators, log_capacity: int):
        import mujoco

        if not supports_arm(controller):
            from acrobot_mj.errors import ParameterError

            raise ParameterError(f"no compiled arm callback for {type(controller).__name__} (use compiled=False)")
        self.dispatch = _arm_dispatcher(data_offsets(data))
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
            free = np.flatnonzero(_arm_table[:, 0] == 0)
            if free.size == 0:
                raise RuntimeError(f"more than {MAX_BINDINGS} compiled arm controllers installed at once")
            self.slot = int(free[0])
            _arm_table[self.slot, 1] = self.ctx.ctypes.data
            _arm_table[self.slot, 0] = self.data._address

    def unregister(self) -> None:
        with _lock:
            if self.slot is not None:
                _arm_table[self.slot] = 0
                self.slot = None
        self.sync()

    def __call__(self, model, data) -> None:
        """Run the compiled callback from Python (used when a Python dispatcher is installed)."""
        self.pointer(model._address, data._address)

    def sync(self) -> None:
        """Copy the latched switch back into the Python controller."""
        from acrobot_mj.controllers.paper import SwitchEvent

        c = self.ctx
        if c[_A_PHASE] != 0.0 and self.controller.switch is None:
            self.controller.switch = SwitchEvent(float(c[_A_SWT]), tuple(float(x) for x in self.arrays["swz"]))
