"""``acrobot-mj view``: a controller on an arm, live in MuJoCo's interactive viewer, in real time."""

from __future__ import annotations

from acrobot_mj.cli._common import (float_arg, add_controller_arg, add_initial_state_arg, add_param_args, add_plan_arg,
                                    add_trajectory_args)
from acrobot_mj.viz.live_keys import KEYS, PUSH_DURATION, PUSH_TORQUE


def register(sub) -> None:
    keys = "; ".join(f"{k}: {v}" for k, v in KEYS)
    p = sub.add_parser("view", help="watch a controller on an arm live in MuJoCo's viewer (needs a display)",
                       description="MuJoCo's interactive viewer running the controller on the arm in real time"
                       f" (RK4). Keys: {keys}. The overlay shows the time, the phase and the motor torques. Needs a"
                       " display (or a virtual X server: xvfb-run -a acrobot-mj view ...).")
    add_trajectory_args(p)
    p.add_argument("--duration", type=float_arg, default=None,
                   help="simulated time [s], then the window closes (default: run until the window is closed)")
    p.add_argument("--timestep", type=float_arg, default=1e-3, help="physics timestep [s] (default 0.001)")
    p.add_argument("--speed", type=float_arg, default=1.0,
                   help="simulated seconds per wall-clock second (default 1: real time; 0.25 is slow motion)")
    p.add_argument("--push", type=float_arg, default=PUSH_TORQUE,
                   help=f"torque of a push [N m], applied for {PUSH_DURATION:g} s (default {PUSH_TORQUE:g})")
    p.add_argument("--json", action="store_true",
                   help="at exit, print the final time, state, phase and torques as one JSON object")
    add_param_args(p)
    add_plan_arg(p)
    add_controller_arg(p)
    add_initial_state_arg(p)
    p.set_defaults(handler="view")  # acrobot_mj.cli.run.view runs it
