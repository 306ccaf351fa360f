"""Claim (3), the trajectory-optimization side: each arm's swing-up planned by :func:`~acrobot_mj.controllers.trajopt.plan_swingup`
and tracked by :class:`~acrobot_mj.controllers.tracking.TrajectoryTVLQR`, and both methods' robustness to the arm.

* ``planner``: the plan (default settings, ``max_torque`` per motor; where it does not balance in MuJoCo, the
  plan of a tighter verified defect, :data:`REFINED_DEFECT`), its MuJoCo run from hanging at rest for the
  plan's duration plus :data:`SETTLE`: the switch to balancing [s], the settle time (from then on every angle and
  rate within :data:`~acrobot_mj.sim.result.BALANCE_TOL` of the upright) [s], the peak torque of each motor over
  the whole run [N m], whether it balances at the end;
* ``arm_variants``: for each relative size r of :data:`LEVELS`, ``count`` simulated arms whose every link mass,
  length, centre of mass and inertia is multiplied by its own 1 + U(-r, r) (:func:`perturbed_arm`, seeded by the
  study's seed and r), the controller designed on the nominal arm; per variant whether it swings up (switches)
  and balances :data:`SETTLE` seconds after the switch. The same variants serve the paper's method (its fastest
  plan, :class:`~acrobot_mj.controllers.planned.PlannedController`), so the two columns compare like with like.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from acrobot_mj.arm.description import Arm
from acrobot_mj.controllers.trajectory_plan import TrajectoryPlan
from acrobot_mj.controllers.trajopt import PlanningError, Settings, plan_swingup
from acrobot_mj.errors import DivergenceError
from acrobot_mj.sim.result import BALANCE_TOL, final_error
from acrobot_mj.sim.runner import simulate
from acrobot_mj.studies.claim3_defaults import VARIANTS
from acrobot_mj.studies.metrics import settle_time
from acrobot_mj.studies.search import whole_steps

__all__ = ["LEVELS", "SETTLE", "VARIANTS", "perturbed_arm", "variant_arms", "outcome", "variant_outcomes",
           "plan_arm", "planner_row"]

LEVELS = (0.01, 0.05, 0.10)  #: relative sizes r of the arm variants
SETTLE = 4.0  #: seconds after the switch at which "balanced" is judged [s] (as for the paper's method)
REFINED_DEFECT = 0.02  #: the verified defect [rad, rad/s] of a second plan where the first does not balance
REFINED_TIME_LIMIT = 300.0  #: the planner's wall-clock budget for that second plan [s]


def perturbed_arm(arm: Arm, rng, rel: float) -> Arm:
    """``arm`` with every link's mass, length, com and inertia multiplied by its own 1 + U(-rel, rel) (drawn in
    that order, link by link); the com is kept on its link."""
    links = []
    for link in arm.links:
        f = 1.0 + rel * rng.uniform(-1.0, 1.0, 4)
        length = link.length * f[1]
        links.append(dataclasses.replace(link, mass=link.mass * f[0], length=length,
                                         com=min(link.com * f[2], length), inertia=link.inertia * f[3]))
    return arm.replace(links=tuple(links), name=arm.name + f" (links within {100 * rel:g} %)")


def variant_arms(arm: Arm, rel: float, count: int, seed: int) -> list:
    """The ``count`` variants of ``arm`` at relative size ``rel`` for ``seed`` (the same for both methods)."""
    rng = np.random.default_rng([seed, int(round(rel * 1e4))])
    return [perturbed_arm(arm, rng, rel) for _ in range(count)]


def outcome(controller, *, duration: float, simulated_arm: Arm | None = None) -> dict:
    """One MuJoCo run of ``controller`` (on ``simulated_arm`` if given) for ``duration`` [s], extended to
    :data:`SETTLE` after a late switch: switched, balanced (at the end), switch time [s], settle time [s]
    (None where it does not settle), peak torque per motor over the run [N m]; a divergence fails."""
    try:
        r = simulate(controller, simulated_arm=simulated_arm, duration=whole_steps(duration))
        s = r.summary
        if s.switched and s.switch_time + SETTLE > duration + 1e-9:
            r = simulate(controller, simulated_arm=simulated_arm, duration=whole_steps(s.switch_time + SETTLE))
    except DivergenceError:
        return {"switched": False, "balanced": False, "switch_time": None, "settle_time": None,
                "peak_torque": None, "diverged": True}
    s, n = r.summary, r.log.z.shape[1]
    settled = settle_time(r.log.t, final_error(r.log.z), np.zeros(n), np.full(n, BALANCE_TOL))
    return {"switched": s.switched, "balanced": bool(s.switched and s.balanced), "switch_time": s.switch_time,
            "settle_time": settled, "peak_torque": [float(x) for x in s.peak_torque], "diverged": False}


def variant_outcomes(controller, arm: Arm, *, duration: float, count: int = VARIANTS, seed: int = 0,
                     levels=LEVELS) -> dict:
    """Per level (key ``"1%"``, ...): the list of whether each of :func:`variant_arms` swings up and balances."""
    return {f"{100 * rel:g} %": [outcome(controller, duration=duration, simulated_arm=v)["balanced"]
                           for v in variant_arms(arm, rel, count, seed)] for rel in levels}


def plan_arm(arm: Arm, max_torque: float) -> tuple:
    """``(plan or None, message)``: :func:`plan_swingup` with default settings at ``max_torque`` per motor; a plan
    that does not swing up and balance in MuJoCo is planned again with the verified defect within
    :data:`REFINED_DEFECT` (more intervals), and that plan is the arm's."""
    try:
        plan = plan_swingup(arm, Settings(torque_limit=max_torque))
        if outcome(plan.controller(), duration=plan.duration + SETTLE)["balanced"]:
            return plan, ""
        return plan_swingup(arm, Settings(torque_limit=max_torque, max_defect=REFINED_DEFECT,
                                          time_limit=REFINED_TIME_LIMIT)), ""
    except PlanningError as exc:
        return None, str(exc)


def planner_row(arm: Arm, plan: TrajectoryPlan | None, *, count: int = VARIANTS, seed: int = 0,
                message: str = "") -> dict:
    """The ``planner`` entry of the report for ``plan`` (None: no plan, ``message`` says why)."""
    if plan is None:
        return {"plan": None, "failure": message}
    duration, controller = plan.duration + SETTLE, plan.controller()
    run = outcome(controller, duration=duration)
    return {"plan": plan.as_dict(), "duration": plan.duration, "objective": plan.objective, "defect": plan.defect,
            "max_defect": plan.settings.get("max_defect"), "nodes": plan.solver.get("nodes"),
            "solver_seconds": plan.solver.get("total_seconds"), **run,
            "arm_variants": variant_outcomes(controller, arm, duration=duration, count=count, seed=seed)}
