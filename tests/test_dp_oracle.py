"""Our benchmark path against the double_pendulum project's own simulator (their protocol, ``--unscaled``).

The reference is ``tests/dp_oracle.py``: their ``Simulator``, ``DoublePendulumPlant``, pulses and benchmark settings
ported to plain numpy (dfki-ric-underactuated-lab/double_pendulum at commit 1e8544e), fed the same random numbers:
a ``numpy.random.Generator`` from ``SeedSequence(case.seed)`` for their simulator's draws and another from the same
seed for the pulse profile, as :func:`acrobot_mj.studies.robustness.runs.disturbed_run` seeds its
:class:`~acrobot_mj.sim.disturb.Disturbed` and :func:`~acrobot_mj.sim.disturb.their_pulses`. Our side is MuJoCo
(RK4 at 2 ms, the controller held over each step, their draws, Ir as generalized forces, their friction law).

States: ours q1 = theirs - pi (mod 2 pi); our hanging start is q1 = pi, theirs 0, so a run from hanging compares
``z - (pi, 0, 0, 0)`` with theirs and a run near the top ``z + (pi, 0, 0, 0)``.
"""

import math

import mujoco
import numpy as np
import pytest

import dp_oracle as dp
from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.arm.description import Arm
from acrobot_mj.arm.model import Handles, load
from acrobot_mj.sim.disturb import MotorInertia
from acrobot_mj.sim.disturb import JointFriction, their_pulses
from acrobot_mj.studies.robustness.cases import Case, cases, model_variation
from acrobot_mj.studies.robustness.runs import TIMESTEP, disturbed_run, run_case
from acrobot_mj.studies.robustness.setup import GEAR_RATIO, Setup
from acrobot_mj.studies.spec import build

SETUP = Setup.of("double-pendulum-c1", unscaled=True)
ARM = ARMS["double-pendulum-c1"]
#: our model variables -> theirs
THEIR_NAME = {"Ir": "Ir", "m1l1": "m1r1", "J1": "I1", "m2l2": "m2r2", "m2": "m2", "J2": "I2", "b1": "b1",
              "c1": "cf1", "b2": "b2", "c2": "cf2"}
UP = np.array([math.pi, 0.0, 0.0, 0.0])


def _case(category, level=0, variable="", rep=0):
    if category == "nominal":
        return Case("nominal", "", 0, 0.0, 0, ())
    return next(c for c in cases(category, setup=SETUP)
                if c.level == level and c.rep == rep and c.variable == variable)


#: one case of every disturbance kind: nominal, each model variable at a level off nominal (b, cf signed: their
#: negative levels), velocity noise, torque noise, torque response, delay (9 steps), pulses
KINDS = ([_case("nominal")] + [_case("model", 3, v) for v in SETUP.model_variables]
         + [_case("velocity_noise", 12), _case("torque_noise", 12), _case("torque_response", 3), _case("delay", 9),
            _case("perturbation", 0)])


def _id(case):
    return case.variable or case.category


def their_args(case):
    """``(variable, value)`` of their benchmark for one of our cases (their names and their level values)."""
    if case.category == "model":
        variable = THEIR_NAME[case.variable]
        return variable, dp.their_levels(variable)[case.level]
    if case.category in ("nominal", "perturbation"):
        return None, None
    value = dp.their_levels(case.category)[case.level]
    assert value == case.value  # our levels are theirs
    return None, value


def oracle_run(controller, case, x0, duration):
    """Their benchmark's run of ``case`` in the port, with the random numbers our run draws."""
    variable, value = their_args(case)
    seed = np.random.SeedSequence(case.seed) if case.seed else None
    return dp.benchmark_run(controller, case.category, value, variable=variable,
                            noise_rng=np.random.default_rng(seed), pulse_rng=np.random.default_rng(seed), x0=x0,
                            t_final=duration)


class TheirsAsOurs:
    """Their controller (``get_control_output(x, t)``) in our interface, for our states near the top
    (x = z + (pi, 0, 0, 0))."""

    def __init__(self, controller):
        self.controller = controller

    def reset(self):
        self.controller.reset()

    def __call__(self, t, z):
        return float(self.controller.get_control_output(np.asarray(z) + UP, t)[1]), 0


@pytest.fixture(scope="module")
def lqr():
    """Their LQR with the costs of their C.1 leaderboard entries (con_ilqr_riccati_lqr.py), failure value 0."""
    return dp.LQRController(Q=np.diag((0.97, 0.93, 0.39, 0.26)), R=np.diag((0.11, 0.11)), failure_value=0.0,
                            cost_to_go_cut=1000.0)


@pytest.fixture(scope="module")
def spong():
    return build("spong:6", arm=ARM)


# --- 1. the plant ----------------------------------------------------------------------------------------------


def _mujoco_qacc(arm, z, u, *, b=(0.0, 0.0), cf=(0.0, 0.0), ir=0.0):
    """qacc [rad/s^2] of MuJoCo's model of ``arm`` with their friction law and motor inertia as our benchmark
    path applies them (JointFriction, then MotorInertia as generalized forces)."""
    model = load(arm, timestep=TIMESTEP)
    data = mujoco.MjData(model)
    h = Handles.of(model, arm)
    friction = [JointFriction(j, damping=b[j], coulomb=cf[j]) for j in (0, 1)]
    inertia = MotorInertia(ir, GEAR_RATIO)
    out = np.empty((len(z), 2))
    for i, zi in enumerate(z):
        data.ctrl[h.actuators] = u[i]
        data.qfrc_applied[:] = 0.0
        h.set_state(model, data, zi)
        data.qfrc_applied[h.dof] = np.sum([f(0.0, zi) for f in friction], axis=0)
        data.qfrc_applied[h.dof] += inertia(model, data, h.dof)
        mujoco.mj_forward(model, data)
        out[i] = data.qacc[h.dof]
    return out


PLANTS = [("nominal", None), ("losses", None)] + [(v, f) for v in ("m1l1", "J1", "m2l2", "m2", "J2")
                                                   for f in (0.75, 1.25)]


@pytest.mark.parametrize("name, factor", PLANTS, ids=[f"{n}-{f}" if f else n for n, f in PLANTS])
def test_their_plant_matches_mujoco_at_random_states(name, factor):
    """Their forward_dynamics (np.linalg.inv of their mass matrix) against MuJoCo's qacc of the arm our benchmark
    simulates, at 100 random states and torques: to 1e-12 relative."""
    rng = np.random.default_rng(7)
    n = 100
    x = np.column_stack([rng.uniform(-2 * math.pi, 2 * math.pi, (n, 2)), rng.uniform(-12.0, 12.0, (n, 2))])
    u = rng.uniform(-5.9, 5.9, n)  # inside the 6 N m ctrlrange
    kw = {}
    if name == "nominal":
        arm, plant = ARM, dp.model_plant()
    elif name == "losses":  # motor inertia, damping and Coulomb friction of their identified model, signed
        kw = {"b": (0.001, -0.05), "cf": (0.16, -0.12), "ir": 6.287203962819607e-05}
        arm = ARM
        plant = dp.DoublePendulumPlant(mass=dp.MPAR["m"], length=dp.MPAR["l"], com=dp.MPAR["r"], damping=kw["b"],
                                       gravity=dp.MPAR["g"], coulomb_fric=kw["cf"], inertia=dp.MPAR["I"],
                                       motor_inertia=kw["ir"], torque_limit=dp.MPAR["tl"])
        assert plant.Ir > 0 and plant.gr == 6
    else:  # a model-category arm: our equivalent arm beside their plant with the same factor
        params = model_variation(name, factor, SETUP.params)[0]
        arm = Arm.from_params(params, joints=ARM.joints)
        var = THEIR_NAME[name]
        nominal = {"m1r1": dp.MPAR["m"][0] * dp.MPAR["r"][0], "I1": dp.MPAR["I"][0],
                   "m2r2": dp.MPAR["m"][1] * dp.MPAR["r"][1], "m2": dp.MPAR["m"][1], "I2": dp.MPAR["I"][1]}[var]
        plant = dp.model_plant(var, factor * nominal)
    theirs = np.array([plant.forward_dynamics(xi, np.array([0.0, ui])) for xi, ui in zip(x, u)])
    ours = _mujoco_qacc(arm, x - UP, u, **kw)
    err = np.abs(ours - theirs).max(axis=1) / np.abs(theirs).max(axis=1)
    assert err.max() < 1e-12


# --- 2. trajectories -------------------------------------------------------------------------------------------

LQR_START = (math.pi - 0.1, 0.15, 0.0, 0.0)  # theirs; ours LQR_START - UP


@pytest.mark.parametrize("case", KINDS, ids=_id)
def test_their_lqr_runs_the_same_trajectory_in_both(case, lqr):
    """Their LQR from near the top: the same states (and applied torques) to 1e-9 over the whole run, 0.5 s, 7 s
    with the pulses (the shortest profile their draw allows). The closed loop is stable: measured, the states
    differ by 7.1e-13 at most (delay), 1.1e-13 ... 4.6e-13 in the other kinds."""
    duration = 7.0 if case.category == "perturbation" else 0.5
    r = disturbed_run(TheirsAsOurs(lqr), case, duration=duration, setup=SETUP, initial_state=np.subtract(LQR_START, UP))
    t, x, u = oracle_run(lqr, case, LQR_START, duration)
    # their loop `while t < tf` with t += dt runs round(duration / dt) steps at 0.5 s and 10 s, one more at 7 s
    # (t = 6.999999999999...); the same times on the steps both take
    n = len(r.log.t)
    assert len(t) == n + (case.category == "perturbation") and np.array_equal(r.log.t, t[:n])
    t, x, u = t[:n], x[:n], u[:n - 1]
    assert np.abs(r.log.z + UP - x).max() < 1e-9
    pulse = 0.0
    if case.category == "perturbation":  # their index int(t / dt) of the accumulated t: often the step's - 1
        values = their_pulses(np.random.default_rng(np.random.SeedSequence(case.seed)), t_max=duration,
                              timestep=TIMESTEP).values[1]
        pulse = values[(t[:-1] / TIMESTEP).astype(int)]
        assert np.abs(pulse).max() > 0.5
    assert np.abs(r.log.tau[:-1, 0] - (u[:, 1] - pulse)).max() < 1e-9  # their record has the pulse added


# Spong's swing-up at their 2 ms zero-order hold: where its torque is not saturated the sampled loop has a
# period-2 mode that grows by a factor of about 2.4 per step (the torque alternates +-6 N m in the first swings),
# so rounding differences of 1e-16 between MuJoCo's sums and numpy's reach 1e-9 within about 0.15 s. Measured
# (near-hanging start, 2 s, our path vs the port): the first step where they differ by more than 1e-9 is 77
# (nominal), 56-69 (b2, c2, m2), 207-811 (J2, delay, m1l1, c1) and never for Ir, J1, m2l2, b1, the noises and the
# torque response; the port against itself with q1(0) moved by 1 ulp: step 75 (nominal), 51-77 (b2, c2, m2), 782
# (m1l1); with every stage's qdd scaled by (1 + 2.2e-16): step 203 (J2) and 811 (c1), as ours. Hence 1e-9 up to
# 0.1 s. Nominal, once balancing (from about 0.85 s) the loop is stable: over the full 10 s ours and theirs differ
# by 3.3e-8 at most, the port and its 1-ulp twin by 3.0e-9.
SPONG_START = (-0.05, 0.0, 0.0, 0.0)  # theirs, 0.05 rad from hanging; ours SPONG_START + UP
SPONG_EXACT = 0.1  # s


@pytest.mark.parametrize("case", [c for c in KINDS if c.category != "perturbation"], ids=_id)
def test_spong_from_hanging_runs_the_same_trajectory_until_rounding_is_amplified(case, spong):
    """spong:6 from 0.05 rad off hanging: the same states to 1e-9 over the first 0.1 s (the comment above); the
    nominal case also over the full 10 s run, to 1e-6, with the same success. (Their pulses start after 1 s:
    their LQR above compares them at 1e-9, the success tests below with spong:6.)"""
    duration = dp.T_FINAL if case.category == "nominal" else SPONG_EXACT
    r = disturbed_run(spong, case, duration=duration, setup=SETUP, initial_state=np.add(SPONG_START, UP))
    t, x, _ = oracle_run(dp.FromOurs(spong, math.pi), case, SPONG_START, duration)
    assert np.array_equal(r.log.t, t)
    ours = r.log.z - UP
    exact = t <= SPONG_EXACT + 1e-12
    assert np.abs(ours[exact] - x[exact]).max() < 1e-9
    if duration == dp.T_FINAL:
        assert np.abs(ours - x).max() < 1e-6
        assert dp.check_goal_success(ours) == dp.check_goal_success(x)


# --- 3. the same success ---------------------------------------------------------------------------------------

#: two cases of the model and the velocity-noise category, one of each other (their LQR compares the pulses
#: exactly); successes and failures. From exactly hanging the
#: swing-up is started by rounding (sin(pi) != 0 in the controller's model and MuJoCo's, their plant's sin(0) = 0),
#: so the trajectories differ at O(1) and only outcomes that rounding does not decide can agree: for each case here
#: the port gives the same success from four starts 1e-16 apart (measured). In a sweep of 58 cases (each model
#: variable at levels 0, 10, 20, levels 2, 6, ..., 18 of the others, 8 pulse profiles) ours and theirs agreed on 56;
#: the two others (model J2 at 1.25, pulse profile 7) are decided by rounding: the port itself succeeds or fails
#: from starts 1e-16 apart.
SUCCESS_SAMPLE = [_case("model", 0, "m2"), _case("model", 20, "c1"), _case("velocity_noise", 6, rep=1),
                  _case("velocity_noise", 14), _case("torque_noise", 10, rep=2), _case("torque_response", 2),
                  _case("delay", 15), _case("perturbation", 1)]


@pytest.mark.parametrize("case", SUCCESS_SAMPLE, ids=lambda c: f"{_id(c)}-{c.level}-{c.rep}")
def test_run_case_succeeds_where_their_benchmark_does(case, spong):
    """spong:6 in the benchmark (from exactly hanging, 10 s): ``run_case``'s success is their criterion
    (``check_only_final_state``, eps (0.35, 0.35, 1, 1), wrap_angles_top) on their simulator's run."""
    _, x, _ = oracle_run(dp.FromOurs(spong, math.pi), case, dp.X0, dp.T_FINAL)
    assert run_case(spong, case, setup=SETUP)[0] == dp.check_goal_success(x)


# --- 4. the pulses ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("profile", [0, 7])
def test_their_pulses_are_their_perturbation_array_on_the_elbow(profile):
    """Our pulses of a profile are their draw from the same Generator (centres, widths, amplitudes exactly) and
    their array's elbow row; its shoulder row, which their plant's B = diag(0, 1) drops, is zero in ours."""
    seed = np.random.SeedSequence(_case("perturbation", profile).seed)
    ours = their_pulses(np.random.default_rng(seed), t_max=dp.T_FINAL, timestep=dp.DT)
    array, mu, sigma, amplitude = dp.get_random_gauss_perturbation_array(
        np.random.default_rng(seed), dp.T_FINAL, dp.DT, 3, 1.0, [0.05, 0.1], [0.5, 5.0])
    assert array.shape == ours.values.shape == (2, 5000)
    np.testing.assert_array_equal(ours.centres, mu)
    np.testing.assert_array_equal(ours.widths, sigma)
    np.testing.assert_array_equal(ours.amplitudes, amplitude)
    np.testing.assert_array_equal(ours.values[1], array[1])
    # their array has shoulder pulses too, which their input matrix B = diag(0, 1) drops: ours are zero
    assert np.abs(array[0]).max() > 0.5 and np.all(ours.values[0] == 0.0)
    np.testing.assert_array_equal(dp.model_plant().B, [[0, 0], [0, 1]])


# --- 5. their simulator's score v2 of the committed runs ----------------------------------------------------------


def test_the_committed_score_of_the_held_plan_is_their_simulators():
    """`acrobot-mj score` (docs/double-pendulum/score.json) gives the paper's method with the held plan the score
    v2 that the port of their simulator gives it, to 1e-9 (their criteria on the port's rows). The other
    deterministic rows agree alike (robust, robust2: measured to 1e-9); spong:6's differs in the third digit
    (0.2156 here, 0.2171 there): from the hanging start (q1 = pi here, 0 there) its +-6 N m chatter amplifies the
    rounding of the angle's representation, the swing-up at 1.296 s here and 1.262 s there."""
    import json
    from pathlib import Path

    from acrobot_mj.arm.paper_model import tip_position
    from acrobot_mj.studies import leaderboard as lb

    root = Path(__file__).resolve().parents[1]
    spec = "plan:docs/double-pendulum/plan-6Nm-held.json"
    committed = json.loads((root / "docs" / "double-pendulum" / "score.json").read_text())["controllers"][spec]
    c = build("plan:" + str(root / "docs" / "double-pendulum" / "plan-6Nm-held.json"), arm=ARM)
    t, x, u = dp.benchmark_run(dp.FromOurs(c, q1_offset=math.pi), "nominal")
    t, z = t[:-1], x[:-1].copy()  # their saved rows: the N states of the N torques
    z[:, 0] += math.pi
    params = SETUP.params
    crit = lb.criteria(t, z[:, :2], z[:, 2:], u, tip_height=tip_position(z[:, :2], params)[:, 1],
                       threshold=lb.SWINGUP_HEIGHT * (params.L1 + params.L2))
    assert crit.success and lb.score_v2(crit) == pytest.approx(committed["score"], abs=1e-9)
    assert crit.swingup_time == pytest.approx(committed["criteria"]["swingup_time"], abs=1e-9)
