"""``acrobot-mj simulate``: one closed-loop run in MuJoCo, its summary and log."""

from __future__ import annotations

from acrobot_mj.cli._common import (_float, _trajectory_from, add_param_args, add_plan_arg, add_trajectory_args,
                                    model_error_from, params_from, planned_from_args, print_arms, print_json)


def _cmd_simulate(args) -> int:
    from acrobot_mj.controllers.paper import HybridController
    from acrobot_mj.errors import ParameterError
    from acrobot_mj.sim.runner import simulate

    if args.save is not None and not args.save.endswith((".npz", ".csv")):
        raise ParameterError(f"--save must name a .npz or .csv file, got {args.save!r}")
    planned = planned_from_args(args)
    if planned is not None:
        return _simulate_planned(args, planned)
    params = params_from(args)
    controller = HybridController(_trajectory_from(args), params=params)
    result = simulate(controller, model_error=model_error_from(args, params), duration=args.duration,
                      timestep=args.timestep, progress=not args.json)
    if args.save:
        result.log.save(args.save)
    if args.json:
        print_json(result.as_dict())
    else:
        for k, v in result.summary.as_dict().items():
            print(f"{k:>13s}: {v}")
        print_arms(result)
        if args.save:
            print(f"log written to {args.save}")
    return 0


def _simulate_planned(args, controller) -> int:
    """The paper's method on any arm with a plan (--plan): :func:`acrobot_mj.sim.arm_runner.simulate_arm`."""
    from acrobot_mj.sim.arm_runner import simulate_arm

    result = simulate_arm(controller, duration=args.duration, timestep=args.timestep, progress=not args.json)
    if args.save:
        result.log.save(args.save)
    if args.json:
        print_json({**result.as_dict(), "plan": controller.plan.as_dict(), "stabilizer": controller.design})
    else:
        for k, v in result.summary.as_dict().items():
            print(f"{k:>13s}: {v}")
        print(f"{'arm':>13s}: {controller.arm.name} (joints {'-'.join(controller.arm.joints)})")
        print(f"{'stabilizer':>13s}: {controller.design_note}")
        if args.save:
            print(f"log written to {args.save}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("simulate", help="run the paper's swing-up in MuJoCo and print its summary",
                       description="Closed-loop run from the downward position (22): PD tracking (16) of the planned"
                       " trajectory (9), switch (13), pole-placement stabilizer (19). RK4 at 1 ms by default.")
    add_trajectory_args(p)
    p.add_argument("--duration", type=_float, default=10.0, help="simulated time [s] (default 10)")
    p.add_argument("--timestep", type=_float, default=1e-3, help="physics timestep [s] (default 0.001)")
    p.add_argument("--json", action="store_true", help="print the summary and both arms as one JSON object")
    p.add_argument("--save", metavar="PATH", default=None, help="save the log as .npz or .csv")
    add_param_args(p, model_error=True)
    add_plan_arg(p)
    p.set_defaults(func=_cmd_simulate)
