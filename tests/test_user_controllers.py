"""A user's own controller in every path it runs through (the runner, render, the CLI's --json): what it
prints stays off the JSON, what it raises or returns wrongly is one line naming it, the time and the value, and
what it does to its arguments does not reach the log."""

from __future__ import annotations

import json
import re
import sys

import numpy as np
import pytest

from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.studies.spec import build
from acrobot_mj import errors
from acrobot_mj.errors import ParameterError
from acrobot_mj.sim.runner import simulate
from test_cli import cli

HOSTILE = '''
import os
import subprocess
import sys

import numpy as np


def pd(z):
    """A PD law on the active joints: a number for the Acrobot, one torque per motor for the three-link arm."""
    if len(z) == 4:
        return -30.0 * z[1] - 3.0 * z[3]
    return -30.0 * np.asarray(z[1:3]) - 3.0 * np.asarray(z[4:6])


def zero(z):
    return 0.0 * pd(z)


class Bare:
    """A class with reset() that returns the torque alone, as a plain function may."""
    def reset(self):
        pass

    def __call__(self, t, z):
        return pd(z)


class InitRaises:
    def __init__(self):
        raise RuntimeError("no licence for the gains")

    def reset(self):
        pass

    def __call__(self, t, z):
        return 0.0, 0


class ResetRaises:
    def reset(self):
        raise KeyError("gain")

    def __call__(self, t, z):
        return 0.0, 0


class MidRun:
    def reset(self):
        pass

    def __call__(self, t, z):
        if t > 0.05:
            raise RuntimeError("lost track of the plan")
        return zero(z), 0


class BadPhases:
    phases = 3

    def reset(self):
        pass

    def __call__(self, t, z):
        return 0.0, 0


def text(t, z):
    return "1.5"


def complex_number(t, z):
    return 1 + 2j


def nothing(t, z):
    return None


def named_phase(t, z):
    return zero(z), "up"


def phase_seven(t, z):
    return zero(z), 7


def three(t, z):
    return 0.0, 0, 0


def torques_3(t, z):
    return np.zeros(3)


class Writer:
    """Writes into the state it is given (where it can), then returns the PD torque of what it was given."""
    phases = ("hold",)

    def reset(self):
        pass

    def __call__(self, t, z):
        tau = pd(z)
        z[0] = 99.0
        z[-1] = -99.0
        return tau, 0


class Clean(Writer):
    def __call__(self, t, z):
        return pd(z), 0


class Talker:
    """Talks on standard output: through Python, at the file descriptor (as C code does) and from a child process."""
    def __init__(self):
        subprocess.run([sys.executable, "-c", "print('child process talking')"], check=True)

    def reset(self):
        print("resetting the talker")

    def __call__(self, t, z):
        print("tick", t)
        os.write(1, b"fd-level tick\\n")
        return pd(z), 0


class Announcer(Clean):
    """Says at every reset, through Python and at the file descriptor, that a run starts."""
    def reset(self):
        print("a run starts")
        os.write(1, b"fd-level: a run starts\\n")
'''

THREE = "three-link-passive-first"
Z3 = "0.1,-0.1,0,0,0,0"


@pytest.fixture
def hostile(tmp_path):
    path = tmp_path / "hostile.py"
    path.write_text(HOSTILE)
    return path


def _one_error_line(rc, out, err, command="simulate"):
    """The error line of a refused command; also checks that what follows it, if anything, is the user's own
    traceback frames (never the package's), and that nothing went to stdout."""
    assert rc == 2 and out == "", (rc, out, err)
    lines = err.rstrip("\n").splitlines()
    assert lines and lines[0].startswith(f"acrobot-mj {command}: error: "), err
    assert "Traceback" not in err and "acrobot_mj" not in "\n".join(lines[1:]), err
    frames = [x for x in lines[1:] if x.startswith("  File ")]
    assert all("hostile.py" in x for x in frames), err
    assert len(frames) == len(set(frames)), err  # each frame once
    return lines[0], frames


RAISED = [  # (NAME, words of the error line, whether it names a time, user frames)
    ("InitRaises", ["raised RuntimeError", "no licence for the gains", "InitRaises()"], False),
    ("ResetRaises", ["raised KeyError", "'gain'", "reset()"], False),
    ("MidRun", ["raised RuntimeError", "lost track of the plan"], True),
]
RETURNED = [  # (NAME, words of the error line)
    ("text", ["returned '1.5'"]),
    ("complex_number", ["returned (1+2j)"]),
    ("nothing", ["returned None"]),
    ("named_phase", ["phase 'up'"]),
    ("phase_seven", ["phase 7", "0 to 1"]),
    ("three", ["a tuple of 3"]),
]


@pytest.mark.parametrize("arm", [None, THREE])
@pytest.mark.parametrize("name, words, timed", RAISED)
def test_a_controller_that_raises_is_one_line_naming_it_the_time_and_the_error(hostile, tmp_path, arm, name,
                                                                              words, timed, main_cli):
    """Raised in __init__, reset() or mid-run, in either runner: the first line names the controller, what it
    raised and (mid-run) the time; the user's own frames follow once; no log is written."""
    save = tmp_path / "run.csv"
    args = ["simulate", "--controller", f"{hostile}:{name}", "--duration", "0.2", "--save", save]
    args += ["--arm", arm, "--initial-state", Z3] if arm else []
    line, frames = _one_error_line(*main_cli(*args))
    assert f"controller {hostile}:{name} " in line and all(w in line for w in words), line
    if timed:
        t = float(re.search(r"at t = (\S+) s", line).group(1))
        assert 0.05 <= t <= 0.05 + 1e-3, line
    assert frames, "the user's raising frame is shown as context"
    assert not save.exists()


@pytest.mark.parametrize("arm", [None, THREE])
@pytest.mark.parametrize("name, words", RETURNED)
def test_a_controller_that_returns_no_controller_output_is_one_line_naming_the_value(hostile, tmp_path, arm, name,
                                                                                    words, main_cli):
    save = tmp_path / "run.npz"
    args = ["simulate", "--controller", f"{hostile}:{name}", "--duration", "0.2", "--save", save]
    args += ["--arm", arm, "--initial-state", Z3] if arm else []
    line, frames = _one_error_line(*main_cli(*args))
    assert f"controller {hostile}:{name} " in line and "at t = 0 s" in line, line
    assert all(w in line for w in words), line
    assert not frames and not save.exists()


def test_bad_phases_and_torque_counts_are_one_line(hostile, main_cli):
    line, _ = _one_error_line(*main_cli("simulate", "--controller", f"{hostile}:BadPhases", "--duration", "0.1"))
    assert f"controller {hostile}:BadPhases" in line and "phases" in line and "got 3" in line, line
    line, _ = _one_error_line(*main_cli("simulate", "--controller", f"{hostile}:torques_3", "--duration", "0.1",
                                        "--arm", THREE, "--initial-state", Z3))
    assert "returned 3 torques at t = 0 s" in line and "2 motors" in line, line


@pytest.mark.render
@pytest.mark.usefixtures("gl_backend")
def test_render_reports_a_raising_controller_in_one_line_and_writes_no_video(hostile, tmp_path, main_cli):
    out = tmp_path / "v.mp4"
    line, frames = _one_error_line(*main_cli("render", "--controller", f"{hostile}:MidRun", "--duration", "0.2",
                                             "--out", out), command="render")
    assert "raised RuntimeError at t = 0.05" in line and frames and not out.exists()


@pytest.mark.parametrize("spec", [":", ":Name", "a..b:C", " :X"])
def test_an_empty_or_malformed_module_is_one_line(spec, main_cli):
    line, _ = _one_error_line(*main_cli("simulate", "--controller", spec, "--duration", "0.1"))
    assert "MODULE:NAME" in line, line


def test_a_class_may_return_the_torque_alone_as_a_function_may(hostile, main_cli):
    """Bare(): tau alone, on the default arm and on the arm given, through Python and the CLI; its phase is the one
    "control"."""
    z0 = (np.pi, 0.3, 0.0, 0.0)
    c = build(f"{hostile}:Bare")
    a = simulate(c, initial_state=z0, duration=0.3)
    b = simulate(c, arm=ARMS["paper"], initial_state=z0, duration=0.3)
    np.testing.assert_allclose(a.log.tau[:, 0], -30.0 * a.log.z[:, 1] - 3.0 * a.log.z[:, 3], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.log.z, b.log.z, rtol=0, atol=1e-12)
    assert a.log.phases == b.log.phases == ("control",) and set(a.log.phase) == {0}
    rc, out, err = main_cli("simulate", "--controller", f"{hostile}:Bare", "--duration", "0.3", "--json")
    assert rc == 0 and json.loads(out)["switched"] is False, err


def test_python_callers_get_a_controller_error_with_the_users_exception_as_cause(hostile):
    c = build(f"{hostile}:MidRun")
    with pytest.raises(errors.ControllerError, match=r"raised RuntimeError at t = 0\.05\d* s: lost track") as info:
        simulate(c, duration=0.2)
    assert isinstance(info.value, ParameterError) and isinstance(info.value.__cause__, RuntimeError)
    with pytest.raises(errors.ControllerError, match="returned None at t = 0 s"):
        simulate(lambda t, z: None, arm=ARMS["paper"], duration=0.1)


@pytest.mark.parametrize("runner", ["default arm", "arm given"])
def test_a_controller_that_writes_into_its_state_argument_leaves_the_log_alone(hostile, runner):
    """Writer writes into z wherever it can (the last call of a run gets the final state); the log equals the
    log of the same law that does not write."""
    z0 = (np.pi, 0.3, 0.0, 0.0)
    run = (lambda c: simulate(c, initial_state=z0, duration=0.3)) if runner == "default arm" else (
        lambda c: simulate(c, arm=ARMS["paper"], initial_state=z0, duration=0.3))
    mine, clean = run(build(f"{hostile}:Writer")).log, run(build(f"{hostile}:Clean")).log
    np.testing.assert_array_equal(mine.z, clean.z)
    np.testing.assert_array_equal(mine.tau, clean.tau)


@pytest.mark.parametrize("extra", [[], ["--arm", THREE, "--initial-state", Z3]])
def test_json_output_is_the_json_alone_whatever_the_controller_prints(hostile, extra, main_cli):
    """Python prints, writes to file descriptor 1 and a child process's output go to stderr; stdout is the JSON."""
    rc, out, err = main_cli("simulate", "--controller", f"{hostile}:Talker", "--duration", "0.01", "--json", *extra)
    assert rc == 0, err
    assert isinstance(json.loads(out), dict)
    for said in ("child process talking", "resetting the talker", "tick 0.0", "fd-level tick"):
        assert said in err and said not in out


@pytest.mark.slow
def test_robustness_json_stays_json_with_dask_workers_that_print(hostile):
    """robustness --json on a local Dask cluster of two worker processes: the workers' prints go to stderr."""
    rc, out, err = cli("robustness", "--controllers", f"{hostile}:Announcer", "--categories", "delay", "--levels",
                       "2", "--reps", "1", "--jobs", "2", "--json")
    assert rc == 0, err
    assert isinstance(json.loads(out), dict)
    for said in ("a run starts", "fd-level: a run starts"):
        assert said in err and said not in out


# --- specs and --arm ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("spec", ["robust:torque_limit=6,torque_limit=7", "robust2:identify=true,identify=false",
                                  "{f}:Bare:k=1,k=2"])
def test_a_spec_key_given_twice_is_refused(hostile, spec):
    with pytest.raises(ParameterError, match="given twice"):
        build(spec.format(f=hostile))


@pytest.mark.parametrize("spec", ["spong:" + "9" * 100_000 + "x", "traj:" + "1," * 50_000, "x" * 100_000,
                                  "robust2:" + "a=1," * 25_000, "{f}:" + "N" * 100_000, "nofile.py:" + "N" * 100_000,
                                  "{f}:Bare:" + "a" * 100_000])
def test_a_huge_spec_is_shown_once_and_shortened(hostile, spec):
    with pytest.raises(ParameterError) as info:
        build(spec.format(f=hostile))
    message = str(info.value)
    assert len(message) < 2000, message[:300]


def test_an_empty_arm_is_refused(main_cli):
    rc, out, err = main_cli("simulate", "--arm", "", "--duration", "0.1")
    assert rc == 2 and out == "" and len(err.strip().splitlines()) == 1 and "--arm" in err, err


@pytest.mark.parametrize("arm", ["paper", THREE])
def test_the_viewers_closed_loop_reports_a_raising_or_miscounting_controller(hostile, arm):
    """LiveRun (acrobot-mj view without the window) runs a user's controller as the runners do."""
    from acrobot_mj.viz.live import LiveRun

    the_arm = ARMS[arm]
    for name, message in [("MidRun", r"raised RuntimeError at t = 0\.05\d* s: lost track"),
                          ("torques_3", "returned 3 torques at t = 0 s; the arm has")]:
        run = LiveRun(build(f"{hostile}:{name}", arm=the_arm), arm=the_arm)
        try:
            run.start()
            with pytest.raises(errors.ControllerError, match=message):
                run.advance(200)
        finally:
            run.close()


def test_robustness_stops_with_one_line_when_a_users_controller_raises(hostile, main_cli):
    """A controller that raises is a failed command, not a failed run of the benchmark (a score of 0)."""
    rc, out, err = main_cli("robustness", "--controllers", f"{hostile}:MidRun", "--categories", "delay", "--levels",
                            "2", "--reps", "1", "--jobs", "1", "--json")
    assert rc == 2 and out == "" and len(err.strip().splitlines()) == 1, (rc, out, err)
    assert f"controller {hostile}:MidRun raised RuntimeError at t = 0.05" in err, err


def test_a_built_users_controller_drives_the_gymnasium_env_with_checked_output(hostile):
    """In a Gymnasium loop the user calls the controller: build() gives (tau, phase) for a class that returns tau
    alone, and names a raising one, as the runners do."""
    gymnasium = pytest.importorskip("gymnasium")
    import acrobot_mj.gym  # noqa: F401 - registers the env

    env = gymnasium.make("acrobot_mj/VerticalAcrobot-v0", arm="paper", frame_skip=1)
    try:
        obs, info = env.reset(seed=0)
        bare = build(f"{hostile}:Bare")
        bare.reset()
        for _ in range(5):
            tau, phase = bare(info["time"], info["state"])
            assert isinstance(tau, float) and phase == 0
            obs, reward, terminated, truncated, info = env.step(np.array([tau]))
        late = build(f"{hostile}:MidRun")
        with pytest.raises(errors.ControllerError, match="raised RuntimeError at t = 0.06 s"):
            late(0.06, info["state"])
    finally:
        env.close()
