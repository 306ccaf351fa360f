"""The handler of ``acrobot-mj simulate``: one closed-loop run in MuJoCo, its summary and log."""

from __future__ import annotations

from acrobot_mj.cli._common import arm_rows, initial_state_from, model_error_from, params_from, print_json
from acrobot_mj.cli._format import fields, run_summary, show_progress
from acrobot_mj.cli.run import controller_from_args
from acrobot_mj.controllers.planned import PlannedController
from acrobot_mj.errors import ParameterError
from acrobot_mj.sim.runner import simulate


def run(args) -> int:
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
                      duration=args.duration, timestep=args.timestep, progress=show_progress(args),
                      control_period=args.control_period)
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
