"""The categories of the robustness benchmark, their levels and runs (:class:`Case`), and the simulated arm of a
model error (:func:`model_variation`).

How each model quantity maps to this arm. Their model parameters are about the joint axes (pivot inertia I,
``m r`` with r the centre-of-mass distance); ours are about the centre of mass. Only four combinations enter the
equations of motion (3)-(5): the lumped coefficients ``a, b = m2 L1 l2, c, d1`` (and ``d2 = g b / L1``) of
:class:`acrobot_mj.arm.paper_model.Coefficients`. A variation is therefore defined, as theirs, by what it does to those
coefficients -- e.g. their m2 r2 scales ``b`` and ``d2`` and leaves the pivot inertias and masses alone -- and
the simulated arm is a physically valid arm (every mass, distance and inertia > 0, lengths unchanged) with exactly
those coefficients (:func:`equivalent_arm`). Moving the centre of mass with the pivot inertia fixed would need a
negative J2 above 1.15 x m2 l2, and scaling the pivot inertia of link 1 by 0.75 would need J1 < 0 at l1 = 0.5.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from acrobot_mj.arm import paper_model
from acrobot_mj.errors import ParameterError
from acrobot_mj.arm.params import PAPER, AcrobotParams
from acrobot_mj.studies.robustness.setup import (DAMPING_SCALE, DEFAULT_SETUP, MODEL_VARIABLES, MOTOR_INERTIA_RANGE,
                                                 THEIR_MODEL_VARIABLES, TORQUE_SCALE, Setup)

__all__ = ["CONTROLLER_NAMES", "Category", "CATEGORIES", "category_named", "equivalent_arm", "model_variation", "levels", "Case",
           "cases"]

#: relative range of the parameter variations and absolute maxima of damping [N m s/rad] and friction [N m]
REL_RANGE = (0.75, 1.25)
DAMPING_MAX = 0.1 * DAMPING_SCALE
FRICTION_MAX = 0.2 * TORQUE_SCALE
#: their damping and friction ranges in the unscaled benchmark: b [N m s/rad], cf [N m]
DP_DAMPING_RANGE = (-0.1, 0.1)
DP_FRICTION_RANGE = (-0.2, 0.2)


@dataclass(frozen=True)
class Category:
    """One category: its level values (the full set of ``n_levels``), runs per level, unit and scoring rule."""

    name: str
    label: str
    unit: str
    lo: float
    hi: float
    reps: int
    scoring: str  # "fraction": successes / runs; "majority": fraction of levels with mean success > 0.5


#: the controllers the benchmark runs by default and knows by name (any spec of :mod:`acrobot_mj.studies.spec`
#: works too, e.g. ``traj:P1,P2,P3``, ``spong:LIMIT`` or a user's ``path/file.py:Class``)
CONTROLLER_NAMES = ("paper", "search-best", "spong", "robust", "robust2")


CATEGORIES = {
    "model": Category("model", "model error", "factor or value", 0.0, 1.0, 1, "fraction"),
    "velocity_noise": Category("velocity_noise", "velocity noise", "sigma [rad/s]", 0.0, 0.5, 10, "majority"),
    "torque_noise": Category("torque_noise", "torque noise", "sigma [N m]", 0.0, 1.1 * TORQUE_SCALE, 10, "majority"),
    "torque_response": Category("torque_response", "torque response", "k [-]", 0.1, 2.0, 1, "fraction"),
    "delay": Category("delay", "time delay", "delay [s]", 0.0, 0.04, 1, "fraction"),
    "perturbation": Category("perturbation", "perturbations", "profile", 0.0, 0.0, 50, "fraction"),
}


# --- model variations ----------------------------------------------------------------------------------------


def equivalent_arm(target, base: AcrobotParams = PAPER, *, m2: float | None = None, min_inertia: float = 0.05
                   ) -> AcrobotParams:
    """A physically valid arm with L1, L2, g of ``base`` whose coefficients (a, b, c, d1, d2) are ``target``.

    The equations of motion (3)-(5) depend on the parameters only through these coefficients
    (:class:`acrobot_mj.arm.paper_model.Coefficients`), so any such arm moves exactly alike. Chosen: m2 as given (default
    ``base.m2``) and ``l1 = base.l1``, each changed only as far as needed for the centre-of-mass inertias to keep
    at least ``min_inertia`` of their link's pivot inertia (m2 raised, l1 shortened).

    Raises:
      ParameterError: ``target`` has ``b / d2 != L1 / g`` or no valid arm (e.g. a negative gravity moment).
    """
    a, b, c, d1, d2 = (float(x) for x in target)
    g, L1 = base.g, base.L1
    e = d2 / g  # m2 l2
    if not math.isclose(b, e * L1, rel_tol=1e-9):
        raise ParameterError(f"coefficients need b = L1 d2 / g (both are m2 l2 terms), got b = {b}, d2 = {d2}")
    m2 = base.m2 if m2 is None else float(m2)
    m2 = max(m2, e * e / ((1.0 - min_inertia) * c))
    l2 = e / m2
    s1 = d1 / g - m2 * L1  # m1 l1
    pivot1 = a - c - m2 * L1 * L1  # J1 + m1 l1^2
    if s1 <= 0 or pivot1 <= 0:
        raise ParameterError(f"no valid arm has these coefficients (m1 l1 = {s1:g} kg m, pivot inertia {pivot1:g})")
    l1 = min(base.l1, (1.0 - min_inertia) * pivot1 / s1)
    m1 = s1 / l1
    return base.replace(m1=m1, l1=l1, J1=pivot1 - m1 * l1 * l1, m2=m2, l2=l2, J2=c - m2 * l2 * l2)


def model_variation(variable: str, value: float, base: AcrobotParams = PAPER):
    """The simulated arm for one level of the model category (a model error): ``(params, damping, frictionloss)``.

    ``value`` is the factor for m1l1, J1, m2l2, m2, J2 (their meaning; see the module docstring):

    * m1l1: the gravity moment m1 l1 of link 1 (pivot inertias and m2 fixed): d1 += (f - 1) m1 l1 g;
    * J1: the pivot inertia J1 + m1 l1^2 of link 1: a += (f - 1) I1;
    * m2l2: m2 l2 (m2 and the pivot inertias fixed): b, d2 x f;
    * m2: the mass m2 alone (l2 and the pivot inertia of link 2 fixed): b, d2 x f, d1 and a by m2 L1 g, m2 L1^2;
    * J2: the pivot inertia J2 + m2 l2^2 of link 2: a, c += (f - 1) I2;

    and the absolute value for b1, b2 (viscous damping [N m s/rad]) and c1, c2 (Coulomb friction [N m]) of the
    shoulder and the elbow in the simulated arm. Ir (their motor inertia, not a property of the arm: a
    :class:`~acrobot_mj.sim.disturb.MotorInertia` of the run) leaves the arm as it is.
    """
    if variable not in THEIR_MODEL_VARIABLES:
        raise ParameterError(f"unknown model variable {variable!r}; allowed: {list(THEIR_MODEL_VARIABLES)}")
    if variable == "Ir":
        return base, (0.0, 0.0), (0.0, 0.0)
    if variable in ("b1", "b2", "c1", "c2"):
        v = float(value)
        pair = (v, 0.0) if variable.endswith("1") else (0.0, v)
        return base, (pair if variable[0] == "b" else (0.0, 0.0)), (pair if variable[0] == "c" else (0.0, 0.0))
    f = float(value)
    p = base
    a, b, c, d1, d2 = paper_model.coefficients(p)
    pivot1, pivot2 = p.J1 + p.m1 * p.l1 ** 2, p.J2 + p.m2 * p.l2 ** 2
    m2 = None
    if variable == "m1l1":
        d1 += (f - 1.0) * p.m1 * p.l1 * p.g
    elif variable == "J1":
        a += (f - 1.0) * pivot1
    elif variable == "m2l2":
        b, d2 = f * b, f * d2
    elif variable == "m2":
        a += (f - 1.0) * p.m2 * p.L1 ** 2
        d1 += (f - 1.0) * p.m2 * p.L1 * p.g
        b, d2 = f * b, f * d2
        m2 = f * p.m2
    else:  # J2
        a += (f - 1.0) * pivot2
        c += (f - 1.0) * pivot2
    return equivalent_arm((a, b, c, d1, d2), p, m2=m2), (0.0, 0.0), (0.0, 0.0)


def levels(category: str, n: int = 21, *, variable: str | None = None, setup: Setup | None = None) -> np.ndarray:
    """The n level values of a category (``np.linspace`` over its range; for the model category per variable) for
    ``setup`` (default :data:`DEFAULT_SETUP`)."""
    cat = category_named(category)
    s = DEFAULT_SETUP if setup is None else setup
    if category == "model":
        if variable == "Ir":
            return np.linspace(*MOTOR_INERTIA_RANGE, n)
        if variable in ("b1", "b2"):
            return np.linspace(*DP_DAMPING_RANGE, n) if s.unscaled else np.linspace(0.0, 0.1 * s.damping_scale, n)
        if variable in ("c1", "c2"):
            return np.linspace(*DP_FRICTION_RANGE, n) if s.unscaled else np.linspace(0.0, 0.2 * s.torque_scale, n)
        return np.linspace(REL_RANGE[0], REL_RANGE[1], n)
    if category == "perturbation":
        return np.arange(n, dtype=float)
    if category == "torque_noise":
        return np.linspace(cat.lo, 1.1 * s.torque_scale, n)
    return np.linspace(cat.lo, cat.hi, n)


def category_named(name: str) -> Category:
    if name not in CATEGORIES:
        raise ParameterError(f"unknown category {name!r}; allowed: {list(CATEGORIES)}")
    return CATEGORIES[name]


# --- one run -------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Case:
    """One benchmark run.

    Attributes:
      category, variable: the category and (model category only) the varied quantity, else "".
      level: index of the level; value: its value (a factor, [rad/s], [N m], [-], [s] or a profile index).
      rep: repetition index; seed: the run's entropy for its random numbers (a SeedSequence child's state).
    """

    category: str
    variable: str
    level: int
    value: float
    rep: int
    seed: tuple


def cases(category: str, *, n_levels: int = 21, reps: int | None = None, profiles: int = 50,
          seed: int = 0, setup: Setup | None = None) -> list[Case]:
    """Every run of one category; random runs get independent seeds spawned from ``SeedSequence((seed, index))``
    (the same for every setup)."""
    cat = category_named(category)
    index = list(CATEGORIES).index(category)
    root = np.random.SeedSequence((int(seed), index))
    out: list[Case] = []
    if category == "model":
        for variable in (DEFAULT_SETUP if setup is None else setup).model_variables:
            for i, v in enumerate(levels(category, n_levels, variable=variable, setup=setup)):
                out.append(Case(category, variable, i, float(v), 0, ()))
        return out
    if category == "perturbation":
        children = root.spawn(profiles)
        return [Case(category, "", i, float(i), 0, tuple(int(x) for x in ch.generate_state(4)))
                for i, ch in enumerate(children)]
    r = cat.reps if reps is None else int(reps)
    random = cat.scoring == "majority"
    r = r if random else 1
    children = root.spawn(n_levels * r)
    for i, v in enumerate(levels(category, n_levels, setup=setup)):
        for j in range(r):
            ch = children[i * r + j]
            out.append(Case(category, "", i, float(v), j, tuple(int(x) for x in ch.generate_state(4))))
    return out
