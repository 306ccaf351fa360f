"""Benchmarks, measured side by side in one process with repeats and medians (``acrobot-mj bench``).

Rates are steps of simulated physics per wall-clock second on this machine. Timing belongs here, never in
tests; the suite runs :func:`run` once with a tiny size as a smoke test. Keys of :func:`run`:

* ``bare_steps_per_s``: a Python loop of ``mj_step`` on the paper's model (RK4, 1 ms, no controller);
* ``closed_loop_steps_per_s``: :func:`~acrobot_mj.sim.runner.simulate` with the paper's controller (26), compiled
  callback, logging every step; ``closed_loop_ratio`` = closed loop / bare;
  ``closed_loop_python_callback_*``: the same with the Python callback;
* ``search_candidates_per_s``, ``search_candidate_steps_per_s``: the batched evaluator
  (:func:`acrobot_mj.studies.search.benchmark`); ``search_speedup``: its candidate-steps per second over the bare
  ``mj_step`` rate measured interleaved with it;
* ``render_fps``: frames per second of a 640x480 video including the physics and the H.264 encoding
  (``render_only_fps``: rendering alone);
* ``reproduce_s``: wall time of the reproduction (runs, reference, figures, claims).
"""

from __future__ import annotations

import platform
import statistics
import time

import numpy as np

__all__ = ["bare_steps_per_s", "closed_loop_steps_per_s", "run"]


def _median_rate(fn, repeats: int) -> float:
    return float(statistics.median(fn() for _ in range(repeats)))


def bare_steps_per_s(steps: int = 20000, repeats: int = 5, *, timestep: float = 1e-3) -> float:
    """MuJoCo's bare step rate on the paper's model: a Python loop of ``mj_step`` (RK4, no controller)."""
    import mujoco

    from acrobot_mj.arm.model import Handles, load
    from acrobot_mj.sim.runner import INITIAL_STATE

    m = load(timestep=timestep)
    d = mujoco.MjData(m)
    h = Handles.of(m)

    def once() -> float:
        h.set_state(m, d, INITIAL_STATE)
        d.qpos[h.qpos[0]] -= 0.3  # swinging, not at rest
        t0 = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(m, d)
        return steps / (time.perf_counter() - t0)

    return _median_rate(once, repeats)


def closed_loop_steps_per_s(steps: int = 10000, repeats: int = 5, *, compiled: bool | None = None) -> float:
    """Rate of :func:`acrobot_mj.sim.runner.simulate` with the paper's controller (26), logging every step."""
    from acrobot_mj.controllers.paper import HybridController
    from acrobot_mj.sim.runner import simulate

    simulate(HybridController(), duration=0.01, compiled=compiled)  # warm-up: compiles the callback once

    def once() -> float:
        t0 = time.perf_counter()
        simulate(HybridController(), duration=steps * 1e-3, compiled=compiled)
        return steps / (time.perf_counter() - t0)

    return _median_rate(once, repeats)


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
    out["closed_loop_python_callback_ratio"] = out["closed_loop_python_callback_steps_per_s"] / out["bare_steps_per_s"]
    from acrobot_mj.studies import search

    sb = search.benchmark(candidates=max(16, int(2000 * size)), repeats=repeats, bare_steps=steps,
                          horizon=10.0 if size >= 1.0 else 1.0)
    out["search_candidate_steps_per_s"] = sb["candidate_steps_per_s"]
    out["search_candidates_per_s"] = sb["candidates_per_s"]
    out["search_bare_steps_per_s"] = sb["bare_steps_per_s"]  # the bare rate measured interleaved with the search
    out["search_speedup"] = sb["speedup"]
    out["search_threads"] = sb["threads"]
    from acrobot_mj.studies.bench_nlink import benchmark as nlink_benchmark

    nb = nlink_benchmark(batch=max(16, int(2000 * size)), steps=max(10, int(1000 * size)), bare_steps=steps,
                         repeats=repeats)
    out["three_link_arm"] = nb["arm"]
    out["three_link_bare_steps_per_s"] = nb["bare_mj_steps_per_s"]  # bare mj_step on its MJCF, RK4 1 ms
    out["three_link_batched_state_steps_per_s"] = nb["batched_state_steps_per_s"]  # the n-link model, batched RK4
    out["three_link_batched_ratio"] = nb["ratio"]
    out["three_link_closed_loop_steps_per_s"] = nb["closed_loop_steps_per_s"]  # the paper's method, compiled
    out["three_link_closed_loop_ratio"] = nb["closed_loop_ratio"]
    from acrobot_mj.viz.render import benchmark_fps

    rb = benchmark_fps(8.0 if size >= 1.0 else 0.5)
    out["render_fps"] = rb.total_fps  # physics + rendering + H.264 encoding, 640x480
    out["render_only_fps"] = rb.render_fps
    out["render_backend"] = rb.backend
    out["reproduce_s"] = reproduce_seconds() if size >= 1.0 else None
    return out


def _cores() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
