"""The handler of ``acrobot-mj view``: a controller on an arm, live in MuJoCo's interactive viewer, in real time."""

from __future__ import annotations

import sys

from acrobot_mj.arm.description import Arm
from acrobot_mj.cli._common import arm_from_args, initial_state_from, params_from, print_json
from acrobot_mj.cli._format import fields, fixed, quantity, state, vector
from acrobot_mj.cli.run import controller_from_args
from acrobot_mj.errors import DivergenceError, ParameterError
from acrobot_mj.viz.live import KEYS, check_display, watch


def run(args) -> int:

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
