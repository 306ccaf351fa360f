"""Each metric against a hand-computed case."""

import math

import numpy as np
import pytest

from acrobot_mj.studies import metrics
from acrobot_mj.sim.logfile import log_columns
from acrobot_mj.sim.runner import SimLog


def make_log(t, z, tau):
    t = np.asarray(t, dtype=float)
    return SimLog(t, np.asarray(z, dtype=float), np.asarray(tau, dtype=float)[:, None], np.zeros(len(t), dtype=int),
                  np.full((len(t), 1, 3), np.nan), ("only",), log_columns(2, (1,), commanded=False))


# four samples, steps of 0.5 s and 1.0 s and 0.5 s
T = [0.0, 0.5, 1.5, 2.0]
Z = [[math.pi, 0.0, 1.0, 2.0], [3.0, 0.5, -1.0, 0.0], [0.1, -2 * math.pi + 0.2, 0.0, 3.0], [0.01, 0.02, 0.05, 0.0]]
TAU = [2.0, -4.0, 1.0, 100.0]  # the last torque is never applied over a step


def test_peak_torque():
    assert metrics.peak_torque(make_log(T, Z, TAU)) == 100.0


def test_integrated_torque():
    assert metrics.integrated_torque(make_log(T, Z, TAU)) == pytest.approx(2 * 0.5 + 4 * 1.0 + 1 * 0.5)


def test_torque_cost():
    assert metrics.torque_cost(make_log(T, Z, TAU)) == pytest.approx(4 * 0.5 + 16 * 1.0 + 1 * 0.5)


def test_mechanical_work():
    # |dq2 * tau|: |0.5 * 2| + |(-2 pi + 0.2 - 0.5) * -4| + |(0.02 - (-2 pi + 0.2)) * 1|
    expected = 1.0 + abs((-2 * math.pi - 0.3) * 4) + abs(0.02 + 2 * math.pi - 0.2)
    assert metrics.mechanical_work(make_log(T, Z, TAU)) == pytest.approx(expected)


def test_torque_smoothness_is_population_std_of_the_steps():
    d = np.array([-6.0, 5.0, 99.0])
    assert metrics.torque_smoothness(make_log(T, Z, TAU)) == pytest.approx(math.sqrt(np.mean((d - d.mean()) ** 2)))


def test_velocity_cost():
    expected = (1 + 4) * 0.5 + (1 + 0) * 1.0 + (0 + 9) * 0.5
    assert metrics.velocity_cost(make_log(T, Z, TAU)) == pytest.approx(expected)


def test_time_to_box_uses_the_wrapped_state_and_must_stay():
    log = make_log(T, Z, TAU)
    assert metrics.time_to_box(log) == 2.0  # only the last sample is inside
    z = np.array(Z)
    z[2] = [4 * math.pi + 0.01, -2 * math.pi - 0.01, 0.05, -0.05]  # inside, around (4 pi, -2 pi)
    assert metrics.time_to_box(make_log(T, z, TAU)) == 1.5
    z[3] = [0.2, 0, 0, 0]
    assert metrics.time_to_box(make_log(T, z, TAU)) is None


def test_dp_swingup_time_and_success_follow_the_double_pendulum_scan():
    up, down = [0.0, 0.0, 0.0, 0.0], [math.pi, 0.0, 0.0, 0.0]
    t = [0.0, 1.0, 2.0, 3.0, 4.0]
    # up from sample 2 on: swing-up time t_2 = 2.0, success
    assert metrics.dp_swingup_time(make_log(t, [down, down, up, up, up], [0] * 5)) == 2.0
    # the last sample is never tested: down at the end still counts from t_2 if sample N-2 is up
    log = make_log(t, [down, down, up, up, down], [0] * 5)
    assert metrics.dp_swingup_time(log) == 2.0 and metrics.dp_score(log)["success"]
    # never up at N-2: failure, the time is the last time
    log = make_log(t, [up, up, up, down, up], [0] * 5)
    assert metrics.dp_swingup_time(log) == 4.0 and metrics.dp_score(log) == pytest.approx(
        {"score": 0.0, "success": False, **{k: v for k, v in metrics.dp_score(log).items() if k.startswith("dp_")}})
    # the tip must be above 0.9 (L1 + L2) = 2.7 m: q1 = 0.3 rad gives 3 cos 0.3 = 2.866 (up), 0.5 gives 2.633
    assert metrics.dp_swingup_time(make_log(t, [down, down, [0.3, 0, 0, 0], [0.3, 0, 0, 0], up], [0] * 5)) == 2.0
    assert metrics.dp_swingup_time(make_log(t, [down, down, [0.5, 0, 0, 0], up, up], [0] * 5)) == 3.0


def test_dp_score_formula():
    t = np.linspace(0, 10, 11)
    z = np.zeros((11, 4))
    z[:3, 0] = math.pi  # up from t = 3 s
    z[:, 3] = 0.1
    z[:, 1] = np.linspace(0, 0.1, 11)
    tau = np.full(11, 2.0)
    log = make_log(t, z, tau)
    c = {"swingup_time": 3.0, "energy": 2.0 * 0.1, "tau_cost": 4.0 * 10, "tau_smoothness": 0.0,
         "velocity_cost": 0.01 * 10}
    n = metrics.DP_NORMALISERS
    expected = 1 - sum(math.tanh(math.pi * c[k] / n[k]) for k in n) / 5
    out = metrics.dp_score(log)
    assert out["success"] and out["score"] == pytest.approx(expected)
    assert out["dp_energy"] == pytest.approx(0.2) and out["dp_tau_cost"] == pytest.approx(40.0)


def test_all_metrics_keys():
    m = metrics.all_metrics(make_log(T, Z, TAU))
    assert set(m) == {"time_to_box", "peak_torque", "integrated_torque", "torque_cost", "mechanical_work",
                      "torque_smoothness", "velocity_cost", "dp_score_v2", "dp_success", "dp_swingup_time"}
