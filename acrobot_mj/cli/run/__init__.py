"""The handlers of the ``acrobot-mj`` commands: ``acrobot_mj.cli.run.<command>`` has ``run(args) -> int`` and, for
a command that writes files into a folder, ``outputs(args)`` (the paths, checked before the work). Only
:func:`acrobot_mj.cli.main` imports a handler, once the command is parsed and MUJOCO_GL is settled; a handler
imports the library at its top. What the handlers share beyond :mod:`acrobot_mj.cli._common`:
:func:`controller_from_args`."""

from __future__ import annotations

from acrobot_mj.arm.description import Arm
from acrobot_mj.cli._common import arm_from_args, lossy_refusal, params_from, planned_from_args, trajectory_from
from acrobot_mj.controllers.paper import HybridController
from acrobot_mj.errors import ParameterError
from acrobot_mj.studies.spec import build

__all__ = ["controller_from_args"]


def controller_from_args(args):
    """``(controller, arm)``: the controller a run command runs and the Arm it runs on. ``arm`` is None when the
    two-link Acrobot runner (:func:`acrobot_mj.sim.runner.simulate`, with --param and --model-error) runs it."""
    spec = getattr(args, "controller", None)
    if spec is None:
        planned = planned_from_args(args)
        if planned is not None:
            return planned, planned.arm
        arm = arm_from_args(args)
        if arm.lossless:
            return HybridController(trajectory_from(args), params=params_from(args)), None
        if getattr(args, "param", None) or getattr(args, "model_error", None):
            raise ParameterError(lossy_refusal(args))
        # the paper's method designed on the rigid-body model, run on the arm's own MJCF (its losses and limit)
        return HybridController(trajectory_from(args), params=params_from(args, rigid=True)), arm
    if getattr(args, "plan", None) is not None:
        raise ParameterError("give --controller or --plan, not both (a plan as a controller: --controller"
                             " plan:FILE.json)")
    if (args.p1, args.p2, args.p3) != (0.5, 9.0, 5.0):
        raise ParameterError("--p1 --p2 --p3 set the paper's controller; with --controller, give the trajectory"
                             " in the spec (traj:P1,P2,P3)")
    arm = arm_from_args(args)
    two_link = arm.joints == ("passive", "active")
    if two_link and not arm.lossless and (getattr(args, "param", None) or getattr(args, "model_error", None)):
        raise ParameterError(lossy_refusal(args))
    if two_link and getattr(args, "param", None):
        arm = Arm.from_params(params_from(args), name=arm.name)
    elif getattr(args, "param", None) or getattr(args, "model_error", None):
        raise ParameterError("--param and --model-error change a two-link Acrobot's parameters; for this arm,"
                             " change its TOML file (--arm FILE.toml)")
    controller = build(spec, arm=arm)
    # an arm with a torque limit, damping or friction (which AcrobotParams cannot hold) runs on its own MJCF
    if two_link and arm.lossless and not spec.startswith("plan:"):
        return controller, None
    return controller, arm
