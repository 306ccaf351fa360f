"""Figures like the paper's Fig. 2, 4, 5 and 6, drawn with matplotlib (Agg, no display needed), and what every
figure of the package shares: the file formats, one legend per figure, angles as multiples of pi or as the
distance to the upright.

Each figure function takes results (a :class:`~acrobot_mj.sim.runner.SimLog`, a trajectory) and a path, writes one
file atomically in the format its suffix names (:data:`FORMATS`) and returns the path.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from acrobot_mj.arm import paper_model
from acrobot_mj.arm.params import PAPER, AcrobotParams
from acrobot_mj.controllers.base import wrap_angle
from acrobot_mj.errors import ParameterError
from acrobot_mj.files import atomic_write
from acrobot_mj.controllers.trajectory import Trajectory
from acrobot_mj.viz.style import FIGURE_FORMATS as FORMATS, REFERENCE_GREY

if TYPE_CHECKING:  # pragma: no cover
    from acrobot_mj.sim.runner import SimLog

__all__ = ["FORMATS", "DEFAULT_FORMAT", "check_format", "figure_file", "upright_distance", "pi_axis",
           "figure_legend", "planned_trajectory_figure", "response_figure", "endpoint_figure"]

DPI = 120
DEFAULT_FORMAT = FORMATS[0]


def check_format(fmt: str) -> str:
    """``fmt`` if it is one of :data:`FORMATS`, else ParameterError naming the allowed ones."""
    if fmt not in FORMATS:
        raise ParameterError(f"unknown figure format {fmt!r}; allowed: {', '.join(FORMATS)}")
    return fmt


def figure_file(stem, fmt: str = DEFAULT_FORMAT) -> Path:
    """The file of figure ``stem`` (a path without suffix) in format ``fmt``: ``a/b_0.5`` -> ``a/b_0.5.svg``."""
    stem = Path(stem)
    return stem.with_name(f"{stem.name}.{check_format(fmt)}")


def load_pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    plt.rcParams["svg.fonttype"] = "none"  # text stays text in SVG
    plt.rcParams["pdf.fonttype"] = 42  # TrueType fonts in PDF (editable, accepted by publishers)
    return plt


def save_figure(fig, path) -> Path:
    """Write ``fig`` atomically in the format of the suffix of ``path`` (one of :data:`FORMATS`)."""
    plt = load_pyplot()
    fmt = check_format(Path(path).suffix.lstrip(".").lower())

    def write(tmp: Path) -> None:
        meta = {"png": {"Software": None}, "pdf": {"CreationDate": None}, "svg": {"Date": None}}[fmt]
        fig.savefig(tmp, dpi=DPI, format=fmt, bbox_inches="tight", metadata=meta)

    try:
        return atomic_write(path, write)
    finally:
        plt.close(fig)


def upright_distance(t, q) -> tuple[np.ndarray, np.ndarray]:
    """Angles ``q`` [rad] at samples ``t`` as the signed distance to the nearest upright (q = 2 n pi), in
    (-pi, pi], ready to plot: ``(t, d)`` with a NaN inserted into both wherever the wrapped angle jumps by more
    than pi between two samples, so that the plotted line breaks there instead of crossing the axes."""
    d = -wrap_angle(-np.asarray(q, float))  # wrap_angle is [-pi, pi); negated twice, (-pi, pi]
    at = np.flatnonzero(np.abs(np.diff(d)) > math.pi) + 1
    return np.insert(np.asarray(t, float), at, np.nan), np.insert(d, at, np.nan)


def pi_axis(axis, *, step: float = 1.0) -> None:
    """Ticks of a matplotlib axis (``ax.yaxis``) at multiples of ``step`` pi (1 or 0.5), labelled as such."""
    from matplotlib.ticker import FuncFormatter, MultipleLocator

    def label(v, _pos):
        halves = round(2 * v / math.pi)
        sign = "-" if halves < 0 else ""
        whole, half = divmod(abs(halves), 2)
        if half:
            return rf"${sign}{'' if abs(halves) == 1 else abs(halves)}\pi/2$"
        return "0" if whole == 0 else rf"${sign}{'' if whole == 1 else whole}\pi$"

    axis.set_major_locator(MultipleLocator(step * math.pi))
    axis.set_major_formatter(FuncFormatter(label))


def figure_legend(fig, axes, *, ncol: int | None = None, where: str = "below") -> None:
    """One legend for the whole figure, outside the axes (below them, or ``"right"``), with each label once,
    in the order of first appearance over ``axes``."""
    seen: dict = {}
    for ax in np.ravel(axes):
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if not lab.startswith("_"):
                seen.setdefault(lab, h)
    if not seen:
        return
    if where == "right":
        fig.legend(seen.values(), seen.keys(), loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=9,
                   frameon=False)
    else:
        n = ncol or min(len(seen), 4)
        fig.legend(seen.values(), seen.keys(), loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=n, fontsize=9,
                   frameon=False)


def planned_trajectory_figure(trajectories: dict[str, Trajectory], path, *, t_end: float = 3.0) -> Path:
    """Fig. 2: planned angle (a) and angular velocity (b) of the active link for each labelled trajectory."""
    plt = load_pyplot()
    t = np.linspace(0.0, t_end, 1501)
    fig, (ax_q, ax_v) = plt.subplots(1, 2, figsize=(10, 3.6))
    for label, tr in trajectories.items():
        q, qd, _ = tr.evaluate(t)
        ax_q.plot(t, q, label=label)
        ax_v.plot(t, qd, label=label)
    ax_q.axhline(next(iter(trajectories.values())).q2e, color=REFERENCE_GREY, lw=0.8, ls=":",
                 label=r"end angle $q_{2e}$")
    ax_q.set(xlabel="t [s]", ylabel=r"$\bar q_2$ [rad]", title="(a) planned angle")
    pi_axis(ax_q.yaxis, step=0.5)
    ax_v.set(xlabel="t [s]", ylabel=r"$\dot{\bar q}_2$ [rad/s]", title="(b) planned angular velocity")
    for ax in (ax_q, ax_v):
        ax.grid(alpha=0.3)
    fig.suptitle("Fig. 2  Planned trajectory (9)-(10), self-consistent reading")
    fig.tight_layout()
    figure_legend(fig, (ax_q, ax_v))
    return save_figure(fig, path)


def response_figure(log: SimLog, path, *, title: str, switch_time: float | None = None) -> Path:
    """Fig. 4 / Fig. 5: angles (a) [rad, ticks at multiples of pi], angular velocities (b) and torque (c) of a
    closed-loop run (q = 0 upright)."""
    plt = load_pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 8.5), sharex=True)
    t = log.t
    axes[0].plot(t, log.z[:, 0], label=r"$q_1$, $\dot q_1$ (passive link)")
    axes[0].plot(t, log.z[:, 1], label=r"$q_2$, $\dot q_2$ (active link)")
    if np.all(np.isfinite(log.ref[:, 0, 0])):
        tracking = log.phase == 0
        axes[0].plot(t[tracking], log.ref[tracking, 0, 0], "--", color=REFERENCE_GREY, lw=1,
                     label=r"$\bar q_2$ (planned)")
    axes[0].set(ylabel="angle [rad]", title="(a) angle")
    pi_axis(axes[0].yaxis)
    axes[1].plot(t, log.z[:, 2])
    axes[1].plot(t, log.z[:, 3])
    axes[1].set(ylabel="angular velocity [rad/s]", title="(b) angular velocity")
    axes[2].plot(t, log.tau[:, 0], color="C3", label=r"$\tau_2$ (elbow torque)")
    axes[2].set(ylabel="torque [N m]", xlabel="t [s]", title="(c) torque")
    for ax in axes:
        if switch_time is not None:
            ax.axvline(switch_time, color="k", lw=0.8, ls=":", label=f"switch to (19) at {switch_time:.3f} s")
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    figure_legend(fig, axes, ncol=2)
    return save_figure(fig, path)


def endpoint_figure(log: SimLog, path, *, params: AcrobotParams = PAPER, title: str = "Fig. 6  Endpoint trajectory",
                    switch_time: float | None = None) -> Path:
    """Fig. 6: the path of the end of link 2 in the vertical plane [m], with the arm drawn at start and end."""
    plt = load_pyplot()
    tip = paper_model.tip_position(log.z[:, :2], params)
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(tip[:, 0], tip[:, 1], color="C0", lw=1, label="endpoint path")
    if switch_time is not None:
        k = int(np.searchsorted(log.t, switch_time))
        ax.plot(*tip[k], "o", color="C3", label=f"switch at {switch_time:.2f} s")
    for idx, label in ((0, "start, hanging at rest"), (-1, "end")):
        q1, q2 = log.z[idx, :2]
        elbow = (params.L1 * np.sin(q1), params.L1 * np.cos(q1))
        ax.plot([0, elbow[0], tip[idx, 0]], [0, elbow[1], tip[idx, 1]], "-", lw=3, alpha=0.6,
                color="0.3" if idx == 0 else "C2", label=f"arm at {label}")
    r = params.L1 + params.L2
    ax.set(xlim=(-1.1 * r, 1.1 * r), ylim=(-1.1 * r, 1.1 * r), xlabel="x [m]", ylabel="z [m]", title=title,
           aspect="equal")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    figure_legend(fig, [ax], ncol=2)
    return save_figure(fig, path)
