"""The analytic model of the vertical Acrobot, equations (1)-(8) of the paper, and its linearization (18).

Conventions (the paper's, and MuJoCo's ``qpos`` in :mod:`acrobot_mj.arm.model`):

* ``q1`` [rad] is the angle of link 1 from the upward vertical, ``q2`` [rad] the angle of link 2 relative to
  link 1; ``q = (0, 0)`` is the upward target position, ``q = (pi, 0)`` hangs straight down.
* The state is ``z = (q1, q2, q1dot, q2dot)`` [rad, rad, rad/s, rad/s]; the input is the elbow torque tau [N m].
* The equations of motion are ``N(q) qddot + M(q, qdot) + P(q) = (0, tau)`` with N, M, P of (3)-(5), and
  ``qddot = g(z) + h(z) tau`` with ``g = -N^-1 (M + P)`` and ``h = N^-1 (0, 1)``. The minus sign in g is
  missing from the paper's printed (7) (``docs/paper-errata.md``, E1).

Every function here is written once, with plain arithmetic and numpy ufuncs, so that it serves both

* a scalar call per control step (pass Python floats; no array is allocated), and
* a batched call over thousands of states at once (pass arrays; everything broadcasts over leading axes),

and also complex numbers, which :func:`linearize` uses for an exact complex-step derivative; the kernels marked
``@jitable`` can also be called from numba-compiled code (see :mod:`acrobot_mj._jit`). The formulas (3)-(5)
appear only in :func:`inertia_terms`, :func:`coriolis_terms` and :func:`gravity_terms`.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numba
import numpy as np

from acrobot_mj._jit import entry_point, jitable
from acrobot_mj.arm.params import PAPER, AcrobotParams

__all__ = [
    "Coefficients",
    "coefficients",
    "inertia_terms",
    "coriolis_terms",
    "gravity_terms",
    "potential_energy",
    "drift_input_terms",
    "mass_matrix",
    "bias",
    "drift_and_input",
    "qacc",
    "state_derivative_terms",
    "state_derivative",
    "one_state_derivative",
    "energy",
    "linearize",
    "tip_position",
]


class Coefficients(NamedTuple):
    """Lumped constants of (3)-(5), computed once per :class:`AcrobotParams`.

    ``N11 = a + 2 b cos q2``, ``N12 = N21 = c + b cos q2``, ``N22 = c`` [kg m^2];
    ``M1 = -b sin q2 (2 q1dot q2dot + q2dot^2)``, ``M2 = b sin q2 q1dot^2`` [N m];
    ``P1 = -d1 sin q1 - d2 sin(q1 + q2)``, ``P2 = -d2 sin(q1 + q2)`` [N m].
    """

    a: float  # m1 l1^2 + m2 l2^2 + m2 L1^2 + J1 + J2 [kg m^2]
    b: float  # m2 L1 l2 [kg m^2]
    c: float  # m2 l2^2 + J2 [kg m^2]
    d1: float  # (m1 l1 + m2 L1) g [N m]
    d2: float  # m2 l2 g [N m]


def coefficients(params: AcrobotParams = PAPER) -> Coefficients:
    """The lumped constants of (3)-(5) for ``params`` (cached; params are immutable).

    A :class:`Coefficients` passes through unchanged, so the functions here that need only the equations of
    motion (not the lengths: :func:`tip_position` does) also take the lumped constants of an identified model.
    """
    return params if isinstance(params, Coefficients) else _coefficients(params)


@functools.lru_cache(maxsize=256)
def _coefficients(params: AcrobotParams) -> Coefficients:
    p = params
    return Coefficients(
        a=p.m1 * p.l1**2 + p.m2 * p.l2**2 + p.m2 * p.L1**2 + p.J1 + p.J2,
        b=p.m2 * p.L1 * p.l2,
        c=p.m2 * p.l2**2 + p.J2,
        d1=(p.m1 * p.l1 + p.m2 * p.L1) * p.g,
        d2=p.m2 * p.l2 * p.g,
    )


# --- (3)-(5): the only place the formulas are written --------------------------------------------------


@jitable
def inertia_terms(q2, k: Coefficients):
    """(3) the inertia matrix N(q) as its three distinct entries ``(N11, N12, N22)`` [kg m^2]."""
    bc = k.b * np.cos(q2)
    return k.a + 2.0 * bc, k.c + bc, k.c + 0.0 * bc


@jitable
def coriolis_terms(q2, qd1, qd2, k: Coefficients):
    """(4) the velocity terms ``(M1, M2)`` [N m]."""
    bs = k.b * np.sin(q2)
    return -bs * qd1 * qd2 - bs * (qd1 + qd2) * qd2, bs * qd1 * qd1


@jitable
def gravity_terms(q1, q2, k: Coefficients):
    """(5) the gravity terms ``(P1, P2)`` [N m]; P is the gradient of :func:`potential_energy`."""
    s12 = k.d2 * np.sin(q1 + q2)
    return -k.d1 * np.sin(q1) - s12, -s12


@jitable
def potential_energy(q1, q2, k: Coefficients):
    """Potential energy [J] relative to the shoulder height; its gradient is P of (5)."""
    return k.d1 * np.cos(q1) + k.d2 * np.cos(q1 + q2)


@jitable
def drift_input_terms(q1, q2, qd1, qd2, k: Coefficients):
    """(6)-(8): ``(g1, g2, h1, h2)`` with ``qddot = g + h tau`` [rad/s^2, rad/s^2 per N m].

    ``g = -N^-1 (M + P)`` (the sign that follows from (1)-(2); the printed (7) has none) and
    ``h = (-N12, N11) / det N`` as in (8).
    """
    n11, n12, n22 = inertia_terms(q2, k)
    m1, m2 = coriolis_terms(q2, qd1, qd2, k)
    p1, p2 = gravity_terms(q1, q2, k)
    f1, f2 = m1 + p1, m2 + p2
    inv_det = 1.0 / (n11 * n22 - n12 * n12)
    h1, h2 = -n12 * inv_det, n11 * inv_det
    g1 = (n12 * f2 - n22 * f1) * inv_det
    g2 = (n12 * f1 - n11 * f2) * inv_det
    return g1, g2, h1, h2


# --- array front ends: z has shape (..., 4), q and qd (..., 2) -------------------------------------------


def _split(z):
    z = np.asarray(z)
    if z.shape[-1] != 4:
        raise ValueError(f"state z must have last axis of length 4 (q1, q2, q1dot, q2dot), got shape {z.shape}")
    return z[..., 0], z[..., 1], z[..., 2], z[..., 3]


def mass_matrix(q, params: AcrobotParams = PAPER) -> np.ndarray:
    """N(q) of (3), shape ``(..., 2, 2)`` [kg m^2], for q of shape ``(..., 2)``."""
    q = np.asarray(q)
    n11, n12, n22 = inertia_terms(q[..., 1], coefficients(params))
    return np.stack([np.stack([n11, n12], -1), np.stack([n12, n22], -1)], -2)


def bias(q, qd, params: AcrobotParams = PAPER) -> np.ndarray:
    """M(q, qdot) + P(q) of (4)-(5), shape ``(..., 2)`` [N m]; MuJoCo calls this ``qfrc_bias``."""
    q, qd = np.asarray(q), np.asarray(qd)
    k = coefficients(params)
    m1, m2 = coriolis_terms(q[..., 1], qd[..., 0], qd[..., 1], k)
    p1, p2 = gravity_terms(q[..., 0], q[..., 1], k)
    return np.stack([m1 + p1, m2 + p2], -1)


def drift_and_input(z, params: AcrobotParams = PAPER) -> tuple[np.ndarray, np.ndarray]:
    """``(g, h)`` of (7)-(8), each of shape ``(..., 2)``, for z of shape ``(..., 4)``."""
    g1, g2, h1, h2 = drift_input_terms(*_split(z), coefficients(params))
    return np.stack([g1, g2], -1), np.stack([h1, h2], -1)


def qacc(z, tau, params: AcrobotParams = PAPER) -> np.ndarray:
    """Joint accelerations ``g(z) + h(z) tau`` [rad/s^2], shape ``(..., 2)``; tau [N m] broadcasts with z[..., 0]."""
    g1, g2, h1, h2 = drift_input_terms(*_split(z), coefficients(params))
    return np.stack([g1 + h1 * tau, g2 + h2 * tau], -1)


@jitable
def state_derivative_terms(q1, q2, qd1, qd2, tau, k: Coefficients):
    """(6) ``zdot = (q1dot, q2dot, g1 + h1 tau, g2 + h2 tau)`` as four terms."""
    g1, g2, h1, h2 = drift_input_terms(q1, q2, qd1, qd2, k)
    return qd1 + 0.0 * g1, qd2 + 0.0 * g1, g1 + h1 * tau, g2 + h2 * tau


def state_derivative(z, tau, params: AcrobotParams = PAPER) -> np.ndarray:
    """(6) ``zdot = (q1dot, q2dot, g1 + h1 tau, g2 + h2 tau)``, shape ``(..., 4)``."""
    dz = state_derivative_terms(*_split(z), tau, coefficients(params))
    return np.array(dz) if np.ndim(dz[2]) == 0 else np.stack(dz, -1)  # one state: no stacking of 0-d arrays


@numba.njit(cache=True, error_model="numpy")
def _one_state_derivative(q1, q2, qd1, qd2, tau, k):
    return state_derivative_terms(q1, q2, qd1, qd2, tau, k)


@functools.cache
def _one_state_entry():
    return entry_point(_one_state_derivative, 0.0, 0.0, 0.0, 0.0, 0.0, coefficients(PAPER))


def one_state_derivative(z, tau: float, params: AcrobotParams = PAPER) -> np.ndarray:
    """:func:`state_derivative` of one real state z (4,) and one torque tau [N m] for ``params`` (or its
    :class:`Coefficients`), compiled: its numbers at a tenth of the numpy scalars' cost; shape (4,)."""
    q1, q2, qd1, qd2 = z.tolist() if isinstance(z, np.ndarray) else (float(x) for x in z)
    return np.array(_one_state_entry()(q1, q2, qd1, qd2, float(tau), coefficients(params)))


def energy(z, params: AcrobotParams = PAPER) -> np.ndarray:
    """Total mechanical energy ``qdot' N qdot / 2 + V(q)`` [J], shape ``z.shape[:-1]``."""
    q1, q2, qd1, qd2 = _split(z)
    k = coefficients(params)
    n11, n12, n22 = inertia_terms(q2, k)
    kinetic = 0.5 * (n11 * qd1 * qd1 + 2.0 * n12 * qd1 * qd2 + n22 * qd2 * qd2)
    return kinetic + potential_energy(q1, q2, k)


def linearize(params: AcrobotParams = PAPER, z0=(0.0, 0.0, 0.0, 0.0), tau0: float = 0.0):
    """(18): the linearization ``zdot ~ A (z - z0) + B (tau - tau0)`` at ``z0`` (default: the upward target).

    Computed from :func:`state_derivative` by the complex-step derivative, which is exact to rounding (no
    truncation error), so the linear model can never drift from the nonlinear one.

    Returns:
      ``(A, B)`` with shapes ``(4, 4)`` and ``(4, 1)``.
    """
    h = 1e-30
    z0 = np.asarray(z0, dtype=float)
    zc = z0 + 1j * h * np.eye(4)  # one perturbed copy of z0 per column
    A = (state_derivative(zc, tau0 + 0j, params).imag / h).T
    B = (state_derivative(z0 + 0j, tau0 + 1j * h, params).imag / h).reshape(4, 1)
    return A, B


def tip_position(q, params: AcrobotParams = PAPER) -> np.ndarray:
    """Position (x, z) [m] of the end of link 2 in the arm's plane, shoulder at the origin, z up.

    ``x = L1 sin q1 + L2 sin(q1 + q2)``, ``z = L1 cos q1 + L2 cos(q1 + q2)``; shape ``(..., 2)``.
    """
    q = np.asarray(q)
    q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
    return np.stack([params.L1 * np.sin(q1) + params.L2 * np.sin(q12),
                     params.L1 * np.cos(q1) + params.L2 * np.cos(q12)], -1)
