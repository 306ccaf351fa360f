"""The search's candidates re-run in MuJoCo, and the evaluator's agreement with MuJoCo (``search verify``)."""

from __future__ import annotations

import numpy as np

from acrobot_mj.arm.builtin import arm_from
from acrobot_mj.controllers.planned import Plan, PlannedController
from acrobot_mj.errors import DivergenceError, ParameterError
from acrobot_mj.studies.parallel import Engine, map_prefix
import acrobot_mj.studies.search.evaluator as evaluator
from acrobot_mj.studies.search.common import (HORIZON, MARGIN_THRESHOLD, PAPER_TURNS, SEARCH_BOUNDS, SWITCH_TIME_TOL,
                                              TURNS)

__all__ = ["run_in_mujoco", "mujoco_run", "agrees", "verify", "agreement_stats", "random_plans", "check_turns",
           "default_pool"]


def run_in_mujoco(controller, *, duration: float, timestep: float = 1e-3, control_period: float | None = None):
    """The one call of the MuJoCo runner in the search: ``controller`` (a
    :class:`~acrobot_mj.controllers.planned.PlannedController`) on its arm for ``duration`` [s], RK4 at
    ``timestep`` [s], the controller at every stage or (``control_period`` [s]) sampled and held, from hanging at
    rest; returns the runner's result (``summary``, ``log``)."""
    from acrobot_mj.sim.runner import simulate  # CLI start-up: the parser reads this module; mujoco loads when it runs

    return simulate(controller, duration=duration, timestep=timestep, control_period=control_period)


def mujoco_run(arm, plan: Plan, *, duration: float = HORIZON, timestep: float = 1e-3,
               control_period: float | None = None) -> dict:
    """Run ``plan`` with :class:`PlannedController` in MuJoCo (:func:`run_in_mujoco`, ``timestep`` and
    ``control_period`` [s] as the evaluator's).

    Returns:
      dict with ``mujoco_switched``, ``mujoco_switch_time`` [s] (None if not), ``mujoco_peak_torque`` (nu) [N m]
      (largest commanded |tau| of each motor while tracking, the log's ``tau_cmd``: what the plan needs, also
      where a motor's limit clamps it), ``mujoco_peak_torque_run`` (nu) [N m] (the applied torque, whole run,
      stabilizer included), ``mujoco_balanced`` (final state within 1e-3 of upright), ``mujoco_duration`` [s] and
      ``mujoco_diverged`` (a run that diverged, e.g. when the stabilizer does not catch the arm after the switch,
      keeps its switch and has None for the torques).
    """
    arm = arm_from(arm)
    ctrl = PlannedController(arm, plan)
    try:
        r = run_in_mujoco(ctrl, duration=duration, timestep=timestep, control_period=control_period)
    except DivergenceError:  # the switch, if any, is latched in the controller; the log is lost
        sw = ctrl.switch
        return {"mujoco_switched": sw is not None, "mujoco_switch_time": None if sw is None else sw.time,
                "mujoco_peak_torque": None, "mujoco_peak_torque_run": None, "mujoco_balanced": False,
                "mujoco_duration": duration, "mujoco_diverged": True}
    s, log = r.summary, r.log
    tracking = log.phase == 0
    peak = np.max(np.abs(log.tau_cmd[tracking]), axis=0) if tracking.any() else np.zeros(log.tau.shape[1])
    return {"mujoco_switched": s.switched, "mujoco_switch_time": s.switch_time,
            "mujoco_peak_torque": [float(x) for x in peak], "mujoco_peak_torque_run": [float(x) for x in s.peak_torque],
            "mujoco_balanced": s.balanced, "mujoco_duration": duration, "mujoco_diverged": False}


def agrees(row: dict, mj: dict, *, tol: float = SWITCH_TIME_TOL) -> bool:
    """Same verdict as MuJoCo, and (if switched) switch times within ``tol`` [s]."""
    if row["switched"] != mj["mujoco_switched"]:
        return False
    return not row["switched"] or abs(row["switch_time"] - mj["mujoco_switch_time"]) <= tol


def check_turns(turns) -> tuple:
    """``turns`` as a tuple of whole numbers of end turns; else ParameterError."""
    t = tuple(turns)
    if not t or any(isinstance(k, bool) or not isinstance(k, (int, np.integer)) for k in t):
        raise ParameterError(f"turns must be a non-empty list of whole numbers of turns, got {turns!r}")
    return tuple(int(k) for k in t)


def random_plans(arm, m: int, rng, bounds=SEARCH_BOUNDS, turns=TURNS) -> np.ndarray:
    """m plans (m, nu, 4) uniform in ``bounds`` (per parameter, the same for every joint), end turns uniform in
    ``turns`` (one choice: no draw)."""
    lo, hi = np.array(bounds, dtype=float).T
    nu = len(arm_from(arm).active)
    turns = check_turns(turns)
    c = np.empty((m, nu, 4))
    c[:, :, :3] = lo + (hi - lo) * rng.random((m, nu, 3))
    c[:, :, 3] = turns[0] if len(turns) == 1 else rng.choice(np.asarray(turns, dtype=float), size=(m, nu))
    return c


def _stratified(ev, samples: int, rng) -> np.ndarray:
    ok, bad = np.flatnonzero(ev.switched), np.flatnonzero(~ev.switched)
    n_ok = min(samples // 2, ok.size)
    idx = np.concatenate([rng.choice(ok, n_ok, replace=False), rng.choice(bad, min(samples - n_ok, bad.size),
                                                                          replace=False)])
    rng.shuffle(idx)
    return idx


def _verified_row(task) -> dict:
    """One candidate's row with the figures of its MuJoCo run (:func:`mujoco_run`) and ``agrees``."""
    arm, rows, row, horizon, clock = task
    row = dict(row)
    row.update(mujoco_run(arm, evaluator.plan_of(arm, rows), duration=horizon, **clock))
    row["agrees"] = agrees(row, row)
    return row


def default_pool(arm) -> int:
    """The pool :func:`verify` draws from by default: 20000 candidates on a one-motor arm, 4000 otherwise."""
    return 20000 if len(arm_from(arm).active) == 1 else 4000


def verify(arm="paper", samples: int = 200, *, seed: int | None = 0, threshold: float = MARGIN_THRESHOLD,
           bounds=SEARCH_BOUNDS, turns=None, horizon: float = HORIZON, pool: int | None = None,
           progress: bool = False, jobs: int = 1, scheduler: str | None = None, timestep: float = 1e-3,
           control_period: float | None = None) -> dict:
    """Measure the evaluator's agreement with MuJoCo on a stratified random sample.

    A pool of ``pool`` plans (default :func:`default_pool`) uniform in ``bounds``, end turns uniform in ``turns``
    (default the paper's -1 on the paper's arm, :data:`TURNS` on any other) is evaluated; ``samples`` of them are
    drawn at random, half among those the evaluator says switched (as many as there are) and half among the others
    (a uniform sample would hold only ~5 % successes), and each is run in MuJoCo for the full horizon. ``jobs``,
    ``scheduler``: where the pool's chunks and the MuJoCo runs are done
    (:class:`~acrobot_mj.studies.parallel.Engine`); the sample is drawn here, so the result is the same. Ctrl-C
    keeps the rows verified from the first. ``timestep``, ``control_period`` [s]: the clock of both (as
    :func:`~acrobot_mj.studies.search.evaluator.evaluate`).

    Returns:
      dict with the figures of :func:`agreement_stats`, ``arm``, ``seed``, ``horizon``, ``pool``, ``timestep``,
      ``control_period``, ``interrupted``
      and ``rows`` (one dict per candidate: the evaluator's and MuJoCo's figures).
    """
    arm = arm_from(arm)
    pool = default_pool(arm) if pool is None else pool
    turns = (PAPER_TURNS if arm == arm_from("paper") else TURNS) if turns is None else turns
    if not (isinstance(samples, int) and samples >= 2):
        raise ParameterError(f"samples must be an integer >= 2, got {samples!r}")
    if samples > pool // 10:
        raise ParameterError(f"samples must be at most {pool // 10} (a tenth of the pool of {pool} candidates it is"
                             f" drawn from), got {samples}")
    clock = {"timestep": timestep, "control_period": control_period}
    rng = np.random.default_rng(seed)
    plans = random_plans(arm, pool, rng, bounds, turns)
    with Engine(jobs=jobs, scheduler=scheduler) as engine:
        chunks = [(arm, plans[i:i + 1024], {"horizon": horizon} | clock) for i in range(0, pool, 1024)]
        ev = evaluator.Evaluation.concat(engine.map(evaluator.evaluate_task, chunks, what="chunk"), len(arm.active))
        idx = _stratified(ev, samples, rng)
        rows, interrupted = map_prefix(engine, _verified_row,
                                       [(arm, ev.plans[i], ev.row(int(i)), horizon, clock) for i in idx],
                                       progress=progress, desc="verify (MuJoCo)", unit="run", what="MuJoCo run")
    return agreement_stats(rows, threshold=threshold) | {
        "arm": arm.name, "seed": seed, "horizon": horizon, "pool": pool} | clock | {
        "interrupted": interrupted, "rows": rows}


def agreement_stats(rows: list[dict], *, threshold: float = MARGIN_THRESHOLD) -> dict:
    """Agreement figures of a list of verified rows (see :func:`verify`): the counts, ``verdict_agreement``
    (all), ``verdict_agreement_above_threshold`` (|margin| >= threshold), ``switched_agreement_above_threshold``
    (margin >= threshold: the successes), ``disagreements`` and ``max_switch_time_difference`` [s] (over
    candidates both say switched)."""
    def frac(sel):
        return float(np.mean([r["agrees"] for r in sel])) if sel else None

    keys = ("params", "p1", "p2", "p3")
    above = [r for r in rows if abs(r["margin"]) >= threshold]
    dts = [abs(r["switch_time"] - r["mujoco_switch_time"]) for r in rows
           if r["switched"] and r["mujoco_switched"]]
    return {
        "samples": len(rows),
        "threshold": threshold,
        "switched": sum(r["switched"] for r in rows),
        "mujoco_switched": sum(r["mujoco_switched"] for r in rows),
        "above_threshold": len(above),
        "verdict_agreement": frac(rows),
        "verdict_agreement_above_threshold": frac(above),
        "switched_above_threshold": sum(r["margin"] >= threshold for r in rows),
        "switched_agreement_above_threshold": frac([r for r in above if r["margin"] > 0]),
        "disagreements": [{k: r[k] for k in keys + ("margin", "switch_time", "mujoco_switch_time") if k in r}
                          for r in rows if not r["agrees"]],
        "max_switch_time_difference": max(dts) if dts else None,
    }
