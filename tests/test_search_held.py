"""The search with the controller sampled and its torque held (``control_period``): the evaluator against MuJoCo's
``simulate(control_period=...)`` and against a Python loop that counts the law's calls, on the double_pendulum
design C.1 arm and on the paper's; the clock's plumbing through verify, optimize and the CLI."""

import dataclasses
import functools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from acrobot_mj import ParameterError
from acrobot_mj.arm import dynamics
from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.cli import main
from acrobot_mj.controllers.planned import Plan, PlannedController, box_ratio_kernel, hanging_state
from acrobot_mj.sim.runner import control_steps_of, simulate
from acrobot_mj.studies import search
from acrobot_mj.studies.search.common import hold_steps

C1 = "double-pendulum-c1"
DOCS = Path(__file__).resolve().parents[1] / "docs" / "double-pendulum"


def unclamped(name):
    """The arm with a 1000 N m limit on its motors: the same dynamics (the evaluator's n-link branch) without the
    clamp of MuJoCo's ctrlrange, which random plans would hit and the evaluator does not model."""
    arm = ARMS[name]
    return arm.replace(links=tuple(dataclasses.replace(link, torque_limit=1000.0) if j in arm.active else link
                                   for j, link in enumerate(arm.links)))


#: (arm, timestep [s], control period [s]): C.1 at their 500 Hz and 2 ms step; the paper's with a hold of 2 steps
CLOCKS = [(C1, 0.002, 0.002), ("paper", 0.001, 0.002)]
HORIZON = 6.0


class TrackingOnly:
    """A PlannedController's tracker without the switch (the trajectory the margin is measured on), counting calls."""

    phases = ("tracking",)

    def __init__(self, ctrl):
        self.ctrl, self.arm, self.plan, self.calls = ctrl, ctrl.arm, ctrl.plan, 0

    def reset(self):
        self.calls = 0

    def __call__(self, t, z):
        self.calls += 1
        return self.ctrl.tracking_torque(t, z), 0


@functools.lru_cache
def _sample(arm_name, timestep, period):
    """Plans of a small held search (600 candidates, no MuJoCo) on ``arm_name`` (C.1 without its clamp, the
    paper's as it is): its evaluation and the indices of 3 that switch and 3 that do not, each clear of the
    verdict's threshold."""
    arm = unclamped(arm_name) if arm_name == C1 else ARMS[arm_name]
    ev = search.optimize(arm, budget=600, top=0, front_size=0, horizon=HORIZON, max_torque=1e3, timestep=timestep,
                         control_period=period).evaluations
    ok = np.flatnonzero(ev.switched & (ev.margin >= search.MARGIN_THRESHOLD))
    bad = np.flatnonzero(~ev.switched & (ev.margin <= -search.MARGIN_THRESHOLD))
    assert ok.size >= 3 and bad.size >= 3, (ok.size, bad.size)
    return arm, ev, np.concatenate([ok[np.linspace(0, ok.size - 1, 3).astype(int)], bad[:3]])


def _agrees_with_mujoco(arm, ev, i, timestep, period, horizon):
    """Candidate i of ``ev``: verdict, switch time, peak torque and margin as MuJoCo's held runs give them."""
    k = hold_steps(period, timestep)
    n = arm.n
    ctrl = PlannedController(arm, Plan.for_arm(arm, ev.plans[i]))
    r = simulate(ctrl, duration=horizon, timestep=timestep, control_period=period)
    s = r.summary
    assert s.switched == bool(ev.switched[i]), ev.row(int(i))
    tracking = r.log.phase == 0
    np.testing.assert_allclose(np.abs(r.log.tau_cmd[tracking]).max(axis=0), ev.peak_torque[i], rtol=1e-9)
    track = TrackingOnly(ctrl)
    ts = ev.switch_time[i] if ev.switched[i] else None
    duration = search.whole_steps(ts + search.WINDOW + 0.1, timestep) if ts is not None else horizon
    log = simulate(track, duration=duration, timestep=timestep, control_period=period).log
    assert track.calls == -(-(log.t.size - 1) // k) + 1  # every k-th step's start, and the end state
    sampled = np.arange(0, log.t.size, k)  # the states the controller sees: every k-th step start
    if ts is not None:
        assert abs(s.switch_time - ts) <= 1e-9  # the same sampling instant
        assert round(ts / timestep) % k == 0
        sampled = sampled[(log.t[sampled] >= ts - 1e-9) & (log.t[sampled] <= ts + search.WINDOW + 1e-9)]
    r_min = min(box_ratio_kernel(z[:n], z[n:], ctrl.qe, np.array(ctrl.alpha), True) for z in log.z[sampled])
    assert ev.margin[i] == pytest.approx(1.0 - r_min, abs=1e-8)


@pytest.mark.parametrize("arm_name, timestep, period", CLOCKS)
def test_held_evaluator_agrees_with_mujoco_on_random_plans(arm_name, timestep, period):
    """Verdict, switch time (the same step), peak torque (the held torques are all the applied ones) as MuJoCo's
    held run; the margin is the depth along MuJoCo's held tracking-only run at the controller's sampling instants."""
    arm, ev, idx = _sample(arm_name, timestep, period)
    for i in idx:
        _agrees_with_mujoco(arm, ev, int(i), timestep, period, HORIZON)


def test_the_per_stage_c1_plan_held_at_500_hz_agrees_with_mujoco():
    """docs/double-pendulum/plan-6Nm.json on C.1 (its 6 N m clamp, never reached) at their 2 ms step, held 2 ms."""
    arm = ARMS[C1]
    plan = Plan.load(DOCS / "plan-6Nm.json", arm=arm)
    rows = [[t.p1, t.p2, t.p3, round(t.q2e / (2 * math.pi))] for t in plan.trajectories]
    ev = search.evaluate(arm, rows, horizon=10.0, timestep=0.002, control_period=0.002)
    assert ev.peak_torque.max() < 6.0
    _agrees_with_mujoco(arm, ev, 0, 0.002, 0.002, 10.0)


@pytest.mark.parametrize("name, limit", [("plan-6Nm-held.json", 6.0), ("plan-lowest-torque-held.json", 3.0)])
def test_the_held_c1_plans_swing_up_and_balance_at_500_hz(name, limit):
    """The committed plans of the held search on C.1: at their 2 ms step with the torque held 2 ms they switch
    within their torque limit and balance for their 10 s; the evaluator agrees with MuJoCo on them."""
    arm = ARMS[C1]
    plan = Plan.load(DOCS / name, arm=arm)
    rows = [[t.p1, t.p2, t.p3, round(t.q2e / (2 * math.pi))] for t in plan.trajectories]
    ev = search.evaluate(arm, rows, horizon=10.0, timestep=0.002, control_period=0.002)
    assert ev.switched[0] and ev.margin[0] >= search.MARGIN_THRESHOLD and ev.peak_torque.max() <= limit
    _agrees_with_mujoco(arm, ev, 0, 0.002, 0.002, 10.0)
    s = simulate(PlannedController(arm, plan), duration=10.0, timestep=0.002, control_period=0.002).summary
    assert s.switched and s.balanced and max(s.peak_torque) <= limit


def _python_held_loop(arm, plan, *, timestep, k, horizon):
    """The reference: classic RK4 (MuJoCo's table) of the n-link model, the controller called at the start of every
    k-th step and its torque held over the k steps; stops at the switch. Returns (switch time or None, peak torque
    up to the switch, the law's calls, steps)."""
    ctrl = PlannedController(arm, plan)
    calls = [0]

    def law(t, z):
        calls[0] += 1
        return ctrl(t, z)

    z, t, tau, peak = hanging_state(arm), 0.0, None, np.zeros(len(arm.active))
    h = timestep
    for i in range(int(round(horizon / h))):
        if i % k == 0:
            tau, phase = law(t, z.copy())
            if phase:
                return t, peak, calls[0], i
            peak = np.maximum(peak, np.abs(tau))
        f1 = dynamics.state_derivative(arm, z, tau)
        f2 = dynamics.state_derivative(arm, z + 0.5 * h * f1, tau)
        f3 = dynamics.state_derivative(arm, z + 0.5 * h * f2, tau)
        f4 = dynamics.state_derivative(arm, z + h * f3, tau)
        z = z + h * (f1 / 6 + f2 / 3 + f3 / 3 + f4 / 6)
        t += h
    return None, peak, calls[0], int(round(horizon / h))


@pytest.mark.parametrize("arm_name, timestep, k", [(C1, 0.002, 1), (C1, 0.001, 2), ("paper", 0.001, 3)])
def test_hold_calls_the_law_once_per_k_steps(arm_name, timestep, k):
    """The evaluator's held closed loop is the Python loop that calls the law once per k steps (counted): the same
    switch time and peak torque; a different hold gives a different run."""
    arm, ev, idx = _sample(arm_name, timestep, k * timestep)
    i = int(idx[1])  # a plan that switches
    plan = Plan.for_arm(arm, ev.plans[i])
    ts, peak, calls, steps = _python_held_loop(arm, plan, timestep=timestep, k=k, horizon=HORIZON)
    assert calls == steps // k + 1  # once per k steps, then once more at the switch
    assert ts == pytest.approx(ev.switch_time[i], abs=1e-9)
    np.testing.assert_allclose(peak, ev.peak_torque[i], rtol=1e-7)
    other = search.evaluate(arm, ev.plans[i], horizon=HORIZON, timestep=timestep, control_period=(k + 1) * timestep)
    assert not (other.switched[0] and abs(other.switch_time[0] - ts) < 1e-9 and
                np.allclose(other.peak_torque[0], peak, rtol=1e-7))


def test_hold_steps_is_the_runner_s_rule():
    """The search's period -> whole steps is simulate's: the same numbers, the same refusals."""
    for period, h in [(0.002, 0.002), (0.004, 0.002), (0.002, 0.001), (0.01, 0.001), (3e-3, 1e-3)]:
        assert hold_steps(period, h) == control_steps_of(period, h)
    assert hold_steps(None, 1e-3) == 0 and control_steps_of(None, 1e-3) is None
    for period, h in [(0.003, 0.002), (0.001, 0.002), (0.0, 0.001), (-0.002, 0.002)]:
        with pytest.raises(ParameterError) as ours:
            hold_steps(period, h)
        with pytest.raises(ParameterError) as theirs:
            control_steps_of(period, h)
        assert str(ours.value) == str(theirs.value)


def test_verify_runs_mujoco_with_the_search_s_clock():
    """verify on a held clock: MuJoCo's runs are held too (the verdicts agree above the threshold), and the report
    records the clock."""
    rep = search.verify(C1, 4, seed=1, horizon=4.0, pool=1000, timestep=0.002, control_period=0.002)
    assert rep["timestep"] == 0.002 and rep["control_period"] == 0.002
    unclamped_rows = [row for row in rep["rows"] if max(row["peak_torque"]) <= 6.0 and not row["mujoco_diverged"]]
    assert unclamped_rows
    for row in unclamped_rows:  # the held torques up to the switch are MuJoCo's commands (a per-stage run's differ)
        np.testing.assert_allclose(row["mujoco_peak_torque"], row["peak_torque"], rtol=1e-9)
        if abs(row["margin"]) >= search.MARGIN_THRESHOLD:
            assert row["agrees"], row


def test_optimize_cli_records_the_clock_and_refuses_a_bad_one(tmp_path, capsys):
    assert main(["search", "optimize", "--arm", "three-link-passive-first", "--budget", "100", "--max-torque", "1000",
                 "--timestep", "0.002", "--control-period", "0.004", "--out-dir", str(tmp_path), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["timestep"] == 0.002 and rep["control_period"] == 0.004 and rep["evaluated"] == 100
    for argv in (["--timestep", "0.002", "--control-period", "0.003"], ["--timestep", "-1"]):
        out = str(tmp_path / "x")
        assert main(["search", "optimize", "--arm", C1, "--budget", "100", *argv, "--out-dir", out]) == 2
        assert not (tmp_path / "x").exists()
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and ("control_period" in err or "timestep" in err), err
