"""``acrobot-mj view`` (acrobot_mj.viz.live, acrobot_mj.cli.view): the viewer under a virtual X server runs the
controller as ``simulate`` does, in real time, and closes; without a display it refuses in one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

PAGE = Path(__file__).resolve().parents[1] / "docs" / "controllers.md"

#: the command of docs/controllers.md (its run is shared with tests/test_readme.py: one run per session)
VIEW = ".venv/bin/acrobot-mj view --controller paper --duration 2 --json"


def test_view_runs_the_controller_as_simulate_does(readme_runs, display_env):
    from acrobot_mj.arm.builtin import arm_from
    from acrobot_mj.studies.spec import build
    from acrobot_mj.sim.runner import simulate

    assert VIEW in PAGE.read_text(), "tests/test_view.py checks docs/controllers.md's view command: keep them equal"
    run, _ = readme_runs(VIEW, display_env)
    assert run.returncode == 0, run.stderr[-500:]
    report = json.loads(run.stdout)
    arm = arm_from("paper")
    ref = simulate(build("paper", arm=arm), arm=arm, duration=2.0).log  # the independent run: no viewer
    assert report["time"] == 2.0 and report["steps"] == 2000 and report["diverged"] is None
    assert report["restarts"] == report["pushes"] == 0
    np.testing.assert_allclose(report["state"], ref.z[-1], rtol=0, atol=1e-12)  # same callback, same numbers
    assert np.max(np.abs(ref.z[-1] - ref.z[0])) > 1.0  # and it has moved: the swing-up is under way
    assert report["phase"] == "tracking"
    assert report["wall_time"] >= 2.0 * 0.95  # paced to the wall clock: never faster than real time
    assert "space" in run.stderr and "restart" in run.stderr  # the key help


@pytest.mark.parametrize("env, message", [
    ({}, "no display (DISPLAY is unset)"),
    ({"DISPLAY": ":57", "MUJOCO_GL": "egl"}, "MUJOCO_GL='egl' selects offscreen"),
    ({"DISPLAY": ":57", "MUJOCO_GL": "osmesa"}, "MUJOCO_GL='osmesa' selects offscreen"),
])
def test_view_without_a_window_refuses_in_one_line(main_cli, monkeypatch, env, message):
    for name in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL"):
        monkeypatch.delenv(name, raising=False)
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    rc, out, err = main_cli("view", "--duration", "2")
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("acrobot-mj view: error: ") and message in err, err


def test_view_refuses_an_unreachable_display(main_cli, monkeypatch):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setenv("DISPLAY", ":65000")  # no X server there
    rc, out, err = main_cli("view")
    assert rc == 2 and out == "" and err.count("\n") == 1
    assert "cannot open the display" in err and "xvfb-run" in err, err


@pytest.fixture(scope="module")
def paper_arm():
    from acrobot_mj.arm.builtin import arm_from

    return arm_from("paper")


def test_restart_reproduces_the_run_and_a_push_is_a_pulse(paper_arm):
    """The viewer's loop without a window (LiveRun): a restart is a fresh run (the controller reset), a push
    moves the arm away from it and ends after its duration."""
    from acrobot_mj.studies.spec import build
    from acrobot_mj.viz.live import LiveRun

    run = LiveRun(build("paper", arm=paper_arm), arm=paper_arm, push_torque=5.0, push_duration=0.1)
    try:
        run.start()
        assert run.advance(700)
        first = run.state()
        run.start()
        assert run.restarts == 1 and run.time == 0.0 and np.array_equal(run.state(), run.z0)
        assert run.advance(300) and run.advance(400)  # in pieces: the same steps
        np.testing.assert_array_equal(run.state(), first)
        run.start()
        run.advance(300)
        run.select(+1)  # the elbow
        run.push(+1)
        assert run.data.qfrc_applied[run.h.dof[1]] == 5.0
        run.advance(99)
        assert run.data.qfrc_applied[run.h.dof[1]] == 5.0  # still on after 99 of its 100 steps
        run.advance(301)
        assert not np.any(run.data.qfrc_applied) and run.pushes == 1
        assert np.max(np.abs(run.state() - first)) > 1e-3
    finally:
        run.close()


def test_divergence_is_reported_with_the_last_good_state_not_muJoCos_reset(paper_arm):
    from acrobot_mj.viz.live import LiveRun

    run = LiveRun(lambda t, z: 1e9 if t > 0.05 else 0.0, arm=paper_arm)  # a torque MuJoCo cannot integrate
    try:
        run.start()
        assert not run.advance(200)
        assert run.diverged.startswith("simulation diverged between t = ") and "Try a smaller timestep" in run.diverged
        z = run.state()
        assert np.all(np.isfinite(z)) and abs(z[0] - np.pi) < 0.5  # near hanging, not MuJoCo's q = 0 (upright)
        assert not run.advance(10)  # stopped until a restart
        run.start()
        assert run.diverged is None and run.advance(10)
    finally:
        run.close()
