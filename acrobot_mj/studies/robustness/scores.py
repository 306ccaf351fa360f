"""Success and the scores of the robustness benchmark.

A run succeeds when its final state is within double_pendulum's tolerance of the upright target
(``check_only_final_state=True``, eps = [0.35, 0.35, 1.0, 1.0]; strict inequalities on the wrapped angles and the
velocities). The strict score uses the paper's box (13) instead (0.05 rad, 0.05 rad, 0.1 rad/s, 0.1 rad/s).

A category's score follows its scoring rule (:data:`acrobot_mj.studies.robustness.cases.CATEGORIES`); the overall
score is the mean of the category scores.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from acrobot_mj.controllers.paper import wrap_angle
from acrobot_mj.studies.robustness.cases import Case, category_named

__all__ = ["DP_EPS", "final_within", "CategoryScore", "score_category", "BenchmarkResult"]

#: double_pendulum's success tolerance on the final state (|q1|, |q2| [rad], |q1dot|, |q2dot| [rad/s])
DP_EPS = (0.35, 0.35, 1.0, 1.0)


def final_within(z, tol) -> bool:
    """Whether the final state is within ``tol`` of the nearest upright (angles wrapped, strict ``<``)."""
    e = np.array([wrap_angle(z[0]), wrap_angle(z[1]), z[2], z[3]])
    return bool(np.all(np.abs(e) < np.asarray(tol)))


@dataclass(frozen=True)
class CategoryScore:
    """Results of one category for one controller.

    Attributes:
      category: its name; score, strict_score: the category score with the double_pendulum tolerance and with the
        box (13) [0..1].
      curves: variable ("" outside the model category) -> {"values": level values, "success": success fraction
        per level, "strict": strict success fraction per level}.
      runs: number of runs.
      peak_torque: (median, max) over the successful runs of each run's largest |elbow torque| [N m], what
        the controller needed where it succeeded ((None, None) without a success).
      success_peaks: those runs' peaks [N m].
    """

    category: str
    score: float
    strict_score: float
    curves: dict
    runs: int
    peak_torque: tuple = (None, None)
    success_peaks: tuple = ()

    def as_dict(self) -> dict:
        return {"score": self.score, "strict_score": self.strict_score, "runs": self.runs,
                "peak_torque": list(self.peak_torque), "curves": self.curves}


def score_category(category: str, cs: list[Case], results: list[tuple]) -> CategoryScore:
    """Score one category from its cases and their :func:`run_case` results (their scoring rule)."""
    cat = category_named(category)
    groups: dict = {}
    for c, (ok, strict, *_) in zip(cs, results):
        groups.setdefault(c.variable, {}).setdefault(c.level, (c.value, [], []))
        groups[c.variable][c.level][1].append(ok)
        groups[c.variable][c.level][2].append(strict)
    curves = {}
    for var, by_level in groups.items():
        idx = sorted(by_level)
        curves[var] = {"values": [by_level[i][0] for i in idx],
                       "success": [float(np.mean(by_level[i][1])) for i in idx],
                       "strict": [float(np.mean(by_level[i][2])) for i in idx]}

    def score(key: str) -> float:
        if cat.scoring == "majority":
            fr = [x for cv in curves.values() for x in cv[key]]
            return float(np.mean(np.asarray(fr) > 0.5))
        return float(np.mean([r[0 if key == "success" else 1] for r in results]))

    peaks = tuple(float(r[3]) for r in results if r[0] and r[3] is not None)
    return CategoryScore(category, score("success"), score("strict"), curves, len(results), _median_max(peaks),
                         peaks)


def _median_max(values) -> tuple:
    return (float(np.median(values)), float(np.max(values))) if len(values) else (None, None)


@dataclass(frozen=True)
class BenchmarkResult:
    """Scores of one controller: per category and overall (the mean over the categories run).

    Attributes:
      controller: its name; categories: category name -> :class:`CategoryScore`; overall, strict_overall [0..1];
      settings: the benchmark's settings (levels, reps, profiles, seed, duration, timestep, scales).
    """

    controller: str
    categories: dict
    overall: float
    strict_overall: float
    settings: dict = field(default_factory=dict)

    @property
    def peak_torque(self) -> tuple:
        """(median, max) over every successful run of its largest |elbow torque| [N m] ((None, None) if none)."""
        return _median_max([x for v in self.categories.values() for x in v.success_peaks])

    def as_dict(self, *, curves: bool = True) -> dict:
        cats = {k: (v.as_dict() if curves else {"score": v.score, "strict_score": v.strict_score, "runs": v.runs,
                                                 "peak_torque": list(v.peak_torque)})
                for k, v in self.categories.items()}
        return {"overall": self.overall, "strict_overall": self.strict_overall,
                "peak_torque": list(self.peak_torque), "categories": cats}
