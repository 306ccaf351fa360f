"""The double_pendulum project's acrobot (dfki-ric-underactuated-lab/double_pendulum, design C.1, model 1.0) as an
:class:`~acrobot_mj.arm.description.Arm`, and the conversion of its parameters and states to this package's.

Their parameters (:data:`C1_MODEL_1_0`) are the file
``data/system_identification/identified_parameters/design_C.1/model_1.0/model_parameters.yml`` of that repository
(commit 252bfbec3f8e9ce2128055bc2daa5ed8b067be5d). Their equations of motion are those of
``src/python/double_pendulum/model/symbolic_plant.py`` (commit 699c93495257ef8aa0f55e424ac1d1f13e8d61d3,
``formulas = "UnderactuatedLecture"``)::

    M(q) qdd + C(q, qd) qd = G(q) + B u - F(qd)
    M11 = I1 + I2 + m2 l1^2 + 2 m2 l1 r2 cos q2 + gr^2 Ir + Ir,  M12 = I2 + m2 l1 r2 cos q2 - gr Ir,
    M22 = I2 + gr^2 Ir,  G1 = -g (m1 r1 + m2 l1) sin q1 - g m2 r2 sin(q1 + q2),  G2 = -g m2 r2 sin(q1 + q2),
    F_i = b_i qd_i + cf_i atan(100 qd_i)

Conventions, theirs -> ours (:func:`arm_from_parameters`, :func:`state_from_theirs`):

* **angles**: their q1 = 0 hangs down and their goal is (pi, 0); our q = 0 is upright. Our
  ``q1 = q1_theirs - pi``; q2, both rates and the torque are the same numbers. Their potential energy
  ``-g (m1 r1 + m2 l1) cos q1 - g m2 r2 cos(q1 + q2)`` is ours with cos th -> -cos th, their kinetic energy
  depends on q2 only: the Lagrangian is the same function, so the equations are. Their picture
  ``(x, y) = (l1 sin q1, -l1 cos q1)`` is ours mirrored left-right.
* **inertia**: their ``I_j`` is about the joint (M22 = I2 has no m2 r2^2 term); ours is about the centre of mass:
  ``inertia = I_j - m_j r_j^2``.
* **lengths**: their ``l_j`` is the link length, ``r_j`` the joint-to-centre-of-mass distance (our ``length``,
  ``com``).
* **damping** ``b_j`` [N m s/rad] is our viscous ``damping``; **Coulomb friction** ``cf_j`` (their smooth
  ``cf atan(100 qd)``) and the **motor inertia** ``Ir`` with gear ratio ``gr`` (the matrix
  ``Ir [[gr^2 + 1, -gr], [-gr, gr^2]]`` added to M: no link inertia or MuJoCo armature gives its off-diagonal
  ``-gr Ir``) are not properties of an :class:`Arm`: :func:`arm_from_parameters` refuses nonzero ones, and a run
  adds them as forces (:class:`acrobot_mj.sim.disturb.JointFriction`,
  :class:`acrobot_mj.sim.disturb.MotorInertia`, as the unscaled benchmark does). Their benchmarks' nominal arm
  sets all three to zero (``leaderboard/acrobot/simulation_v2/sim_parameters.py`` and
  ``robustness_v2/sim_parameters.py``: ``set_motor_inertia(0.0)``, ``set_damping([0, 0])``, ``set_cfric([0, 0])``,
  ``set_torque_limit([0.0, 6.0])``), which is :data:`BENCHMARK_NOMINAL`.
* **torque limit**: their ``tl = [0, 6]`` makes the shoulder passive (their plant's input matrix B = diag(0, 1))
  and limits the elbow to 6 N m; their simulator clips the torque to it after the torque noise
  (``Simulator.get_real_applied_u``, ``np.clip``), as MuJoCo's ``ctrlrange`` does.
"""

from __future__ import annotations

import math
from types import MappingProxyType

import numpy as np

from acrobot_mj.errors import ParameterError
from .description import ACTIVE, PASSIVE, Arm, Link

__all__ = ["C1_MODEL_1_0", "BENCHMARK_NOMINAL", "BENCHMARK_TORQUE_LIMIT", "SOURCE", "arm_from_parameters",
           "benchmark_arm", "state_from_theirs", "state_to_theirs"]

SOURCE = ("dfki-ric-underactuated-lab/double_pendulum, data/system_identification/identified_parameters/design_C.1/"
          "model_1.0/model_parameters.yml at commit 252bfbec3f8e9ce2128055bc2daa5ed8b067be5d")

#: their identified parameters of design C.1, model 1.0, exactly as in the file (SI units; I about the joint)
C1_MODEL_1_0 = MappingProxyType({
    "I1": 0.031887199591513114, "I2": 0.05086984812807257, "Ir": 6.287203962819607e-05,
    "b1": 0.001, "b2": 0.001, "cf1": 0.16, "cf2": 0.12, "g": 9.81, "gr": 6.0,
    "l1": 0.2, "l2": 0.3, "m1": 0.5234602302310271, "m2": 0.6255677234174437,
    "r1": 0.2, "r2": 0.25569305436052964, "tl1": 10.0, "tl2": 10.0,
})

#: the elbow's torque limit of their acrobot benchmarks [N m]
BENCHMARK_TORQUE_LIMIT = 6.0

#: :data:`C1_MODEL_1_0` as their simulation and robustness benchmarks set it: no motor inertia, damping or
#: Coulomb friction, a passive shoulder and 6 N m on the elbow
BENCHMARK_NOMINAL = MappingProxyType({**C1_MODEL_1_0, "Ir": 0.0, "b1": 0.0, "b2": 0.0, "cf1": 0.0, "cf2": 0.0,
                                      "tl1": 0.0, "tl2": BENCHMARK_TORQUE_LIMIT})

_KEYS = ("I1", "I2", "Ir", "b1", "b2", "cf1", "cf2", "g", "gr", "l1", "l2", "m1", "m2", "r1", "r2", "tl1", "tl2")


def arm_from_parameters(params, *, name: str | None = None) -> Arm:
    """The acrobot :class:`Arm` of a double_pendulum parameter set (the keys of their ``model_parameters.yml``).

    ``tl1`` must be 0 (passive shoulder) and ``tl2`` > 0 (the elbow's limit, N m, or ``inf`` for none); ``Ir``,
    ``cf1``, ``cf2`` must be 0 (not modelled, see the module docstring); ``b1``, ``b2`` >= 0.

    Raises:
      ParameterError: a missing key, a parameter this conversion cannot express, or a link the Arm refuses
        (e.g. ``I_j <= m_j r_j^2``: no positive inertia about the centre of mass).
    """
    missing = [k for k in _KEYS if k not in params]
    if missing:
        raise ParameterError(f"double_pendulum parameters: missing {missing[0]!r} (keys: {', '.join(_KEYS)})")
    p = {k: float(params[k]) for k in _KEYS}
    for key in ("Ir", "cf1", "cf2"):
        if p[key] != 0.0:
            raise ParameterError(f"double_pendulum parameters: {key} = {p[key]!r} is not modelled (motor inertia and"
                                 " their smooth Coulomb friction); their benchmarks' nominal arm sets it to 0")
    if p["tl1"] != 0.0 or not p["tl2"] > 0.0:
        raise ParameterError(f"double_pendulum parameters: an acrobot needs tl1 = 0 and tl2 > 0 N m, got"
                             f" tl1 = {p['tl1']!r}, tl2 = {p['tl2']!r}")
    limit = None if math.isinf(p["tl2"]) else p["tl2"]
    links = []
    for j, joint in ((1, PASSIVE), (2, ACTIVE)):
        m, r, inertia = p[f"m{j}"], p[f"r{j}"], p[f"I{j}"]
        centroidal = inertia - m * r * r  # about the joint -> about the centre of mass (parallel axes)
        if not centroidal > 0.0:
            raise ParameterError(f"double_pendulum parameters: I{j} = {inertia!r} kg m^2 about the joint is not more"
                                 f" than m{j} r{j}^2 = {m * r * r!r}: no positive inertia about the centre of mass")
        links.append(Link(mass=m, length=p[f"l{j}"], com=r, inertia=centroidal, joint=joint, damping=p[f"b{j}"],
                          torque_limit=limit if joint == ACTIVE else None))
    return Arm(links=tuple(links), gravity=p["g"], name=name or "double_pendulum acrobot")


def benchmark_arm() -> Arm:
    """Their design C.1 acrobot as their benchmarks simulate it (:data:`BENCHMARK_NOMINAL`)."""
    return arm_from_parameters(BENCHMARK_NOMINAL, name="double_pendulum design C.1 acrobot (their benchmarks' nominal"
                                                       " arm, 6 N m elbow)")


def state_from_theirs(x) -> np.ndarray:
    """Our state ``z = (q1, q2, q1dot, q2dot)`` [rad, rad/s] of their state x (shape (..., 4)): q1 - pi."""
    z = np.array(x, dtype=float)
    z[..., 0] -= math.pi
    return z


def state_to_theirs(z) -> np.ndarray:
    """Their state x of our z (shape (..., 4)): q1 + pi; the inverse of :func:`state_from_theirs`."""
    x = np.array(z, dtype=float)
    x[..., 0] += math.pi
    return x
