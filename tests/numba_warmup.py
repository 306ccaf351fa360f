"""Fills numba's disk cache with the package's cached kernels before pytest-xdist's workers start.

On a cold cache (a fresh clone) two workers reaching the same kernel at about the same time would both compile it
(tens of seconds each, most of the suite's time on a fresh clone) and both write its cache entry. conftest.py runs
the parts below side by side (``python tests/numba_warmup.py PART``) on the controller, before any worker starts;
no kernel is in two parts, and no part compiles another's (:data:`IMPORTED_BY`). With a warm cache each part
only loads. Each part compiles the kernels of :data:`PARTS` through the package's own calls, with the argument
types the package passes; tests/test_xdist.py checks that every cached kernel of the package is in a part.
"""

from __future__ import annotations

import sys

import numpy as np

#: the cached kernels that the package calls from Python, {module: names} for each part (its process compiles or
#: loads them); a kernel in no part compiles where a test needs it. The parts run side by side (on two cores the
#: warm-up takes at least half of their summed CPU time): the parallel=True _rollout_batch alone is about a sixth
#: of the whole; serve_c is with the controllers' kernels, which are among its callees (docs/research/log.md,
#: 2026-12-21)
PARTS = (
    {"acrobot_mj.arm.dynamics": ("_rollout_batch",)},
    {"acrobot_mj.sim._callback": ("serve_c", "step_start"),
     "acrobot_mj.studies.search.evaluator": ("_batch",),
     "acrobot_mj.controllers.tvlqr": ("_swing_up_torque", "swing_up_kernel", "_control", "riccati_sweep"),
     "acrobot_mj.controllers.estimator": ("_predict", "nominal_rate", "_update", "_record"),
     "acrobot_mj.controllers.identifier": ("_add", "_gap"),
     "acrobot_mj.controllers.adaptive": ("robust_balancing_kernel", "_start", "_call"),
     "acrobot_mj.sim.fastcb": ("_robust2_begin",),
     "acrobot_mj.controllers.energy": ("_swing_up_torque", "_control"),
     "acrobot_mj.arm.paper_model": ("_one_state_derivative",)},
    {"acrobot_mj.arm.dynamics": ("_mass_matrix_batch", "_bias_batch", "_energy_batch", "_qacc_batch",
                                 "_active_torque_batch"),
     "acrobot_mj.controllers.planned": ("_control", "_tracking", "_balancing", "_in_box"),
     "acrobot_mj.controllers.tracking": ("_control", "_riccati_grid"),
     "acrobot_mj.sim.dop853": ("closed_loop_rhs", "_initial_step", "_step", "_torques")},
)

#: cached kernels called only by the kernels of PARTS (compiled with them; loading those from the cache needs none)
CALLEES = {"acrobot_mj.sim._callback": ("serve", "control", "_begin_step", "_perturb", "_latch", "_robust2", "_measure",
                                        "_state"),
           "acrobot_mj.studies.search.evaluator": ("_run_one",),
           "acrobot_mj.sim.dop853": ("_rms", "_stage", "_check_states", "closed_loop_torque")}


def _rollout() -> None:
    from acrobot_mj.arm import ARMS, dynamics

    arm = ARMS["three-link-passive-first"]
    dynamics.rollout(arm, np.linspace(0.1, 0.9, 2 * arm.n), steps=1)


def _callback_searches_and_controllers() -> None:
    """serve_c, then what shares its callees (the baseline and robust controllers' kernels): one process compiles
    each of those once."""
    from acrobot_mj.sim._callback import step_start  # serve_c is compiled when the module is imported
    from acrobot_mj.sim.runner import simulate

    step_start(0)  # robust2's step start (address 0: no context, a no-op)
    from acrobot_mj.arm import ARMS, paper_model
    from acrobot_mj.studies import search
    from acrobot_mj.studies.spec import build

    arm = ARMS["three-link-passive-first"]
    search.evaluate(arm, np.array([[[0.5, 4.0, 8.0, -1.0]] * 2]), horizon=0.01)
    search.evaluate("paper", search.paper_candidates([0.5, 4.0, 8.0]), horizon=0.01)
    z = np.array([np.pi - 0.1, 0.1, 0.0, 0.0])
    paper_model.one_state_derivative(z, 1.0)
    build("robust")(0.01, z)
    spong = build("spong")
    spong(0.0, z)
    spong.swing_up_torque(z)
    robust2 = build("robust2")
    for i in range(50):  # 50 ms of 1 ms steps, called as the runner calls a Python controller
        t = i * 1e-3
        robust2.begin_step(t, z.copy())
        robust2(t, z)
    simulate(build("robust2"), duration=0.05)  # robust2's compiled kind
    robust2.balancing_torque(z)
    robust2.plan.swing_up_torque(0.0, z)  # the TVLQR swing-up from Python (robust2's kernels call it compiled)
    estimator = robust2.estimator
    estimator.reset()
    estimator.record_torque(1.0)
    for _ in range(3):  # the estimator's predictions before and after a measurement arrives
        estimator.update(z, 1e-3)
    estimator.update(z + 0.1, 1e-3)
    estimator.update(z + 0.2, 1e-3)


def _dynamics_and_controller() -> None:
    from acrobot_mj.arm import ARMS, dynamics
    from acrobot_mj.controllers.planned import Plan, PlannedController

    arm = ARMS["three-link-passive-first"]
    z = np.linspace(0.1, 0.9, 2 * arm.n)
    dynamics.mass_matrix(arm, z[:arm.n])
    dynamics.bias(arm, z[:arm.n], z[arm.n:])
    dynamics.active_torques(arm, z, np.zeros(len(arm.active)))
    for x in (z, z + 0j):  # real and complex states (complex-step derivatives)
        dynamics.energy(arm, x)
        dynamics.qacc(arm, x)
    plan = Plan.for_arm(arm, [(0.5, 4.0, 8.0, -1.0)] * len(arm.active))
    controller = PlannedController(arm, plan)  # its K, designed or given, is a C-contiguous float array
    controller(0.0, z)
    controller.tracking_torque(0.0, z)
    controller.balancing_torque(z)
    controller.in_box(z)
    from acrobot_mj.controllers.tracking import TrajectoryTVLQR

    held = TrajectoryTVLQR(ARMS["paper"], [0.0, 0.01], np.zeros((2, 4)), np.zeros((2, 1)))  # held at the upright
    held(0.0, np.zeros(4))
    _reference_integrator()


def _reference_integrator() -> None:
    """The reference's compiled DOP853 as reference.py drives it, on the paper's controller (one law type serves
    both kinds), not through acrobot_mj.sim.reference, whose import compiles the callback of part 1."""
    from acrobot_mj.arm.params import PAPER
    from acrobot_mj.controllers.paper import HybridController
    from acrobot_mj.sim.dop853 import CompiledDOP853, closed_loop_law, torques

    law = closed_loop_law(HybridController(), 0, PAPER)
    z = np.array([np.pi - 0.1, 0.1, 0.0, 0.0])
    solver = CompiledDOP853(law, 0.0, z, 0.01, phase=0, rtol=1e-12, atol=1e-12, resolution=1e-4)
    while solver.status == "running":
        solver.step()
    torques(law, np.array([0.0, 0.01]), np.array([z, solver.y]))


#: the paper's map that tests/test_parallel.py evaluates with a search kernel compiled afresh and with one loaded
#: from numba's cache: p1, then (start, stop, number) of p2 [rad/s] and of p3 [1/s]
SEARCH_MAP = (0.5, (6.0, 12.0, 8), (3.0, 8.0, 6))
#: the line of part 1's output that gives :func:`search_digest` of the process that ran it
DIGEST_LINE = "search map digest"


def search_digest() -> tuple[str, bool]:
    """(sha256 of every array of the evaluation of :data:`SEARCH_MAP`, whether this process compiled the search
    kernel -- a cold cache -- rather than loading it)."""
    import hashlib

    from acrobot_mj.studies import search
    from acrobot_mj.studies.search import evaluator
    from acrobot_mj.studies.search.maps import paper_grid

    p1, (a, b, n), (c, d, m) = SEARCH_MAP
    result = search.evaluate("paper", paper_grid(p1, np.linspace(a, b, n), np.linspace(c, d, m)))
    digest = hashlib.sha256(b"".join(np.ascontiguousarray(x).tobytes() for x in result)).hexdigest()
    return digest, bool(sum(evaluator._batch.stats.cache_misses.values()))


def _searches_with_digest() -> None:
    _callback_searches_and_controllers()
    digest, fresh = search_digest()
    print(f"{DIGEST_LINE}: {digest} {'compiled' if fresh else 'loaded'}")


RUNS = (_rollout, _searches_with_digest, _dynamics_and_controller)

#: modules whose import compiles a kernel (a cfunc is compiled when it is defined), {module: the part that may
#: import it}: another part importing one (e.g. through acrobot_mj.sim.runner or acrobot_mj.studies.search) would
#: compile that kernel a second time, at the same time
IMPORTED_BY = {"acrobot_mj.sim._callback": 1}


def cached_kernels(module) -> set[str]:
    """Names of the numba functions of ``module`` with a disk cache (``cache=True``) defined there."""
    return {name for name, obj in vars(module).items()
            if hasattr(obj, "_cache") and type(obj._cache).__name__ != "NullCache"
            and getattr(getattr(obj, "py_func", None) or getattr(obj, "_pyfunc", None), "__module__", None)
            == module.__name__}


def not_compiled(part: int) -> list[str]:
    """The kernels of ``PARTS[part]`` that this process has not compiled (or loaded)."""
    import importlib

    missing = []
    for module, names in PARTS[part].items():
        for name in names:
            f = getattr(importlib.import_module(module), name)
            if not getattr(f, "signatures", True):  # a cfunc is compiled when it is defined
                missing.append(f"{module}.{name}")
    return missing


def compiled_twice(part: int) -> list[str]:
    """The modules of :data:`IMPORTED_BY` that this process (running ``PARTS[part]``) imported but must not."""
    return [m for m, owner in IMPORTED_BY.items() if owner != part and m in sys.modules]


if __name__ == "__main__":
    part = int(sys.argv[1])
    RUNS[part]()
    if missing := not_compiled(part):
        sys.exit(f"numba warm-up part {part} did not compile {missing}")
    if twice := compiled_twice(part):
        sys.exit(f"numba warm-up part {part} imported {twice}, whose kernels another part compiles")
