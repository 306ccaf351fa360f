"""The analytic model of an n-link planar arm in the vertical plane, written once for any n.

Conventions (those of :mod:`acrobot_mj.arm.paper_model` for n = 2): ``q_i`` [rad] is joint i's angle of link i
relative to link i - 1, ``q1`` from the upward vertical, so ``q = 0`` has every link upright; the state is
``z = (q, qdot)`` of length 2n [rad, rad/s]; ``tau`` [N m] holds the torques of the active joints in joint
order (``arm.active``), and the input matrix :func:`input_matrix` places them: joint torques ``B tau``.

Equations of motion ``N(q) qddot + C(q, qdot) + G(q) = B tau - D qdot`` with D = diag(damping); Coulomb friction
is not modelled (MuJoCo simulates it as a constraint). ``C + G`` is :func:`bias` (MuJoCo's ``qfrc_bias``).

Formulation: the closed form of a planar chain in absolute angles ``th_i = q_1 + ... + q_i`` (th = T q, T lower
triangular of ones). With ``mu_i = sum_{k>i} m_k`` (the mass beyond link i),
``beta_i = m_i l_i + L_i mu_i`` and the constant symmetric matrix
``H_ii = J_i + m_i l_i^2 + L_i^2 mu_i``, ``H_ij = L_i beta_j`` (i < j), the kinetic energy is
``om' Nt(th) om / 2`` with ``Nt_ij = H_ij cos(th_i - th_j)`` and ``om = thdot``, the potential energy is
``V = g sum_i beta_i cos th_i``, and Lagrange's equations in absolute angles read
``Nt omdot + Ct + Gt = T^-T (B tau - D qdot)`` with ``Ct_i = sum_j H_ij sin(th_i - th_j) om_j^2`` and
``Gt_i = -g beta_i sin th_i``. In joint coordinates ``N = T' Nt T``, ``C + G = T' (Ct + Gt)`` (T' x is the
suffix sum of x) and ``qddot = T^-1 omdot`` (differences). For n = 2 these are (3)-(5) of the paper, with
a = H_11 + H_22, b = H_12, c = H_22, d_i = g beta_i. A state costs 2n sines and cosines (of the link angles; the
differences follow from the addition theorems) and one n x n LDL' solve of ``Nt omdot = ...``.

Layers: the ``*_kernel`` functions are ``@jitable`` (:mod:`acrobot_mj._jit`) single-state kernels that write
into caller-given arrays (no allocation), for numba code such as a compiled callback or a batched search; the
functions without the suffix are numpy front ends whose arguments broadcast over leading axes
(``q`` of shape ``(..., n)``), run a numba loop over the flattened batch, and also take complex states, which
:func:`linearize` uses for an exact complex-step derivative. A front-end call costs tens of microseconds of
Python whatever the batch; code that steps one state at a time calls the kernels from numba.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numba
import numpy as np

from acrobot_mj._jit import jitable
from acrobot_mj.errors import ParameterError
from .description import Arm

__all__ = [
    "ArmTerms",
    "terms",
    "input_matrix",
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
    "mass_matrix",
    "bias",
    "gravity",
    "coriolis",
    "qacc",
    "active_torques",
    "state_derivative",
    "kinetic_energy",
    "potential_energy",
    "energy",
    "linearize",
    "rollout",
    "joint_positions",
]


class ArmTerms(NamedTuple):
    """The constants of the equations of motion of one arm, as arrays a numba kernel takes (read-only).

    H: (n, n) symmetric [kg m^2], ``H_ii = J_i + m_i l_i^2 + L_i^2 mu_i``, ``H_ij = L_i beta_j`` (i < j).
    gbeta: (n,) ``g beta_i`` [N m], ``beta_i = m_i l_i + L_i mu_i``; ``V = sum_i gbeta_i cos th_i``.
    damping: (n,) viscous joint damping [N m s/rad].
    active: (nu,) int64, the joints driven by ``tau[0], tau[1], ...``.
    passive: (n - nu,) int64, the unactuated joints, ascending.
    """

    H: np.ndarray
    gbeta: np.ndarray
    damping: np.ndarray
    active: np.ndarray
    passive: np.ndarray


def terms(arm: Arm) -> ArmTerms:
    """The :class:`ArmTerms` of ``arm`` (cached; arms are immutable). An ArmTerms passes through unchanged."""
    if isinstance(arm, ArmTerms):
        return arm
    if not isinstance(arm, Arm):
        raise ParameterError(f"arm must be an Arm, got {type(arm).__name__}")
    return _terms(arm)


@functools.lru_cache(maxsize=256)
def _terms(arm: Arm) -> ArmTerms:
    n = arm.n
    m = np.array([link.mass for link in arm.links])
    L = np.array([link.length for link in arm.links])
    lc = np.array([link.com for link in arm.links])
    J = np.array([link.inertia for link in arm.links])
    mu = np.concatenate([np.cumsum(m[::-1])[::-1][1:], [0.0]])  # mass beyond link i
    beta = m * lc + L * mu
    H = np.empty((n, n))
    for i in range(n):
        H[i, i] = J[i] + m[i] * lc[i] ** 2 + L[i] ** 2 * mu[i]
        for j in range(i + 1, n):
            H[i, j] = H[j, i] = L[i] * beta[j]
    out = ArmTerms(H=H, gbeta=arm.gravity * beta, damping=np.array([link.damping for link in arm.links]),
                   active=np.array(arm.active, dtype=np.int64), passive=np.array(arm.passive, dtype=np.int64))
    for a in out:
        a.setflags(write=False)
    return out


def input_matrix(arm: Arm) -> np.ndarray:
    """B of shape (n, nu): joint torques = ``B @ tau``; column k is the unit vector of joint ``arm.active[k]``."""
    k = terms(arm)
    B = np.zeros((k.H.shape[0], k.active.shape[0]))
    B[k.active, np.arange(k.active.shape[0])] = 1.0
    return B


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


# --- numba loops over a flattened batch ---------------------------------------------------------------------

# error_model='numpy': a float division follows IEEE (no zero check per division; N is positive definite)


@numba.njit(cache=True, error_model="numpy")
def _mass_matrix_batch(k, q, out):
    work = np.empty(work_shape(q.shape[1]), dtype=out.dtype)
    for b in range(q.shape[0]):
        mass_matrix_kernel(k, q[b], out[b], work)


@numba.njit(cache=True, error_model="numpy")
def _bias_batch(k, q, qd, out):
    work = np.empty(work_shape(q.shape[1]), dtype=out.dtype)
    for b in range(q.shape[0]):
        bias_kernel(k, q[b], qd[b], out[b], work)


@numba.njit(cache=True, error_model="numpy")
def _energy_batch(k, q, qd, kinetic, potential):
    work = np.empty(work_shape(q.shape[1]), dtype=kinetic.dtype)
    for b in range(q.shape[0]):
        kinetic[b] = kinetic_energy_kernel(k, q[b], qd[b], work)
        potential[b] = potential_energy_kernel(k, q[b], work)


@numba.njit(cache=True, error_model="numpy")
def _qacc_batch(k, q, qd, tau, out):
    work = np.empty(work_shape(q.shape[1]), dtype=out.dtype)
    for b in range(q.shape[0]):
        qacc_kernel(k, q[b], qd[b], tau[b], out[b], work)


@numba.njit(cache=True, error_model="numpy")
def _active_torque_batch(k, q, qd, v, out):
    n = q.shape[1]
    work = np.empty(work_shape(n), dtype=out.dtype)
    pwork = np.empty(active_work_shape(n), dtype=out.dtype)
    for b in range(q.shape[0]):
        active_torque_kernel(k, q[b], qd[b], v[b], out[b], work, pwork)


@numba.njit(cache=True, parallel=True, error_model="numpy")
def _rollout_batch(k, q, qd, tau, h, steps):
    n = q.shape[1]
    for b in numba.prange(q.shape[0]):
        stages = np.empty(rk4_stages_shape(n))
        work = np.empty(work_shape(n))
        qb, qdb, taub = q[b], qd[b], tau[b]
        for _ in range(steps):
            rk4_step_kernel(k, qb, qdb, taub, h, stages, work)


# --- numpy front ends: leading axes broadcast -----------------------------------------------------------------


def _dtype(*xs):
    return np.complex128 if any(np.iscomplexobj(x) for x in xs) else np.float64


def _batch(x, n: int, what: str, lead: tuple, dtype) -> np.ndarray:
    """``x`` broadcast to ``lead + (n,)`` and copied into a new C-contiguous (batch, n) array of ``dtype``."""
    x = np.asarray(x)
    if x.ndim == 0 or x.shape[-1] != n:
        raise ParameterError(f"{what} must have a last axis of length {n}, got shape {x.shape}")
    return np.array(np.broadcast_to(x, lead + (n,)).reshape(-1, n), dtype=dtype, order="C")


def _split(arm: Arm, z):
    k = terms(arm)
    n = k.H.shape[0]
    z = np.asarray(z)
    if z.ndim == 0 or z.shape[-1] != 2 * n:
        raise ParameterError(f"state z must have a last axis of length 2n = {2 * n} (q, qdot), got shape {z.shape}")
    return k, n, z[..., :n], z[..., n:]


def _tau_array(k: ArmTerms, tau) -> np.ndarray:
    nu = k.active.shape[0]
    tau = np.asarray(0.0 if tau is None else tau)
    if tau.ndim == 0:
        return np.broadcast_to(tau, (nu,))
    if tau.shape[-1] != nu:
        raise ParameterError(f"tau must be a scalar or have a last axis of length nu = {nu} (the active joints),"
                             f" got shape {tau.shape}")
    return tau


def _lead(z, tau) -> tuple:
    """The broadcast leading shape of states z (..., 2n) and torques tau (..., nu)."""
    return np.broadcast_shapes(np.shape(z)[:-1], tau.shape[:-1])


def mass_matrix(arm: Arm, q) -> np.ndarray:
    """N(q) [kg m^2], shape ``(..., n, n)``, for q [rad] of shape ``(..., n)``."""
    k = terms(arm)
    n = k.H.shape[0]
    q = np.asarray(q)
    dt = _dtype(q)
    qb = _batch(q, n, "q", q.shape[:-1], dt)
    out = np.empty((qb.shape[0], n, n), dtype=dt)
    _mass_matrix_batch(k, qb, out)
    return out.reshape(q.shape[:-1] + (n, n))


def bias(arm: Arm, q, qd) -> np.ndarray:
    """C(q, qdot) + G(q) [N m] (MuJoCo's ``qfrc_bias``), shape ``(..., n)``; q [rad], qd [rad/s] broadcast."""
    k = terms(arm)
    n = k.H.shape[0]
    q, qd = np.asarray(q), np.asarray(qd)
    lead = np.broadcast_shapes(q.shape[:-1], qd.shape[:-1]) if q.ndim and qd.ndim else ()
    dt = _dtype(q, qd)
    qb, qdb = _batch(q, n, "q", lead, dt), _batch(qd, n, "qd", lead, dt)
    out = np.empty_like(qb)
    _bias_batch(k, qb, qdb, out)
    return out.reshape(lead + (n,))


def gravity(arm: Arm, q) -> np.ndarray:
    """G(q) [N m], the gradient of :func:`potential_energy`: the torques that hold the arm still at q."""
    return bias(arm, q, np.zeros(np.shape(q)))


def coriolis(arm: Arm, q, qd) -> np.ndarray:
    """C(q, qdot) [N m], the Coriolis and centrifugal terms: :func:`bias` minus :func:`gravity`."""
    return bias(arm, q, qd) - gravity(arm, q)


def qacc(arm: Arm, z, tau=None) -> np.ndarray:
    """Joint accelerations [rad/s^2], shape ``(..., n)``, for z of shape ``(..., 2n)``.

    tau [N m]: torques of the active joints, shape ``(..., nu)`` broadcasting with z's leading axes, or a
    scalar for every active joint; None is zero torque.
    """
    k, n, q, qd = _split(arm, z)
    tau = _tau_array(k, tau)
    lead = _lead(z, tau)
    dt = _dtype(z, tau)
    nu = k.active.shape[0]
    qb, qdb, taub = _batch(q, n, "q", lead, dt), _batch(qd, n, "qd", lead, dt), _batch(tau, nu, "tau", lead, dt)
    out = np.empty_like(qb)
    _qacc_batch(k, qb, qdb, taub, out)
    return out.reshape(lead + (n,))


def active_torques(arm: Arm, z, v) -> np.ndarray:
    """The torques [N m] of the active joints, shape ``(..., nu)``, that make their accelerations ``v``
    [rad/s^2] (shape ``(..., nu)`` or a scalar) exactly on the model: :func:`active_torque_kernel`."""
    k, n, q, qd = _split(arm, z)
    v = _tau_array(k, v)
    lead = _lead(z, v)
    dt = _dtype(z, v)
    nu = k.active.shape[0]
    qb, qdb, vb = _batch(q, n, "q", lead, dt), _batch(qd, n, "qd", lead, dt), _batch(v, nu, "v", lead, dt)
    out = np.empty_like(vb)
    _active_torque_batch(k, qb, qdb, vb, out)
    return out.reshape(lead + (nu,))


def state_derivative(arm: Arm, z, tau=None) -> np.ndarray:
    """``zdot = (qdot, qddot)``, shape ``(..., 2n)``; tau as in :func:`qacc`."""
    acc = qacc(arm, z, tau)
    qd = np.broadcast_to(np.asarray(z)[..., terms(arm).H.shape[0]:], acc.shape)
    return np.concatenate([qd, acc], axis=-1)


def _energies(arm: Arm, z):
    k, n, q, qd = _split(arm, z)
    lead = np.asarray(z).shape[:-1]
    dt = _dtype(z)
    qb, qdb = _batch(q, n, "q", lead, dt), _batch(qd, n, "qd", lead, dt)
    kin, pot = np.empty(qb.shape[0], dtype=dt), np.empty(qb.shape[0], dtype=dt)
    _energy_batch(k, qb, qdb, kin, pot)
    return kin.reshape(lead), pot.reshape(lead)


def kinetic_energy(arm: Arm, z) -> np.ndarray:
    """Kinetic energy ``qdot' N(q) qdot / 2`` [J], shape ``z.shape[:-1]``."""
    return _energies(arm, z)[0]


def potential_energy(arm: Arm, q) -> np.ndarray:
    """Potential energy [J] relative to the base height (MuJoCo's ``energy[0]``), shape ``q.shape[:-1]``."""
    q = np.asarray(q)
    return _energies(arm, np.concatenate([q, np.zeros_like(q)], axis=-1))[1]


def energy(arm: Arm, z) -> np.ndarray:
    """Total mechanical energy [J], kinetic + potential, shape ``z.shape[:-1]``."""
    kin, pot = _energies(arm, z)
    return kin + pot


def linearize(arm: Arm, z0=None, tau0=None):
    """The linearization ``zdot ~ A (z - z0) + B (tau - tau0)`` at (z0, tau0) (default: upright, tau = 0).

    An equilibrium needs qdot = 0 and ``B tau0 = G(q0)`` (:func:`gravity`: zero at the passive joints), e.g.
    any q0 with every link upright or hanging; (A, B) is exact at any (z0, tau0) though, by the complex-step
    derivative of :func:`state_derivative` (no truncation error).

    Returns:
      ``(A, B)`` with shapes ``(2n, 2n)`` and ``(2n, nu)``.
    """
    k = terms(arm)
    n, nu = k.H.shape[0], k.active.shape[0]
    z0 = np.zeros(2 * n) if z0 is None else np.asarray(z0, dtype=float)
    tau0 = np.zeros(nu) if tau0 is None else np.broadcast_to(np.asarray(tau0, dtype=float), (nu,))
    if z0.shape != (2 * n,):
        raise ParameterError(f"z0 must have shape ({2 * n},), got {z0.shape}")
    h = 1e-30
    A = (state_derivative(k, z0 + 1j * h * np.eye(2 * n), tau0 + 0j).imag / h).T
    B = (state_derivative(k, z0 + 0j, tau0 + 1j * h * np.eye(nu)).imag / h).T
    return A, B


def state_space(arm: Arm, z0=None, tau0=None):
    """The linearization of :func:`linearize` as a python-control ``StateSpace`` (states z [rad, rad/s], inputs
    the motor torques [N m], outputs the full state: C = I, D = 0), e.g. for ``control.lqr`` or
    ``control.place``."""
    import control

    A, B = linearize(arm, z0, tau0)
    n = A.shape[0]
    names = [f"q{i + 1}" for i in range(n // 2)] + [f"q{i + 1}dot" for i in range(n // 2)]
    inputs = [f"tau{j + 1}" for j in terms(arm).active]
    return control.ss(A, B, np.eye(n), np.zeros((n, B.shape[1])), states=names, inputs=inputs, outputs=names,
                      name=arm.name.replace(".", "_"))


def rollout(arm: Arm, z0, tau=None, *, steps: int, timestep: float = 1e-3) -> np.ndarray:
    """RK4 integration of ``steps`` steps of ``timestep`` [s] from each state, torques held constant.

    Args:
      z0: initial states, shape ``(batch, 2n)`` (or ``(2n,)``).
      tau: torques of the active joints [N m], shape ``(batch, nu)``, broadcast; None is zero.

    Returns:
      the final states, shape of z0. The batch runs in parallel (numba threads).
    """
    k, n, q, qd = _split(arm, z0)
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0:
        raise ParameterError(f"steps must be an integer >= 0, got {steps!r}")
    lead = np.shape(z0)[:-1]
    tau = _tau_array(k, tau)
    if _lead(z0, tau) != lead:
        raise ParameterError(f"tau of shape {tau.shape} does not broadcast to the states' {lead}")
    nu = k.active.shape[0]
    qb, qdb = _batch(q, n, "q", lead, np.float64), _batch(qd, n, "qd", lead, np.float64)
    _rollout_batch(k, qb, qdb, _batch(tau, nu, "tau", lead, np.float64), float(timestep), int(steps))
    return np.concatenate([qb, qdb], axis=-1).reshape(np.shape(z0))


def joint_positions(arm: Arm, q) -> np.ndarray:
    """Positions (x, z) [m] of the joints and the tip in the arm's plane, base at the origin, z up.

    Shape ``(..., n + 1, 2)``: row 0 is the base, row i the joint at the end of link i, row n the tip.
    """
    q = np.asarray(q, dtype=float)
    th = np.cumsum(q, axis=-1)
    L = np.array([link.length for link in arm.links])
    xz = np.stack([np.cumsum(L * np.sin(th), axis=-1), np.cumsum(L * np.cos(th), axis=-1)], axis=-1)
    return np.concatenate([np.zeros(q.shape[:-1] + (1, 2)), xz], axis=-2)
