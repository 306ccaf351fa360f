"""The control period of ``simulate`` (a zero-order hold) and the study of scripts/control_period.py."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from acrobot_mj import ParameterError
from acrobot_mj.sim.runner import simulate
from test_readme import marked_block

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "control-period"
PAGE = ROOT / "docs" / "control-period.md"


def _script():
    spec = importlib.util.spec_from_file_location("control_period", ROOT / "scripts" / "control_period.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


cp = _script()


class Counting:
    """A controller that records each call (time, state) and returns a new torque at each: 0.01 N m times the
    number of earlier calls."""

    phases = ("count",)

    def __init__(self):
        self.calls = []

    def reset(self):
        self.calls.clear()

    def __call__(self, t, z):
        self.calls.append((t, np.array(z)))
        return 0.01 * (len(self.calls) - 1), 0


@pytest.mark.parametrize("timestep, k, periods", [(1e-3, 1, 30), (1e-3, 5, 12), (5e-4, 7, 9)])
def test_the_controller_runs_once_per_period_and_its_torque_is_held(timestep, k, periods):
    """control_period = k timesteps: called at t = j k timestep only (the last call: the log's final state), with
    the state of the log at that time; the logged torque is that call's over the whole period."""
    c = Counting()
    r = simulate(c, duration=periods * k * timestep, timestep=timestep, control_period=k * timestep)
    times = np.array([t for t, _ in c.calls])
    np.testing.assert_allclose(times, np.arange(periods + 1) * k * timestep, rtol=0, atol=1e-12)
    log = r.log
    assert len(log.t) == periods * k + 1
    for j, (_, z) in enumerate(c.calls):
        np.testing.assert_array_equal(z, log.z[j * k])  # the state at the period's start
        held = log.tau_cmd[j * k:(j + 1) * k, 0]
        assert np.all(held == 0.01 * j), (j, held)
    assert r.callback_calls == 4 * periods * k  # every RK4 stage served, the controller not asked again


def test_every_stage_calls_the_controller_at_each_rk4_stage():
    """control_period=None: four calls per step (the reference for the hold above)."""
    c = Counting()
    simulate(c, duration=0.01, timestep=1e-3)
    assert len(c.calls) == 4 * 10 + 1


@pytest.mark.parametrize("period", [0.75e-3, 0.25e-3, 0.0, -1e-3])
def test_a_period_that_is_not_a_whole_number_of_positive_steps_is_refused_in_one_line(period):
    with pytest.raises(ParameterError, match="control_period") as exc:
        simulate(Counting(), duration=0.01, timestep=0.5e-3, control_period=period)
    assert "\n" not in str(exc.value)


def test_the_committed_tables_are_the_scripts_markdown_of_the_committed_json():
    doc = json.loads((OUT / "control-period.json").read_text())
    table = cp.markdown(doc)
    assert (OUT / "control-period.md").read_text() == table
    assert marked_block(PAGE, "control-period") == table
    assert (OUT / "control-period.png").stat().st_size > 10_000
    # the JSON holds every run the script defines, at its settings
    assert {cp.key(r) for r in doc["runs"]} == {(a, lab, p, s) for a, lab, _, p, s in cp.tasks()}
    assert doc["settings"]["control_periods_s"] == list(cp.PERIODS)
    assert all(round(p / cp.TIMESTEP) * cp.TIMESTEP == pytest.approx(p) for p in cp.PERIODS if p)


def test_check_recomputes_the_sample_and_finds_the_committed_runs(capsys):
    """``--check`` on the committed JSON: the sample's runs are the same, bit for bit."""
    assert cp.main(["--check"]) == 0
    assert f"{len(cp.CHECK_SAMPLE)} of {len(cp.CHECK_SAMPLE)} runs equal" in capsys.readouterr().out


def test_check_names_a_run_that_differs(tmp_path):
    doc = json.loads((OUT / "control-period.json").read_text())
    arm, label, period = cp.CHECK_SAMPLE[0]
    row = next(r for r in doc["runs"] if cp.key(r) == (arm, label, period, cp.TIMESTEP))
    row["peak_torque_Nm"] += 1e-9
    (tmp_path / "control-period.json").write_text(json.dumps(doc))
    diffs = cp.check(tmp_path, sample=cp.CHECK_SAMPLE[:1])
    assert len(diffs) == 1 and diffs[0].startswith(f"{arm} {label} {cp.period_name(period)}:")


def test_bad_input_is_one_line(tmp_path, capsys):
    assert cp.main(["--check", "--out-dir", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "control-period.json" in err
    with pytest.raises(SystemExit) as exc:
        cp.main(["--jobs", "0"])
    assert exc.value.code == 2 and "--jobs: must be an integer >= 1" in capsys.readouterr().err
