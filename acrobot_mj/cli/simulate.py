"""``acrobot-mj simulate``: one closed-loop run in MuJoCo, its summary and log."""

from __future__ import annotations

from acrobot_mj.cli._common import (float_arg, add_controller_arg, add_initial_state_arg, add_param_args, add_plan_arg, add_trajectory_args,
                                    arm_from_args, arm_rows, controller_from_args, initial_state_from, model_error_from, params_from,
                                    print_json)
from acrobot_mj.cli._format import fields, run_summary, show_progress
from acrobot_mj.controllers.planned import PlannedController
from acrobot_mj.errors import ParameterError


def _cmd_simulate(args) -> int:
    from acrobot_mj.sim.runner import simulate  # CLI start-up: mujoco loads when the command runs, not for --help

    if args.save is not None and not args.save.endswith((".npz", ".csv")):
        raise ParameterError(f"--save must name a .npz or .csv file, got {args.save!r}")
    controller, arm = controller_from_args(args)
    acrobot = arm is None  # the two-link Acrobot of --param / --model-error
    if acrobot:
        params = params_from(args)
        arm, model_error, links = params, model_error_from(args, params), 2
    else:
        model_error, links = None, arm.n
    result = simulate(controller, arm, model_error=model_error, initial_state=initial_state_from(args, 2 * links),
                      duration=args.duration, timestep=args.timestep, progress=show_progress(args))
    plan = controller.plan if isinstance(controller, PlannedController) else None
    if args.save:
        result.log.save(args.save)
    if args.json:
        extra = {"plan": plan.as_dict(), "stabilizer": controller.design} if plan is not None else {}
        print_json({**result.as_dict(), **extra})
    else:
        rows = run_summary(result.summary.as_dict(), timestep=args.timestep)
        if acrobot:
            rows += arm_rows(result)
        else:
            rows.append(("arm", f"{result.arm.name} (joints {'-'.join(result.arm.joints)})"))
        if plan is not None:
            rows.append(("stabilizer", controller.design_note))
        print(fields(rows), end="")
        if args.save:
            print(f"log written to {args.save}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("simulate", help="run the paper's swing-up in MuJoCo and print its summary",
                       description="Closed-loop run from hanging at rest (22): PD tracking (16) of the planned"
                       " trajectory (9), switch to balancing when the state enters the switching box (13), then the"
                       " pole-placement stabilizer (19). RK4 at 1 ms by default. The summary's 'balanced' means"
                       " every entry of the final error (wrapped angles, rates) is within 0.001 rad, rad/s.")
    add_trajectory_args(p)
    p.add_argument("--duration", type=float_arg, default=10.0, help="simulated time [s] (default 10)")
    p.add_argument("--timestep", type=float_arg, default=1e-3, help="physics timestep [s] (default 0.001)")
    p.add_argument("--json", action="store_true", help="print the summary and both arms as one JSON object")
    p.add_argument("--save", metavar="PATH", default=None, help="save the log as .npz or .csv, with what made it (arm, controller, plan, timestep, versions)")
    add_param_args(p, model_error=True)
    add_plan_arg(p)
    add_controller_arg(p)
    add_initial_state_arg(p)
    p.set_defaults(func=_cmd_simulate)
