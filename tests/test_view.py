"""``acrobot-mj view`` (acrobot_mj.viz.live, acrobot_mj.cli.view): the viewer under a virtual X server runs the
controller as ``simulate_arm`` does, in real time, and closes; without a display it refuses in one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

README = Path(__file__).resolve().parents[1] / "README.md"

#: the README's command (its run is shared with tests/test_readme.py: one run per session)
VIEW = ".venv/bin/acrobot-mj view --controller paper --duration 2 --json"


def test_view_runs_the_controller_as_simulate_does(readme_runs, display_env):
    from acrobot_mj.arm.builtin import arm_from
    from acrobot_mj.controllers.spec import build
    from acrobot_mj.sim.arm_runner import simulate_arm

    assert VIEW in README.read_text(), "tests/test_view.py checks the README's view command: keep them equal"
    run, _ = readme_runs(VIEW, display_env)
    assert run.returncode == 0, run.stderr[-500:]
    report = json.loads(run.stdout)
    arm = arm_from("paper")
    ref = simulate_arm(build("paper", arm=arm), arm=arm, duration=2.0).log  # the independent run: no viewer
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
