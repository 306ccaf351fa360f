"""The paper's claim (3), measured: its trajectory-planning swing-up on arms with more links and passive joints.

For each arm studied (the paper's Acrobot as the reference row, the Pendubot, the built-in three- and four-link
arms, three of them with two passive joints), the paper's method (:class:`~acrobot_mj.controllers.planned.PlannedController`:
one planned trajectory (9)-(11) per active joint, exact collocated tracking, pole placement (19), switch (13)):

* ``random``: of ``samples`` random plans (p1, p2, p3 of each active joint uniform over
  :data:`~acrobot_mj.studies.search.SEARCH_BOUNDS`, its end turns uniform over :data:`~acrobot_mj.studies.search.TURNS`),
  the fraction that switch within the horizon (batched evaluator) and the fraction that switch *and* balance,
  the latter from MuJoCo runs of every plan that switched (up to ``mujoco_cap`` of them; the fraction of those
  that balance scales the switched fraction);
* ``fastest``: the fastest swing-up that MuJoCo verifies with every motor's peak torque up to the switch within
  ``max_torque`` (:func:`~acrobot_mj.studies.search.optimize`), its plan and peak torques; where there is
  none, the search is repeated with :data:`FALLBACK` times the limit (the limit used is in the report);
* ``plan_1pct``: of ``perturbed`` copies of that plan with every p1, p2, p3 multiplied by 1 + U(-1 %, 1 %), the
  fraction that still swing up and balance in MuJoCo;
* ``model_1pct``: the same plan and controller (designed on the nominal arm) on ``perturbed`` simulated arms
  whose every mass and inertia is multiplied by 1 + U(-1 %, 1 %): the fraction that swing up and balance.

and, beside it (:mod:`acrobot_mj.studies.claim3_planner`):

* ``arm_variants``: that plan and controller on the arm variants of every level (each link's mass, length, com and
  inertia changed by up to 1 %, 5 %, 10 %): per variant whether it swings up and balances;
* ``planner``: the arm's swing-up planned by trajectory optimization within ``max_torque`` and tracked by TVLQR:
  its MuJoCo run and the same arm variants.

"Balance" is :attr:`~acrobot_mj.sim.result.Summary.balanced` ``settle`` seconds after the switch. The arms are
:data:`~acrobot_mj.studies.claim3_defaults.STUDIED`, among them two more with two passive joints
(``three-link-passive-pair``, P-P-A; ``four-link-passive-middle-pair``, A-P-P-A).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.controllers.planned import Plan, PlannedController
from acrobot_mj.errors import DivergenceError, ParameterError
from acrobot_mj.studies import search
from acrobot_mj.studies.claim3_defaults import STUDIED
from acrobot_mj.studies.claim3_planner import LEVELS, SETTLE, VARIANTS, plan_arm, planner_row, variant_outcomes
from acrobot_mj.controllers.trajectory_plan import TrajectoryPlan
from acrobot_mj.studies.search import SEARCH_BOUNDS, TURNS, whole_steps
from acrobot_mj.studies.search.verification import random_plans
from acrobot_mj import __version__
from acrobot_mj.files import atomic_write
from acrobot_mj.sim.runner import simulate
from acrobot_mj.viz.video import render_video

__all__ = ["STUDIED", "MAX_TORQUE", "SETTLE", "study_arm", "run", "table", "planner_table", "write"]

#: torque limit per motor for the fastest swing-up [N m]
MAX_TORQUE = search.DEFAULT_MAX_TORQUE
FALLBACK = 3.0  #: where no swing-up is found within the torque limit, the search is repeated at this many times it


def _works(arm, plan: Plan, *, simulated_arm=None, horizon: float, settle: float = SETTLE) -> dict:
    """MuJoCo run of ``plan`` on ``arm`` (or on ``simulated_arm``): switched, switch time, balanced, peaks."""
    c = PlannedController(arm, plan)
    try:
        r = simulate(c, simulated_arm=simulated_arm, duration=horizon)
        if r.summary.switched and r.summary.switch_time + settle > horizon:
            pass  # judged at the horizon
        elif r.summary.switched:
            r = simulate(c, simulated_arm=simulated_arm, duration=whole_steps(r.summary.switch_time + settle))
    except DivergenceError:
        return {"switched": False, "balanced": False, "switch_time": None, "peak_torque": None, "diverged": True}
    s = r.summary
    tracking = r.log.phase == 0
    peak = np.max(np.abs(r.log.tau[tracking]), axis=0) if tracking.any() else np.zeros(len(arm.active))
    return {"switched": s.switched, "balanced": bool(s.switched and s.balanced), "switch_time": s.switch_time,
            "peak_torque": [float(x) for x in peak], "diverged": False}


def _perturbed_plan(plan: Plan, rng, rel: float) -> Plan:
    trs = []
    for t in plan.trajectories:
        f = 1.0 + rel * rng.uniform(-1.0, 1.0, 3)
        trs.append(dataclasses.replace(t, p1=min(t.p1 * f[0], 1 - 1e-9), p2=t.p2 * f[1], p3=t.p3 * f[2]))
    return Plan(tuple(trs), plan.joints)


def _perturbed_arm(arm, rng, rel: float):
    links = tuple(dataclasses.replace(link, mass=link.mass * (1 + rel * rng.uniform(-1, 1)),
                                      inertia=link.inertia * (1 + rel * rng.uniform(-1, 1))) for link in arm.links)
    return arm.replace(links=links, name=arm.name + f" (masses and inertias within {rel:.0%})")


def study_arm(name: str, *, samples: int = 1000, budget: int = 6000, max_torque: float = MAX_TORQUE,
              perturbed: int = 24, variants: int = VARIANTS, mujoco_cap: int = 200, horizon: float = search.HORIZON,
              seed: int = 0, progress: bool = False) -> dict:
    """The figures of the module docstring for the built-in arm ``name``; reproducible with ``seed`` (but for the
    planner's wall times)."""
    if name not in ARMS:
        raise ParameterError(f"unknown arm {name!r}; built-in: {', '.join(ARMS)}")
    arm = ARMS[name]
    out = _paper_method(arm, name, samples=samples, budget=budget, max_torque=max_torque, perturbed=perturbed,
                        mujoco_cap=mujoco_cap, horizon=horizon, seed=seed, progress=progress)
    out["arm_variants"] = None
    if out["fastest"]:
        c = PlannedController(arm, Plan.from_dict(out["fastest"]["plan"]))
        out["arm_variants"] = variant_outcomes(c, arm, duration=horizon, count=variants, seed=seed)
    plan, message = plan_arm(arm, max_torque)
    out["planner"] = planner_row(arm, plan, count=variants, seed=seed, message=message)
    return out


def _paper_method(arm, name: str, *, samples: int, budget: int, max_torque: float, perturbed: int, mujoco_cap: int,
                  horizon: float, seed: int, progress: bool) -> dict:
    rng = np.random.default_rng(seed)
    plans = random_plans(arm, samples, rng, SEARCH_BOUNDS, TURNS)
    ev, _ = search.evaluate_chunked(arm, plans, progress=progress, desc=f"{name}: random plans", horizon=horizon)
    switched = np.flatnonzero(ev.switched)
    checked = switched[:mujoco_cap]
    balanced = sum(_works(arm, search.plan_of(arm, ev.plans[i]), horizon=horizon)["balanced"] for i in checked)
    out = {
        "arm": name, "description": arm.name, "links": arm.n, "joints": "-".join("A" if j == "active" else "P"
                                                                                 for j in arm.joints),
        "passive_joints": len(arm.passive), "motors": len(arm.active),
        "random": {"samples": samples, "switched": int(switched.size), "switched_fraction": switched.size / samples,
                   "mujoco_checked": int(checked.size), "mujoco_balanced": int(balanced),
                   "works_fraction": (switched.size / samples) * (balanced / checked.size if checked.size else 0.0)},
        "search": {"budget": budget, "max_torque": max_torque, "seed": seed},
        "fastest": None, "plan_1pct": None, "model_1pct": None,
    }
    limit = max_torque
    res = search.optimize(arm, max_torque=limit, budget=budget, seed=seed, turns=TURNS, front_size=0,
                              progress=progress)
    if not res.candidates:  # none within the limit: how much more torque the method needs
        limit = FALLBACK * max_torque
        res = search.optimize(arm, max_torque=limit, budget=budget, seed=seed, turns=TURNS, front_size=0,
                              progress=progress)
    if not res.candidates:
        return out
    best = res.candidates[0]
    plan = Plan.from_dict(best["plan"])
    check = _works(arm, plan, horizon=horizon)
    out["fastest"] = {"plan": best["plan"], "switch_time": check["switch_time"], "peak_torque": check["peak_torque"],
                      "balanced": check["balanced"], "evaluator_switch_time": best["switch_time"],
                      "max_torque": limit}
    prng = np.random.default_rng(seed + 1)
    runs = [_works(arm, _perturbed_plan(plan, prng, 0.01), horizon=horizon) for _ in range(perturbed)]
    out["plan_1pct"] = {"samples": perturbed, "works": sum(r["balanced"] for r in runs)}
    runs = [_works(arm, plan, simulated_arm=_perturbed_arm(arm, prng, 0.01), horizon=horizon)
            for _ in range(perturbed)]
    out["model_1pct"] = {"samples": perturbed, "works": sum(r["balanced"] for r in runs)}
    return out


def _pct(x: float) -> str:
    return f"{100 * x:.2g} %" if x > 0 else "0"


def table(report: dict) -> str:
    """The Markdown table of :func:`run`'s report (the README shows it)."""
    rows = ["| arm | joints | plans that switch / swing up and balance | fastest swing-up, peak torques |"
            " plan within 1 % | arm within 1 % |", "|---|---|---|---|---|---|"]
    for a in report["arms"]:
        r, f = a["random"], a["fastest"]
        limit = a["search"]["max_torque"]
        fastest = f"none within {limit:g} N m" if not f or f["max_torque"] != limit else ""
        if f:
            found = f"{f['switch_time']:.3f} s, " + ", ".join(f"{x:.0f}" for x in f["peak_torque"]) + " N m"
            fastest = found if not fastest else f"{fastest}; {found} within {f['max_torque']:g} N m"
        if not f:
            fastest += f" (nor {FALLBACK * limit:g})"
        p1 = f"{a['plan_1pct']['works']}/{a['plan_1pct']['samples']}" if a["plan_1pct"] else "-"
        m1 = f"{a['model_1pct']['works']}/{a['model_1pct']['samples']}" if a["model_1pct"] else "-"
        rows.append(f"| `{a['arm']}` | {a['joints']} | {_pct(r['switched_fraction'])} / {_pct(r['works_fraction'])}"
                    f" | {fastest} | {p1} | {m1} |")
    return "\n".join(rows) + "\n\n" + planner_table(report)


def _shares(entry) -> str:
    return " / ".join(f"{sum(v)}/{len(v)}" for v in entry.values()) if entry else "-"


def planner_table(report: dict) -> str:
    """The Markdown table of the planner beside the paper's method: each arm's planned swing-up in MuJoCo and the
    arm variants (:data:`~acrobot_mj.studies.claim3_planner.LEVELS`) that both methods swing up and balance."""
    levels = " / ".join(f"{100 * r:g} %" for r in LEVELS)
    rows = [f"| arm | joints | planner: switch, settled, peak torques | planner: arm within {levels} |"
            f" paper's fastest plan: arm within {levels} |", "|---|---|---|---|---|"]
    for a in report["arms"]:
        p = a["planner"]
        if p.get("duration") is None:
            planned = "no plan"
        elif not p["balanced"]:
            planned = f"plan of {p['duration']:.3f} s does not balance in MuJoCo"
        else:
            settled = f"{p['settle_time']:.2f} s" if p["settle_time"] is not None else "not settled"
            planned = (f"{p['switch_time']:.3f} s, {settled}, " + ", ".join(f"{x:.0f}" for x in p["peak_torque"])
                       + " N m")
        rows.append(f"| `{a['arm']}` | {a['joints']} | {planned} | {_shares(p.get('arm_variants'))} |"
                    f" {_shares(a['arm_variants'])} |")
    return "\n".join(rows) + "\n"


def run(*, arms=STUDIED, samples: int = 1000, budget: int = 6000, max_torque: float = MAX_TORQUE,
        perturbed: int = 24, variants: int = VARIANTS, seed: int = 0, progress: bool = False) -> dict:
    """:func:`study_arm` for every arm of ``arms``; the report the table and the verdict are made from."""
    import mujoco

    return {"acrobot_mj_version": __version__, "mujoco_version": mujoco.__version__, "samples": samples,
            "budget": budget, "max_torque": max_torque, "perturbed": perturbed, "seed": seed,
            "variants": variants, "levels": list(LEVELS),
            "bounds": [list(b) for b in SEARCH_BOUNDS], "turns": list(TURNS),
            "arms": [study_arm(a, samples=samples, budget=budget, max_torque=max_torque, perturbed=perturbed,
                               variants=variants, seed=seed, progress=progress) for a in arms]}


def write(report: dict, out_dir, *, video: bool = True) -> list:
    """Write ``claim3.json`` (the report, each planner's plan replaced by its file name), ``claim3.md`` (the
    tables), ``plans/<arm>.json`` (each fastest plan of the paper's method), ``plans/<arm>-trajopt.json`` (each
    planner's plan) and, with ``video``, ``<arm>.mp4`` of each arm's swing-up (the paper's method's fastest where
    it has one, else the planner's) into ``out_dir``, each atomically. Returns the paths written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plans, arms = {}, []
    for a in report["arms"]:
        p = a["planner"]
        if p.get("plan") is not None and not isinstance(p["plan"], str):
            plans[a["arm"]] = TrajectoryPlan.from_dict(p["plan"])
            p = {**p, "plan": f"plans/{a['arm']}-trajopt.json"}
        arms.append({**a, "planner": p})
    stored = {**report, "arms": arms}
    paths = [atomic_write(out / "claim3.json", lambda t: Path(t).write_text(json.dumps(stored, indent=1) + "\n")),
             atomic_write(out / "claim3.md", lambda t: Path(t).write_text(table(stored)))]
    for a in report["arms"]:  # the fastest plans, as files `simulate --plan` and `render --plan` take
        if a["fastest"]:
            paths.append(Plan.from_dict(a["fastest"]["plan"]).save(out / "plans" / f"{a['arm']}.json"))
    for name, plan in plans.items():  # `simulate --controller plan:FILE` takes them
        paths.append(plan.save(out / "plans" / f"{name}-trajopt.json"))
    if video:
        for a in report["arms"]:
            arm, f = ARMS[a["arm"]], a["fastest"]
            if f:
                c = PlannedController(arm, Plan.from_dict(f["plan"]))
                r = simulate(c, duration=whole_steps(math.ceil(f["switch_time"] + 2.0)))
                title = f"{a['arm']}: the paper's method, switch at {f['switch_time']:.2f} s"
            elif a["arm"] in plans:
                plan = plans[a["arm"]]
                r = simulate(plan.controller(), duration=whole_steps(math.ceil(plan.duration + 2.0)))
                title = f"{a['arm']}: trajectory optimization and TVLQR, switch at {plan.duration:.2f} s"
            else:
                continue
            paths.append(render_video(r.log, out / f"{a['arm']}.mp4", arm=arm, title=title).path)
    return paths
