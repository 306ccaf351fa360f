"""The figures of the robustness benchmark (:mod:`acrobot_mj.studies.robustness`): heatmaps of the success
fraction, controllers as rows, levels as columns.

``results`` is name -> :class:`acrobot_mj.studies.robustness.scores.BenchmarkResult` (its ``categories``, each
with ``curves``, ``score``, ``strict_score`` and ``runs``); ``categories`` the benchmark's category table,
:data:`acrobot_mj.studies.robustness.cases.CATEGORIES` (name -> ``label``, ``unit``, ``scoring``), whose order
is the order of the panels.
"""

from __future__ import annotations

import math

import numpy as np

from acrobot_mj.errors import ParameterError
from acrobot_mj.viz.figures import load_pyplot, save_figure
from acrobot_mj.viz.style import CONTROLLER_COLORS, controller_color

__all__ = ["heatmap_data", "robustness_figure", "model_figure"]

#: the quantities of the model category as the figures name them, with their units
_MODEL_AXIS = {"m1l1": "m1 l1 factor", "J1": "J1 factor", "m2l2": "m2 l2 factor", "m2": "m2 factor", "J2": "J2 factor",
               "b1": "b1 [N m s/rad]", "b2": "b2 [N m s/rad]", "c1": "c1 [N m]", "c2": "c2 [N m]"}


def heatmap_data(results: dict, category: str, *, variable: str | None = None,
                 strict: bool = False) -> tuple[list, list, np.ndarray]:
    """The success fractions the robustness heatmaps show: ``(controllers, columns, values)``, ``values`` of shape
    (controllers, columns) in [0, 1].

    The columns are the levels' values (a category with one curve, or the model category's ``variable``), or,
    for the model category without ``variable``, its varied quantities (:data:`MODEL_VARIABLES`), each with the
    fraction of its levels that succeed. With ``strict``, success is the box (13) instead of double_pendulum's
    tolerance.
    """
    key = "strict" if strict else "success"
    names = [n for n in results if category in results[n].categories]
    if not names:
        raise ParameterError(f"no results for category {category!r}")
    curves = [results[n].categories[category].curves for n in names]
    variables = list(curves[0])
    if variable is None and len(variables) > 1:
        return names, variables, np.array([[np.mean(c[v][key]) for v in variables] for c in curves])
    v = variables[0] if variable is None else variable
    if v not in curves[0]:
        raise ParameterError(f"no variable {v!r} in category {category!r}; it has {variables}")
    return names, list(curves[0][v]["values"]), np.array([c[v][key] for c in curves], dtype=float)


def _cell(value: float) -> str:
    """A success fraction as a cell's label: 0, 1, or two digits without the leading zero (.35)."""
    return f"{value:.2g}" if value in (0.0, 1.0) else f"{value:.2f}".lstrip("0").rstrip("0")


def _heatmap(ax, names, columns, values, *, scores=None, xlabel: str, ticks: int = 6, annotate: bool = True,
             row_labels: bool = True):
    """Draw one heatmap panel (controllers as rows) on ``ax``; returns the image. With ``row_labels``, each row
    starts with the controller's name and colour (:func:`acrobot_mj.viz.style.controller_color`); it ends with
    its ``scores`` entry."""
    from matplotlib.transforms import ScaledTranslation

    rows, cols = values.shape
    image = ax.imshow(values, cmap="viridis", vmin=0.0, vmax=1.0, aspect="auto", interpolation="nearest")
    if annotate and cols <= 25:
        size = 8 if cols <= 12 else 7
        for (i, j), v in np.ndenumerate(values):
            ax.text(j, i, _cell(v), ha="center", va="center", fontsize=size, color="k" if v > 0.6 else "w")
    others = [n for n in names if n.split(":", 1)[0] not in CONTROLLER_COLORS]
    across = ax.get_yaxis_transform()  # x in axes fractions, y in rows
    swatch = across + ScaledTranslation(-8 / 72, 0, ax.figure.dpi_scale_trans)  # 8 pt left of the axes
    for i, name in enumerate(names):
        if row_labels:
            ax.plot([0], [i], "s", ms=9, color=controller_color(name, others=others), transform=swatch,
                    clip_on=False)
        if scores is not None:
            ax.text(1.008, i, f"{scores[i]:.2f}", transform=across, va="center", fontsize=8)
    if scores is not None:
        ax.text(1.008, rows - 0.45, "score", transform=across, va="top", fontsize=8, style="italic")
    ax.set_yticks(range(rows), names if row_labels else [], fontsize=8)
    ax.tick_params(axis="y", pad=17, length=0)
    if all(isinstance(c, str) for c in columns):
        ax.set_xticks(range(cols), columns, fontsize=8)
    else:
        step = max(1, round((cols - 1) / (ticks - 1)))
        at = list(range(0, cols, step))
        ax.set_xticks(at, [f"{round(columns[k], 3):g}" for k in at], fontsize=8)
    ax.set_xlabel(xlabel, fontsize=9)
    ax.set_xticks(np.arange(-0.5, cols, 1), minor=True)
    ax.set_yticks(np.arange(-0.5, rows, 1), minor=True)
    ax.grid(which="minor", color="w", lw=0.6 if cols <= 60 else 0.0)
    ax.tick_params(which="minor", length=0)
    return image


def _category_title(results, category: str, cat) -> str:
    first = next(r for r in results.values() if category in r.categories)
    runs = first.categories[category].runs
    if category == "perturbation":
        return f"{cat.label}: {runs} random pulse profiles, one run each"
    if category == "model":
        return f"{cat.label}: fraction of each quantity's levels that succeed ({runs} runs)"
    per = runs // len(first.categories[category].curves[""]["values"])
    rule = f", {per} runs per level; a level passes when more than half succeed" if cat.scoring == "majority" else ""
    return f"{cat.label}{rule}"


#: the x label of the model category's panel in :func:`robustness_figure`
_MODEL_XLABEL = "varied quantity of the simulated arm (m1 l1, J1, m2 l2, m2, J2 x 0.75 ... 1.25; damping b, friction c from 0)"


def robustness_figure(results: dict, path, *, categories: dict, strict: bool = False):
    """All categories in one figure: a heatmap per category, controllers as rows, levels as columns, success
    fraction as colour and as the cell's number, each row's category score at its end; one panel per category of
    ``categories`` that ``results`` holds, in its order. The format is the suffix of ``path`` (png, pdf or svg)."""
    plt = load_pyplot()
    cats = [c for c in categories if any(c in r.categories for r in results.values())]
    if not cats:
        raise ParameterError("no results to draw")
    height = [0.42 * len(results) + 1.1] * len(cats)
    fig, axes = plt.subplots(len(cats), 1, figsize=(11, sum(height) + 0.6), squeeze=False, layout="constrained",
                             gridspec_kw={"height_ratios": height})
    image = None
    for ax, c in zip(axes[:, 0], cats):
        names, columns, values = heatmap_data(results, c, strict=strict)
        scores = [results[n].categories[c].strict_score if strict else results[n].categories[c].score for n in names]
        cat = categories[c]
        xlabel = _MODEL_XLABEL if c == "model" else ("profile" if c == "perturbation" else cat.unit)
        image = _heatmap(ax, names, columns, values, scores=scores, xlabel=xlabel)
        ax.set_title(_category_title(results, c, cat), fontsize=10, loc="left")
    tol = "inside the box (13)" if strict else "final state within (0.35 rad, 0.35 rad, 1 rad/s, 1 rad/s) of upright"
    fig.suptitle(f"Robustness (double_pendulum leaderboard v2 categories): success = {tol}", fontsize=11)
    fig.colorbar(image, ax=axes[:, 0].tolist(), label="success fraction", shrink=min(1.0, 4.0 / sum(height)),
                 pad=0.05, aspect=30)
    return save_figure(fig, path)


def model_figure(results: dict, path, *, strict: bool = False):
    """The model category in detail: one heatmap per varied quantity, controllers as rows, its levels as columns.
    The format is the suffix of ``path`` (png, pdf or svg)."""
    plt = load_pyplot()
    names, variables, _ = heatmap_data(results, "model", strict=strict)
    ncol = 3
    nrow = math.ceil(len(variables) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(17, nrow * (0.42 * len(names) + 1.3) + 0.6), squeeze=False,
                             layout="constrained")
    image = None
    for k, (ax, var) in enumerate(zip(axes.ravel(), variables)):
        n, columns, values = heatmap_data(results, "model", variable=var, strict=strict)
        image = _heatmap(ax, n, columns, values, xlabel=_MODEL_AXIS.get(var, var), ticks=5, annotate=False,
                         row_labels=k % ncol == 0)
        ax.set_title(var, fontsize=10, loc="left")
    for ax in axes.ravel()[len(variables):]:
        ax.axis("off")
    tol = "inside the box (13)" if strict else "final state within (0.35, 0.35, 1, 1) of upright"
    fig.suptitle(f"Robustness to model error: one run per level, success (yellow) = {tol}", fontsize=11)
    fig.colorbar(image, ax=axes.ravel().tolist(), label="success", shrink=0.6, pad=0.02, aspect=30)
    return save_figure(fig, path)
