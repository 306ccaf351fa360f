"""How fast must the control loop run? Each controller of two arms at several control periods (a zero-order hold).

    .venv/bin/python scripts/control_period.py [--out-dir docs/control-period] [--jobs N]
    .venv/bin/python scripts/control_period.py --check      # recompute a few runs, compare with the committed JSON

Every run starts hanging at rest and lasts 10 s at a 0.5 ms physics step (RK4), so every period below is a whole
number of steps. At a control period P the controller sees the state at the start of every period and its torque
is held over the period (``simulate(..., control_period=P)``); "every stage" is the continuous-time law, called
at every RK4 stage. Recorded per run: the switch time to the balancing phase [s] (``Summary.switch_time``),
success (``Summary.balanced``: swung up and balancing at t = 10 s; a run that diverges fails and is recorded as
diverged) and the peak |torque| applied [N m] (``Summary.peak_torque``: the motor's torque at each step's first
stage, after its limit). The "every stage" runs are repeated at a 0.25 ms step: a convergence check of the step.

Writes, atomically: control-period.json (every number, the settings, the versions), control-period.md (the
table) and control-period.png (success and switch time against the control period) into ``--out-dir``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.errors import AcrobotError, DivergenceError
from acrobot_mj.files import atomic_write
from acrobot_mj.sim.result import BALANCE_TOL
from acrobot_mj.sim.runner import simulate
from acrobot_mj.studies.parallel import cores, run_tasks
from acrobot_mj.studies.spec import build
from acrobot_mj.viz.figures import figure_legend, load_pyplot, save_figure
from acrobot_mj.viz.report_page import versions
from acrobot_mj.viz.style import REFERENCE_GREY, controller_color

ROOT = Path(__file__).resolve().parents[1]
PLAN = "docs/double-pendulum/plan-6Nm.json"
#: arm name -> ((label, controller spec), ...)
CONTROLLERS = {
    "paper": (("paper", "paper"), ("robust", "robust"), ("robust2", "robust2")),
    "double-pendulum-c1": (("plan", f"plan:{PLAN}"), ("robust", f"robust:plan={PLAN},torque_limit=6"),
                           ("robust2", f"robust2:plan={PLAN},torque_limit=6,recovery_limit=6,identify=false")),
}
#: control periods [s]; None: every integrator stage
PERIODS = (None, 0.5e-3, 1e-3, 2e-3, 5e-3, 10e-3, 20e-3)
DURATION = 10.0  # [s]
TIMESTEP = 0.5e-3  # [s], physics step: every period is a whole number of steps
FINE_TIMESTEP = 0.25e-3  # [s], the convergence check of the "every stage" runs
#: the convergence check's agreement: the same outcome, switch times within this [s], peak torques within this
#: fraction of each other
SWITCH_TOL, PEAK_RTOL = 1e-3, 0.01
#: the runs of ``--check`` (arm, label, period): the compiled callback, a held failure, a held success
CHECK_SAMPLE = (("paper", "paper", None), ("paper", "paper", 20e-3), ("double-pendulum-c1", "plan", 10e-3))


def period_name(period: float | None) -> str:
    """``every stage`` or the period in ms (``0.5 ms``)."""
    return "every stage" if period is None else f"{period * 1e3:g} ms"


def tasks(timestep: float = TIMESTEP, periods=PERIODS) -> list[tuple]:
    """(arm, label, spec, period [s], timestep [s]) of every run, arm by arm, controller by controller."""
    return [(arm, label, spec, p, timestep) for arm, ctrls in CONTROLLERS.items() for label, spec in ctrls
            for p in periods]


def run(task: tuple) -> dict:
    """One run: the controller of ``spec`` built for the arm, from hanging at rest for DURATION; its record."""
    arm, label, spec, period, timestep = task
    row = {"arm": arm, "controller": label, "spec": spec, "control_period_s": period, "timestep_s": timestep}
    try:
        r = simulate(build(spec, arm=ARMS[arm]), duration=DURATION, timestep=timestep, control_period=period)
    except DivergenceError as exc:
        return {**row, "outcome": "diverged", "balanced": False, "switch_time_s": None, "peak_torque_Nm": None,
                "final_error": None, "divergence": str(exc).splitlines()[0]}
    s = r.summary
    return {**row, "outcome": "balanced" if s.balanced else "fails", "balanced": s.balanced,
            "switch_time_s": s.switch_time, "peak_torque_Nm": max(s.peak_torque), "final_error": list(s.final_error),
            "callback_calls": r.callback_calls}


def key(row: dict) -> tuple:
    return row["arm"], row["controller"], row["control_period_s"], row["timestep_s"]


def agreement(coarse: dict, fine: dict) -> dict:
    """The convergence check of one "every stage" run: its record at TIMESTEP against FINE_TIMESTEP."""
    d_switch = d_peak = None
    if coarse["switch_time_s"] is not None and fine["switch_time_s"] is not None:
        d_switch = fine["switch_time_s"] - coarse["switch_time_s"]
    if coarse["peak_torque_Nm"] is not None and fine["peak_torque_Nm"] is not None:
        d_peak = (fine["peak_torque_Nm"] - coarse["peak_torque_Nm"]) / coarse["peak_torque_Nm"]
    agree = (coarse["outcome"] == fine["outcome"]
             and (d_switch is None) == (coarse["switch_time_s"] is None) and (d_switch is None or abs(d_switch) <= SWITCH_TOL)
             and (d_peak is None or abs(d_peak) <= PEAK_RTOL))
    return {"arm": coarse["arm"], "controller": coarse["controller"], "outcome": [coarse["outcome"], fine["outcome"]],
            "switch_time_s": [coarse["switch_time_s"], fine["switch_time_s"]], "switch_difference_s": d_switch,
            "peak_torque_Nm": [coarse["peak_torque_Nm"], fine["peak_torque_Nm"]], "peak_relative_difference": d_peak,
            "agree": bool(agree)}


def study(jobs: int | None, progress: bool = True) -> dict:
    """Every run and the convergence check, with the settings and versions (the JSON document)."""
    start = time.perf_counter()
    main_tasks, fine_tasks = tasks(), tasks(FINE_TIMESTEP, (None,))
    rows = run_tasks(run, main_tasks + fine_tasks, jobs=jobs, progress=progress, desc="control period", unit="run",
                     what="run")
    runs, fine = rows[:len(main_tasks)], {key(r)[:2]: r for r in rows[len(main_tasks):]}
    convergence = [agreement(r, fine[key(r)[:2]]) for r in runs if r["control_period_s"] is None]
    return {
        "settings": {"duration_s": DURATION, "timestep_s": TIMESTEP, "integrator": "RK4",
                     "control_periods_s": list(PERIODS), "initial_state": "hanging at rest (q = (pi, 0), qdot = 0)",
                     "success": f"Summary.balanced: every entry of the final error within {BALANCE_TOL:g}"
                                " rad, rad/s; a diverged run fails",
                     "peak_torque": "max |applied torque| over the run, at each step's first stage [N m]",
                     "convergence_timestep_s": FINE_TIMESTEP, "convergence_switch_tol_s": SWITCH_TOL,
                     "convergence_peak_rtol": PEAK_RTOL},
        "controllers": {arm: [{"label": label, "spec": spec} for label, spec in ctrls]
                        for arm, ctrls in CONTROLLERS.items()},
        "versions": versions(),
        "wall_time_s": round(time.perf_counter() - start, 1),
        "runs": runs,
        "convergence": convergence,
    }


def cell(row: dict) -> str:
    """A table cell: ``4.11 s, 282 N m`` (switch time, peak torque) of a success, else ``fails`` / ``diverged``."""
    if row["outcome"] != "balanced":
        return row["outcome"]
    peak = row["peak_torque_Nm"]
    return f"{row['switch_time_s']:.2f} s, {peak:.0f} N m" if peak >= 10 else \
        f"{row['switch_time_s']:.2f} s, {peak:.2f} N m"


def markdown(doc: dict) -> str:
    """The table of the JSON document (one row per arm and controller, one column per period), the controllers'
    specs and the convergence check."""
    periods = doc["settings"]["control_periods_s"]
    by_key = {key(r): r for r in doc["runs"]}
    step = doc["settings"]["timestep_s"]
    lines = ["| arm | controller | " + " | ".join(period_name(p) for p in periods) + " |",
             "|---|---|" + "---|" * len(periods)]
    for arm, ctrls in doc["controllers"].items():
        for c in ctrls:
            cells = [cell(by_key[(arm, c["label"], p, step)]) for p in periods]
            lines.append(f"| {arm} | {c['label']} | " + " | ".join(cells) + " |")
    lines += ["", "Controllers: " + "; ".join(f"{arm}: " + ", ".join(f"{c['label']} = `{c['spec']}`" for c in ctrls)
                                              for arm, ctrls in doc["controllers"].items()) + ".", ""]
    fine = doc["settings"]["convergence_timestep_s"]
    lines += [f"| arm | controller | every stage, {step * 1e3:g} ms step | every stage, {fine * 1e3:g} ms step | agree |",
              "|---|---|---|---|---|"]
    for c in doc["convergence"]:
        pair = [cell({"outcome": o, "switch_time_s": s, "peak_torque_Nm": p})
                for o, s, p in zip(c["outcome"], c["switch_time_s"], c["peak_torque_Nm"])]
        lines.append(f"| {c['arm']} | {c['controller']} | {pair[0]} | {pair[1]} | {'yes' if c['agree'] else 'no'} |")
    return "\n".join(lines) + "\n"


def figure(doc: dict, path: Path) -> Path:
    """Per arm: the switch time of each controller against the control period (log axis) where it balances,
    a cross where it fails or diverges, its "every stage" switch time as a dotted line."""
    plt = load_pyplot()
    arms = list(doc["controllers"])
    fig, axes = plt.subplots(1, len(arms), figsize=(5.2 * len(arms), 3.6))
    step = doc["settings"]["timestep_s"]
    held = [p for p in doc["settings"]["control_periods_s"] if p is not None]
    by_key = {key(r): r for r in doc["runs"]}
    for ax, arm in zip(np.ravel(axes), arms):
        ctrls = doc["controllers"][arm]
        times = [r["switch_time_s"] for r in doc["runs"] if r["arm"] == arm and r["outcome"] == "balanced"]
        lo, hi = (min(times), max(times)) if times else (0.0, 1.0)
        pad = 0.1 * max(hi - lo, 0.1)
        fail_y = hi + 3 * pad  # the row of the failures, above the switch times
        for i, c in enumerate(ctrls):
            colour = controller_color(c["label"], others=[d["label"] for d in ctrls])
            rows = [by_key[(arm, c["label"], p, step)] for p in held]
            x = np.array(held) * 1e3 * (1 + 0.06 * (i - (len(ctrls) - 1) / 2))  # side by side, not on top
            ok = np.array([r["outcome"] == "balanced" for r in rows])
            y = np.array([r["switch_time_s"] if r["outcome"] == "balanced" else np.nan for r in rows])
            ax.plot(x, y, "o-", color=colour, label=c["label"])
            ax.plot(x[~ok], np.full((~ok).sum(), fail_y), "x", color=colour, markersize=8, mew=2)
            cont = by_key[(arm, c["label"], None, step)]
            if cont["outcome"] == "balanced":
                ax.axhline(cont["switch_time_s"], color=colour, ls=":", lw=1)
        ax.axhline(hi + 1.5 * pad, color=REFERENCE_GREY, lw=0.5)
        ax.set_ylim(lo - pad, fail_y + pad)
        ticks = [t for t in ax.get_yticks() if lo - pad <= t <= hi + pad]
        ax.set_yticks([*ticks, fail_y], [f"{t:g}" for t in ticks] + ["fails"])
        ax.set_xscale("log")
        ax.set_xticks([p * 1e3 for p in held], [f"{p * 1e3:g}" for p in held])
        ax.minorticks_off()
        ax.set_xlabel("control period [ms] (zero-order hold)")
        ax.set_ylabel("switch time [s]")
        ax.set_title(f"{arm} arm", fontsize=10)
    last = np.ravel(axes)[-1]
    last.plot([], [], ":", color=REFERENCE_GREY, label="every stage (no hold)")
    last.plot([], [], "x", color=REFERENCE_GREY, label="fails or diverges")
    figure_legend(fig, axes, ncol=6)
    return save_figure(fig, path)


def write(doc: dict, out_dir: Path) -> list[Path]:
    """control-period.json, .md and .png of ``doc`` in ``out_dir``, each atomically."""
    stem = out_dir / "control-period"
    text = json.dumps(doc, indent=1) + "\n"
    table = markdown(doc)
    return [atomic_write(stem.with_suffix(".json"), lambda tmp: tmp.write_text(text)),
            atomic_write(stem.with_suffix(".md"), lambda tmp: tmp.write_text(table)),
            figure(doc, stem.with_suffix(".png"))]


def check(out_dir: Path, sample=CHECK_SAMPLE) -> list[str]:
    """Recompute the runs of ``sample`` ((arm, label, period), ...); their differences from the JSON in
    ``out_dir`` ([] if they are equal)."""
    committed = json.loads((out_dir / "control-period.json").read_text())
    by_key = {key(r): r for r in committed["runs"]}
    specs = {(arm, label): spec for arm, ctrls in CONTROLLERS.items() for label, spec in ctrls}
    diffs = []
    for arm, label, period in sample:
        fresh = run((arm, label, specs[(arm, label)], period, TIMESTEP))
        old = by_key.get(key(fresh))
        if old != fresh:
            diffs.append(f"{arm} {label} {period_name(period)}: committed {old}, recomputed {fresh}")
    return diffs


def positive_int(text: str) -> int:
    value = int(text) if text.strip().isdigit() else 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return value


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir", type=Path, default=ROOT / "docs" / "control-period",
                    help="folder of the outputs (default docs/control-period)")
    ap.add_argument("--jobs", type=positive_int, default=cores(), help=f"worker processes (default all cores, {cores()})")
    ap.add_argument("--check", action="store_true",
                    help=f"recompute {len(CHECK_SAMPLE)} runs and compare them with the JSON in --out-dir; exit 1 if"
                         " they differ")
    a = ap.parse_args(argv)
    try:
        if a.check:
            diffs = check(a.out_dir)
            for d in diffs:
                print(d)
            print(f"{len(CHECK_SAMPLE) - len(diffs)} of {len(CHECK_SAMPLE)} runs equal the committed ones")
            return 1 if diffs else 0
        doc = study(a.jobs)
        for p in write(doc, a.out_dir):
            print(f"wrote {p}")
        print(f"{len(doc['runs']) + len(doc['convergence'])} runs in {doc['wall_time_s']:.0f} s")
        return 0
    except (AcrobotError, OSError) as exc:
        print(f"control_period.py: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
