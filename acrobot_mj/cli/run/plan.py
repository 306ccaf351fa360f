"""The handler of ``acrobot-mj plan``: a swing-up planned by trajectory optimization, written as a plan file."""

from __future__ import annotations

import sys

from acrobot_mj.cli._common import arm_from_args, print_json
from acrobot_mj.cli._format import fields, show_progress
from acrobot_mj.controllers.trajopt import Settings, plan_swingup


def run(args) -> int:
    arm = arm_from_args(args)
    given = {"cost": args.cost, "nodes": args.nodes, "duration": args.duration, "max_duration": args.max_duration,
             "end_turns": args.end, "torque_limit": args.torque_limit, "time_limit": args.time_limit}
    settings = Settings(**{k: v for k, v in given.items() if v is not None})
    # progress lines on a terminal only (not --json): piped, stderr holds nothing but an error's one line
    progress = (lambda message: print(f"plan: {message}", file=sys.stderr, flush=True)) if show_progress(args) else None
    plan = plan_swingup(arm, settings, progress=progress)
    plan.save(args.out)
    summary = {"arm": arm.name, "out": args.out, "cost": plan.cost, "objective": plan.objective,
               "duration": plan.duration, "peak_torques": abs(plan.torques).max(axis=0).tolist(),
               "torque_limits": plan.settings["torque_limits"], "defect": plan.defect, "solver": plan.solver}
    if args.json:
        print_json(summary)
        return 0
    print(fields([("arm", f"{arm.name} (joints {'-'.join(arm.joints)})"),
                  ("duration", f"{plan.duration:.3f} s"),
                  ("cost", f"{plan.cost}: {plan.objective:.4g}"),
                  ("peak torques", ", ".join(f"{x:.1f}" for x in summary["peak_torques"]) + " N m (limits "
                   + ", ".join(f"{x:g}" for x in summary["torque_limits"]) + ")"),
                  ("verified defect", f"{plan.defect:.2g} (solve_ivp of the planned torques)"),
                  ("solver", f"IPOPT {plan.solver['status']}, {plan.solver['iterations']} iterations,"
                   f" {plan.solver['total_seconds']:.1f} s")]), end="")
    print(f"plan written to {args.out}")
    return 0
