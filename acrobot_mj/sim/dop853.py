"""A compiled DOP853 for the closed loops of the Acrobot model (6) with a compiled torque law: scipy's
:class:`scipy.integrate.DOP853` step for step (its Butcher tableau, error estimator, step-size control, initial
step and dense output), with the right-hand side and the solver's arithmetic in numba. Its sums are scipy's
``np.dot`` calls, which numba passes to the same BLAS routines: its steps and states are scipy's to the bit (where
the two BLAS builds agree; in index order instead, the error estimate's last bits change the accepted steps and
the solution moves by up to ~1e-6 relative on these non-smooth closed loops; docs/research/log.md, 2026-12-21).

:class:`CompiledDOP853` has the interface of scipy's solver that :mod:`acrobot_mj.sim.reference` uses
(``step``, ``dense_output``, ``t``, ``t_old``, ``status``) and keeps ``other``: the earliest ``(t, z)`` evaluated
in the last step (its trial stages, rejected attempts and dense output) whose phase differs from the segment's.
The laws (:func:`closed_loop_law`): :class:`~acrobot_mj.controllers.energy.SpongController` and
:class:`~acrobot_mj.controllers.paper.HybridController`.
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np
from scipy.integrate._ivp import dop853_coefficients as _tableau
from scipy.integrate._ivp.rk import Dop853DenseOutput

from acrobot_mj._jit import entry_point
from acrobot_mj.arm import paper_model
from acrobot_mj.arm import kernels
from acrobot_mj.arm.params import PAPER, AcrobotParams
from acrobot_mj.controllers.base import wrap_angle
from acrobot_mj.controllers.energy import SpongController, cost_to_go_kernel, spong_kernel
from acrobot_mj.controllers.paper import HybridController
from acrobot_mj.controllers.planned import control_kernel

__all__ = ["CompiledDOP853", "closed_loop_law", "closed_loop_rhs", "closed_loop_torque", "torques", "SPONG",
           "PAPER_METHOD", "SAFETY", "MIN_FACTOR", "MAX_FACTOR", "solution_at", "cost_screen"]

#: scipy's step-size control (scipy.integrate._ivp.rk)
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0
_STAGES = _tableau.N_STAGES  # 12
_A = np.ascontiguousarray(_tableau.A)  # (16, 16): the 12 stages, then the 3 extra stages of the dense output
_B = np.ascontiguousarray(_tableau.B)
_C = np.ascontiguousarray(_tableau.C)
_E3 = np.ascontiguousarray(_tableau.E3)
_E5 = np.ascontiguousarray(_tableau.E5)
_D = np.ascontiguousarray(_tableau.D)  # (4, 16)
_EXPONENT = -1.0 / (7 + 1)  # scipy: -1 / (error_estimator_order + 1)


SPONG, PAPER_METHOD = 0, 1  #: the kinds of law: SpongController, HybridController


@numba.njit(cache=True, error_model="numpy")
def closed_loop_torque(t, y, law):
    """The torque [N m] and phase of the law of kind ``law[0]`` at time t [s] and state y (4,).

    SPONG: :func:`~acrobot_mj.controllers.energy.spong_kernel` with the arguments ``law[2]``; PAPER_METHOD: the
    paper's controller unlatched since the segment's phase ``law[3][-1]`` ((13) switches tracking (16) to (19)),
    the kernels of :mod:`acrobot_mj.controllers.planned` with the arguments ``law[3]``.
    """
    kind, _, spong, paper = law
    if kind == SPONG:
        K, S, threshold, limit, k, k_e, k_p, k_d, E_desired = spong
        return spong_kernel(y[0], y[1], y[2], y[3], K, S, threshold, limit, k, k_e, k_p, k_d, E_desired)
    terms, plan, Kp, Kd, gain, qe, alpha, use_rem, out, v, work, pwork, phase = paper
    phase = control_kernel(terms, t, y[:2], y[2:], plan, Kp, Kd, gain, qe, alpha, use_rem, phase, out, v, work, pwork)
    return out[0], phase


@numba.njit(cache=True, error_model="numpy")
def closed_loop_rhs(t, y, law):
    """(6) of the model with coefficients ``law[1]`` under :func:`closed_loop_torque`: ``(zdot (4,), phase)``."""
    tau, phase = closed_loop_torque(t, y, law)
    d0, d1, d2, d3 = paper_model.state_derivative_terms(y[0], y[1], y[2], y[3], tau, law[1])
    dz = np.empty(4)
    dz[0], dz[1], dz[2], dz[3] = d0, d1, d2, d3
    return dz, phase


@numba.njit(cache=True, error_model="numpy")
def _torques(law, t, z):
    tau, phase = np.empty(t.size), np.empty(t.size, dtype=np.int64)
    for i in range(t.size):
        tau[i], phase[i] = closed_loop_torque(t[i], z[i], law)
    return tau, phase


def torques(law, t, z) -> tuple[np.ndarray, np.ndarray]:
    """:func:`closed_loop_torque` at times t (m,) [s] and states z (m, 4): ``(tau (m,) [N m], phase (m,))``."""
    return _torques(law, np.ascontiguousarray(t, dtype=float), np.ascontiguousarray(z, dtype=float))


def _spong_args(c: SpongController) -> tuple:
    return (c.K, c.S, float(c.balancing_threshold), float(c.torque_limit), paper_model.coefficients(c.params),
            float(c.k_e), float(c.k_p), float(c.k_d), float(c.E_desired))


def _paper_args(c: HybridController, phase: int) -> tuple:
    p = c.planned
    n = p.arm.n
    return (p.terms, p.plan.table(), float(p.Kp), float(p.Kd), np.ascontiguousarray(p.K, dtype=float),
            np.ascontiguousarray(p.qe, dtype=float), np.array(p.alpha, dtype=float), p.switching == "rem",
            np.zeros(len(p.arm.active)), np.zeros(len(p.arm.active)), np.zeros(kernels.work_shape(n)),
            np.zeros(kernels.active_work_shape(n)), int(phase))


@functools.cache
def _defaults() -> tuple:
    """Arguments of the law not used by a law of the other kind (numba: one type for every law)."""
    return _spong_args(SpongController()), _paper_args(HybridController(), 0)


def closed_loop_law(controller, phase: int, params: AcrobotParams):
    """The law of :func:`closed_loop_rhs` for a SpongController or a HybridController (as it is, unlatched from a
    segment in ``phase``) on the model ``params``; None for other controllers."""
    spong, paper = _defaults()
    if type(controller) is SpongController:
        return SPONG, paper_model.coefficients(params), _spong_args(controller), paper
    if type(controller) is HybridController:
        return PAPER_METHOD, paper_model.coefficients(params), spong, _paper_args(controller, phase)
    return None


@numba.njit(cache=True, error_model="numpy")
def _rms(x):
    """scipy's ``norm``: ``np.linalg.norm(x) / sqrt(size)``, the norm as numpy's ``sqrt(x.dot(x))``."""
    return math.sqrt(np.dot(x, x)) / math.sqrt(x.size)


@numba.njit(cache=True, error_model="numpy")
def _initial_step(law, t0, y0, f0, t_bound, rtol, atol):
    """scipy's ``select_initial_step`` (error estimator order 7, max_step inf, forward)."""
    interval = abs(t_bound - t0)
    if interval == 0.0:
        return 0.0
    scale = atol + np.abs(y0) * rtol
    d0 = _rms(y0 / scale)
    d1 = _rms(f0 / scale)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, interval)
    f1, _ = closed_loop_rhs(t0 + h0, y0 + h0 * f0, law)
    d2 = _rms((f1 - f0) / scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    return min(100.0 * h0, h1, interval)


@numba.njit(cache=True, error_model="numpy")
def _stage(law, t, y, h, K, s, phase, other_t, other_z):
    """K[s] = rhs at stage s of the (extended) tableau; keeps the earliest evaluation of another phase."""
    yy = y + np.dot(K[:s].T, _A[s, :s]) * h
    ts = t + _C[s] * h
    f, ph = closed_loop_rhs(ts, yy, law)
    K[s] = f
    if ph != phase and ts < other_t[0]:
        other_t[0] = ts
        other_z[:] = yy
    return f


@numba.njit(cache=True, error_model="numpy")
def _step(law, t, y, f, h_abs, t_bound, rtol, atol, K, phase, other_t, other_z, resolution):
    """One accepted step of scipy's ``RungeKutta._step_impl`` for DOP853, then its ``_dense_output_impl`` and
    :func:`_check_states`: ``(ok, t_new, y_new, f_new, h_abs_new, F (7, n), checks, states)``; ok False: the step
    became too small."""
    n = y.size
    min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
    if h_abs < min_step:
        h_abs = min_step
    rejected = False
    while True:
        if h_abs < min_step:
            return False, t, y, f, h_abs, np.empty((7, n)), np.empty(1), np.empty((0, n))
        t_new = t + h_abs
        if t_new - t_bound > 0:
            t_new = t_bound
        h = t_new - t
        h_abs = abs(h)
        K[0] = f
        for s in range(1, _STAGES):
            _stage(law, t, y, h, K, s, phase, other_t, other_z)
        y_new = y + h * np.dot(K[:_STAGES].T, _B)
        f_new, ph = closed_loop_rhs(t + h, y_new, law)
        if ph != phase and t + h < other_t[0]:
            other_t[0] = t + h
            other_z[:] = y_new
        K[_STAGES] = f_new
        scale = atol + np.maximum(np.abs(y), np.abs(y_new)) * rtol
        err5 = np.dot(K[:_STAGES + 1].T, _E5) / scale
        err3 = np.dot(K[:_STAGES + 1].T, _E3) / scale
        e5 = math.sqrt(np.dot(err5, err5)) ** 2  # scipy: np.linalg.norm(err5) ** 2
        e3 = math.sqrt(np.dot(err3, err3)) ** 2
        if e5 == 0.0 and e3 == 0.0:
            error_norm = 0.0
        else:
            error_norm = abs(h) * e5 / math.sqrt((e5 + 0.01 * e3) * n)
        if error_norm < 1.0:
            factor = MAX_FACTOR if error_norm == 0.0 else min(MAX_FACTOR, SAFETY * error_norm ** _EXPONENT)
            if rejected:
                factor = min(1.0, factor)
            h_abs *= factor
            break
        h_abs *= max(MIN_FACTOR, SAFETY * error_norm ** _EXPONENT)
        rejected = True
    for s in range(_STAGES + 1, _A.shape[0]):
        _stage(law, t, y, h, K, s, phase, other_t, other_z)
    F = np.empty((7, n))
    for i in range(n):
        dy = y_new[i] - y[i]
        F[0, i] = dy
        F[1, i] = h * K[0, i] - dy
        F[2, i] = 2 * dy - h * (f_new[i] + K[0, i])
    F[3:] = h * np.dot(_D, K)
    checks, states = _check_states(t, t_new, y, F, resolution)
    return True, t_new, y_new, f_new, h_abs, F, checks, states


@numba.njit(cache=True, error_model="numpy")
def _check_states(t_a, t_b, y_old, F, resolution):
    """``np.linspace(t_a, t_b, m + 1)``, m = ceil((t_b - t_a) / resolution) >= 1, and the dense output at all but
    the first: the arithmetic of numpy's linspace and of scipy's ``Dop853DenseOutput._call_impl``, element by
    element: ``(checks (m + 1,), states (m, n))``."""
    m = max(1, math.ceil((t_b - t_a) / resolution))
    checks = np.empty(m + 1)
    step = (t_b - t_a) / m
    for i in range(m + 1):
        checks[i] = i * step + t_a if step != 0.0 else i / m * (t_b - t_a) + t_a
    checks[m] = t_b
    n = y_old.size
    h = t_b - t_a
    states = np.zeros((m, n))
    for k in range(m):
        x = (checks[k + 1] - t_a) / h
        for i in range(n):
            y = 0.0
            for r in range(F.shape[0]):
                y += F[F.shape[0] - 1 - r, i]
                y *= x if r % 2 == 0 else 1.0 - x
            states[k, i] = y + y_old[i]
    return checks, states


@functools.cache
def _step_entry():
    """:func:`_step` for the laws of :func:`closed_loop_law`, without numba's per-call dispatch."""
    return entry_point(_step, closed_loop_law(SpongController(), 0, PAPER), 0.0, np.zeros(4), np.ones(4), 1e-3, 1.0,
                       1e-12, 1e-12, np.zeros((_A.shape[0], 4)), 0, np.full(1, np.inf), np.zeros(4), 1e-4)


class CompiledDOP853:
    """scipy's DOP853 (forward, max_step inf) of :func:`closed_loop_rhs` with ``law`` (:func:`closed_loop_law`)
    from (t0, z0) to t_bound.

    After each :meth:`step`, :meth:`dense_output` is scipy's Dop853DenseOutput of that step, ``other`` the
    earliest ``(t, z)`` of the step's evaluations whose phase differs from ``phase`` (None if none), ``checks``
    the step's ``np.linspace`` at spacing <= ``resolution`` [s] and ``states`` the dense output at checks[1:]."""

    def __init__(self, law, t0: float, z0, t_bound: float, *, phase: int, rtol: float, atol: float,
                 resolution: float) -> None:
        self.law, self.phase, self.resolution = law, int(phase), float(resolution)
        self.t, self.y, self.t_bound, self.rtol, self.atol = float(t0), np.array(z0, dtype=float), float(t_bound), \
            float(rtol), float(atol)
        self.f = closed_loop_rhs(self.t, self.y, law)[0]
        self.h_abs = _initial_step(law, self.t, self.y, self.f, self.t_bound, self.rtol, self.atol)
        self.K = np.empty((_A.shape[0], self.y.size))
        self.t_old, self.status, self.other, self._piece = None, "running", None, None
        self._other_t, self._other_z = np.empty(1), np.empty(self.y.size)

    def step(self):
        """One accepted step; returns None, or a message with status "failed"."""
        if self.t == self.t_bound:
            raise ValueError("the solver is at t_bound")  # reference.py never starts a segment at its end
        self._other_t[0] = np.inf
        ok, t_new, y_new, f_new, self.h_abs, F, self.checks, self.states = _step_entry()(
            self.law, self.t, self.y, self.f, self.h_abs, self.t_bound, self.rtol, self.atol, self.K,
            self.phase, self._other_t, self._other_z, self.resolution)
        if not ok:
            self.status = "failed"
            return "Required step size is less than spacing between numbers."
        self.other = None if self._other_t[0] == np.inf else (float(self._other_t[0]), self._other_z.copy())
        self._piece = Dop853DenseOutput(self.t, t_new, self.y, F)
        self.t_old, self.t, self.y, self.f = self.t, t_new, y_new, f_new
        if self.t - self.t_bound >= 0:
            self.status = "finished"
        return None

    def dense_output(self):
        """scipy's dense output of the last step."""
        return self._piece


def solution_at(solution, t: np.ndarray) -> np.ndarray:
    """``solution(t).T`` (shape (len(t), n)) for the times ``t`` [s]: scipy's OdeSolution evaluated the way it
    evaluates itself -- each time on the piece its ``searchsorted`` picks, by the operations of
    ``Dop853DenseOutput._call_impl`` in their order (:func:`_dop853_dense`, compiled: the same numbers, without a
    Python call per piece); a solution of other pieces, or a descending one, by scipy itself."""
    pieces = solution.interpolants
    if not solution.ascending or not all(type(p) is Dop853DenseOutput for p in pieces):
        return solution(t).T
    index = np.searchsorted(solution.ts_sorted, t, side=solution.side) - 1
    index = np.clip(index, 0, solution.n_segments - 1)
    used = np.unique(index)
    F = np.array([pieces[i].F for i in used])
    t_old = np.array([pieces[i].t_old for i in used])
    h = np.array([pieces[i].h for i in used])
    y_old = np.array([pieces[i].y_old for i in used])
    out = np.empty((len(t), y_old.shape[1]))
    _dop853_dense(np.ascontiguousarray(t, dtype=float), np.searchsorted(used, index), t_old, h, F, y_old, out)
    return out


@numba.njit(cache=True, error_model="numpy")
def _dop853_dense(t, piece, t_old, h, F, y_old, out):
    """``out[j]``: scipy's ``Dop853DenseOutput._call_impl`` at ``t[j]`` on piece ``piece[j]`` (its ``t_old``,
    ``h``, ``F`` (pieces, 7, n), ``y_old``), operation by operation: ``x = (t - t_old) / h``, ``y = 0``, then for
    the rows of F from the last, ``y += f`` and ``y *= x`` or ``y *= 1 - x`` in turn, then ``y += y_old``."""
    rows = F.shape[1]
    for j in range(len(t)):
        p = piece[j]
        x = (t[j] - t_old[p]) / h[p]
        for c in range(out.shape[1]):
            y = 0.0
            for i in range(rows):
                y += F[p, rows - 1 - i, c]
                if i % 2 == 0:
                    y *= x
                else:
                    y *= 1.0 - x
            out[j, c] = y + y_old[p, c]


@numba.njit(cache=True, error_model="numpy")
def cost_screen(z, S, bound, below):
    """Whether the cost-to-go of each state of z (m, 4) (:meth:`SpongController.cost_to_go`: wrapped angles) is
    below ``bound`` (``below``) or above it."""
    out = np.empty(len(z), dtype=np.bool_)
    for i in range(len(z)):
        c = cost_to_go_kernel(wrap_angle(z[i, 0]), wrap_angle(z[i, 1]), z[i, 2], z[i, 3], S)
        out[i] = c < bound if below else c > bound
    return out
