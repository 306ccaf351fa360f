"""The batched search over the plans of any arm, verified in MuJoCo; the paper's (p1, p2, p3) on its two-link
Acrobot are the plans of its elbow (:func:`~.common.paper_candidates`).

:mod:`.evaluator` (the closed-loop kernel, :func:`evaluate`), :mod:`.verification` (MuJoCo runs, agreement,
:func:`verify`), :mod:`.optimizer` (sampling plus refinement, the Pareto front, fragility in p: :func:`optimize`,
:func:`robustness`), :mod:`.maps` (a grid over two parameters of one joint: :func:`run_map`), :mod:`.common`
(constants, CSV, ranges, the best candidate found); the figures are :mod:`acrobot_mj.viz.search_figures`.
"""

from acrobot_mj.studies.search.common import (BEST_KNOWN, DEFAULT_MAX_TORQUE, HORIZON, MARGIN_THRESHOLD, MAX_BUDGET,
                                              MAX_GRID, MIN_BUDGET, PAPER_TURNS, PARAMS, SEARCH_BOUNDS,
                                              SWITCH_TIME_TOL, STATUS, TURNS, WINDOW, best_known_candidate,
                                              paper_candidates, parse_range, whole_steps, write_csv)
from acrobot_mj.studies.search.evaluator import Evaluation, check_plans, evaluate, evaluate_chunked, plan_of
from acrobot_mj.studies.search.maps import map_grid, map_paths, paper_grid, run_map
from acrobot_mj.studies.search.optimizer import (OptimizeResult, default_max_torque, optimize, pareto_front,
                                                 robustness)
from acrobot_mj.studies.search.verification import agreement_stats, agrees, mujoco_run, verify

__all__ = ["BEST_KNOWN", "DEFAULT_MAX_TORQUE", "HORIZON", "MARGIN_THRESHOLD", "MAX_BUDGET", "MAX_GRID", "MIN_BUDGET",
           "PAPER_TURNS", "PARAMS", "SEARCH_BOUNDS", "SWITCH_TIME_TOL", "STATUS", "TURNS", "WINDOW",
           "best_known_candidate", "paper_candidates", "parse_range", "whole_steps", "write_csv", "Evaluation",
           "check_plans", "evaluate", "evaluate_chunked", "plan_of", "map_grid", "map_paths", "paper_grid", "run_map",
           "OptimizeResult", "default_max_torque", "optimize", "pareto_front", "robustness", "agreement_stats",
           "agrees", "mujoco_run", "verify"]
