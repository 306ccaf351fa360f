"""What every part of the search shares: its constants, the search box, whole-step durations, CSV, ranges, the
paper's candidates as plans, and the best candidate the search found for the paper's arm."""

from __future__ import annotations

import math

import numpy as np

from acrobot_mj.controllers.trajectory import Trajectory
from acrobot_mj.errors import ParameterError, control_steps_of, positive_number
from acrobot_mj.files import atomic_write

__all__ = ["MARGIN_THRESHOLD", "HORIZON", "WINDOW", "STATUS", "SEARCH_BOUNDS", "TURNS", "PAPER_TURNS", "PARAMS",
           "MIN_BUDGET", "MAX_BUDGET", "MAX_GRID", "SWITCH_TIME_TOL", "DEFAULT_MAX_TORQUE", "BEST_KNOWN",
           "flat_row", "whole_steps", "hold_steps", "write_csv", "parse_range", "paper_candidates", "best_known_candidate"]

#: |margin| above which verdicts agree with MuJoCo (measured by ``acrobot-mj search verify``) [-]
MARGIN_THRESHOLD = 0.05
#: default horizon: (13) must be reached within this time [s]
HORIZON = 10.0
#: default window after the switch over which the margin is measured [s]
WINDOW = 0.5
#: status codes of :attr:`~acrobot_mj.studies.search.evaluator.Evaluation.status`
STATUS = ("failed", "switched", "diverged")
#: the search box of ``optimize`` and ``verify``: (low, high) of p1 [-], p2 [rad/s], p3 [1/s], every active joint
SEARCH_BOUNDS = ((0.05, 0.95), (0.5, 20.0), (0.5, 20.0))
#: the end-turn choices of the search (end angle 2 pi k, k in TURNS)
TURNS = (-1, 0, 1)
#: the paper's end turns: q2e = -2 pi (the trajectory (9)-(11) ends one turn back)
PAPER_TURNS = (-1,)
#: a plan row's continuous parameters, in order
PARAMS = ("p1", "p2", "p3")
#: ``optimize`` accepts budgets from MIN_BUDGET to MAX_BUDGET candidates
MIN_BUDGET, MAX_BUDGET = 100, 1_000_000
#: the grid of ``search map`` may hold at most this many candidates
MAX_GRID = 1_000_000
#: switch times must agree with MuJoCo within this [s]
SWITCH_TIME_TOL = 0.010
#: the default torque limit of ``search optimize`` for arms other than the paper's [N m], per motor
DEFAULT_MAX_TORQUE = 100.0

#: The best verified candidate found by ``acrobot-mj search optimize --max-torque 180 --budget 20000 --seed 0``
#: (MuJoCo: switch at 3.632 s, peak torque 140.1 N m, balanced). ``tests/test_search.py`` re-verifies it in
#: MuJoCo; re-run that command to reproduce it.
BEST_KNOWN = (0.9063872621968516, 10.516559149039741, 13.482405738115451)


def best_known_candidate():
    """:data:`BEST_KNOWN` as a :class:`~acrobot_mj.controllers.trajectory.Trajectory` (used by ``compare``, ``robustness``)."""
    return Trajectory(*BEST_KNOWN)


def paper_candidates(p) -> np.ndarray:
    """The paper's candidates (p1, p2, p3), shape (m, 3) or (3,), as plans of the paper's arm (m, 1, 4): the
    elbow's row with end turns -1 (q2e = -2 pi, as in (9)-(11)). Not validated here (the evaluator does)."""
    try:
        p = np.array(p, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"candidates must be numbers (p1, p2, p3), got {p!r}") from exc
    if p.ndim == 1 and p.shape == (3,):
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != 3:
        raise ParameterError(f"candidates must have shape (n, 3): rows (p1, p2, p3); got shape {p.shape}")
    return np.concatenate([p[:, None, :], np.full((len(p), 1, 1), float(PAPER_TURNS[0]))], axis=2)


def flat_row(row: dict) -> dict:
    """A one-motor candidate's row (``params``, per-motor torques) as the paper writes it: ``p1``, ``p2``, ``p3``
    first, one number for each torque; the other fields as they are, in order (``plan`` dropped)."""
    out = dict(zip(PARAMS, row["params"][0][:3]))
    for key, value in row.items():
        if key in ("params", "plan"):
            continue
        out[key] = value[0] if isinstance(value, list) and len(value) == 1 else value
    return out


def whole_steps(duration: float, timestep: float = 1e-3) -> float:
    """The shortest duration [s] of whole timesteps [s] that is at least ``duration`` [s] (up to round-off).

    Switch times lie on the RK4 stage grid (half steps), so ``switch_time + settle`` is in general not a whole
    number of steps, which the MuJoCo runner requires.
    """
    n = max(1, math.ceil(duration / timestep - 1e-6))
    return n * timestep


def hold_steps(control_period, timestep: float) -> int:
    """The control period [s] of a search as its whole number k >= 1 of timesteps [s]; 0 for None (the law at
    every RK4 stage): :func:`acrobot_mj.errors.control_steps_of`, the runner's rule.

    Raises:
      ParameterError: a period that is not positive or not a whole number of timesteps.
    """
    return control_steps_of(control_period, timestep) or 0


def write_csv(path, rows: list[dict], columns=None):
    """Write dict rows as CSV (header row; None as empty; floats with 17 significant digits; lists as JSON-like
    text), atomically."""
    import csv

    columns = list(columns or (rows[0].keys() if rows else ()))

    def fmt(v):
        if v is None:
            return ""
        if isinstance(v, (bool, np.bool_)):
            return "1" if v else "0"
        if isinstance(v, (float, np.floating)):
            return "" if math.isnan(v) else f"{v:.17g}"
        return str(v)

    def write(tmp):
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(columns)
            w.writerows([fmt(r.get(c)) for c in columns] for r in rows)

    return atomic_write(path, write)


def parse_range(text: str, name: str) -> np.ndarray:
    """``"A:B:N"`` -> N evenly spaced values from A to B (inclusive), for ``--p2`` / ``--p3`` / ``--x-range``.

    Allowed: numbers 0 < A < B and an integer 2 <= N <= :data:`MAX_GRID`, or A = B with N = 1.
    """
    form = f"{name} must be A:B:N (numbers 0 < A < B and an integer N >= 2, or A:A:1), got {text!r}"
    parts = str(text).split(":")
    if len(parts) != 3:
        raise ParameterError(form)
    try:
        a, b = float(parts[0]), float(parts[1])
        n = int(parts[2])
    except ValueError:
        raise ParameterError(form) from None
    if not (math.isfinite(a) and math.isfinite(b)) or a <= 0 or n < 1 or (n == 1) != (a == b) or a > b:
        raise ParameterError(form)
    if n > MAX_GRID:  # refused before anything of that size is allocated
        raise ParameterError(f"{name} asks for N = {n} values; the grid may hold at most {MAX_GRID} candidates")
    return np.linspace(a, b, n)
