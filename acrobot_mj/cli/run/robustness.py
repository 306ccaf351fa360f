"""The handler of ``acrobot-mj robustness``: the double_pendulum robustness categories for any controllers."""

from __future__ import annotations

from acrobot_mj.cli._common import print_json
from acrobot_mj.cli._format import show_progress, number
from acrobot_mj.studies.robustness.cases import category_named
from acrobot_mj.studies.robustness.report import output_paths, replot, score_table, write_outputs
from acrobot_mj.studies.robustness.runs import ControllerFactory, check_controller, run_benchmark
from acrobot_mj.studies.robustness.setup import Setup


def outputs(args) -> list:
    """The files ``robustness --out-dir`` (or ``--replot``) writes (checked by the CLI before the runs)."""
    if args.replot is not None:
        files = output_paths(args.replot, ("model",), fmt=args.fmt)  # the model figure only if the JSON has it
        return [files["figure"], files["model_figure"]]
    if not args.out_dir:
        return []
    return list(output_paths(args.out_dir, dict.fromkeys(args.categories), fmt=args.fmt).values())


def run(args) -> int:
    if args.replot is not None:
        for path in replot(args.replot, fmt=args.fmt).values():
            print(f"wrote {path}")
        return 0
    names = list(dict.fromkeys(args.controllers))
    cats = list(dict.fromkeys(args.categories))
    for c in cats:
        category_named(c)
    setup = Setup.of(args.arm, unscaled=args.unscaled, protocol=args.protocol)
    arm = None if args.arm is None else setup.arm
    factories = {n: ControllerFactory(n, arm) for n in names}
    for f in factories.values():
        check_controller(f(), f.spec, setup)  # build once here: a bad controller fails before any worker starts
    results = run_benchmark(factories, categories=cats, n_levels=args.levels, reps=args.reps,
                            profiles=args.profiles, seed=args.seed, jobs=args.jobs, scheduler=args.scheduler,
                            progress=show_progress(args), setup=setup)
    paths = write_outputs(results, args.out_dir, fmt=args.fmt) if args.out_dir else {}
    if args.json:
        print_json({"settings": next(iter(results.values())).settings,
                    "controllers": {n: r.as_dict(curves=False) for n, r in results.items()}})
    else:
        best = max(results, key=lambda n: results[n].overall)
        print(f"{len(results)} controller{'s' * (len(results) > 1)}, {len(cats)} categor{'ies' if len(cats) > 1 else 'y'}"
              f" of {args.levels} levels; highest overall score:"
              f" {best} ({number(results[best].overall, 3)} of 1)")
        print(f"protocol {setup.protocol}: " + ("their simulator's step (the controller once per step, its torque held;"
              " pulses on the elbow only)\n" if setup.theirs else "the controller at every RK4 stage, pulses on"
              " both joints at the stage times\n"))
        print(score_table(results))
        for k, v in paths.items():
            print(f"wrote {v}")
    return 0
