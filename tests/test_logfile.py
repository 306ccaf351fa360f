"""Logs that travel (acrobot_mj.sim.logfile, acrobot_mj.sim.load_log): a saved run of any arm carries what made it
-- arm, controller, plan, timestep, integrator, versions -- in both formats, reloads as a SimLog (also the files of
the two-link "SimLog" layout of one torque column and the n-link "ArmLog" layout, tests/data), and is read by numpy and pandas as a plain
table; a malformed or foreign file is one ParameterError naming the file."""

from __future__ import annotations

import json
import subprocess
import sys
from datetime import datetime, timedelta, timezone
from pathlib import Path

import mujoco
import numpy as np
import pytest

import acrobot_mj
from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.arm.description import Arm
from acrobot_mj.controllers.paper import HybridController
from acrobot_mj.controllers.planned import Plan, PlannedController
from acrobot_mj.errors import ParameterError
from acrobot_mj.sim import load_log
from acrobot_mj.sim.logfile import log_columns
from acrobot_mj.sim.runner import SimLog, simulate

REPO = Path(__file__).resolve().parents[1]
PLAN = REPO / "docs" / "claim3" / "plans" / "three-link-passive-first.json"
DATA = Path(__file__).resolve().parent / "data"

_LOADER = """
import json, sys
from acrobot_mj.sim import load_log
out = {}
for path in sys.argv[1:]:
    log = load_log(path)
    out[path] = {"class": type(log).__name__, "meta": log.meta, "samples": len(log.t), "phases": list(log.phases)}
print(json.dumps(out))
"""


def test_a_saved_log_tells_in_a_fresh_process_which_arm_controller_and_plan_made_it(main_cli, tmp_path):
    x_npz, x_csv, y_npz = tmp_path / "x.npz", tmp_path / "x.csv", tmp_path / "y.npz"
    for out in (x_npz, x_csv):
        rc, _, err = main_cli("simulate", "--controller", "traj:0.5,9,5", "--duration", "0.5", "--save", out)
        assert rc == 0, err
    rc, _, err = main_cli("simulate", "--arm", "three-link-passive-first", "--plan", PLAN, "--duration", "0.5",
                          "--save", y_npz)
    assert rc == 0, err
    p = subprocess.run([sys.executable, "-c", _LOADER, str(x_npz), str(x_csv), str(y_npz)], capture_output=True,
                       text=True, check=True)
    got = json.loads(p.stdout)
    for x in (x_npz, x_csv):
        log = got[str(x)]
        m = log["meta"]
        assert log["class"] == "SimLog" and log["samples"] == 501 and log["phases"] == ["tracking", "balancing"]
        assert Arm.from_dict(m["arm"]) == ARMS["paper"] and "simulated_arm" not in m
        assert m["controller"] == "traj:0.5,9,5"
        assert (m["plan"]["p1"], m["plan"]["p2"], m["plan"]["p3"]) == (0.5, 9.0, 5.0)
        assert m["initial_state"] == [np.pi, 0.0, 0.0, 0.0]
    y = got[str(y_npz)]
    m = y["meta"]
    assert y["class"] == "SimLog" and y["samples"] == 501
    assert Arm.from_dict(m["arm"]) == ARMS["three-link-passive-first"]
    assert m["controller"] == "acrobot_mj.controllers.planned.PlannedController"
    assert Plan.from_dict(m["plan"]) == Plan.load(PLAN)
    now = datetime.now(timezone.utc)
    for m in (got[str(x_npz)]["meta"], got[str(x_csv)]["meta"], y["meta"]):
        assert (m["timestep"], m["duration"], m["integrator"]) == (1e-3, 0.5, "RK4")
        assert (m["acrobot-mj"], m["mujoco"]) == (acrobot_mj.__version__, mujoco.__version__)
        assert timedelta(0) <= now - datetime.fromisoformat(m["created"]) < timedelta(minutes=10)


@pytest.fixture(scope="module")
def runs():
    """A two-link run with a model error and joint friction, and a three-link planned run (short)."""
    two = simulate(HybridController(), model_error={"m2": 1.1}, damping=(0.1, 0.0), frictionloss=(0.0, 0.2),
                   duration=0.2, initial_state=(3.0, 0.1, 0.0, 0.0))
    arm = ARMS["three-link-passive-first"]
    three = simulate(PlannedController(arm, Plan.load(PLAN)), duration=0.2)
    return two.log, three.log


def test_the_runs_metadata_names_both_arms(runs):
    two, _ = runs
    assert two.meta["initial_state"] == [3.0, 0.1, 0.0, 0.0] and two.meta["duration"] == 0.2
    simulated = Arm.from_dict(two.meta["simulated_arm"])  # the model error and the friction MuJoCo simulated
    assert simulated.links[1].mass == 1.1 and simulated.links[0].damping == 0.1 and simulated.links[1].friction == 0.2
    assert Arm.from_dict(two.meta["arm"]) == ARMS["paper"]
    assert two.meta["controller"] == "acrobot_mj.controllers.paper.HybridController"


@pytest.mark.parametrize("which", [0, 1], ids=["two-link", "three-link"])
@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_a_log_roundtrips_with_its_metadata_in_both_formats(runs, tmp_path, which, suffix):
    log = runs[which]
    n, nu = log.z.shape[1] // 2, log.tau.shape[1]
    assert log.tau.shape == log.tau_cmd.shape == (len(log.t), nu) and log.ref.shape == (len(log.t), nu, 3)
    assert len(log.columns) == log.table().shape[1] == 1 + 2 * n + 5 * nu + 1
    path = log.save(tmp_path / f"log{suffix}")
    for back in (load_log(path), SimLog.load(path)):
        assert type(back) is SimLog and back.meta == log.meta and back.phases == log.phases
        np.testing.assert_array_equal(back.table(), log.table())
        np.testing.assert_array_equal(back.tau_cmd, log.tau_cmd)
        np.testing.assert_array_equal(back.ref, log.ref)
        assert back.columns == log.columns


def test_a_log_with_metadata_that_is_not_json_is_refused(runs, tmp_path):
    two = runs[0]
    odd = SimLog(two.t, two.z, two.tau, two.phase, two.ref, two.phases, two.columns, {"note": float("nan")})
    with pytest.raises(ParameterError, match="metadata must be JSON data"):
        odd.save(tmp_path / "odd.npz")
    assert not (tmp_path / "odd.npz").exists()


def test_a_plain_function_is_named_and_a_log_without_metadata_still_loads(tmp_path):
    def hold(t, z):
        return 0.0

    log = simulate(hold, duration=0.01, compiled=False).log
    assert log.meta["controller"].endswith("test_logfile.test_a_plain_function_is_named_and_a_log_without_"
                                           "metadata_still_loads.<locals>.hold") and log.meta["plan"] is None
    bare = tmp_path / "old.npz"  # a two-link log saved before logs carried metadata: one torque per sample
    np.savez(bare, t=log.t, z=log.z, tau=log.tau[:, 0], phase=log.phase, ref=log.ref[:, 0], phases=np.array(log.phases))
    back = load_log(bare)
    assert type(back) is SimLog and back.meta == {}
    assert back.tau_cmd is None  # nor the commanded torques
    np.testing.assert_array_equal(back.table(), log.table()[:, :-1])


def _push(t, z):
    """The controller of the three-link fixture (tests/data/old-armlog.*): 0.5 N m on both motors."""
    return np.full(2, 0.5)


@pytest.mark.parametrize("name", ["old-simlog.npz", "old-simlog.csv", "old-armlog.npz", "old-armlog.csv"])
def test_files_of_the_other_layouts_load_as_the_same_run(name):
    """tests/data holds files of the two other layouts, written by acrobot-mj 335a92d (two-link ``SimLog``: one
    torque column ``tau`` and ``tau_cmd``; n-link ``ArmLog``: no planned columns in its CSV) of 5 steps: the
    paper's controller on the paper's arm, and :func:`_push` on the three-link arm. They load as a SimLog equal to
    the same run simulated now."""
    old = load_log(DATA / name)
    if name.startswith("old-simlog"):
        new = simulate(HybridController(), duration=0.005).log
    else:
        new = simulate(_push, ARMS["three-link-passive-first"], duration=0.005).log
        if name.endswith(".csv"):  # that layout's CSV has no reference
            assert np.isnan(old.ref).all()
            old = SimLog(old.t, old.z, old.tau, old.phase, new.ref, old.phases, old.columns, old.meta, old.tau_cmd)
    assert type(old) is SimLog and old.columns == new.columns and old.phases == new.phases
    assert Arm.from_dict(old.meta["arm"]) == Arm.from_dict(new.meta["arm"])
    np.testing.assert_array_equal(old.tau_cmd, new.tau_cmd)
    np.testing.assert_allclose(old.table(), new.table(), rtol=0, atol=1e-12, equal_nan=True)


def test_numpy_and_pandas_read_the_csv_as_a_table(runs, tmp_path):
    for log in runs:
        path = log.save(tmp_path / "run.csv")
        np.testing.assert_array_equal(np.loadtxt(path, delimiter=",", skiprows=1), log.table())
        log.save(tmp_path / "run.npz")
        columns = load_log(tmp_path / "run.npz").as_columns()
        assert list(columns) == list(log.columns)
        np.testing.assert_array_equal(np.column_stack(list(columns.values())), log.table())
    pd = pytest.importorskip("pandas")
    for log in runs:
        log.save(tmp_path / "run.csv")
        log.save(tmp_path / "run.npz")
        for frame in (pd.read_csv(tmp_path / "run.csv", comment="#"),
                      pd.DataFrame(load_log(tmp_path / "run.npz").as_columns())):
            assert list(frame.columns) == list(log.columns)
            np.testing.assert_array_equal(frame.to_numpy(dtype=float), log.table())


def _edit_csv(log, d: Path, edit) -> Path:
    path = log.save(d / "x.csv")
    lines = path.read_text().splitlines()
    path.write_text("\n".join(edit(lines)) + "\n")
    return path


def _savez(d: Path, log, **changes) -> Path:
    arrays = {"t": log.t, "z": log.z, "tau": log.tau, "phase": log.phase, "ref": log.ref,
              "phases": np.array(log.phases), "columns": np.array(log.columns), **changes}
    np.savez(d / "x.npz", **{k: v for k, v in arrays.items() if v is not None})
    return d / "x.npz"


@pytest.mark.parametrize("make, message", [
    (lambda log, d: _edit_csv(log, d, lambda x: x[:1] + ["# a note by hand"] + x[1:]),
     "line 2 is not a '# key: value' metadata line"),
    (lambda log, d: _edit_csv(log, d, lambda x: x[:3] + ["# arm: {not json"] + x[3:]),
     "the value of 'arm' on line 4 is not JSON"),
    (lambda log, d: _edit_csv(log, d, lambda x: [x[0], '# log: "Spreadsheet"'] + x[2:]),
     "it is a log of kind 'Spreadsheet'; known kinds: SimLog, ArmLog"),
    (lambda log, d: _edit_csv(log, d, lambda x: [x[0], x[1], '# phases: "tracking"'] + x[3:]),
     "its phases are not a list of names"),
    (lambda log, d: _edit_csv(log, d, lambda x: [x[0].replace("q3dot", "q3rate")] + x[1:]),
     r"its header \(t, q1, q2, q3, q1dot, q2dot, q3rate, .*\) is not a log's"),
    (lambda log, d: _edit_csv(log, d, lambda x: [",".join(f"c{i}" for i in range(8))] + x[3:]),
     r"its header \(c0, .*\) is not a log.s: t, q1..qn"),
    (lambda log, d: _savez(d, log, meta=np.array("{'log': 'ArmLog'}")), "its meta entry is not a JSON object"),
    (lambda log, d: _savez(d, log, meta=np.array('["ArmLog"]')), "its meta entry is not a JSON object"),
    (lambda log, d: _savez(d, log, columns=np.array(["t", "x"])), r"its columns \(t, x\) are not a log's"),
    (lambda log, d: _savez(d, log, tau=log.tau[:, :1]), r"tau has shape \(201, 1\), expected \(201, 2\)"),
    (lambda log, d: _savez(d, log, ref=None), "it has no array ref"),
])
def test_a_malformed_or_foreign_log_is_one_parameter_error_naming_the_file(runs, tmp_path, make, message):
    path = make(runs[1], tmp_path)
    import re

    with pytest.raises(ParameterError, match=rf"^cannot read the log '{re.escape(str(path))}': {message}") as info:
        load_log(path)
    assert "\n" not in str(info.value)


def test_the_csv_writes_each_number_in_its_shortest_exact_form(tmp_path):
    """Every cell of a saved CSV reads back as the logged float, and no cell is longer than Python's shortest
    round-trip text of it (``0.003``, not ``0.0030000000000000001``); integral values without ``.0``."""
    import csv

    from test_cli import cli

    rc, _, err = cli("simulate", "--duration", "0.05", "--save", tmp_path / "run.csv")
    assert rc == 0, err
    rows = [r for r in csv.reader((tmp_path / "run.csv").read_text().splitlines()) if r and not r[0].startswith("#")]
    for row in rows[1:]:
        for cell in row:
            x = float(cell)
            shortest = repr(x)[:-2] if repr(x).endswith(".0") else repr(x)
            assert cell == shortest, (row, cell)
    log = np.loadtxt(tmp_path / "run.csv", delimiter=",", skiprows=1, comments="#")
    assert log[3, 0] == 0.003
