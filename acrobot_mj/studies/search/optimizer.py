"""The search's optimizer (sampling plus refinement, verified in MuJoCo), the Pareto front of switch time against
peak torque, and the fragility of one plan under small changes of its parameters."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from acrobot_mj.arm.builtin import ARMS, arm_from
from acrobot_mj.controllers.paper import TWO_PI
from acrobot_mj.controllers.planned import Plan
from acrobot_mj.errors import ParameterError, positive_number
from acrobot_mj.studies.parallel import Engine, is_ctrl_c
import acrobot_mj.studies.search.evaluator as evaluator
import acrobot_mj.studies.search.verification as verify
from acrobot_mj.studies.search.common import (DEFAULT_MAX_TORQUE, HORIZON, MARGIN_THRESHOLD, MAX_BUDGET, MIN_BUDGET,
                                              PAPER_TURNS, SEARCH_BOUNDS, TURNS, hold_steps, whole_steps)

__all__ = ["OptimizeResult", "optimize", "robustness", "pareto_front", "refinement_rounds", "default_max_torque",
           "default_turns", "PAPER_MAX_TORQUE", "ROUNDS", "N_ELITE"]

#: the default torque limit of ``optimize`` on the paper's arm [N m]: the 180 N m of [11]
PAPER_MAX_TORQUE = 180.0
#: optimize's local refinement: rounds, and the number of best points each round samples around
ROUNDS, N_ELITE = 8, 16


def default_max_torque(arm) -> float:
    """The torque limit [N m] ``optimize`` holds every motor to by default: :data:`PAPER_MAX_TORQUE` on the
    paper's arm; on any other the smallest ``torque_limit`` of its motors, or :data:`DEFAULT_MAX_TORQUE`."""
    arm = arm_from(arm)
    if arm == ARMS["paper"]:
        return PAPER_MAX_TORQUE
    limits = [arm.links[j].torque_limit for j in arm.active if arm.links[j].torque_limit is not None]
    return min(limits) if limits else DEFAULT_MAX_TORQUE


def default_turns(arm) -> tuple:
    """The end turns the search draws from by default: the paper's -1 (q2e = -2 pi) on its arm, :data:`TURNS` on
    any other."""
    return PAPER_TURNS if arm_from(arm) == ARMS["paper"] else TURNS


def pareto_front(switch_time, peak_torque) -> np.ndarray:
    """Indices of the non-dominated points (smaller switch time [s] and smaller peak torque [N m] are better),
    sorted by switch time; arrays of shape (n,), NaN entries ignored."""
    ts, pk = np.asarray(switch_time, float), np.asarray(peak_torque, float)
    idx = np.flatnonzero(np.isfinite(ts) & np.isfinite(pk))
    idx = idx[np.lexsort((pk[idx], ts[idx]))]
    front, best = [], np.inf
    for i in idx:
        if pk[i] < best:
            front.append(i)
            best = pk[i]
    return np.array(front, dtype=int)


def _peak(ev) -> np.ndarray:
    """The largest motor peak torque [N m] of each candidate, (m,)."""
    return ev.peak_torque.max(axis=1) if ev.peak_torque.shape[0] else np.empty(0)


def _score(ev, max_torque: float, threshold: float, horizon: float) -> np.ndarray:
    """Lower is better: the switch time [s] if feasible, else horizon + the constraint violations."""
    excess = np.maximum(_peak(ev) / max_torque - 1.0, 0.0) + np.maximum(threshold - ev.margin, 0.0)
    feasible = ev.switched & (excess == 0)
    return np.where(feasible, ev.switch_time, horizon + 1.0 + np.where(ev.switched, 0.0, 1.0) + excess)


def robustness(arm, plan, *, rel: float = 0.01, samples: int = 256, seed: int | None = 0,
               horizon: float = HORIZON, timestep: float = 1e-3, control_period: float | None = None) -> dict:
    """Parametric fragility of one plan ((nu, 4) rows or a :class:`Plan`): evaluate ``samples`` plans with every
    p1, p2, p3 multiplied by 1 + U(-rel, rel) independently (end turns kept; p1 kept inside (0, 1)).

    The margin measures depth in the box along one trajectory; this measures what a small change of the plan does.
    ``timestep``, ``control_period`` [s]: the evaluator's clock (:func:`~acrobot_mj.studies.search.evaluator.evaluate`).
    Returns dict with ``rel``, ``switched_fraction`` and the range of the perturbed switch times [s]
    (``switch_time_min``, ``switch_time_max``; None if none switched).
    """
    arm = arm_from(arm)
    if isinstance(plan, Plan):
        plan.check(arm)
        plan = [[t.p1, t.p2, t.p3, round(t.q2e / TWO_PI)] for t in plan.trajectories]
    c = evaluator.check_plans(arm, plan)[0]
    rng = np.random.default_rng(seed)
    q = np.repeat(c[None], samples, axis=0)
    q[:, :, :3] *= 1.0 + rel * rng.uniform(-1.0, 1.0, (samples, c.shape[0], 3))
    q[:, :, 0] = np.clip(q[:, :, 0], 1e-6, 1 - 1e-6)
    ev = evaluator.evaluate(arm, q, horizon=horizon, timestep=timestep, control_period=control_period)
    ts = ev.switch_time[ev.switched]
    return {"rel": rel, "switched_fraction": float(ev.switched.mean()),
            "switch_time_min": float(ts.min()) if ts.size else None,
            "switch_time_max": float(ts.max()) if ts.size else None}


class OptimizeResult(NamedTuple):
    """Result of :func:`optimize`.

    Attributes:
      candidates: verified candidates, fastest first: dicts with ``params``, ``plan`` (:meth:`Plan.as_dict`),
        switch_time [s], peak_torque (nu) [N m], margin [-], the MuJoCo figures of
        :func:`~acrobot_mj.studies.search.verify.mujoco_run`, ``agrees`` and ``robustness_1pct`` (the fraction of
        256 plans changed by up to 1 % that still switch, :func:`robustness`).
      rejected: candidates the evaluator proposed but MuJoCo did not confirm (same fields, ``robustness_1pct`` None).
      front: the Pareto front of switch time against the largest motor peak torque (margin >= threshold), each
        point verified in MuJoCo (``agrees`` tells whether MuJoCo confirmed it).
      evaluations: everything evaluated (an :class:`~acrobot_mj.studies.search.evaluator.Evaluation`).
      interrupted: whether Ctrl-C stopped the search or its verification early.
    """

    candidates: list
    rejected: list
    front: list
    evaluations: evaluator.Evaluation
    interrupted: bool


def refinement_rounds(budget: int, n_global: int, width):
    """``(size, sigma, label)`` of each local round of optimize: ROUNDS rounds of a whole number of points per
    elite, then what they leave of the budget; ``sigma`` the clouds' standard deviation, shrinking from 5 % to
    0.3 % of the box's ``width``."""
    per_round = (budget - n_global) // ROUNDS
    per_round -= per_round % min(N_ELITE, per_round)  # a whole number of points per elite
    for k in range(ROUNDS + 1):
        size = per_round if k < ROUNDS else budget - n_global - ROUNDS * per_round
        sigma = width * 0.05 * (0.3 / 5.0) ** (min(k, ROUNDS - 1) / max(1, ROUNDS - 1))
        yield size, sigma, (f"optimize: refine {k + 1}/{ROUNDS}" if k < ROUNDS else "optimize: refine, rest of the budget")


def _cloud_centres(elite: np.ndarray, size: int) -> np.ndarray:
    """``size`` centres for a refinement cloud: the elites repeated (best first), the remainder to the best."""
    n = min(len(elite), size)
    return np.concatenate([np.repeat(elite[:n], size // n, axis=0), elite[: size % n]])


def optimize(arm="paper", *, max_torque: float | None = None, budget: int = 20000, seed: int | None = 0,
             turns=None, bounds=SEARCH_BOUNDS, top: int = 5, threshold: float = MARGIN_THRESHOLD,
             horizon: float = HORIZON, front_size: int = 25, settle: float = 4.0, progress: bool = False,
             jobs: int = 1, scheduler: str | None = None, timestep: float = 1e-3,
             control_period: float | None = None) -> OptimizeResult:
    """Smallest switch time with every motor's peak torque <= ``max_torque`` [N m] (default
    :func:`default_max_torque`) and margin >= threshold, over the plans of ``arm``.

    Method (sampling plus refinement, all batched), over the 3 nu continuous parameters (each active joint's p1,
    p2, p3 in ``bounds``) and each active joint's end turns (a discrete choice from ``turns``, default
    :func:`default_turns`): half the budget is a Latin-hypercube sample (turns drawn uniformly); the other half
    goes to 8 rounds of Gaussian clouds around the 16 best candidates so far, keeping their turns (score: the
    switch time if feasible, else the horizon plus the constraint violations), with a spread shrinking from 5 % to
    0.3 % of the box; what the rounds leave of the budget is a last cloud at the smallest spread. Exactly
    ``budget`` candidates are evaluated (``MIN_BUDGET <= budget <= MAX_BUDGET``). Reproducible with ``seed``.

    Verification: the feasible candidates are re-run in MuJoCo for switch time + ``settle`` [s] (rounded up to
    whole timesteps) best first, skipping near-duplicates (same turns, within 1 % of the box of a verified one),
    until ``top`` are confirmed: same verdict, switch time within 10 ms, every motor's MuJoCo peak torque up to the
    switch <= max_torque, and the stabilizer balances the arm. The Pareto front (thinned to ``front_size`` points;
    0: none) is verified the same way (without the torque limit).

    Ctrl-C (KeyboardInterrupt) stops the stage it falls in and keeps what was found: during sampling or
    refinement the rest of the search is skipped and what was evaluated is verified; during verification what was
    verified is kept. SIGTERM and SIGHUP (:func:`~acrobot_mj.studies.parallel.is_ctrl_c`) propagate. ``jobs``,
    ``scheduler``: where the chunks are evaluated (:class:`~acrobot_mj.studies.parallel.Engine`); every
    candidate is drawn here, so the result is the same. ``timestep``, ``control_period`` [s]: the clock of the
    evaluator and of every MuJoCo run (:func:`~acrobot_mj.studies.search.evaluator.evaluate`; default RK4 at 1 ms
    with the law at every stage).
    """
    from scipy.stats import qmc

    arm = arm_from(arm)
    max_torque = default_max_torque(arm) if max_torque is None else max_torque
    max_torque, threshold, horizon = (positive_number(name, v) for name, v in (
        ("max_torque", max_torque), ("threshold", threshold), ("horizon", horizon)))
    if not (isinstance(budget, (int, np.integer)) and not isinstance(budget, bool)
            and MIN_BUDGET <= budget <= MAX_BUDGET):
        raise ParameterError(f"budget must be an integer from {MIN_BUDGET} to {MAX_BUDGET} (candidates to"
                             f" evaluate), got {budget!r}")
    turns = verify.check_turns(default_turns(arm) if turns is None else turns)
    clock = {"timestep": timestep, "control_period": control_period}
    hold_steps(control_period, positive_number("timestep", timestep))  # a bad clock: refused before any work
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
        return evaluator.evaluate_chunked(arm, plans(x, k), progress=progress, desc=desc, horizon=horizon,
                                          engine=engine, **clock)

    with engine:
        n_global = budget // 2
        x = lo + width * qmc.LatinHypercube(d=3 * nu, seed=rng).random(n_global)
        k0 = turns[0] if len(turns) == 1 else rng.choice(np.asarray(turns, float), size=(n_global, nu))
        ev, interrupted = run(x, k0, "optimize: sampling")
        parts = [ev]
        for size, sigma, desc in refinement_rounds(budget, n_global, width):
            if interrupted or size == 0:
                break
            allev = evaluator.Evaluation.concat(parts, nu)
            elite = np.argsort(_score(allev, max_torque, threshold, horizon), kind="stable")[:N_ELITE]
            centres = _cloud_centres(elite, size)
            xc = allev.plans[centres, :, :3].reshape(size, -1)
            xc = np.clip(xc + rng.normal(size=xc.shape) * sigma, lo, hi)
            ev, interrupted = run(xc, allev.plans[centres, :, 3], desc)
            parts.append(ev)
    allev = evaluator.Evaluation.concat(parts, nu)

    def verified(i: int, *, limit: float | None) -> dict:
        row = allev.row(i)
        plan = evaluator.plan_of(arm, allev.plans[i])
        duration = whole_steps(row["switch_time"] + settle, timestep) if row["switched"] else horizon
        row.update(verify.mujoco_run(arm, plan, duration=duration, **clock))
        row["agrees"] = bool(verify.agrees(row, row) and row["mujoco_balanced"]  # balanced: not diverged
                             and (limit is None or max(row["mujoco_peak_torque"]) <= limit))
        row["plan"] = plan.as_dict()
        return row

    score = _score(allev, max_torque, threshold, horizon)
    order = np.argsort(score, kind="stable")
    order = order[score[order] < horizon]  # the feasible ones
    robust = np.flatnonzero(allev.switched & (allev.margin >= threshold))
    front_idx = robust[pareto_front(allev.switch_time[robust], _peak(allev)[robust])] if front_size else robust[:0]
    if front_idx.size > front_size:
        front_idx = front_idx[np.unique(np.linspace(0, front_idx.size - 1, front_size).round().astype(int))]
    candidates, rejected, front, kept, tried = [], [], [], [], 0
    try:
        for i in order:
            if len(candidates) >= top or tried >= 10 * top:
                break
            if any(np.array_equal(allev.plans[i, :, 3], allev.plans[j, :, 3])
                   and np.all(np.abs(allev.plans[i, :, :3] - allev.plans[j, :, :3]).reshape(-1) <= 0.01 * width)
                   for j in kept):
                continue
            tried += 1
            row = verified(int(i), limit=max_torque)
            row["robustness_1pct"] = robustness(arm, allev.plans[i], rel=0.01, seed=seed, horizon=horizon,
                                                **clock)["switched_fraction"] if row["agrees"] else None
            if row["agrees"]:
                kept.append(int(i))
            (candidates if row["agrees"] else rejected).append(row)
        for i in front_idx:
            front.append(verified(int(i), limit=None))
    except KeyboardInterrupt as exc:
        if not is_ctrl_c(exc):  # SIGTERM, SIGHUP: the command stops
            raise
        interrupted = True
    return OptimizeResult(candidates, rejected, front, allev, interrupted)
