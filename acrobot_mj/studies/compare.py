"""The paper's method against the energy-based baseline on the same MuJoCo arm, by the field's metrics.

:func:`compare` runs named controllers through the same :func:`~acrobot_mj.sim.runner.simulate` (it does not know
which controller it runs) from a seeded set of starts near (22), at several RK4 timesteps, and through the scipy
reference :func:`acrobot_mj.sim.reference.reference_run`; it computes :func:`acrobot_mj.studies.metrics.all_metrics` for
every run and writes tables (Markdown, JSON), an overlay plot of angles and torque and, when rendering is
available, a side-by-side MP4.

Why several starts: from (22) exactly (q2 = q2dot = 0) the baseline's partial feedback linearization holds the
elbow still, so that start leaves rest only through round-off, and its outcome is one round-off draw. The starts
are (22) plus independent uniform offsets in [-START_OFFSET, START_OFFSET] of all four states (seeded); the
tables give the median and the range over them, and the run from (22) exactly as a row of its own.

Controller specs (``--controllers``): any of :mod:`acrobot_mj.studies.spec`, built-in (``paper``, ``spong``,
``search-best``, ``spong-peak``, ``traj:P1,P2,P3``, ...) or a user's own (``path/file.py:Class``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from acrobot_mj.errors import ParameterError, control_steps_of, positive_number
from acrobot_mj.studies.compare_defaults import DEFAULT_CONTROLLERS, DURATION, MAX_STARTS, SEED, STARTS, TIMESTEPS
from acrobot_mj.studies.metrics import all_metrics
from acrobot_mj.sim.reference import reference_run
from acrobot_mj.sim.fastcb import supports
from acrobot_mj.sim.runner import simulate
from acrobot_mj.arm.params import INITIAL_STATE
from acrobot_mj.files import atomic_write
from acrobot_mj.studies.parallel import run_tasks
from acrobot_mj.studies.spec import make
from acrobot_mj.viz.figures import (figure_file, upright_distance, load_pyplot, save_figure, figure_legend, pi_axis,
                                    check_format)
from acrobot_mj.viz.video import render_side_by_side
from acrobot_mj.viz.style import CONTROLLER_COLORS, controller_color

if TYPE_CHECKING:  # pragma: no cover
    from acrobot_mj.sim.runner import SimResult

__all__ = ["DEFAULT_CONTROLLERS", "STARTS", "SEED", "START_OFFSET", "TIMESTEPS", "start_states", "make_controller",
           "ComparedRun", "compare", "table_markdown", "write_outputs", "load_json", "overlay_data",
           "overlay_figure", "output_names", "rerun_shown", "replot"]

#: half-width of the uniform offsets of (q1, q2, q1dot, q2dot) from (22) [rad, rad/s]: a million million times
#: the round-off, so the start leaves the baseline's invariant set by its own offset, and a tenth of the
#: smallest half-width of the box (13), so every start is still "hanging at rest" for the paper's method
START_OFFSET = 1e-3
AGREE = 0.01  #: a time to the box agrees with the reference's when within this [s]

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
#: the metrics of the timestep table
HEADLINE = ("time_to_box", "peak_torque", "torque_cost", "dp_score_v2")
#: the files :func:`write_outputs` writes into its folder (``video`` only with the side-by-side MP4)
OUTPUT_FILES = {"table_md": "compare.md", "table_json": "compare.json", "overlay": "compare_overlay.png",
                "video": "compare_side_by_side.mp4"}


def output_names(fmt: str = "png") -> dict[str, str]:
    """:data:`OUTPUT_FILES` with the overlay figure in format ``fmt`` (png, pdf or svg)."""
    return {**OUTPUT_FILES, "overlay": figure_file("compare_overlay", fmt).name}


def start_states(n: int = STARTS, seed: int = SEED, offset: float = START_OFFSET) -> np.ndarray:
    """The starts of the comparison, shape (n, 4): (22) plus uniform offsets in [-offset, offset] [rad, rad/s]
    of every state, from ``numpy.random.default_rng(seed)``."""
    rng = np.random.default_rng(seed)
    return np.asarray(INITIAL_STATE) + rng.uniform(-offset, offset, size=(n, 4))


def make_controller(spec: str, *, arm=None):
    """``(label, controller)`` for a controller spec: :func:`acrobot_mj.studies.spec.make`."""
    return make(spec, arm=arm)


@dataclass(frozen=True)
class ComparedRun:
    """One controller's runs and their metrics.

    Attributes:
      spec, label: the controller spec and its label.
      starts: the initial states [rad, rad/s], n tuples of 4: :func:`start_states` (n, seed, offset).
      runs: timestep [s] -> one :func:`~acrobot_mj.studies.metrics.all_metrics` dict per start (MuJoCo RK4).
      reference: one metrics dict per start of the scipy reference (DOP853, sampled at the finest timestep), or
        None when not computed.
      exact: time to the box [s] (None: never) from (22) exactly, per timestep [s] and under ``"reference"``;
        empty when not computed.
      result: the MuJoCo run from the first start at the finest timestep (for the plots); None when loaded.
      control_period: the controller's sampling period [s] of every run (its torque held), None: at every RK4
        stage.
    """

    spec: str
    label: str
    seed: int
    offset: float
    starts: tuple
    runs: dict
    reference: tuple | None
    exact: dict
    result: SimResult | None = field(default=None, compare=False)
    control_period: float | None = None

    @property
    def timestep(self) -> float:
        """The finest timestep [s]: the one of the main table."""
        return min(self.runs)

    @property
    def metrics(self) -> tuple:
        """The metrics per start at :attr:`timestep`."""
        return self.runs[self.timestep]

    def as_dict(self) -> dict:
        """JSON-friendly form (timesteps as their repr strings); :meth:`from_dict` inverts it."""
        return {"spec": self.spec, "label": self.label, "seed": self.seed, "offset": self.offset,
                "starts": [list(z) for z in self.starts],
                "runs": {repr(h): list(m) for h, m in self.runs.items()},
                "reference": None if self.reference is None else list(self.reference),
                "exact": {repr(k) if isinstance(k, float) else k: v for k, v in self.exact.items()},
                "control_period": self.control_period}

    @classmethod
    def from_dict(cls, d: dict) -> "ComparedRun":
        return cls(d["spec"], d["label"], d["seed"], d["offset"], tuple(tuple(z) for z in d["starts"]),
                   {float(h): tuple(m) for h, m in d["runs"].items()},
                   None if d["reference"] is None else tuple(d["reference"]),
                   {(k if k == "reference" else float(k)): v for k, v in d["exact"].items()},
                   control_period=d.get("control_period"))


_CONTROLLERS: dict = {}  # spec -> the controller this process built for it (every run resets it first)


def _controller(spec: str):
    if spec not in _CONTROLLERS:
        _CONTROLLERS[spec] = make_controller(spec)[1]
    return _CONTROLLERS[spec]


def _measure(task):
    """One run of one controller spec from one start: (its metrics, its result when kept, else None). ``step`` is
    an RK4 timestep [s] of a MuJoCo run, or None for the scipy reference sampled every ``sample`` s."""
    spec, z0, duration, step, sample, keep, control_period = task
    controller = _controller(spec)
    if step is None:
        return all_metrics(reference_run(controller, initial_state=z0, t_end=duration).log(sample)), None
    result = simulate(controller, duration=duration, timestep=step, initial_state=z0, control_period=control_period)
    return all_metrics(result.log), result if keep else None


def _costs(tasks, compiled: dict) -> list[float]:
    """A rough relative cost of each task, to run the longest first: RK4 steps, ten times dearer through the
    Python callback (``compiled``: spec -> whether it runs compiled); a reference like a Python-callback run at
    its sampling step (measured: 0.5 to 3 times that)."""
    out = []
    for spec, _, duration, step, sample, _, _ in tasks:
        out.append(10 * duration / sample if step is None else duration / step * (1 if compiled[spec] else 10))
    return out


def _whole_number(name: str, value, low: int, high: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low or (
            high is not None and value > high):
        allowed = f"in [{low}, {high}]" if high is not None else f">= {low}"
        raise ParameterError(f"{name} must be an integer {allowed}, got {value!r}")
    return int(value)


def compare(specs=DEFAULT_CONTROLLERS, *, starts: int = STARTS, seed: int = SEED, offset: float = START_OFFSET,
            duration: float = DURATION, timesteps=TIMESTEPS, reference: bool = True, exact: bool = True,
            jobs: int | None = None, scheduler: str | None = None, progress: bool = False,
            control_period: float | None = None) -> list[ComparedRun]:
    """Run each controller spec from :func:`start_states` ``(starts, seed, offset)`` for ``duration`` s at every
    RK4 timestep of ``timesteps`` [s] and, with ``reference``, through the scipy reference; with ``exact``,
    also from (22) exactly. ``jobs`` worker processes of a local Dask cluster (default: the cores, never more than
    the runs, once the runs left would take more than :data:`~acrobot_mj.studies.parallel.LOCAL_WORTH` s in this
    process; 1: in this process), or the workers of the Dask scheduler at ``scheduler``
    (:mod:`acrobot_mj.studies.parallel`); each run (one timestep, or the reference, from one start) is a task, the
    longest first, and the results are the same however they are placed. ``control_period`` [s]: every
    run holds the controller's torque over that period (a whole number of every timestep; the scipy reference
    integrates the continuous-time law, so it needs ``reference=False``). Arguments are checked before any run.
    """
    if not specs:
        raise ParameterError("give at least one controller")
    made = [make_controller(spec) for spec in specs]
    labels = [label for label, _ in made]
    starts = _whole_number("starts", starts, 1, MAX_STARTS)
    seed = _whole_number("seed", seed, 0)
    jobs = None if jobs is None else _whole_number("jobs", jobs, 1, 64)
    offset = positive_number("offset", offset)
    duration = positive_number("duration", duration)
    timesteps = tuple(sorted({positive_number("timestep", h) for h in timesteps}, reverse=True))
    if not timesteps:
        raise ParameterError("give at least one timestep")
    for h in timesteps:
        n = round(duration / h)
        if n < 1 or abs(n * h - duration) > 1e-9 * max(1.0, duration):
            raise ParameterError(f"duration ({duration} s) must be a whole number of every timestep, not of {h} s")
        control_steps_of(control_period, h)
    if control_period is not None and reference:
        raise ParameterError("the scipy reference integrates the continuous-time law (the controller at every"
                             " instant); give no reference (--no-reference) with a control period")
    z0s = start_states(starts, seed, offset)
    sample = min(timesteps)
    steps = timesteps + ((None,) if reference else ())
    firsts = [(spec, tuple(z), i == 0) for spec in specs for i, z in enumerate(z0s)]
    if exact:
        firsts += [(spec, INITIAL_STATE, False) for spec in specs]
    tasks = [(spec, z0, duration, h, sample, keep and h == sample, control_period) for spec, z0, keep in firsts
             for h in steps]
    compiled = {spec: control_period is None and supports(c, hooks=True) for spec, (_, c) in zip(specs, made)}
    out = _run_tasks(tasks, jobs, progress, scheduler, compiled)
    per = len(steps)

    def measured(k):  # the runs of firsts[k]: timestep (or None) -> (metrics, result)
        return dict(zip(steps, out[k * per:(k + 1) * per]))

    runs = []
    for j, (spec, label) in enumerate(zip(specs, labels)):
        mine = [measured(j * starts + i) for i in range(starts)]
        by_step = {h: tuple(m[h][0] for m in mine) for h in timesteps}
        ref = tuple(m[None][0] for m in mine) if reference else None
        ex = {}
        if exact:
            e = measured(len(specs) * starts + j)
            ex = {h: e[h][0]["time_to_box"] for h in timesteps}
            if reference:
                ex["reference"] = e[None][0]["time_to_box"]
        runs.append(ComparedRun(spec, label, seed, offset, tuple(tuple(float(x) for x in z) for z in z0s), by_step, ref,
                                ex, mine[0][sample][1], control_period))
    return runs


def _run_tasks(tasks, jobs: int | None, progress: bool, scheduler: str | None, compiled: dict) -> list:
    """``[_measure(t) for t in tasks]``, run longest first (:func:`_costs`) so that the last tasks, which some
    workers wait for, are short ones."""
    cost = _costs(tasks, compiled)
    order = sorted(range(len(tasks)), key=lambda i: -cost[i])
    done = run_tasks(_measure, [tasks[i] for i in order], jobs=jobs, scheduler=scheduler, progress=progress,
                     desc="compare", unit="run", what="run")
    out = [None] * len(tasks)
    for i, r in zip(order, done):
        out[i] = r
    return out


def _fmt(v) -> str:
    if v is None or v == math.inf:
        return "never"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return f"{v:.4g}"


def _values(metrics, key) -> np.ndarray:
    """One metric over the starts; None (never) as +inf, so that it sorts last."""
    return np.array([math.inf if m[key] is None else float(m[key]) for m in metrics])


def _spread(metrics, key) -> str:
    """``median [min, max]`` of one metric over the starts; for yes/no metrics the count of yes."""
    if isinstance(metrics[0][key], bool):
        return f"{sum(bool(m[key]) for m in metrics)}/{len(metrics)}"
    v = _values(metrics, key)
    if v.size == 1:
        return _fmt(v[0])
    return f"{_fmt(float(np.median(v)))} [{_fmt(v.min())}, {_fmt(v.max())}]"


def _ms(h: float) -> str:
    return f"{h * 1e3:g} ms"


def table_markdown(runs: list[ComparedRun]) -> str:
    """The comparison tables: one column per controller; median [min, max] over the starts at the finest
    timestep, then the timestep check (medians per timestep and the reference, agreement with the reference)."""
    first = runs[0]
    steps = sorted(first.runs, reverse=True)
    n = len(first.metrics)
    head = "| metric | unit | " + " | ".join(r.label for r in runs) + " |"
    rule = "|---|---|" + "---|" * len(runs)

    def row(name, unit, cells):
        return f"| {name} | {unit} | " + " | ".join(cells) + " |"

    rows = [f"Median [min, max] over {n} starts near (22), MuJoCo RK4 at {_ms(first.timestep)}:", "", head, rule]
    for key, (name, unit) in METRIC_DOC.items():
        rows.append(row(name, unit, [_spread(r.metrics, key) for r in runs]))
        if key == "time_to_box":
            rows.append(row("starts that reach the box and stay", "-",
                            [f"{int(np.sum(np.isfinite(_values(r.metrics, key))))}/{n}" for r in runs]))
            if first.exact:
                cols = [_ms(h) for h in steps] + (["DOP853"] if "reference" in first.exact else [])
                rows.append(row(f"time to the box from (22) exactly, at {' / '.join(cols)}", "s",
                                [" / ".join(_fmt(v) for v in r.exact.values()) for r in runs]))
    cols = [_ms(h) for h in steps] + (["DOP853"] if first.reference is not None else [])
    rows += ["", f"Timestep check: medians over the {n} starts at {' / '.join(cols)}:", "", head, rule]
    for key in HEADLINE:
        name, unit = METRIC_DOC[key]
        cells = []
        for r in runs:
            sets = [r.runs[h] for h in steps] + ([r.reference] if r.reference is not None else [])
            cells.append(" / ".join(_fmt(float(np.median(_values(m, key)))) for m in sets))
        rows.append(row(name, unit, cells))
    if first.reference is not None:
        label = f"starts whose time to the box is within {AGREE:g} s of DOP853's, at {' / '.join(cols[:-1])}"
        cells, worst = [], []
        for r in runs:
            ref = _values(r.reference, "time_to_box")
            diffs = []
            for h in steps:
                v = _values(r.runs[h], "time_to_box")
                with np.errstate(invalid="ignore"):  # never against never: no difference
                    diffs.append(np.where(np.isposinf(ref) & np.isposinf(v), 0.0, np.abs(v - ref)))
            cells.append(" / ".join(str(int(np.sum(d <= AGREE))) for d in diffs))
            worst.append(" / ".join("inf" if np.max(d) == math.inf else _fmt(float(np.max(d))) for d in diffs))
        rows.append(row(label, "-", cells))
        rows.append(row(f"largest abs difference of the time to the box from DOP853's (inf: one of them never"
                        f" arrives), at {' / '.join(cols[:-1])}", "s", worst))
    return "\n".join(rows) + "\n"


def overlay_data(runs: list[ComparedRun]) -> list[dict]:
    """What :func:`overlay_figure` plots, per controller: ``label``, ``spec``, ``t`` [s], ``q1``, ``q2`` (the
    distance to the upright [rad] in (-pi, pi], with NaN breaks: :func:`acrobot_mj.viz.figures.upright_distance`,
    each with its own times ``t1``, ``t2``), ``tau`` [N m] and ``arrival`` (time to the box [s] or None)."""
    out = []
    for r in runs:
        log = r.result.log
        (t1, q1), (t2, q2) = upright_distance(log.t, log.z[:, 0]), upright_distance(log.t, log.z[:, 1])
        out.append({"label": r.label, "spec": r.spec, "t": log.t, "t1": t1, "q1": q1, "t2": t2, "q2": q2,
                    "tau": log.tau[:, 0], "arrival": r.metrics[0]["time_to_box"]})
    return out


def overlay_figure(runs: list[ComparedRun], path) -> Path:
    """Angles q1, q2 (as the distance to the upright) and torque of every controller's run from the first start,
    one colour per controller (:func:`acrobot_mj.viz.style.controller_color`); the format is the suffix of
    ``path`` (png, pdf or svg)."""
    import math

    plt = load_pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(9, 8.5), sharex=True)
    others = [r.spec for r in runs if r.spec.split(":", 1)[0] not in CONTROLLER_COLORS]
    for d in overlay_data(runs):
        colour = controller_color(d["spec"], others=others)
        axes[0].plot(d["t1"], d["q1"], color=colour, label=d["label"])
        axes[1].plot(d["t2"], d["q2"], color=colour)
        axes[2].plot(d["t"], d["tau"], color=colour, lw=1)
        if d["arrival"] is not None:
            for ax in axes:
                ax.axvline(d["arrival"], color=colour, ls=":", lw=1)
    axes[0].set(ylabel="q1 from upright [rad]", title="(a) passive link: distance to the upright")
    axes[1].set(ylabel="q2 from upright [rad]", title="(b) active link: distance to the upright")
    for ax in axes[:2]:
        ax.set_ylim(-1.08 * math.pi, 1.08 * math.pi)
        pi_axis(ax.yaxis, step=0.5)
    axes[2].set(ylabel="tau [N m]", xlabel="t [s]", title="(c) elbow torque (linear within 20 N m, log beyond)")
    axes[2].set_yscale("symlog", linthresh=20)
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].plot([], [], color="0.3", ls=":", lw=1, label="time to reach the box (13) and stay")
    z0 = ", ".join(f"{x:.4g}" for x in runs[0].starts[0])
    fig.suptitle("Controllers on the same arm from z(0) = (" + z0 + f"), RK4 at {_ms(runs[0].timestep)}")
    fig.tight_layout()
    figure_legend(fig, axes, ncol=min(len(runs) + 1, 3))
    return save_figure(fig, path)


def write_outputs(runs: list[ComparedRun], out_dir, *, video: bool = True, progress: bool = False,
                  fmt: str = "png") -> dict[str, Path]:
    """Write compare.md, compare.json, compare_overlay.<fmt> (png, pdf or svg) and (with ``video``)
    compare_side_by_side.mp4 of the first two controllers, all from the first start at the finest timestep."""
    name = output_names(fmt)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"table_md": atomic_write(out / name["table_md"], lambda tmp: tmp.write_text(table_markdown(runs)))}
    first = runs[0]
    data = {"settings": {"starts": len(first.metrics), "seed": first.seed, "start_offset": first.offset,
                         "duration_s":
                         float(first.result.log.t[-1]) if first.result is not None else None,
                         "timesteps_s": sorted(first.runs, reverse=True), "integrator": "RK4",
                         "control_period_s": first.control_period,
                         "reference": None if first.reference is None else "scipy DOP853, rtol = atol = 1e-12",
                         "agree_s": AGREE},
            "metrics_doc": {k: {"name": n, "unit": u} for k, (n, u) in METRIC_DOC.items()},
            "controllers": [{**r.as_dict(), "first_start_summary": None if r.result is None else
                             r.result.summary.as_dict()} for r in runs]}
    paths["table_json"] = atomic_write(out / name["table_json"],
                                       lambda tmp: tmp.write_text(json.dumps(data, indent=1, allow_nan=False) + "\n"))
    paths["overlay"] = overlay_figure(runs, out / name["overlay"])
    if video and len(runs) >= 2:
        first, other = runs[0], runs[1]
        paths["video"] = render_side_by_side([first.result.log, other.result.log], [first.label, other.label],
                                             out / name["video"], progress=progress,
                                             colors=[controller_color(r.spec) for r in (first, other)]).path
    return paths


def load_json(path) -> list[ComparedRun]:
    """The runs of a compare.json written by :func:`write_outputs` (without their logs)."""
    data = json.loads(Path(path).read_text())
    return [ComparedRun.from_dict(c) for c in data["controllers"]]


def rerun_shown(path) -> list[ComparedRun]:
    """The runs of a compare.json (:func:`load_json`) with the one run per controller that the overlay figure shows
    (the first start, at the finest timestep, for the JSON's duration) simulated again as their ``result``; the
    runs are deterministic, so these are the runs :func:`compare` made.

    Raises:
      ParameterError: the JSON does not record the runs' duration.
    """
    import dataclasses

    duration = json.loads(Path(path).read_text())["settings"].get("duration_s")
    if duration is None:
        raise ParameterError(f"{str(path)!r} does not record the runs' duration; run compare again")
    return [dataclasses.replace(r, result=simulate(make_controller(r.spec)[1], duration=duration, timestep=r.timestep,
                                                   initial_state=r.starts[0], control_period=r.control_period))
            for r in load_json(path)]


def replot(folder, *, fmt: str = "png", out_dir=None) -> Path:
    """Redraw the overlay figure of the compare.json in ``folder`` into ``out_dir`` (default ``folder``) in format
    ``fmt`` (png, pdf or svg), without re-running the comparison: compare.json holds the metrics, not the time
    series, so the runs the figure shows are simulated again (:func:`rerun_shown`, one per controller). Returns
    the figure's path.

    Raises:
      ParameterError: ``folder`` holds no compare.json, or one without the runs' duration.
    """
    check_format(fmt)
    source = Path(folder) / OUTPUT_FILES["table_json"]
    if not source.is_file():
        raise ParameterError(f"no {OUTPUT_FILES['table_json']} in {str(folder)!r}; give the --out-dir of a compare run")
    return overlay_figure(rerun_shown(source), Path(out_dir or folder) / output_names(fmt)["overlay"])
