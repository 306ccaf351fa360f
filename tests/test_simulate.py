"""The MuJoCo closed loop: callback safety, divergence detection, logs, and the paper's two runs."""

import dataclasses
import math
import os
from pathlib import Path

import mujoco
import numpy as np
import pytest

from acrobot_mj import PAPER, DivergenceError, ModelMismatchError, ParameterError
from acrobot_mj.controllers.paper import HybridController
from acrobot_mj.arm.model import Handles, load
from acrobot_mj.sim.reference import reference_swingup
from acrobot_mj.sim.runner import SimLog, atomic_write, installed, simulate
from acrobot_mj.sim.logfile import log_columns
from acrobot_mj.controllers.trajectory import PAPER_23, PAPER_26


class Constant:
    """A controller of the common interface that applies a constant torque and records its calls."""

    phases = ("constant",)

    def __init__(self, tau):
        self.tau, self.calls = tau, []

    def reset(self):
        self.calls.clear()

    def __call__(self, t, z):
        self.calls.append((t, tuple(z)))
        return self.tau, 0


@pytest.fixture(scope="module")
def run26():
    c = HybridController(PAPER_26)
    return c, simulate(c, duration=10.0, check_mass_matrix=True)


@pytest.fixture(scope="module")
def run23():
    c = HybridController(PAPER_23)
    return c, simulate(c, duration=10.0)


@pytest.mark.xdist_group("simulate-run26")  # shares the module fixture's run: one worker
def test_paper_26_switches_at_about_4_s_and_balances(run26):
    c, r = run26
    s = r.summary
    assert s.switched and 3.5 < s.switch_time < 4.5
    assert s.balanced and np.max(np.abs(s.final_error)) < 1e-6 and abs(s.final_torque[0]) < 1e-5
    assert s.switch_time == c.switch.time
    assert c.in_switch_box(c.switch.state)
    # the phase log switches once, at the logged switch step
    changes = np.flatnonzero(np.diff(r.log.phase))
    assert changes.size == 1 and abs(r.log.t[changes[0] + 1] - s.switch_time) <= 1e-3
    assert s.peak_torque[0] == pytest.approx(np.max(np.abs(r.log.tau)))


@pytest.mark.xdist_group("simulate-run26")  # shares the module fixture's run: one worker
def test_mass_matrix_checked_at_every_callback(run26):
    _, r = run26
    assert r.callback_calls == 4 * 10000  # RK4: 4 stages per step
    assert r.mass_matrix_checks == r.callback_calls and r.max_mass_matrix_error <= 1e-12


@pytest.mark.xdist_group("simulate-run23")  # shares the module fixture's run: one worker
def test_paper_23_never_switches(run23):
    _, r = run23
    assert not r.summary.switched and r.summary.switch_time is None and not r.summary.balanced
    z = r.log.z
    late = r.log.t > 2.5
    assert np.max(np.abs(z[late, 1] + 2 * math.pi)) < 0.05 and np.max(np.abs(z[late, 3])) < 0.1  # elbow arrived
    assert np.min(np.abs(np.fmod(z[late, 0], 2 * math.pi))) > 0.2  # the passive link did not


@pytest.mark.xdist_group("simulate-run26")  # shares the module fixture's run: one worker
def test_mujoco_agrees_with_scipy_reference(run26):
    """The whole MuJoCo closed loop against an independent DOP853 solve of the analytic closed loop."""
    c, r = run26
    ref = reference_swingup(HybridController(PAPER_26), t_end=10.0)
    assert abs(r.summary.switch_time - ref.switch_time) <= 1e-3  # within one physics step
    pre = r.log.t < min(ref.switch_time, r.summary.switch_time) - 1e-9
    assert pre.sum() > 4000
    err = np.abs(r.log.z[pre] - ref(r.log.t[pre]))
    assert err.max() < 1e-6  # RK4 at 1 ms: measured 5e-8
    # the tracked reference: the logged q2bar is (9) at the logged times
    np.testing.assert_array_equal(r.log.ref[:, 0, 0], PAPER_26.evaluate(r.log.t)[0])


def test_reference_also_finds_no_switch_for_23():
    assert reference_swingup(HybridController(PAPER_23), t_end=10.0).switch_time is None


def test_two_simulations_in_one_process_see_only_their_own_controller():
    m = load()
    d1, d2 = mujoco.MjData(m), mujoco.MjData(m)
    h = Handles.of(m)
    c1, c2 = Constant(1.5), Constant(-2.5)
    with installed(m, d1, c1):
        with installed(m, d2, c2):
            for _ in range(5):
                mujoco.mj_step(m, d1)
                assert d1.ctrl[h.actuators[0]] == 1.5
                mujoco.mj_step(m, d2)
                assert d2.ctrl[h.actuators[0]] == -2.5
        n1 = len(c1.calls)
        mujoco.mj_step(m, d1)  # d2's binding is gone; d1's still works
        assert len(c1.calls) == n1 + 4
        d2.ctrl[:] = 0
        mujoco.mj_step(m, d2)
        assert d2.ctrl[h.actuators[0]] == 0 and len(c2.calls) == 20
    assert mujoco.get_mjcb_control() is None


def test_callback_sees_every_rk4_stage_time():
    m = load()
    d = mujoco.MjData(m)
    c = Constant(0.0)
    with installed(m, d, c):
        mujoco.mj_step(m, d)
    assert [t for t, _ in c.calls] == pytest.approx([0.0, 0.0005, 0.0005, 0.001])


def test_previous_callback_is_restored_and_still_serves_other_data():
    m = load()
    d_ours, d_other = mujoco.MjData(m), mujoco.MjData(m)
    seen = []

    def foreign(model, data):
        seen.append(data is d_other)

    mujoco.set_mjcb_control(foreign)
    try:
        with installed(m, d_ours, Constant(1.0)):
            mujoco.mj_step(m, d_other)
            mujoco.mj_step(m, d_ours)
        assert mujoco.get_mjcb_control() is foreign
        assert seen == [True] * 4
    finally:
        mujoco.set_mjcb_control(None)


def test_an_exception_leaves_no_callback_behind():
    m = load()
    d = mujoco.MjData(m)

    class Boom(Constant):
        def __call__(self, t, z):
            raise RuntimeError("controller failed")

    with pytest.raises(RuntimeError, match="controller failed"):
        with installed(m, d, Boom(0.0)):
            mujoco.mj_step(m, d)
    assert mujoco.get_mjcb_control() is None
    with pytest.raises(RuntimeError, match="controller failed"):
        simulate(Boom(0.0), duration=0.01)
    assert mujoco.get_mjcb_control() is None


def test_installing_twice_on_one_data_is_refused():
    m = load()
    d = mujoco.MjData(m)
    with installed(m, d, Constant(0.0)):
        with pytest.raises(ParameterError, match="already has a controller"):
            with installed(m, d, Constant(1.0)):
                pass
    assert mujoco.get_mjcb_control() is None


@pytest.mark.parametrize("tau", [1e13, float("nan")])
def test_divergence_raises_instead_of_continuing_from_the_reset_state(tau):
    """MuJoCo would warn and reset qpos to 0 -- the upright target -- and the run would look balanced."""
    with pytest.raises(DivergenceError, match=r"simulation diverged at t = .*MuJoCo raised warnings"):
        simulate(Constant(tau), duration=1.0)


def test_the_mass_matrix_check_catches_a_model_that_disagrees():
    c = HybridController(PAPER_26)
    with pytest.raises(ModelMismatchError, match="mass matrix differs from N"):
        # the simulated arm is heavier than what the check is told
        from acrobot_mj.sim import runner as sim_module

        m = load(PAPER.replace(m2=1.01))
        d = mujoco.MjData(m)
        with sim_module.installed(m, d, c, arm=PAPER, check_mass_matrix=True):
            mujoco.mj_step(m, d)


@pytest.mark.xdist_group("simulate-run26")  # shares the module fixture's run: one worker
def test_logs_roundtrip_npz_and_csv(run26, tmp_path):
    _, r = run26
    for name in ("log.npz", "log.csv"):
        path = r.log.save(tmp_path / name)
        back = SimLog.load(path)
        np.testing.assert_array_equal(back.table(), r.log.table())
        assert back.phases == r.log.phases
    with pytest.raises(ParameterError, match=r"\.npz or \.csv"):
        r.log.save(tmp_path / "log.txt")


def test_atomic_write_leaves_nothing_when_interrupted(tmp_path):
    target = tmp_path / "out.csv"
    target.write_text("old good content")

    def fails(tmp):
        tmp.write_text("half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(target, fails)
    assert target.read_text() == "old good content"
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]


@pytest.mark.parametrize("kw, match", [
    (dict(duration=0), "duration must be"), (dict(duration=-1), "duration must be"),
    (dict(duration=float("inf")), "duration must be"), (dict(timestep=0), "timestep must be"),
    (dict(timestep=float("nan")), "timestep must be"), (dict(duration=1e-4), "at least one timestep"),
    (dict(initial_state=(0, 0, 0)), "initial_state must be 4"), (dict(integrator="RK45"), "integrator must be one of"),
])
def test_bad_simulation_options(kw, match):
    with pytest.raises(ParameterError, match=match):
        simulate(Constant(0.0), **kw)


def test_other_timestep_and_integrator_run():
    r = simulate(HybridController(PAPER_26), duration=5.0, timestep=5e-4)
    assert r.summary.switched and 3.5 < r.summary.switch_time < 4.5
    r = simulate(Constant(0.0), duration=0.1, integrator="Euler", initial_state=(1.0, 0, 0, 0))
    assert r.log.z[-1, 0] != 1.0


def test_damping_and_friction_only_in_the_simulated_arm():
    from acrobot_mj.arm import model as model_module

    m = model_module.load(damping=(0.1, 0.2), frictionloss=(0.3, 0.0))
    np.testing.assert_array_equal(m.dof_damping, [0.1, 0.2])
    np.testing.assert_array_equal(m.dof_frictionloss, [0.3, 0.0])
    assert model_module.mjcf() == model_module.mjcf(damping=(0, 0), frictionloss=(0, 0))
    with pytest.raises(ParameterError, match="damping must be 2 finite numbers >= 0"):
        model_module.mjcf(damping=(-0.1, 0))
    with pytest.raises(ParameterError, match="frictionloss must be 2 finite numbers >= 0"):
        model_module.mjcf(frictionloss=(0.1,))
    # damping dissipates energy in an unforced swing
    free = simulate(Constant(0.0), duration=3.0, initial_state=(2.0, 0.5, 0, 0))
    damped = simulate(Constant(0.0), duration=3.0, initial_state=(2.0, 0.5, 0, 0), damping=(0.2, 0.2))
    from acrobot_mj.arm import paper_model as dynamics

    assert dynamics.energy(damped.log.z[-1]) < dynamics.energy(free.log.z[-1]) - 1.0


def test_begin_step_hook_sees_each_step_start_once():
    class Stepper(Constant):
        def __init__(self):
            super().__init__(0.0)
            self.starts = []

        def begin_step(self, t, z):
            self.starts.append((t, tuple(z)))

    c = Stepper()
    r = simulate(c, duration=0.01, initial_state=(2.0, 0, 0, 0))
    assert [t for t, _ in c.starts] == pytest.approx(list(r.log.t[:-1]))
    np.testing.assert_array_equal([z for _, z in c.starts], r.log.z[:-1])


def test_perturbation_applies_external_joint_torques():
    """A constant shoulder torque on the arm at rest upright gives the acceleration N^-1 (f1, 0) of (1)-(2)."""
    from acrobot_mj.arm import paper_model as dynamics

    r = simulate(Constant(0.0), duration=0.001, initial_state=(0, 0, 0, 0), perturbation=lambda t: (2.0, 0.0),
                 timestep=1e-6)
    N = dynamics.mass_matrix(np.zeros(2))
    qdd = np.linalg.solve(N, [2.0, 0.0])
    np.testing.assert_allclose(r.log.z[-1, 2:] / 1e-3, qdd, rtol=1e-3)
    with pytest.raises(ParameterError, match="no compiled callback for HybridController: the perturbation function"):
        simulate(HybridController(), duration=0.01, compiled=True, perturbation=lambda t: (0.0, 0.0))


def test_atomic_write_gives_the_usual_file_mode(tmp_path):
    import os
    import stat

    path = atomic_write(tmp_path / "f.txt", lambda tmp: tmp.write_text("x"))
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask


@pytest.mark.parametrize("factor, switches", [(0.99, False), (0.995, True), (1.01, True), (1.02, False)])
def test_paper_26_needs_link_1_within_about_one_percent(factor, switches):
    """README: with link 1 (mass and inertia) 1 % lighter or 2 % heavier in the simulated arm, (26) never switches."""
    arm = PAPER.replace(m1=PAPER.m1 * factor, J1=PAPER.J1 * factor)
    assert simulate(HybridController(PAPER_26), model_error=arm, duration=10.0).summary.switched is switches


# --- compiling while a Python control callback is installed ---------------------------------------------------


def test_load_inside_an_installed_block():
    m = load()
    d = mujoco.MjData(m)
    c = Constant(1.5)
    with installed(m, d, c) as b:
        other = load(PAPER.replace(m2=1.1))  # MuJoCo's compiler runs the pipeline on data of its own
        assert load().nq == 2
        assert mujoco.get_mjcb_control() is not None
        mujoco.mj_step(m, d)
        assert d.ctrl[Handles.of(m).actuators[0]] == 1.5 and b.calls == 4
    assert other.body("link2").mass[0] == 1.1
    assert mujoco.get_mjcb_control() is None


def test_load_with_a_foreign_python_callback_installed():
    seen = []

    def foreign(model, data):
        seen.append(data)

    mujoco.set_mjcb_control(foreign)
    try:
        m = load(PAPER.replace(m2=1.1))
        assert load().nq == 2
        assert mujoco.get_mjcb_control() is foreign
        d = mujoco.MjData(m)
        mujoco.mj_step(m, d)  # the foreign callback still serves its data
        assert len(seen) == 4 and all(x is d for x in seen)
    finally:
        mujoco.set_mjcb_control(None)


def test_two_threads_run_python_callback_simulations_at_once():
    """Thread b compiles its model while thread a's Python callback is installed; both runs are as when alone."""
    import threading

    a_started, b_loaded = threading.Event(), threading.Event()

    class WaitsForB(HybridController):
        def __call__(self, t, z):
            if not a_started.is_set():
                a_started.set()
                assert b_loaded.wait(60)  # a's binding stays installed until b has compiled its model
            return super().__call__(t, z)

    class SignalsLoaded(HybridController):
        def reset(self):  # simulate() resets the controller after compiling the model
            super().reset()
            b_loaded.set()

    results, errors = {}, []

    def run(name, controller, **kw):
        try:
            results[name] = simulate(controller, duration=5.0, compiled=False, **kw)
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)
            a_started.set()
            b_loaded.set()

    a = threading.Thread(target=run, args=("a", WaitsForB(PAPER_26)))
    b = threading.Thread(target=run, args=("b", SignalsLoaded(PAPER_23)), kwargs=dict(model_error=PAPER.replace(m2=1.01)))
    a.start()
    assert a_started.wait(60)
    b.start()
    a.join(120)
    b.join(120)
    assert not errors, errors
    alone_a = simulate(HybridController(PAPER_26), duration=5.0, compiled=False)
    alone_b = simulate(HybridController(PAPER_23), duration=5.0, compiled=False, model_error=PAPER.replace(m2=1.01))
    np.testing.assert_array_equal(results["a"].log.table(), alone_a.log.table())
    np.testing.assert_array_equal(results["b"].log.table(), alone_b.log.table())
    assert mujoco.get_mjcb_control() is None


def test_a_run_in_another_thread_is_served_at_every_stage_while_models_compile():
    import threading

    m = load()
    d = mujoco.MjData(m)
    c = Constant(0.5)
    stop = threading.Event()
    steps = []

    def stepper():
        while not stop.is_set():
            mujoco.mj_step(m, d, nstep=50)
            steps.append(50)

    with installed(m, d, c) as b:
        t = threading.Thread(target=stepper)
        t.start()
        try:
            for i in range(30):
                load(PAPER.replace(m2=1.0 + i / 100))
        finally:
            stop.set()
            t.join(60)
        assert b.calls == 4 * sum(steps) and len(c.calls) == b.calls and sum(steps) > 0
    assert mujoco.get_mjcb_control() is None


# --- signals and write errors of atomic writes -------------------------------------------------------------------


def _start_and_signal(args, folder, sig, *, appear_timeout=120):
    """Start the CLI in ``folder``, wait for the hidden ``.part`` of an atomic write, send ``sig``; (rc, stderr)."""
    import signal as signal_module
    import subprocess
    import sys
    import time

    p = subprocess.Popen([sys.executable, "-m", "acrobot_mj.cli", *args], cwd=folder, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + appear_timeout
        while not list(folder.glob(".*.part")):
            assert p.poll() is None, f"exited before writing: {p.communicate()}"
            assert time.monotonic() < deadline, "no .part file appeared"
            time.sleep(0.01)
        p.send_signal(sig)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.send_signal(signal_module.SIGKILL)
            p.wait()
    return p.returncode, err


@pytest.mark.slow
@pytest.mark.parametrize("signame", ["SIGTERM", "SIGHUP"])
def test_a_signal_during_save_leaves_no_partial_file(tmp_path, signame):
    import signal as signal_module

    sig = getattr(signal_module, signame)
    rc, err = _start_and_signal(["simulate", "--duration", "30", "--save", "big.csv"], tmp_path, sig)
    assert rc == 128 + sig
    assert err.strip().splitlines()[-1] == f"acrobot-mj simulate: terminated by {signame}"  # after the progress bar
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_a_write_error_names_the_file(tmp_path):
    import errno

    target = tmp_path / "log.csv"

    def disk_full(tmp):
        with open(tmp, "w") as f:
            f.write("half")
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # what a full disk gives a write

    with pytest.raises(OSError) as info:
        atomic_write(target, disk_full)
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(target)
    assert list(tmp_path.iterdir()) == []


def _cli_with_file_size_limit(args, folder, limit):
    """Run the CLI in ``folder`` with files limited to ``limit`` bytes: writes past it fail (EFBIG), like a full disk."""
    import resource
    import signal as signal_module
    import subprocess
    import sys

    def limit_files():
        signal_module.signal(signal_module.SIGXFSZ, signal_module.SIG_IGN)  # a failed write, not a killed process
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return subprocess.run([sys.executable, "-m", "acrobot_mj.cli", *args], cwd=folder, capture_output=True,
                          text=True, preexec_fn=limit_files)


def test_cli_save_on_a_full_disk_names_the_file(tmp_path):
    p = _cli_with_file_size_limit(["simulate", "--duration", "2", "--save", "big.csv"], tmp_path, 100_000)
    assert p.returncode == 2
    assert p.stderr.strip().splitlines()[-1] == "acrobot-mj simulate: error: cannot write or read 'big.csv': File too large"
    assert list(tmp_path.iterdir()) == []


def test_a_read_only_file_is_refused_and_kept(tmp_path):
    import subprocess
    import sys

    target = tmp_path / "ro.csv"
    target.write_text("keep me")
    target.chmod(0o444)
    with pytest.raises(ParameterError, match=r"cannot write '.*ro\.csv': the file is read-only"):
        atomic_write(target, lambda tmp: tmp.write_text("new"))
    p = subprocess.run([sys.executable, "-m", "acrobot_mj.cli", "simulate", "--duration", "0.01", "--save", "ro.csv"],
                       cwd=tmp_path, capture_output=True, text=True)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "the file is read-only" in p.stderr
    assert target.read_text() == "keep me" and [x.name for x in tmp_path.iterdir()] == ["ro.csv"]


def test_a_symlink_is_written_through_and_stays_a_link(tmp_path):
    runs = tmp_path / "runs"
    runs.mkdir()
    real = runs / "run1.csv"
    real.write_text("old")
    link = tmp_path / "latest.csv"
    link.symlink_to(Path("runs") / "run1.csv")
    assert atomic_write(link, lambda tmp: tmp.write_text("new")) == link
    assert link.is_symlink() and real.read_text() == "new"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["latest.csv", "runs"]
    assert [x.name for x in runs.iterdir()] == ["run1.csv"]  # the temporary file was made beside the target
    dangling = tmp_path / "next.csv"
    dangling.symlink_to(runs / "run2.csv")
    atomic_write(dangling, lambda tmp: tmp.write_text("second"))
    assert dangling.is_symlink() and (runs / "run2.csv").read_text() == "second"
    loop = tmp_path / "loop.csv"
    loop.symlink_to(loop)
    with pytest.raises(ParameterError, match="symlink"):
        atomic_write(loop, lambda tmp: tmp.write_text("x"))


def _small_log(phase=(0, 0, 1, 1, 2), phases=("swing-up", "balancing", "recovery")):
    n = len(phase)
    return SimLog(np.arange(n) * 1e-3, np.linspace(0, 1, 4 * n).reshape(n, 4), np.arange(n, dtype=float)[:, None],
                  np.array(phase), np.full((n, 1, 3), np.nan), phases, log_columns(2, (1,), commanded=False))


def test_a_csv_log_with_more_phases_than_tracking_and_balancing_loads(tmp_path):
    """Both formats keep the phase names; a CSV without its metadata lines numbers the phases past the two."""
    for name in ("r.csv", "r.npz"):
        _small_log().save(tmp_path / name)
        back = SimLog.load(tmp_path / name)
        assert back.phase.tolist() == [0, 0, 1, 1, 2] and back.phases == ("swing-up", "balancing", "recovery")
    bare = tmp_path / "bare.csv"
    bare.write_text("".join(x for x in (tmp_path / "r.csv").read_text().splitlines(True) if not x.startswith("#")))
    back = SimLog.load(bare)
    assert back.phase.tolist() == [0, 0, 1, 1, 2] and back.phases == ("tracking", "balancing", "phase 2")


def _csv_with(tmp_path, row: int, col: int, text: str):
    path = tmp_path / "x.csv"
    _small_log().save(path)
    lines = path.read_text().splitlines()
    data = [i for i, line in enumerate(lines) if i and not line.startswith("#")]  # after the header and metadata
    cells = lines[data[row]].split(",")
    cells[col] = text
    lines[data[row]] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("make, message", [
    (lambda d: (d / "x.npz").write_bytes(b"not a zip"), "it is not an .npz file"),
    (lambda d: (d / "x.npz").write_bytes((_small_log().save(d / "ok.npz")).read_bytes()[:300]), "not an .npz file|zip"),
    (lambda d: np.savez(d / "x.npz", t=np.zeros(3)), "it has no array z, tau, phase, ref, phases"),
    (lambda d: np.savez(d / "x.npz", t=np.arange(3.0), z=np.zeros((2, 4)), tau=np.zeros(3), phase=np.zeros(3),
                        ref=np.zeros((3, 3)), phases=np.array(["a"])), r"z has shape \(2, 4\), expected \(3, 4\)"),
    (lambda d: np.savez(d / "x.npz", t=np.arange(3.0), z=np.zeros((3, 4)), tau=np.zeros(3),
                        phase=np.array([0, 1, 5]), ref=np.zeros((3, 3)), phases=np.array(["a", "b"])),
     "the phases must be whole numbers from 0 to 1"),
    (lambda d: (d / "x.csv").write_text(""), "input contained no data"),
    (lambda d: (d / "x.csv").write_text("t,q1\n1,2\n"), r"its header \(t, q1\) is not a log's"),
    (lambda d: (d / "x.csv").write_text(",".join(log_columns(2, (1,))) + "\n1,2\n"), "it has 2 columns, its header 11"),
    (lambda d: (d / "x.csv").write_text("t,q1\nfoo,bar\n"), "could not convert string 'foo'"),
    (lambda d: _csv_with(d, 2, 6, "nan"), "the phases must be whole numbers from 0 to 2"),
    (lambda d: _csv_with(d, 2, 6, "0.5"), "the phases must be whole numbers"),
    (lambda d: _csv_with(d, 2, 6, "-1"), "the phases must be whole numbers"),
    (lambda d: _csv_with(d, 2, 6, "1e300"), "the phases must be whole numbers"),
    (lambda d: _csv_with(d, 1, 2, "inf"), "z is not finite everywhere"),
    (lambda d: _csv_with(d, 3, 0, "0"), "the times t do not increase"),
    (lambda d: (d / "x.npz").mkdir(), "Is a directory"),
    (lambda d: None, "No such file|not found"),
])
def test_a_malformed_log_is_a_parameter_error_naming_the_file(tmp_path, make, message):
    make(tmp_path)
    path = tmp_path / ("x.csv" if (tmp_path / "x.csv").exists() else "x.npz")
    import re

    with pytest.raises(ParameterError, match=rf"^cannot read the log '{re.escape(str(path))}': .*({message})"):
        SimLog.load(path)


@pytest.mark.xdist_group("simulate-run26")  # shares the module fixture's run: one worker
def test_the_mass_matrix_check_holds_mujoco_against_the_n_link_model_on_any_arm(run26):
    """The per-step check compares MuJoCo's mj_fullM with acrobot_mj.arm.dynamics.mass_matrix, which on the
    Acrobot is the paper's N(q) (3) at the run's states; on a three-link arm with two motors it passes on the arm
    simulated and catches a heavier simulated link."""
    from acrobot_mj.arm import dynamics, paper_model
    from acrobot_mj.arm.builtin import ARMS

    _, r = run26
    assert r.mass_matrix_checks == r.callback_calls > 0 and r.max_mass_matrix_error <= 1e-12
    q = r.log.z[::500, :2]
    np.testing.assert_allclose(dynamics.mass_matrix(ARMS["paper"], q), paper_model.mass_matrix(q), rtol=1e-13,
                               atol=0)
    arm = ARMS["three-link-passive-middle"]
    z0 = np.array([2.5, -0.4, 0.3, 0.5, -1.0, 2.0])
    r3 = simulate(lambda t, z: np.array([0.5, -0.2]), arm, initial_state=z0, duration=0.05, check_mass_matrix=True)
    assert r3.mass_matrix_checks == r3.callback_calls == 4 * 50 and r3.max_mass_matrix_error <= 1e-12
    assert r3.log.tau.shape == (51, 2) and np.all(r3.log.tau == [0.5, -0.2])
    heavier = arm.replace(links=(arm.links[0], dataclasses.replace(arm.links[1], mass=1.01), arm.links[2]))
    m = load(heavier)
    d = mujoco.MjData(m)
    Handles.of(m, heavier).set_state(m, d, z0)
    with pytest.raises(ModelMismatchError, match="mass matrix differs from N"):
        with installed(m, d, lambda t, z: (np.zeros(2), 0), arm=arm, check_mass_matrix=True):
            mujoco.mj_step(m, d)



@pytest.mark.parametrize("arm, frictionloss", [("paper", None), ("three-link-passive-first", None),
                                               ("paper", [0.05, 0.02])])
def test_skipping_unused_stages_gives_the_same_states_bit_for_bit(arm, frictionloss):
    """skip_unused_stages turns off the energy and, only where nothing can constrain the arm, the constraint
    stage: 3000 RK4 steps under random torques from a random state equal those of the model as loaded (qpos,
    qvel, qacc compared with array_equal); with joint friction the constraint stage stays on."""
    from acrobot_mj.arm import ARMS
    from acrobot_mj.arm.model import skip_unused_stages

    arm = ARMS[arm]
    plain = load(arm, frictionloss=frictionloss)
    fast = skip_unused_stages(load(arm, frictionloss=frictionloss))
    constraint = mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    assert not fast.opt.enableflags & mujoco.mjtEnableBit.mjENBL_ENERGY
    assert bool(fast.opt.disableflags & constraint) == (frictionloss is None)
    assert not plain.opt.disableflags & constraint
    rng = np.random.default_rng(0)
    q0, u = rng.uniform(-3.0, 3.0, plain.nq), rng.normal(0.0, 5.0, (3000, plain.nu))
    runs = []
    for m in (plain, fast):
        d = mujoco.MjData(m)
        d.qpos[:] = q0
        rows = []
        for k in range(len(u)):
            d.ctrl[:] = u[k]
            mujoco.mj_step(m, d)
            rows.append(np.concatenate([d.qpos, d.qvel, d.qacc]))
        runs.append(np.array(rows))
    assert np.all(np.isfinite(runs[0])) and np.ptp(runs[0][:, 0]) > 0.1  # it moved
    np.testing.assert_array_equal(runs[1], runs[0])
