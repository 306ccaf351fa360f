"""The comparison harness: any controller of the common interface runs through it unchanged."""

import json

import numpy as np
import pytest

from acrobot_mj import ParameterError
from acrobot_mj.controllers.energy import SpongController
from acrobot_mj.studies.compare import (DEFAULT_CONTROLLERS, METRIC_DOC, SEED, START_OFFSET, STARTS, TIMESTEPS, compare,
                                load_json, make_controller, start_states, table_markdown, write_outputs)
from acrobot_mj.controllers.paper import HybridController
from acrobot_mj.studies.metrics import all_metrics, time_to_box
from acrobot_mj.sim.runner import simulate


def test_specs():
    assert isinstance(make_controller("paper")[1], HybridController)
    label, c = make_controller("spong")
    assert isinstance(c, SpongController) and c.torque_limit == 20.0 and "20 N m" in label
    assert make_controller("spong:55")[1].torque_limit == 55.0
    c = make_controller("traj:0.4,8,6")[1]
    assert (c.trajectory.p1, c.trajectory.p2, c.trajectory.p3) == (0.4, 8.0, 6.0)


@pytest.mark.parametrize("spec, match", [("pid", "unknown controller 'pid'; allowed"), ("traj:0.5,9", "bad controller spec"),
                                         ("traj:1.5,9,5", r"p1 must lie in the open interval"),
                                         ("spong:-1", "torque_limit must be"), ("spong:x", "bad controller spec")])
def test_bad_specs(spec, match):
    with pytest.raises(ParameterError, match=match):
        make_controller(spec)


def test_starts_are_seeded_near_22_and_off_the_baselines_invariant_set():
    """All four states are offset (q2 = q2dot = 0 would keep the baseline's elbow locked), by at most
    START_OFFSET, reproducibly; a shorter list is the start of the longer one."""
    z = start_states()
    assert z.shape == (STARTS, 4) and STARTS >= 20
    off = z - np.array([np.pi, 0, 0, 0])
    assert np.all(np.abs(off) <= START_OFFSET) and np.all(np.abs(off) > 0)
    assert np.max(np.abs(off)) > 0.9 * START_OFFSET and START_OFFSET == 1e-3
    np.testing.assert_array_equal(start_states(), z)
    np.testing.assert_array_equal(start_states(2), z[:2])
    assert not np.array_equal(start_states(seed=1), z)


def test_compare_writes_every_metric_for_each_controller(tmp_path):
    runs = compare(["paper", "spong"], starts=2, duration=8.0, timesteps=(1e-3,), reference=False, exact=False, jobs=1)
    z0 = start_states(2)
    for r in runs:
        assert r.starts == tuple(tuple(z) for z in z0) and list(r.runs) == [1e-3] and r.reference is None
        assert all(set(m) == set(METRIC_DOC) for m in r.metrics)
        assert r.metrics[0] == all_metrics(r.result.log)
    # every start is a real run from its own initial state
    again = simulate(SpongController(), duration=8.0, initial_state=z0[1]).log
    assert runs[1].metrics[1] == all_metrics(again)
    paper, spong = (r.metrics[0] for r in runs)
    assert paper["peak_torque"] > 250 and spong["peak_torque"] <= 20.0
    assert paper["time_to_box"] < 8.0 and spong["time_to_box"] < 8.0
    paths = write_outputs(runs, tmp_path, video=False)
    assert load_json(paths["table_json"]) == runs
    md = paths["table_md"].read_text()
    assert md == table_markdown(runs) and md == table_markdown(load_json(paths["table_json"]))
    assert "| time to reach the box (13) and stay | s |" in md and "2/2" in md
    assert paths["overlay"].stat().st_size > 20_000


@pytest.mark.parametrize("kwargs, match", [
    ({"starts": 0}, r"starts must be an integer in \[1, 1000\]"), ({"seed": -1}, "seed must be an integer >= 0"),
    ({"jobs": 0}, "jobs must be an integer"), ({"timesteps": (3e-4,)}, "whole number of every timestep"),
    ({"timesteps": ()}, "at least one timestep"), ({"offset": 0.0}, "offset must be a finite number > 0")])
def test_bad_arguments_are_refused_before_any_run(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        compare(["paper"], duration=1.0, **kwargs)


def test_the_runs_are_the_same_whatever_the_workers():
    """Each run is a task, the longest first; one worker or two, the same runs in the same places."""
    kw = dict(starts=2, duration=2.0, timesteps=(1e-3, 5e-4))
    one, two = compare(["paper", "spong"], jobs=1, **kw), compare(["paper", "spong"], jobs=2, **kw)
    assert one == two and table_markdown(one) == table_markdown(two)
    for a, b in zip(one, two):
        np.testing.assert_array_equal(a.result.log.z, b.result.log.z)
        assert a.metrics[0] == all_metrics(a.result.log)


def test_by_default_every_core_works(monkeypatch):
    """No --jobs: the engine's default (every core, once the runs left are worth a local cluster)."""
    import acrobot_mj.studies.compare as module
    from acrobot_mj.studies import parallel

    asked = []

    def here(fn, tasks, *, jobs, **kw):  # records the workers asked for, and runs the tasks in this process
        asked.append((jobs, len(tasks)))
        return [fn(t) for t in tasks]

    monkeypatch.setattr(parallel, "cores", lambda: 4)  # a machine of 4 cores
    monkeypatch.setattr(module, "run_tasks", here)
    compare(["paper", "spong"], starts=3, duration=0.5, timesteps=(1e-3,), reference=False, exact=False)
    assert asked == [(None, 6)]  # 2 controllers x 3 starts x 1 timestep: 6 runs
    assert parallel.Engine(jobs=None).jobs == 4


class Damper:
    """A user's controller of the common interface: damp the elbow."""

    phases = ("damping",)

    def reset(self):
        self.calls = 0

    def __call__(self, t, z):
        self.calls += 1
        return -2.0 * z[3], 0


def test_a_user_written_controller_runs_through_simulate_unchanged():
    c = Damper()
    r = simulate(c, duration=2.0, initial_state=(2.5, 0.3, 0, 0))
    assert c.calls == 4 * 2000 + 1 and r.log.phases == ("damping",)  # 4 RK4 stages per step, + the final sample
    np.testing.assert_allclose(r.log.tau[:-1, 0], -2.0 * r.log.z[:-1, 3], rtol=1e-12)
    assert not r.summary.switched
    m = all_metrics(r.log)
    assert m["time_to_box"] is None and m["peak_torque"] == pytest.approx(np.max(np.abs(r.log.tau)))


@pytest.mark.render
def test_side_by_side_video(tmp_path, gl_backend):
    from acrobot_mj.viz.video import probe_video, render_side_by_side

    logs = [simulate(HybridController(), duration=1.0).log, simulate(SpongController(), duration=1.5).log]
    info = render_side_by_side(logs, ["paper", "baseline"], tmp_path / "sbs.mp4", width=160, height=120, fps=10)
    meta = probe_video(info.path)
    assert (meta["codec"], meta["pix_fmt"], meta["size"], meta["frames"]) == ("h264", "yuv420p", (320, 120), 10)
    with pytest.raises(ParameterError, match="need two or more logs"):
        render_side_by_side(logs[:1], ["paper"], tmp_path / "one.mp4")


def test_readme_holds_the_committed_comparison_and_a_rerun_reproduces_it():
    """docs/comparison.md's tables are docs/compare/compare.md, the output of the full run
    (`acrobot-mj compare --no-video --out-dir docs/compare`, on every core), and that table is
    the rendering of its JSON; a reduced rerun (the first start and (22) exactly, the baseline and the paper's
    method, one timestep) reproduces the committed numbers: exactly for the paper's method, to round-off for the
    energy baseline (its balancing gains go through the CPU's BLAS kernel)."""
    from pathlib import Path

    from test_readme import marked_block

    root = Path(__file__).resolve().parents[1]
    table = marked_block(root / "docs" / "comparison.md", "compare")
    md = (root / "docs" / "compare" / "compare.md").read_text()
    assert table.strip() == md.strip()
    committed = load_json(root / "docs" / "compare" / "compare.json")
    assert md == table_markdown(committed)
    assert [r.spec for r in committed] == list(DEFAULT_CONTROLLERS)
    for r in committed:
        assert r.starts == tuple(tuple(z) for z in start_states()) and (r.seed, r.offset) == (SEED, START_OFFSET)
        assert sorted(r.runs, reverse=True) == list(TIMESTEPS) and r.reference is not None
        assert set(r.exact) == {*TIMESTEPS, "reference"}
    rerun = compare(["paper", "spong"], starts=1, timesteps=(TIMESTEPS[-1],), reference=False, exact=False, jobs=1)
    paper, spong_run = rerun
    assert paper.label == committed[0].label and paper.metrics[0] == committed[0].metrics[0]
    # the energy baseline's LQR products (numpy's @) run through the machine's BLAS, whose kernel is chosen per CPU
    # and sums in its own order: its numbers reproduce to round-off, its time to the box exactly
    assert spong_run.label == committed[1].label and set(spong_run.metrics[0]) == set(committed[1].metrics[0])
    for key, value in committed[1].metrics[0].items():
        assert spong_run.metrics[0][key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
    assert spong_run.metrics[0]["time_to_box"] == committed[1].metrics[0]["time_to_box"]
    spong = simulate(SpongController(), duration=20.0, timestep=TIMESTEPS[0]).log
    assert time_to_box(spong) == committed[1].exact[TIMESTEPS[0]]


@pytest.mark.render
def test_a_user_written_controller_renders_unchanged(tmp_path, gl_backend):
    from acrobot_mj.viz.video import probe_video, render_video

    log = simulate(Damper(), duration=1.0, initial_state=(2.5, 0.3, 0, 0)).log
    info = render_video(log, tmp_path / "user.mp4", width=160, height=120, fps=10)
    assert probe_video(info.path)["frames"] == 10 and info.frames == 10
