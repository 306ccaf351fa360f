"""The torque a run reports and logs is the one that reaches the plant: the motor's command after MuJoCo's
``ctrlrange`` / ``forcerange`` clamp, as MuJoCo's own ``data.actuator_force`` gives it."""

from __future__ import annotations

import dataclasses
import json

import mujoco
import numpy as np
import pytest

from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.arm.description import to_toml
from acrobot_mj.arm.model import Handles, load
from acrobot_mj.controllers.energy import SpongController
from acrobot_mj.controllers.paper import HybridController
from acrobot_mj.sim.runner import SimLog, simulate


C1 = ARMS["double-pendulum-c1"]
LIMIT = C1.links[1].torque_limit  # 6 N m
RIGID = C1.to_params(inertial_only=True)


def _mujoco_forces(controller, arm, *, duration: float, timestep: float) -> np.ndarray:
    """The elbow motor's ``data.actuator_force`` after each explicit-Euler step of ``controller`` on ``arm``, from
    MuJoCo alone (a bare control callback): one control call per step, so the force is that step's."""
    model = load(arm, timestep=timestep, integrator="Euler")
    data = mujoco.MjData(model)
    h = Handles.of(model, arm)
    h.set_state(model, data, np.array([np.pi, 0.0, 0.0, 0.0]))
    controller.reset()

    def control(m, d):
        d.ctrl[h.actuators] = controller(d.time, h.state(d))[0]

    forces = []
    previous = mujoco.get_mjcb_control()
    mujoco.set_mjcb_control(control)
    try:
        for _ in range(int(round(duration / timestep))):
            mujoco.mj_step(model, data)
            forces.append(float(data.actuator_force[h.actuators[0]]))
    finally:
        mujoco.set_mjcb_control(previous)
    return np.array(forces)


def test_the_logged_torque_is_mujocos_actuator_force():
    """On the 6 N m C.1 elbow the 20 N m energy law saturates; the log holds what MuJoCo applied, step by step."""
    dt, duration = 1e-3, 1.5
    r = simulate(SpongController(params=RIGID), arm=C1, duration=duration, timestep=dt, integrator="Euler",
                     compiled=False)
    forces = _mujoco_forces(SpongController(params=RIGID), C1, duration=duration, timestep=dt)
    assert np.max(np.abs(forces)) == LIMIT  # the run saturates: the command exceeds the limit
    np.testing.assert_array_equal(r.log.tau[:-1, 0], forces)
    assert r.summary.peak_torque[0] == np.max(np.abs(r.log.tau)) <= LIMIT


def test_the_compiled_and_python_callbacks_log_the_same_applied_torque():
    """The paper's controller on C.1 (its command peaks above 6 N m) through both callbacks: the same log, within
    the limit, and the commanded torque beside it."""
    c = HybridController(params=RIGID)
    runs = [simulate(c, arm=C1, duration=1.0, compiled=compiled) for compiled in (True, False)]
    fast, slow = (r.log for r in runs)
    np.testing.assert_allclose(fast.tau, slow.tau, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.tau_cmd, slow.tau_cmd, rtol=0, atol=1e-9)
    assert np.max(np.abs(slow.tau_cmd)) > LIMIT
    np.testing.assert_array_equal(slow.tau, np.clip(slow.tau_cmd, -LIMIT, LIMIT))
    for r in runs:
        assert r.summary.peak_torque[0] == LIMIT
        assert abs(r.summary.final_torque[0]) <= LIMIT


def test_the_runner_logs_the_applied_torque_of_an_arm_without_a_limit():
    """The log's ``tau`` and the commanded ``tau_cmd`` on the paper's arm (no limit): equal."""
    r = simulate(HybridController(), duration=0.5)
    np.testing.assert_array_equal(r.log.tau, r.log.tau_cmd)
    assert r.summary.peak_torque == (np.max(np.abs(r.log.tau)),)


def test_simulate_reports_and_logs_the_applied_torque(tmp_path, main_cli):
    """``simulate --arm double-pendulum-c1 --controller spong``: the summary's and the log's peak are at most the
    motor's 6 N m, though the controller commands up to 20 N m; the log keeps the command as ``tau_cmd``."""
    saved = {}
    for suffix in (".npz", ".csv"):
        path = tmp_path / f"run{suffix}"
        rc, out, err = main_cli("simulate", "--arm", "double-pendulum-c1", "--controller", "spong", "--duration", "1.5",
                                "--json", "--save", path)
        assert rc == 0, err
        summary = json.loads(out)
        assert summary["peak_torque"] == [LIMIT]
        assert abs(summary["final_torque"][0]) <= LIMIT
        saved[suffix] = SimLog.load(path)
    for log in saved.values():
        assert np.max(np.abs(log.tau)) == LIMIT
        assert np.max(np.abs(log.tau_cmd)) == 20.0
        np.testing.assert_array_equal(log.tau, np.clip(log.tau_cmd, -LIMIT, LIMIT))
    np.testing.assert_array_equal(saved[".npz"].tau, saved[".csv"].tau)


def test_a_tiny_torque_limit_is_the_peak(tmp_path, main_cli):
    """An arm file whose motor gives at most 1e-300 N m: the reported peak is at most that."""
    tiny = dataclasses.replace(C1.links[1], torque_limit=1e-300)
    path = tmp_path / "tiny.toml"
    path.write_text(to_toml(C1.replace(links=(C1.links[0], tiny))), encoding="utf-8")
    rc, out, err = main_cli("simulate", "--arm", path, "--controller", "spong", "--duration", "0.2", "--json")
    assert rc == 0, err
    assert 0.0 < json.loads(out)["peak_torque"][0] <= 1e-300


def test_the_arm_search_verifies_the_commanded_tracking_torque():
    """A plan that needs 3.5 N m, on a 2 N m motor: the search's MuJoCo check sees the need (the command), the run's
    peak is the applied torque."""
    from pathlib import Path

    from acrobot_mj.controllers.planned import Plan
    from acrobot_mj.studies.search import mujoco_run

    plan = Plan.load(Path(__file__).resolve().parents[1] / "docs" / "double-pendulum" / "plan-6Nm.json")
    weak = C1.replace(links=(C1.links[0], dataclasses.replace(C1.links[1], torque_limit=2.0)))
    row = mujoco_run(weak, plan.check(weak), duration=1.0)
    assert row["mujoco_peak_torque"][0] > 3.0
    assert row["mujoco_peak_torque_run"][0] == 2.0


def test_a_disturbed_run_logs_the_torque_after_the_wrapper():
    """Torque noise and a 5 N m clip between the controller and the plant: the log holds what reaches the plant,
    the noisy clipped torque (it differs from the undisturbed run's), within the clip."""
    from acrobot_mj.sim.disturb import Disturbed

    plain = simulate(HybridController(), duration=0.5).log
    noisy = simulate(Disturbed(HybridController(), torque_noise=0.5, torque_limit=5.0, seed=1), duration=0.5)
    assert noisy.summary.peak_torque == (np.max(np.abs(noisy.log.tau)),) == (5.0,)
    assert np.max(np.abs(plain.tau)) > 5.0
    assert not np.array_equal(np.clip(plain.tau, -5.0, 5.0), noisy.log.tau)
