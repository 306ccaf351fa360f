"""The runner's Python-callback path (acrobot_mj.sim.runner.Binding, _run_python) against a plain MuJoCo loop, and
the compiled entry points of robust2's kernels (acrobot_mj._jit.entry_point) against numba's dispatch."""

import dataclasses

import mujoco
import numpy as np
import pytest

from acrobot_mj._jit import entry_point
from acrobot_mj.arm import paper_model
from acrobot_mj.arm.model import Handles, load
from acrobot_mj.arm.params import PAPER
from acrobot_mj.controllers import adaptive, estimator
from acrobot_mj.controllers.planned import hanging_state
from acrobot_mj.sim.arms import arm_of
from acrobot_mj.sim.disturb import Disturbed, GaussPulses
from acrobot_mj.sim.runner import simulate
from acrobot_mj.studies.robustness.runs import build_controller

DT = 2e-3
STEPS = 2500  # 5 s: the swing-up, the switch at 4.1 s, the identifier's first fits while balancing


def reference_run(controller, arm, steps, *, perturbation=None, hold=False):
    """``(t, z, tau, phase)`` of ``controller`` on ``arm`` from hanging at rest, by MuJoCo's control callback written
    out: z the new array (q, qdot) at every call, ``begin_step`` on each step's first call with a copy of z,
    ``perturbation(t)`` written to ``qfrc_applied``; ``hold``: the controller called on the first call only and
    its output held over the step."""
    model = load(arm, timestep=DT)
    data = mujoco.MjData(model)
    Handles.of(model, arm).set_state(model, data, hanging_state(arm))
    controller.reset()
    state = {"first": False, "out": None, "held": None}

    def control(m, d):
        z = np.concatenate((d.qpos, d.qvel))
        first = state["first"]
        if first:
            controller.begin_step(d.time, z.copy())
            if hold:
                state["held"] = controller(d.time, z)
        tau, phase = state["held"] if hold else controller(d.time, z)
        d.ctrl[0] = tau
        if perturbation is not None:
            d.qfrc_applied[:] = perturbation(d.time)
        if first:
            state["out"], state["first"] = (tau, phase), False

    t, z, tau, phase = [], [np.concatenate((data.qpos, data.qvel))], [], []
    previous = mujoco.get_mjcb_control()
    mujoco.set_mjcb_control(control)
    try:
        for _ in range(steps):
            t.append(data.time)
            state["first"] = True
            mujoco.mj_step(model, data)
            tau.append(state["out"][0])
            phase.append(state["out"][1])
            z.append(np.concatenate((data.qpos, data.qvel)))
    finally:
        mujoco.set_mjcb_control(previous)
    t.append(data.time)
    last, p = controller(data.time, z[-1].copy())
    return np.array(t), np.array(z), np.array(tau + [last]), np.array(phase + [p])


@pytest.fixture(scope="module")
def robust2():
    return build_controller("robust2")


PULSES = GaussPulses((1.0, 4.6), (0.1, 0.05), (8.0, -3.0), (0, 1))
HEAVY = dataclasses.replace(PAPER, m2=1.1 * PAPER.m2)
LOSSES = {"damping": (0.05, 0.02), "frictionloss": (0.0, 0.1)}


# one case of each robustness category, and their protocol's held call (control_period = timestep)
@pytest.mark.parametrize("case", ["model", "velocity_noise", "torque_noise", "torque_response", "delay",
                                  "perturbation", "double_pendulum"])
def test_python_callback_run_is_the_plain_mujoco_loop(robust2, case):
    wrap = {"velocity_noise": dict(velocity_noise=0.2, seed=1), "torque_noise": dict(torque_noise=3.0, seed=2),
            "torque_response": dict(responsiveness=0.5), "delay": dict(delay_steps=5),
            "double_pendulum": dict(protocol="double_pendulum", velocity_noise=0.1, delay_steps=2, seed=3)}
    controller = Disturbed(robust2, **wrap[case]) if case in wrap else robust2
    arm, kw = arm_of(PAPER), {}
    if case == "model":
        kw = dict(simulated_arm=HEAVY, **LOSSES)
        arm = arm_of(HEAVY)
        arm = arm.replace(links=tuple(dataclasses.replace(link, damping=b, friction=c) for link, b, c in
                                      zip(arm.links, LOSSES["damping"], LOSSES["frictionloss"])))
    if case == "perturbation":
        kw = dict(perturbation=PULSES)
    if case == "double_pendulum":
        kw = dict(control_period=DT)
    run = simulate(controller, duration=STEPS * DT, timestep=DT, compiled=False, **kw).log
    t, z, tau, phase = reference_run(controller, arm, STEPS, perturbation=kw.get("perturbation"),
                                     hold=case == "double_pendulum")
    assert np.array_equal(run.t, t) and np.array_equal(run.z, z)
    assert np.array_equal(run.tau_cmd[:, 0], tau) and np.array_equal(run.phase, phase)
    assert set(phase) >= {0, 1}  # the run reached the balancer


def test_entry_points_give_the_dispatched_kernels_numbers(rng):
    k = paper_model.coefficients(PAPER)
    balance = entry_point(adaptive.robust_balancing_kernel, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, True, k, 0.0, 0.0)
    rate = entry_point(estimator.nominal_rate, 0.0, 0.0, 0.0, 0.0, 0.0, k)
    predict = entry_point(estimator._predict, 0.0, 0.0, 0.0, 0.0, np.zeros(1), 1e-3, k)
    for _ in range(50):
        z = tuple(rng.normal(0.0, 3.0, 4).tolist())
        K = tuple(rng.normal(0.0, 100.0, 4).tolist())
        tau, b1, b2 = (float(x) for x in rng.normal(0.0, 10.0, 3))
        taus = rng.normal(0.0, 50.0, int(rng.integers(1, 10)))
        for pfl in (True, False):
            assert balance(*z, *K, pfl, k, b1, b2) == adaptive.robust_balancing_kernel(*z, *K, pfl, k, b1, b2)
        assert rate(*z, tau, k) == estimator.nominal_rate(*z, tau, k)
        assert predict(*z, taus, DT, k) == estimator._predict(*z, taus, DT, k)
