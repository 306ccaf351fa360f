"""A swing-up of any arm by trajectory optimization: direct collocation solved by IPOPT through CasADi.

Conventions (:mod:`acrobot_mj.arm.dynamics`): ``z = (q, qdot)`` of length 2n [rad, rad/s], ``q = 0`` upright;
``tau`` (nu,) [N m] the torques of the active joints ``arm.active`` in joint order.

* **Problem.** From hanging at rest (:func:`~acrobot_mj.controllers.planned.hanging_state`) to the upright at
  rest ``q_i = 2 pi k_i`` (``end_turns`` k, default all 0: link 1 swings from pi to 0), ``|tau_j| <= limit_j``
  (the arm's motor limit, else the one given, else :data:`DEFAULT_TORQUE_LIMIT`), over a free duration
  ``T in [min_duration, max_duration]`` or a fixed one, every joint rate within ``max_rate``. Costs [s]:
  ``time`` J = T; ``effort`` J = integral of ``sum_j (tau_j / limit_j)^2`` dt; ``mix`` J = T + that integral (the
  default: a time-optimal swing-up is bang-bang, which leaves a tracking controller no torque to spare).
* **Transcription: Hermite-Simpson, separated form**, N intervals of h = T / N with a node state and torque at
  both ends and at the midpoint of each; defects ``z_m - (z_k + z_k+1)/2 - h/8 (f_k - f_k+1)`` and
  ``z_k+1 - z_k - h/6 (f_k + 4 f_m + f_k+1)``, torques quadratic in each interval. Chosen over trapezoidal
  collocation for its fourth-order accuracy (trapezoidal is second order): the plan must agree with an
  integration of its own torques closely enough for a tracker, at a few dozen intervals.
* **One model.** ``f`` is :func:`acrobot_mj.arm.dynamics.state_derivative`, evaluated for all 2N + 1 points in
  one batched call; the defects are a ``casadi.Callback`` whose Jacobian callback is exact: complex-step columns
  batched over the nodes (a Jacobian costs 3 (2n + nu) + 1 evaluations of the batch, the nodes coloured by
  parity), with the block sparsity of the intervals. IPOPT runs with ``hessian_approximation=limited-memory``.
* **Verification.** :func:`~acrobot_mj.controllers.trajectory_plan.verify` integrates the planned torques on the
  same model with scipy's ``solve_ivp`` (DOP853, rtol = atol = 1e-10) over each interval, from its start node;
  the largest state error at the midpoints and ends is the plan's ``defect``. The result is a
  :class:`~acrobot_mj.controllers.trajectory_plan.TrajectoryPlan` (the plan file and its controller).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi
import numpy as np

from acrobot_mj.arm import dynamics
from acrobot_mj.arm.description import Arm
from acrobot_mj.controllers.planned import hanging_state
from acrobot_mj.controllers.trajectory_plan import TrajectoryPlan, verify
from acrobot_mj.errors import AcrobotError, ParameterError, positive_number

__all__ = ["COSTS", "DEFAULT_TORQUE_LIMIT", "PlanningError", "Settings", "plan_swingup", "torque_limits"]

COSTS = ("time", "effort", "mix")
#: a motor's torque bound [N m] when neither the arm nor the caller gives one (the claim (3) study's limit)
DEFAULT_TORQUE_LIMIT = 100.0
_H = 1e-30  # the complex step


class PlanningError(AcrobotError, RuntimeError):
    """No swing-up plan: the problem is infeasible (e.g. the torque limits cannot lift the arm in the time
    allowed), the solver failed or ran out of time, or the solution did not pass its verification."""


@dataclass(frozen=True)
class Settings:
    """What a swing-up is planned with (see the module docstring).

    cost: one of :data:`COSTS`. nodes: N intervals (>= 4). duration: a fixed T [s], or None for free in
    [min_duration, max_duration] [s]. end_turns: k (n,), the end angles ``2 pi k`` [rad]. torque_limit: one
    bound [N m] for motors without their own, None for :data:`DEFAULT_TORQUE_LIMIT`. max_rate: the bound on every
    joint rate [rad/s] (it keeps IPOPT from spinning solutions that the intervals cannot resolve). max_defect:
    the largest verified defect [rad, rad/s] of a plan; a solution beyond it is refined to twice the intervals,
    up to max_nodes. time_limit: the solver's
    wall-clock budget over all tries [s]. max_iter: IPOPT iterations per try.
    """

    cost: str = "mix"
    nodes: int = 100
    duration: float | None = None
    min_duration: float = 0.5
    max_duration: float = 10.0
    end_turns: tuple | None = None
    torque_limit: float | None = None
    max_rate: float = 20.0
    max_defect: float = 0.1
    max_nodes: int = 400
    time_limit: float = 120.0
    max_iter: int = 3000

    def __post_init__(self) -> None:
        if self.cost not in COSTS:
            raise ParameterError(f"cost must be one of {', '.join(COSTS)}, got {self.cost!r}")
        if isinstance(self.nodes, bool) or not isinstance(self.nodes, int) or not 4 <= self.nodes <= 2000:
            raise ParameterError(f"nodes must be a whole number from 4 to 2000, got {self.nodes!r}")
        if self.duration is not None:
            positive_number("duration", self.duration)
        lo, hi = positive_number("min_duration", self.min_duration), positive_number("max_duration", self.max_duration)
        if lo >= hi:
            raise ParameterError(f"min_duration ({lo} s) must be below max_duration ({hi} s)")
        if self.torque_limit is not None:
            positive_number("torque_limit", self.torque_limit)
        positive_number("time_limit", self.time_limit)
        positive_number("max_rate", self.max_rate)
        positive_number("max_defect", self.max_defect)
        if self.end_turns is not None:
            turns = tuple(self.end_turns)
            if not all(isinstance(k, int) and not isinstance(k, bool) and abs(k) <= 100 for k in turns):
                raise ParameterError(f"end_turns must be whole numbers of turns from -100 to 100, got {turns!r}")
            object.__setattr__(self, "end_turns", turns)

    def as_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


def torque_limits(arm: Arm, torque_limit: float | None = None) -> np.ndarray:
    """The bound [N m] of each motor (nu,): its own ``torque_limit``, else ``torque_limit``, else
    :data:`DEFAULT_TORQUE_LIMIT`."""
    fallback = DEFAULT_TORQUE_LIMIT if torque_limit is None else positive_number("torque_limit", torque_limit)
    return np.array([arm.links[j].torque_limit or fallback for j in arm.active])


def _end_state(arm: Arm, end_turns) -> np.ndarray:
    turns = (0,) * arm.n if end_turns is None else tuple(end_turns)
    if len(turns) != arm.n:
        raise ParameterError(f"end_turns needs one whole number per joint ({arm.n}), got {len(turns)}")
    return np.concatenate([2 * math.pi * np.array(turns, dtype=float), np.zeros(arm.n)])


# --- the transcription ----------------------------------------------------------------------------------------


class _Transcription:
    """The Hermite-Simpson NLP of one arm and N: variables ``w = (T, Y, Ym)``, Y (N + 1, m) the nodes' (z, tau),
    Ym (N, m) the midpoints', m = 2n + nu; defects (N, 2, 2n) flattened."""

    def __init__(self, arm: Arm, nodes: int):
        self.k = dynamics.terms(arm)
        self.n, self.nu = arm.n, len(arm.active)
        self.nx, self.m, self.N = 2 * self.n, 2 * self.n + self.nu, nodes
        self.nw = 1 + (2 * nodes + 1) * self.m
        self.ng = nodes * 2 * self.nx
        N, m, nx = nodes, self.m, self.nx
        # block sparsity: the rows of interval k depend on T, Y[k], Y[k + 1], Ym[k] (3 m + 1 columns)
        cols = np.concatenate([[0], 1 + np.arange(2 * m), 1 + (N + 1) * m + np.arange(m)])
        block_cols = cols[None, :] + np.r_[0, np.full(3 * m, 1)][None, :] * (m * np.arange(N)[:, None])
        rows = np.arange(self.ng).reshape(N, 2 * nx)
        r = np.broadcast_to(rows[:, :, None], (N, 2 * nx, 3 * m + 1)).ravel()
        c = np.broadcast_to(block_cols[:, None, :], (N, 2 * nx, 3 * m + 1)).ravel()
        self.order = np.lexsort((r, c))  # CCS: by column, then row
        colind = np.concatenate([[0], np.cumsum(np.bincount(c, minlength=self.nw))])
        self.sparsity = casadi.Sparsity(self.ng, self.nw, colind.tolist(), r[self.order].tolist())
        self._last = (None, None)

    def split(self, w):
        N, m = self.N, self.m
        Y = w[1:1 + (N + 1) * m].reshape(N + 1, m)
        return w[0], Y, w[1 + (N + 1) * m:].reshape(N, m)

    def pack(self, T, Y, Ym) -> np.ndarray:
        return np.concatenate([[T], np.ravel(Y), np.ravel(Ym)])

    def defects(self, T, Y, Ym) -> np.ndarray:
        """(..., N, 2 nx): the midpoint and end defects of every interval (real or complex); T (...,), Y
        (..., N + 1, m), Ym (..., N, m), leading axes a batch of variable vectors."""
        nx, N = self.nx, self.N
        f = dynamics.state_derivative(self.k, Y[..., :nx], Y[..., nx:])
        fm = dynamics.state_derivative(self.k, Ym[..., :nx], Ym[..., nx:])
        x, xm, h = Y[..., :nx], Ym[..., :nx], np.asarray(T)[..., None, None] / N
        d_mid = xm - (x[..., :-1, :] + x[..., 1:, :]) / 2 - h / 8 * (f[..., :-1, :] - f[..., 1:, :])
        d_end = x[..., 1:, :] - x[..., :-1, :] - h / 6 * (f[..., :-1, :] + 4 * fm + f[..., 1:, :])
        return np.concatenate([d_mid, d_end], axis=-1)

    def jacobian_values(self, w) -> np.ndarray:
        """The Jacobian's nonzeros in the order of :attr:`sparsity`, by complex steps batched over the nodes: one
        batch of 3 m + 1 perturbed variable vectors (T; each node component, even and odd nodes apart; each
        midpoint component), evaluated in one call."""
        w = np.asarray(w, dtype=float)
        key = w.tobytes()
        if key == self._last[0]:  # IPOPT asks for the same Jacobian through several CasADi functions
            return self._last[1]
        T, Y, Ym = self.split(w)
        N, m = self.N, self.m
        P = 3 * m + 1
        Ts = np.full(P, T, dtype=complex)
        Ys = np.broadcast_to(Y, (P,) + Y.shape).astype(complex)
        Yms = np.broadcast_to(Ym, (P,) + Ym.shape).astype(complex)
        parity = np.arange(N + 1) % 2
        Ts[0] += 1j * _H
        for j in range(m):
            for colour in (0, 1):
                Ys[1 + 2 * j + colour, parity == colour, j] += 1j * _H
            Yms[1 + 2 * m + j, :, j] += 1j * _H
        d = self.defects(Ts, Ys, Yms).imag / _H  # (P, N, 2 nx)
        blocks = np.empty((N, 2 * self.nx, P))
        blocks[:, :, 0] = d[0]
        own = parity[:-1] == 0  # interval k saw Y[k] perturbed by colour k % 2, Y[k + 1] by the other
        for j in range(m):
            even, odd = d[1 + 2 * j], d[2 + 2 * j]
            blocks[:, :, 1 + j] = np.where(own[:, None], even, odd)
            blocks[:, :, 1 + m + j] = np.where(own[:, None], odd, even)
            blocks[:, :, 1 + 2 * m + j] = d[1 + 2 * m + j]
        values = blocks.ravel()[self.order]
        self._last = (key, values)
        return values


class _Defects(casadi.Callback):
    """The defects g(w) of a :class:`_Transcription` as a CasADi function, with its sparse Jacobian."""

    def __init__(self, tr: _Transcription):
        casadi.Callback.__init__(self)
        self.tr, self.evaluations = tr, 0
        self.construct("defects", {})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return casadi.Sparsity.dense(self.tr.nw, 1)

    def get_sparsity_out(self, i):
        return casadi.Sparsity.dense(self.tr.ng, 1)

    def eval(self, arg):
        self.evaluations += 1
        return [casadi.DM(self.tr.defects(*self.tr.split(np.asarray(arg[0]).ravel())).ravel())]

    def has_jac_sparsity(self, oind, iind):
        return True

    def get_jac_sparsity(self, oind, iind, symmetric):
        return self.tr.sparsity  # else CasADi takes a black box's Jacobian as dense

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self.jac = _DefectJacobian(name, self.tr, opts)  # CasADi needs the Python object kept alive
        return self.jac


class _DefectJacobian(casadi.Callback):
    def __init__(self, name, tr: _Transcription, opts):
        casadi.Callback.__init__(self)
        self.tr = tr
        self.construct(name, opts)

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return casadi.Sparsity.dense(self.tr.nw, 1) if i == 0 else casadi.Sparsity(self.tr.ng, 1)

    def get_sparsity_out(self, i):
        return self.tr.sparsity

    def eval(self, arg):
        return [casadi.DM(self.tr.sparsity, self.tr.jacobian_values(np.asarray(arg[0]).ravel()))]


def _grid(tr: _Transcription, T, Y, Ym):
    """Nodes and midpoints interleaved: times (2N + 1,), states, torques."""
    N, nx = tr.N, tr.nx
    pts = np.empty((2 * N + 1, tr.m))
    pts[0::2], pts[1::2] = Y, Ym
    return np.linspace(0.0, T, 2 * N + 1), pts[:, :nx].copy(), pts[:, nx:].copy()


# --- solving ----------------------------------------------------------------------------------------------------


def _guesses(arm: Arm, N: int, nu: int, z0, z1, settings: Settings, limits):
    """Initial guesses ``(label, T, Y, Ym)``: linear interpolation of the states, and a pumping guess whose
    first link overshoots and swings back, with zero and sinusoidal torques, at a few durations."""
    durations = [settings.duration] if settings.duration is not None else [
        d for d in (3.0, 5.0, 2.0, 8.0) if settings.min_duration <= d <= settings.max_duration] or [
        0.5 * (settings.min_duration + settings.max_duration)]
    s = np.linspace(0.0, 1.0, 2 * N + 1)
    for T in durations:
        for shape in ("linear", "pumping"):
            q = z0[:arm.n] + np.outer(s, z1[:arm.n] - z0[:arm.n])
            if shape == "pumping":
                q[:, 0] += 0.8 * math.pi * np.sin(2 * math.pi * s) * (1 - s)
                q[:, 1:] += 0.5 * np.sin(2 * math.pi * s)[:, None] * (1 - s)[:, None]
            qd = np.gradient(q, s * T, axis=0)
            u = np.zeros((s.size, nu))
            if shape == "pumping":
                u += 0.3 * limits * np.sin(2 * math.pi * s)[:, None]
            pts = np.concatenate([q, qd, u], axis=1)
            yield f"{shape}, T = {T:g} s", T, pts[0::2], pts[1::2]


def _refined(T, Y, Ym):
    """A solution on N intervals as a guess on 2N: its nodes and midpoints become the nodes, the new midpoints
    are the averages of their neighbours."""
    pts = np.empty((Y.shape[0] + Ym.shape[0], Y.shape[1]))
    pts[0::2], pts[1::2] = Y, Ym
    return T, pts, 0.5 * (pts[:-1] + pts[1:])


class _Problem:
    """The NLP of one arm, settings and N: the transcription, its CasADi solver and the variable bounds."""

    def __init__(self, arm: Arm, settings: Settings, N: int, limits, z0, z1):
        self.tr = tr = _Transcription(arm, N)
        m, nx = tr.m, tr.nx
        self.g = _Defects(tr)  # kept alive for the solver
        w = casadi.MX.sym("w", tr.nw)
        T = w[0]
        # Simpson weights of the torques: 1, 2, ..., 2, 1 on the nodes, 4 on the midpoints, times h / 6
        node_w = np.full(N + 1, 2.0)
        node_w[[0, -1]] = 1.0
        wY, wYm = np.zeros((N + 1, m)), np.zeros((N, m))
        wY[:, nx:] = node_w[:, None] / limits ** 2
        wYm[:, nx:] = 4.0 / limits ** 2
        weight = tr.pack(0.0, wY, wYm)
        effort = T / (6 * N) * casadi.dot(casadi.DM(weight), w * w)
        self.nlp = {"x": w, "f": {"time": T, "effort": effort, "mix": T + effort}[settings.cost], "g": self.g(w)}
        self.lo, self.hi = np.full(tr.nw, -np.inf), np.full(tr.nw, np.inf)
        self.lo[0], self.hi[0] = ((settings.duration,) * 2 if settings.duration is not None
                                  else (settings.min_duration, settings.max_duration))
        _, loY, loYm = tr.split(self.lo)  # views into lo and hi
        _, hiY, hiYm = tr.split(self.hi)
        for low, high in ((loY, hiY), (loYm, hiYm)):
            low[:, nx:], high[:, nx:] = -limits, limits
            low[:, arm.n:nx], high[:, arm.n:nx] = -settings.max_rate, settings.max_rate
        loY[0, :nx] = hiY[0, :nx] = z0
        loY[-1, :nx] = hiY[-1, :nx] = z1
        self.settings = settings

    def solve(self, T0, Y0, Ym0, wall_time: float):
        """``(success, status, iterations, seconds, T, Y, Ym, objective)`` of IPOPT from a guess."""
        solver = casadi.nlpsol("trajopt", "ipopt", self.nlp, {
            "ipopt.hessian_approximation": "limited-memory", "ipopt.max_iter": self.settings.max_iter,
            "ipopt.max_wall_time": wall_time, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-8,
            "print_time": False, "error_on_fail": False})
        guess = np.clip(self.tr.pack(T0, Y0, Ym0), self.lo, self.hi)
        tick = time.monotonic()
        sol = solver(x0=guess, lbx=self.lo, ubx=self.hi, lbg=0.0, ubg=0.0)
        stats = solver.stats()
        T, Y, Ym = self.tr.split(np.asarray(sol["x"]).ravel())
        return (bool(stats.get("success")), stats.get("return_status", "unknown"), int(stats.get("iter_count", -1)),
                time.monotonic() - tick, float(T), Y, Ym, float(sol["f"]))


def plan_swingup(arm: Arm, settings: Settings | None = None, *, progress=None) -> TrajectoryPlan:
    """Plan a swing-up of ``arm`` (module docstring): IPOPT from each guess of :func:`_guesses` in turn; a
    solution whose verified defect (:func:`~acrobot_mj.controllers.trajectory_plan.verify`) exceeds
    ``settings.max_defect`` is refined (twice the intervals, warm-started from it) up to ``settings.max_nodes``
    intervals; the first that passes is the plan.

    ``progress(message)`` is called before and after each solve, if given.

    Raises:
      PlanningError: no try succeeded within ``settings.time_limit`` (the message says why the last failed).
      ParameterError: bad settings, or an arm without a motor.
    """
    settings = Settings() if settings is None else settings
    if not arm.active:
        raise ParameterError(f"arm {arm.name!r} has no motor (no active joint): nothing to plan")
    limits = torque_limits(arm, settings.torque_limit)
    z0, z1 = hanging_state(arm), _end_state(arm, settings.end_turns)
    problems: dict = {}
    say = progress or (lambda message: None)
    start, last = time.monotonic(), "no try was made"
    for label, T0, Y0, Ym0 in _guesses(arm, settings.nodes, len(arm.active), z0, z1, settings, limits):
        N, guess = settings.nodes, (T0, Y0, Ym0)
        while True:
            left = settings.time_limit - (time.monotonic() - start)
            if left <= 0.5:
                raise PlanningError(f"no swing-up within the time limit of {settings.time_limit:g} s ({last});"
                                    " give a longer --time-limit, a larger --torque-limit or other --end turns")
            if N not in problems:
                problems[N] = _Problem(arm, settings, N, limits, z0, z1)
            problem = problems[N]
            say(f"try {label}, {N} intervals: solving ({problem.tr.nw} variables, {problem.tr.ng} defects)")
            ok, status, iters, seconds, T, Y, Ym, objective = problem.solve(*guess, left)
            if not ok:
                last = f"try {label}, {N} intervals: IPOPT {status} after {iters} iterations"
                say(f"{last} ({seconds:.1f} s)")
                break
            times, states, torques = _grid(problem.tr, T, Y, Ym)
            defect = verify(arm, times, states, torques)
            say(f"try {label}, {N} intervals: IPOPT {status} in {iters} iterations ({seconds:.1f} s), T = {T:.3f} s,"
                f" verified defect {defect:.2g}")
            if defect <= settings.max_defect:
                return TrajectoryPlan(arm, times, states, torques, settings.cost, objective, defect,
                                      {"status": status, "iterations": iters, "seconds": round(seconds, 3),
                                       "guess": label, "nodes": N,
                                       "total_seconds": round(time.monotonic() - start, 3)},
                                      {**settings.as_dict(), "torque_limits": limits.tolist()})
            last = f"try {label}: the verified defect {defect:.2g} exceeds {settings.max_defect:g} at {N} intervals"
            if 2 * N > settings.max_nodes:
                break
            N, guess = 2 * N, _refined(T, Y, Ym)
    raise PlanningError(f"no swing-up plan for arm {arm.name!r}: {last}; try other --end turns, a longer"
                        " --max-duration or a larger --torque-limit")
