"""The acrobot-mj command line: the issues' must-show commands and one-line errors with exit status 2."""

import json
import subprocess
import sys

import numpy as np
import pytest

from acrobot_mj.cli import main

PRINTED_K = [-323.2457, -134.7809, -138.2825, -66.1075]


def cli(*args):
    """Run the real console entry point in a subprocess; returns (rc, stdout, stderr)."""
    p = subprocess.run([sys.executable, "-m", "acrobot_mj.cli", *args], capture_output=True, text=True)
    return p.returncode, p.stdout, p.stderr


def test_check_json():
    rc, out, _ = cli("check", "--json", "--samples", "1000")
    assert rc == 0
    r = json.loads(out)
    for key in ("max_mass_matrix_error", "max_bias_error", "max_qacc_error"):
        assert 0 <= r[key] <= 1e-9
    assert r["max_linearization_error"] <= 1e-5
    assert 0 < r["energy_drift"] <= 1e-8
    import mujoco

    assert r["mujoco_version"] == mujoco.__version__


def test_gains_json():
    rc, out, _ = cli("gains", "--json")
    assert rc == 0
    r = json.loads(out)
    np.testing.assert_array_equal(np.round(r["K"], 4), PRINTED_K)
    assert r["poles"] == [-3.0, -4.0, -5.0, -6.0]
    np.testing.assert_allclose(sorted(r["closed_loop_eigenvalues"]), [-6, -5, -4, -3], atol=1e-6)


def test_simulate_23_does_not_switch():
    rc, out, _ = cli("simulate", "--p1", "0.5", "--p2", "4", "--p3", "8", "--duration", "10", "--json")
    assert rc == 0
    assert json.loads(out)["switched"] is False


def test_simulate_26_switches_and_balances(tmp_path):
    rc, out, _ = cli("simulate", "--p1", "0.5", "--p2", "9", "--p3", "5", "--duration", "10", "--json",
                     "--save", str(tmp_path / "run.csv"))
    assert rc == 0
    s = json.loads(out)
    assert set(s) == {"switched", "switch_time", "peak_torque", "balanced", "final_error", "final_torque"}
    assert s["switched"] is True and 3.5 < s["switch_time"] < 4.5 and s["balanced"] is True
    assert abs(s["final_torque"]) < 1e-4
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
def test_bad_input_is_one_line_on_stderr_and_exit_2(args, message):
    import re

    rc, out, err = cli(*args)
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert re.search(message, err), err
    assert out == ""


def test_param_changes_the_arm():
    rc, out, _ = cli("gains", "--json", "--param", "m2=1.1", "--param", "J2=0.363")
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
    (["simulate", "--param", "J1=1e-300", "--duration", "1"], r"J1 .* must lie in \[1e-06, 1e\+06\] kg m\^2"),
    (["simulate", "--duration", "1e7"], "at most 20000000 steps per run"),
    (["simulate", "--duration", "0.0006"], "whole number of timesteps"),
    (["search", "verify", "--samples", "30000"], "argument --samples: must be an integer from 2 to 2000"),
])
def test_bad_outputs_and_sizes_are_refused_before_any_work(tmp_path, args, message):
    import re

    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    args = [a.format(file=tmp_path / "afile", dir=tmp_path / "adir") for a in args]
    rc, out, err = cli(*args)
    assert rc == 2 and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1 and re.search(message, err), err


def test_divergence_is_one_line_with_mujocos_warning_and_no_log_file(tmp_path):
    p = subprocess.run([sys.executable, "-m", "acrobot_mj.cli", "simulate", "--timestep", "0.5", "--json"],
                       capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1
    assert "simulation diverged" in p.stderr and "MuJoCo raised warnings" in p.stderr
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_broken_pipe_is_not_a_traceback():
    p = subprocess.run(f"{sys.executable} -m acrobot_mj.cli gains --json | head -c 10", shell=True, capture_output=True,
                       text=True)
    assert "Traceback" not in p.stderr and p.stdout.startswith("{")


def test_a_refused_command_leaves_nothing_behind(tmp_path):
    p = subprocess.run([sys.executable, "-m", "acrobot_mj.cli", "search", "verify", "--samples", "30000"],
                       capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 2 and list(tmp_path.iterdir()) == []
