"""The MuJoCo closed loop: callback safety, divergence detection, logs, and the paper's two runs."""

import math

import mujoco
import numpy as np
import pytest

from acrobot_mj import PAPER, DivergenceError, ModelMismatchError, ParameterError
from acrobot_mj.control import HybridController
from acrobot_mj.model import Handles, load
from acrobot_mj.reference import reference_swingup
from acrobot_mj.simulate import SimLog, atomic_write, installed, simulate
from acrobot_mj.trajectory import PAPER_23, PAPER_26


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


def test_paper_26_switches_at_about_4_s_and_balances(run26):
    c, r = run26
    s = r.summary
    assert s.switched and 3.5 < s.switch_time < 4.5
    assert s.balanced and np.max(np.abs(s.final_error)) < 1e-6 and abs(s.final_torque) < 1e-5
    assert s.switch_time == c.switch.time
    assert c.in_switch_box(c.switch.state)
    # the phase log switches once, at the logged switch step
    changes = np.flatnonzero(np.diff(r.log.phase))
    assert changes.size == 1 and abs(r.log.t[changes[0] + 1] - s.switch_time) <= 1e-3
    assert s.peak_torque == pytest.approx(np.max(np.abs(r.log.tau)))


def test_mass_matrix_checked_at_every_callback(run26):
    _, r = run26
    assert r.callback_calls == 4 * 10000  # RK4: 4 stages per step
    assert r.mass_matrix_checks == r.callback_calls and r.max_mass_matrix_error <= 1e-12


def test_paper_23_never_switches(run23):
    _, r = run23
    assert not r.summary.switched and r.summary.switch_time is None and not r.summary.balanced
    z = r.log.z
    late = r.log.t > 2.5
    assert np.max(np.abs(z[late, 1] + 2 * math.pi)) < 0.05 and np.max(np.abs(z[late, 3])) < 0.1  # elbow arrived
    assert np.min(np.abs(np.fmod(z[late, 0], 2 * math.pi))) > 0.2  # the passive link did not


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
    np.testing.assert_array_equal(r.log.ref[:, 0], PAPER_26.evaluate(r.log.t)[0])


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
                assert d1.ctrl[h.actuator] == 1.5
                mujoco.mj_step(m, d2)
                assert d2.ctrl[h.actuator] == -2.5
        n1 = len(c1.calls)
        mujoco.mj_step(m, d1)  # d2's binding is gone; d1's still works
        assert len(c1.calls) == n1 + 4
        d2.ctrl[:] = 0
        mujoco.mj_step(m, d2)
        assert d2.ctrl[h.actuator] == 0 and len(c2.calls) == 20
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
        from acrobot_mj import simulate as sim_module

        m = load(PAPER.replace(m2=1.01))
        d = mujoco.MjData(m)
        with sim_module.installed(m, d, c, params=PAPER, check_mass_matrix=True):
            mujoco.mj_step(m, d)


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
    from acrobot_mj import model as model_module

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
    from acrobot_mj import dynamics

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
    from acrobot_mj import dynamics

    r = simulate(Constant(0.0), duration=0.001, initial_state=(0, 0, 0, 0), perturbation=lambda t: (2.0, 0.0),
                 timestep=1e-6)
    N = dynamics.mass_matrix(np.zeros(2))
    qdd = np.linalg.solve(N, [2.0, 0.0])
    np.testing.assert_allclose(r.log.z[-1, 2:] / 1e-3, qdd, rtol=1e-3)
    with pytest.raises(ParameterError, match="perturbation needs the Python callback"):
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
    assert simulate(HybridController(PAPER_26), params=arm, duration=10.0).summary.switched is switches


def _small_log(phase=(0, 0, 1, 1, 2), phases=("swing-up", "balancing", "recovery")):
    n = len(phase)
    return SimLog(np.arange(n) * 1e-3, np.linspace(0, 1, 4 * n).reshape(n, 4), np.arange(n, dtype=float),
                  np.array(phase), np.full((n, 3), np.nan), phases)


def test_a_csv_log_with_more_phases_than_tracking_and_balancing_loads(tmp_path):
    _small_log().save(tmp_path / "r.csv")
    back = SimLog.load(tmp_path / "r.csv")
    assert back.phase.tolist() == [0, 0, 1, 1, 2] and back.phases == ("tracking", "balancing", "phase 2")
    _small_log().save(tmp_path / "r.npz")
    assert SimLog.load(tmp_path / "r.npz").phases == ("swing-up", "balancing", "recovery")


def _csv_with(tmp_path, row: int, col: int, text: str):
    path = tmp_path / "x.csv"
    _small_log().save(path)
    lines = path.read_text().splitlines()
    cells = lines[row + 1].split(",")
    cells[col] = text
    lines[row + 1] = ",".join(cells)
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
    (lambda d: (d / "x.csv").write_text("t,q1\n1,2\n"), "it has 2 columns, a log has 10"),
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
