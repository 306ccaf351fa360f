"""The runs of the robustness benchmark: one run under one case's disturbance (:func:`disturbed_run`,
:func:`run_case`), every run of every controller on a local Dask cluster or a scheduler (:func:`run_benchmark`),
and the controllers it builds by name (:class:`ControllerFactory`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from acrobot_mj.controllers.paper import PAPER_ALPHA
from acrobot_mj.sim.disturb import MotorInertia
from acrobot_mj.sim.disturb import Disturbed, JointFriction, random_pulses, their_pulses
from acrobot_mj.errors import AcrobotError, ControllerError, ParameterError
from acrobot_mj.arm.params import AcrobotParams
from acrobot_mj.studies.spec import ROBUST2_OPTIONS, build, parse_options
from acrobot_mj.studies.parallel import cores, run_tasks
from acrobot_mj.controllers.protocol import as_controller
from acrobot_mj.studies.robustness.setup import DEFAULT_SETUP, GEAR_RATIO, Setup
from acrobot_mj.studies.robustness.cases import CATEGORIES, CONTROLLER_NAMES, Case, cases, category_named, model_variation
from acrobot_mj.studies.robustness.scores import DP_EPS, BenchmarkResult, final_within, score_category

__all__ = ["DURATION", "TIMESTEP", "delay_steps", "disturbed_run", "nominal_run", "run_case", "run_benchmark",
           "CONTROLLER_NAMES", "check_controller", "build_controller", "ControllerFactory"]

#: simulated time of a run [s] and physics timestep [s] (theirs: t_final = 10, dt = 0.002)
DURATION = 10.0
TIMESTEP = 2e-3


def delay_steps(delay: float, timestep: float, *, unscaled: bool = False) -> int:
    """A measurement delay [s] in whole physics steps of ``timestep`` [s]: rounded, or truncated as theirs
    (``int(delay / dt)``) when ``unscaled`` (at their 21 levels and 2 ms both give the same steps)."""
    steps = delay / timestep
    return int(steps) if unscaled else int(round(steps))


def disturbed_run(controller, case: Case, *, duration: float = DURATION, timestep: float = TIMESTEP,
                  setup: Setup | None = None, initial_state=None):
    """Simulate ``controller`` (built for ``setup.arm``) under the disturbance of ``case`` on the arm of ``setup``
    (default :data:`DEFAULT_SETUP`) by the setup's protocol from ``initial_state`` (z [rad, rad/s]; None: hanging
    at rest); returns the :class:`~acrobot_mj.sim.runner.SimResult`.

    Protocol ``"double_pendulum"``: the controller once per step, held (``control_period = timestep``), always
    wrapped in their step (:class:`~acrobot_mj.sim.disturb.Disturbed` with their draws); pulses by
    :func:`~acrobot_mj.sim.disturb.their_pulses` on the elbow; Ir by
    :class:`~acrobot_mj.sim.disturb.MotorInertia`."""
    from acrobot_mj.sim.runner import simulate  # CLI start-up: the bench parser reads studies.bench, which imports this module; mujoco loads when it runs

    controller = as_controller(controller)
    s = DEFAULT_SETUP if setup is None else setup
    arm, damping, friction = None, s.damping, s.friction
    kw: dict = {}
    perturbation = None
    seed = np.random.SeedSequence(case.seed) if case.seed else None
    if case.category == "model" and case.variable == "Ir":
        perturbation = MotorInertia(case.value, GEAR_RATIO)
    elif case.category == "model" and case.variable in ("b1", "b2", "c1", "c2"):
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
        amplitudes = (0.5 * s.torque_scale, 5.0 * s.torque_scale)
        rng = np.random.default_rng(seed)
        perturbation = (their_pulses(rng, t_max=duration, timestep=timestep, amplitude_range=amplitudes)
                        if s.theirs else random_pulses(rng, t_max=duration, amplitude_range=amplitudes))
    if s.torque_limit is not None:
        kw["torque_limit"] = s.torque_limit
    if s.theirs:
        wrapped = Disturbed(controller, seed=seed, protocol="double_pendulum", **kw)
    else:  # without a signal disturbance the wrapper would pass every call through unchanged: the plain run is the
        # same run, and the paper's controllers then run as the compiled callback (the same numbers)
        wrapped = Disturbed(controller, seed=seed, **kw) if kw else controller
    own = isinstance(getattr(controller, "params", None), AcrobotParams)
    return simulate(wrapped, None if own else s.params, model_error=arm, initial_state=initial_state,
                    duration=duration, timestep=timestep, damping=damping, frictionloss=friction,
                    perturbation=perturbation,
                    control_period=timestep if s.theirs else None)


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
      jobs: worker processes of a local Dask cluster (default: the cores available, never more than the runs,
        once the runs left would take more than :data:`~acrobot_mj.studies.parallel.LOCAL_WORTH` s in this process);
        1 runs in this process. scheduler: a Dask scheduler's address (``tcp://HOST:PORT``) to run on instead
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
                        unit="run", what="run", chunk=None)
    out = {}
    settings = {"n_levels": n_levels, "reps": reps, "profiles": profiles, "seed": seed, "duration_s": duration,
                "timestep_s": timestep, "torque_scale": s.torque_scale, "damping_scale": s.damping_scale,
                "success_eps": list(DP_EPS), "strict_box": list(PAPER_ALPHA), "protocol": s.protocol}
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
    """Keyword arguments of :class:`acrobot_mj.controllers.adaptive.RobustController` from ``"KEY=VALUE,..."``."""
    return parse_options(text, ROBUST2_OPTIONS, what="robust2")


def build_controller(spec: str, arm=None):
    """The controller of a spec of :mod:`acrobot_mj.studies.spec` (:func:`~acrobot_mj.studies.spec.build`)
    for ``arm`` (default the paper's)."""
    return build(spec) if arm is None else build(spec, arm=arm)


@dataclass(frozen=True)
class ControllerFactory:
    """A picklable, hashable controller factory for the worker processes: the controller of a spec for ``arm``
    (an Arm; None: the paper's)."""

    spec: str
    arm: object = None

    def __call__(self):
        return build_controller(self.spec, self.arm)
