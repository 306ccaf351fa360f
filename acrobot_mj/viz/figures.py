"""Figures like the paper's Fig. 2, 4, 5 and 6, drawn with matplotlib (Agg, no display needed).

Each function takes results (a :class:`~acrobot_mj.sim.runner.SimLog`, a trajectory) and a path, writes one PNG
atomically and returns the path.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from acrobot_mj.arm import paper_model as dynamics
from acrobot_mj.arm.params import PAPER, AcrobotParams
from acrobot_mj.sim.runner import SimLog, atomic_write
from acrobot_mj.controllers.trajectory import Trajectory

__all__ = ["planned_trajectory_figure", "response_figure", "endpoint_figure"]

DPI = 120


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path) -> Path:
    plt = _plt()

    def write(tmp: Path) -> None:
        fig.savefig(tmp, dpi=DPI, format="png", bbox_inches="tight")

    try:
        return atomic_write(path, write)
    finally:
        plt.close(fig)


def planned_trajectory_figure(trajectories: dict[str, Trajectory], path, *, t_end: float = 3.0) -> Path:
    """Fig. 2: planned angle (a) and angular velocity (b) of the active link for each labelled trajectory."""
    plt = _plt()
    t = np.linspace(0.0, t_end, 1501)
    fig, (ax_q, ax_v) = plt.subplots(1, 2, figsize=(10, 3.6))
    for label, tr in trajectories.items():
        q, qd, _ = tr.evaluate(t)
        ax_q.plot(t, q, label=label)
        ax_v.plot(t, qd, label=label)
    ax_q.axhline(next(iter(trajectories.values())).q2e, color="0.6", lw=0.8, ls=":")
    ax_q.set(xlabel="t [s]", ylabel=r"$\bar q_2$ [rad]", title="(a) planned angle")
    ax_v.set(xlabel="t [s]", ylabel=r"$\dot{\bar q}_2$ [rad/s]", title="(b) planned angular velocity")
    for ax in (ax_q, ax_v):
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle("Fig. 2  Planned trajectory (9)-(10), self-consistent reading")
    return _save(fig, path)


def response_figure(log: SimLog, path, *, title: str, switch_time: float | None = None) -> Path:
    """Fig. 4 / Fig. 5: angles (a), angular velocities (b) and torque (c) of a closed-loop run."""
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(8, 8.5), sharex=True)
    t = log.t
    axes[0].plot(t, log.z[:, 0], label=r"$q_1$")
    axes[0].plot(t, log.z[:, 1], label=r"$q_2$")
    if np.all(np.isfinite(log.ref[:, 0])):
        tracking = log.phase == 0
        axes[0].plot(t[tracking], log.ref[tracking, 0], "--", color="0.4", lw=1, label=r"$\bar q_2$ (planned)")
    axes[0].set(ylabel="angle [rad]", title="(a) angle")
    axes[1].plot(t, log.z[:, 2], label=r"$\dot q_1$")
    axes[1].plot(t, log.z[:, 3], label=r"$\dot q_2$")
    axes[1].set(ylabel="angular velocity [rad/s]", title="(b) angular velocity")
    axes[2].plot(t, log.tau, color="C3", label=r"$\tau_2$")
    axes[2].set(ylabel="torque [N m]", xlabel="t [s]", title="(c) torque")
    for ax in axes:
        if switch_time is not None:
            ax.axvline(switch_time, color="k", lw=0.8, ls=":", label=f"switch {switch_time:.3f} s")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(title)
    return _save(fig, path)


def endpoint_figure(log: SimLog, path, *, params: AcrobotParams = PAPER, title: str = "Fig. 6  Endpoint trajectory",
                    switch_time: float | None = None) -> Path:
    """Fig. 6: the path of the end of link 2 in the vertical plane, with the arm drawn at start and end."""
    plt = _plt()
    tip = dynamics.tip_position(log.z[:, :2], params)
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(tip[:, 0], tip[:, 1], color="C0", lw=1, label="endpoint path")
    if switch_time is not None:
        k = int(np.searchsorted(log.t, switch_time))
        ax.plot(*tip[k], "o", color="C3", label=f"switch at {switch_time:.2f} s")
    for idx, style, label in ((0, "-", "start (DIP)"), (-1, "-", "end")):
        q1, q2 = log.z[idx, :2]
        elbow = (params.L1 * np.sin(q1), params.L1 * np.cos(q1))
        ax.plot([0, elbow[0], tip[idx, 0]], [0, elbow[1], tip[idx, 1]], style, lw=3, alpha=0.6,
                color="0.3" if idx == 0 else "C2", label=f"arm at {label}")
    r = params.L1 + params.L2
    ax.set(xlim=(-1.1 * r, 1.1 * r), ylim=(-1.1 * r, 1.1 * r), xlabel="x [m]", ylabel="z [m]", title=title,
           aspect="equal")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    return _save(fig, path)
