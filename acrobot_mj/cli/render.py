"""``acrobot-mj render``: an MP4 (and stills) of any run, rendered offscreen."""

from __future__ import annotations

from acrobot_mj.cli._common import (float_arg, int_in, add_control_period_arg, add_controller_arg, add_initial_state_arg,
                                    add_param_args, add_plan_arg, add_trajectory_args)
from acrobot_mj.viz.options import CAMERA, FPS, HEIGHT, MAX_SIZE, MIN_SIZE, WIDTH


def register(sub) -> None:
    """Add the ``render`` subcommand to the CLI's subparsers."""
    size = int_in(MIN_SIZE, MAX_SIZE)

    p = sub.add_parser("render", help="render the closed-loop swing-up to an MP4 video (offscreen, EGL/OSMesa)",
                       description="Simulates the paper's controller (RK4 at 1 ms) and renders the run offscreen"
                       " (EGL, else OSMesa; MUJOCO_GL is respected) to an H.264 yuv420p MP4 in real time: the"
                       " arm from the side on its stand with the upright target drawn faintly, the endpoint's fading"
                       " trail, time, the controller's phase and the torque on a labelled scale [N m].")
    p.add_argument("--out", required=True, metavar="FILE.mp4", help="output video file (.mp4)")
    add_trajectory_args(p)
    p.add_argument("--duration", type=float_arg, default=8.0, help="simulated and video time [s] (default 8)")
    p.add_argument("--width", type=size, default=WIDTH, help=f"frame width [pixels], even (default {WIDTH})")
    p.add_argument("--height", type=size, default=HEIGHT, help=f"frame height [pixels], even (default {HEIGHT})")
    p.add_argument("--fps", type=float_arg, default=FPS, help=f"frames per second (default {FPS:g})")
    p.add_argument("--camera", default=CAMERA, help=f"camera name (default {CAMERA!r}; the model has side,"
                   " side_close)")
    p.add_argument("--stills", metavar="DIR", default=None,
                   help="also write PNG frames at the start, the switch and the end into DIR")
    add_param_args(p, model_error=True)
    add_plan_arg(p)
    add_controller_arg(p)
    add_initial_state_arg(p)
    add_control_period_arg(p)
    p.set_defaults(handler="render")  # acrobot_mj.cli.run.render runs it
