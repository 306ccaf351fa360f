"""``acrobot-mj view``: a controller on an arm, live in MuJoCo's interactive viewer, in real time."""

from __future__ import annotations

import sys

from acrobot_mj.cli._common import (float_arg, add_controller_arg, add_initial_state_arg, add_param_args, add_plan_arg,
                                    add_trajectory_args, arm_from_args, controller_from_args, initial_state_from,
                                    params_from, print_json)
from acrobot_mj.arm.description import Arm
from acrobot_mj.cli._format import fields, fixed, quantity, state, vector
from acrobot_mj.errors import DivergenceError, ParameterError
from acrobot_mj.viz.live import KEYS, PUSH_DURATION, PUSH_TORQUE, check_display, watch


def _cmd_view(args) -> int:

    if not args.push > 0:
        raise ParameterError(f"--push must be a torque > 0 [N m], got {args.push!r}")
    check_display()  # before the work: no display, or an offscreen MUJOCO_GL, is one line
    controller, arm = controller_from_args(args)
    if arm is None:  # a two-link Acrobot: --arm (default the paper's) with --param
        base = arm_from_args(args)
        arm = Arm.from_params(params_from(args), name=base.name) if args.param else base
    z0 = initial_state_from(args, 2 * arm.n)

    def on_start() -> None:
        width = max(len(k) for k, _ in KEYS)
        print(f"viewing {arm.name} (joints {'-'.join(arm.joints)}); keys:", file=sys.stderr)
        for key, what in KEYS:
            print(f"  {key:<{width}s}  {what}", file=sys.stderr)
        print("  (close the window to quit)" if args.duration is None else
              f"  (the window closes after {args.duration:g} s of simulated time)", file=sys.stderr)

    report = watch(controller, arm=arm, initial_state=z0, duration=args.duration, timestep=args.timestep,
                   speed=args.speed, push_torque=args.push, on_start=on_start)
    if report.diverged is not None:
        raise DivergenceError(report.diverged)
    if args.json:
        print_json(report.as_dict())
    else:
        print(fields([("time", f"{fixed(report.time, args.timestep)} s ({report.steps} steps,"
                               f" {quantity(report.wall_time, 's', sig=3)} of wall time)"),
                      ("state", state(report.state, sig=4)),
                      ("phase", report.phase),
                      ("torque", vector(report.torque, "N m", sig=4)),
                      ("restarts", f"{report.restarts}, pushes: {report.pushes}")]), end="")
    return 0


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
    p.set_defaults(func=_cmd_view)
