"""Trajectory optimization of a swing-up (acrobot_mj.controllers.trajopt, ``acrobot-mj plan``): the collocation
Jacobian against finite differences, a solved plan against scipy's solve_ivp of its own torques, its bounds and
end conditions, the plan file, bad input, and the four-link arm swung up in MuJoCo by its plan."""

import json

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from acrobot_mj.arm import ARMS, dynamics
from acrobot_mj.arm.description import Arm, Link
from acrobot_mj.controllers import trajectory_plan, trajopt
from acrobot_mj.controllers.planned import hanging_state
from acrobot_mj.errors import ParameterError
from acrobot_mj.sim.result import BALANCE_TOL

PAPER_SETTINGS = trajopt.Settings(nodes=40, time_limit=120)


@pytest.fixture(scope="module")
def paper_plan():
    return trajopt.plan_swingup(ARMS["paper"], PAPER_SETTINGS)


def _random_arm(rng, n):
    joints = ["passive"] + [("active", "passive")[rng.integers(2)] for _ in range(n - 1)]
    joints[-1] = "active"
    return Arm(tuple(Link(mass=rng.uniform(0.5, 2), length=rng.uniform(0.5, 1.5), com=rng.uniform(0.2, 0.5),
                          inertia=rng.uniform(0.02, 0.2), joint=j, damping=rng.uniform(0, 0.1))
                     for j in joints), name=f"random {n}-link")


@pytest.mark.parametrize("n", [2, 3, 4])
def test_the_defect_jacobian_matches_central_differences(n):
    """The complex-step Jacobian, batched over even and odd nodes, equals central differences of the defects
    (every nonzero, and nothing outside the declared sparsity)."""
    rng = np.random.default_rng(n)
    tr = trajopt._Transcription(_random_arm(rng, n), 7)
    w = rng.normal(size=tr.nw)
    w[0] = 1.7
    got = trajopt.casadi.DM(tr.sparsity, tr.jacobian_values(w)).full()
    ref = np.empty_like(got)
    for i in range(tr.nw):
        e = np.zeros(tr.nw)
        e[i] = 1e-6
        ref[:, i] = (tr.defects(*tr.split(w + e)) - tr.defects(*tr.split(w - e))).ravel() / 2e-6
    assert np.abs(got - ref).max() < 1e-6 * max(1.0, np.abs(ref).max())


def test_the_defects_vanish_on_an_exact_trajectory_to_fourth_order():
    """Hermite-Simpson on a solve_ivp trajectory under a constant torque: the defects fall ~16x per halving of h."""
    arm = ARMS["paper"]
    sol = solve_ivp(lambda t, z: dynamics.state_derivative(arm, z, 3.0), (0, 1), [2.5, 0.3, 0, 0], dense_output=True,
                    method="DOP853", rtol=1e-12, atol=1e-12)
    worst = []
    for N in (10, 20):
        tr = trajopt._Transcription(arm, N)
        z = sol.sol(np.linspace(0, 1, 2 * N + 1)).T
        pts = np.concatenate([z, np.full((2 * N + 1, 1), 3.0)], axis=1)
        worst.append(np.abs(tr.defects(1.0, pts[0::2], pts[1::2])).max())
    assert worst[1] < worst[0] / 10


def test_a_plan_follows_its_own_torques_on_solve_ivp(paper_plan):
    """Each interval integrated by solve_ivp (Radau) from its planned start under the planned torques (quadratic
    through node, midpoint, node) passes near the planned midpoint and ends near the next planned node; the
    recorded defect is that error."""
    p, k = paper_plan, dynamics.terms(ARMS["paper"])
    errors = []
    for i in range(0, len(p.times) - 2, 2):
        t0, t1 = p.times[i], p.times[i + 2]
        coef = np.polyfit([t0, p.times[i + 1], t1], p.torques[i:i + 3, 0], 2)
        sol = solve_ivp(lambda t, z: dynamics.state_derivative(k, z, np.polyval(coef, t)), (t0, t1), p.states[i],
                        method="Radau", rtol=1e-10, atol=1e-10, t_eval=p.times[i + 1:i + 3])
        errors.append(np.abs(sol.y.T - p.states[i + 1:i + 3]).max())  # at the midpoint and the next node
    assert max(errors) < PAPER_SETTINGS.max_defect
    assert max(errors) == pytest.approx(p.defect, rel=0.2, abs=1e-6)


def test_a_plan_starts_hanging_ends_upright_and_keeps_its_bounds(paper_plan):
    p = paper_plan
    limits = np.array(p.settings["torque_limits"])
    np.testing.assert_allclose(p.states[0], hanging_state(p.arm), atol=1e-12)
    np.testing.assert_allclose(p.states[-1], np.zeros(4), atol=1e-9)
    assert np.all(np.abs(p.torques) <= limits + 1e-7)
    assert np.all(np.abs(p.states[:, 2:]) <= PAPER_SETTINGS.max_rate + 1e-7)
    assert limits.tolist() == [trajopt.DEFAULT_TORQUE_LIMIT]
    assert p.solver["status"] == "Solve_Succeeded" and p.times[0] == 0 and np.all(np.diff(p.times) > 0)
    assert p.settings["min_duration"] <= p.duration <= p.settings["max_duration"]


def test_the_plan_file_round_trips_and_its_loader_names_what_is_wrong(paper_plan, tmp_path):
    path = paper_plan.save(tmp_path / "p.json")
    back = trajectory_plan.TrajectoryPlan.load(path, arm=ARMS["paper"])
    for name in ("times", "states", "torques"):
        np.testing.assert_array_equal(getattr(back, name), getattr(paper_plan, name))
    assert back.arm == paper_plan.arm and back.defect == paper_plan.defect and trajectory_plan.is_trajectory_file(path)
    data = json.loads(path.read_text())
    assert data["kind"] == "trajectory" and list(tmp_path.iterdir()) == [path]
    with pytest.raises(ParameterError, match="planned for the arm"):
        trajectory_plan.TrajectoryPlan.load(path, arm=ARMS["pendubot"])
    for change, message in [({"kind": "joints"}, "not a trajectory plan"), ({"torques": [[1.0]]}, "torques"),
                            ({"times": data["times"][::-1]}, "start at 0")]:
        bad = tmp_path / "bad.json"
        bad.write_text(json.dumps({**data, **change}))
        with pytest.raises(ParameterError, match=message):
            trajectory_plan.TrajectoryPlan.load(bad)


@pytest.mark.parametrize("change, message", [({"cost": "speed"}, "cost must be one of time, effort, mix"),
                                             ({"nodes": 2}, "nodes"), ({"end_turns": (0.5, 0)}, "end_turns"),
                                             ({"torque_limit": -1.0}, "torque_limit")])
def test_bad_settings_are_refused(change, message):
    with pytest.raises(ParameterError, match=message):
        trajopt.Settings(**change)


def test_an_arm_that_cannot_swing_up_is_one_line_exit_2_and_no_file(main_cli, tmp_path):
    """0.5 N m cannot lift the paper's arm in 1 s: exit 2, one line, no plan file and no temporary file."""
    out = tmp_path / "plan.json"
    rc, stdout, stderr = main_cli("plan", "--arm", "paper", "--torque-limit", "0.5", "--duration", "1", "--nodes",
                                  "20", "--time-limit", "30", "--out", out)
    assert rc == 2 and stdout == ""
    assert len(stderr.strip().splitlines()) == 1 and "no swing-up" in stderr
    assert list(tmp_path.iterdir()) == []


def test_plan_command_bad_flags_are_one_line(main_cli, tmp_path):
    rc, _, stderr = main_cli("plan", "--cost", "fast", "--out", tmp_path / "p.json")
    assert rc == 2 and len(stderr.strip().splitlines()) == 1 and "cost must be one of" in stderr
    rc, _, stderr = main_cli("plan", "--end", "0,x", "--out", tmp_path / "p.json")
    assert rc == 2 and "--end" in stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_four_link_mixed_is_planned_and_swung_up_in_mujoco(main_cli, tmp_path):
    """The four-link arm with two passive joints: `plan` writes a plan that `simulate --controller plan:FILE`
    swings up and balances in MuJoCo (every final error within the package's balance tolerance)."""
    out = tmp_path / "four.json"
    rc, stdout, stderr = main_cli("plan", "--arm", "four-link-mixed", "--time-limit", "600", "--json", "--out", out)
    assert rc == 0, stderr
    summary = json.loads(stdout)
    assert summary["defect"] <= trajopt.Settings().max_defect
    rc, stdout, stderr = main_cli("simulate", "--arm", "four-link-mixed", "--controller", f"plan:{out}",
                                  "--duration", f"{summary['duration'] + 4:.3f}", "--json")
    assert rc == 0, stderr  # a diverged run is exit 2 (DivergenceError)
    result = json.loads(stdout)
    assert result["switched"] and result["switch_time"] == pytest.approx(summary["duration"], abs=2e-3)
    assert result["balanced"] and np.abs(result["final_error"]).max() <= BALANCE_TOL
    assert np.all(np.abs(result["peak_torque"]) <= np.array(summary["torque_limits"]) + 1e-9)


def test_plan_spec_runs_a_trajectory_plan_and_refuses_it_for_another_arm(paper_plan, tmp_path, main_cli):
    """``plan:FILE.json`` of the trajectory kind is a TrajectoryTVLQR that swings the paper's arm up in MuJoCo and
    balances it; the same file for the Pendubot is one line, exit 2."""
    from acrobot_mj.controllers.tracking import TrajectoryTVLQR
    from acrobot_mj.sim.runner import simulate
    from acrobot_mj.studies.spec import build

    path = paper_plan.save(tmp_path / "paper.json")
    controller = build(f"plan:{path}", arm=ARMS["paper"])
    assert isinstance(controller, TrajectoryTVLQR)
    result = simulate(controller, ARMS["paper"], duration=round(paper_plan.duration + 2.0, 3))
    assert result.summary.balanced and abs(result.summary.switch_time - paper_plan.duration) < 2e-3
    rc, _, stderr = main_cli("simulate", "--arm", "pendubot", "--controller", f"plan:{path}")
    assert rc == 2 and len(stderr.strip().splitlines()) == 1 and "planned for the arm" in stderr


_WITHOUT_CASADI = ("import sys; sys.modules['casadi'] = None; from acrobot_mj.cli import main; "
                   "sys.exit(main(sys.argv[1:]))")


def test_without_casadi_plan_is_one_line_exit_2_and_plan_files_still_run(paper_plan, tmp_path):
    """CasADi is the optional extra "plan": without it ``plan`` says how to install it (one line, exit 2, no file),
    and a plan file still runs (its controller needs no CasADi)."""
    import subprocess
    import sys

    out = tmp_path / "p.json"
    r = subprocess.run([sys.executable, "-c", _WITHOUT_CASADI, "plan", "--out", str(out)], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 2 and not out.exists()
    assert len(r.stderr.strip().splitlines()) == 1 and "pip install 'acrobot-mj[plan]'" in r.stderr
    saved = tmp_path / "saved.json"
    paper_plan.save(saved)
    r = subprocess.run([sys.executable, "-c", _WITHOUT_CASADI, "simulate", "--controller", f"plan:{saved}",
                        "--duration", "0.01", "--json"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr


def test_the_committed_double_pendulum_plan_is_the_commands(main_cli, tmp_path):
    """docs/double-pendulum/plan-trajopt.json (the planner's entry on the double_pendulum leaderboards) is what
    `acrobot-mj plan --arm double-pendulum-c1 --cost effort --duration 2.2` writes: the same plan to 1e-9."""
    from pathlib import Path

    committed = Path(__file__).resolve().parents[1] / "docs" / "double-pendulum" / "plan-trajopt.json"
    out = tmp_path / "c1.json"
    rc, _, stderr = main_cli("plan", "--arm", "double-pendulum-c1", "--cost", "effort", "--duration", "2.2", "--out",
                             str(out))
    assert rc == 0, stderr
    a, b = json.loads(committed.read_text()), json.loads(out.read_text())
    assert a["arm"] == b["arm"] and a["settings"] == b["settings"] and a["cost"] == b["cost"] == "effort"
    for key in ("times", "states", "torques"):
        np.testing.assert_allclose(np.array(a[key]), np.array(b[key]), rtol=0, atol=1e-9)
