"""The search's figures: the heatmaps of a map over two plan parameters, and the Pareto front of switch time
against peak torque (:mod:`acrobot_mj.studies.search`)."""

from __future__ import annotations

import numpy as np

from acrobot_mj.viz.figures import figure_legend, load_pyplot, save_figure
from acrobot_mj.viz.style import controller_color

__all__ = ["map_figure", "pareto_figure"]

_UNITS = {"p1": r"$p_1$ [-]", "p2": r"$p_2$ [rad/s]", "p3": r"$p_3$ [1/s]"}


def map_figure(failed, diverged, switch_time, peak_torque, margin, xs, ys, path, *, threshold: float, marks=None,
               axes=("p2", "p3"), title: str, torque_label: str = "peak torque up to the switch [N m]"):
    """Heatmaps of the switch time [s] (left) and the peak torque [N m] (right) over the grid ``xs`` x ``ys``.

    ``failed``, ``diverged`` (masks), ``switch_time``, ``peak_torque`` (NaN where not switched), ``margin``: shape
    (m,), the grid's candidates in order, ``ys`` varying fastest (possibly only its first m, after Ctrl-C: the rest
    stays white). Failures are grey and diverged candidates black in both panels; fragile cells (|margin| <
    threshold) are dotted red; ``marks`` maps a label to a point (x, y) ((23) white, others gold). ``axes`` names
    the two gridded parameters (any two of p1, p2, p3). Writes the figure atomically in the format of the suffix
    of ``path`` (png, pdf or svg) and returns its path.
    """
    from matplotlib.colors import ListedColormap, LogNorm

    plt = load_pyplot()
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    shape, full = (xs.size, ys.size), xs.size * ys.size
    m = len(margin)

    def grid_of(values):
        out = np.full(full, np.nan)
        out[:m] = values
        return out.reshape(shape).T  # rows y, columns x

    is_failed, is_diverged = grid_of(np.asarray(failed, float)) == 1.0, grid_of(np.asarray(diverged, float)) == 1.0
    margin = grid_of(margin)

    def edges(v):
        if v.size == 1:
            return np.array([v[0] - 0.5, v[0] + 0.5])
        mid = 0.5 * (v[1:] + v[:-1])
        return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])

    X, Y = edges(xs), edges(ys)
    GX, GY = np.meshgrid(xs, ys)
    fragile = np.isfinite(margin) & (np.abs(margin) < threshold)
    marks = {} if marks is None else marks
    fig, panels_ = plt.subplots(1, 2, figsize=(15, 6.2), sharey=True)
    panels = ((grid_of(switch_time), "viridis", None, "switch time [s]"),
              (grid_of(peak_torque), "magma_r", "log", torque_label))
    for ax, (values, cmap, scale, label) in zip(panels_, panels):
        ax.pcolormesh(X, Y, np.where(is_failed, 1.0, np.nan), cmap=ListedColormap(["0.85"]), vmin=0, vmax=1)
        ax.pcolormesh(X, Y, np.where(is_diverged, 1.0, np.nan), cmap=ListedColormap(["k"]), vmin=0, vmax=1)
        norm = None
        if scale == "log" and np.isfinite(values).any():
            norm = LogNorm(vmin=max(1.0, np.nanmin(values)), vmax=max(2.0, np.nanmax(values)))
        mesh = ax.pcolormesh(X, Y, values, cmap=cmap, norm=norm)
        fig.colorbar(mesh, ax=ax, label=label, pad=0.02)
        if fragile.any():
            ax.plot(GX[fragile], GY[fragile], ".", ms=2, color="r", alpha=0.6,
                    label=f"fragile: |margin| < {threshold:g}")
        for (name, (mx, my)), style in zip(marks.items(), ("X", "*", "P", "D")):
            inside = X[0] <= mx <= X[-1] and Y[0] <= my <= Y[-1]
            ax.plot(mx, my, style, ms=14, mec="k", mfc="w" if name == "(23)" else "gold",
                    label=f"paper {name}: {axes[0]} = {mx:g}, {axes[1]} = {my:g}" + ("" if inside else " (outside the grid)"))
            if inside:
                ax.annotate(name, (mx, my), xytext=(7, 7), textcoords="offset points", fontsize=11, weight="bold")
        ax.plot([], [], "s", color="0.85", label="no switch within the horizon")
        if is_diverged.any():
            ax.plot([], [], "s", color="k", label="diverged")
        ax.set(xlabel=_UNITS[axes[0]], xlim=(X[0], X[-1]), ylim=(Y[0], Y[-1]), title=label)
    panels_[0].set_ylabel(_UNITS[axes[1]])
    done = "" if m == full else f"  [interrupted: {m} of {full} candidates evaluated]"
    fig.suptitle(title + done)
    fig.tight_layout()
    figure_legend(fig, panels_)
    return save_figure(fig, path)


def pareto_figure(switch_time, peak_torque, front: list, best: dict | None, paper26, path, *, max_torque: float,
                  threshold: float):
    """Switch time [s] against peak torque [N m]: every robust success (``switch_time``, ``peak_torque``: (m,),
    the evaluated candidates that switched with margin >= threshold), the verified Pareto front (``front``: rows
    with ``switch_time``, ``peak_torque``, ``agrees``), the best verified candidate (a row with p1, p2, p3, or
    None) and the paper's (26) (``paper26``: its switch time [s] and peak torque [N m]). Writes the figure
    atomically in the format of the suffix of ``path`` (png, pdf or svg) and returns its path."""
    plt = load_pyplot()
    fig, ax = plt.subplots(figsize=(8, 5.5))
    ax.scatter(switch_time, peak_torque, s=3, color="0.7", alpha=0.5,
               label=f"evaluated, switched, margin >= {threshold:g} ({len(switch_time)})")
    if front:
        ax.step([r["switch_time"] for r in front], [r["peak_torque"] for r in front], where="post", color="0.2", lw=1)
        for agreed, style, lab in ((True, "o", "Pareto front, confirmed in MuJoCo"),
                                   (False, "x", "Pareto front, not confirmed")):
            sel = [r for r in front if r["agrees"] == agreed]
            if sel:
                ax.plot([r["switch_time"] for r in sel], [r["peak_torque"] for r in sel], style, color="0.2",
                        label=lab)
    if best:
        ax.plot(best["switch_time"], best["peak_torque"], "D", ms=9, color=controller_color("search-best"), mec="k",
                label=f"best verified: p = ({best['p1']:.3f}, {best['p2']:.3f}, {best['p3']:.3f})")
    ax.plot(paper26[0], paper26[1], "*", ms=15, color=controller_color("paper"), mec="k", label="paper (26)")
    ax.axhline(max_torque, color="k", ls=":", lw=1, label=f"torque limit {max_torque:g} N m")
    ax.set(xlabel="switch time [s]", ylabel="peak torque up to the switch [N m]", yscale="log",
           title="Pareto front: switch time vs peak torque")
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    figure_legend(fig, [ax], ncol=2)
    return save_figure(fig, path)
