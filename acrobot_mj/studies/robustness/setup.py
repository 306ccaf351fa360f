"""The arm a robustness benchmark runs on (:class:`Setup`) and the scales of its levels.

Scaling to this arm (the paper's (21) is 6.4 times heavier in gravity torque than their design C.1 arm):

* torques (torque-noise sigma, pulse amplitudes, Coulomb friction) x :data:`TORQUE_SCALE` = 6.408, the ratio of
  the largest gravity torques (the upright arm held horizontal about the shoulder: ours 24.5 N m, theirs
  3.8235 N m);
* damping [N m s/rad] x :data:`DAMPING_SCALE` = TORQUE_SCALE x :data:`TIME_SCALE` (a torque per velocity; our arm
  is slower by sqrt of the length ratio, sqrt(3.0 / 0.5) = 2.449);
* times (delay, pulse widths and centres), velocity noise [rad/s] and the dimensionless k are kept.

Other arms (:class:`Setup`): any two-link Acrobot (a built-in arm or a TOML file); the controllers are built for it
(:func:`acrobot_mj.studies.spec.build` with ``arm=``), its elbow ``torque_limit`` clips the applied torque (as
their simulator does, after the torque noise), and its joint damping and friction are the nominal simulated
arm's. Scaled (the default), the torque and damping scales are this arm's (its largest gravity torque over
theirs); ``unscaled=True`` takes their levels exactly: torque-noise sigma 0 ... 1.1 N m, pulses 0.5 ... 5 N m,
damping b1, b2 in -0.1 ... 0.1 N m s/rad and Coulomb friction cf1, cf2 in -0.2 ... 0.2 N m applied with their
friction law ``-(b qdot + cf atan(100 qdot))`` (:class:`acrobot_mj.sim.disturb.JointFriction`), and the delay
truncated to whole steps as theirs; the model category then also varies their motor inertia Ir (0 ... 1e-4
kg m^2 with their gear ratio 6, :class:`acrobot_mj.sim.disturb.MotorInertia`): 10 x 21 runs as theirs. Scaled,
the arm has no motor model and the category is 9 x 21 runs.

The protocol of a run (:data:`PROTOCOLS`), which ``protocol=`` chooses and every result records:

* ``"double_pendulum"`` (the default when unscaled, and of ``acrobot-mj score``): their simulator's step exactly
  -- the controller called once per physics step with the (delayed, noisy) measurement and its torque held over
  the step's four RK4 stages, their random draws, their pulses sampled on the step grid, held, and acting only
  where their plant's input matrix does (diag(0, 1): the elbow);
* ``"acrobot-mj"`` (the default when scaled): the controller at every RK4 stage (the paper's continuous-time
  law), pulses on both joints evaluated at the stage times (``qfrc_applied``), noise drawn only where it is on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from acrobot_mj.arm import paper_model
from acrobot_mj.errors import ParameterError
from acrobot_mj.arm.params import PAPER, AcrobotParams
from acrobot_mj.arm.builtin import DEFAULT, arm_from, ARMS
from acrobot_mj.arm.double_pendulum import benchmark_arm
from acrobot_mj.sim.disturb import PROTOCOLS

__all__ = ["TORQUE_SCALE", "TIME_SCALE", "DAMPING_SCALE", "MODEL_VARIABLES", "THEIR_MODEL_VARIABLES", "PROTOCOLS",
           "MOTOR_INERTIA_RANGE", "GEAR_RATIO", "scales", "Setup", "DEFAULT_SETUP"]


def _dp_params() -> AcrobotParams:
    """Their design C.1 arm (:func:`acrobot_mj.arm.double_pendulum.benchmark_arm`) as AcrobotParams."""
    return benchmark_arm().to_params(inertial_only=True)


def _largest_gravity_torque(params: AcrobotParams = PAPER) -> float:
    k = paper_model.coefficients(params)
    return k.d1 + k.d2


def scales(params: AcrobotParams) -> tuple[float, float, float]:
    """``(torque, time, damping)`` scales from their arm to ``params``: the ratio of the largest gravity torques,
    sqrt of the ratio of the reaches L1 + L2, and their product (a torque per angular velocity) [-]."""
    dp = _dp_params()
    torque = _largest_gravity_torque(params) / _largest_gravity_torque(dp)
    time = math.sqrt((params.L1 + params.L2) / (dp.L1 + dp.L2))
    return torque, time, torque * time


#: their arm to ours (:func:`scales` of the paper's): the torque scale, the ratio of the largest gravity torques
#: 24.5 / 3.8235 = 6.408; the time scale, sqrt of the ratio of the arm lengths L1 + L2, sqrt(3.0 / 0.5) = 2.449;
#: the damping scale (a torque per angular velocity), their product 15.70 [-]
TORQUE_SCALE, TIME_SCALE, DAMPING_SCALE = scales(PAPER)
#: the variables of the model category (their m1r1, I1, m2r2, m2, I2, b1, cf1, b2, cf2; no motor inertia)
MODEL_VARIABLES = ("m1l1", "J1", "m2l2", "m2", "J2", "b1", "c1", "b2", "c2")
#: the variables of the unscaled model category: theirs, with the motor inertia Ir first as their benchmark has it
THEIR_MODEL_VARIABLES = ("Ir",) + MODEL_VARIABLES
#: their motor inertia levels Ir [kg m^2] (``np.linspace(0, 1e-4, 21)``) and gear ratio gr [-]
MOTOR_INERTIA_RANGE = (0.0, 1e-4)
GEAR_RATIO = 6.0


@dataclass(frozen=True)
class Setup:
    """The arm a benchmark runs on and how its disturbance levels are set.

    Attributes:
      arm: the two-link Acrobot (:class:`~acrobot_mj.arm.description.Arm`, passive shoulder, active elbow) the
        controllers are built for and the nominal simulated arm.
      unscaled: their levels exactly (True), or torques and damping scaled to this arm (False).
      protocol: ``"double_pendulum"`` or ``"acrobot-mj"`` (the module docstring); None: theirs when unscaled.

    Derived: :attr:`params` (the arm as :class:`AcrobotParams`, without its torque limit, damping and friction),
    :attr:`torque_limit` (the elbow's [N m] or None), :attr:`damping` and :attr:`friction` (nominal, per joint),
    :attr:`torque_scale` and :attr:`damping_scale` (1 when unscaled).
    """

    arm: object
    unscaled: bool = False
    protocol: str | None = None

    def __post_init__(self) -> None:
        if self.protocol is None:
            object.__setattr__(self, "protocol", "double_pendulum" if self.unscaled else "acrobot-mj")
        if self.protocol not in PROTOCOLS:
            raise ParameterError(f"unknown protocol {self.protocol!r}; allowed: {', '.join(PROTOCOLS)}")

    @classmethod
    def of(cls, arm=None, *, unscaled: bool = False, protocol: str | None = None) -> "Setup":
        """The setup of ``arm``: an Arm, a built-in arm's name or a TOML path (default the paper's).

        Raises:
          ParameterError: an unknown arm or protocol, or an arm that is not a two-link Acrobot.
        """
        the_arm = arm_from(DEFAULT if arm is None else arm)
        if the_arm.joints != ("passive", "active"):
            raise ParameterError(f"the robustness benchmark runs a two-link Acrobot (joints passive-active); arm"
                                 f" {the_arm.name!r} has joints {'-'.join(the_arm.joints)}")
        setup = cls(the_arm, bool(unscaled), protocol)
        setup.params  # noqa: B018 - validates the arm as AcrobotParams
        return setup

    @property
    def params(self) -> AcrobotParams:
        return self.arm.to_params(inertial_only=True)

    @property
    def torque_limit(self):
        return self.arm.links[1].torque_limit

    @property
    def damping(self) -> tuple:
        return tuple(float(k.damping) for k in self.arm.links)

    @property
    def friction(self) -> tuple:
        return tuple(float(k.friction) for k in self.arm.links)

    @property
    def theirs(self) -> bool:
        """Whether runs follow their simulator's step (protocol ``"double_pendulum"``)."""
        return self.protocol == "double_pendulum"

    @property
    def model_variables(self) -> tuple:
        """The varied quantities of the model category: with Ir when unscaled (:data:`THEIR_MODEL_VARIABLES`)."""
        return THEIR_MODEL_VARIABLES if self.unscaled else MODEL_VARIABLES

    @property
    def torque_scale(self) -> float:
        return 1.0 if self.unscaled else scales(self.params)[0]

    @property
    def damping_scale(self) -> float:
        return 1.0 if self.unscaled else scales(self.params)[2]

    def settings(self) -> dict:
        """What a result records of this setup beyond the paper arm's scaled benchmark."""
        return {"arm": self.arm.name, "unscaled": self.unscaled, "protocol": self.protocol,
                "control": "once per step, held over its RK4 stages" if self.theirs else "at every RK4 stage",
                "pulses_act_on": "the elbow (their input matrix diag(0, 1))" if self.theirs else "both joints",
                "torque_limit": self.torque_limit,
                "delay": "int(delay / dt) steps" if self.unscaled else "round(delay / dt) steps",
                "model_variables": list(self.model_variables)}


def _default_setup() -> Setup:
    return Setup(ARMS["paper"])


#: the paper's arm, scaled levels: the benchmark of ``docs/robustness``
DEFAULT_SETUP = _default_setup()
