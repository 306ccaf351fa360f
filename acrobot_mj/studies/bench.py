"""Benchmarks, measured side by side in one process with repeats and medians (``acrobot-mj bench``).

Rates are steps of simulated physics per wall-clock second on this machine. Timing belongs here, never in
tests; the suite runs :func:`run` once with a tiny size as a smoke test. Keys of :func:`run`:

* ``bare_steps_per_s``: a Python loop of ``mj_step`` on the paper's model (RK4, 1 ms, no controller);
* ``bare_rollout_state_steps_per_s``, ``bare_rollout_ratio``: MuJoCo's multi-threaded C rollouts
  (``mujoco.rollout``, no controller) of many states, and their ratio over a Python loop of ``mj_step``
  (:func:`rollout_benchmark`);
* ``closed_loop_steps_per_s``: :func:`~acrobot_mj.sim.runner.simulate` with the paper's controller (26), compiled
  callback, logging every step; ``closed_loop_ratio`` = closed loop / bare;
  ``closed_loop_python_callback_*``: the same with the Python callback;
* ``search_candidates_per_s``, ``search_candidate_steps_per_s``: the search's batched evaluator on the paper's arm
  (:func:`search_benchmark`); ``search_speedup``: its candidate-steps per second over the bare ``mj_step`` rate
  measured interleaved with it;
* ``three_link_*``: the three-link arm with a passive first joint (:func:`nlink_benchmark`): bare ``mj_step`` on
  its MJCF, the batched n-link model's RK4 rollout and its ratio, the closed loop of the paper's method;
* ``robustness_runs_per_s``: closed-loop runs per second of the robustness benchmark (reduced size: the paper's
  controller, the delay and torque-response categories, in this process);
* ``robustness_s``: wall time of the full robustness benchmark with ``acrobot-mj robustness``'s defaults on every
  core (:func:`robustness_seconds`; reduced in proportion below size 1);
* ``drake``: Drake's ``AcrobotPlant`` with its ``AcrobotSpongController`` (fixed-step RK3) beside acrobot-mj's
  closed loop, in derivative evaluations (stages) per second and their ratio (:func:`drake_benchmark`), or
  ``{"absent": ...}`` without pydrake (the optional ``drake`` extra);
* ``search_dask_candidates_per_s_1_worker``, ``..._2_workers``: the batched evaluator's candidates per second
  on a local Dask cluster of 1 and of 2 worker processes (one numba thread each; the cluster's start is not
  timed); ``search_parallel_efficiency`` = rate with 2 / (2 x rate with 1);
* ``loop_s_per_task``, ``dask_s_per_task``: seconds per trivial task of a map of 100 in a plain loop and on the
  local cluster of 2 workers (the cost of the Dask path for small jobs);
* ``render_fps``: frames per second of a video at the default size (``render_size``, 768x432, 16:9) including
  the physics and the H.264 encoding (``render_only_fps``: rendering alone), medians of up to 3 videos, after a
  warm-up (the process's one-off costs: imports, the first OpenGL context);
* ``reproduce_s``: wall time of the reproduction (runs, reference, figures, claims); ``compare_s``: of ``acrobot-mj
  compare`` with its defaults (:func:`compare_seconds`); both None below size 1.
"""

from __future__ import annotations

import platform
from importlib.metadata import version
import statistics
import time

import numba
import numpy as np

from acrobot_mj.arm import dynamics
from acrobot_mj.arm.builtin import arm_from
from acrobot_mj.arm.params import INITIAL_STATE, PAPER
from acrobot_mj.controllers.energy import SpongController
from acrobot_mj.controllers.paper import HybridController
from acrobot_mj.controllers.planned import Plan, PlannedController
from acrobot_mj.studies import search
from acrobot_mj.studies.robustness import runs as robustness
from acrobot_mj.studies.robustness.cases import CONTROLLER_NAMES
from acrobot_mj.studies.parallel import Engine, cores
from acrobot_mj.viz.options import HEIGHT, WIDTH
from acrobot_mj.viz.video_speed import benchmark_fps

__all__ = ["bare_steps_per_s", "closed_loop_steps_per_s", "robustness_runs_per_s", "robustness_seconds",
           "drake_benchmark", "DRAKE_ABSENT", "rollout_benchmark", "dask_figures", "search_benchmark",
           "nlink_benchmark", "SWING_UP_PLANS", "run", "performance_markdown"]

#: a plan (rows p1, p2, p3, end_turns per active joint) that swings the arm up and balances it within 2 s, for
#: the closed-loop benchmark (found by a random search over the search box; see docs/research/log.md)
SWING_UP_PLANS = {"three-link-passive-first": ((0.496, 6.46, 16.184, 1), (0.585, 19.069, 17.601, 0))}


def _arm_model():
    """:mod:`acrobot_mj.arm.model`, imported when a benchmark runs."""
    from acrobot_mj.arm import model  # CLI start-up: the parser reads this module; mujoco loads when it runs

    return model


def _median_rate(fn, repeats: int) -> float:
    return float(statistics.median(fn() for _ in range(repeats)))


def bare_steps_per_s(steps: int = 20000, repeats: int = 5, *, timestep: float = 1e-3) -> float:
    """MuJoCo's bare step rate on the paper's model: a Python loop of ``mj_step`` (RK4, no controller)."""
    import mujoco

    m = _arm_model().load(timestep=timestep)
    d = mujoco.MjData(m)
    h = _arm_model().Handles.of(m)

    def once() -> float:
        h.set_state(m, d, INITIAL_STATE)
        d.qpos[h.qpos[0]] -= 0.3  # swinging, not at rest
        t0 = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(m, d)
        return steps / (time.perf_counter() - t0)

    return _median_rate(once, repeats)


def _bare_c_rate(steps: int, *, timestep: float = 1e-3) -> float:
    """RK4 steps per second of MuJoCo alone on the paper's model: one ``mj_step(nstep=steps)`` call (the loop in
    C, no controller, no callback, no log), swinging from 0.3 rad off hanging at rest."""
    import mujoco

    m = _arm_model().load(timestep=timestep)
    d = mujoco.MjData(m)
    h = _arm_model().Handles.of(m)
    h.set_state(m, d, INITIAL_STATE)
    d.qpos[h.qpos[0]] -= 0.3
    t0 = time.perf_counter()
    mujoco.mj_step(m, d, nstep=steps)
    return steps / (time.perf_counter() - t0)


def _closed_loop_rate(controller, steps: int, *, compiled: bool | None = None, timestep: float = 1e-3) -> float:
    """RK4 steps per second of one :func:`~acrobot_mj.sim.runner.simulate` run of ``steps`` steps from (22)."""
    from acrobot_mj.sim.runner import simulate  # CLI start-up: the parser reads this module; mujoco loads when it runs

    t0 = time.perf_counter()
    simulate(controller, duration=steps * timestep, timestep=timestep, compiled=compiled)
    return steps / (time.perf_counter() - t0)


def closed_loop_steps_per_s(steps: int = 10000, repeats: int = 5, *, compiled: bool | None = None) -> float:
    """Rate of :func:`acrobot_mj.sim.runner.simulate` with the paper's controller (26), logging every step."""
    _closed_loop_rate(HybridController(), 10, compiled=compiled)  # warm-up: compiles the callback once
    return _median_rate(lambda: _closed_loop_rate(HybridController(), steps, compiled=compiled), repeats)


def rollout_benchmark(*, batch: int = 64, steps: int = 1000, repeats: int = 5, seed: int = 0,
                      timestep: float = 1e-3) -> dict:
    """MuJoCo's C rollouts (``mujoco.rollout.rollout``, one MjData per core, no controller) of ``batch`` random
    states for ``steps`` steps each on the paper's model (RK4, ``timestep`` [s]), beside a Python loop of
    ``mj_step`` over the same states, interleaved for ``repeats`` repeats; medians.

    Returns:
      dict with ``state_steps_per_s`` (batch x steps / wall time of the rollouts), ``loop_steps_per_s`` (the
      Python loop), ``ratio`` (median of the per-repeat ratios), ``threads`` and the sizes.
    """
    import mujoco
    from mujoco import rollout

    model = _arm_model().load(timestep=timestep)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    data = mujoco.MjData(model)
    h = _arm_model().Handles.of(model)
    x0 = np.zeros((batch, mujoco.mj_stateSize(model, spec)))
    rng = np.random.default_rng(seed)
    for x in x0:
        h.set_state(model, data, np.concatenate([rng.uniform(-np.pi, np.pi, 2), rng.uniform(-1.0, 1.0, 2)]))
        mujoco.mj_getState(model, data, x, spec)
    datas = [mujoco.MjData(model) for _ in range(_cores())]
    rollout.rollout(model, datas, x0[:1], nstep=1)  # warm-up
    fast, loop = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        rollout.rollout(model, datas, x0, nstep=steps)
        fast.append(batch * steps / (time.perf_counter() - t0))
        t0 = time.perf_counter()
        for x in x0:
            mujoco.mj_setState(model, data, x, spec)
            for _ in range(steps):
                mujoco.mj_step(model, data)
        loop.append(batch * steps / (time.perf_counter() - t0))
    return {"state_steps_per_s": float(statistics.median(fast)), "loop_steps_per_s": float(statistics.median(loop)),
            "ratio": float(statistics.median(f / b for f, b in zip(fast, loop))), "threads": len(datas),
            "batch": batch, "steps": steps, "repeats": repeats}


def robustness_runs_per_s(*, size: float = 1.0) -> float:
    """Runs per second of :func:`acrobot_mj.studies.robustness.runs.run_benchmark` (the paper's controller, delay and
    torque response, ``max(2, 5 size)`` levels each, 10 s runs (1 s below size 1); in this process, the
    controller built before the timing)."""
    n = max(2, int(5 * size))
    kw = dict(categories=("delay", "torque_response"), jobs=1)
    factories = {"paper": robustness.ControllerFactory("paper")}
    robustness.run_benchmark(factories, n_levels=2, duration=0.1, **kw)  # builds the controller: not timed
    t0 = time.perf_counter()
    res = robustness.run_benchmark(factories, n_levels=n, duration=robustness.DURATION if size >= 1.0 else 1.0, **kw)
    runs = sum(c.runs for c in res["paper"].categories.values())
    return runs / (time.perf_counter() - t0)


def robustness_seconds(*, size: float = 1.0) -> float:
    """Wall time [s] of :func:`acrobot_mj.studies.robustness.runs.run_benchmark` with ``acrobot-mj robustness``'s
    defaults (the five default controllers on the paper's arm, every category, 21 levels, 50 profiles, seed 0, every
    core), the controllers' design included; below size 1 a proportionally reduced run (the paper's controller,
    ``max(2, 21 size)`` levels, ``max(1, 50 size)`` profiles, one run per level, 1 s runs, in this process)."""
    t0 = time.perf_counter()
    if size >= 1.0:
        robustness.run_benchmark({n: robustness.ControllerFactory(n) for n in CONTROLLER_NAMES})
    else:
        robustness.run_benchmark({"paper": robustness.ControllerFactory("paper")}, n_levels=max(2, int(21 * size)),
                                 profiles=max(1, int(50 * size)), reps=1, duration=1.0, jobs=1)
    return time.perf_counter() - t0


#: what ``bench --json`` says in place of the Drake figures when pydrake is not installed
DRAKE_ABSENT = "pip install acrobot-mj[drake]"


def drake_benchmark(*, duration: float = 20.0, repeats: int = 5, timestep: float = 1e-3) -> dict:
    """Drake's ``AcrobotPlant`` closed by its ``AcrobotSpongController`` (pydrake.examples, in a Diagram) beside
    acrobot-mj's closed loop (:func:`~acrobot_mj.sim.runner.simulate`, the paper's controller (26), compiled
    callback, logging every step; and acrobot-mj's port of the same Spong controller), ``duration`` s each at
    ``timestep`` s, interleaved for ``repeats`` repeats; medians.

    Drake integrates with its fixed-step third-order Runge-Kutta (``runge_kutta3``, error control off: Drake
    offers no RK4), its plant set to the paper's arm (21) without damping (its controller keeps Drake's default
    arm, which differs in J1 = 0.083, g = 9.81 and damping 0.1), from theta = (0.1, 0) (Drake's angles: 0 hangs
    down). A stage is one evaluation of the closed loop's derivative: Drake's count, acrobot-mj's RK4 four per step.

    Returns:
      dict with ``drake_version``, ``integrator``, ``drake_stages_per_step``, ``drake_stages_per_s``,
      ``drake_steps_per_s``, ``acrobot_mj_stages_per_s``, ``ratio`` (acrobot-mj / Drake stages per second, median
      of the per-repeat ratios), ``acrobot_mj_spong_stages_per_s`` and ``spong_ratio`` (the same for the Spong
      port), ``mujoco_bare_stages_per_s`` (MuJoCo's RK4 alone, :func:`_bare_c_rate`: the ceiling of any closed
      loop in MuJoCo), ``bare_ratio`` (it / Drake's), ``closed_loop_of_bare`` (the paper's closed loop / it),
      ``drake_final_state``, the sizes and the per-repeat figures; or ``{"absent": DRAKE_ABSENT}`` when
      pydrake cannot be imported.
    """
    try:
        from pydrake.examples import AcrobotPlant, AcrobotSpongController
        from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
        from pydrake.systems.framework import DiagramBuilder
    except ImportError:
        return {"absent": DRAKE_ABSENT}
    builder = DiagramBuilder()
    plant, spong = builder.AddSystem(AcrobotPlant()), builder.AddSystem(AcrobotSpongController())
    builder.Connect(plant.get_output_port(0), spong.get_input_port(0))
    builder.Connect(spong.get_output_port(0), plant.get_input_port(0))
    simulator = Simulator(builder.Build())
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta3", max_step_size=timestep,
                                         use_error_control=False), simulator)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    arm = plant.get_mutable_parameters(plant_context)
    for name, value in (("m1", PAPER.m1), ("m2", PAPER.m2), ("l1", PAPER.L1), ("lc1", PAPER.l1),
                        ("lc2", PAPER.l2), ("Ic1", PAPER.J1), ("Ic2", PAPER.J2), ("b1", 0.0), ("b2", 0.0),
                        ("gravity", PAPER.g)):
        getattr(arm, f"set_{name}")(value)
    integrator = simulator.get_integrator()
    steps = round(duration / timestep)

    def drake_once() -> tuple[float, int]:
        context.SetTime(0.0)
        plant_context.get_mutable_continuous_state_vector().SetFromVector([0.1, 0.0, 0.0, 0.0])
        simulator.Initialize()
        integrator.ResetStatistics()
        t0 = time.perf_counter()
        simulator.AdvanceTo(duration)
        dt = time.perf_counter() - t0
        return integrator.get_num_derivative_evaluations() / dt, integrator.get_num_steps_taken() / dt

    paper, baseline = HybridController(), SpongController()
    _closed_loop_rate(paper, 10, timestep=timestep)  # warm-up: compiles the callback once
    drake, drake_steps, ours, spong_port, bare = [], [], [], [], []
    for _ in range(repeats):
        stages, taken = drake_once()
        drake.append(stages)
        drake_steps.append(taken)
        ours.append(4 * _closed_loop_rate(paper, steps, timestep=timestep))
        spong_port.append(4 * _closed_loop_rate(baseline, steps, timestep=timestep))
        bare.append(4 * _bare_c_rate(steps, timestep=timestep))
    return {
        "drake_version": version("drake"),
        "integrator": f"Drake runge_kutta3, fixed step {timestep * 1e3:g} ms; acrobot-mj MuJoCo RK4, same step",
        "drake_stages_per_step": integrator.get_num_derivative_evaluations() / integrator.get_num_steps_taken(),
        "drake_stages_per_s": float(statistics.median(drake)),
        "drake_steps_per_s": float(statistics.median(drake_steps)),
        "acrobot_mj_stages_per_s": float(statistics.median(ours)),
        "ratio": float(statistics.median(o / d for o, d in zip(ours, drake))),
        "acrobot_mj_spong_stages_per_s": float(statistics.median(spong_port)),
        "spong_ratio": float(statistics.median(o / d for o, d in zip(spong_port, drake))),
        "mujoco_bare_stages_per_s": float(statistics.median(bare)),
        "bare_ratio": float(statistics.median(b / d for b, d in zip(bare, drake))),
        "closed_loop_of_bare": float(statistics.median(o / b for o, b in zip(ours, bare))),
        "drake_final_state": [float(x) for x in plant_context.get_continuous_state_vector().CopyToVector()],
        "duration_s": duration,
        "repeats": repeats,
        "per_repeat": {"drake_stages_per_s": drake, "acrobot_mj_stages_per_s": ours,
                       "acrobot_mj_spong_stages_per_s": spong_port, "mujoco_bare_stages_per_s": bare},
    }


def _noop(x):
    return x


def dask_figures(*, size: float = 1.0, repeats: int = 3) -> dict:
    """The search on a local Dask cluster of 1 and 2 workers of one numba thread each, and the cost per task of
    Dask against a plain loop.

    Returns dict with ``search_dask_candidates_per_s_1_worker``, ``search_dask_candidates_per_s_2_workers``
    (medians of ``repeats``), ``search_parallel_efficiency``, ``loop_s_per_task`` and ``dask_s_per_task`` (100
    trivial tasks).
    """
    rng = np.random.default_rng(0)
    lo, hi = np.array(search.SEARCH_BOUNDS).T
    n = max(64, int(2000 * size))
    horizon = 10.0 if size >= 1.0 else 1.0
    out = {}
    for workers in (1, 2):
        with Engine(jobs=workers, in_process=False, threads=1) as engine:  # one thread each: scaling by workers
            warm = search.paper_candidates(lo + (hi - lo) * rng.random((2 * workers, 3)))
            search.evaluate_chunked("paper", warm, chunk=1, engine=engine, horizon=0.01)  # starts the workers

            def once() -> float:
                p = search.paper_candidates(lo + (hi - lo) * rng.random((n, 3)))
                t0 = time.perf_counter()
                search.evaluate_chunked("paper", p, chunk=max(8, n // 32), engine=engine, horizon=horizon)
                return n / (time.perf_counter() - t0)

            out[f"search_dask_candidates_per_s_{workers}_worker{'s' if workers > 1 else ''}"] = _median_rate(
                once, repeats)
            if workers == 2:
                engine.map(_noop, range(10))
                t0 = time.perf_counter()
                engine.map(_noop, range(100))
                out["dask_s_per_task"] = (time.perf_counter() - t0) / 100
    out["search_parallel_efficiency"] = (out["search_dask_candidates_per_s_2_workers"]
                                         / (2 * out["search_dask_candidates_per_s_1_worker"]))
    with Engine(jobs=1) as engine:
        t0 = time.perf_counter()
        engine.map(_noop, range(100))
        out["loop_s_per_task"] = (time.perf_counter() - t0) / 100
    return out


def reproduce_seconds() -> float:
    """Wall time of the command ``acrobot-mj reproduce`` (a fresh process: runs, reference, figures, claims, MP4)."""
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "acrobot_mj.cli", "reproduce", "--out-dir", tmp], check=True,
                       capture_output=True)
        return time.perf_counter() - t0


def search_benchmark(*, candidates: int = 2000, repeats: int = 5, bare_steps: int = 20000, seed: int = 0,
                     horizon: float = search.HORIZON) -> dict:
    """The search's evaluator speed on the paper's arm against bare ``mj_step``, measured side by side.

    Each repeat times a Python loop of ``bare_steps`` calls of ``mujoco.mj_step`` on the same model (RK4, 1 ms,
    no controller callback), then :func:`~acrobot_mj.studies.search.evaluate` on ``candidates`` random
    candidates (p1, p2, p3) in :data:`~acrobot_mj.studies.search.SEARCH_BOUNDS` (fresh ones each repeat, same seed
    stream). Medians over the repeats.

    Returns:
      dict with ``candidate_steps_per_s`` (RK4 steps the evaluator integrated per second; switched
      candidates stop early, so this counts the steps really done), ``candidates_per_s``, ``bare_steps_per_s``,
      ``speedup`` (median of the per-repeat ratios), ``compile_s`` (first call, includes numba's cache load or
      compile), the raw per-repeat figures and the thread count.
    """
    import mujoco

    INTEGRATORS, load = _arm_model().INTEGRATORS, _arm_model().load

    rng = np.random.default_rng(seed)
    lo, hi = np.array(search.SEARCH_BOUNDS).T
    t0 = time.perf_counter()
    search.evaluate("paper", search.paper_candidates([0.5, 9.0, 5.0]), horizon=0.01)
    compile_s = time.perf_counter() - t0
    model = load()
    data = mujoco.MjData(model)
    bare, cand_steps, cand = [], [], []
    for _ in range(repeats):
        mujoco.mj_resetData(model, data)
        t0 = time.perf_counter()
        for _ in range(bare_steps):
            mujoco.mj_step(model, data)
        bare.append(bare_steps / (time.perf_counter() - t0))
        p = search.paper_candidates(lo + (hi - lo) * rng.random((candidates, 3)))
        t0 = time.perf_counter()
        ev = search.evaluate("paper", p, horizon=horizon)
        dt = time.perf_counter() - t0
        cand_steps.append(float(ev.steps.sum()) / dt)
        cand.append(candidates / dt)
    ratios = [c / b for c, b in zip(cand_steps, bare)]
    return {
        "candidate_steps_per_s": float(np.median(cand_steps)),
        "candidates_per_s": float(np.median(cand)),
        "bare_steps_per_s": float(np.median(bare)),
        "speedup": float(np.median(ratios)),
        "compile_s": compile_s,
        "threads": numba.get_num_threads(),
        "candidates": candidates,
        "horizon": horizon,
        "repeats": repeats,
        "per_repeat": {"candidate_steps_per_s": cand_steps, "bare_steps_per_s": bare, "speedup": ratios},
        "model": {"integrator": next(k for k, v in INTEGRATORS.items() if v == model.opt.integrator),
                  "timestep": float(model.opt.timestep)},
    }


def nlink_benchmark(arm="three-link-passive-first", *, batch: int = 2000, steps: int = 1000, bare_steps: int = 20000,
                    repeats: int = 5, seed: int = 0, timestep: float = 1e-3) -> dict:
    """State-steps per second of :func:`~acrobot_mj.arm.dynamics.rollout` (RK4, ``timestep`` [s], tau = 0) over
    ``batch`` random states beside a Python loop of ``bare_steps`` ``mujoco.mj_step`` on the arm's MJCF (RK4, same
    timestep, no controller), and, for an arm of :data:`SWING_UP_PLANS`, the closed loop of the paper's method
    (compiled callback, ``bare_steps`` steps from hanging: the swing-up, then balancing), interleaved for
    ``repeats`` repeats; medians.

    Args:
      arm: an Arm, a built-in name or a TOML path (default: the three-link arm with a passive first joint).

    Returns:
      dict with ``arm``, ``links``, ``batched_state_steps_per_s`` (batch x steps / wall time),
      ``bare_mj_steps_per_s``, ``ratio`` (median of the per-repeat ratios), ``closed_loop_steps_per_s`` and
      ``closed_loop_ratio`` (closed loop / bare, median of the per-repeat ratios; None without a plan),
      ``compile_s`` (first call: numba's cache load or compile), ``threads``, the sizes and the per-repeat figures.
    """
    import mujoco


    arm = arm_from(arm)
    n = arm.n
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    dynamics.rollout(arm, np.zeros((1, 2 * n)), steps=1, timestep=timestep)
    compile_s = time.perf_counter() - t0
    model = _arm_model().load(arm, timestep=timestep)
    data = mujoco.MjData(model)
    controller = None
    rows = next((p for name, p in SWING_UP_PLANS.items() if arm_from(name) == arm), None)
    if rows is not None:
        controller = PlannedController(arm, Plan.for_arm(arm, rows))
        _closed_loop_rate(controller, 10, timestep=timestep)  # warm-up: compiles the callback once
    batched, bare, closed = [], [], []
    for _ in range(repeats):
        mujoco.mj_resetData(model, data)
        data.qpos[:] = rng.uniform(-np.pi, np.pi, n)
        t0 = time.perf_counter()
        for _ in range(bare_steps):
            mujoco.mj_step(model, data)
        bare.append(bare_steps / (time.perf_counter() - t0))
        z0 = np.concatenate([rng.uniform(-np.pi, np.pi, (batch, n)), rng.uniform(-1.0, 1.0, (batch, n))], axis=1)
        t0 = time.perf_counter()
        dynamics.rollout(arm, z0, steps=steps, timestep=timestep)
        batched.append(batch * steps / (time.perf_counter() - t0))
        if controller is not None:
            closed.append(_closed_loop_rate(controller, bare_steps, timestep=timestep))
    ratios = [b / m for b, m in zip(batched, bare)]
    closed_ratios = [c / m for c, m in zip(closed, bare)]
    return {
        "arm": arm.name,
        "links": n,
        "batched_state_steps_per_s": float(statistics.median(batched)),
        "bare_mj_steps_per_s": float(statistics.median(bare)),
        "ratio": float(statistics.median(ratios)),
        "closed_loop_steps_per_s": float(statistics.median(closed)) if closed else None,
        "closed_loop_ratio": float(statistics.median(closed_ratios)) if closed else None,
        "compile_s": compile_s,
        "threads": numba.get_num_threads(),
        "batch": batch,
        "steps": steps,
        "bare_steps": bare_steps,
        "repeats": repeats,
        "timestep": timestep,
        "per_repeat": {"batched_state_steps_per_s": batched, "bare_mj_steps_per_s": bare, "ratio": ratios,
                       "closed_loop_steps_per_s": closed, "closed_loop_ratio": closed_ratios},
    }


def compare_seconds() -> float:
    """Wall time [s] of the command ``acrobot-mj compare`` with its defaults (a fresh process: the four default
    controllers from 21 starts at three timesteps and through the DOP853 reference on every core, the tables, the
    overlay figure and the side-by-side MP4)."""
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "acrobot_mj.cli", "compare", "--out-dir", tmp], check=True,
                       capture_output=True)
        return time.perf_counter() - t0


def run(*, size: float = 1.0, repeats: int = 5) -> dict:
    """All benchmarks, side by side; ``size`` scales the work (1.0 = the reported figures, 0.01 = smoke test)."""
    steps = max(100, int(20000 * size))
    out = {"machine": f"{platform.machine()}, {platform.processor() or 'cpu'}, {_cores()} cores",
           "python": platform.python_version()}
    import mujoco

    out["mujoco_version"] = mujoco.__version__
    out["bare_steps_per_s"] = bare_steps_per_s(steps, repeats)
    out["closed_loop_steps_per_s"] = closed_loop_steps_per_s(steps, repeats)
    out["closed_loop_python_callback_steps_per_s"] = closed_loop_steps_per_s(max(100, steps // 4), repeats,
                                                                             compiled=False)
    out["closed_loop_ratio"] = out["closed_loop_steps_per_s"] / out["bare_steps_per_s"]
    ro = rollout_benchmark(batch=max(4, int(64 * size)), steps=max(100, int(1000 * size)), repeats=repeats)
    out["bare_rollout_state_steps_per_s"] = ro["state_steps_per_s"]  # mujoco.rollout, one MjData per core
    out["bare_rollout_ratio"] = ro["ratio"]  # over the Python loop of mj_step measured interleaved with it
    out["closed_loop_python_callback_ratio"] = out["closed_loop_python_callback_steps_per_s"] / out["bare_steps_per_s"]
    sb = search_benchmark(candidates=max(16, int(2000 * size)), repeats=repeats, bare_steps=steps,
                          horizon=10.0 if size >= 1.0 else 1.0)
    out["search_candidate_steps_per_s"] = sb["candidate_steps_per_s"]
    out["search_candidates_per_s"] = sb["candidates_per_s"]
    out["search_bare_steps_per_s"] = sb["bare_steps_per_s"]  # the bare rate measured interleaved with the search
    out["search_speedup"] = sb["speedup"]
    out["search_threads"] = sb["threads"]
    out["robustness_runs_per_s"] = robustness_runs_per_s(size=size)
    out["robustness_s"] = robustness_seconds(size=size)
    out["drake"] = drake_benchmark(duration=steps * 1e-3, repeats=repeats)
    out.update(dask_figures(size=size, repeats=repeats))
    nb = nlink_benchmark(batch=max(16, int(2000 * size)), steps=max(10, int(1000 * size)), bare_steps=steps,
                         repeats=repeats)
    out["three_link_arm"] = nb["arm"]
    out["three_link_bare_steps_per_s"] = nb["bare_mj_steps_per_s"]  # bare mj_step on its MJCF, RK4 1 ms
    out["three_link_batched_state_steps_per_s"] = nb["batched_state_steps_per_s"]  # the n-link model, batched RK4
    out["three_link_batched_ratio"] = nb["ratio"]
    out["three_link_closed_loop_steps_per_s"] = nb["closed_loop_steps_per_s"]  # the paper's method, compiled
    out["three_link_closed_loop_ratio"] = nb["closed_loop_ratio"]
    videos = [benchmark_fps(8.0 if size >= 1.0 else 0.5) for _ in range(min(repeats, 3))]
    out["render_size"] = f"{WIDTH}x{HEIGHT}"
    out["render_fps"] = float(np.median([v.total_fps for v in videos]))  # physics + rendering + H.264, default size
    out["render_only_fps"] = float(np.median([v.render_fps for v in videos]))
    out["render_backend"] = videos[0].backend
    out["reproduce_s"] = reproduce_seconds() if size >= 1.0 else None
    out["compare_s"] = compare_seconds() if size >= 1.0 else None
    return out


def performance_markdown(res: dict) -> str:
    """The docs' performance table of one :func:`run` result (``bench --json``), figures to 2-3 digits."""

    def k(x):  # thousands, as "183 k"
        return f"{x / 1e3:.0f} k"

    def m(x):
        return f"{x / 1e6:.1f} M"

    reproduce = "not measured" if res.get("reproduce_s") is None else f"{res['reproduce_s']:.1f} s"
    rows = [
        ("bare `mj_step` (Python loop, RK4, 1 ms, no controller)", f"{k(res['bare_steps_per_s'])} steps/s"),
        *([("bare `mujoco.rollout` of 64 states (C threads, one per core, no controller)",
             f"{k(res['bare_rollout_state_steps_per_s'])} state-steps/s ({res['bare_rollout_ratio']:.1f}x the Python"
             " loop beside it)")] if "bare_rollout_ratio" in res else []),
        ("closed loop, `simulate()` with the paper's controller, compiled callback, logging every step",
         f"{k(res['closed_loop_steps_per_s'])} steps/s (ratio **{res['closed_loop_ratio']:.2f}**)"),
        ("the same with the plain Python callback",
         f"{k(res['closed_loop_python_callback_steps_per_s'])} steps/s (ratio"
         f" {res['closed_loop_python_callback_ratio']:.2f})"),
        ("batched search evaluator (the Acrobot's kernel, IEEE rounding: no fastmath)",
         f"{m(res['search_candidate_steps_per_s'])} candidate-steps/s, {res['search_candidates_per_s']:.0f}"
         f" candidates/s (**{res['search_speedup']:.0f}x** the bare rate)"),
        ("the search on a local Dask cluster, 1 worker / 2 workers of one thread each",
         f"{res['search_dask_candidates_per_s_1_worker']:.0f} / {res['search_dask_candidates_per_s_2_workers']:.0f}"
         f" candidates/s (parallel efficiency {res['search_parallel_efficiency']:.2f})"),
        ("a trivial task on the Dask path / in the plain loop",
         f"{res['dask_s_per_task'] * 1e3:.1f} ms / {res['loop_s_per_task'] * 1e6:.2f} us"),
        ("robustness benchmark, reduced size (the paper's controller, 10 runs of 10 s, one process)",
         f"{res['robustness_runs_per_s']:.1f} runs/s"),
        *([("robustness benchmark, full size (`acrobot-mj robustness`'s defaults: five controllers, every core)",
            "not measured" if res["robustness_s"] is None else f"{res['robustness_s']:.0f} s")]
          if "robustness_s" in res else []),
        *_drake_rows(res.get("drake")),
        (f"three-link arm ({res['three_link_arm']}): bare `mj_step` on its MJCF",
         f"{k(res['three_link_bare_steps_per_s'])} steps/s"),
        ("three-link arm: closed loop of the paper's method, compiled callback (`simulate`)",
         f"{k(res['three_link_closed_loop_steps_per_s'])} steps/s (ratio {res['three_link_closed_loop_ratio']:.2f})"),
        ("three-link arm: the batched n-link model (RK4 rollout of 2000 states)",
         f"{m(res['three_link_batched_state_steps_per_s'])} state-steps/s ({res['three_link_batched_ratio']:.0f}x)"),
        (f"video at the default size ({res['render_size']}), physics + rendering + H.264 encoding",
         f"{res['render_fps']:.0f} frames/s (rendering alone {res['render_only_fps']:.0f})"),
        ("`acrobot-mj reproduce` (fresh process, everything including the MP4)", reproduce),
        *([("`acrobot-mj compare` with its defaults (fresh process, every core, tables, figure and MP4)",
            "not measured" if res["compare_s"] is None else f"{res['compare_s']:.0f} s")] if "compare_s" in res
          else []),
    ]
    head = (f"Measured on {res['machine']}, Python {res['python']}, MuJoCo {res['mujoco_version']},"
            f" {res['render_backend']} rendering.\n\n")
    return head + "| figure | value |\n|---|---|\n" + "".join(f"| {a} | {b} |\n" for a, b in rows)


def _drake_rows(drake: dict | None) -> list[tuple[str, str]]:
    """The performance table's rows of :func:`drake_benchmark`'s figures (none for a result without them)."""
    if drake is None:
        return []
    what = "Drake's `AcrobotPlant` + `AcrobotSpongController`, fixed-step RK3 at 1 ms"
    if "absent" in drake:
        return [(what, f"not measured (`{drake['absent']}`)")]
    return [(f"{what} (Drake {drake['drake_version']}), derivative evaluations",
             f"{drake['drake_stages_per_s'] / 1e3:.0f} k stages/s"),
            ("acrobot-mj's closed loop beside it (the paper's controller, compiled; RK4: 4 stages a step)",
             f"{drake['acrobot_mj_stages_per_s'] / 1e3:.0f} k stages/s (**{drake['ratio']:.2f}x** Drake's)"),
            ("acrobot-mj's port of the same Spong controller beside it",
             f"{drake['acrobot_mj_spong_stages_per_s'] / 1e3:.0f} k stages/s ({drake['spong_ratio']:.2f}x)"),
            *([("MuJoCo's RK4 alone beside them (`mj_step(nstep=...)`, no controller, no log): the ceiling",
                f"{drake['mujoco_bare_stages_per_s'] / 1e3:.0f} k stages/s ({drake['bare_ratio']:.2f}x Drake's; the"
                f" closed loop runs at {drake['closed_loop_of_bare']:.2f} of it)")] if "bare_ratio" in drake else [])]


def _cores() -> int:
    return cores()
