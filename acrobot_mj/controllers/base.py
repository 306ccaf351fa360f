"""What every controller of the paper's method shares: its constants (24) and section 5, angle folding, pole
placement with python-control, and the switch record. Imported by :mod:`acrobot_mj.controllers.paper` (the
two-link Acrobot, which re-exports these names) and :mod:`acrobot_mj.controllers.planned` (any arm)."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from acrobot_mj._jit import jitable
from acrobot_mj.controllers import designs
from acrobot_mj.errors import ParameterError

__all__ = ["TWO_PI", "PAPER_POLES", "PAPER_ALPHA", "PAPER_KP", "PAPER_KD", "SWITCHING_RULES", "MAX_POLE", "MIN_POLE",
           "wrap_angle", "saturate", "rem", "validate_poles", "place_gain", "SwitchEvent"]

TWO_PI = 2.0 * math.pi
PAPER_POLES = (-3.0, -4.0, -5.0, -6.0)  #: closed-loop poles of (19), section 5
PAPER_ALPHA = (0.05, 0.05, 0.1, 0.1)  #: half-widths of the switching box (13), from (24) [rad, rad, rad/s, rad/s]
PAPER_KP = 25.0  #: (24) [1/s^2]
PAPER_KD = 10.0  #: (24) [1/s]
SWITCHING_RULES = ("rem", "wrap")
MAX_POLE = 1e4  #: largest pole modulus accepted for (19) [rad/s]
MIN_POLE = 1e-3  #: smallest distance of a pole from the imaginary axis [rad/s]


@jitable
def wrap_angle(a):
    """Wrap angles [rad] into [-pi, pi): the signed distance to the nearest multiple of 2 pi."""
    return (a + math.pi) % TWO_PI - math.pi


@jitable
def saturate(u, limit):
    """``u`` clipped to [-limit, limit] [N m] (``limit = inf``: unchanged); NaN stays NaN, as with ``min(max())``."""
    if u > limit:
        return limit
    if u < -limit:
        return -limit
    return u


def rem(a, b: float = TWO_PI):
    """MATLAB's ``rem(a, b) = a - fix(a / b) b``: the remainder with the sign of ``a`` (as in (13))."""
    return np.fmod(a, b)


def validate_poles(poles, n: int = 4) -> np.ndarray:
    """Check closed-loop poles for (19): n (4) distinct finite values, real or in conjugate pairs, Re < 0."""
    try:
        p = np.asarray(poles, dtype=complex).ravel()
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"poles must be numbers, got {poles!r}") from exc
    if p.size != n:
        raise ParameterError(f"need exactly {n} closed-loop poles (one per state), got {p.size}")
    if not np.all(np.isfinite(p)):
        raise ParameterError(f"poles must be finite, got {poles!r}")
    if np.any(p.real >= 0):
        raise ParameterError(f"poles must lie in the open left half-plane (real part < 0), got {poles!r}")
    if np.any(np.abs(p) > MAX_POLE) or np.any(p.real > -MIN_POLE):
        raise ParameterError(f"poles must have modulus <= {MAX_POLE:g} and real part <= -{MIN_POLE:g} rad/s (what"
                             f" pole placement resolves in double precision), got {poles!r}")
    gaps = np.abs(p[:, None] - p[None, :]) + np.eye(n)
    if np.any(gaps <= 1e-9 * np.maximum(1.0, np.abs(p))[:, None]):
        raise ParameterError(f"poles must be distinct (python-control's place needs it), got {poles!r}")
    for x in p[np.abs(p.imag) > 0]:
        if not np.any(np.isclose(p, np.conj(x), rtol=0, atol=1e-12)):
            raise ParameterError(f"complex poles must come in conjugate pairs; {x} has no partner in {poles!r}")
    return p


def place_gain(A, B, poles) -> np.ndarray:
    """The gain K with eig(A - B K) = poles, verified: shape (n,) for a single input, (m, n) for B of shape (n, m).

    python-control's ``place`` (for several inputs, scipy's robust Kautsky-Nichols/Tits-Yang placement); the
    closed-loop eigenvalues are recomputed and compared with the requested poles (relative 1e-6), so an
    ill-conditioned placement is an error instead of a silently wrong gain.
    """
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] < 1 or B.ndim > 2 or B.shape[0] != A.shape[0]:
        raise ParameterError(f"need a square A (n x n) and a B with n rows, got shapes {A.shape} and {B.shape}")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise ParameterError("A and B must be finite")
    n = A.shape[0]
    p = validate_poles(poles, n)
    single = B.ndim == 1 or B.shape[1] == 1
    B = B.reshape(n, -1)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # scipy's "convergence was not reached": checked below
        try:
            K = designs.place(A, B, p).reshape(B.shape[1], n)
        except (ValueError, ArithmeticError) as exc:
            raise ParameterError(f"pole placement failed for the poles {poles!r}: {exc}") from None
        ev = np.linalg.eigvals(A - B @ K) if np.all(np.isfinite(K)) else np.full(n, np.nan)
    got, want = np.sort_complex(ev), np.sort_complex(p)
    if not np.all(np.abs(got - want) <= 1e-6 * np.maximum(1.0, np.abs(want))):
        raise ParameterError(f"pole placement cannot reach the poles {poles!r} accurately (eig(A - B K) ="
                             f" {np.round(got, 6).tolist()}); choose poles of moderate size, e.g. within [-100, -0.1]")
    return K.ravel() if single else K


@dataclass(frozen=True)
class SwitchEvent:
    """The one switch from tracking to balancing: time [s] and state z [rad, rad/s] at which (13) first held."""

    time: float
    state: tuple
