"""The handler of ``acrobot-mj render``: an MP4 (and stills) of any run, rendered offscreen."""

from __future__ import annotations

from pathlib import Path

from acrobot_mj.cli._common import arm_rows, initial_state_from, model_error_from, params_from, plan_title
from acrobot_mj.cli._format import fields, show_progress
from acrobot_mj.cli.run import controller_from_args
from acrobot_mj.sim.runner import simulate
from acrobot_mj.viz.options import KEY_TIMES, check_options, key_times
from acrobot_mj.viz.style import controller_color
from acrobot_mj.viz.video import render_video


def _still_path(args, name: str) -> Path:
    """The still of ``render --stills DIR`` at the key time ``name``: DIR/<stem of --out>_<name>.png."""
    return Path(args.stills) / f"{Path(args.out).stem}_{name}.png"


def outputs(args) -> list[Path]:
    """The stills ``render`` may write (checked by the CLI with --out before the run)."""
    return [_still_path(args, name) for name in KEY_TIMES] if args.stills is not None else []


def run(args) -> int:
    out = Path(args.out)
    check_options(width=args.width, height=args.height, fps=args.fps, camera=args.camera, path=out)
    controller, arm = controller_from_args(args)
    named = args.controller or f"p = ({args.p1:g}, {args.p2:g}, {args.p3:g})"  # the title of a run without a plan
    if arm is not None:
        result = simulate(controller, arm, initial_state=initial_state_from(args, 2 * arm.n), duration=args.duration,
                          progress=show_progress(args), control_period=args.control_period)
        title = plan_title(controller) if hasattr(controller, "plan") else named
        look = {"arm": arm, "title": title}
    else:
        params = params_from(args)
        result = simulate(controller, params, model_error=model_error_from(args, params),
                          initial_state=initial_state_from(args, 4), duration=args.duration, progress=show_progress(args),
                          control_period=args.control_period)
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
