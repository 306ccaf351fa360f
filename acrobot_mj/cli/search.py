"""``acrobot-mj search map | optimize | verify``: the batched search over (p1, p2, p3)."""

from __future__ import annotations

from acrobot_mj.studies.search import HORIZON, MARGIN_THRESHOLD, map_paths, optimize, pareto_figure, parse_range, run_map, verify, write_csv


_CANDIDATE_KEYS = ("p1", "p2", "p3", "switch_time", "peak_torque", "margin", "mujoco_switched",
                   "mujoco_switch_time", "mujoco_peak_torque", "mujoco_peak_torque_run", "mujoco_balanced")
_REPORT_KEYS = _CANDIDATE_KEYS + ("robustness_1pct",)


def _cmd_map(args) -> int:
    from acrobot_mj.cli._common import print_json

    rep = run_map(args.p1, parse_range(args.p2, "--p2"), parse_range(args.p3, "--p3"), out_dir=args.out_dir,
                  progress=True)
    if args.json:
        print_json(rep)
    else:
        f = rep["fastest"]
        print(f"p1 = {rep['p1']:g}: {rep['switched']} of {rep['evaluated']} candidates switch within {HORIZON:g} s"
              + (" (interrupted)" if rep["interrupted"] else ""))
        if f:
            print(f"fastest with margin >= {rep['threshold']:g}: p2 = {f['p2']:g}, p3 = {f['p3']:g}: switch at"
                  f" {f['switch_time']:.4f} s, peak torque {f['peak_torque']:.1f} N m, margin {f['margin']:.3f}")
        print(f"wrote {rep['png']}\nwrote {rep['csv']}")
    return 130 if rep["interrupted"] else 0


def _map_outputs(args) -> list:
    return list(map_paths(args.p1, args.out_dir))


def _optimize_outputs(args) -> list:
    """pareto_front.csv, optimize_candidates.csv, pareto_front.png in --out-dir."""
    from pathlib import Path

    return [Path(args.out_dir) / name for name in ("pareto_front.csv", "optimize_candidates.csv", "pareto_front.png")]


def _verify_outputs(args) -> list:
    from pathlib import Path

    return [Path(args.out_dir) / "search_verify.csv"]


def _cmd_optimize(args) -> int:
    from acrobot_mj.cli._common import print_json

    res = optimize(max_torque=args.max_torque, budget=args.budget, seed=args.seed, progress=True)
    front_file, cand_file, png_file = _optimize_outputs(args)
    front_csv = write_csv(front_file, res.front, _CANDIDATE_KEYS + ("agrees",))
    cand_csv = write_csv(cand_file, res.candidates, _REPORT_KEYS)
    png = pareto_figure(res, png_file, max_torque=args.max_torque)
    rep = {
        "max_torque": args.max_torque,
        "margin_threshold": MARGIN_THRESHOLD,
        "budget": args.budget,
        "seed": args.seed,
        "evaluated": len(res.evaluations),
        "interrupted": res.interrupted,
        "candidates": [{k: c[k] for k in _REPORT_KEYS} for c in res.candidates],
        "rejected_by_mujoco": len(res.rejected),
        "pareto_front": {"points": len(res.front), "confirmed": sum(r["agrees"] for r in res.front),
                         "csv": str(front_csv), "png": str(png)},
        "candidates_csv": str(cand_csv),
    }
    if args.json:
        print_json(rep)
    else:
        print(f"evaluated {rep['evaluated']} candidates" + (" (interrupted)" if res.interrupted else ""))
        if not res.candidates:
            print(f"no candidate with peak torque <= {args.max_torque:g} N m and margin >= {MARGIN_THRESHOLD:g}"
                  " was confirmed in MuJoCo")
        for c in res.candidates:
            print(f"p = ({c['p1']:.6g}, {c['p2']:.6g}, {c['p3']:.6g}): switch {c['switch_time']:.4f} s (MuJoCo"
                  f" {c['mujoco_switch_time']:.4f} s), peak torque {c['peak_torque']:.1f} N m, margin"
                  f" {c['margin']:.3f}, still switching under 1 % changes of p: {c['robustness_1pct']:.0%}")
        print(f"wrote {png}\nwrote {front_csv}\nwrote {cand_csv}")
    return 130 if res.interrupted else 0


def _cmd_verify(args) -> int:
    from acrobot_mj.cli._common import print_json

    rep = verify(args.samples, seed=args.seed, progress=True)
    path = write_csv(_verify_outputs(args)[0], rep["rows"])
    rep = {k: v for k, v in rep.items() if k != "rows"} | {"csv": str(path)}
    if args.json:
        print_json(rep)
    else:
        for k, v in rep.items():
            print(f"{k:>36s}: {v}")
    return 130 if rep["interrupted"] else 0


#: largest --budget of ``search optimize`` (50 times the default)
MAX_BUDGET = 1_000_000


def register(subparsers) -> None:
    """Add ``search`` with the subcommands ``map``, ``optimize`` and ``verify`` to the CLI."""
    from acrobot_mj.cli._common import SEED_MAX, _float, _int_in, _Parser

    seed = _int_in(0, SEED_MAX)
    max_verify = verify.__kwdefaults__["pool"] // 10  # verify() draws at most a tenth of its pool

    p = subparsers.add_parser("search", help="batched search over the trajectory parameters (p1, p2, p3)",
                              description="Evaluate thousands of (p1, p2, p3) candidates of (9) at once (RK4 at"
                              " 1 ms, the same closed loop and integrator as MuJoCo) and verify reported ones in"
                              " MuJoCo. Ctrl-C stops a long search and keeps what was found.")
    sub = p.add_subparsers(dest="search_command", metavar="SUBCOMMAND", parser_class=_Parser, required=True)

    m = sub.add_parser("map", help="heatmap of the switch time over (p2, p3) at fixed p1, and a CSV",
                       description="Evaluate the grid p2 x p3 at fixed p1; write a heatmap PNG of switch time and"
                       " peak torque (failures grey, (23) and (26) marked) and a CSV of every candidate.")
    m.add_argument("--p1", type=_float, default=0.5, help="p1 in (0, 1) (default 0.5)")
    m.add_argument("--p2", default="1:20:96", metavar="A:B:N", help="p2 range [rad/s], A:B:N (default 1:20:96)")
    m.add_argument("--p3", default="0.5:20:98", metavar="C:D:M", help="p3 range [1/s], C:D:M (default 0.5:20:98)")
    m.add_argument("--out-dir", default="results/search", help="output folder (default results/search)")
    m.add_argument("--json", action="store_true", help="print one JSON object")
    m.set_defaults(func=_cmd_map, outputs=_map_outputs)

    o = sub.add_parser("optimize", help="smallest switch time under a torque limit; Pareto front",
                       description="Latin-hypercube sampling plus local refinement over (p1, p2, p3) for the"
                       f" smallest switch time with peak torque <= --max-torque and margin >= {MARGIN_THRESHOLD:g};"
                       " every reported candidate is re-run in MuJoCo and kept only if MuJoCo agrees. Also writes"
                       " the Pareto front of switch time against peak torque (PNG, CSV).")
    o.add_argument("--max-torque", type=_float, default=180.0, help="peak torque limit [N m] (default 180)")
    o.add_argument("--budget", type=_int_in(100, MAX_BUDGET), default=20000,
                   help=f"candidates to evaluate, 100 to {MAX_BUDGET} (default 20000)")
    o.add_argument("--seed", type=seed, default=0, help="random seed (default 0)")
    o.add_argument("--out-dir", default="results/search", help="output folder (default results/search)")
    o.add_argument("--json", action="store_true", help="print one JSON object")
    o.set_defaults(func=_cmd_optimize, outputs=_optimize_outputs)

    v = sub.add_parser("verify", help="agreement of the batched evaluator with MuJoCo on random candidates",
                       description="Run a stratified random sample of candidates in both the evaluator and"
                       " MuJoCo; print the verdict agreement (all, and above the margin threshold) and the"
                       " largest switch-time difference.")
    v.add_argument("--samples", type=_int_in(2, max_verify), default=200,
                   help=f"candidates to run in MuJoCo, 2 to {max_verify} (default 200)")
    v.add_argument("--seed", type=seed, default=0, help="random seed (default 0)")
    v.add_argument("--out-dir", default="results/search", help="output folder for search_verify.csv")
    v.add_argument("--json", action="store_true", help="print one JSON object")
    v.set_defaults(func=_cmd_verify, outputs=_verify_outputs)


