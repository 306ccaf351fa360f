"""The paper's method against the energy-based baseline on the same MuJoCo arm, by the field's metrics.

:func:`compare` runs named controllers from (22) through the same :func:`~acrobot_mj.simulate.simulate` (it does
not know which controller it runs), computes :func:`acrobot_mj.metrics.all_metrics` for each and writes a table
(Markdown, JSON), an overlay plot of angles and torque and, when rendering is available, a side-by-side MP4.

Controller specs (``--controllers``):

* ``paper``: the paper's hybrid controller with (26);
* ``search-best``: the paper's controller with the best verified candidate of the parameter search;
* ``spong``: the baseline (Drake's AcrobotSpongController) at 20 N m, Drake's limit;
* ``spong-peak``: the baseline with the torque limit set to the paper's own peak torque with (26);
* ``traj:P1,P2,P3``: the paper's controller with any trajectory; ``spong:LIMIT``: the baseline at LIMIT N m.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .errors import ParameterError
from .metrics import all_metrics

if TYPE_CHECKING:  # pragma: no cover
    from .simulate import SimResult

__all__ = ["DEFAULT_CONTROLLERS", "make_controller", "ComparedRun", "compare", "table_markdown", "write_outputs"]

DEFAULT_CONTROLLERS = ("paper", "spong", "search-best", "spong-peak")
DURATION = 20.0  #: simulated time of each run [s]: the baseline needs longer than the paper's method
#: offsets of the initial q1 [rad] for the sensitivity runs: an exact (22) start is an equilibrium that the
#: energy-based law leaves only through round-off, so its arrival time can depend on the last digit
PERTURBATIONS = (-1e-9, 1e-9)

METRIC_DOC = {
    "time_to_box": ("time to reach the box (13) and stay", "s"),
    "peak_torque": ("peak torque", "N m"),
    "integrated_torque": ("integrated torque, abs(tau) dt", "N m s"),
    "torque_cost": ("torque cost, tau^2 dt", "N^2 m^2 s"),
    "mechanical_work": ("mechanical work, sum abs(dq2 tau)", "J"),
    "torque_smoothness": ("smoothness, std of the torque steps", "N m"),
    "velocity_cost": ("velocity cost, qdot' qdot dt", "rad^2/s"),
    "dp_score_v2": ("double_pendulum score v2", "-"),
    "dp_success": ("double_pendulum success", "-"),
    "dp_swingup_time": ("double_pendulum swing-up time", "s"),
}
SENSITIVITY_DOC = ("time to the box with q1(0) = pi -+ 1e-9 rad", "s")
#: the files :func:`write_outputs` writes into its folder (``video`` only with the side-by-side MP4)
OUTPUT_FILES = {"table_md": "compare.md", "table_json": "compare.json", "overlay": "compare_overlay.png",
                "video": "compare_side_by_side.mp4"}


def _paper_peak_torque() -> float:
    from .control import HybridController
    from .simulate import simulate

    return simulate(HybridController(), duration=10.0).summary.peak_torque


def _search_best():
    try:
        from .search import best_known_candidate
    except ImportError as exc:  # the search module is not installed in this build
        raise ParameterError("'search-best' needs acrobot_mj.search (the parameter search)") from exc
    return best_known_candidate()


def make_controller(spec: str):
    """``(label, controller)`` for a controller spec (see the module docstring)."""
    from .baseline import SpongController
    from .control import HybridController
    from .trajectory import PAPER_26, Trajectory

    if spec == "paper":
        return "paper (26)", HybridController(PAPER_26)
    if spec == "search-best":
        tr = _search_best()
        return f"search best p = ({tr.p1:.3g}, {tr.p2:.4g}, {tr.p3:.4g})", HybridController(tr)
    if spec == "spong":
        return "energy baseline, 20 N m", SpongController(torque_limit=20.0)
    if spec == "spong-peak":
        peak = _paper_peak_torque()
        return f"energy baseline, {peak:.0f} N m", SpongController(torque_limit=peak)
    kind, _, arg = spec.partition(":")
    try:
        if kind == "traj":
            p1, p2, p3 = (float(x) for x in arg.split(","))
            return f"paper, p = ({p1:g}, {p2:g}, {p3:g})", HybridController(Trajectory(p1, p2, p3))
        if kind == "spong":
            limit = float(arg)
            return f"energy baseline, {limit:g} N m", SpongController(torque_limit=limit)
    except ValueError as exc:
        if isinstance(exc, ParameterError):
            raise
        raise ParameterError(f"bad controller spec {spec!r}: {exc}") from None
    raise ParameterError(f"unknown controller {spec!r}; allowed: paper, search-best, spong, spong-peak,"
                         " traj:P1,P2,P3, spong:LIMIT")


@dataclass(frozen=True)
class ComparedRun:
    """One controller's run and its metrics."""

    spec: str
    label: str
    controller: object
    result: SimResult
    metrics: dict
    time_to_box_perturbed: tuple  #: time_to_box of the runs started from (22) with q1 offset by PERTURBATIONS


def compare(specs=DEFAULT_CONTROLLERS, *, duration: float = DURATION, progress: bool = False) -> list[ComparedRun]:
    """Run each controller spec from (22) for ``duration`` s and measure it."""
    if not specs:
        raise ParameterError("give at least one controller")
    from .metrics import time_to_box
    from .simulate import INITIAL_STATE, simulate

    runs = []
    for spec in specs:
        label, controller = make_controller(spec)
        result = simulate(controller, duration=duration, progress=progress)
        perturbed = []
        for dq in PERTURBATIONS:
            z0 = (INITIAL_STATE[0] + dq, *INITIAL_STATE[1:])
            perturbed.append(time_to_box(simulate(controller, duration=duration, initial_state=z0).log))
        controller.reset()
        runs.append(ComparedRun(spec, label, controller, result, all_metrics(result.log), tuple(perturbed)))
    return runs


def _fmt(v) -> str:
    if v is None:
        return "never"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return f"{v:.4g}"


def table_markdown(runs: list[ComparedRun]) -> str:
    """The metrics table, one column per controller."""
    head = "| metric | unit | " + " | ".join(r.label for r in runs) + " |"
    rows = [head, "|---|---|" + "---|" * len(runs)]
    for key, (name, unit) in METRIC_DOC.items():
        rows.append(f"| {name} | {unit} | " + " | ".join(_fmt(r.metrics[key]) for r in runs) + " |")
        if key == "time_to_box":
            name, unit = SENSITIVITY_DOC
            rows.append(f"| {name} | {unit} | " + " | ".join(", ".join(_fmt(v) for v in r.time_to_box_perturbed)
                                                            for r in runs) + " |")
    return "\n".join(rows) + "\n"


def overlay_figure(runs: list[ComparedRun], path) -> Path:
    """Angles q1, q2 and torque of every run on shared axes (one colour per controller)."""
    from .figures import _plt, _save

    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    for i, r in enumerate(runs):
        log = r.result.log
        colour = f"C{i}"
        axes[0].plot(log.t, log.z[:, 0], color=colour, label=r.label)
        axes[1].plot(log.t, log.z[:, 1], color=colour, label=r.label)
        axes[2].plot(log.t, log.tau, color=colour, label=r.label, lw=1)
        if r.metrics["time_to_box"] is not None:
            for ax in axes:
                ax.axvline(r.metrics["time_to_box"], color=colour, ls=":", lw=0.8)
    axes[0].set(ylabel="q1 [rad]", title="(a) passive link angle")
    axes[1].set(ylabel="q2 [rad]", title="(b) active link angle")
    axes[2].set(ylabel="tau [N m]", xlabel="t [s]", title="(c) torque (symlog)")
    axes[2].set_yscale("symlog", linthresh=20)
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    fig.suptitle("Paper's method vs energy-based swing-up (dotted: time to reach the box (13) and stay)")
    return _save(fig, path)


def write_outputs(runs: list[ComparedRun], out_dir, *, video: bool = True, progress: bool = False) -> dict[str, Path]:
    """Write compare.md, compare.json, compare_overlay.png and (with ``video``) compare_side_by_side.mp4 of the
    first two controllers."""
    from .simulate import atomic_write

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = OUTPUT_FILES
    paths = {"table_md": atomic_write(out / name["table_md"], lambda tmp: tmp.write_text(table_markdown(runs)))}
    data = {"duration_s": float(runs[0].result.log.t[-1]),
            "metrics_doc": {k: {"name": n, "unit": u} for k, (n, u) in METRIC_DOC.items()},
            "perturbations_q1": list(PERTURBATIONS),
            "controllers": [{"spec": r.spec, "label": r.label, "metrics": r.metrics,
                             "time_to_box_perturbed": list(r.time_to_box_perturbed),
                             "summary": r.result.summary.as_dict()} for r in runs]}
    paths["table_json"] = atomic_write(out / name["table_json"],
                                       lambda tmp: tmp.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n"))
    paths["overlay"] = overlay_figure(runs, out / name["overlay"])
    if video and len(runs) >= 2:
        from .render import render_side_by_side

        first, other = runs[0], runs[1]
        paths["video"] = render_side_by_side([first.result.log, other.result.log], [first.label, other.label],
                                             out / name["video"], progress=progress).path
    return paths


def _outputs(args) -> list[Path]:
    """The files ``compare`` will write (checked by the CLI before the runs)."""
    return [Path(args.out_dir) / f for k, f in OUTPUT_FILES.items() if k != "video" or not args.no_video]


def _cmd_compare(args) -> int:
    from .cli import print_json

    if not args.no_video:
        from .gl import require_rendering

        require_rendering()  # the video is the last output: fail before the runs, not after them
    runs = compare(args.controllers, duration=args.duration, progress=not args.json)
    paths = write_outputs(runs, args.out_dir, video=not args.no_video, progress=not args.json)
    if args.json:
        out = json.loads(paths["table_json"].read_text())
        out["files"] = {k: str(v) for k, v in paths.items()}
        print_json(out)
    else:
        print(table_markdown(runs))
        for name, path in paths.items():
            print(f"wrote {path}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("compare", help="the paper's method vs the energy-based baseline, by the field's metrics",
                       description="Runs controllers from (22) on the same MuJoCo arm and writes a metrics table"
                       " (Markdown, JSON), an overlay plot and a side-by-side MP4 of the first two controllers."
                       " Controllers: paper, search-best, spong (20 N m), spong-peak (the paper's peak torque),"
                       " traj:P1,P2,P3, spong:LIMIT.")
    p.add_argument("--controllers", nargs="+", default=list(DEFAULT_CONTROLLERS), metavar="SPEC",
                   help="controller specs (default: %(default)s)")
    p.add_argument("--duration", type=float, default=DURATION, help="simulated time per run [s] (default 20)")
    p.add_argument("--out-dir", default="results/compare", help="output folder (default results/compare)")
    p.add_argument("--no-video", action="store_true", help="skip the side-by-side MP4")
    p.add_argument("--json", action="store_true", help="print one JSON object with every metric per controller")
    p.set_defaults(func=_cmd_compare, outputs=_outputs)
