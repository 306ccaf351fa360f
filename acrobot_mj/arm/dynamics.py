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

Layers: the ``*_kernel`` functions of :mod:`acrobot_mj.arm.kernels` are ``@jitable`` single-state kernels that write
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

from acrobot_mj.errors import ParameterError
from .description import Arm
from .kernels import (active_torque_kernel, active_work_shape, bias_kernel,
                      kinetic_energy_kernel, mass_matrix_kernel, potential_energy_kernel, qacc_kernel,
                      rk4_step_kernel, rk4_stages_shape, work_shape)

__all__ = [
    "ArmTerms",
    "terms",
    "input_matrix",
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
