"""Logs that travel (acrobot_mj.sim.logfile, acrobot_mj.sim.load_log): a saved run carries what made it -- arm,
controller, plan, timestep, integrator, versions -- in both formats, reloads as the class that wrote it, and is
read by numpy and pandas as a plain table; a malformed or foreign file is one ParameterError naming the file."""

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
from acrobot_mj.sim.arm_runner import ArmLog, simulate_arm
from acrobot_mj.sim.runner import SimLog, simulate

REPO = Path(__file__).resolve().parents[1]
PLAN = REPO / "docs" / "claim3" / "plans" / "three-link-passive-first.json"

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
    assert y["class"] == "ArmLog" and y["samples"] == 501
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
    three = simulate_arm(PlannedController(arm, Plan.load(PLAN)), duration=0.2)
    return two.log, three.log


def test_both_kinds_of_log_roundtrip_with_their_metadata_in_both_formats(runs, tmp_path):
    two, three = runs
    assert two.meta["initial_state"] == [3.0, 0.1, 0.0, 0.0] and two.meta["duration"] == 0.2
    simulated = Arm.from_dict(two.meta["simulated_arm"])  # the model error and the friction MuJoCo simulated
    assert simulated.links[1].mass == 1.1 and simulated.links[0].damping == 0.1 and simulated.links[1].friction == 0.2
    assert Arm.from_dict(two.meta["arm"]) == ARMS["paper"]
    assert two.meta["controller"] == "acrobot_mj.controllers.paper.HybridController"
    for log, cls in ((two, SimLog), (three, ArmLog)):
        for suffix in (".npz", ".csv"):
            path = log.save(tmp_path / f"{cls.__name__}{suffix}")
            for back in (load_log(path), cls.load(path)):
                assert type(back) is cls and back.meta == log.meta and back.phases == log.phases
                np.testing.assert_array_equal(back.table(), log.table())
                np.testing.assert_array_equal(back.tau_cmd, log.tau_cmd)
                assert back.columns == log.columns
                if cls is SimLog or suffix == ".npz":
                    np.testing.assert_array_equal(back.ref, log.ref)
                else:  # an ArmLog's CSV holds no reference
                    assert back.ref.shape == log.ref.shape and np.isnan(back.ref).all()
    with pytest.raises(ParameterError, match=r"ArmLog\.npz' as a SimLog: it is an ArmLog"):
        SimLog.load(tmp_path / "ArmLog.npz")
    with pytest.raises(ParameterError, match=r"SimLog\.csv' as an ArmLog: it is a SimLog"):
        ArmLog.load(tmp_path / "SimLog.csv")
    odd = SimLog(two.t, two.z, two.tau, two.phase, two.ref, two.phases, {"note": float("nan")})
    with pytest.raises(ParameterError, match="metadata must be JSON data"):
        odd.save(tmp_path / "odd.npz")
    assert not (tmp_path / "odd.npz").exists()


def test_a_plain_function_is_named_and_a_log_without_metadata_still_loads(tmp_path):
    def hold(t, z):
        return 0.0

    log = simulate(hold, duration=0.01, compiled=False).log
    assert log.meta["controller"].endswith("test_logfile.test_a_plain_function_is_named_and_a_log_without_"
                                           "metadata_still_loads.<locals>.hold") and log.meta["plan"] is None
    bare = tmp_path / "old.npz"  # a log saved before logs carried metadata
    np.savez(bare, t=log.t, z=log.z, tau=log.tau, phase=log.phase, ref=log.ref, phases=np.array(log.phases))
    back = load_log(bare)
    assert type(back) is SimLog and back.meta == {}
    assert back.tau_cmd is None  # nor the commanded torques
    np.testing.assert_array_equal(back.table(), log.table()[:, :-1])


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
     r"its columns \(t, q1, q2, q3, q1dot, q2dot, q3rate, .*\) are not a log's"),
    (lambda log, d: _edit_csv(log, d, lambda x: [",".join(f"c{i}" for i in range(8))] + x[3:]),
     r"its header \(c0, .*\) is not a log.s \(t, q1, q2, q1dot"),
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
