"""The model identifier of ``robust2`` (:class:`acrobot_mj.controllers.adaptive.RobustController`): least squares
of the paper's two-link arm -- the lumped coefficients (a, b, c, d1, d2) of
:class:`acrobot_mj.arm.paper_model.Coefficients`, the joints' viscous damping [N m s/rad] and Coulomb friction
[N m] -- from its measured motion (:func:`regressor`, :class:`ModelIdentifier`, :class:`Identification`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from acrobot_mj._jit import entry_point, jitable
from acrobot_mj.arm import paper_model
from acrobot_mj.arm.params import PAPER, AcrobotParams
from acrobot_mj.controllers.paper import wrap_angle
from acrobot_mj.errors import ParameterError

__all__ = ["regressor", "Identification", "ModelIdentifier", "add_kernel", "gap_kernel", "COUNT_NAMES"]


#: the identifier's counters (:attr:`ModelIdentifier.counts`, float64): the current segment number, the samples
#: added so far, of those the samples with both neighbours in the same segment, the window's length
COUNT_NAMES = ("segment", "added", "usable", "cap")
_SEGMENT, _ADDED, _USABLE, _CAP = range(len(COUNT_NAMES))


@jitable
def add_kernel(counts, store, q1, q2, h, tau):
    """:meth:`ModelIdentifier.add` on the counters and the sample store (rows q1 [rad], q2 [rad], tau [N m], h [s],
    segment; a ring of the window's length once it is full; room for this sample is the caller's)."""
    n, cap, segment = int(counts[_ADDED]), int(counts[_CAP]), counts[_SEGMENT]
    if min(n, cap) >= 2 and store[(n - 2) % cap, 4] == segment:  # the previous sample now has both neighbours
        counts[_USABLE] += 1.0
    row = n % cap
    store[row, 0], store[row, 1], store[row, 2], store[row, 3], store[row, 4] = q1, q2, tau, h, segment
    counts[_ADDED] = n + 1


@jitable
def gap_kernel(counts):
    """:meth:`ModelIdentifier.gap` on the counters."""
    counts[_SEGMENT] += 1.0


@numba.njit(cache=True, error_model="numpy")
def _add(counts, store, q1, q2, h, tau):
    add_kernel(counts, store, q1, q2, h, tau)


@numba.njit(cache=True, error_model="numpy")
def _gap(counts):
    gap_kernel(counts)


#: the kernels' machine code, called without numba's type dispatch (filled by the first identifier)
_COMPILED: dict = {}


_UNIT = tuple(paper_model.Coefficients(*row) for row in np.eye(5))  # one lumped coefficient at a time


def regressor(q1, q2, qd1, qd2, qdd1, qdd2):
    """The equations of motion written linear in the unknowns: ``Y x = (0, tau)`` [N m].

    x = (a, b, c, d1, d2, b1, c1, b2, c2): the lumped coefficients of :class:`acrobot_mj.arm.paper_model.Coefficients`
    and the joints' viscous damping [N m s/rad] and Coulomb friction [N m] (MuJoCo's ``damping`` and
    ``frictionloss``: ``N qddot + M + P + b qdot + c sign(qdot) = (0, tau)``). The columns of the coefficients are
    (3)-(5) evaluated with one coefficient set to 1 and the others to 0 (the equations are linear in them), so the
    formulas are not written twice. Arguments broadcast; returns ``(Y1, Y2)``, the shoulder's and the elbow's
    rows, each of shape ``(..., 9)``.
    """
    cols1, cols2 = [], []
    for k in _UNIT:
        n11, n12, n22 = paper_model.inertia_terms(q2, k)
        m1, m2 = paper_model.coriolis_terms(q2, qd1, qd2, k)
        p1, p2 = paper_model.gravity_terms(q1, q2, k)
        cols1.append(n11 * qdd1 + n12 * qdd2 + m1 + p1)
        cols2.append(n12 * qdd1 + n22 * qdd2 + m2 + p2)
    zero = 0.0 * (q1 + qd1 + qdd1)
    cols1 += [qd1 + zero, np.sign(qd1) + zero, zero, zero]
    cols2 += [zero, zero, qd2 + zero, np.sign(qd2) + zero]
    return np.stack(np.broadcast_arrays(*cols1), -1), np.stack(np.broadcast_arrays(*cols2), -1)


@dataclass(frozen=True)
class Identification:
    """Result of :meth:`ModelIdentifier.solve`.

    Attributes:
      coefficients: identified (a, b, c, d1, d2) as :class:`acrobot_mj.arm.paper_model.Coefficients`.
      damping, friction: identified (b1, b2) [N m s/rad] and (c1, c2) [N m].
      residual, nominal_residual: RMS equation error [N m] of the fit and of the nominal model (no damping, no
        friction) on the same samples.
      samples: number of samples used.
      accepted: the fit is physically valid (positive-definite inertia, positive gravity moments), its RMS
        error is at most the nominal model's divided by ``improvement``, and the nominal model's RMS error is above
        the identifier's ``floor`` (below it the nominal model explains the motion to the accuracy of the
        difference formulas and is kept).
    """

    coefficients: paper_model.Coefficients
    damping: tuple
    friction: tuple
    residual: float
    nominal_residual: float
    samples: int
    accepted: bool


@dataclass
class ModelIdentifier:
    """Least-squares identification of the arm from its measured motion (:func:`regressor`).

    Fed once per physics step with the measured angles (exact in the benchmark; the velocities and accelerations
    are central differences of three consecutive samples, O(h^2) at a constant step; the velocity is first order
    when the steps differ) and the elbow torque that acted at that
    sample. Samples where the torque jumps (a mode switch, a saturation) break the difference formulas; they are
    removed by one trimming pass (equation errors above ``trim`` times the median absolute error are dropped)
    before the final fit.

    Args:
      params: the nominal model the fit is compared with.
      improvement: a fit is accepted when its RMS error is below the nominal model's divided by this (> 1).
      min_samples: fewest samples for a fit (an integer >= 9, the number of unknowns); max_samples: the most
        recent samples kept (an integer >= min_samples).
      trim: the trimming threshold (> 1).
      floor: RMS equation error [N m] of the nominal model below which no fit is accepted (> 0; the difference
        formulas' own error on an exact model is about 1e-3 N m at a 2 ms step).
    """

    params: AcrobotParams = PAPER
    improvement: float = 4.0
    min_samples: int = 200
    max_samples: int = 20000
    trim: float = 10.0
    floor: float = 1e-2

    def __post_init__(self) -> None:
        if not isinstance(self.params, AcrobotParams):
            raise ParameterError(f"params must be an AcrobotParams, got {type(self.params).__name__}")
        for name in ("improvement", "trim"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 1.0 or not math.isfinite(v):
                raise ParameterError(f"{name} must be a finite number > 1, got {v!r}")
        if isinstance(self.floor, bool) or not isinstance(self.floor, (int, float)) or not self.floor > 0.0 \
                or not math.isfinite(self.floor):
            raise ParameterError(f"floor must be a finite number > 0, got {self.floor!r}")
        for name, lo in (("min_samples", 9), ("max_samples", self.min_samples)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ParameterError(f"{name} must be an integer >= {lo}, got {v!r}")
        self._nominal = np.array(list(paper_model.coefficients(self.params)) + [0.0] * 4)
        if not _COMPILED:
            _COMPILED["add"] = entry_point(_add, np.zeros(4), np.zeros((1, 5)), 0.0, 0.0, 0.0, 0.0)
            _COMPILED["gap"] = entry_point(_gap, np.zeros(4))
        self.reset()

    def reset(self) -> None:
        """Forget every sample."""
        self.counts = np.zeros(len(COUNT_NAMES))  # the segment, the samples added and those usable
        self.counts[_CAP] = self.max_samples + 2  # the most recent samples and their two neighbours are kept
        self.store = np.zeros((min(self.max_samples + 2, 1024), 5))  # grown by grow() as samples arrive
        # the regressor rows of the samples so far (while none has left the window), and their normal equations
        self._done = 1  # rows are stored for the samples before this one (counted from the first)
        self._Y = np.empty((0, 2, 9))  # (shoulder row, elbow row) of each stored sample
        self._T = np.empty(0)  # the torque of each stored sample [N m]
        self._n = 0  # stored samples
        self._G = np.zeros((9, 9))  # sum of Y1 Y1' + Y2 Y2' over the stored samples
        self._b = np.zeros(9)  # sum of Y2 tau

    @property
    def _added(self) -> int:
        return int(self.counts[_ADDED])

    def _kept(self) -> int:
        """The number of samples kept (the window's length)."""
        return min(self._added, self.max_samples + 2)

    def grow(self) -> None:
        """Make room in :attr:`store` for the next sample (doubling it, up to the window's length)."""
        rows, cap = len(self.store), self.max_samples + 2
        if self._kept() >= rows and rows < cap:
            store = np.zeros((min(2 * rows, cap), 5))
            store[:rows] = self.store
            self.store = store

    def gap(self) -> None:
        """The next sample does not follow the previous one (samples were left out in between)."""
        _COMPILED["gap"](self.counts)

    @property
    def samples(self) -> int:
        """Samples with both neighbours known in the same segment (usable in a fit)."""
        if self._added <= self.max_samples + 2:
            return int(self.counts[_USABLE])
        g = self._series(0)[3]
        return int(np.count_nonzero(g[:-2] == g[2:]))

    def add(self, q, h: float, tau: float) -> None:
        """The angles q (q1, q2) [rad], sampled h [s] after the previous ones, and the torque [N m] that acted at
        that sample."""
        self.grow()
        _COMPILED["add"](self.counts, self.store, float(q[0]), float(q[1]), float(h), float(tau))

    def _series(self, start: int):
        """``(q (m, 2), h, tau, segment)``: the kept samples from the ``start``-th on (counted from 0), oldest
        first, as new C arrays."""
        n, cap = self._added, self.max_samples + 2
        rows = self.store[start:n] if n <= cap else np.concatenate([self.store[n % cap:], self.store[:n % cap]])[start:]
        return np.array(rows[:, :2]), np.array(rows[:, 3]), np.array(rows[:, 2]), np.array(rows[:, 4])

    def _rows(self, start: int = 0):
        """Regressor rows ``(Y1, Y2, tau)`` of the usable samples from the ``start``-th sample kept on (counted
        from 0: the rows of samples start + 1, ... that have both neighbours)."""
        q, h, tau, g = self._series(start)
        d = wrap_angle(q[1:] - q[:-1])  # wrapped increments
        h0, h1 = h[1:-1, None], h[2:, None]
        qd = (d[:-1] + d[1:]) / (h0 + h1)
        qdd = 2.0 * (d[1:] / h1 - d[:-1] / h0) / (h0 + h1)
        qm = q[1:-1]
        Y1, Y2 = regressor(qm[:, 0], qm[:, 1], qd[:, 0], qd[:, 1], qdd[:, 0], qdd[:, 1])
        ok = g[:-2] == g[2:]
        return Y1[ok], Y2[ok], tau[1:-1][ok]

    def _stored(self) -> bool:
        """Bring the stored rows and their normal equations up to date with the samples added since the last call
        (only the new rows are computed); False once samples have left the window (then nothing is stored)."""
        if self._added > self.max_samples + 2:
            return False
        if self._added - 1 > self._done:
            Y1, Y2, tau = self._rows(self._done - 1)
            self._done = self._added - 1
            n, k = self._n, len(tau)
            if n + k > len(self._T):  # grow the stores geometrically
                cap = max(2 * len(self._T), n + k, 256)
                self._Y = np.concatenate([self._Y[:n], np.empty((cap - n, 2, 9))])
                self._T = np.concatenate([self._T[:n], np.empty(cap - n)])
            self._Y[n:n + k, 0], self._Y[n:n + k, 1], self._T[n:n + k] = Y1, Y2, tau
            self._n = n + k
            self._G += Y1.T @ Y1 + Y2.T @ Y2
            self._b += Y2.T @ tau
        return True

    def solve(self, *, batch: bool = False) -> Identification | None:
        """The least-squares fit of the samples so far, or None with fewer than ``min_samples``.

        The fit solves the normal equations of the rows accumulated since the start (each sample's rows computed
        once), refined on the rows themselves to the accuracy of an orthogonal factorization; ``batch=True``, or
        an ill-conditioned fit, or samples that have left the window, solve the least-squares problem of all
        samples from scratch instead (the reference: both agree to rounding).
        """
        if self.samples < self.min_samples:
            return None
        if batch or not self._stored():
            return self._solve_batch()
        n = self._n
        Y, T = self._Y[:n], self._T[:n]
        scale = np.maximum(np.sqrt(np.diag(self._G) / (2 * n)), 1e-12)
        ok, x = self._normal_fit(self._G, self._b, scale, Y, T)
        if not ok:
            return self._solve_batch()
        err = np.abs(Y[:, 0] @ x) + np.abs(Y[:, 1] @ x - T)  # each sample's shoulder plus elbow equation error
        keep = err <= self.trim * max(float(np.median(err)), 1e-12)
        drop = ~keep
        Yd, Td = np.compress(drop, Y, axis=0), T[drop]  # Y[drop] (compress copies the rows faster)
        G = self._G - (Yd[:, 0].T @ Yd[:, 0] + Yd[:, 1].T @ Yd[:, 1])
        b = self._b - Yd[:, 1].T @ Td
        Yk, Tk = np.compress(keep, Y, axis=0), T[keep]
        ok, x = self._normal_fit(G, b, scale, Yk, Tk)
        if not ok:
            return self._solve_batch()

        def rms(v):
            r1, r2 = Yk[:, 0] @ v, Yk[:, 1] @ v - Tk
            return float(np.sqrt((r1 @ r1 + r2 @ r2) / (2 * len(Tk))))

        return self._identification(x, rms(x), rms(self._nominal), len(Tk))

    @staticmethod
    def _normal_fit(G, b, scale, Y, tau, max_cond: float = 1e10):
        """``(ok, x)``: the least-squares solution of the rows ``Y`` (shoulder rows = 0, elbow rows = tau) from their
        normal equations ``G x = b``, column-scaled by ``scale``, with two steps of iterative refinement on the
        residual of the rows; not ok when the scaled G has a condition number above ``max_cond``."""
        Gs = G / np.outer(scale, scale)
        w = np.linalg.eigvalsh(Gs)
        if not (w[0] > 0 and w[-1] <= max_cond * w[0]):
            return False, None
        c = np.linalg.cholesky(Gs)

        def solve(r):
            return np.linalg.solve(c.T, np.linalg.solve(c, r / scale)) / scale

        x = solve(b)
        for _ in range(2):
            r1, r2 = -(Y[:, 0] @ x), tau - Y[:, 1] @ x
            x = x + solve(Y[:, 0].T @ r1 + Y[:, 1].T @ r2)
        return True, x

    def _identification(self, x, res: float, nom: float, samples: int) -> Identification:
        k = paper_model.Coefficients(*(float(v) for v in x[:5]))
        # N(q) positive definite for every q2 (det = a c - c^2 - b^2 cos^2 q2), positive moments
        valid = k.c > 0 and k.a * k.c - k.c * k.c - k.b * k.b > 0 and k.b > 0 and k.d1 > 0 and k.d2 > 0
        return Identification(k, (float(x[5]), float(x[7])), (float(x[6]), float(x[8])), res, nom, samples,
                              bool(valid and res * self.improvement < nom and nom > self.floor))

    def _solve_batch(self) -> Identification:
        """:meth:`solve` by an orthogonal least-squares solve of every kept sample's rows, computed afresh."""
        Y1, Y2, tau = self._rows()
        A = np.concatenate([Y1, Y2])
        y = np.concatenate([np.zeros_like(tau), tau])
        scale = np.maximum(np.sqrt(np.mean(A * A, axis=0)), 1e-12)

        def fit(rows):
            return np.linalg.lstsq(A[rows] / scale, y[rows], rcond=1e-10)[0] / scale

        x = fit(slice(None))
        e = np.abs(A @ x - y)
        n = len(tau)
        keep = np.tile(e[:n] + e[n:], 2) <= self.trim * max(float(np.median(e[:n] + e[n:])), 1e-12)
        x = fit(keep)
        rms = lambda v: float(np.sqrt(np.mean((A[keep] @ v - y[keep]) ** 2)))  # noqa: E731
        return self._identification(x, rms(x), rms(self._nominal), int(keep.sum() // 2))
