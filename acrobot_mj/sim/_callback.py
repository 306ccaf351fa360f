"""The compiled callback's work, as a cached numba function (:mod:`acrobot_mj.sim.fastcb` wraps it in a small
C-ABI ``cfunc``): find this ``mjData``'s context in the binding table, read the state, run the step's part of the
disturbance (:class:`~acrobot_mj.sim.disturb.Disturbed`), compute the torques of the context's controller kind,
hold them over a control period, write ``ctrl`` and the perturbations' ``qfrc_applied``, and log the step.

The controller kinds (:data:`KINDS`) and the disturbances compute with the same ``@jitable`` kernels as the Python
classes (:mod:`acrobot_mj.controllers.planned`, :func:`acrobot_mj.controllers.energy.spong_kernel`,
:func:`acrobot_mj.controllers.tvlqr.tvlqr_kernel`, :mod:`acrobot_mj.sim.disturb`). A new kind is a branch of
:func:`control` here and its context in :mod:`acrobot_mj.sim.fastcb`.

Everything per process (the table's address, ``mjData.time``'s offset) is an argument, so the function is
compiled once per install and loaded from numba's disk cache afterwards (it inlines the controllers and the
model: tens of seconds to compile, where the ``cfunc`` wrapper takes well under one).
"""

from __future__ import annotations

import math

import numba
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from acrobot_mj.arm.dynamics import ArmTerms
from acrobot_mj.arm.paper_model import Coefficients
from acrobot_mj.controllers.adaptive import STATE_NAMES as ROBUST_STATE_NAMES, STATE_SIZE as ROBUST_STATE_SIZE
from acrobot_mj.controllers.adaptive import call_kernel
from acrobot_mj.controllers.energy import spong_kernel
from acrobot_mj.controllers.planned import balancing_torque_kernel, in_box_kernel, tracking_torque_kernel
from acrobot_mj.controllers.tvlqr import tvlqr_kernel
from acrobot_mj.sim.disturb import (STATE_SIZE, applied_kernel, begin_step_kernel, gauss_pulses_kernel, held_column,
                                    measure_kernel)

__all__ = ["serve", "serve_c", "step_start", "KINDS", "ARRAYS", "SLOTS", "SLOT_NAMES", "CTX_SIZE", "SPONG_PARAMS",
           "TVLQR_PARAMS", "i32p", "call_pp"]

#: controller kinds: the paper's method on any arm, Spong's energy swing-up, the TVLQR swing-up, and robust2's calls
#: (two-link; its once-a-step part, :func:`acrobot_mj.controllers.adaptive.start_kernel`, runs before each step:
#: :mod:`acrobot_mj.sim.fastcb`'s step loop)
KINDS = ("planned", "spong", "tvlqr", "robust2")
#: the context's scalar slots (a float64 array): the arm's size, the latch, counters, the planned kind's gains,
#: the kind, the disturbance (0 none, 1 a Disturbed), its delay [steps], k, flags and limit [N m], the rows of
#: drawn noise (0: none drawn), the control period [steps] (0: every call) and the held phase, the perturbations
#: (Gaussian pulse groups, whether a pulse array is held, its columns and sample time [s]), a noise overrun flag,
#: the lengths of robust2's estimator array
SLOT_NAMES = ("n", "nu", "phase", "switch_t", "calls", "cap", "stages", "bad", "bad_t", "kp", "kd", "rem", "kind",
              "dist", "delay", "k", "respond", "noisy_v", "noisy_u", "limit", "noise_rows", "csteps", "held_phase",
              "groups", "held", "held_cols", "held_dt", "pert", "overrun", "est_size")
SLOTS = tuple(range(len(SLOT_NAMES)))
(_N, _NU, _PHASE, _SWT, _CALLS, _CAP, _STAGES, _BAD, _BADT, _KP, _KD, _REM, _KIND, _DIST, _DELAY, _K, _RESPOND,
 _NOISY_V, _NOISY_U, _LIMIT, _NOISE_ROWS, _CSTEPS, _HELD_PHASE, _GROUPS, _HELD, _HELD_COLS, _HELD_DT, _PERT,
 _OVERRUN, _EST_SIZE) = SLOTS
#: the arrays the callback reads and writes, by address (after the scalar slots)
ARRAYS = ("H", "gbeta", "damping", "active", "passive", "K", "plan", "qe", "alpha", "addr", "z", "zm", "out", "v",
          "work", "pwork", "swz", "log", "kpar", "S", "plan_z", "plan_v", "gains", "dstate", "hist", "noise",
          "ptab", "pjoints", "pgroups", "gsum", "held_values", "hforce", "force", "qfrc", "hold", "r2", "r2est")
CTX_SIZE = len(SLOTS) + len(ARRAYS)
#: the kind parameters (``kpar``) of "spong" and "tvlqr": the model's coefficients (a, b, c, d1, d2), then
SPONG_PARAMS = ("a", "b", "c", "d1", "d2", "k_e", "k_p", "k_d", "E_desired", "threshold", "limit")
TVLQR_PARAMS = ("a", "b", "c", "d1", "d2", "t_f", "dt", "grid", "limit")
_P = {name: len(SLOTS) + i for i, name in enumerate(ARRAYS)}
_p_H, _p_gbeta, _p_damping, _p_active, _p_passive = _P["H"], _P["gbeta"], _P["damping"], _P["active"], _P["passive"]
_p_K, _p_plan, _p_qe, _p_alpha, _p_addr, _p_z, _p_zm = (_P["K"], _P["plan"], _P["qe"], _P["alpha"], _P["addr"],
                                                        _P["z"], _P["zm"])
_p_out, _p_v, _p_work, _p_pwork, _p_swz, _p_log = _P["out"], _P["v"], _P["work"], _P["pwork"], _P["swz"], _P["log"]
_p_kpar, _p_S, _p_plan_z, _p_plan_v, _p_gains = _P["kpar"], _P["S"], _P["plan_z"], _P["plan_v"], _P["gains"]
_p_dstate, _p_hist, _p_noise = _P["dstate"], _P["hist"], _P["noise"]
_p_ptab, _p_pjoints, _p_pgroups, _p_gsum = _P["ptab"], _P["pjoints"], _P["pgroups"], _P["gsum"]
_p_held_values, _p_hforce, _p_force, _p_qfrc, _p_hold = (_P["held_values"], _P["hforce"], _P["force"], _P["qfrc"],
                                                         _P["hold"])
_p_r2, _p_r2est = _P["r2"], _P["r2est"]
_SP = {name: i for i, name in enumerate(SPONG_PARAMS)}
_TV = {name: i for i, name in enumerate(TVLQR_PARAMS)}
_sp_ke, _sp_kp, _sp_kd, _sp_E, _sp_thr, _sp_lim = (_SP["k_e"], _SP["k_p"], _SP["k_d"], _SP["E_desired"],
                                                  _SP["threshold"], _SP["limit"])
_tv_tf, _tv_dt, _tv_grid, _tv_lim = _TV["t_f"], _TV["dt"], _TV["grid"], _TV["limit"]
_R2_GRID = ROBUST_STATE_NAMES.index("grid")  # robust2's plan intervals, in the controller's array


def _pointer(item, name: str):
    """An intrinsic ``name(addr)``: the integer address ``addr`` as a pointer to ``item`` (a numba type)."""

    def impl(typingctx, addr):
        sig = types.CPointer(item)(addr)

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(types.CPointer(item)))

        return sig, codegen

    impl.__name__ = impl.__qualname__ = name
    return intrinsic(impl)


f64p = _pointer(types.float64, "f64p")  # an integer address as a float64*
i64p = _pointer(types.int64, "i64p")  # as an int64*
i32p = _pointer(types.int32, "i32p")  # as an int32*


@intrinsic
def call_pp(typingctx, fn, a, b):
    """Call the C function ``void fn(void* a, void* b)`` at the integer address ``fn`` (e.g. MuJoCo's ``mj_step``
    on an ``mjModel*`` and an ``mjData*``)."""
    sig = types.void(fn, a, b)

    def codegen(context, builder, signature, args):
        ptr = ir.IntType(8).as_pointer()
        f = builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(), [ptr, ptr]).as_pointer())
        builder.call(f, [builder.inttoptr(args[1], ptr), builder.inttoptr(args[2], ptr)])
        return context.get_dummy_value()

    return sig, codegen


@numba.njit(cache=True, error_model="numpy")
def _latch(c, t, n, q, qd):
    """Record the switch: phase 1 from now on, its time t [s] and state."""
    c[_PHASE] = 1.0
    c[_SWT] = t
    swz = numba.carray(f64p(int(c[_p_swz])), (2 * n,))
    for i in range(n):
        swz[i] = q[i]
        swz[n + i] = qd[i]


@numba.njit(cache=True, error_model="numpy")
def control(c, t, n, nu, q, qd, out):
    """The torques (nu,) of the context's controller kind at time t [s] and measured state (q, qd) into out;
    returns the phase (latched in the context where the kind latches)."""
    kind = int(c[_KIND])
    if kind == 3:  # robust2: its arrays (the controller's and its estimator's); the estimate stands for the measurement
        r2 = numba.carray(f64p(int(c[_p_r2])), (ROBUST_STATE_SIZE,))
        est = numba.carray(f64p(int(c[_p_r2est])), (int(c[_EST_SIZE]),))
        grid = int(r2[_R2_GRID])
        tau, mode = call_kernel(r2, est, numba.carray(f64p(int(c[_p_S])), (4, 4)),
                                numba.carray(f64p(int(c[_p_plan_z])), (grid + 1, 4)),
                                numba.carray(f64p(int(c[_p_plan_v])), (grid + 1,)),
                                numba.carray(f64p(int(c[_p_gains])), (grid + 1, 4)), t, 0.0, 0.0, 0.0, 0.0)
        out[0] = tau
        return mode
    if kind == 0:  # planned: track the plan until (13) holds, then (19)
        phase = c[_PHASE]
        if phase == 0.0:
            qe = numba.carray(f64p(int(c[_p_qe])), (n,))
            alpha = numba.carray(f64p(int(c[_p_alpha])), (2 * n,))
            if in_box_kernel(q, qd, qe, alpha, c[_REM] != 0.0):
                phase = 1.0
                _latch(c, t, n, q, qd)
        if phase == 0.0:
            k = ArmTerms(numba.carray(f64p(int(c[_p_H])), (n, n)), numba.carray(f64p(int(c[_p_gbeta])), (n,)),
                         numba.carray(f64p(int(c[_p_damping])), (n,)), numba.carray(i64p(int(c[_p_active])), (nu,)),
                         numba.carray(i64p(int(c[_p_passive])), (n - nu,)))
            plan = numba.carray(f64p(int(c[_p_plan])), (nu, 5))
            v = numba.carray(f64p(int(c[_p_v])), (nu,))
            work = numba.carray(f64p(int(c[_p_work])), (n + 4, n))
            pwork = numba.carray(f64p(int(c[_p_pwork])), (n + 2, n))
            tracking_torque_kernel(k, t, q, qd, plan, c[_KP], c[_KD], out, v, work, pwork)
        else:
            K = numba.carray(f64p(int(c[_p_K])), (nu, 2 * n))
            balancing_torque_kernel(K, q, qd, out)
        return int(phase)
    p = numba.carray(f64p(int(c[_p_kpar])), (11,))
    k5 = Coefficients(p[0], p[1], p[2], p[3], p[4])
    K = numba.carray(f64p(int(c[_p_K])), (4,))
    if kind == 1:  # spong
        S = numba.carray(f64p(int(c[_p_S])), (4, 4))
        tau, ph = spong_kernel(q[0], q[1], qd[0], qd[1], K, S, p[_sp_thr], p[_sp_lim], k5, p[_sp_ke], p[_sp_kp],
                               p[_sp_kd], p[_sp_E])
    else:  # tvlqr
        grid = int(p[_tv_grid])
        plan_z = numba.carray(f64p(int(c[_p_plan_z])), (grid + 1, 4))
        plan_v = numba.carray(f64p(int(c[_p_plan_v])), (grid + 1,))
        gains = numba.carray(f64p(int(c[_p_gains])), (grid + 1, 4))
        tau, ph = tvlqr_kernel(t, q[0], q[1], qd[0], qd[1], c[_PHASE] != 0.0, plan_z, plan_v, gains, p[_tv_tf],
                               p[_tv_dt], grid, k5, K, p[_tv_lim])
        if ph == 1 and c[_PHASE] == 0.0:
            _latch(c, t, n, q, qd)
    out[0] = tau
    return ph


@numba.njit(cache=True, error_model="numpy")
def _begin_step(c, step, z):
    """The disturbance's part of a step's first call: the step's noise (drawn up front) and the delay buffer."""
    s = numba.carray(f64p(int(c[_p_dstate])), (STATE_SIZE,))
    delay = int(c[_DELAY])
    hist = numba.carray(f64p(int(c[_p_hist])), (delay + 1, 4))
    rows = int(c[_NOISE_ROWS])
    noise = numba.carray(f64p(int(c[_p_noise])), (max(rows, 1), 3))
    row = 0
    if rows > 0:
        if step < rows:
            row = step
        else:
            c[_OVERRUN] = 1.0
    begin_step_kernel(s, hist, z, delay, noise[row])  # no noise drawn: one row of zeros


@numba.njit(cache=True, error_model="numpy")
def _measure(c, n, z, zm):
    """What the controller sees of the true state z into zm: the disturbance's measurement, or z itself."""
    if c[_DIST] != 0.0:
        s = numba.carray(f64p(int(c[_p_dstate])), (STATE_SIZE,))
        delay = int(c[_DELAY])
        hist = numba.carray(f64p(int(c[_p_hist])), (delay + 1, 4))
        measure_kernel(s, hist, z, delay, c[_NOISY_V] != 0.0, zm)
    else:
        for i in range(2 * n):
            zm[i] = z[i]


@numba.njit(cache=True, error_model="numpy")
def _state(c, n):
    """The true state z (2 n,) read from the data into the context's ``z`` array."""
    addr = numba.carray(i64p(int(c[_p_addr])), (2 * n,))
    z = numba.carray(f64p(int(c[_p_z])), (2 * n,))
    for i in range(2 * n):
        z[i] = f64p(addr[i])[0]
    return z


@numba.njit(cache=True, error_model="numpy")
def step_start(ctx_addr):
    """For a kind whose controller begins each step before the step (robust2): the disturbance's part of the step's
    first call (:func:`_begin_step`, which :func:`serve` then skips), the true state into the context's ``z`` array
    and the measurement into its ``zm`` array."""
    c = numba.carray(f64p(ctx_addr), (CTX_SIZE,))
    n = int(c[_N])
    z = _state(c, n)
    if c[_DIST] != 0.0:
        _begin_step(c, int(c[_CALLS]) // int(c[_STAGES]), z)
    _measure(c, n, z, numba.carray(f64p(int(c[_p_zm])), (2 * n,)))


@numba.njit(cache=True, error_model="numpy")
def _perturb(c, t, first, n):
    """Sum the perturbations into ``qfrc_applied``: the Gaussian pulse groups at t [s] (each from zero, as each
    :class:`~acrobot_mj.sim.disturb.GaussPulses` returns its own sum), then the held pulse array's column."""
    force = numba.carray(f64p(int(c[_p_force])), (n,))
    for j in range(n):
        force[j] = 0.0
    groups = int(c[_GROUPS])
    if groups > 0:
        pgroups = numba.carray(i64p(int(c[_p_pgroups])), (groups + 1,))
        m = pgroups[groups]
        ptab = numba.carray(f64p(int(c[_p_ptab])), (3, m))
        pjoints = numba.carray(i64p(int(c[_p_pjoints])), (m,))
        gsum = numba.carray(f64p(int(c[_p_gsum])), (2,))
        for g in range(groups):
            lo, hi = pgroups[g], pgroups[g + 1]
            gsum[0] = 0.0
            gsum[1] = 0.0
            gauss_pulses_kernel(t, ptab[0, lo:hi], ptab[1, lo:hi], ptab[2, lo:hi], pjoints[lo:hi], gsum)
            force[0] += gsum[0]
            force[1] += gsum[1]
    if c[_HELD] != 0.0:
        hforce = numba.carray(f64p(int(c[_p_hforce])), (n,))
        if first:
            cols = int(c[_HELD_COLS])
            values = numba.carray(f64p(int(c[_p_held_values])), (n, cols))
            i = held_column(t, c[_HELD_DT], cols)
            for j in range(n):
                hforce[j] = values[j, i] if i >= 0 else 0.0
        for j in range(n):
            force[j] += hforce[j]
    qfrc = numba.carray(i64p(int(c[_p_qfrc])), (n,))
    for j in range(n):
        f64p(qfrc[j])[0] = force[j]


@numba.njit(cache=True, error_model="numpy")
def serve(dp, table_addr, n_bind, o_time):
    """One callback for the ``mjData`` at address ``dp``: a no-op unless it is in the table."""
    table = numba.carray(i64p(table_addr), (n_bind * 2,))
    ctx_addr = 0
    for i in range(n_bind):
        if table[2 * i] == dp:
            ctx_addr = table[2 * i + 1]
            break
    if ctx_addr == 0:
        return
    c = numba.carray(f64p(ctx_addr), (CTX_SIZE,))
    n, nu = int(c[_N]), int(c[_NU])
    t = f64p(dp + o_time)[0]
    addr = numba.carray(i64p(int(c[_p_addr])), (2 * n + nu,))
    z = _state(c, n)  # the true state
    calls = int(c[_CALLS])
    c[_CALLS] = calls + 1.0
    stages = int(c[_STAGES])
    step = calls // stages
    first = calls % stages == 0  # the first stage of a step: its start state
    dist = c[_DIST] != 0.0
    if dist and first and int(c[_KIND]) != 3:  # robust2: begun by step_start, before the step
        _begin_step(c, step, z)
    csteps = int(c[_CSTEPS])
    out = numba.carray(f64p(int(c[_p_out])), (nu,))
    if csteps == 0 or (first and step % csteps == 0):
        _measure(c, n, z, numba.carray(f64p(int(c[_p_zm])), (2 * n,)))  # what the controller sees
        mq = numba.carray(f64p(int(c[_p_zm])), (n,))
        mqd = numba.carray(f64p(int(c[_p_zm]) + 8 * n), (n,))
        phase = control(c, t, n, nu, mq, mqd, out)
        if dist:
            s = numba.carray(f64p(int(c[_p_dstate])), (STATE_SIZE,))
            out[0] = applied_kernel(s, out[0], c[_K], c[_RESPOND] != 0.0, c[_NOISY_U] != 0.0, c[_LIMIT])
        if csteps != 0:
            hold = numba.carray(f64p(int(c[_p_hold])), (nu,))
            for a in range(nu):
                hold[a] = out[a]
            c[_HELD_PHASE] = phase
    else:
        hold = numba.carray(f64p(int(c[_p_hold])), (nu,))
        for a in range(nu):
            out[a] = hold[a]
        phase = int(c[_HELD_PHASE])
    if c[_OVERRUN] != 0.0:  # more steps than noise was drawn for: a bad control MuJoCo refuses, and an error
        for a in range(nu):
            out[a] = 1e300
    row = calls // stages
    logged = first and row < int(c[_CAP])
    cols = 2 + 2 * n + nu
    log = numba.carray(f64p(int(c[_p_log])), (int(c[_CAP]), cols))
    if logged:
        log[row, 0] = t
        for i in range(2 * n):
            log[row, 1 + i] = z[i]
        log[row, cols - 1] = phase
    for a in range(nu):
        f64p(addr[2 * n + a])[0] = out[a]
        if not abs(out[a]) < 1e10 and c[_BAD] == 0.0:  # MuJoCo's mjMAXVAL: it would zero ctrl and warn
            c[_BAD], c[_BADT] = 1.0, t
        if logged:
            log[row, 1 + 2 * n + a] = out[a]
    if c[_PERT] != 0.0:
        _perturb(c, t, first, n)


#: :func:`serve` as a C function ``void (int64 dp, int64 table_addr, int64 n_bind, int64 o_time)``, compiled
#: once and kept in numba's disk cache (the per-process ``cfunc`` of :mod:`acrobot_mj.sim.fastcb` calls it)
@numba.cfunc(types.void(types.int64, types.int64, types.int64, types.int64), cache=True, error_model="numpy")
def serve_c(dp, table_addr, n_bind, o_time):
    serve(dp, table_addr, n_bind, o_time)
