"""The scipy reference of any controller's closed loop (acrobot_mj.sim.reference.reference_run)."""

import numpy as np
import pytest

from acrobot_mj import ParameterError
from acrobot_mj.arm import paper_model
from acrobot_mj.sim import reference
from acrobot_mj.controllers.paper_reference import box_ratio
from acrobot_mj.controllers.energy import SpongController
from acrobot_mj.studies.compare import START_OFFSET, make_controller, start_states
from acrobot_mj.controllers.paper import HybridController
from acrobot_mj.studies.metrics import time_to_box
from acrobot_mj.sim.dop853 import solution_at
from acrobot_mj.sim.reference import reference_run, reference_swingup
from acrobot_mj.sim.runner import simulate


@pytest.fixture(scope="module")
def paper_reference():
    return reference_run(HybridController(), t_end=6.0)


def test_any_controller_reference_matches_the_event_reference_of_the_paper(paper_reference):
    """The generic reference (phase found by bisection on the controller's output) against the paper's own
    (the box (13) as a solve_ivp event): the same switch and the same states."""
    event = reference_swingup(HybridController(), t_end=6.0)
    (t_switch, phase), = paper_reference.phase_changes
    assert phase == 1 and abs(t_switch - event.switch_time) < 1e-9
    t = np.linspace(0.0, 6.0, 601)
    assert np.max(np.abs(paper_reference(t) - event(t))) < 1e-8


def test_the_latch_happens_once_on_the_controller_itself(paper_reference):
    """Trial stages and rejected steps see copies: the controller given latches exactly once, at the change."""
    c = HybridController()
    run = reference_run(c, t_end=6.0)
    assert c.switch is not None and c.switch.time == run.phase_changes[0][0]
    assert c.in_switch_box(c.switch.state)
    assert [s.phase for s in run.segments] == [0, 1] and run.segments[0].controller.switch is None


def test_paper_reference_agrees_with_mujoco(paper_reference):
    r = simulate(HybridController(), duration=6.0)
    t_ref = paper_reference.phase_changes[0][0]
    assert abs(r.summary.switch_time - t_ref) <= 1e-3  # within one physics step
    pre = r.log.t < min(t_ref, r.summary.switch_time) - 1e-9
    assert np.max(np.abs(r.log.z[pre] - paper_reference(r.log.t[pre]))) < 1e-6  # RK4 at 1 ms
    log = paper_reference.log(1e-3)
    assert abs(time_to_box(log) - time_to_box(r.log)) <= 2e-3
    np.testing.assert_allclose(log.tau[:4000], r.log.tau[:4000], atol=1e-3)


@pytest.fixture(scope="module")
def baseline_reference():
    z0 = start_states(1)[0]  # off the set q2 = q2dot = 0 that the baseline's PFL keeps invariant
    return z0, reference_run(SpongController(), initial_state=z0, t_end=1.5)


def test_baseline_reference_agrees_with_mujoco_and_mujoco_converges_to_it(baseline_reference):
    """MuJoCo's RK4 approaches the reference as the step shrinks: fast while the law is smooth (up to its first
    change of phase, about 1.03 s; measured 5.7e-3 at 1 ms, 1.7e-4 at 0.25 ms), at first order after the jumps
    of the torque at its phase changes (RK4 resolves them to a stage; 5.7e-3 and 8.6e-4 by 1.5 s)."""
    z0, ref = baseline_reference
    first_change = ref.phase_changes[0][0]
    smooth, whole = {}, {}
    for h in (1e-3, 2.5e-4):
        log = simulate(SpongController(), duration=1.5, timestep=h, initial_state=z0).log
        err = np.max(np.abs(log.z - ref(log.t)), axis=1)
        smooth[h], whole[h] = err[log.t < first_change].max(), err.max()
    assert 1.0 < first_change < 1.4
    assert smooth[2.5e-4] < 5e-4 and smooth[2.5e-4] < smooth[1e-3] / 10
    assert whole[2.5e-4] < 2e-3 and whole[2.5e-4] < whole[1e-3] / 3


def test_baseline_phase_changes_are_where_the_cost_to_go_crosses_the_threshold(baseline_reference):
    """Drake's law is not latched: it balances whenever x~' S x~ < 1000 (x~ with wrapped angles, so the cost
    also jumps where q1 passes the hanging position); at every located change the law's choice flips within
    1e-9 s, and the phase on each segment is the one the threshold gives at its midpoint."""
    _, ref = baseline_reference
    c = SpongController()
    assert len(ref.phase_changes) >= 2
    for t, phase in ref.phase_changes:
        before, after = (c.cost_to_go(ref(t + dt)[0]) < c.balancing_threshold for dt in (-1e-9, 1e-9))
        assert before != after and int(after) == phase
    for s in ref.segments:
        z = ref(0.5 * (s.t0 + s.t1))[0]
        assert s.phase == int(c.cost_to_go(z) < c.balancing_threshold)
    log = ref.log(1e-3)
    assert log.t[-1] == 1.5 and np.all(np.abs(log.tau) <= 20.0) and set(log.phase) == {0, 1}


class Chatter:
    """A controller whose phase flips every 0.1 ms: more changes than any guard allows."""

    phases = ("a", "b")

    def reset(self):
        pass

    def __call__(self, t, z):
        return 0.0, int(t * 1e4) % 2


def test_chattering_is_refused_and_bad_input_named():
    with pytest.raises(ParameterError, match="changed phase more than max_changes = 5 times"):
        reference_run(Chatter(), t_end=1.0, max_changes=5)
    with pytest.raises(ParameterError, match="initial_state must be 4 finite numbers"):
        reference_run(SpongController(), initial_state=(0, 0, 0))
    with pytest.raises(ParameterError, match="t_end must be a finite number > 0"):
        reference_run(SpongController(), t_end=-1.0)
    with pytest.raises(ParameterError, match="resolution must be a finite number > 0"):
        reference_run(SpongController(), resolution=0.0)


def test_log_needs_whole_steps(paper_reference):
    with pytest.raises(ParameterError, match="must divide the horizon"):
        paper_reference.log(7e-4)


def test_a_state_sliding_along_the_box_boundary_latches_there():
    """From this start the search-best candidate meets the box (13) on its face q1dot = -0.1 rad/s: copies that
    do not latch would slide along that face with ever smaller steps; the change is taken at the face."""
    from acrobot_mj.studies.compare import make_controller

    c = make_controller("search-best")[1]
    z0 = start_states(3)[2]
    run = reference_run(c, initial_state=z0, t_end=4.0)
    (t_switch, _), = run.phase_changes
    assert c.switch.time == t_switch and abs(abs(c.switch.state[2]) - c.alpha[2]) < 1e-9
    mujoco = simulate(make_controller("search-best")[1], duration=4.0, timestep=2.5e-4, initial_state=z0)
    assert abs(mujoco.summary.switch_time - t_switch) < 1e-3


def test_one_state_derivative_is_state_derivative_to_the_bit():
    """The compiled one-state front end the reference integrates with gives numpy's numbers exactly (the same
    formulas, compiled without contraction), over angles and rates far from and near rest."""
    rng = np.random.default_rng(3)
    z = np.concatenate([rng.uniform(-30.0, 30.0, (3000, 4)), rng.uniform(-1e-3, 1e-3, (1000, 4))])
    tau = rng.uniform(-40.0, 40.0, len(z))
    assert all(np.array_equal(paper_model.one_state_derivative(zk, tk), paper_model.state_derivative(zk, tk))
               for zk, tk in zip(z, tau.tolist()))


def test_batched_phase_tests_agree_with_the_controllers():
    """The batched cost-to-go and box ratio that screen the phase checks agree with the controllers' own calls."""
    rng = np.random.default_rng(4)
    z = rng.uniform(-1.0, 1.0, (4000, 4)) * np.array([4.0, 4.0, 6.0, 6.0]) ** rng.uniform(-3.0, 1.0, (4000, 1))
    spong = SpongController()
    single = np.array([spong.cost_to_go(zk) for zk in z])
    assert np.allclose(spong.cost_to_go(z), single, rtol=1e-12, atol=0.0)
    assert all((spong(0.0, zk)[1] == 1) == (c < spong.balancing_threshold) for zk, c in zip(z, single))
    paper = HybridController()
    inside = np.array([paper.in_switch_box(zk) for zk in z])
    assert 0 < inside.sum() < len(z) and np.array_equal(box_ratio(paper, z) <= 1.0, inside)


def test_screened_phase_checks_give_the_unscreened_run(monkeypatch, baseline_reference):
    """Screening the phase checks in batch changes nothing: the same segments and samples as a check of every
    state with the controller itself."""
    z0, ref = baseline_reference
    monkeypatch.setattr(reference, "_phase_screen", lambda controller, phase: None)
    plain = reference_run(SpongController(), initial_state=z0, t_end=1.5)
    assert [(s.t0, s.t1, s.phase) for s in plain.segments] == [(s.t0, s.t1, s.phase) for s in ref.segments]
    assert np.array_equal(plain.log(1e-3).z, ref.log(1e-3).z) and np.array_equal(plain.log(1e-3).tau, ref.log(1e-3).tau)


@pytest.mark.parametrize("spec, t_end, changes", [("spong-peak", 6.0, 2), ("paper", 20.0, 1)])
def test_compiled_dop853_gives_scipys_run_to_the_bit(monkeypatch, spec, t_end, changes):
    """The segments of the Spong (at the peak torque: saturated, swing-up and balancing alternating) and the
    paper's controllers through the compiled DOP853 against scipy's DOP853 through the probe: the same phase
    changes and the same logged states, torques and phases, bit for bit."""
    controller = make_controller(spec)[1]
    z0 = start_states(2, 0, START_OFFSET)[1]
    fast = reference_run(controller, initial_state=z0, t_end=t_end)
    monkeypatch.setattr(reference, "_compiled_law", lambda controller, phase, params: None)
    slow = reference_run(controller, initial_state=z0, t_end=t_end)
    assert len(slow.phase_changes) >= changes and fast.phase_changes == slow.phase_changes
    a, b = fast.log(1e-3), slow.log(1e-3)
    for name in ("t", "z", "tau", "phase"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


@pytest.mark.parametrize("compiled", [True, False])
def test_the_compiled_dense_output_is_scipys_odesolution_to_the_bit(monkeypatch, compiled):
    """solution_at evaluates each segment's OdeSolution as scipy does -- the same piece for each time, the same
    numbers bit for bit -- at random times, at the pieces' own end points and on a grid, for pieces of the
    compiled DOP853 and of scipy's DOP853 through the probe."""
    if not compiled:
        monkeypatch.setattr(reference, "_compiled_law", lambda controller, phase, params: None)
    run = reference_run(make_controller("spong-peak")[1], initial_state=start_states(2, 0, START_OFFSET)[1],
                        t_end=4.0)
    rng = np.random.default_rng(7)
    for s in run.segments:
        ends = np.asarray(s.solution.ts)
        t = np.concatenate([rng.uniform(s.t0, s.t1, 3000), ends, np.linspace(s.t0, s.t1, 1001)])
        assert np.array_equal(solution_at(s.solution, t).view(np.int64), s.solution(t).T.view(np.int64))
    assert len(run.segments) >= 2
