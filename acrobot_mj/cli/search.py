"""``acrobot-mj search map | optimize | verify``: the batched search (:mod:`acrobot_mj.studies.search`) over the plan
of any arm (``--arm``), the paper's (p1, p2, p3) on its arm by default, with the paper's outputs there."""

from __future__ import annotations

from acrobot_mj.cli._format import show_progress, fields, number, quantity

from acrobot_mj.studies.search import (DEFAULT_MAX_TORQUE, HORIZON, MARGIN_THRESHOLD, PARAMS, agreement_stats,
                                       default_max_torque,
                                       evaluate, map_paths, optimize, paper_candidates, parse_range, run_map, verify,
                                       write_csv)
from acrobot_mj.studies.search.common import flat_row
from acrobot_mj.studies.search.maps import paper_base
from acrobot_mj.studies.search.optimizer import PAPER_MAX_TORQUE
from acrobot_mj.studies.search.verification import default_pool
from acrobot_mj.viz.search_figures import pareto_figure
from acrobot_mj._deferred import signals_deferred
from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.cli._common import (arm_from_args, print_json, SEED_MAX, float_arg, int_in, Parser, add_arm_arg,
                                    add_format_arg, add_scheduler_arg)
from acrobot_mj.controllers.planned import Plan, hanging_state
from acrobot_mj.errors import ParameterError


_CANDIDATE_KEYS = ("p1", "p2", "p3", "switch_time", "peak_torque", "margin", "mujoco_switched",
                   "mujoco_switch_time", "mujoco_peak_torque", "mujoco_peak_torque_run", "mujoco_balanced")
_REPORT_KEYS = _CANDIDATE_KEYS + ("robustness_1pct",)


#: the paper's arm runs the 2-link search; any other --arm the search over its plan
_PAPER_ARM = (None, "paper")
#: today's defaults of ``search map`` --p1/--p2/--p3 on the paper's arm
_MAP_DEFAULTS = {"p1": 0.5, "p2": "1:20:96", "p3": "0.5:20:98"}
#: default grid of each parameter in ``search map --arm`` (--x-range / --y-range)
_ARM_RANGES = {"p1": "0.05:0.95:46", "p2": "1:20:96", "p3": "0.5:20:98"}
_ARM_MAP_FLAGS = ("joint", "x", "y", "x_range", "y_range", "plan")
#: default --budget: the paper's arm, and any other arm
PAPER_BUDGET, ARM_BUDGET = 20000, 2000


def _where(args) -> dict:
    """Where the work runs: --jobs and --scheduler as keywords of the search functions."""
    return {"jobs": args.jobs, "scheduler": args.scheduler}


def _clock(args) -> dict:
    """The closed loop's clock: --timestep and --control-period as keywords of the search functions."""
    return {"timestep": args.timestep, "control_period": args.control_period}


def _clock_text(clock: dict) -> str:
    """``RK4 1 ms`` or ``RK4 2 ms, torque held 2 ms``: how the closed loop was integrated."""
    held = clock["control_period"]
    return f"RK4 {1e3 * clock['timestep']:g} ms" + ("" if held is None else f", torque held {1e3 * held:g} ms")


def _is_paper(args) -> bool:
    return args.arm in _PAPER_ARM


def _slug(args) -> str:
    """The arm's name in file names: the built-in name, or the TOML file's stem."""
    from pathlib import Path

    return args.arm if args.arm in ARMS else Path(args.arm).stem


def _paper_map_args(args) -> None:
    """Refuse the flags of ``map --arm`` on the paper's arm; fill in today's defaults of --p1/--p2/--p3."""
    given = [f for f in _ARM_MAP_FLAGS if getattr(args, f) is not None]
    if given:
        raise ParameterError(f"--{given[0].replace('_', '-')} is for --arm other than the paper's; on the paper's arm"
                             " use --p1 (a value) and --p2, --p3 (ranges A:B:N)")
    for k, v in _MAP_DEFAULTS.items():
        if getattr(args, k) is None:
            setattr(args, k, v)


def _arm_map_setup(args):
    """(arm, base plan rows, joint, x, y, xs, ys) of ``search map --arm``; bad input raises ParameterError."""
    import math

    import numpy as np

    given = [k for k in _MAP_DEFAULTS if getattr(args, k) is not None]
    if given:
        raise ParameterError(f"--{given[0]} is for the paper's arm; with --arm give the map's parameters with --joint,"
                             " --x, --y, --x-range, --y-range and the others with --plan")
    arm = arm_from_args(args)
    joint = args.joint if args.joint is not None else arm.active[0] + 1
    if joint - 1 not in arm.active:
        raise ParameterError(f"--joint {joint}: not an active joint of {arm.name!r}; active joints:"
                             f" {', '.join(str(j + 1) for j in arm.active)}")
    x, y = args.x or "p2", args.y or "p3"
    if x not in PARAMS or y not in PARAMS or x == y:
        raise ParameterError(f"--x and --y must be two different ones of {', '.join(PARAMS)}, got {x!r} and {y!r}")
    xs = parse_range(args.x_range or _ARM_RANGES[x], "--x-range")
    ys = parse_range(args.y_range or _ARM_RANGES[y], "--y-range")
    if args.plan:
        plan = Plan.load(args.plan, arm=arm)
        start = hanging_state(arm)
        for j, t in zip(plan.joints, plan.trajectories):
            if abs(t.q2s - start[j]) > 1e-12:
                raise ParameterError(f"--plan {args.plan}: joint {j + 1} starts at {t.q2s!r} rad; the map starts from"
                                     f" the arm hanging at rest, where it is {start[j]!r} rad")
        base = [[t.p1, t.p2, t.p3, round(t.q2e / (2 * math.pi))] for t in plan.trajectories]
    else:
        base = [[0.5, 9.0, 5.0, -1]] * len(arm.active)  # the paper's (26) on every active joint
    return arm, np.array(base, dtype=float), joint, x, y, xs, ys


def _arm_map_paths(args) -> list:
    from pathlib import Path

    joint = args.joint if args.joint is not None else arm_from_args(args).active[0] + 1
    stem = f"search_map_{_slug(args)}_joint{joint}_{args.x or 'p2'}_{args.y or 'p3'}"
    return [Path(args.out_dir) / f"{stem}.csv", Path(args.out_dir) / f"{stem}.{args.fmt}"]


def _cmd_map(args) -> int:
    paper = _is_paper(args)
    if paper:
        _paper_map_args(args)
        xs, ys = parse_range(args.p2, "--p2"), parse_range(args.p3, "--p3")
        arm, base, joint, x, y = arm_from_args(args), paper_base(args.p1, xs, ys), 2, "p2", "p3"
        csv_path, png_path = map_paths(args.p1, args.out_dir, fmt=args.fmt)
    else:
        arm, base, joint, x, y, xs, ys = _arm_map_setup(args)
        csv_path, png_path = _arm_map_paths(args)
    rep = run_map(arm, base, joint, x, y, xs, ys, csv_path=csv_path, png_path=png_path, paper=paper,
                  progress=show_progress(args), **_where(args), **_clock(args))
    if args.json:
        print_json(rep)
    else:
        f = rep["fastest"]
        where = f"p1 = {rep['p1']:g}" if paper else f"{arm.name}, joint {joint}, ({x}, {y})"
        print(f"{where}: {rep['switched']} of {rep['evaluated']} candidates switch within {HORIZON:g} s"
              f" ({_clock_text(rep)})" + (" (interrupted)" if rep["interrupted"] else ""))
        if f and paper:
            print(f"fastest with margin >= {rep['threshold']:g}: p2 = {f['p2']:g}, p3 = {f['p3']:g}: switch at"
                  f" {f['switch_time']:.3f} s, peak torque {f['peak_torque']:.1f} N m, margin {f['margin']:.3f}")
        elif f:
            peaks = ", ".join(f"{v:.1f}" for k, v in f.items() if k.startswith("peak_torque"))
            print(f"fastest with margin >= {rep['threshold']:g}: {x} = {f[x]:g}, {y} = {f[y]:g}: switch at"
                  f" {f['switch_time']:.3f} s, peak torques [{peaks}] N m, margin {f['margin']:.3f}")
        print(f"wrote {rep['png']}\nwrote {rep['csv']}")
    return 130 if rep["interrupted"] else 0


def _map_outputs(args) -> list:
    if not _is_paper(args):
        return _arm_map_paths(args)
    return list(map_paths(_MAP_DEFAULTS["p1"] if args.p1 is None else args.p1, args.out_dir, fmt=args.fmt))


def _optimize_outputs(args) -> list:
    """pareto_front.csv, optimize_candidates.csv, pareto_front.png in --out-dir; with --arm,
    optimize_candidates_<arm>.csv and plan_1.json ... plan_<top>.json."""
    from pathlib import Path

    if not _is_paper(args):
        return [Path(args.out_dir) / f"optimize_candidates_{_slug(args)}.csv"] + _plan_paths(args)
    return [Path(args.out_dir) / name for name in ("pareto_front.csv", "optimize_candidates.csv",
                                                    f"pareto_front.{args.fmt}")]


def _plan_paths(args) -> list:
    """plan_1.json ... plan_<top>.json in --out-dir: the plan files ``search optimize --arm`` may write."""
    from pathlib import Path

    return [Path(args.out_dir) / f"plan_{rank}.json" for rank in range(1, optimize.__kwdefaults__["top"] + 1)]


def _write_plans(args, plans: list, write_candidates) -> tuple[list, object]:
    """Write ``plans`` (one :class:`Plan` per rank) as plan_<rank>.json and the candidates file
    (``write_candidates(paths) -> path``), and remove the plan files of a previous run that this run did not
    replace (plan_<rank>.json of a higher rank that hold a plan; any other file stays): the folder's plans are
    exactly this run's. Signals wait until all is done. Returns (plan paths, candidates path)."""
    names = _plan_paths(args)
    with signals_deferred():  # an interrupted write would leave this run's plans beside the last one's
        paths = [plan.save(path) for path, plan in zip(names, plans)]
        written = write_candidates(paths)
        for stale in names[len(plans):]:
            try:
                Plan.load(stale)
            except ParameterError:  # missing, or not a plan: not a file of this command
                continue
            stale.unlink()
    return paths, written


def _verify_outputs(args) -> list:
    from pathlib import Path

    if not _is_paper(args):
        return [Path(args.out_dir) / f"search_verify_{_slug(args)}.csv"]
    return [Path(args.out_dir) / "search_verify.csv"]


_ARM_CANDIDATE_KEYS = ("rank", "params", "switch_time", "peak_torque", "margin", "mujoco_switched",
                       "mujoco_switch_time", "mujoco_peak_torque", "mujoco_peak_torque_run", "mujoco_balanced",
                       "robustness_1pct", "plan_file")


def _cmd_optimize(args) -> int:
    paper = _is_paper(args)
    arm = arm_from_args(args)
    args.budget = (PAPER_BUDGET if paper else ARM_BUDGET) if args.budget is None else args.budget
    max_torque = default_max_torque(arm) if args.max_torque is None else args.max_torque
    res = optimize(arm, max_torque=max_torque, budget=args.budget, seed=args.seed, front_size=25 if paper else 0,
                   progress=show_progress(args), **_where(args), **_clock(args))
    if paper:
        return _paper_optimize_report(args, res, max_torque)
    cand_file = _optimize_outputs(args)[0]
    cands = [{"rank": rank, "plan": c["plan"]} | {k: c[k] for k in _ARM_CANDIDATE_KEYS[1:-1]}
             for rank, c in enumerate(res.candidates, 1)]

    def write_candidates(paths):
        for c, path in zip(cands, paths):
            c["plan_file"] = str(path)
        return write_csv(cand_file, cands, _ARM_CANDIDATE_KEYS)

    _, cand_csv = _write_plans(args, [Plan.from_dict(c["plan"]) for c in cands], write_candidates)
    rep = {
        "arm": arm.name,
        "max_torque": max_torque,
        "torque_limit": "per motor, the same for every motor",
        "margin_threshold": MARGIN_THRESHOLD,
        "budget": args.budget,
        "seed": args.seed,
        **_clock(args),
        "evaluated": len(res.evaluations),
        "switched": int(res.evaluations.switched.sum()),
        "interrupted": res.interrupted,
        "candidates": cands,
        "rejected_by_mujoco": len(res.rejected),
        "candidates_csv": str(cand_csv),
    }
    if args.json:
        print_json(rep)
    else:
        print(f"{arm.name}: evaluated {rep['evaluated']} plans, {rep['switched']} switch ({_clock_text(rep)})"
              + (" (interrupted)" if res.interrupted else ""))
        if not cands:
            print(f"no plan with every motor's peak torque <= {max_torque:g} N m and margin >= {MARGIN_THRESHOLD:g}"
                  " was confirmed in MuJoCo")
        for c in cands:
            peaks = ", ".join(f"{v:.1f}" for v in c["peak_torque"])
            print(f"{c['rank']}: switch {c['switch_time']:.3f} s (MuJoCo {c['mujoco_switch_time']:.3f} s), peak torques"
                  f" [{peaks}] N m, margin {c['margin']:.3f}, still switching under 1 % changes:"
                  f" {c['robustness_1pct']:.0%}; plan {c['plan_file']}")
        print(f"wrote {cand_csv}")
    return 130 if res.interrupted else 0


def _paper_optimize_report(args, res, max_torque: float) -> int:
    """The outputs of ``search optimize`` on the paper's arm: the Pareto front (CSV, figure), the candidates."""
    front_file, cand_file, png_file = _optimize_outputs(args)
    front, cands = [flat_row(r) for r in res.front], [flat_row(r) for r in res.candidates]
    front_csv = write_csv(front_file, front, _CANDIDATE_KEYS + ("agrees",))
    cand_csv = write_csv(cand_file, cands, _REPORT_KEYS)
    ev = res.evaluations
    ok = ev.switched & (ev.margin >= MARGIN_THRESHOLD)
    p26 = evaluate(arm_from_args(args), paper_candidates([0.5, 9.0, 5.0]), **_clock(args))
    png = pareto_figure(ev.switch_time[ok], ev.peak_torque[ok, 0], front, cands[0] if cands else None,
                        (p26.switch_time[0], p26.peak_torque[0, 0]), png_file, max_torque=max_torque,
                        threshold=MARGIN_THRESHOLD)
    rep = {
        "max_torque": max_torque,
        "margin_threshold": MARGIN_THRESHOLD,
        "budget": args.budget,
        "seed": args.seed,
        **_clock(args),
        "evaluated": len(ev),
        "interrupted": res.interrupted,
        "candidates": [{k: c[k] for k in _REPORT_KEYS} for c in cands],
        "rejected_by_mujoco": len(res.rejected),
        "pareto_front": {"points": len(front), "confirmed": sum(r["agrees"] for r in front),
                         "csv": str(front_csv), "png": str(png)},
        "candidates_csv": str(cand_csv),
    }
    if args.json:
        print_json(rep)
    else:
        print(f"evaluated {rep['evaluated']} candidates ({_clock_text(rep)})"
              + (" (interrupted)" if res.interrupted else ""))
        if not cands:
            print(f"no candidate with peak torque <= {max_torque:g} N m and margin >= {MARGIN_THRESHOLD:g}"
                  " was confirmed in MuJoCo")
        for c in cands:
            print(f"p = ({c['p1']:.6g}, {c['p2']:.6g}, {c['p3']:.6g}): switch {c['switch_time']:.3f} s (MuJoCo"
                  f" {c['mujoco_switch_time']:.3f} s), peak torque {c['peak_torque']:.1f} N m, margin"
                  f" {c['margin']:.3f}, still switching under 1 % changes of p: {c['robustness_1pct']:.0%}")
        print(f"wrote {png}\nwrote {front_csv}\nwrote {cand_csv}")
    return 130 if res.interrupted else 0


def _cmd_verify(args) -> int:
    rep = verify(arm_from_args(args), args.samples, seed=args.seed, progress=show_progress(args), **_where(args),
                 **_clock(args))
    rows = rep.pop("rows")
    if _is_paper(args):  # the paper's rows: p1, p2, p3 and one torque
        rows = [flat_row(r) for r in rows]
        rep = {k: v for k, v in rep.items() if k != "arm"} | agreement_stats(rows, threshold=rep["threshold"])
    path = write_csv(_verify_outputs(args)[0], rows)
    rep = rep | {"csv": str(path)}
    if args.json:
        print_json(rep)
    else:
        print(_verify_text(rep), end="")
    return 130 if rep["interrupted"] else 0


def _verify_text(rep: dict) -> str:
    """``search verify`` for a person: the agreement first, then each disagreement, then the file."""
    def share(x, of) -> str:
        return "none to compare" if x is None else f"{number(100 * x, 3)} % of {of}"

    dt = rep["max_switch_time_difference"]
    head = f"{rep['samples']} candidates run in both the evaluator and MuJoCo" + (
        f" ({rep['arm']})" if "arm" in rep else "") + (" (interrupted)" if rep["interrupted"] else "")
    rows = [("verdict agreement", share(rep["verdict_agreement"], rep["samples"])),
            (f"agreement at |margin| >= {rep['threshold']:g}", share(rep["verdict_agreement_above_threshold"],
                                                         rep["above_threshold"])),
            ("switched", f"{rep['switched']} in the evaluator, {rep['mujoco_switched']} in MuJoCo"),
            ("max switch-time difference", "none (no run switched in both)" if dt is None
             else quantity(1e3 * dt, "ms", sig=3)),
            ("disagreements", str(len(rep["disagreements"]))),
            ("seed, pool, horizon", f"{rep['seed']}, {rep['pool']}, {quantity(rep['horizon'], 's')}"),
            ("closed loop", _clock_text(rep))]
    lines = [head + ":\n", fields(rows, indent=2)]
    for d in rep["disagreements"]:
        where = ", ".join(f"{k} = {number(v, 5)}" for k, v in d.items() if k in ("p1", "p2", "p3"))
        if "params" in d:
            where = f"plan {d['params']}"
        lines.append(f"  disagrees: {where}; margin {number(d['margin'], 3)}, switch"
                     f" {quantity(d['switch_time'], 's', resolution=1e-3)} (MuJoCo"
                     f" {quantity(d['mujoco_switch_time'], 's', resolution=1e-3)})\n")
    lines.append(f"wrote {rep['csv']}\n")
    return "".join(lines)


#: largest --budget of ``search optimize`` (50 times the default)
MAX_BUDGET = 1_000_000


def register(subparsers) -> None:
    """Add ``search`` with the subcommands ``map``, ``optimize`` and ``verify`` to the CLI."""
    seed = int_in(0, SEED_MAX)

    def add_where(q) -> None:
        q.add_argument("--jobs", type=int_in(1, 64), default=1,
                       help="worker processes of a local Dask cluster, 1 to 64, never more than the chunks of 1024"
                       " candidates (default 1: this process, whose batched kernel already uses every core)")
        add_scheduler_arg(q)

    def add_clock(q) -> None:
        q.add_argument("--timestep", type=float_arg, default=1e-3,
                       help="RK4 step [s] of the evaluator and of the MuJoCo runs (default 0.001)")
        q.add_argument("--control-period", type=float_arg, default=None, metavar="SECONDS",
                       help="the controller's sampling period [s], a whole number of timesteps: the law at the start"
                       " of every period, its torque held over the period (e.g. 0.002 with --timestep 0.002:"
                       " the double_pendulum project's 500 Hz); default: the law at every RK4 stage")
    max_verify = default_pool("paper") // 10  # verify() draws at most a tenth of its pool

    p = subparsers.add_parser("search", help="batched search over the trajectory parameters (p1, p2, p3)",
                              description="Evaluate thousands of (p1, p2, p3) candidates of the planned trajectory (9) at once (RK4 at"
                              " --timestep, 1 ms by default, the same closed loop and integrator as MuJoCo, the"
                              " controller at every stage or held over --control-period) and verify reported ones in"
                              " MuJoCo. Ctrl-C stops a long search and keeps what was found.")
    sub = p.add_subparsers(dest="search_command", metavar="SUBCOMMAND", parser_class=Parser, required=True)

    m = sub.add_parser("map", help="heatmap of the switch time over (p2, p3) at fixed p1, and a CSV",
                       description="Evaluate the grid p2 x p3 at fixed p1; write a heatmap of switch time and"
                       " peak torque (failures grey, the paper's p = (0.5, 4, 8) (23) and p = (0.5, 9, 5) (26) marked) and a CSV of every candidate. With --arm"
                       " (not the paper's): any two of p1, p2, p3 (--x, --y) of one active joint (--joint) on a grid,"
                       " every other parameter from --plan (default the paper's p = (0.5, 9, 5) (26) with end turns -1 on every active joint).")
    add_arm_arg(m)
    m.add_argument("--p1", type=float_arg, default=None, help="p1 in (0, 1) (default 0.5); the paper's arm only")
    m.add_argument("--p2", default=None, metavar="A:B:N",
                   help="p2 range [rad/s], A:B:N (default 1:20:96); the paper's arm only")
    m.add_argument("--p3", default=None, metavar="C:D:M",
                   help="p3 range [1/s], C:D:M (default 0.5:20:98); the paper's arm only")
    m.add_argument("--joint", type=int_in(1, 64), default=None,
                   help="with --arm: the active joint whose parameters are mapped (default the first active one)")
    m.add_argument("--x", choices=("p1", "p2", "p3"), default=None,
                   help="with --arm: the parameter along x (default p2)")
    m.add_argument("--y", choices=("p1", "p2", "p3"), default=None,
                   help="with --arm: the parameter along y (default p3)")
    m.add_argument("--x-range", default=None, metavar="A:B:N",
                   help="with --arm: the grid of --x, A:B:N (default p1 0.05:0.95:46, p2 1:20:96, p3 0.5:20:98)")
    m.add_argument("--y-range", default=None, metavar="C:D:M",
                   help="with --arm: the grid of --y (defaults as --x-range)")
    m.add_argument("--plan", default=None, metavar="FILE.json",
                   help="with --arm: the plan giving every other parameter (default the paper's (26), p = (0.5, 9,"
                   " 5), end turns -1, on every active joint)")
    m.add_argument("--out-dir", default="results/search", help="output folder (default results/search)")
    m.add_argument("--json", action="store_true", help="print one JSON object")
    add_format_arg(m)
    add_where(m)
    add_clock(m)
    m.set_defaults(func=_cmd_map, outputs=_map_outputs)

    o = sub.add_parser("optimize", help="smallest switch time under a torque limit; Pareto front",
                       description="Latin-hypercube sampling plus local refinement over (p1, p2, p3) for the"
                       f" smallest switch time with peak torque <= --max-torque and margin >= {MARGIN_THRESHOLD:g};"
                       " every reported candidate is re-run in MuJoCo and kept only if MuJoCo agrees. Also writes"
                       " the Pareto front of switch time against peak torque (a figure, a CSV). With --arm (not the"
                       " paper's), the search is over the arm's plan (p1, p2, p3 and the end turns of each active"
                       " joint); it writes plan_<rank>.json, one per verified plan, for simulate --plan.")
    add_arm_arg(o)
    o.add_argument("--max-torque", type=float_arg, default=None,
                   help=f"peak torque limit [N m] of every motor (default {PAPER_MAX_TORQUE:g} on the paper's arm;"
                   " on any other --arm the smallest torque_limit of its motors, or"
                   f" {DEFAULT_MAX_TORQUE:g} where none sets one)")
    o.add_argument("--budget", type=int_in(100, MAX_BUDGET), default=None,
                   help=f"candidates to evaluate, 100 to {MAX_BUDGET} (default {PAPER_BUDGET} on the paper's arm,"
                   f" {ARM_BUDGET} on any other --arm, whose evaluator takes about 15 times longer per step)")
    o.add_argument("--seed", type=seed, default=0, help="random seed (default 0)")
    o.add_argument("--out-dir", default="results/search", help="output folder (default results/search)")
    o.add_argument("--json", action="store_true", help="print one JSON object")
    add_format_arg(o)
    add_where(o)
    add_clock(o)
    o.set_defaults(func=_cmd_optimize, outputs=_optimize_outputs)

    v = sub.add_parser("verify", help="agreement of the batched evaluator with MuJoCo on random candidates",
                       description="Run a stratified random sample of candidates in both the evaluator and"
                       " MuJoCo; print the verdict agreement (all, and above the margin threshold) and the"
                       " largest switch-time difference. With --arm (not the paper's): random plans of that arm"
                       " (a pool of 4000; p1, p2, p3 of each active joint uniform in the search box, end turns -1, 0"
                       " or 1), run with PlannedController in MuJoCo.")
    add_arm_arg(v)
    v.add_argument("--samples", type=int_in(2, max_verify), default=200,
                   help=f"candidates to run in MuJoCo, 2 to {max_verify} (default 200)")
    v.add_argument("--seed", type=seed, default=0, help="random seed (default 0)")
    v.add_argument("--out-dir", default="results/search", help="output folder for search_verify.csv")
    v.add_argument("--json", action="store_true", help="print one JSON object")
    add_where(v)
    add_clock(v)
    v.set_defaults(func=_cmd_verify, outputs=_verify_outputs)


