"""``acrobot-mj render``: an MP4 (and stills) of any run, rendered offscreen."""

from __future__ import annotations

from pathlib import Path

from acrobot_mj.cli._format import fields, show_progress

from acrobot_mj.viz.options import CAMERA, FPS, HEIGHT, KEY_TIMES, MAX_SIZE, MIN_SIZE, WIDTH, check_options, key_times
from acrobot_mj.viz.video import render_video
from acrobot_mj.cli._common import (controller_from_args, initial_state_from, model_error_from, params_from, plan_title,
                                    arm_rows, float_arg, int_in, add_controller_arg, add_initial_state_arg,
                                    add_param_args, add_plan_arg, add_trajectory_args)
from acrobot_mj.viz.style import controller_color


def _still_path(args, name: str) -> Path:
    """The still of ``render --stills DIR`` at the key time ``name``: DIR/<stem of --out>_<name>.png."""
    return Path(args.stills) / f"{Path(args.out).stem}_{name}.png"


def _outputs(args) -> list[Path]:
    """The stills ``render`` may write (checked by the CLI with --out before the run)."""
    return [_still_path(args, name) for name in KEY_TIMES] if args.stills is not None else []


def _cmd_render(args) -> int:
    out = Path(args.out)
    check_options(width=args.width, height=args.height, fps=args.fps, camera=args.camera, path=out)
    controller, arm = controller_from_args(args)
    named = args.controller or f"p = ({args.p1:g}, {args.p2:g}, {args.p3:g})"  # the title of a run without a plan
    from acrobot_mj.sim.runner import simulate  # MUJOCO_GL: mujoco loads after check_options chose the OpenGL backend

    if arm is not None:
        result = simulate(controller, arm, initial_state=initial_state_from(args, 2 * arm.n), duration=args.duration,
                          progress=show_progress(args))
        title = plan_title(controller) if hasattr(controller, "plan") else named
        look = {"arm": arm, "title": title}
    else:
        params = params_from(args)
        result = simulate(controller, params, model_error=model_error_from(args, params),
                          initial_state=initial_state_from(args, 4), duration=args.duration, progress=show_progress(args))
        look = {"params": result.simulated_arm.to_params(inertial_only=True), "title": named}
    stills = {}
    if args.stills is not None:
        stills = {_still_path(args, name): t for name, t in key_times(result.log).items()}
    if args.controller:
        look["color"] = controller_color(args.controller)
    info = render_video(result.log, out, width=args.width, height=args.height, fps=args.fps, camera=args.camera,
                        stills=stills, progress=show_progress(args), **look)
    s = result.summary
    switch = f"switched at {s.switch_time:.3f} s" if s.switched else "never switched"
    peak = ", ".join(f"{x:.1f}" for x in s.peak_torque)
    print(f"wrote {info.path} ({info.frames} frames, {info.width}x{info.height}, {info.fps:g} frames/s,"
          f" {info.duration:g} s, H.264 yuv420p) in {info.render_seconds:.1f} s; {switch},"
          f" peak torque {peak} N m")
    for p, t in info.stills.items():
        print(f"wrote {p} (t = {t:.3f} s)")
    if arm is None:
        print(fields(arm_rows(result)), end="")
    return 0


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
    p.set_defaults(func=_cmd_render, outputs=_outputs)  # the CLI chooses the GL backend first (cli._GL_COMMANDS)
