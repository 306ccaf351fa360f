"""The acrobot-mj command line: the documented commands and one-line errors with exit status 2."""

import json
import subprocess
import sys

import numpy as np
import pytest

from acrobot_mj.cli import main

PRINTED_K = [-323.2457, -134.7809, -138.2825, -66.1075]


def cli(*args, cwd=None):
    """Run the real console entry point in a subprocess; returns (rc, stdout, stderr).

    For what only a process shows: the environment read at start-up, closed or full standard streams, files that
    MuJoCo's own C code writes. Everything else runs ``main`` in this process (conftest's ``main_cli``): the same
    status and output (test_the_console_script_is_main), without an interpreter start and a compilation per case.
    """
    p = subprocess.run([sys.executable, "-m", "acrobot_mj.cli", *map(str, args)], capture_output=True, text=True,
                       cwd=cwd)
    return p.returncode, p.stdout, p.stderr


@pytest.mark.parametrize("args", [["simulate", "--duration", "abc"], ["simulate", "--param", "m1=-1"],
                                  ["reproduce", "--out-dir", "afile"],
                                  ["check", "--json", "--samples", "3", "--seed", "1"]])
def test_the_console_script_is_main(tmp_path, main_cli, args):
    """`python -m acrobot_mj.cli ARGS` in a fresh process and ``main(ARGS)`` here: the same exit status, stdout
    and stderr, for a usage error, a refused value, a refused output and a report."""
    (tmp_path / "afile").write_text("x")
    fresh = cli(*args, cwd=tmp_path)
    assert fresh == main_cli(*args, cwd=tmp_path)
    assert fresh[0] == (0 if args[0] == "check" else 2)


def test_check_json(main_cli):
    rc, out, _ = main_cli("check", "--json", "--samples", "1000")
    assert rc == 0
    r = json.loads(out)
    for key in ("max_mass_matrix_error", "max_bias_error", "max_qacc_error"):
        assert 0 <= r[key] <= 1e-9
    assert r["max_linearization_error"] <= 1e-5
    assert 0 < r["energy_drift"] <= 1e-8
    import mujoco

    assert r["mujoco_version"] == mujoco.__version__


def test_gains_json(main_cli):
    rc, out, _ = main_cli("gains", "--json")
    assert rc == 0
    r = json.loads(out)
    np.testing.assert_array_equal(np.round(r["K"], 4), PRINTED_K)
    assert r["poles"] == [-3.0, -4.0, -5.0, -6.0]
    np.testing.assert_allclose(sorted(r["closed_loop_eigenvalues"]), [-6, -5, -4, -3], atol=1e-6)


def test_simulate_23_does_not_switch(main_cli):
    rc, out, _ = main_cli("simulate", "--p1", "0.5", "--p2", "4", "--p3", "8", "--duration", "10", "--json")
    assert rc == 0
    assert json.loads(out)["switched"] is False


def test_simulate_26_switches_and_balances(tmp_path, main_cli):
    rc, out, _ = main_cli("simulate", "--p1", "0.5", "--p2", "9", "--p3", "5", "--duration", "10", "--json",
                     "--save", str(tmp_path / "run.csv"))
    assert rc == 0
    s = json.loads(out)
    assert set(s) == {"switched", "switch_time", "peak_torque", "balanced", "final_error", "final_torque", "arm",
                      "timestep", "control_period", "params", "model_error", "simulated_params"}
    assert s["timestep"] == 1e-3 and s["control_period"] is None
    assert s["switched"] is True and 3.5 < s["switch_time"] < 4.5 and s["balanced"] is True
    assert abs(s["final_torque"][0]) < 1e-4
    assert (tmp_path / "run.csv").stat().st_size > 100_000


@pytest.mark.parametrize("args, message", [
    (["simulate", "--p1", "1.2"], r"p1 must lie in the open interval \(0, 1\)"),
    (["simulate", "--p2", "0"], "p2 must be > 0"),
    (["simulate", "--p3", "-1"], "p3 must be > 0"),
    (["simulate", "--p2", "nan"], "p2 must be finite"),
    (["simulate", "--p3", "inf"], "p3 must be finite"),
    (["simulate", "--duration", "0"], "duration must be a finite number > 0"),
    (["simulate", "--timestep", "-0.001"], "timestep must be a finite number > 0"),
    (["simulate", "--duration", "abc"], "not a number"),
    (["simulate", "--save", "log.txt"], r"\.npz or \.csv"),
    (["gains", "--poles", "-3", "-3", "-4", "-5"], "distinct"),
    (["gains", "--poles", "-3", "-4", "-5", "1"], "open left half-plane"),
    (["gains", "--poles", "-3", "-4", "-1+1j", "-1+2j"], "conjugate pairs"),
    (["gains", "--poles", "-3", "-4", "-5"], "expected 4 argument"),
    (["nonsense"], "invalid choice"),
    (["simulate", "--param", "m1=-1"], r"m1 \(mass of link 1 \(passive\)\) must be finite and > 0 kg, got -1.0"),
    (["simulate", "--param", "J2=0"], r"J2 .* must be finite and > 0 kg m\^2"),
    (["check", "--param", "g=nan"], r"g \(acceleration of gravity\) must be finite and > 0 m/s\^2"),
    (["gains", "--param", "l2=2.5"], r"l2 \(centre of mass of link 2\) must lie on the link, in \(0, L2\] = \(0, 2\] m"),
    (["simulate", "--param", "L1=inf"], "L1 .* must be finite"),
    (["simulate", "--param", "m3=1"], r"unknown parameter\(s\) \['m3'\]; allowed: \['m1'"),
    (["simulate", "--param", "m2"], "expected NAME=VALUE"),
])
def test_bad_input_is_one_line_on_stderr_and_exit_2(args, message, main_cli):
    import re

    rc, out, err = main_cli(*args)
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert re.search(message, err), err
    assert out == ""


def test_param_changes_the_arm(main_cli):
    rc, out, _ = main_cli("gains", "--json", "--param", "m2=1.1", "--param", "J2=0.363")
    assert rc == 0
    r = json.loads(out)
    assert r["params"]["m2"] == 1.1 and r["params"]["J2"] == 0.363
    assert np.max(np.abs(np.array(r["K"]) - PRINTED_K)) > 1.0


def test_help_explains_every_command(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for cmd in ("check", "gains", "simulate", "reproduce"):
        assert cmd in text
    for cmd in ("check", "gains", "simulate", "reproduce"):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        assert "usage" in capsys.readouterr().out


def test_no_command_prints_help_and_exits_2(capsys):
    assert main([]) == 2
    assert "usage" in capsys.readouterr().err


@pytest.mark.parametrize("args, message", [
    (["simulate", "--duration", "1", "--save", "{file}/x.csv"], "is a file, not a folder"),
    (["simulate", "--duration", "1", "--save", "{dir}"], "it is a folder; give a file name"),
    (["reproduce", "--out-dir", "{file}"], "as the output folder: it is a file"),
    (["render", "--out", "{dir}"], "it is a folder"),
    (["compare", "--out-dir", "{file}/sub"], "is a file, not a folder"),
    (["search", "map", "--out-dir", "{file}"], "it is a file"),
    (["check", "--samples", "0"], r"argument --samples: must be an integer from 1 to 1000000, got '0'"),
    (["check", "--seed", "-1"], r"argument --seed: must be an integer from 0 to 4294967295, got '-1'"),
    (["gains", "--poles", "-1e300", "-2", "-3", "-4"], "modulus <= 10000"),
    (["simulate", "--param", "J1=1e-300", "--duration", "1"], r"J1 .* must lie in \[0.001, 1000\] kg m\^2"),
    (["simulate", "--duration", "1e7"], "at most 20000000 steps per run"),
    (["simulate", "--duration", "0.0006"], "whole number of timesteps"),
    (["search", "verify", "--samples", "30000"], "argument --samples: must be an integer from 2 to 2000"),
])
def test_bad_outputs_and_sizes_are_refused_before_any_work(tmp_path, args, message, main_cli):
    import re

    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    args = [a.format(file=tmp_path / "afile", dir=tmp_path / "adir") for a in args]
    rc, out, err = main_cli(*args)
    assert rc == 2 and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1 and re.search(message, err), err


def test_divergence_is_one_line_with_mujocos_warning_and_no_log_file(tmp_path):
    p = subprocess.run([sys.executable, "-m", "acrobot_mj.cli", "simulate", "--timestep", "0.5", "--json"],
                       capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1
    assert "simulation diverged" in p.stderr and "MuJoCo raised warnings" in p.stderr
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


@pytest.fixture(scope="module")
def gains_into_head():
    """`acrobot-mj gains --json | head -c 10` with pipefail (the exit status is acrobot-mj's), run once for the two
    tests of it below."""
    command = f"set -o pipefail; {sys.executable} -m acrobot_mj.cli gains --json | head -c 10"
    return subprocess.run(["bash", "-c", command], capture_output=True, text=True)


def test_broken_pipe_is_not_a_traceback(gains_into_head):
    p = gains_into_head
    assert "Traceback" not in p.stderr and p.stdout.startswith("{")


def test_a_refused_command_leaves_nothing_behind(tmp_path, main_cli):
    rc, _, _ = main_cli("search", "verify", "--samples", "30000", cwd=tmp_path)
    assert rc == 2 and list(tmp_path.iterdir()) == []


# --- hostile input: environment, integer flags, outputs, closed stdout -----------------------------------------


def _env(**changes):
    import os

    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(changes)
    return env


def _run(args, *, env=None, cwd=None):
    p = subprocess.run([sys.executable, "-m", "acrobot_mj.cli", *args], capture_output=True, text=True, env=env,
                       cwd=cwd)
    return p.returncode, p.stdout, p.stderr


def _subcommands(parser, path=()):
    """(path, parser) of every (sub)command parser under ``parser``."""
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield (*path, name), sub
                yield from _subcommands(sub, (*path, name))


def test_help_version_and_parser_import_no_mujoco_even_with_a_bad_MUJOCO_GL():
    code = (
        "import sys\n"
        "from acrobot_mj.cli import build_parser, main\n"
        "from tests.test_cli import _subcommands\n"
        "paths = [p for p, _ in _subcommands(build_parser())]\n"
        "for argv in [['--version'], ['--help']] + [[*p, '--help'] for p in paths]:\n"
        "    try:\n"
        "        main(argv)\n"
        "    except SystemExit as exc:\n"
        "        assert exc.code == 0, (argv, exc.code)\n"
        "    else:\n"
        "        raise AssertionError(argv)\n"
        "assert 'mujoco' not in sys.modules\n"
        "print(len(paths))\n"
    )
    import pathlib

    root = pathlib.Path(__file__).resolve().parents[1]
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root,
                       env=_env(MUJOCO_GL="garbage"))
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
    assert int(p.stdout.strip().splitlines()[-1]) >= 10  # every command and the search subcommands were asked
    rc, out, err = _run(["--version"], env=_env(MUJOCO_GL="garbage"))
    assert rc == 0 and out.startswith("acrobot-mj ") and err == ""


@pytest.mark.parametrize("args", [["simulate", "--duration", "0.01"], ["check", "--samples", "1"], ["render", "--out", "v.mp4"],
                                  ["search", "verify", "--samples", "2"]])
def test_a_bad_MUJOCO_GL_is_one_line_naming_the_value_and_the_allowed_ones(tmp_path, args):
    rc, out, err = _run(args, env=_env(MUJOCO_GL="garbage"), cwd=tmp_path)
    assert rc == 2 and out == "" and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert "MUJOCO_GL='garbage' is not a value MuJoCo accepts" in err
    for allowed in ("egl", "osmesa", "glfw"):
        assert allowed in err
    assert list(tmp_path.iterdir()) == []


def _int_flags():
    from acrobot_mj.cli import build_parser

    for path, sub in _subcommands(build_parser()):
        for action in sub._actions:
            if action.option_strings and action.type is not None:
                yield path, action


def test_no_integer_flag_is_a_bare_int():
    """Every integer flag goes through the range-checked type (a bare ``int`` accepts -1 and 10**100)."""
    bare = [(path, a.option_strings[0]) for path, a in _int_flags() if a.type is int]
    assert bare == []


def test_every_integer_flag_refuses_out_of_range_and_non_integers_in_one_line(capsys):
    checked = 0
    for path, action in _int_flags():
        rng = getattr(action.type, "range", None)
        if rng is None:
            continue
        lo, hi = rng
        assert action.type(str(lo)) == lo and action.type(str(hi)) == hi
        flag = action.option_strings[-1]
        for bad in (str(lo - 1), str(hi + 1), "-1", str(10**30), "1.5", "x", "nan"):
            if bad.lstrip("-").isdigit() and lo <= int(bad) <= hi:
                continue
            with pytest.raises(SystemExit) as exc:
                main([*path, flag, bad])
            err = capsys.readouterr().err
            assert exc.value.code == 2, (path, flag, bad)
            assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
            assert f"argument {flag}" in err and f"must be an integer from {lo} to {hi}" in err, err
            checked += 1
    assert checked >= 7 * 14  # seeds, samples, budget, jobs, reps, levels, profiles, width, height, repeats


@pytest.mark.parametrize("args, message", [
    (["robustness", "--seed", "-1"], r"argument --seed: must be an integer from 0 to 4294967295, got '-1'"),
    (["robustness", "--jobs", "100000"], r"argument --jobs: must be an integer from 1 to \d+"),
    (["robustness", "--reps", "1000000"], r"argument --reps: must be an integer from 1 to 100,"),
    (["robustness", "--levels", "1000000"], r"argument --levels: must be an integer from 2 to 201,"),
    (["robustness", "--profiles", "1000000"], r"argument --profiles: must be an integer from 1 to 500,"),
    (["check", "--samples", "100000000"], r"argument --samples: must be an integer from 1 to 1000000,"),
    (["search", "optimize", "--budget", "1000000000"], r"argument --budget: must be an integer from 100 to"),
    (["render", "--out", "v.mp4", "--width", "-2"], r"argument --width: must be an integer from 16 to"),
    (["simulate", "--p1", "-inf"], r"p1 must be finite, got -inf"),
    (["gains", "--param", "m2=1e300"], r"m2 \(mass of link 2 \(active\)\) must lie in \[0.001, 1000\] kg"),
    (["simulate", "--param", "g=1e-300"], r"g \(acceleration of gravity\) must lie in \[0.001, 1000\] m/s\^2"),
    (["robustness", "--controllers", "pd", "--categories", "delay", "--levels", "2", "--jobs", "1"],
     r"unknown controller 'pd'; allowed: paper, traj:P1,P2,P3, .*robust2:KEY=VALUE,..., plan:FILE.json, MODULE:NAME"),
])
def test_hostile_values_are_one_line_naming_the_flag(tmp_path, args, message, main_cli):
    import re

    rc, out, err = main_cli(*args, cwd=tmp_path)
    assert rc == 2 and out == "" and "Traceback" not in err and "Warning" not in err, err
    assert len(err.strip().splitlines()) == 1 and re.search(message, err), err
    assert list(tmp_path.iterdir()) == []


def test_check_json_fails_with_exit_1_and_mujocos_warning_is_captured_not_printed(tmp_path):
    """An arm for which the unforced RK4 run diverges: MuJoCo warns and resets; the report fails in both modes."""
    args = ["check", "--samples", "10", "--seed", "1", "--param", "m2=1000", "--param", "J2=0.001"]
    rc, out, err = _run([*args, "--json"], cwd=tmp_path)
    rep = json.loads(out)
    assert rep["mujoco_warnings"] and "unstable" in rep["mujoco_warnings"][0]
    assert rc == 1 and "WARNING" not in err, err
    rc_text, out_text, err_text = _run(args, cwd=tmp_path)
    assert rc_text == 1 and "FAIL" in out_text and "MuJoCo warned" in out_text and "WARNING" not in err_text
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_check_json_passes_with_exit_0_on_the_paper_arm(main_cli):
    rc, out, _ = main_cli("check", "--json", "--samples", "20", "--seed", "2")
    assert rc == 0 and json.loads(out)["mujoco_warnings"] == []


def test_closed_stdout_is_an_error_and_a_broken_pipe_is_not(gains_into_head):
    p = subprocess.run(f"{sys.executable} -m acrobot_mj.cli gains --json >&-", shell=True, capture_output=True,
                       text=True)
    assert p.returncode == 2 and p.stderr == "acrobot-mj: error: standard output is closed; redirect it to a file" \
        " or /dev/null\n"
    p = gains_into_head
    assert p.returncode == 0 and p.stderr == "" and p.stdout.startswith("{")


@pytest.mark.parametrize("args, setup, message", [
    (["render", "--out", "v.mp4", "--stills", "v.mp4"], [], r"'v.mp4' cannot be both a file and the folder of"),
    (["render", "--out", "v.mp4", "--stills", "s"], ["s/v_end.png"], r"cannot write 's/v_end.png': it is a folder"),
    (["render", "--out", "v.mp4", "--stills", "s"], ["s/v_switch.png"], r"cannot write 's/v_switch.png': it is a"),
    (["search", "map", "--p2", "1:2:2", "--p3", "1:2:2", "--out-dir", "m"], ["m/search_map_p1_0.5.png"],
     r"cannot write 'm/search_map_p1_0.5.png': it is a folder"),
    (["search", "optimize", "--budget", "100", "--out-dir", "o"], ["o/pareto_front.png"],
     r"cannot write 'o/pareto_front.png': it is a folder"),
    (["search", "verify", "--samples", "2", "--out-dir", "v"], ["v/search_verify.csv"], "it is a folder"),
    (["compare", "--duration", "1", "--out-dir", "c"], ["c/compare_overlay.png"],
     r"cannot write 'c/compare_overlay.png': it is a folder"),
    (["compare", "--duration", "1", "--no-video", "--out-dir", "c"], ["c/compare.json"], "it is a folder"),
    (["robustness", "--categories", "delay", "--levels", "2", "--out-dir", "r"], ["r/robustness.png"],
     r"cannot write 'r/robustness.png': it is a folder"),
    (["robustness", "--levels", "2", "--format", "svg", "--out-dir", "r"], ["r/robustness_model.svg"],
     r"cannot write 'r/robustness_model.svg': it is a folder"),
    (["robustness", "--replot", "r", "--format", "pdf"], ["r/robustness.pdf"],
     r"cannot write 'r/robustness.pdf': it is a folder"),
    (["compare", "--replot", "c", "--format", "svg"], ["c/compare_overlay.svg"],
     r"cannot write 'c/compare_overlay.svg': it is a folder"),
    (["search", "map", "--p2", "1:2:2", "--p3", "1:2:2", "--format", "pdf", "--out-dir", "m"],
     ["m/search_map_p1_0.5.pdf"], r"cannot write 'm/search_map_p1_0.5.pdf': it is a folder"),
    (["reproduce", "--format", "svg", "--out-dir", "res"], ["res/fig5_response_p26.svg"],
     r"cannot write 'res/fig5_response_p26.svg': it is a folder"),
    (["reproduce", "--out-dir", "res"], ["res/claims.json"], r"cannot write 'res/claims.json': it is a folder"),
    (["reproduce", "--out-dir", "res"], ["res/swingup_p26.png"], r"cannot write 'res/swingup_p26.png': it is a"),
])
def test_every_output_is_checked_before_the_work(tmp_path, args, setup, message, main_cli):
    import re

    for folder in setup:
        (tmp_path / folder).mkdir(parents=True)
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    rc, out, err = main_cli(*args, cwd=tmp_path)
    assert rc == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert re.search(message, err), err
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before


def test_compare_without_a_working_gl_backend_refuses_before_the_runs(tmp_path):
    rc, out, err = _run(["compare", "--duration", "1", "--out-dir", "c"], env=_env(MUJOCO_GL="glfw"), cwd=tmp_path)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert "MUJOCO_GL='glfw' cannot render here" in err and "apt-get install" in err
    assert list(tmp_path.iterdir()) == []


def test_a_full_disk_on_standard_output_is_one_line_naming_it():
    """With --json (its JSON is written at the end); `check --samples 1` builds no controller (python-control's
    import is most of `gains`' time), and the write's failure is main's, whatever the command."""
    p = subprocess.run(f"{sys.executable} -m acrobot_mj.cli check --json --samples 1 > /dev/full", shell=True,
                       capture_output=True, text=True)
    assert p.returncode == 2 and p.stderr == "acrobot-mj check: error: cannot write standard output: No space left" \
        " on device\n", p.stderr
