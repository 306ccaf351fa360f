"""Maps of the search: a grid over two of (p1, p2, p3) of one active joint, the other parameters from a base plan,
evaluated, written as a CSV (one row per candidate) and a heatmap (:func:`acrobot_mj.viz.search_figures.map_figure`).
The paper's map over (p2, p3) at fixed p1 is this map of its elbow."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from acrobot_mj.arm.builtin import arm_from
from acrobot_mj.errors import ParameterError
from acrobot_mj.studies.parallel import Engine
import acrobot_mj.studies.search.evaluator as evaluator
from acrobot_mj.studies.search.common import (HORIZON, MARGIN_THRESHOLD, MAX_GRID, PARAMS, STATUS, paper_candidates,
                                              write_csv)
from acrobot_mj.viz.figures import figure_file
from acrobot_mj.viz.search_figures import map_figure

__all__ = ["map_grid", "paper_base", "paper_grid", "run_map", "map_paths", "PAPER_MARKS", "PAPER_CSV_COLUMNS"]

#: the paper's two choices, marked on its map: (23) and (26), as (p2 [rad/s], p3 [1/s]) at p1 = 0.5
PAPER_MARKS = {"(23)": (4.0, 8.0), "(26)": (9.0, 5.0)}
#: the columns of the paper's map CSV
PAPER_CSV_COLUMNS = ("p1", "p2", "p3", "status", "switched", "switch_time", "peak_torque", "margin")


def map_grid(arm, base, joint: int, x: str, y: str, xs, ys) -> np.ndarray:
    """Candidates (len(xs) * len(ys), nu, 4): the plan ``base`` ((nu, 4) rows) with parameters ``x`` and ``y``
    (two of p1, p2, p3) of ``joint`` (1-based, an active joint) set to the grid, ``y`` varying fastest."""
    arm = arm_from(arm)
    base = evaluator.check_plans(arm, base)[0]
    if joint - 1 not in arm.active:
        raise ParameterError(f"joint {joint} is not an active joint of {arm.name!r}; active joints:"
                             f" {[j + 1 for j in arm.active]}")
    if x not in PARAMS or y not in PARAMS or x == y:
        raise ParameterError(f"the map's two parameters must be two different ones of {', '.join(PARAMS)}, got"
                             f" {x!r} and {y!r}")
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    if xs.size * ys.size > MAX_GRID:
        raise ParameterError(f"the grid has {xs.size} x {ys.size} = {xs.size * ys.size} candidates; at most"
                             f" {MAX_GRID} are allowed (use a smaller N in A:B:N)")
    a = arm.active.index(joint - 1)
    c = np.repeat(base[None], xs.size * ys.size, axis=0)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    c[:, a, PARAMS.index(x)] = X.reshape(-1)
    c[:, a, PARAMS.index(y)] = Y.reshape(-1)
    return evaluator.check_plans(arm, c)


def paper_base(p1: float, p2s, p3s) -> np.ndarray:
    """The base plan (1, 4) of the paper's map over the (p2, p3) grid at fixed p1 (its elbow, end turns -1), the
    grid's size checked first (nothing of it allocated); else ParameterError."""
    p1 = float(p1)
    if not (math.isfinite(p1) and 0.0 < p1 < 1.0):
        raise ParameterError(f"p1 must lie in the open interval (0, 1), got {p1!r}")
    p2s, p3s = np.asarray(p2s, float), np.asarray(p3s, float)
    if p2s.size * p3s.size > MAX_GRID:
        raise ParameterError(f"the grid has {p2s.size} x {p3s.size} = {p2s.size * p3s.size} candidates; at most"
                             f" {MAX_GRID} are allowed (use a smaller N in --p2 A:B:N or M in --p3 C:D:M)")
    return paper_candidates([p1, 1.0, 1.0])[0]


def paper_grid(p1: float, p2s, p3s) -> np.ndarray:
    """The paper's map: plans (len(p2s) * len(p3s), 1, 4) of its elbow over the (p2, p3) grid at fixed p1, end
    turns -1, p3 varying fastest."""
    return map_grid("paper", paper_base(p1, p2s, p3s), 2, "p2", "p3", p2s, p3s)


def map_paths(p1: float, out_dir, *, fmt: str = "png"):
    """The CSV and the figure (format ``fmt``: png, pdf or svg) of the paper's map at ``p1`` in ``out_dir``."""
    stem = Path(out_dir) / f"search_map_p1_{float(p1):g}"
    return stem.with_name(stem.name + ".csv"), figure_file(stem, fmt)


def run_map(arm, base, joint: int, x: str, y: str, xs, ys, *, csv_path, png_path, progress: bool = False,
            threshold: float = MARGIN_THRESHOLD, horizon: float = HORIZON, paper: bool = False, jobs: int = 1,
            scheduler: str | None = None, timestep: float = 1e-3, control_period: float | None = None) -> dict:
    """Evaluate the grid of :func:`map_grid`, write its CSV (one row per candidate) and heatmap (the format of
    ``png_path``'s suffix). ``paper``: the paper's map (its elbow, its columns p1, p2, p3, ..., peak_torque, the
    (23) and (26) marks and rows). ``jobs``, ``scheduler``: where its chunks are evaluated
    (:class:`~acrobot_mj.studies.parallel.Engine`). ``timestep``, ``control_period`` [s]: the evaluator's clock
    (:func:`~acrobot_mj.studies.search.evaluator.evaluate`).

    Returns dict with the paths, ``evaluated``, ``grid``, ``switched``, ``interrupted`` and ``fastest`` (the row
    with the smallest switch time and margin >= threshold, or None), ``timestep`` and ``control_period``; the
    paper's map also ``p1`` and ``paper`` (the
    rows of (23) and (26) evaluated on their own), any other ``arm``, ``joint``, ``x``, ``y`` and ``base``.
    """
    arm = arm_from(arm)
    c = map_grid(arm, base, joint, x, y, xs, ys)
    base = evaluator.check_plans(arm, base)[0]
    clock = {"timestep": timestep, "control_period": control_period}
    with Engine(jobs=jobs, scheduler=scheduler) as engine:
        ev, interrupted = evaluator.evaluate_chunked(arm, c, progress=progress, desc="search map", horizon=horizon,
                                                     engine=engine, **clock)
    a = arm.active.index(joint - 1)
    if paper:
        rows = [ev.row(i, flat=True) for i in range(len(ev))]
        columns = PAPER_CSV_COLUMNS
    else:
        rows = []
        for i in range(len(ev)):
            r = ev.row(i)
            rows.append({x: float(ev.plans[i, a, PARAMS.index(x)]), y: float(ev.plans[i, a, PARAMS.index(y)]),
                         "status": r["status"], "switched": r["switched"], "switch_time": r["switch_time"],
                         "margin": r["margin"],
                         **{f"peak_torque{j + 1}": p for j, p in zip(arm.active, r["peak_torque"])}})
        columns = [x, y, "status", "switched", "switch_time", "margin"] + [f"peak_torque{j + 1}" for j in arm.active]
    csv_file = write_csv(csv_path, rows, columns)
    fixed = ", ".join(f"{p} = {base[a, PARAMS.index(p)]:g}" for p in PARAMS if p not in (x, y))
    rk4 = f"RK4 {1e3 * timestep:g} ms" + ("" if control_period is None else
                                            f", torque held {1e3 * control_period:g} ms")
    title = (f"Swing-up (16) + switch (13) over ({x}, {y}) at {fixed}, MuJoCo-equivalent {rk4}" if paper else
             f"{arm.name}: switch (13) over ({x}, {y}) of joint {joint}, {fixed}, other joints as the base plan;"
             f" {rk4}")
    png = map_figure(ev.status == STATUS.index("failed"), ev.status == STATUS.index("diverged"), ev.switch_time,
                     np.where(ev.switched, ev.peak_torque.max(axis=1) if len(ev) else np.empty(0), np.nan), ev.margin,
                     xs, ys, png_path, threshold=threshold, marks=PAPER_MARKS if paper else {}, axes=(x, y),
                     title=title, torque_label="peak torque up to the switch [N m]" if paper
                     else "largest motor peak torque up to the switch [N m]")
    good = np.flatnonzero(ev.switched & (ev.margin >= threshold))
    fastest = rows[int(good[np.argmin(ev.switch_time[good])])] if good.size else None
    rep = {"png": str(png), "csv": str(csv_file), "grid": [len(xs), len(ys)], "evaluated": len(ev),
           "switched": int(ev.switched.sum()), "interrupted": interrupted, "threshold": threshold, "fastest": fastest}
    rep |= clock
    if paper:
        marks = evaluator.evaluate(arm, paper_candidates([[0.5, 4.0, 8.0], [0.5, 9.0, 5.0]]), horizon=horizon, **clock)
        return {"png": rep["png"], "csv": rep["csv"], "p1": float(base[a, 0])} | {k: rep[k] for k in rep if k not in (
            "png", "csv")} | {"paper": {"(23)": marks.row(0, flat=True), "(26)": marks.row(1, flat=True)}}
    return {"arm": arm.name, "joint": joint, "x": x, "y": y, "base": [[float(v) for v in r] for r in base]} | rep
