"""Metrics of a closed-loop run, as the field measures swing-up controllers.

Every metric takes a :class:`~acrobot_mj.sim.runner.SimLog` (samples k = 0..N-1 at times t_k; tau_k is the torque
applied from t_k on; only the elbow is actuated) and is defined in its docstring. The double_pendulum benchmark's
score follows dfki-ric-underactuated-lab/double_pendulum ``src/python/double_pendulum/analysis/leaderboard.py``
(``leaderboard_scores``, score version "v2", and ``get_swingup_time`` with method "height"), with the acrobot
v2 leaderboard's weights and normalisers (``leaderboard/acrobot/simulation_v2/create_leaderboard.py``
and ``real_ai_gym_leaderboard: leaderboards/acrobot_simulation_performance_leaderboard_v2.md``); see
``docs/research/baselines.md``.
"""

from __future__ import annotations

import math

import numpy as np

from acrobot_mj.arm import paper_model
from acrobot_mj.controllers.paper import PAPER_ALPHA
from acrobot_mj.arm.params import PAPER, AcrobotParams
from acrobot_mj.sim.runner import final_error

__all__ = [
    "settle_time",
    "time_to_box",
    "peak_torque",
    "integrated_torque",
    "torque_cost",
    "mechanical_work",
    "torque_smoothness",
    "velocity_cost",
    "dp_swingup_time",
    "dp_score",
    "DP_NORMALISERS",
    "all_metrics",
]

#: double_pendulum performance leaderboard v2: normalisers of the five metrics with weight 1
DP_NORMALISERS = {"swingup_time": 20.0, "energy": 60.0, "tau_cost": 20.0, "tau_smoothness": 0.1,
                  "velocity_cost": 400.0}
#: double_pendulum's "up" threshold: the tip above this fraction of L1 + L2
DP_HEIGHT = 0.9


def settle_time(t, values, targets, tols) -> float | None:
    """First time ``t_k`` from which every ``|values[k:, i] - targets[i]| <= tols[i]`` holds to the end, or None.

    ``t``: times [s], shape (n,); ``values``: shape (n, m); ``targets``, ``tols``: shape (m,).
    """
    ok = np.all(np.abs(np.asarray(values) - np.asarray(targets)) <= np.asarray(tols), axis=1)
    if not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return float(t[0] if bad.size == 0 else t[bad[-1] + 1])


def time_to_box(log, alpha=PAPER_ALPHA) -> float | None:
    """First time t_k [s] from which the state stays inside the switching box (13) until the end of the run.

    The box is taken around the nearest upright equilibrium (angles wrapped to [-pi, pi), half-widths
    ``alpha`` = (0.05 rad, 0.05 rad, 0.1 rad/s, 0.1 rad/s) by default). None if the run does not end inside.
    """
    return settle_time(log.t, final_error(log.z), np.zeros(4), alpha)


def elbow_torque(log) -> np.ndarray:
    """The applied torque of the Acrobot's one motor (the elbow) [N m], shape (T,): ``log.tau[:, 0]``."""
    return log.tau[:, 0]


def peak_torque(log) -> float:
    """``max_k |tau_k|`` [N m]."""
    return float(np.max(np.abs(log.tau)))


def integrated_torque(log) -> float:
    """``sum_k |tau_k| (t_{k+1} - t_k)`` [N m s] (the torque held over each step; the last sample has no step)."""
    return float(np.sum(np.abs(elbow_torque(log)[:-1]) * np.diff(log.t)))


def torque_cost(log) -> float:
    """``sum_k tau_k^2 (t_{k+1} - t_k)`` [N^2 m^2 s] (double_pendulum's ``get_torque_cost`` with R = 1)."""
    return float(np.sum(elbow_torque(log)[:-1] ** 2 * np.diff(log.t)))


def mechanical_work(log) -> float:
    """``sum_k |(q2_{k+1} - q2_k) tau_k|`` [J]: the work of the elbow motor counted unsigned (double_pendulum's
    ``get_energy``; the shoulder has no torque)."""
    return float(np.sum(np.abs(np.diff(log.z[:, 1]) * elbow_torque(log)[:-1])))


def torque_smoothness(log) -> float:
    """Population standard deviation of ``tau_{k+1} - tau_k`` [N m] (double_pendulum's ``get_tau_smoothness``)."""
    return float(np.std(np.diff(elbow_torque(log))))


def velocity_cost(log) -> float:
    """``sum_k (q1dot_k^2 + q2dot_k^2)(t_{k+1} - t_k)`` [rad^2/s] (double_pendulum's ``get_velocity_cost``, Q = 1)."""
    return float(np.sum((log.z[:-1, 2] ** 2 + log.z[:-1, 3] ** 2) * np.diff(log.t)))


def dp_swingup_time(log, params: AcrobotParams = PAPER) -> float:
    """double_pendulum's swing-up time (method "height", has_to_stay): the start of the final stretch in which the
    tip is above ``0.9 (L1 + L2)``, as its ``get_swingup_time`` scans it (from sample N-2 backwards; the last sample
    is not tested). Equals the run's last time t_{N-1} when that stretch does not exist (failure)."""
    height = paper_model.tip_position(log.z[:, :2], params)[:, 1]
    up = height > DP_HEIGHT * (params.L1 + params.L2)
    index = len(log.t) - 1
    for i in range(len(up) - 2, 0, -1):
        if up[i]:
            index = i
        else:
            break
    return float(log.t[index])


def dp_score(log, params: AcrobotParams = PAPER, normalisers: dict | None = None) -> dict:
    """The double_pendulum performance-leaderboard score, version 2.

    ``score = success (1 - 1/5 sum_i tanh(pi c_i / n_i))`` over c = (swing-up time, energy = mechanical work,
    torque cost, torque smoothness, velocity cost) with the normalisers n of :data:`DP_NORMALISERS` (set for the
    double_pendulum's small arm: our arm needs ~6.4 times its torques, so the torque-based terms saturate);
    ``success = swingup_time < t_{N-1}`` (the tip ends above 0.9 (L1 + L2), velocities unchecked).
    """
    n = DP_NORMALISERS if normalisers is None else normalisers
    c = {"swingup_time": dp_swingup_time(log, params), "energy": mechanical_work(log), "tau_cost": torque_cost(log),
         "tau_smoothness": torque_smoothness(log), "velocity_cost": velocity_cost(log)}
    success = c["swingup_time"] < log.t[-1]
    score = float(success) * (1.0 - sum(math.tanh(math.pi * c[key] / n[key]) for key in n) / len(n))
    return {"score": score, "success": bool(success), **{f"dp_{k}": v for k, v in c.items()}}


def all_metrics(log, params: AcrobotParams = PAPER) -> dict:
    """Every metric of this module for one run, as a flat dict (JSON-friendly; None where undefined)."""
    dp = dp_score(log, params)
    return {
        "time_to_box": time_to_box(log),
        "peak_torque": peak_torque(log),
        "integrated_torque": integrated_torque(log),
        "torque_cost": torque_cost(log),
        "mechanical_work": mechanical_work(log),
        "torque_smoothness": torque_smoothness(log),
        "velocity_cost": velocity_cost(log),
        "dp_score_v2": dp["score"],
        "dp_success": dp["success"],
        "dp_swingup_time": dp["dp_swingup_time"],
    }
