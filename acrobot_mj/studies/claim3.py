"""The paper's claim (3), measured: its trajectory-planning swing-up on arms with more links and passive joints.

For each arm studied (the paper's Acrobot as the reference row, the Pendubot, both built-in three-link arms and
the four-link arm with two passive joints), the paper's method (:class:`~acrobot_mj.controllers.planned.PlannedController`:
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

"Balance" is :attr:`~acrobot_mj.sim.result.Summary.balanced` ``settle`` seconds after the switch.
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
from acrobot_mj.studies.search import SEARCH_BOUNDS, TURNS, whole_steps
from acrobot_mj.studies.search.verification import random_plans
from acrobot_mj import __version__
from acrobot_mj.files import atomic_write
from acrobot_mj.sim.runner import simulate
from acrobot_mj.viz.video import render_video

__all__ = ["STUDIED", "MAX_TORQUE", "study_arm", "run", "table", "write"]

#: torque limit per motor for the fastest swing-up [N m]
MAX_TORQUE = search.DEFAULT_MAX_TORQUE
SETTLE = 4.0  #: seconds after the switch at which "balanced" is judged [s]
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
              perturbed: int = 24, mujoco_cap: int = 200, horizon: float = search.HORIZON, seed: int = 0,
              progress: bool = False) -> dict:
    """The figures of the module docstring for the built-in arm ``name``; reproducible with ``seed``."""
    if name not in ARMS:
        raise ParameterError(f"unknown arm {name!r}; built-in: {', '.join(ARMS)}")
    arm = ARMS[name]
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
    return "\n".join(rows) + "\n"


def run(*, arms=STUDIED, samples: int = 1000, budget: int = 6000, max_torque: float = MAX_TORQUE,
        perturbed: int = 24, seed: int = 0, progress: bool = False) -> dict:
    """:func:`study_arm` for every arm of ``arms``; the report the table and the verdict are made from."""
    import mujoco

    return {"acrobot_mj_version": __version__, "mujoco_version": mujoco.__version__, "samples": samples,
            "budget": budget, "max_torque": max_torque, "perturbed": perturbed, "seed": seed,
            "bounds": [list(b) for b in SEARCH_BOUNDS], "turns": list(TURNS),
            "arms": [study_arm(a, samples=samples, budget=budget, max_torque=max_torque, perturbed=perturbed,
                               seed=seed, progress=progress) for a in arms]}


def write(report: dict, out_dir, *, video: bool = True) -> list:
    """Write ``claim3.json``, ``claim3.md`` (the table), ``plans/<arm>.json`` (each fastest plan) and, with
    ``video``, ``<arm>.mp4`` of each fastest swing-up into ``out_dir``, each atomically. Returns the paths
    written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [atomic_write(out / "claim3.json", lambda t: Path(t).write_text(json.dumps(report, indent=1) + "\n")),
             atomic_write(out / "claim3.md", lambda t: Path(t).write_text(table(report)))]
    for a in report["arms"]:  # the fastest plans, as files `simulate --plan` and `render --plan` take
        if a["fastest"]:
            paths.append(Plan.from_dict(a["fastest"]["plan"]).save(out / "plans" / f"{a['arm']}.json"))
    if video:
        for a in report["arms"]:
            f = a["fastest"]
            if not f:
                continue
            arm = ARMS[a["arm"]]
            c = PlannedController(arm, Plan.from_dict(f["plan"]))
            r = simulate(c, duration=whole_steps(math.ceil(f["switch_time"] + 2.0)))
            title = f"{a['arm']}: the paper's method, switch at {f['switch_time']:.2f} s"
            paths.append(render_video(r.log, out / f"{a['arm']}.mp4", arm=arm, title=title).path)
    return paths
