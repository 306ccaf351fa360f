"""The n-link model's single-state numba kernels: the only place the formulas of :mod:`acrobot_mj.arm.dynamics`
are written (mass matrix, bias, energies, joint accelerations, the RK4 stage of MuJoCo's table, the torques of the
active joints that give prescribed accelerations).

Each is ``@jitable`` (:mod:`acrobot_mj._jit`): called from numba code (a compiled callback, the batched search,
the batch loops of :mod:`acrobot_mj.arm.dynamics`) or from Python. They write into caller-given arrays, allocate
nothing, and take the arm's constant terms ``k`` (:class:`acrobot_mj.arm.dynamics.ArmTerms`) and a scratch
``work`` of :func:`work_shape`.
"""

from __future__ import annotations

import numpy as np

from acrobot_mj._jit import jitable

__all__ = [
    "absolute_angles_kernel",
    "mass_matrix_kernel",
    "bias_kernel",
    "kinetic_energy_kernel",
    "potential_energy_kernel",
    "qacc_kernel",
    "rk4_stage_kernel",
    "rk4_combine_kernel",
    "rk4_step_kernel",
    "rk4_stages_shape",
    "active_torque_kernel",
    "work_shape",
    "active_work_shape",
]

@jitable
def work_shape(n):
    """Shape of the scratch array ``work`` that every kernel here takes, for n links: (n + 4, n).

    Rows 0..n-1 hold a mass matrix, rows n..n+3 the link angles' sines, cosines, the link rates and a
    right-hand side. (The kernels index these rows and never take views of them: a view costs numba a
    reference count, which made the two-link kernels several times slower.)
    """
    return (n + 4, n)


# --- single-state kernels: the only place the formulas are written ----------------------------------------


@jitable(inline=True)
def absolute_angles_kernel(q, out):
    """``out_i = q_1 + ... + q_i``: link angles from the upward vertical [rad] (or their rates [rad/s])."""
    out[0] = q[0]
    for i in range(1, q.shape[0]):
        out[i] = out[i - 1] + q[i]


@jitable(inline=True)
def _link_trig(q, W):
    """``W[n, i] = sin th_i``, ``W[n + 1, i] = cos th_i`` of the link angles ``th_i = q_1 + ... + q_i``."""
    n = q.shape[0]
    th = q[0]
    for i in range(n):
        if i > 0:
            th = th + q[i]
        W[n, i] = np.sin(th)
        W[n + 1, i] = np.cos(th)


@jitable(inline=True)
def _link_rates(qd, W):
    """``W[n + 2, i] = om_i = qdot_1 + ... + qdot_i``, the link rates [rad/s]."""
    n = qd.shape[0]
    om = qd[0]
    for i in range(n):
        if i > 0:
            om = om + qd[i]
        W[n + 2, i] = om


@jitable(inline=True)
def _absolute_mass_matrix(k, W, M, r0):
    """``Nt_ij = H_ij cos(th_i - th_j)`` [kg m^2], the mass matrix in absolute angles, into rows r0..r0+n-1 of
    M, from the sines and cosines in W (:func:`_link_trig`)."""
    n = k.H.shape[0]
    for i in range(n):
        M[r0 + i, i] = k.H[i, i] + 0.0 * W[n, i]
        for j in range(i + 1, n):
            v = k.H[i, j] * (W[n + 1, i] * W[n + 1, j] + W[n, i] * W[n, j])
            M[r0 + i, j] = v
            M[r0 + j, i] = v


@jitable(inline=True)
def _joint_mass_matrix(k, W, M, r0):
    """N = T' Nt T [kg m^2] into rows r0..r0+n-1 of M, from the sines and cosines in W."""
    n = k.H.shape[0]
    _absolute_mass_matrix(k, W, M, r0)
    for jj in range(n - 1):  # columns: Nt T (suffix sums along each row)
        j = n - 2 - jj
        for a in range(n):
            M[r0 + a, j] = M[r0 + a, j] + M[r0 + a, j + 1]
    for ii in range(n - 1):  # rows: T' (Nt T)
        i = n - 2 - ii
        for b in range(n):
            M[r0 + i, b] = M[r0 + i, b] + M[r0 + i + 1, b]
    for i in range(n):  # exactly symmetric (the two sums above round differently)
        for j in range(i + 1, n):
            M[r0 + j, i] = M[r0 + i, j]


@jitable(inline=True)
def _absolute_bias(k, W, X, r):
    """``Ct_i + Gt_i = sum_j H_ij sin(th_i - th_j) om_j^2 - g beta_i sin th_i`` [N m] into row r of X, from the
    sines, cosines and link rates in W (:func:`_link_trig`, :func:`_link_rates`)."""
    n = k.H.shape[0]
    for i in range(n):
        a = 0.0 * W[n + 2, 0]  # sum_j H_ij cos th_j om_j^2
        b = 0.0 * W[n + 2, 0]  # sum_j H_ij sin th_j om_j^2
        for j in range(n):
            if j != i:
                w = k.H[i, j] * (W[n + 2, j] * W[n + 2, j])
                a = a + w * W[n + 1, j]
                b = b + w * W[n, j]
        X[r, i] = W[n, i] * a - W[n + 1, i] * b - k.gbeta[i] * W[n, i]


@jitable(inline=True)
def _solve_spd(A, r0, m, X, r):
    """Solve ``A y = x`` in place (``X[r, :m]`` <- y) for the symmetric positive definite m x m matrix in rows
    r0..r0+m-1, columns 0..m-1 of A, which is overwritten by its LDL' factors (no pivoting, no square roots:
    complex-step safe)."""
    for j in range(m):
        d = A[r0 + j, j]
        for p in range(j):
            d = d - A[r0 + j, p] * A[r0 + j, p] * A[r0 + p, p]
        A[r0 + j, j] = d
        for i in range(j + 1, m):
            s = A[r0 + i, j]
            for p in range(j):
                s = s - A[r0 + i, p] * A[r0 + j, p] * A[r0 + p, p]
            A[r0 + i, j] = s / d
    for i in range(m):
        for p in range(i):
            X[r, i] = X[r, i] - A[r0 + i, p] * X[r, p]
    for i in range(m):
        X[r, i] = X[r, i] / A[r0 + i, i]
    for ii in range(m):
        i = m - 1 - ii
        for p in range(i + 1, m):
            X[r, i] = X[r, i] - A[r0 + p, i] * X[r, p]


@jitable(inline=True)
def mass_matrix_kernel(k, q, out, work):
    """N(q) = T' Nt T [kg m^2] into out (n, n); work: scratch of :func:`work_shape`."""
    _link_trig(q, work)
    _joint_mass_matrix(k, work, out, 0)


@jitable(inline=True)
def _joint_bias(k, q, qd, W):
    """C + G [N m] into row n + 3 of W (the absolute bias, then its suffix sums T' x)."""
    n = q.shape[0]
    _link_trig(q, W)
    _link_rates(qd, W)
    _absolute_bias(k, W, W, n + 3)
    for ii in range(n - 1):
        i = n - 2 - ii
        W[n + 3, i] = W[n + 3, i] + W[n + 3, i + 1]


@jitable(inline=True)
def bias_kernel(k, q, qd, out, work):
    """C(q, qdot) + G(q) [N m] into out (n,) (MuJoCo's qfrc_bias); work: scratch of :func:`work_shape`."""
    n = q.shape[0]
    _joint_bias(k, q, qd, work)
    for i in range(n):
        out[i] = work[n + 3, i]


@jitable(inline=True)
def kinetic_energy_kernel(k, q, qd, work):
    """Kinetic energy ``qdot' N qdot / 2 = om' Nt om / 2`` [J]; work: scratch of :func:`work_shape`."""
    n = q.shape[0]
    _link_trig(q, work)
    _link_rates(qd, work)
    _absolute_mass_matrix(k, work, work, 0)
    e = 0.0 * work[n + 2, 0]
    for i in range(n):
        s = 0.0 * work[n + 2, 0]
        for j in range(n):
            s = s + work[i, j] * work[n + 2, j]
        e = e + work[n + 2, i] * s
    return 0.5 * e


@jitable(inline=True)
def potential_energy_kernel(k, q, work):
    """Potential energy ``sum_i g beta_i cos th_i`` [J], zero at the base height; work: :func:`work_shape`."""
    n = q.shape[0]
    _link_trig(q, work)
    e = 0.0 * work[n + 1, 0]
    for i in range(n):
        e = e + k.gbeta[i] * work[n + 1, i]
    return e


@jitable(inline=True)
def qacc_kernel(k, q, qd, tau, out, work):
    """Forward dynamics ``qddot = N^-1 (B tau - D qdot - C - G)`` [rad/s^2] into out (n,).

    tau (nu,) [N m]: torques of the active joints; work: scratch of :func:`work_shape`.
    """
    n = q.shape[0]
    _link_trig(q, work)
    _link_rates(qd, work)
    for i in range(n):  # joint torques u = B tau - D qdot
        out[i] = -k.damping[i] * qd[i]
    for a in range(k.active.shape[0]):
        out[k.active[a]] = out[k.active[a]] + tau[a]
    _absolute_bias(k, work, work, n + 3)
    for i in range(n):  # T^-T u - Ct - Gt: joint i's torque turns link i, its reaction link i - 1
        if i == n - 1:
            work[n + 3, i] = out[i] - work[n + 3, i]
        else:
            work[n + 3, i] = out[i] - out[i + 1] - work[n + 3, i]
    _absolute_mass_matrix(k, work, work, 0)
    _solve_spd(work, 0, n, work, n + 3)  # row n + 3 <- omdot
    out[0] = work[n + 3, 0]
    for i in range(1, n):
        out[i] = work[n + 3, i] - work[n + 3, i - 1]


@jitable(inline=True)
def rk4_stage_kernel(q, qd, vel, acc, s, h, y, w):
    """The state (y, w) of RK4 stage s + 1 (s = 1, 2, 3: the stages at t + h/2, t + h/2, t + h) of a step of h [s]
    from (q, qd), with MuJoCo's Butcher table: ``y = q + h (c_s vel[s - 1])``, ``w = qd + h (c_s acc[s - 1])``,
    c = (1/2, 1/2, 1). vel, acc: (4, n) the stages' rates [rad/s] and accelerations [rad/s^2], vel[0] = qd.
    The one RK4 stage formula of every closed loop integrated here (the search's evaluator, :func:`rk4_step_kernel`).
    """
    rs_c = 1.0 if s == 3 else 0.5  # (local names unique: the kernel is inlined into its callers)
    for rs_i in range(q.shape[0]):
        y[rs_i] = q[rs_i] + h * (rs_c * vel[s - 1, rs_i])
        w[rs_i] = qd[rs_i] + h * (rs_c * acc[s - 1, rs_i])


@jitable(inline=True)
def rk4_combine_kernel(q, qd, vel, acc, h):
    """The end of an RK4 step of h [s], in place on (q, qd): MuJoCo's weights (1/6, 1/3, 1/3, 1/6), summed in
    MuJoCo's order, over the stages' rates vel (4, n) [rad/s] (vel[0] = qd) and accelerations acc (4, n)."""
    rc_b0, rc_b1 = 1.0 / 6.0, 1.0 / 3.0  # (local names unique: the kernel is inlined into its callers)
    for rc_i in range(q.shape[0]):
        q[rc_i] = q[rc_i] + h * (((rc_b0 * vel[0, rc_i] + rc_b1 * vel[1, rc_i]) + rc_b1 * vel[2, rc_i])
                                 + rc_b0 * vel[3, rc_i])
        qd[rc_i] = qd[rc_i] + h * (((rc_b0 * acc[0, rc_i] + rc_b1 * acc[1, rc_i]) + rc_b1 * acc[2, rc_i])
                                   + rc_b0 * acc[3, rc_i])


@jitable(inline=True)
def rk4_step_kernel(k, q, qd, tau, h, stages, work):
    """One RK4 step of h [s] with constant tau, in place on (q, qd) (:func:`rk4_stage_kernel`,
    :func:`rk4_combine_kernel`).

    stages: (10, n) scratch (:func:`rk4_stages_shape`); work: scratch of :func:`work_shape`.
    """
    n = q.shape[0]
    vel, acc, y, w = stages[0:4], stages[4:8], stages[8], stages[9]
    for i in range(n):
        vel[0, i] = qd[i]
    qacc_kernel(k, q, qd, tau, acc[0], work)  # stage 1 at (q, qd)
    for s in range(1, 4):  # stages 2, 3 at t + h/2 and 4 at t + h
        rk4_stage_kernel(q, qd, vel, acc, s, h, y, w)
        for i in range(n):
            vel[s, i] = w[i]
        qacc_kernel(k, y, w, tau, acc[s], work)
    rk4_combine_kernel(q, qd, vel, acc, h)


@jitable(inline=True)
def rk4_stages_shape(n):
    """Shape of the scratch array ``stages`` of :func:`rk4_step_kernel`, for n links: (10, n)."""
    return (10, n)


@jitable(inline=True)
def active_work_shape(n):
    """Shape of the scratch array ``pwork`` of :func:`active_torque_kernel`, for n links: (n + 2, n)."""
    return (n + 2, n)


@jitable(inline=True)
def active_torque_kernel(k, q, qd, v, out, work, pwork):
    """Collocated partial feedback linearization: the torques ``tau`` (nu,) [N m] of the active joints that make
    their accelerations equal ``v`` (nu,) [rad/s^2] exactly on the model, into out.

    With the joints split into passive (p) and active (a) and ``h = C + G + D qdot``, the passive rows of the
    equations of motion give ``N_pp qddot_p = -(h_p + N_pa v)`` and the active rows ``tau = N_ap qddot_p +
    N_aa v + h_a``. N_pp is a principal submatrix of the positive definite N, hence positive definite: the
    solve never fails, for any arm and state. work: scratch of :func:`work_shape`; pwork: of
    :func:`active_work_shape`. On return ``pwork[n + 1, :n - nu]`` holds the passive joints' accelerations
    ``qddot_p`` [rad/s^2] (in ``k.passive`` order): with these torques the whole ``qddot`` is known without a
    forward-dynamics solve (the active joints' are v).
    """
    n = q.shape[0]
    na, npas = k.active.shape[0], k.passive.shape[0]
    _joint_bias(k, q, qd, work)  # h in row n + 3 (the sines and cosines stay in rows n, n + 1)
    _joint_mass_matrix(k, work, work, 0)  # N in rows 0..n-1
    for i in range(n):
        work[n + 3, i] = work[n + 3, i] + k.damping[i] * qd[i]
    for i in range(npas):
        pi = k.passive[i]
        sp = -work[n + 3, pi]
        for a in range(na):
            sp = sp - work[pi, k.active[a]] * v[a]
        pwork[n + 1, i] = sp
        for j in range(npas):
            pwork[i, j] = work[pi, k.passive[j]]
    _solve_spd(pwork, 0, npas, pwork, n + 1)  # pwork[n + 1, :npas] <- qddot_p
    for a in range(na):
        ai = k.active[a]
        sa = work[n + 3, ai]
        for i in range(npas):
            sa = sa + work[ai, k.passive[i]] * pwork[n + 1, i]
        for b in range(na):
            sa = sa + work[ai, k.active[b]] * v[b]
        out[a] = sa
