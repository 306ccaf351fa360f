"""The planned trajectory of the active link, (9)-(12) of the paper, in its self-consistent reading.

    q2bar(t)      = q2e - (q2e - q2s) e^{-p3 t} sin(w t + phi) / s
    q2bar_dot(t)  = (q2e - q2s) e^{-p3 t} [ p3 sin(w t + phi) / s - p2 cos(w t + phi) ]
    q2bar_ddot(t) = (q2e - q2s) e^{-p3 t} [ (p2^2 s - p3^2 / s) sin(w t + phi) + 2 p2 p3 cos(w t + phi) ]

with ``s = sqrt(1 - p1^2)``, ``w = p2 s`` [rad/s] and ``phi = arccos(p1)``. The printed (9) lacks the factor
``1/s`` (without it q2bar(0) != q2s, against (12)); the printed (10) lacks the factor ``p2`` on its cosine term;
(11) as printed is the exact second derivative of this reading. The initial velocity is
``q2bar_dot(0) = (q2e - q2s)(p3 - p1 p2)``, which is zero only when ``p3 = p1 p2`` -- not for the paper's (23)
or (26), against the velocity half of (12). See ``docs/paper-errata.md`` (E2-E4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from acrobot_mj._jit import jitable
from acrobot_mj.errors import ParameterError

__all__ = ["Trajectory", "planned_terms", "PAPER_23", "PAPER_26"]


@jitable
def planned_terms(t, p1, p2, p3, q2s, q2e):
    """(9)-(11): angle [rad], velocity [rad/s], acceleration [rad/s^2] of the plan at t [s] (float or array).

    The one implementation of the formulas; :meth:`Trajectory.evaluate` validates and calls it.
    """
    s = math.sqrt(1.0 - p1 * p1)
    span = q2e - q2s
    theta = p2 * s * t + math.acos(p1)
    e = span * np.exp(-p3 * t)
    sin, cos = np.sin(theta), np.cos(theta)
    q = q2e - e * sin / s  # (9), with the 1/s that (12) needs
    qd = e * (p3 * sin / s - p2 * cos)  # (10), with the p2 the printed one lacks
    qdd = e * ((p2 * p2 * s - p3 * p3 / s) * sin + 2.0 * p2 * p3 * cos)  # (11) as printed
    return q, qd, qdd


def _finite(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{name} must be finite, got {value!r}")
    return value


@dataclass(frozen=True, slots=True)
class Trajectory:
    """Planned angle of the active link (9) with its parameters.

    Attributes:
      p1: damping-like shape parameter, in the open interval (0, 1) [-].
      p2: frequency parameter, > 0 [rad/s]. The oscillation frequency is ``p2 sqrt(1 - p1^2)``.
      p3: decay rate, > 0 [1/s]. The paper asks for p3 > 5 but uses p3 = 5 in (26); we accept any p3 > 0.
      q2s: start angle of the active link [rad] (0 in (22)).
      q2e: end angle of the active link [rad] (-2 pi: the paper's runs reach q2 -> -2 pi).
    """

    p1: float
    p2: float
    p3: float
    q2s: float = 0.0
    q2e: float = -2.0 * math.pi

    def __post_init__(self) -> None:
        for name in ("p1", "p2", "p3", "q2s", "q2e"):
            object.__setattr__(self, name, _finite(name, getattr(self, name)))
        if not 0.0 < self.p1 < 1.0:
            raise ParameterError(f"p1 must lie in the open interval (0, 1), got {self.p1!r}")
        if self.p2 <= 0.0:
            raise ParameterError(f"p2 must be > 0 rad/s, got {self.p2!r}")
        if self.p3 <= 0.0:
            raise ParameterError(f"p3 must be > 0 1/s, got {self.p3!r}")

    def evaluate(self, t):
        """Angle [rad], velocity [rad/s] and acceleration [rad/s^2] of the reference at times ``t`` [s].

        ``t`` may be a float or an array of any shape (the outputs have its shape).
        """
        return planned_terms(t, self.p1, self.p2, self.p3, self.q2s, self.q2e)

    @property
    def initial_velocity(self) -> float:
        """``q2bar_dot(0) = (q2e - q2s)(p3 - p1 p2)`` [rad/s]: nonzero unless p3 = p1 p2."""
        return (self.q2e - self.q2s) * (self.p3 - self.p1 * self.p2)


#: The paper's first, failing choice (23).
PAPER_23 = Trajectory(p1=0.5, p2=4.0, p3=8.0)
#: The paper's working choice (26).
PAPER_26 = Trajectory(p1=0.5, p2=9.0, p3=5.0)
