"""``acrobot-mj simulate``: one closed-loop run in MuJoCo, its summary and log."""

from __future__ import annotations

from acrobot_mj.cli._common import (float_arg, add_control_period_arg, add_controller_arg, add_initial_state_arg,
                                    add_param_args, add_plan_arg, add_trajectory_args)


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
    add_control_period_arg(p)
    p.set_defaults(handler="simulate")  # acrobot_mj.cli.run.simulate runs it
