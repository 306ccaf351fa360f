"""The arms of a run: the arm a controller is designed for and the one simulated (:func:`resolve_arms`), from an
:class:`~acrobot_mj.arm.description.Arm`, an AcrobotParams, a controller's own arm or a model error."""

from __future__ import annotations

import dataclasses

from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.arm.description import ACTIVE, PASSIVE, Arm
from acrobot_mj.arm.params import AcrobotParams
from acrobot_mj.errors import ParameterError

__all__ = ["described", "arm_of", "own_arm", "same_body", "resolve_arms", "with_params"]


def described(params: AcrobotParams) -> Arm:
    """The :class:`~acrobot_mj.arm.description.Arm` of ``params``: the built-in Acrobot it is, if any."""
    for arm in ARMS.values():
        if arm.joints == (PASSIVE, ACTIVE) and arm.lossless and arm.to_params() == params:
            return arm
    return Arm.from_params(params, name="two-link Acrobot")


def arm_of(arm) -> Arm:
    """``arm`` as an :class:`~acrobot_mj.arm.description.Arm`: an Arm as it is, an AcrobotParams as
    :func:`described` of it; anything else is refused."""
    if isinstance(arm, Arm):
        return arm
    if isinstance(arm, AcrobotParams):
        return described(arm)
    raise ParameterError(f"arm must be an Arm or an AcrobotParams, got {type(arm).__name__}")


def own_arm(controller) -> Arm | None:
    """The arm the controller is designed for: its ``arm``, else (two-link controllers) its ``params``."""
    own = getattr(controller, "arm", None)
    if isinstance(own, Arm):
        return own
    params = getattr(controller, "params", None)
    return described(params) if isinstance(params, AcrobotParams) else None


def same_body(a: Arm, b: Arm) -> bool:
    """Whether two arms have the same joints, links (masses, lengths, centres of mass, inertias) and gravity: a
    controller's arm beside the arm of a run (joint losses and torque limits aside, which AcrobotParams lacks)."""
    inertial = [(k.mass, k.length, k.com, k.inertia, k.joint) for k in a.links]
    return inertial == [(k.mass, k.length, k.com, k.inertia, k.joint) for k in b.links] and a.gravity == b.gravity


def resolve_arms(controller, arm, model_error, simulated_arm) -> tuple[Arm, Arm]:
    """``(arm, simulated arm)`` of a run: the arm the controller is designed for, and the one to simulate.

    The arm is ``arm``, else the controller's own (every controller of the package carries the arm it is designed
    for), else the paper's; an ``arm`` other than the controller's is refused. The simulated arm is the arm,
    unless ``model_error`` (a mapping name -> value of the AcrobotParams that differ, e.g. ``{"m2": 1.1}``, or a
    whole AcrobotParams or Arm) or ``simulated_arm`` asks for another with the same joints.
    """
    own = own_arm(controller)
    if arm is None:
        arm = own or ARMS["paper"]
    else:
        arm = arm_of(arm)
        if own is not None and not same_body(own, arm):
            raise ParameterError("arm differs from the arm the controller is designed for (controller.arm or"
                                 " controller.params); build the controller for that arm, or pass model_error= to"
                                 " simulate a different arm")
    if model_error is not None and simulated_arm is not None:
        raise ParameterError("give model_error or simulated_arm, not both")
    if model_error is not None:
        if isinstance(model_error, (Arm, AcrobotParams)):
            simulated_arm = model_error
        elif hasattr(model_error, "items"):
            simulated_arm = with_params(arm, model_error)
        else:
            raise ParameterError("model_error must be a mapping name -> value (e.g. {'m2': 1.1}), an AcrobotParams"
                                 f" or an Arm, got {type(model_error).__name__}")
    if simulated_arm is None:
        return arm, arm
    if isinstance(simulated_arm, AcrobotParams):
        simulated_arm = Arm.from_params(simulated_arm, joints=arm.joints, name=arm.name)
    if not isinstance(simulated_arm, Arm) or simulated_arm.joints != arm.joints:
        raise ParameterError("the simulated arm (model_error, simulated_arm) must be an Arm with the same joints as"
                             " the controller's arm")
    return arm, simulated_arm


def with_params(arm: Arm, changes) -> Arm:
    """``arm`` with the AcrobotParams values ``changes`` (two-link arms only), its joints' losses kept."""
    try:
        params = arm.to_params(inertial_only=True)
    except ParameterError:
        raise ParameterError(f"model_error as a mapping names AcrobotParams values (m1, ..., g) of a two-link"
                             f" Acrobot; for the arm {arm.name!r} pass a whole Arm (simulated_arm=)") from None
    try:
        other = Arm.from_params(params.replace(**dict(changes)), joints=arm.joints, name=arm.name)
    except ParameterError as exc:
        raise ParameterError(f"model error: {exc}") from None
    return other.replace(links=tuple(dataclasses.replace(new, damping=old.damping, friction=old.friction,
                                                         torque_limit=old.torque_limit)
                                     for new, old in zip(other.links, arm.links)))
