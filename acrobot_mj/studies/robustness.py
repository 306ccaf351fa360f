"""Robustness benchmark in the form of the double_pendulum project's robustness leaderboard v2 (acrobot).

Followed source (dfki-ric-underactuated-lab/double_pendulum, commits in ``docs/research/baselines.md`` 2.2):
``leaderboard/acrobot/robustness_v2/benchmark_controller.py`` (settings), ``src/python/double_pendulum/analysis/
benchmark.py`` (class ``benchmarker``), ``analysis/benchmark_scores.py`` (``get_scores``),
``simulation/simulation.py`` and ``simulation/perturbations.py``, and ``leaderboard/acrobot/robustness_v2/
create_leaderboard.py`` (the overall score = the mean of the six category scores).

Categories (21 levels each). Every controller is designed for the paper's arm (21); only the ``model`` category
simulates another arm (a model error), the others change the signal path:

* ``model`` (model error): m1 l1, J1, m2 l2, m2, J2 of the simulated arm scaled by 0.75 ... 1.25 one at a time,
  and joint damping b1, b2 and Coulomb friction c1, c2 of the simulated arm; 1 run per level; score = successes /
  runs over all 9 x 21.
* ``velocity_noise``: Gaussian noise on the measured q1dot, q2dot, sigma = 0 ... 0.5 rad/s; 10 runs per level;
  a level passes when more than half its runs succeed; score = passing levels / levels.
* ``torque_noise``: Gaussian noise on the applied torque, sigma = 0 ... 1.1 N m x :data:`TORQUE_SCALE`; 10 runs
  per level; scored like velocity noise.
* ``torque_response``: first-order response ``tau = tau_last + k (tau_c - tau_last)``, k = 0.1 ... 2.0; 1 run per
  level; score = successes / runs.
* ``delay``: measurement delay 0 ... 0.04 s (whole physics steps); 1 run per level; successes / runs.
* ``perturbation``: 50 random profiles of 6 Gaussian torque pulses (3 on each joint, the passive one too),
  |a| = 0.5 ... 5 N m x :data:`TORQUE_SCALE`, sigma = 0.05 ... 0.1 s; successes / runs.

A run succeeds when its final state is within double_pendulum's tolerance of the upright target
(``check_only_final_state=True``, eps = [0.35, 0.35, 1.0, 1.0]; strict inequalities on the wrapped angles and the
velocities). The strict score uses the paper's box (13) instead (0.05 rad, 0.05 rad, 0.1 rad/s, 0.1 rad/s).

Scaling to this arm (the paper's (21) is 6.4 times heavier in gravity torque than their design C.1 arm):

* torques (torque-noise sigma, pulse amplitudes, Coulomb friction) x :data:`TORQUE_SCALE` = 6.408, the ratio of
  the largest gravity torques (the upright arm held horizontal about the shoulder: ours 24.5 N m, theirs
  3.8235 N m);
* damping [N m s/rad] x :data:`DAMPING_SCALE` = TORQUE_SCALE x :data:`TIME_SCALE` (a torque per velocity; our arm
  is slower by sqrt of the length ratio, sqrt(3.0 / 0.5) = 2.449);
* times (delay, pulse widths and centres), velocity noise [rad/s] and the dimensionless k are kept.

Departures from theirs (each also in the docstring of the piece it concerns):

* damping and friction: levels 0 ... max instead of their -max ... +max (MuJoCo's damping and frictionloss are
  >= 0; a negative friction is an energy source no arm has);
* no torque limit in the simulator: their 6 N m (38 N m here) would rule out the paper's method (282 N m); a
  controller's own limit (Spong's 20 N m) stays;
* timestep 2 ms and 10 s like theirs, but MuJoCo RK4 calls the controller at each stage; noise and delayed
  measurements are held over the step (see :mod:`acrobot_mj.sim.disturb`); the pulses are evaluated at the stage
  times (theirs: held over the step);
* the delay is rounded to whole steps (theirs truncates, ``int(delay / dt)``; at their 21 levels and 2 ms the
  steps are the same);
* their random numbers come from an unseeded global generator; ours from ``numpy.random.SeedSequence(seed)``,
  one child per run, so that a benchmark is reproducible run by run.

How each model quantity maps to this arm. Their model parameters are about the joint axes (pivot inertia I,
``m r`` with r the centre-of-mass distance); ours are about the centre of mass. Only four combinations enter the
equations of motion (3)-(5): the lumped coefficients ``a, b = m2 L1 l2, c, d1`` (and ``d2 = g b / L1``) of
:class:`acrobot_mj.arm.paper_model.Coefficients`. A variation is therefore defined, as theirs, by what it does to those
coefficients -- e.g. their m2 r2 scales ``b`` and ``d2`` and leaves the pivot inertias and masses alone -- and
the simulated arm is a physically valid arm (every mass, distance and inertia > 0, lengths unchanged) with exactly
those coefficients (:func:`equivalent_arm`). Moving the centre of mass with the pivot inertia fixed would need a
negative J2 above 1.15 x m2 l2, and scaling the pivot inertia of link 1 by 0.75 would need J1 < 0 at l1 = 0.5.

Other arms (:class:`Setup`): any two-link Acrobot (a built-in arm or a TOML file); the controllers are built for it
(:func:`acrobot_mj.studies.spec.build` with ``arm=``), its elbow ``torque_limit`` clips the applied torque (as
their simulator does, after the torque noise), and its joint damping and friction are the nominal simulated
arm's. Scaled (the default), the torque and damping scales are this arm's (its largest gravity torque over
theirs); ``unscaled=True`` takes their levels exactly: torque-noise sigma 0 ... 1.1 N m, pulses 0.5 ... 5 N m,
damping b1, b2 in -0.1 ... 0.1 N m s/rad and Coulomb friction cf1, cf2 in -0.2 ... 0.2 N m applied with their
friction law ``-(b qdot + cf atan(100 qdot))`` (:class:`acrobot_mj.sim.disturb.JointFriction`), and the delay
truncated to whole steps as theirs. Their model category also varies the motor inertia Ir (0 ... 1e-4 kg m^2,
21 runs); an arm here has no motor inertia, so the model score is over the other 9 x 21 runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from acrobot_mj.arm import paper_model as dynamics
from acrobot_mj.controllers.paper import PAPER_ALPHA, wrap_angle
from acrobot_mj.sim.disturb import Disturbed, JointFriction, random_pulses
from acrobot_mj.errors import AcrobotError, ControllerError, ParameterError
from acrobot_mj.arm.params import PAPER, AcrobotParams
from acrobot_mj.studies.spec import BUILTIN_SPECS as CONTROLLER_SPECS, ROBUST2_OPTIONS, build, parse_options
from acrobot_mj.studies.parallel import cores, run_tasks
from acrobot_mj.arm.builtin import DEFAULT, arm_from, ARMS
from acrobot_mj.arm.double_pendulum import benchmark_arm
from acrobot_mj.controllers.protocol import as_controller
from acrobot_mj.files import atomic_write
from acrobot_mj.viz.figures import load_pyplot, save_figure, figure_file, check_format
from acrobot_mj.viz.style import CONTROLLER_COLORS, controller_color

__all__ = [
    "TORQUE_SCALE",
    "TIME_SCALE",
    "DAMPING_SCALE",
    "DP_EPS",
    "CATEGORIES",
    "MODEL_VARIABLES",
    "DURATION",
    "TIMESTEP",
    "Setup",
    "DEFAULT_SETUP",
    "scales",
    "equivalent_arm",
    "model_variation",
    "levels",
    "Case",
    "cases",
    "run_case",
    "CategoryScore",
    "score_category",
    "run_benchmark",
    "BenchmarkResult",
    "heatmap_data",
    "robustness_figure",
    "model_figure",
    "write_outputs",
    "write_figures",
    "load_results",
    "replot",
    "check_controller",
    "delay_steps",
    "nominal_run",
]

def _dp_params() -> AcrobotParams:
    """Their design C.1 arm (:func:`acrobot_mj.arm.double_pendulum.benchmark_arm`) as AcrobotParams."""
    return benchmark_arm().to_params(inertial_only=True)


def _largest_gravity_torque(params: AcrobotParams = PAPER) -> float:
    k = dynamics.coefficients(params)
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
#: double_pendulum's success tolerance on the final state (|q1|, |q2| [rad], |q1dot|, |q2dot| [rad/s])
DP_EPS = (0.35, 0.35, 1.0, 1.0)
#: simulated time of a run [s] and physics timestep [s] (theirs: t_final = 10, dt = 0.002)
DURATION = 10.0
TIMESTEP = 2e-3
#: the variables of the model category, in their order (m1r1, I1, m2r2, m2, I2, b1, cf1, b2, cf2; no motor inertia)
MODEL_VARIABLES = ("m1l1", "J1", "m2l2", "m2", "J2", "b1", "c1", "b2", "c2")
#: relative range of the parameter variations and absolute maxima of damping [N m s/rad] and friction [N m]
REL_RANGE = (0.75, 1.25)
DAMPING_MAX = 0.1 * DAMPING_SCALE
FRICTION_MAX = 0.2 * TORQUE_SCALE
#: their damping and friction ranges in the unscaled benchmark: b [N m s/rad], cf [N m]
DP_DAMPING_RANGE = (-0.1, 0.1)
DP_FRICTION_RANGE = (-0.2, 0.2)


@dataclass(frozen=True)
class Setup:
    """The arm a benchmark runs on and how its disturbance levels are set.

    Attributes:
      arm: the two-link Acrobot (:class:`~acrobot_mj.arm.description.Arm`, passive shoulder, active elbow) the
        controllers are built for and the nominal simulated arm.
      unscaled: their levels exactly (True), or torques and damping scaled to this arm (False).

    Derived: :attr:`params` (the arm as :class:`AcrobotParams`, without its torque limit, damping and friction),
    :attr:`torque_limit` (the elbow's [N m] or None), :attr:`damping` and :attr:`friction` (nominal, per joint),
    :attr:`torque_scale` and :attr:`damping_scale` (1 when unscaled).
    """

    arm: object
    unscaled: bool = False

    @classmethod
    def of(cls, arm=None, *, unscaled: bool = False) -> "Setup":
        """The setup of ``arm``: an Arm, a built-in arm's name or a TOML path (default the paper's).

        Raises:
          ParameterError: an unknown arm, or one that is not a two-link Acrobot.
        """
        the_arm = arm_from(DEFAULT if arm is None else arm)
        if the_arm.joints != ("passive", "active"):
            raise ParameterError(f"the robustness benchmark runs a two-link Acrobot (joints passive-active); arm"
                                 f" {the_arm.name!r} has joints {'-'.join(the_arm.joints)}")
        setup = cls(the_arm, bool(unscaled))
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
    def torque_scale(self) -> float:
        return 1.0 if self.unscaled else scales(self.params)[0]

    @property
    def damping_scale(self) -> float:
        return 1.0 if self.unscaled else scales(self.params)[2]

    def settings(self) -> dict:
        """What a result records of this setup beyond the paper arm's scaled benchmark."""
        return {"arm": self.arm.name, "unscaled": self.unscaled, "torque_limit": self.torque_limit,
                "delay": "int(delay / dt) steps" if self.unscaled else "round(delay / dt) steps",
                "model_variables": list(MODEL_VARIABLES)}


def _default_setup() -> Setup:
    return Setup(ARMS["paper"])


#: the paper's arm, scaled levels: the benchmark of ``docs/robustness``
DEFAULT_SETUP = _default_setup()


@dataclass(frozen=True)
class Category:
    """One category: its level values (the full set of ``n_levels``), runs per level, unit and scoring rule."""

    name: str
    label: str
    unit: str
    lo: float
    hi: float
    reps: int
    scoring: str  # "fraction": successes / runs; "majority": fraction of levels with mean success > 0.5


CATEGORIES = {
    "model": Category("model", "model error", "factor or value", 0.0, 1.0, 1, "fraction"),
    "velocity_noise": Category("velocity_noise", "velocity noise", "sigma [rad/s]", 0.0, 0.5, 10, "majority"),
    "torque_noise": Category("torque_noise", "torque noise", "sigma [N m]", 0.0, 1.1 * TORQUE_SCALE, 10, "majority"),
    "torque_response": Category("torque_response", "torque response", "k [-]", 0.1, 2.0, 1, "fraction"),
    "delay": Category("delay", "time delay", "delay [s]", 0.0, 0.04, 1, "fraction"),
    "perturbation": Category("perturbation", "perturbations", "profile", 0.0, 0.0, 50, "fraction"),
}


# --- model variations ----------------------------------------------------------------------------------------


def equivalent_arm(target, base: AcrobotParams = PAPER, *, m2: float | None = None, min_inertia: float = 0.05
                   ) -> AcrobotParams:
    """A physically valid arm with L1, L2, g of ``base`` whose coefficients (a, b, c, d1, d2) are ``target``.

    The equations of motion (3)-(5) depend on the parameters only through these coefficients
    (:class:`acrobot_mj.arm.paper_model.Coefficients`), so any such arm moves exactly alike. Chosen: m2 as given (default
    ``base.m2``) and ``l1 = base.l1``, each changed only as far as needed for the centre-of-mass inertias to keep
    at least ``min_inertia`` of their link's pivot inertia (m2 raised, l1 shortened).

    Raises:
      ParameterError: ``target`` has ``b / d2 != L1 / g`` or no valid arm (e.g. a negative gravity moment).
    """
    a, b, c, d1, d2 = (float(x) for x in target)
    g, L1 = base.g, base.L1
    e = d2 / g  # m2 l2
    if not math.isclose(b, e * L1, rel_tol=1e-9):
        raise ParameterError(f"coefficients need b = L1 d2 / g (both are m2 l2 terms), got b = {b}, d2 = {d2}")
    m2 = base.m2 if m2 is None else float(m2)
    m2 = max(m2, e * e / ((1.0 - min_inertia) * c))
    l2 = e / m2
    s1 = d1 / g - m2 * L1  # m1 l1
    pivot1 = a - c - m2 * L1 * L1  # J1 + m1 l1^2
    if s1 <= 0 or pivot1 <= 0:
        raise ParameterError(f"no valid arm has these coefficients (m1 l1 = {s1:g} kg m, pivot inertia {pivot1:g})")
    l1 = min(base.l1, (1.0 - min_inertia) * pivot1 / s1)
    m1 = s1 / l1
    return base.replace(m1=m1, l1=l1, J1=pivot1 - m1 * l1 * l1, m2=m2, l2=l2, J2=c - m2 * l2 * l2)


def model_variation(variable: str, value: float, base: AcrobotParams = PAPER):
    """The simulated arm for one level of the model category (a model error): ``(params, damping, frictionloss)``.

    ``value`` is the factor for m1l1, J1, m2l2, m2, J2 (their meaning; see the module docstring):

    * m1l1: the gravity moment m1 l1 of link 1 (pivot inertias and m2 fixed): d1 += (f - 1) m1 l1 g;
    * J1: the pivot inertia J1 + m1 l1^2 of link 1: a += (f - 1) I1;
    * m2l2: m2 l2 (m2 and the pivot inertias fixed): b, d2 x f;
    * m2: the mass m2 alone (l2 and the pivot inertia of link 2 fixed): b, d2 x f, d1 and a by m2 L1 g, m2 L1^2;
    * J2: the pivot inertia J2 + m2 l2^2 of link 2: a, c += (f - 1) I2;

    and the absolute value for b1, b2 (viscous damping [N m s/rad]) and c1, c2 (Coulomb friction [N m]) of the
    shoulder and the elbow in the simulated arm.
    """
    if variable not in MODEL_VARIABLES:
        raise ParameterError(f"unknown model variable {variable!r}; allowed: {list(MODEL_VARIABLES)}")
    if variable in ("b1", "b2", "c1", "c2"):
        v = float(value)
        pair = (v, 0.0) if variable.endswith("1") else (0.0, v)
        return base, (pair if variable[0] == "b" else (0.0, 0.0)), (pair if variable[0] == "c" else (0.0, 0.0))
    f = float(value)
    p = base
    a, b, c, d1, d2 = dynamics.coefficients(p)
    pivot1, pivot2 = p.J1 + p.m1 * p.l1 ** 2, p.J2 + p.m2 * p.l2 ** 2
    m2 = None
    if variable == "m1l1":
        d1 += (f - 1.0) * p.m1 * p.l1 * p.g
    elif variable == "J1":
        a += (f - 1.0) * pivot1
    elif variable == "m2l2":
        b, d2 = f * b, f * d2
    elif variable == "m2":
        a += (f - 1.0) * p.m2 * p.L1 ** 2
        d1 += (f - 1.0) * p.m2 * p.L1 * p.g
        b, d2 = f * b, f * d2
        m2 = f * p.m2
    else:  # J2
        a += (f - 1.0) * pivot2
        c += (f - 1.0) * pivot2
    return equivalent_arm((a, b, c, d1, d2), p, m2=m2), (0.0, 0.0), (0.0, 0.0)


def levels(category: str, n: int = 21, *, variable: str | None = None, setup: Setup | None = None) -> np.ndarray:
    """The n level values of a category (``np.linspace`` over its range; for the model category per variable) for
    ``setup`` (default :data:`DEFAULT_SETUP`)."""
    cat = category_named(category)
    s = DEFAULT_SETUP if setup is None else setup
    if category == "model":
        if variable in ("b1", "b2"):
            return np.linspace(*DP_DAMPING_RANGE, n) if s.unscaled else np.linspace(0.0, 0.1 * s.damping_scale, n)
        if variable in ("c1", "c2"):
            return np.linspace(*DP_FRICTION_RANGE, n) if s.unscaled else np.linspace(0.0, 0.2 * s.torque_scale, n)
        return np.linspace(REL_RANGE[0], REL_RANGE[1], n)
    if category == "perturbation":
        return np.arange(n, dtype=float)
    if category == "torque_noise":
        return np.linspace(cat.lo, 1.1 * s.torque_scale, n)
    return np.linspace(cat.lo, cat.hi, n)


def category_named(name: str) -> Category:
    if name not in CATEGORIES:
        raise ParameterError(f"unknown category {name!r}; allowed: {list(CATEGORIES)}")
    return CATEGORIES[name]


# --- one run -------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Case:
    """One benchmark run.

    Attributes:
      category, variable: the category and (model category only) the varied quantity, else "".
      level: index of the level; value: its value (a factor, [rad/s], [N m], [-], [s] or a profile index).
      rep: repetition index; seed: the run's entropy for its random numbers (a SeedSequence child's state).
    """

    category: str
    variable: str
    level: int
    value: float
    rep: int
    seed: tuple


def cases(category: str, *, n_levels: int = 21, reps: int | None = None, profiles: int = 50,
          seed: int = 0, setup: Setup | None = None) -> list[Case]:
    """Every run of one category; random runs get independent seeds spawned from ``SeedSequence((seed, index))``
    (the same for every setup)."""
    cat = category_named(category)
    index = list(CATEGORIES).index(category)
    root = np.random.SeedSequence((int(seed), index))
    out: list[Case] = []
    if category == "model":
        for variable in MODEL_VARIABLES:
            for i, v in enumerate(levels(category, n_levels, variable=variable, setup=setup)):
                out.append(Case(category, variable, i, float(v), 0, ()))
        return out
    if category == "perturbation":
        children = root.spawn(profiles)
        return [Case(category, "", i, float(i), 0, tuple(int(x) for x in ch.generate_state(4)))
                for i, ch in enumerate(children)]
    r = cat.reps if reps is None else int(reps)
    random = cat.scoring == "majority"
    r = r if random else 1
    children = root.spawn(n_levels * r)
    for i, v in enumerate(levels(category, n_levels, setup=setup)):
        for j in range(r):
            ch = children[i * r + j]
            out.append(Case(category, "", i, float(v), j, tuple(int(x) for x in ch.generate_state(4))))
    return out


def final_within(z, tol) -> bool:
    """Whether the final state is within ``tol`` of the nearest upright (angles wrapped, strict ``<``)."""
    e = np.array([wrap_angle(z[0]), wrap_angle(z[1]), z[2], z[3]])
    return bool(np.all(np.abs(e) < np.asarray(tol)))


def delay_steps(delay: float, timestep: float, *, unscaled: bool = False) -> int:
    """A measurement delay [s] in whole physics steps of ``timestep`` [s]: rounded, or truncated as theirs
    (``int(delay / dt)``) when ``unscaled`` (at their 21 levels and 2 ms both give the same steps)."""
    steps = delay / timestep
    return int(steps) if unscaled else int(round(steps))


def disturbed_run(controller, case: Case, *, duration: float = DURATION, timestep: float = TIMESTEP,
                  setup: Setup | None = None):
    """Simulate ``controller`` (built for ``setup.arm``) under the disturbance of ``case`` on the arm of ``setup``
    (default :data:`DEFAULT_SETUP`); returns the :class:`~acrobot_mj.sim.runner.SimResult`."""
    from acrobot_mj.sim.runner import simulate  # CLI start-up: the parser reads this module; mujoco loads when it runs

    controller = as_controller(controller)
    s = DEFAULT_SETUP if setup is None else setup
    arm, damping, friction = None, s.damping, s.friction
    kw: dict = {}
    perturbation = None
    seed = np.random.SeedSequence(case.seed) if case.seed else None
    if case.category == "model" and case.variable in ("b1", "b2", "c1", "c2"):
        j = int(case.variable[1]) - 1
        if s.unscaled:  # their friction law, signed levels; the MuJoCo joint's own value is 0 for that joint
            b, cf = (case.value, 0.0) if case.variable[0] == "b" else (0.0, case.value)
            perturbation = JointFriction(j, damping=b, coulomb=cf)
            damping = tuple(0.0 if i == j and b else x for i, x in enumerate(damping))
            friction = tuple(0.0 if i == j and cf else x for i, x in enumerate(friction))
        elif case.variable[0] == "b":
            damping = tuple(case.value if i == j else x for i, x in enumerate(damping))
        else:
            friction = tuple(case.value if i == j else x for i, x in enumerate(friction))
    elif case.category == "model":
        arm = model_variation(case.variable, case.value, s.params)[0]
    elif case.category == "velocity_noise":
        kw["velocity_noise"] = case.value
    elif case.category == "torque_noise":
        kw["torque_noise"] = case.value
    elif case.category == "torque_response":
        kw["responsiveness"] = case.value
    elif case.category == "delay":
        kw["delay_steps"] = delay_steps(case.value, timestep, unscaled=s.unscaled)
    elif case.category == "perturbation":
        perturbation = random_pulses(np.random.default_rng(seed), t_max=duration,
                                     amplitude_range=(0.5 * s.torque_scale, 5.0 * s.torque_scale))
    if s.torque_limit is not None:
        kw["torque_limit"] = s.torque_limit
    # without a signal disturbance the wrapper would pass every call through unchanged: the plain run is the same
    # run, and the paper's controllers then run as the compiled callback (the same numbers)
    wrapped = Disturbed(controller, seed=seed, **kw) if kw else controller
    own = isinstance(getattr(controller, "params", None), AcrobotParams)
    return simulate(wrapped, None if own else s.params, model_error=arm, duration=duration,
                    timestep=timestep, damping=damping, frictionloss=friction, perturbation=perturbation)


def nominal_run(controller, *, duration: float = DURATION, timestep: float = TIMESTEP, setup: Setup | None = None):
    """:func:`disturbed_run` without a disturbance: ``controller`` on the nominal arm of ``setup`` (its damping,
    friction and torque limit) for ``duration`` [s] at ``timestep`` [s] from hanging at rest."""
    return disturbed_run(controller, Case("nominal", "", 0, 0.0, 0, ()), duration=duration, timestep=timestep,
                         setup=setup)


def run_case(controller, case: Case, *, duration: float = DURATION, timestep: float = TIMESTEP,
             setup: Setup | None = None) -> tuple:
    """``(success, strict_success, final_error, peak_torque)`` of one case: the final error [rad, rad/s] and the
    largest |elbow torque| the controller applied [N m]; a diverged run fails (final_error, peak None). A
    user's controller that raises or returns no controller output raises its ControllerError."""
    try:
        r = disturbed_run(controller, case, duration=duration, timestep=timestep, setup=setup)
    except ControllerError:
        raise
    except AcrobotError:
        return False, False, None, None
    z = r.log.z[-1]
    return (final_within(z, DP_EPS), final_within(z, PAPER_ALPHA), [float(x) for x in r.summary.final_error],
            max(r.summary.peak_torque))


# --- scores --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CategoryScore:
    """Results of one category for one controller.

    Attributes:
      category: its name; score, strict_score: the category score with the double_pendulum tolerance and with the
        box (13) [0..1].
      curves: variable ("" outside the model category) -> {"values": level values, "success": success fraction
        per level, "strict": strict success fraction per level}.
      runs: number of runs.
      peak_torque: (median, max) over the successful runs of each run's largest |elbow torque| [N m], what
        the controller needed where it succeeded ((None, None) without a success).
      success_peaks: those runs' peaks [N m].
    """

    category: str
    score: float
    strict_score: float
    curves: dict
    runs: int
    peak_torque: tuple = (None, None)
    success_peaks: tuple = ()

    def as_dict(self) -> dict:
        return {"score": self.score, "strict_score": self.strict_score, "runs": self.runs,
                "peak_torque": list(self.peak_torque), "curves": self.curves}


def score_category(category: str, cs: list[Case], results: list[tuple]) -> CategoryScore:
    """Score one category from its cases and their :func:`run_case` results (their scoring rule)."""
    cat = category_named(category)
    groups: dict = {}
    for c, (ok, strict, *_) in zip(cs, results):
        groups.setdefault(c.variable, {}).setdefault(c.level, (c.value, [], []))
        groups[c.variable][c.level][1].append(ok)
        groups[c.variable][c.level][2].append(strict)
    curves = {}
    for var, by_level in groups.items():
        idx = sorted(by_level)
        curves[var] = {"values": [by_level[i][0] for i in idx],
                       "success": [float(np.mean(by_level[i][1])) for i in idx],
                       "strict": [float(np.mean(by_level[i][2])) for i in idx]}

    def score(key: str) -> float:
        if cat.scoring == "majority":
            fr = [x for cv in curves.values() for x in cv[key]]
            return float(np.mean(np.asarray(fr) > 0.5))
        return float(np.mean([r[0 if key == "success" else 1] for r in results]))

    peaks = tuple(float(r[3]) for r in results if r[0] and r[3] is not None)
    return CategoryScore(category, score("success"), score("strict"), curves, len(results), _median_max(peaks),
                         peaks)


def _median_max(values) -> tuple:
    return (float(np.median(values)), float(np.max(values))) if len(values) else (None, None)


@dataclass(frozen=True)
class BenchmarkResult:
    """Scores of one controller: per category and overall (the mean over the categories run).

    Attributes:
      controller: its name; categories: category name -> :class:`CategoryScore`; overall, strict_overall [0..1];
      settings: the benchmark's settings (levels, reps, profiles, seed, duration, timestep, scales).
    """

    controller: str
    categories: dict
    overall: float
    strict_overall: float
    settings: dict = field(default_factory=dict)

    @property
    def peak_torque(self) -> tuple:
        """(median, max) over every successful run of its largest |elbow torque| [N m] ((None, None) if none)."""
        return _median_max([x for v in self.categories.values() for x in v.success_peaks])

    def as_dict(self, *, curves: bool = True) -> dict:
        cats = {k: (v.as_dict() if curves else {"score": v.score, "strict_score": v.strict_score, "runs": v.runs,
                                                 "peak_torque": list(v.peak_torque)})
                for k, v in self.categories.items()}
        return {"overall": self.overall, "strict_overall": self.strict_overall,
                "peak_torque": list(self.peak_torque), "categories": cats}


# --- parallel driver ------------------------------------------------------------------------------------------

#: controllers built in this process, by factory (a worker builds each controller once and reuses it)
_BUILT: dict = {}


def _work(task):
    factory, case, duration, timestep, setup = task
    if factory not in _BUILT:
        _BUILT[factory] = factory()
    return run_case(_BUILT[factory], case, duration=duration, timestep=timestep, setup=setup)


def run_benchmark(factories: dict[str, Callable], *, categories=tuple(CATEGORIES), n_levels: int = 21,
                  reps: int | None = None, profiles: int = 50, seed: int = 0, jobs: int | None = None,
                  scheduler: str | None = None, progress: bool = False, duration: float = DURATION,
                  timestep: float = TIMESTEP, setup: Setup | None = None) -> dict[str, BenchmarkResult]:
    """Run the benchmark for each controller; returns name -> :class:`BenchmarkResult`.

    Args:
      factories: name -> a picklable, hashable zero-argument callable that builds the controller (each worker
        process builds it once; :class:`ControllerFactory` of a spec is one), designed for the paper's arm; only the model
        category simulates another arm (a model error).
      categories: which categories to run (names of :data:`CATEGORIES`).
      n_levels: levels per category (21 in theirs); reps: runs per level of the noise categories (default 10);
        profiles: random perturbation profiles (50).
      seed: root seed; the same seed gives the same runs and scores.
      jobs: worker processes of a local Dask cluster (default: the cores available, never more than the runs); 1
        runs in this process. scheduler: a Dask scheduler's address (``tcp://HOST:PORT``) to run on instead
        (:mod:`acrobot_mj.studies.parallel`); the runs and scores are the same either way.
      progress: a tqdm progress bar on stderr.
      duration [s], timestep [s]: of every run (10 s at 2 ms, as theirs).
      setup: the arm and the levels (:class:`Setup`; default :data:`DEFAULT_SETUP`, the paper's arm, scaled); the
        factories must build controllers for ``setup.arm``.
    """
    for c in categories:
        category_named(c)
    if n_levels < 2 or profiles < 1 or (reps is not None and reps < 1):
        raise ParameterError(f"need n_levels >= 2, profiles >= 1, reps >= 1; got {n_levels}, {profiles}, {reps}")
    s = DEFAULT_SETUP if setup is None else setup
    per_cat = {c: cases(c, n_levels=n_levels, reps=reps, profiles=profiles, seed=seed, setup=s) for c in categories}
    flat = [(name, case) for name in factories for c in categories for case in per_cat[c]]
    tasks = [(factories[name], case, duration, timestep, s) for name, case in flat]
    results = run_tasks(_work, tasks, jobs=jobs, scheduler=scheduler, progress=progress, desc="robustness",
                        unit="run", what="run")
    out = {}
    settings = {"n_levels": n_levels, "reps": reps, "profiles": profiles, "seed": seed, "duration_s": duration,
                "timestep_s": timestep, "torque_scale": s.torque_scale, "damping_scale": s.damping_scale,
                "success_eps": list(DP_EPS), "strict_box": list(PAPER_ALPHA)}
    if s != DEFAULT_SETUP:
        settings.update(s.settings())
    pos = 0
    for name in factories:
        scores = {}
        for c in categories:
            n = len(per_cat[c])
            scores[c] = score_category(c, per_cat[c], results[pos:pos + n])
            pos += n
        overall = float(np.mean([s.score for s in scores.values()]))
        strict = float(np.mean([s.strict_score for s in scores.values()]))
        out[name] = BenchmarkResult(name, scores, overall, strict, settings)
    return out


def default_cores() -> int:
    return cores()


# --- controllers by name --------------------------------------------------------------------------------------

#: controllers the CLI knows by name (any spec of :mod:`acrobot_mj.studies.spec` works too, e.g.
#: ``traj:P1,P2,P3``, ``spong:LIMIT`` or a user's ``path/file.py:Class``)
CONTROLLER_NAMES = ("paper", "search-best", "spong", "robust", "robust2")


def check_controller(controller, spec: str, setup: Setup) -> None:
    """Refuse a controller designed for another arm than ``setup``'s (its ``params``, if it has them).

    Raises:
      ParameterError: ``controller.params`` differs from ``setup.params``.
    """
    own = getattr(controller, "params", None)
    if isinstance(own, AcrobotParams) and own != setup.params:
        raise ParameterError(f"controller {spec!r} is designed for another arm than {setup.arm.name!r}"
                             f" ({own} != {setup.params})")


def robust2_options(text: str) -> dict:
    """Keyword arguments of :class:`acrobot_mj.controllers.robust2.RobustController` from ``"KEY=VALUE,..."``."""
    return parse_options(text, ROBUST2_OPTIONS, what="robust2")


def build_controller(spec: str, arm=None):
    """The controller of a spec of :mod:`acrobot_mj.studies.spec` (:func:`~acrobot_mj.studies.spec.build`)
    for ``arm`` (default the paper's)."""
    return build(spec) if arm is None else build(spec, arm=arm)


# --- outputs --------------------------------------------------------------------------------------------------


#: the quantities of the model category as the figures name them, with their units
_MODEL_AXIS = {"m1l1": "m1 l1 factor", "J1": "J1 factor", "m2l2": "m2 l2 factor", "m2": "m2 factor", "J2": "J2 factor",
               "b1": "b1 [N m s/rad]", "b2": "b2 [N m s/rad]", "c1": "c1 [N m]", "c2": "c2 [N m]"}


def heatmap_data(results: dict[str, BenchmarkResult], category: str, *, variable: str | None = None,
                 strict: bool = False) -> tuple[list, list, np.ndarray]:
    """The success fractions the robustness heatmaps show: ``(controllers, columns, values)``, ``values`` of shape
    (controllers, columns) in [0, 1].

    The columns are the levels' values (a category with one curve, or the model category's ``variable``), or,
    for the model category without ``variable``, its varied quantities (:data:`MODEL_VARIABLES`), each with the
    fraction of its levels that succeed. With ``strict``, success is the box (13) instead of double_pendulum's
    tolerance.
    """
    key = "strict" if strict else "success"
    names = [n for n in results if category in results[n].categories]
    if not names:
        raise ParameterError(f"no results for category {category!r}")
    curves = [results[n].categories[category].curves for n in names]
    variables = list(curves[0])
    if variable is None and len(variables) > 1:
        return names, variables, np.array([[np.mean(c[v][key]) for v in variables] for c in curves])
    v = variables[0] if variable is None else variable
    if v not in curves[0]:
        raise ParameterError(f"no variable {v!r} in category {category!r}; it has {variables}")
    return names, list(curves[0][v]["values"]), np.array([c[v][key] for c in curves], dtype=float)


def _cell(value: float) -> str:
    """A success fraction as a cell's label: 0, 1, or two digits without the leading zero (.35)."""
    return f"{value:.2g}" if value in (0.0, 1.0) else f"{value:.2f}".lstrip("0").rstrip("0")


def _heatmap(ax, names, columns, values, *, scores=None, xlabel: str, ticks: int = 6, annotate: bool = True,
             row_labels: bool = True):
    """Draw one heatmap panel (controllers as rows) on ``ax``; returns the image. With ``row_labels``, each row
    starts with the controller's name and colour (:func:`acrobot_mj.viz.style.controller_color`); it ends with
    its ``scores`` entry."""
    from matplotlib.transforms import ScaledTranslation

    rows, cols = values.shape
    image = ax.imshow(values, cmap="viridis", vmin=0.0, vmax=1.0, aspect="auto", interpolation="nearest")
    if annotate and cols <= 25:
        size = 8 if cols <= 12 else 7
        for (i, j), v in np.ndenumerate(values):
            ax.text(j, i, _cell(v), ha="center", va="center", fontsize=size, color="k" if v > 0.6 else "w")
    others = [n for n in names if n.split(":", 1)[0] not in CONTROLLER_COLORS]
    across = ax.get_yaxis_transform()  # x in axes fractions, y in rows
    swatch = across + ScaledTranslation(-8 / 72, 0, ax.figure.dpi_scale_trans)  # 8 pt left of the axes
    for i, name in enumerate(names):
        if row_labels:
            ax.plot([0], [i], "s", ms=9, color=controller_color(name, others=others), transform=swatch,
                    clip_on=False)
        if scores is not None:
            ax.text(1.008, i, f"{scores[i]:.2f}", transform=across, va="center", fontsize=8)
    if scores is not None:
        ax.text(1.008, rows - 0.45, "score", transform=across, va="top", fontsize=8, style="italic")
    ax.set_yticks(range(rows), names if row_labels else [], fontsize=8)
    ax.tick_params(axis="y", pad=17, length=0)
    if all(isinstance(c, str) for c in columns):
        ax.set_xticks(range(cols), columns, fontsize=8)
    else:
        step = max(1, round((cols - 1) / (ticks - 1)))
        at = list(range(0, cols, step))
        ax.set_xticks(at, [f"{round(columns[k], 3):g}" for k in at], fontsize=8)
    ax.set_xlabel(xlabel, fontsize=9)
    ax.set_xticks(np.arange(-0.5, cols, 1), minor=True)
    ax.set_yticks(np.arange(-0.5, rows, 1), minor=True)
    ax.grid(which="minor", color="w", lw=0.6 if cols <= 60 else 0.0)
    ax.tick_params(which="minor", length=0)
    return image


def _category_title(results, category: str) -> str:
    cat = category_named(category)
    first = next(r for r in results.values() if category in r.categories)
    runs = first.categories[category].runs
    if category == "perturbation":
        return f"{cat.label}: {runs} random pulse profiles, one run each"
    if category == "model":
        return f"{cat.label}: fraction of each quantity's levels that succeed ({runs} runs)"
    per = runs // len(first.categories[category].curves[""]["values"])
    rule = f", {per} runs per level; a level passes when more than half succeed" if cat.scoring == "majority" else ""
    return f"{cat.label}{rule}"


#: the x label of the model category's panel in :func:`robustness_figure`
_MODEL_XLABEL = "varied quantity of the simulated arm (m1 l1, J1, m2 l2, m2, J2 x 0.75 ... 1.25; damping b, friction c from 0)"


def robustness_figure(results: dict[str, BenchmarkResult], path, *, strict: bool = False):
    """All categories in one figure: a heatmap per category, controllers as rows, levels as columns, success
    fraction as colour and as the cell's number, each row's category score at its end. The format is the suffix
    of ``path`` (png, pdf or svg)."""
    plt = load_pyplot()
    cats = [c for c in CATEGORIES if any(c in r.categories for r in results.values())]
    if not cats:
        raise ParameterError("no results to draw")
    height = [0.42 * len(results) + 1.1] * len(cats)
    fig, axes = plt.subplots(len(cats), 1, figsize=(11, sum(height) + 0.6), squeeze=False, layout="constrained",
                             gridspec_kw={"height_ratios": height})
    image = None
    for ax, c in zip(axes[:, 0], cats):
        names, columns, values = heatmap_data(results, c, strict=strict)
        scores = [results[n].categories[c].strict_score if strict else results[n].categories[c].score for n in names]
        cat = CATEGORIES[c]
        xlabel = _MODEL_XLABEL if c == "model" else ("profile" if c == "perturbation" else cat.unit)
        image = _heatmap(ax, names, columns, values, scores=scores, xlabel=xlabel)
        ax.set_title(_category_title(results, c), fontsize=10, loc="left")
    tol = "inside the box (13)" if strict else "final state within (0.35 rad, 0.35 rad, 1 rad/s, 1 rad/s) of upright"
    fig.suptitle(f"Robustness (double_pendulum leaderboard v2 categories): success = {tol}", fontsize=11)
    fig.colorbar(image, ax=axes[:, 0].tolist(), label="success fraction", shrink=min(1.0, 4.0 / sum(height)),
                 pad=0.05, aspect=30)
    return save_figure(fig, path)


def model_figure(results: dict[str, BenchmarkResult], path, *, strict: bool = False):
    """The model category in detail: one heatmap per varied quantity, controllers as rows, its levels as columns.
    The format is the suffix of ``path`` (png, pdf or svg)."""
    plt = load_pyplot()
    names, variables, _ = heatmap_data(results, "model", strict=strict)
    ncol = 3
    nrow = math.ceil(len(variables) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(17, nrow * (0.42 * len(names) + 1.3) + 0.6), squeeze=False,
                             layout="constrained")
    image = None
    for k, (ax, var) in enumerate(zip(axes.ravel(), variables)):
        n, columns, values = heatmap_data(results, "model", variable=var, strict=strict)
        image = _heatmap(ax, n, columns, values, xlabel=_MODEL_AXIS.get(var, var), ticks=5, annotate=False,
                         row_labels=k % ncol == 0)
        ax.set_title(var, fontsize=10, loc="left")
    for ax in axes.ravel()[len(variables):]:
        ax.axis("off")
    tol = "inside the box (13)" if strict else "final state within (0.35, 0.35, 1, 1) of upright"
    fig.suptitle(f"Robustness to model error: one run per level, success (yellow) = {tol}", fontsize=11)
    fig.colorbar(image, ax=axes.ravel().tolist(), label="success", shrink=0.6, pad=0.02, aspect=30)
    return save_figure(fig, path)


def score_table(results: dict[str, BenchmarkResult]) -> str:
    """A Markdown table: one row per controller, one column per category, then the overall score."""
    names = list(results)
    cats = list(results[names[0]].categories)
    head = ("| controller | " + " | ".join(CATEGORIES[c].label for c in cats)
            + " | overall | overall (box (13)) | peak torque of the successes [N m] (median / max) |")
    sep = "|---" * (len(cats) + 4) + "|"
    rows = [f"| {n} | " + " | ".join(f"{results[n].categories[c].score:.3f}" for c in cats)
            + f" | **{results[n].overall:.3f}** | {results[n].strict_overall:.3f} |"
            + (" {:.0f} / {:.0f} |".format(*results[n].peak_torque) if results[n].peak_torque[0] is not None
               else " - |") for n in names]
    return "\n".join([head, sep, *rows])


def write_outputs(results: dict[str, BenchmarkResult], out_dir, *, fmt: str = "png") -> dict:
    """Write ``robustness.json``, ``robustness.md`` and the figures of :func:`write_figures` (format ``fmt``: png,
    pdf or svg) into out_dir; returns name -> path."""
    import json

    payload = {"settings": next(iter(results.values())).settings,
               "controllers": {n: r.as_dict() for n, r in results.items()}}

    def write_json(tmp):
        tmp.write_text(json.dumps(payload, indent=1, allow_nan=False))

    def write_md(tmp):
        tmp.write_text(score_table(results) + "\n")

    files = output_paths(out_dir, next(iter(results.values())).categories, fmt=fmt)
    paths = {"json": atomic_write(files["json"], write_json), "markdown": atomic_write(files["markdown"], write_md)}
    return paths | write_figures(results, out_dir, fmt=fmt)


def write_figures(results: dict[str, BenchmarkResult], out_dir, *, fmt: str = "png") -> dict:
    """Write ``robustness.<fmt>`` (:func:`robustness_figure`) and, with the model category,
    ``robustness_model.<fmt>`` (:func:`model_figure`) into ``out_dir``; returns name -> path."""
    files = output_paths(out_dir, next(iter(results.values())).categories, fmt=fmt)
    paths = {"figure": robustness_figure(results, files["figure"])}
    if "model_figure" in files:
        paths["model_figure"] = model_figure(results, files["model_figure"])
    return paths


def output_paths(out_dir, categories, *, fmt: str = "png") -> dict:
    """The files :func:`write_outputs` writes into ``out_dir``: json, markdown, the figure of every category and,
    with the model category, its detailed figure."""
    from pathlib import Path

    out = Path(out_dir)
    files = {"json": out / "robustness.json", "markdown": out / "robustness.md",
             "figure": figure_file(out / "robustness", fmt)}
    if "model" in categories:
        files["model_figure"] = figure_file(out / "robustness_model", fmt)
    return files


def _check_json(data) -> None:
    """Raise ValueError("WHERE: what is wrong") unless ``data`` is the layout :func:`write_outputs` writes, with
    finite scores in [0, 1] and, per category, the same curves (variables and level values) for every controller."""
    def number(where, x, lo=-math.inf, hi=math.inf):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not lo <= x <= hi:
            span = "a finite number" if lo == -math.inf else f"a number from {lo:g} to {hi:g}"
            raise ValueError(f"{where} must be {span}, got {str(x)[:40]!r}")

    def table(where, x):
        if not isinstance(x, dict):
            raise ValueError(f"{where}: missing" if x is None else f"{where} must be an object, got {type(x).__name__}")
        return x

    controllers = table("controllers", table("the file", data).get("controllers"))
    if not controllers:
        raise ValueError("controllers: no controller")
    first: dict = {}
    for name, r in controllers.items():
        table(name, r)
        for key in ("overall", "strict_overall"):
            number(f"{name}: {key}", r.get(key), 0.0, 1.0)
        for c, v in table(f"{name}: categories", r.get("categories")).items():
            where = f"{name}: {c}"
            if c not in CATEGORIES:
                raise ValueError(f"{where}: unknown category; known: {', '.join(CATEGORIES)}")
            for key in ("score", "strict_score"):
                number(f"{where}: {key}", table(where, v).get(key), 0.0, 1.0)
            if isinstance(v.get("runs"), bool) or not isinstance(v.get("runs"), int) or v["runs"] < 1:
                raise ValueError(f"{where}: runs must be a whole number >= 1, got {str(v.get('runs'))[:40]!r}")
            peak = v.get("peak_torque")
            if not isinstance(peak, list) or len(peak) != 2:
                raise ValueError(f"{where}: peak_torque must be [median, max] [N m] or [null, null]")
            for x in peak:
                if x is not None:
                    number(f"{where}: peak_torque", x)
            curves = table(f"{where}: curves", v.get("curves"))
            if not curves or (c != "model" and "" not in curves):
                raise ValueError(f"{where}: curves: no curve")
            for var, curve in curves.items():
                cw = f"{where}: curve {var!r}" if var else f"{where}: curve"
                levels = None
                for key in ("values", "success", "strict"):
                    xs = table(cw, curve).get(key)
                    if not isinstance(xs, list) or not xs:
                        raise ValueError(f"{cw}: {key} must be a non-empty list of numbers")
                    if levels is not None and len(xs) != levels:
                        raise ValueError(f"{cw}: {key} has {len(xs)} entries, values {levels}")
                    levels = len(xs)
                    for x in xs:
                        number(f"{cw}: {key}", x, *((0.0, 1.0) if key != "values" else ()))
            shape = {var: curve["values"] for var, curve in curves.items()}
            if first.setdefault(c, shape) != shape:
                raise ValueError(f"{where}: its curves' levels differ from those of the first controller with"
                                 " this category; one figure draws controllers run on the same levels")


def read_json(path) -> dict:
    """The content of a robustness.json written by :func:`write_outputs`; anything else (not UTF-8, not JSON,
    another layout, a score that is not a number in [0, 1], curves that cannot be drawn) raises ParameterError
    naming the file and the entry at fault."""
    import json
    from pathlib import Path

    try:
        data = json.loads(Path(path).read_bytes().decode("utf-8"))
        _check_json(data)
    except RecursionError:
        raise ParameterError(f"{str(path)!r} is not a robustness.json: nested too deeply") from None
    except ValueError as exc:  # not UTF-8, not JSON, or not the layout
        what = f"not JSON ({exc.msg} at line {exc.lineno})" if isinstance(exc, json.JSONDecodeError) else (
            "not UTF-8 text" if isinstance(exc, UnicodeDecodeError) else str(exc))
        raise ParameterError(f"{str(path)!r} is not a robustness.json of acrobot-mj robustness: {what}") from None
    return data


def load_results(path) -> dict[str, BenchmarkResult]:
    """The results in a robustness.json (:func:`read_json`): scores, curves and the peak torques' median and max;
    not each success's peak."""
    data = read_json(path)
    out = {}
    for name, r in data["controllers"].items():
        cats = {c: CategoryScore(c, v["score"], v["strict_score"], v["curves"], v["runs"], tuple(v["peak_torque"]))
                for c, v in r["categories"].items()}
        out[name] = BenchmarkResult(name, cats, r["overall"], r["strict_overall"], data.get("settings", {}))
    return out


def replot(folder, *, fmt: str = "png", out_dir=None) -> dict:
    """Redraw the figures of the robustness.json in ``folder`` (:func:`write_figures`) into ``out_dir`` (default
    ``folder``) in format ``fmt``, without running anything; returns name -> path.

    Raises:
      ParameterError: ``folder`` holds no robustness.json, or one that :func:`load_results` refuses.
    """
    from pathlib import Path

    check_format(fmt)
    source = Path(folder) / "robustness.json"
    if not source.is_file():
        raise ParameterError(f"no robustness.json in {str(folder)!r}; give the --out-dir of a robustness run")
    return write_figures(load_results(source), out_dir or folder, fmt=fmt)


# --- command line ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ControllerFactory:
    """A picklable, hashable controller factory for the worker processes: the controller of a spec for ``arm``
    (an Arm; None: the paper's)."""

    spec: str
    arm: object = None

    def __call__(self):
        return build_controller(self.spec, self.arm)
