"""The batched search of :mod:`acrobot_mj.studies.search` for any arm: plans of
:class:`~acrobot_mj.controllers.planned.PlannedController`, verified in MuJoCo
(:func:`~acrobot_mj.sim.runner.simulate`).

A candidate is a plan as an array of shape (nu, 4): one row ``(p1, p2, p3, end_turns)`` per active joint (in
``arm.active`` order), the start angles those of the initial state, as :meth:`Plan.for_arm
<acrobot_mj.controllers.planned.Plan.for_arm>` reads it. A batch has shape (m, nu, 4).

The evaluator (:func:`evaluate`) has the semantics of :func:`acrobot_mj.studies.search.evaluate`, for any arm:

* **Same model code.** A numba kernel (``prange`` over candidates) built only from the package's ``@jitable``
  kernels: :func:`~acrobot_mj.controllers.planned.tracking_torque_kernel` (the plan (9)-(11) and the collocated
  tracking law; the accelerations it gives are those of the same solve, see
  :func:`~acrobot_mj.arm.dynamics.active_torque_kernel`), :func:`~acrobot_mj.controllers.planned.in_box_kernel`
  (the switch (13) over all joints) and :func:`~acrobot_mj.controllers.planned.box_ratio_kernel` (the margin).
* **Same integrator as MuJoCo.** RK4 at the fixed step with weights (1/6, 1/3, 1/3, 1/6), the controller called at
  each stage with the stage state and time (t, t + h/2, t + h/2, t + h); the switch latched at the first stage
  state in the box, the state at the horizon checked too.
* **Per candidate:** ``switched``, ``switch_time`` [s], ``peak_torque`` (m, nu) [N m] (largest |tau| of each motor
  over the step-start torques while tracking), ``margin`` (1 - min box ratio on the tracking-only run: over the
  entry state and the step starts within ``window`` after the switch, or over all step starts for a failure),
  ``status`` (failed / switched / diverged: non-finite state, |qdot| > 1e4 rad/s or |q| > 1e9 rad), ``steps``.

Torque limit: one limit [N m] for every motor; a candidate is feasible when each motor's peak is within it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from acrobot_mj.arm import dynamics
from acrobot_mj.arm.description import Arm
from acrobot_mj.controllers.paper import PAPER_KD, PAPER_KP, SWITCHING_RULES, TWO_PI
from acrobot_mj.controllers.planned import (MAX_END_TURNS, Plan, PlannedController, box_ratio_kernel, default_alpha,
                                            hanging_state, in_box_kernel, tracking_torque_kernel)
from acrobot_mj.errors import ParameterError, positive_number, DivergenceError
from acrobot_mj.studies import search
from acrobot_mj.studies.search import (HORIZON, MARGIN_THRESHOLD, MAX_BUDGET, MIN_BUDGET, SEARCH_BOUNDS, STATUS, WINDOW,
                                       whole_steps)
from acrobot_mj.arm.builtin import arm_from
from acrobot_mj.studies.parallel import map_prefix, Engine, is_ctrl_c

__all__ = [
    "ArmEvaluation",
    "check_plans",
    "evaluate",
    "evaluate_chunked",
    "plan_of",
    "mujoco_run",
    "optimize",
    "robustness",
    "verify",
    "map_grid",
    "run_map",
    "benchmark",
    "ArmOptimizeResult",
    "DEFAULT_MAX_TORQUE",
    "TURNS",
]

_FAILED, _SWITCHED, _DIVERGED = 0, 1, 2
_VMAX = 1e4  # |qdot| beyond this [rad/s] counts as diverged, as in the 2-link evaluator
PARAMS = ("p1", "p2", "p3")
#: the end-turn choices of :func:`optimize` (end angle 2 pi k, k in TURNS)
TURNS = (-1, 0, 1)
#: the default torque limit of ``search optimize`` for arms other than the paper's [N m], per motor
DEFAULT_MAX_TORQUE = 100.0


class ArmEvaluation(NamedTuple):
    """Results of :func:`evaluate` for m candidates.

    Attributes:
      plans: the candidates, (m, nu, 4) rows (p1 [-], p2 [rad/s], p3 [1/s], end_turns) per active joint.
      switched: (m,) whether (13) was reached within the horizon.
      switch_time: (m,) time of the switch [s]; NaN where not switched.
      peak_torque: (m, nu) largest |tau| [N m] of each motor's step-start torques up to the switch.
      margin: (m,) depth in the box [-]: in [0, 1] if switched, < 0 if not.
      status: (m,) index into :data:`~acrobot_mj.studies.search.STATUS`.
      steps: (m,) RK4 steps integrated.
    """

    plans: np.ndarray
    switched: np.ndarray
    switch_time: np.ndarray
    peak_torque: np.ndarray
    margin: np.ndarray
    status: np.ndarray
    steps: np.ndarray

    def __len__(self) -> int:  # noqa: D105
        return int(self.plans.shape[0])

    def row(self, i: int) -> dict:
        """Candidate i as plain Python values: ``params`` (nu lists of p1, p2, p3, end_turns), the figures."""
        st = float(self.switch_time[i])
        return {"params": [[float(r[0]), float(r[1]), float(r[2]), int(round(r[3]))] for r in self.plans[i]],
                "switched": bool(self.switched[i]), "switch_time": None if math.isnan(st) else st,
                "peak_torque": [float(x) for x in self.peak_torque[i]], "margin": float(self.margin[i]),
                "status": STATUS[int(self.status[i])]}

    def take(self, idx) -> "ArmEvaluation":
        """The candidates at ``idx`` (index array or boolean mask)."""
        return ArmEvaluation(*(np.asarray(f)[idx] for f in self))

    @staticmethod
    def concat(parts, nu: int) -> "ArmEvaluation":
        """One :class:`ArmEvaluation` of several, in order (empty with nu motors if there are none)."""
        parts = list(parts)
        if not parts:
            return ArmEvaluation(np.empty((0, nu, 4)), np.empty(0, bool), np.empty(0), np.empty((0, nu)),
                                 np.empty(0), np.empty(0, np.int8), np.empty(0, np.int64))
        return ArmEvaluation(*(np.concatenate(fs) for fs in zip(*parts)))


# --- the kernel ---------------------------------------------------------------------------------------------


# Module-level functions, not closures: numba's disk cache keys a closure on its cells, which differ per process.
_FM = False  # as the 2-link evaluator: IEEE rounding, the same compiled or loaded from the cache


@numba.njit(cache=True, fastmath=_FM, error_model="numpy")
def _rate_ratio(w, alpha):
    # the rate half of box_ratio_kernel, the same expression: a lower bound of the ratio that needs no fmod
    n = w.shape[0]
    r = 0.0
    for i in range(n):
        r = max(r, abs(w[i]) / alpha[n + i])
    return r


@numba.njit(cache=True, fastmath=_FM, error_model="numpy")
def _stage(k, t, y, w, plan, Kp, Kd, tau, v, work, pwork, acc):
    # the tracking torques and, from the same solve, the accelerations they give on the model: v on the
    # active joints, the passive ones left in pwork by active_torque_kernel (no second forward-dynamics solve)
    tracking_torque_kernel(k, t, y, w, plan, Kp, Kd, tau, v, work, pwork)
    n = y.shape[0]
    for a in range(k.active.shape[0]):
        acc[k.active[a]] = v[a]
    for i in range(k.passive.shape[0]):
        acc[k.passive[i]] = pwork[n + 1, i]


@numba.njit(cache=True, fastmath=_FM, error_model="numpy")
def _run_one(c, z0, nsteps, h, wsteps, Kp, Kd, alpha, use_rem, k, peak):
    n = z0.shape[0] // 2
    nu = c.shape[0]
    plan = np.empty((nu, 5))
    qe = np.zeros(n)
    for a in range(nu):
        j = k.active[a]
        plan[a, 0], plan[a, 1], plan[a, 2] = c[a, 0], c[a, 1], c[a, 2]
        plan[a, 3], plan[a, 4] = z0[j], TWO_PI * c[a, 3]
        qe[j] = plan[a, 4]
    q, qd = z0[:n].copy(), z0[n:].copy()
    y, w = np.empty(n), np.empty(n)
    acc, vel = np.empty((4, n)), np.empty((4, n))  # stage accelerations; stage rates (row 0 unused)
    tau, v = np.empty(nu), np.empty(nu)
    work, pwork = np.empty(dynamics.work_shape(n)), np.empty(dynamics.active_work_shape(n))
    for a in range(nu):
        peak[a] = 0.0
    t = 0.0
    hh = 0.5 * h
    b0, b1 = 1.0 / 6.0, 1.0 / 3.0  # MuJoCo's RK4 weights (1/6, 1/3, 1/3, 1/6)
    switched = False
    ts = np.nan
    rmin = np.inf
    stop = nsteps
    status = _FAILED
    steps = 0
    for i in range(nsteps):
        if i >= stop:
            break
        # stage 1 at (t, z)
        if not switched and in_box_kernel(q, qd, qe, alpha, use_rem):
            switched, ts, stop = True, t, i + wsteps
        if _rate_ratio(qd, alpha) < rmin:  # the ratio is >= its rate half: skip the fmod otherwise
            rmin = min(rmin, box_ratio_kernel(q, qd, qe, alpha, use_rem))
        _stage(k, t, q, qd, plan, Kp, Kd, tau, v, work, pwork, acc[0])
        if not switched:
            for a in range(nu):
                peak[a] = max(peak[a], abs(tau[a]))
        # stages 2, 3 at t + h/2 and 4 at t + h
        for s in range(1, 4):
            ts_s = t + hh if s < 3 else t + h
            for j in range(n):
                if s == 1:
                    y[j], w[j] = q[j] + h * (0.5 * qd[j]), qd[j] + h * (0.5 * acc[0, j])
                elif s == 2:
                    y[j], w[j] = q[j] + h * (0.5 * vel[1, j]), qd[j] + h * (0.5 * acc[1, j])
                else:
                    y[j], w[j] = q[j] + h * vel[2, j], qd[j] + h * acc[2, j]
                vel[s, j] = w[j]
            if not switched and in_box_kernel(y, w, qe, alpha, use_rem):
                # the window starts at the next step start for a switch at the step's end
                switched, ts, stop = True, ts_s, i + wsteps + (1 if s == 3 else 0)
                rmin = min(rmin, box_ratio_kernel(y, w, qe, alpha, use_rem))
            _stage(k, ts_s, y, w, plan, Kp, Kd, tau, v, work, pwork, acc[s])
        finite = True
        for j in range(n):
            q[j] = q[j] + h * (((b0 * qd[j] + b1 * vel[1, j]) + b1 * vel[2, j]) + b0 * vel[3, j])
            qd[j] = qd[j] + h * (((b0 * acc[0, j] + b1 * acc[1, j]) + b1 * acc[2, j]) + b0 * acc[3, j])
            if not (abs(qd[j]) < _VMAX and abs(q[j]) < 1e9):
                finite = False
        t = t + h
        steps += 1
        if not finite:
            status = _DIVERGED
            break
    if status != _DIVERGED:
        if not switched and in_box_kernel(q, qd, qe, alpha, use_rem):
            switched, ts = True, t  # simulate calls the controller at the final state too
        rmin = min(rmin, box_ratio_kernel(q, qd, qe, alpha, use_rem))
        status = _SWITCHED if switched else _FAILED
    return ts, 1.0 - rmin, status, steps


@numba.njit(cache=True, parallel=True)
def _batch(C, z0, nsteps, h, wsteps, Kp, Kd, alpha, use_rem, k, out_ts, out_peak, out_margin, out_status,
           out_steps):
    for m in numba.prange(C.shape[0]):
        ts, margin, status, steps = _run_one(C[m], z0, nsteps, h, wsteps, Kp, Kd, alpha, use_rem, k, out_peak[m])
        out_ts[m] = ts
        out_margin[m] = margin
        out_status[m] = status
        out_steps[m] = steps


def _arm(arm) -> Arm:
    return arm_from(arm)


def check_plans(arm: Arm, candidates) -> np.ndarray:
    """``candidates`` as a float array (m, nu, 4) of rows (p1, p2, p3, end_turns) valid for ``arm``; a single
    plan (nu, 4) is one candidate. Else ParameterError naming the candidate and what is allowed."""
    nu = len(arm.active)
    try:
        c = np.array(candidates, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"candidates must be numbers (p1, p2, p3, end_turns), got {candidates!r}") from exc
    if c.ndim == 2 and c.shape == (nu, 4):
        c = c[None]
    if c.ndim != 3 or c.shape[1:] != (nu, 4):
        raise ParameterError(f"candidates must have shape (m, {nu}, 4): for each of the {nu} active joints"
                             f" {[j + 1 for j in arm.active]} a row (p1, p2, p3, end_turns); got shape {c.shape}")
    flat = c.reshape(-1, 4)
    with np.errstate(invalid="ignore"):
        checks = (("finite", np.all(np.isfinite(flat), axis=1)),
                  ("p1 in the open interval (0, 1)", (flat[:, 0] > 0) & (flat[:, 0] < 1)),
                  ("p2 > 0 rad/s", flat[:, 1] > 0), ("p3 > 0 1/s", flat[:, 2] > 0),
                  (f"a whole number of end turns from -{MAX_END_TURNS} to {MAX_END_TURNS}",
                   (flat[:, 3] == np.round(flat[:, 3])) & (np.abs(flat[:, 3]) <= MAX_END_TURNS)))
    for name, ok in checks:
        if not np.all(ok):
            i = int(np.flatnonzero(~ok)[0])
            raise ParameterError(f"candidate {i // nu}, joint {arm.active[i % nu] + 1}: (p1, p2, p3, end_turns) ="
                                 f" {flat[i].tolist()}: must be {name}")
    return np.ascontiguousarray(c)


def _alpha(arm: Arm, alpha) -> np.ndarray:
    n = arm.n
    a = default_alpha(n) if alpha is None else alpha
    try:
        a = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        a = np.array([])
    if a.shape != (2 * n,) or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ParameterError(f"alpha must be {2 * n} finite numbers > 0 ({n} angles, then {n} rates), got {alpha!r}")
    return a


def _initial(arm: Arm, initial_state) -> np.ndarray:
    z0 = hanging_state(arm) if initial_state is None else np.asarray(initial_state, dtype=float)
    if z0.shape != (2 * arm.n,) or not np.all(np.isfinite(z0)):
        raise ParameterError(f"initial_state must be {2 * arm.n} finite numbers (q, qdot), got {initial_state!r}")
    return np.ascontiguousarray(z0)


def evaluate(arm, candidates, *, horizon: float = HORIZON, timestep: float = 1e-3, window: float = WINDOW,
             Kp: float = PAPER_KP, Kd: float = PAPER_KD, alpha=None, switching: str = "rem",
             initial_state=None) -> ArmEvaluation:
    """Evaluate the closed loop of :class:`~acrobot_mj.controllers.planned.PlannedController` (tracking until
    (13)) for every candidate plan of ``arm`` (name, TOML file or :class:`Arm`).

    Args:
      candidates: (m, nu, 4) or (nu, 4) rows (p1 [-], p2 [rad/s], p3 [1/s], end_turns) per active joint.
      horizon: (13) must be reached by this time [s]; timestep: RK4 step [s]; window: margin window [s].
      Kp, Kd, alpha, switching: as :class:`PlannedController` (alpha default :func:`default_alpha`).
      initial_state: z at t = 0 [rad, rad/s] (default hanging); the plans start at its angles.

    Returns:
      an :class:`ArmEvaluation`. The first call compiles the kernel (numba, cached on disk).
    """
    arm = _arm(arm)
    c = check_plans(arm, candidates)
    horizon, timestep, window, Kp, Kd = (positive_number(name, v) for name, v in (
        ("horizon", horizon), ("timestep", timestep), ("window", window), ("Kp", Kp), ("Kd", Kd)))
    a = _alpha(arm, alpha)
    if switching not in SWITCHING_RULES:
        raise ParameterError(f"switching must be one of {SWITCHING_RULES}, got {switching!r}")
    z0 = _initial(arm, initial_state)
    nsteps = int(round(horizon / timestep))
    if nsteps < 1:
        raise ParameterError(f"horizon ({horizon} s) must be at least one timestep ({timestep} s)")
    wsteps = max(1, int(round(window / timestep)))
    m, nu = c.shape[0], c.shape[1]
    ts, peak, margin = np.empty(m), np.empty((m, nu)), np.empty(m)
    status, steps = np.empty(m, np.int8), np.empty(m, np.int64)
    if m:
        with numba.parallel_chunksize(8):  # switched candidates stop early: small chunks balance the threads
            _batch(c, z0, nsteps, float(timestep), wsteps, float(Kp), float(Kd), a, switching == "rem",
                      dynamics.terms(arm), ts, peak, margin, status, steps)
    return ArmEvaluation(c, status == _SWITCHED, ts, peak, margin, status, steps)


def _evaluate_chunk(task) -> ArmEvaluation:
    arm, c, kwargs = task
    return evaluate(arm, c, **kwargs)


def evaluate_chunked(arm, candidates, *, chunk: int = 1024, progress: bool = False, desc: str = "search",
                     engine=None, **kwargs) -> tuple[ArmEvaluation, bool]:
    """:func:`evaluate` in chunks, one task each on ``engine`` (an :class:`~acrobot_mj.studies.parallel.Engine`;
    None: this process), a tqdm bar when ``progress``; Ctrl-C keeps the chunks evaluated from the first.

    Returns ``(evaluation, interrupted)``; the evaluation holds the first ``len(evaluation)`` candidates.
    """
    arm = _arm(arm)
    c = check_plans(arm, candidates)
    tasks = [(arm, c[start:start + chunk], kwargs) for start in range(0, len(c), chunk)]
    parts, interrupted = map_prefix(engine, _evaluate_chunk, tasks, progress=progress, desc=desc, unit="cand",
                                    weights=[len(t[1]) for t in tasks], what="chunk")
    return ArmEvaluation.concat(parts, c.shape[1]), interrupted


def plan_of(arm, rows, *, initial_state=None) -> Plan:
    """The :class:`Plan` of one candidate (nu, 4), starting at the angles of ``initial_state`` (default hanging)."""
    arm = _arm(arm)
    return Plan.for_arm(arm, check_plans(arm, rows)[0], start=_initial(arm, initial_state))


# --- MuJoCo ----------------------------------------------------------------------------------------------------


def mujoco_run(arm, plan: Plan, *, duration: float = HORIZON) -> dict:
    """Run ``plan`` with :class:`PlannedController` in MuJoCo (:func:`~acrobot_mj.sim.runner.simulate`).

    Returns:
      dict with ``mujoco_switched``, ``mujoco_switch_time`` [s] (None if not), ``mujoco_peak_torque`` (nu) [N m]
      (largest commanded |tau| of each motor while tracking, the log's ``tau_cmd``: what the plan needs, also
      where a motor's limit clamps it), ``mujoco_peak_torque_run`` (nu) [N m] (the applied torque, whole run),
      ``mujoco_balanced``, ``mujoco_duration`` [s] and ``mujoco_diverged`` (a run that diverged, e.g. when the
      stabilizer does not catch the arm after the switch, keeps its switch and has None for the torques).
    """
    from acrobot_mj.sim.runner import simulate  # CLI start-up: the parser reads this module; mujoco loads when it runs

    arm = _arm(arm)
    ctrl = PlannedController(arm, plan)
    try:
        r = simulate(ctrl, duration=duration)
    except DivergenceError:  # the switch, if any, is latched in the controller; the log is lost
        sw = ctrl.switch
        return {"mujoco_switched": sw is not None, "mujoco_switch_time": None if sw is None else sw.time,
                "mujoco_peak_torque": None, "mujoco_peak_torque_run": None, "mujoco_balanced": False,
                "mujoco_duration": duration, "mujoco_diverged": True}
    s, log = r.summary, r.log
    tracking = log.phase == 0
    peak = np.max(np.abs(log.tau_cmd[tracking]), axis=0) if tracking.any() else np.zeros(log.tau.shape[1])
    return {"mujoco_switched": s.switched, "mujoco_switch_time": s.switch_time,
            "mujoco_peak_torque": [float(x) for x in peak], "mujoco_peak_torque_run": list(s.peak_torque),
            "mujoco_balanced": s.balanced, "mujoco_duration": duration, "mujoco_diverged": False}


def _stratified(ev: ArmEvaluation, samples: int, rng) -> np.ndarray:
    ok, bad = np.flatnonzero(ev.switched), np.flatnonzero(~ev.switched)
    n_ok = min(samples // 2, ok.size)
    idx = np.concatenate([rng.choice(ok, n_ok, replace=False), rng.choice(bad, min(samples - n_ok, bad.size),
                                                                          replace=False)])
    rng.shuffle(idx)
    return idx


def _random_plans(arm: Arm, m: int, rng, bounds, turns) -> np.ndarray:
    """m plans uniform in ``bounds`` (per parameter, the same for every joint), end turns uniform in ``turns``."""
    lo, hi = np.array(bounds, dtype=float).T
    nu = len(arm.active)
    c = np.empty((m, nu, 4))
    c[:, :, :3] = lo + (hi - lo) * rng.random((m, nu, 3))
    c[:, :, 3] = rng.choice(np.asarray(turns, dtype=float), size=(m, nu))
    return c


def _turns(turns) -> tuple:
    t = tuple(turns)
    if not t or any(isinstance(k, bool) or not isinstance(k, (int, np.integer)) for k in t):
        raise ParameterError(f"turns must be a non-empty list of whole numbers of turns, got {turns!r}")
    return tuple(int(k) for k in t)


def _verified_row(task) -> dict:
    """One candidate's row with the figures of its MuJoCo run (:func:`mujoco_run`) and ``agrees``."""
    arm, rows, row, horizon = task
    row = dict(row)
    row.update(mujoco_run(arm, plan_of(arm, rows), duration=horizon))
    row["agrees"] = search.agrees(row, row)
    return row


def verify(arm, samples: int = 200, *, seed: int | None = 0, threshold: float = MARGIN_THRESHOLD,
           bounds=SEARCH_BOUNDS, turns=TURNS, horizon: float = HORIZON, pool: int = 4000,
           progress: bool = False, jobs: int = 1, scheduler: str | None = None) -> dict:
    """The evaluator against MuJoCo on a stratified random sample (as :func:`acrobot_mj.studies.search.verify`).

    ``pool`` random plans (parameters uniform in ``bounds``, end turns uniform in ``turns``) are evaluated;
    ``samples`` of them, half among those the evaluator says switched (as many as there are), are run in MuJoCo
    for the horizon. Returns the figures of :func:`~acrobot_mj.studies.search.agreement_stats` and ``rows``.
    ``jobs``, ``scheduler``: where the pool's chunks and the MuJoCo runs are done
    (:class:`~acrobot_mj.studies.parallel.Engine`); the plans are drawn here, so the result is the same.
    """
    arm = _arm(arm)
    if not (isinstance(samples, int) and samples >= 2):
        raise ParameterError(f"samples must be an integer >= 2, got {samples!r}")
    if samples > pool // 10:
        raise ParameterError(f"samples must be at most {pool // 10} (a tenth of the pool of {pool} candidates it is"
                             f" drawn from), got {samples}")
    rng = np.random.default_rng(seed)
    plans = _random_plans(arm, pool, rng, bounds, _turns(turns))
    with Engine(jobs=jobs, scheduler=scheduler) as engine:
        chunks = [(arm, plans[i:i + 1024], {"horizon": horizon}) for i in range(0, pool, 1024)]
        ev = ArmEvaluation.concat(engine.map(_evaluate_chunk, chunks, what="chunk"), len(arm.active))
        idx = _stratified(ev, samples, rng)
        rows, interrupted = map_prefix(engine, _verified_row,
                                       [(arm, ev.plans[i], ev.row(int(i)), horizon) for i in idx],
                                       progress=progress, desc="verify (MuJoCo)", unit="run", what="MuJoCo run")
    return search.agreement_stats(rows, threshold=threshold, keys=("params",)) | {
        "arm": arm.name, "seed": seed, "horizon": horizon, "pool": pool, "interrupted": interrupted, "rows": rows}


# --- robustness, optimize ----------------------------------------------------------------------------------------


def robustness(arm, plan, *, rel: float = 0.01, samples: int = 256, seed: int | None = 0,
               horizon: float = HORIZON) -> dict:
    """Parametric fragility of one plan ((nu, 4) rows or a :class:`Plan`): evaluate ``samples`` plans with every
    p1, p2, p3 multiplied by 1 + U(-rel, rel) independently (end turns kept; p1 kept inside (0, 1)).

    Returns dict with ``rel``, ``switched_fraction`` and the range of the perturbed switch times [s]
    (``switch_time_min``, ``switch_time_max``; None if none switched).
    """
    arm = _arm(arm)
    if isinstance(plan, Plan):
        plan.check(arm)
        plan = [[t.p1, t.p2, t.p3, round(t.q2e / TWO_PI)] for t in plan.trajectories]
    c = check_plans(arm, plan)[0]
    rng = np.random.default_rng(seed)
    q = np.repeat(c[None], samples, axis=0)
    q[:, :, :3] *= 1.0 + rel * rng.uniform(-1.0, 1.0, (samples, c.shape[0], 3))
    q[:, :, 0] = np.clip(q[:, :, 0], 1e-6, 1 - 1e-6)
    ev = evaluate(arm, q, horizon=horizon)
    ts = ev.switch_time[ev.switched]
    return {"rel": rel, "switched_fraction": float(ev.switched.mean()),
            "switch_time_min": float(ts.min()) if ts.size else None,
            "switch_time_max": float(ts.max()) if ts.size else None}


def _score(ev: ArmEvaluation, max_torque: float, threshold: float, horizon: float) -> np.ndarray:
    """Lower is better: the switch time [s] if feasible, else horizon + the constraint violations (as search's)."""
    peak = ev.peak_torque.max(axis=1) if ev.peak_torque.shape[0] else np.empty(0)
    excess = np.maximum(peak / max_torque - 1.0, 0.0) + np.maximum(threshold - ev.margin, 0.0)
    feasible = ev.switched & (excess == 0)
    return np.where(feasible, ev.switch_time, horizon + 1.0 + np.where(ev.switched, 0.0, 1.0) + excess)


class ArmOptimizeResult(NamedTuple):
    """Result of :func:`optimize`.

    Attributes:
      candidates: verified candidates, fastest first: dicts with ``params``, ``plan`` (:meth:`Plan.as_dict`),
        switch_time [s], peak_torque (nu) [N m], margin, the MuJoCo figures of :func:`mujoco_run` and
        ``robustness_1pct`` (fraction of 256 plans changed by up to 1 % that still switch).
      rejected: proposed candidates MuJoCo did not confirm (same fields, ``robustness_1pct`` None).
      evaluations: everything evaluated (an :class:`ArmEvaluation`).
      interrupted: whether Ctrl-C stopped the search or its verification early.
    """

    candidates: list
    rejected: list
    evaluations: ArmEvaluation
    interrupted: bool


def optimize(arm, *, max_torque: float = DEFAULT_MAX_TORQUE, budget: int = 20000, seed: int | None = 0,
             turns=TURNS, bounds=SEARCH_BOUNDS, top: int = 5, threshold: float = MARGIN_THRESHOLD,
             horizon: float = HORIZON, settle: float = 4.0, progress: bool = False, jobs: int = 1,
             scheduler: str | None = None) -> ArmOptimizeResult:
    """Smallest switch time with every motor's peak torque <= ``max_torque`` [N m] and margin >= threshold.

    The method of :func:`acrobot_mj.studies.search.optimize` over the 3 nu continuous parameters (each joint's
    p1, p2, p3 in ``bounds``) and each active joint's end turns (a discrete choice from ``turns``): half the
    budget a Latin-hypercube sample (turns drawn uniformly), then 8 rounds of Gaussian clouds around the 16 best
    so far keeping their turns, spread shrinking from 5 % to 0.3 % of the box, the rest of the budget a last
    cloud; exactly ``budget`` candidates. Every reported candidate is re-run in MuJoCo for switch time +
    ``settle`` [s] (best first, near-duplicates skipped) and kept only if MuJoCo agrees: switched, switch time
    within 10 ms, every motor's peak torque up to the switch <= max_torque, balanced. Ctrl-C keeps what was found;
    SIGTERM and SIGHUP propagate (:func:`~acrobot_mj.studies.parallel.is_ctrl_c`).
    ``jobs``, ``scheduler``: where the chunks of candidates are evaluated
    (:class:`~acrobot_mj.studies.parallel.Engine`); every candidate is drawn here, so the result is the same.
    """
    from scipy.stats import qmc

    arm = _arm(arm)
    max_torque, threshold, horizon = (positive_number(name, v) for name, v in (
        ("max_torque", max_torque), ("threshold", threshold), ("horizon", horizon)))
    if not (isinstance(budget, (int, np.integer)) and not isinstance(budget, bool)
            and MIN_BUDGET <= budget <= MAX_BUDGET):
        raise ParameterError(f"budget must be an integer from {MIN_BUDGET} to {MAX_BUDGET} (candidates to"
                             f" evaluate), got {budget!r}")
    turns = _turns(turns)
    budget, nu = int(budget), len(arm.active)
    rng = np.random.default_rng(seed)
    lo, hi = (np.tile(b, nu) for b in np.array(bounds, dtype=float).T)  # (3 nu,): joint-major p1, p2, p3
    width = hi - lo

    def plans(x, k):
        c = np.empty((x.shape[0], nu, 4))
        c[:, :, :3] = x.reshape(-1, nu, 3)
        c[:, :, 3] = k
        return c

    engine = Engine(jobs=jobs, scheduler=scheduler)

    def run(x, k, desc):
        return evaluate_chunked(arm, plans(x, k), progress=progress, desc=desc, horizon=horizon, engine=engine)

    with engine:
        n_global = budget // 2
        x = lo + width * qmc.LatinHypercube(d=3 * nu, seed=rng).random(n_global)
        ev, interrupted = run(x, rng.choice(np.asarray(turns, float), size=(n_global, nu)), "optimize: sampling")
        parts = [ev]
        for size, sigma, desc in search.refinement_rounds(budget, n_global, width):
            if interrupted or size == 0:
                break
            allev = ArmEvaluation.concat(parts, nu)
            elite = np.argsort(_score(allev, max_torque, threshold, horizon), kind="stable")[:search.N_ELITE]
            centres = search._cloud_centres(elite, size)
            xc = allev.plans[centres, :, :3].reshape(size, -1)
            xc = np.clip(xc + rng.normal(size=xc.shape) * sigma, lo, hi)
            ev, interrupted = run(xc, allev.plans[centres, :, 3], desc)
            parts.append(ev)
    allev = ArmEvaluation.concat(parts, nu)

    score = _score(allev, max_torque, threshold, horizon)
    order = np.argsort(score, kind="stable")
    order = order[score[order] < horizon]  # the feasible ones
    candidates, rejected, tried = [], [], 0
    try:
        for i in order:
            if len(candidates) >= top or tried >= 10 * top:
                break
            if any(np.array_equal(allev.plans[i, :, 3], allev.plans[j, :, 3])
                   and np.all(np.abs(allev.plans[i, :, :3] - allev.plans[j, :, :3]).reshape(-1) <= 0.01 * width)
                   for j in (c["index"] for c in candidates)):
                continue
            tried += 1
            row = allev.row(int(i))
            plan = plan_of(arm, allev.plans[i])
            row.update(mujoco_run(arm, plan, duration=whole_steps(row["switch_time"] + settle)))
            row["agrees"] = bool(search.agrees(row, row) and row["mujoco_balanced"]  # balanced: not diverged
                                 and max(row["mujoco_peak_torque"]) <= max_torque)
            row["plan"] = plan.as_dict()
            row["index"] = int(i)
            row["robustness_1pct"] = robustness(arm, allev.plans[i], rel=0.01, seed=seed, horizon=horizon)[
                "switched_fraction"] if row["agrees"] else None
            (candidates if row["agrees"] else rejected).append(row)
    except KeyboardInterrupt as exc:
        if not is_ctrl_c(exc):  # SIGTERM, SIGHUP: the command stops
            raise
        interrupted = True
    return ArmOptimizeResult(candidates, rejected, allev, interrupted)


# --- map over two parameters of one joint -------------------------------------------------------------------


def map_grid(arm, base, joint: int, x: str, y: str, xs, ys) -> np.ndarray:
    """Candidates (len(xs) * len(ys), nu, 4): the plan ``base`` ((nu, 4) rows) with parameters ``x`` and ``y``
    (two of p1, p2, p3) of ``joint`` (1-based, an active joint) set to the grid, ``y`` varying fastest."""
    arm = _arm(arm)
    base = check_plans(arm, base)[0]
    if joint - 1 not in arm.active:
        raise ParameterError(f"joint {joint} is not an active joint of {arm.name!r}; active joints:"
                             f" {[j + 1 for j in arm.active]}")
    if x not in PARAMS or y not in PARAMS or x == y:
        raise ParameterError(f"the map's two parameters must be two different ones of {', '.join(PARAMS)}, got"
                             f" {x!r} and {y!r}")
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    if xs.size * ys.size > search.MAX_GRID:
        raise ParameterError(f"the grid has {xs.size} x {ys.size} = {xs.size * ys.size} candidates; at most"
                             f" {search.MAX_GRID} are allowed")
    a = arm.active.index(joint - 1)
    c = np.repeat(base[None], xs.size * ys.size, axis=0)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    c[:, a, PARAMS.index(x)] = X.reshape(-1)
    c[:, a, PARAMS.index(y)] = Y.reshape(-1)
    return check_plans(arm, c)


def run_map(arm, base, joint: int, x: str, y: str, xs, ys, *, csv_path, png_path, progress: bool = False,
            threshold: float = MARGIN_THRESHOLD, horizon: float = HORIZON, jobs: int = 1,
            scheduler: str | None = None) -> dict:
    """Evaluate the grid of :func:`map_grid`, write its CSV (one row per candidate) and heatmap PNG. ``jobs``,
    ``scheduler``: where its chunks are evaluated (:class:`~acrobot_mj.studies.parallel.Engine`).

    Returns dict with the paths, ``evaluated``, ``grid``, ``switched``, ``interrupted`` and ``fastest`` (the row
    with the smallest switch time and margin >= threshold, or None).
    """
    arm = _arm(arm)
    c = map_grid(arm, base, joint, x, y, xs, ys)
    with Engine(jobs=jobs, scheduler=scheduler) as engine:
        ev, interrupted = evaluate_chunked(arm, c, progress=progress, desc="search map", horizon=horizon,
                                           engine=engine)
    a = arm.active.index(joint - 1)
    rows = []
    for i in range(len(ev)):
        r = ev.row(i)
        rows.append({x: float(ev.plans[i, a, PARAMS.index(x)]), y: float(ev.plans[i, a, PARAMS.index(y)]),
                     "status": r["status"], "switched": r["switched"], "switch_time": r["switch_time"],
                     "margin": r["margin"], **{f"peak_torque{j + 1}": p for j, p in zip(arm.active, r["peak_torque"])}})
    csv_file = search.write_csv(csv_path, rows, [x, y, "status", "switched", "switch_time", "margin"]
                                + [f"peak_torque{j + 1}" for j in arm.active])
    # the 2-link heatmap, with this joint's (p1, p2, p3) as the candidates and the largest motor peak as the torque
    flat = search.Evaluation(ev.plans[:, a, :3], ev.switched, ev.switch_time,
                             ev.peak_torque.max(axis=1) if len(ev) else np.empty(0), ev.margin, ev.status, ev.steps)
    fixed = ", ".join(f"{p} = {base[a, PARAMS.index(p)]:g}" for p in PARAMS if p not in (x, y))
    png = search.map_figure(flat, xs, ys, png_path, threshold=threshold, marks={}, axes=(x, y),
                            title=f"{arm.name}: switch (13) over ({x}, {y}) of joint {joint}, {fixed}, other joints"
                            " as the base plan; RK4 1 ms",
                            torque_label="largest motor peak torque up to the switch [N m]")
    good = np.flatnonzero(ev.switched & (ev.margin >= threshold))
    fastest = rows[int(good[np.argmin(ev.switch_time[good])])] if good.size else None
    return {"arm": arm.name, "joint": joint, "x": x, "y": y, "base": [[float(v) for v in r] for r in base],
            "png": str(png), "csv": str(csv_file), "grid": [len(xs), len(ys)], "evaluated": len(ev),
            "switched": int(ev.switched.sum()), "interrupted": interrupted, "threshold": threshold,
            "fastest": fastest}


# --- speed -----------------------------------------------------------------------------------------------------


def benchmark(arm, candidates, *, repeats: int = 3, horizon: float = HORIZON) -> dict:
    """State-steps per second of :func:`evaluate` on ``candidates`` [(m, nu, 4)], best of ``repeats`` (after one
    call that compiles or loads the kernel)."""
    import time

    arm = _arm(arm)
    evaluate(arm, check_plans(arm, candidates)[:2], horizon=0.01)
    best = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        ev = evaluate(arm, candidates, horizon=horizon)
        best = max(best, float(ev.steps.sum()) / (time.perf_counter() - t0))
    return {"arm": arm.name, "candidates": len(ev), "steps": int(ev.steps.sum()), "steps_per_s": best}
