"""The compiled callback's work, as a cached numba function (:mod:`acrobot_mj.sim.fastcb` wraps it in a small
C-ABI ``cfunc``): find this ``mjData``'s context in the binding table, read the state, latch the switch (13),
compute the torques of the paper's method on any arm, write ``ctrl`` and log the step.

Everything per process (the table's address, ``mjData.time``'s offset) is an argument, so the function is
compiled once per install and loaded from numba's disk cache afterwards (it inlines the whole controller and
model: tens of seconds to compile, where the ``cfunc`` wrapper takes well under one).
"""

from __future__ import annotations

import numba
from numba import types
from numba.extending import intrinsic

from acrobot_mj.arm.dynamics import ArmTerms
from acrobot_mj.controllers.planned import balancing_torque_kernel, in_box_kernel, tracking_torque_kernel

__all__ = ["serve", "ARRAYS", "SLOTS", "CTX_SIZE"]

# context slots: scalars, then the addresses of the arrays the callback reads and writes
(_A_N, _A_NU, _A_PHASE, _A_SWT, _A_CALLS, _A_CAP, _A_STAGES, _A_BAD, _A_BADT, _A_KP, _A_KD,
 _A_REM) = SLOTS = tuple(range(12))
ARRAYS = ("H", "gbeta", "damping", "active", "passive", "K", "plan", "qe", "alpha", "addr", "q", "qd", "out",
          "v", "work", "pwork", "swz", "log")
CTX_SIZE = 12 + len(ARRAYS)
_p_H = 12 + ARRAYS.index("H")
_p_K = 12 + ARRAYS.index("K")
_p_active = 12 + ARRAYS.index("active")
_p_addr = 12 + ARRAYS.index("addr")
_p_alpha = 12 + ARRAYS.index("alpha")
_p_damping = 12 + ARRAYS.index("damping")
_p_gbeta = 12 + ARRAYS.index("gbeta")
_p_log = 12 + ARRAYS.index("log")
_p_out = 12 + ARRAYS.index("out")
_p_passive = 12 + ARRAYS.index("passive")
_p_plan = 12 + ARRAYS.index("plan")
_p_pwork = 12 + ARRAYS.index("pwork")
_p_q = 12 + ARRAYS.index("q")
_p_qd = 12 + ARRAYS.index("qd")
_p_qe = 12 + ARRAYS.index("qe")
_p_swz = 12 + ARRAYS.index("swz")
_p_v = 12 + ARRAYS.index("v")
_p_work = 12 + ARRAYS.index("work")

ARM_CTX_SIZE = CTX_SIZE


@intrinsic
def f64p(typingctx, addr):
    """An integer address as a ``float64*``."""
    sig = types.CPointer(types.float64)(addr)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(types.CPointer(types.float64)))

    return sig, codegen


@intrinsic
def i64p(typingctx, addr):
    """An integer address as an ``int64*``."""
    sig = types.CPointer(types.int64)(addr)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(types.CPointer(types.int64)))

    return sig, codegen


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
    c = numba.carray(f64p(ctx_addr), (ARM_CTX_SIZE,))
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
    phase = c[_A_PHASE]  # the latch: 0 tracking, 1 balancing
    if phase == 0.0:
        qe = numba.carray(f64p(int(c[_p_qe])), (n,))
        alpha = numba.carray(f64p(int(c[_p_alpha])), (2 * n,))
        if in_box_kernel(q, qd, qe, alpha, c[_A_REM] != 0.0):
            phase = 1.0
            c[_A_PHASE] = 1.0
            c[_A_SWT] = t
            swz = numba.carray(f64p(int(c[_p_swz])), (2 * n,))
            for i in range(n):
                swz[i] = q[i]
                swz[n + i] = qd[i]
    calls = int(c[_A_CALLS])
    c[_A_CALLS] = calls + 1.0
    stages = int(c[_A_STAGES])
    row = calls // stages
    logged = calls % stages == 0 and row < int(c[_A_CAP])  # the first stage of a step: its start state
    cols = 2 + 2 * n + nu
    log = numba.carray(f64p(int(c[_p_log])), (int(c[_A_CAP]), cols))
    if logged:
        log[row, 0] = t
        for i in range(n):
            log[row, 1 + i] = q[i]
            log[row, 1 + n + i] = qd[i]
        log[row, cols - 1] = phase
    if phase == 0.0:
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
        if logged:
            log[row, 1 + 2 * n + a] = out[a]


#: :func:`serve` as a C function ``void (int64 dp, int64 table_addr, int64 n_bind, int64 o_time)``, compiled
#: once and kept in numba's disk cache (the per-process ``cfunc`` of :mod:`acrobot_mj.sim.fastcb` calls it)
@numba.cfunc(types.void(types.int64, types.int64, types.int64, types.int64), cache=True, error_model="numpy")
def serve_c(dp, table_addr, n_bind, o_time):
    serve(dp, table_addr, n_bind, o_time)
