"""Speed of the batched analytic n-link model beside MuJoCo's bare ``mj_step`` on the same arm, in one run.

Timing belongs here, never in tests (the suite calls :func:`benchmark` once with tiny sizes as a smoke test).
"""

from __future__ import annotations

import statistics
import time

import mujoco
import numpy as np
import numba

from acrobot_mj.arm import dynamics
from acrobot_mj.arm.builtin import arm_from
from acrobot_mj.arm.model import load
from acrobot_mj.controllers.planned import Plan, PlannedController
from acrobot_mj.sim.runner import simulate

__all__ = ["benchmark", "SWING_UP_PLANS"]

#: a plan (rows p1, p2, p3, end_turns per active joint) that swings the arm up and balances it within 2 s, for
#: the closed-loop benchmark (found by a random search over the search box; see docs/research/log.md)
SWING_UP_PLANS = {"three-link-passive-first": ((0.496, 6.46, 16.184, 1), (0.585, 19.069, 17.601, 0))}


def benchmark(arm="three-link-passive-first", *, batch: int = 2000, steps: int = 1000, bare_steps: int = 20000,
              repeats: int = 5, seed: int = 0, timestep: float = 1e-3) -> dict:
    """State-steps per second of :func:`dynamics.rollout` (RK4, ``timestep`` [s], tau = 0) over ``batch``
    random states beside a Python loop of ``bare_steps`` ``mujoco.mj_step`` on the arm's MJCF (RK4, same
    timestep, no controller), and, for an arm of :data:`SWING_UP_PLANS`, the closed loop of the paper's method
    (:func:`~acrobot_mj.sim.runner.simulate`, compiled callback, ``bare_steps`` steps from hanging: the
    swing-up, then balancing), interleaved for ``repeats`` repeats; medians.

    Args:
      arm: an Arm, a built-in name or a TOML path (default: the three-link arm with a passive first joint).

    Returns:
      dict with ``arm``, ``links``, ``batched_state_steps_per_s`` (batch x steps / wall time),
      ``bare_mj_steps_per_s``, ``ratio`` (median of the per-repeat ratios), ``closed_loop_steps_per_s`` and
      ``closed_loop_ratio`` (closed loop / bare, median of the per-repeat ratios; None without a plan),
      ``compile_s`` (first call: numba's cache load or compile), ``threads``, the sizes and the per-repeat figures.
    """
    arm = arm_from(arm)
    n = arm.n
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    dynamics.rollout(arm, np.zeros((1, 2 * n)), steps=1, timestep=timestep)
    compile_s = time.perf_counter() - t0
    model = load(arm, timestep=timestep)
    data = mujoco.MjData(model)
    controller = None
    rows = next((p for name, p in SWING_UP_PLANS.items() if arm_from(name) == arm), None)
    if rows is not None:
        controller = PlannedController(arm, Plan.for_arm(arm, rows))
        simulate(controller, duration=0.01, timestep=timestep)  # warm-up: compiles the callback once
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
            t0 = time.perf_counter()
            simulate(controller, duration=bare_steps * timestep, timestep=timestep)
            closed.append(bare_steps / (time.perf_counter() - t0))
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
