"""Cross-checks of MuJoCo against the analytic n-link model :mod:`acrobot_mj.arm.dynamics`, for any arm.

The checks of :mod:`acrobot_mj.arm.paper_check`, with the same report keys: at fresh random states (and torques) MuJoCo's
quantity through its public API is held against the analytic one, as the largest relative error
``max |mujoco - analytic| / max |analytic|`` over the components of one sample, maximised over samples.

Coulomb friction is outside the analytic model, so every check runs on the arm with ``friction = 0``; the
energy drift also sets ``damping = 0`` (a conservative arm). Torques are drawn within each motor's limit.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from acrobot_mj.arm.paper_check import (ANGLE_RANGE, MAX_SAMPLES, TORQUE_RANGE, VELOCITY_RANGE, CheckReport, rel_error,
                                        finished, linearization_error, linearization_round_off,
                                        unforced_energy_drift)
from acrobot_mj.errors import ParameterError
from . import dynamics
from .description import ACTIVE, JOINT_KINDS, Arm, Link
from .mjcf import names
from .model import captured_mujoco_warnings, load

__all__ = ["ArmCheckReport", "run_arm_checks", "random_states", "energy_drift", "mujoco_linearization",
           "random_arm"]


def _addresses(model: mujoco.MjModel, arm: Arm):
    """qpos addresses, dof addresses (joint order) and actuator ids (``arm.active`` order), found by name."""
    nm = names(arm)
    joints = [model.joint(j) for j in nm.joints]
    return (np.array([int(j.qposadr[0]) for j in joints]), np.array([int(j.dofadr[0]) for j in joints]),
            np.array([int(model.actuator(a).id) for a in nm.motors]))


def _set(model, data, adr, z, tau=None) -> None:
    qadr, dadr, act = adr
    n = qadr.shape[0]
    data.qpos[qadr] = z[:n]
    data.qvel[dadr] = z[n:]
    if tau is not None:
        data.ctrl[act] = tau
    mujoco.mj_forward(model, data)


def random_states(arm: Arm, count: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``count`` random states z (count, 2n) and torques tau (count, nu) from :mod:`acrobot_mj.arm.paper_check`'s box
    (angles +-2 pi rad, velocities +-10 rad/s, torques +-300 N m, or +-torque_limit where smaller)."""
    lim = np.concatenate([np.full(arm.n, ANGLE_RANGE), np.full(arm.n, VELOCITY_RANGE)])
    tmax = np.array([min(TORQUE_RANGE, arm.links[j].torque_limit or math.inf) for j in arm.active])
    return rng.uniform(-lim, lim, size=(count, 2 * arm.n)), rng.uniform(-tmax, tmax, size=(count, len(arm.active)))


def mujoco_linearization(model, data, arm: Arm, z0, tau0, *, eps: float = 1e-6):
    """Continuous-time (A, B) at (z0, tau0) from MuJoCo's ``mjd_transitionFD`` (centred differences).

    ``model`` must use the semi-implicit Euler integrator without implicit damping (``eulerdamp`` disabled),
    whose one-step map ``v' = v + h a(q, v, u), q' = q + h v'`` gives the continuous derivatives from the
    velocity rows: ``da/dq = Ad[v, q] / h``, ``da/dv = (Ad[v, v] - I) / h``, ``da/du = Bd[v] / h``.
    """
    if model.opt.integrator != mujoco.mjtIntegrator.mjINT_EULER or not (
            model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_EULERDAMP):
        raise ParameterError("mujoco_linearization needs the Euler integrator with eulerdamp disabled")
    adr = _addresses(model, arm)
    _, dadr, act = adr
    n, nv = arm.n, model.nv
    _set(model, data, adr, np.asarray(z0, dtype=float), tau0)
    Ad = np.zeros((2 * nv, 2 * nv))
    Bd = np.zeros((2 * nv, model.nu))
    mujoco.mjd_transitionFD(model, data, eps, True, Ad, Bd, None, None)
    h = model.opt.timestep
    rows = nv + dadr
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :] = Ad[np.ix_(rows, np.concatenate([dadr, nv + dadr]))] / h
    A[n:, n:] -= np.eye(n) / h
    B = np.zeros((2 * n, act.shape[0]))
    B[n:, :] = Bd[np.ix_(rows, act)] / h
    return A, B


def _without(arm: Arm, *fields: str) -> Arm:
    return arm.replace(links=tuple(dataclasses.replace(link, **{f: 0.0 for f in fields}) for link in arm.links))


def energy_drift(arm: Arm, *, z0=None, duration: float = 20.0, timestep: float = 1e-3) -> dict:
    """Unforced (tau = 0) RK4 run of the arm without damping and friction: relative drift of its energy.

    ``z0`` defaults to ``q = (pi - 1, 1, 0, ..., 0)`` at rest (for n = 2 the start of :mod:`acrobot_mj.arm.paper_check`).
    The energy of :func:`dynamics.energy` on MuJoCo's states is measured from its lowest value (every link
    hanging), so the relative drift ``max_t |E(t) - E(0)| / (E(0) - E_min)`` is well defined.
    """
    conservative = _without(arm, "damping", "friction")
    n = arm.n
    if z0 is None:
        z0 = np.zeros(2 * n)
        z0[:2] = math.pi - 1.0, 1.0
    model = load(conservative, timestep=timestep, integrator="RK4")
    data = mujoco.MjData(model)
    adr = _addresses(model, conservative)
    qadr, dadr, _ = adr
    _set(model, data, adr, np.asarray(z0, dtype=float))
    return unforced_energy_drift(model, data, lambda d: np.concatenate([d.qpos[qadr], d.qvel[dadr]]),
                                 lambda zs: dynamics.energy(conservative, zs),
                                 -float(np.sum(dynamics.terms(conservative).gbeta)), duration=duration)


@dataclass(frozen=True, kw_only=True)
class ArmCheckReport(CheckReport):
    """Largest relative errors of MuJoCo against the analytic n-link model (see :func:`run_arm_checks`): the
    fields of :class:`acrobot_mj.arm.paper_check.CheckReport` plus the arm's name, link count and joint kinds."""

    arm: str
    links: int
    joints: tuple


def run_arm_checks(arm: Arm, *, samples: int = 1000, seed: int | None = None,
                   energy_duration: float = 20.0) -> ArmCheckReport:
    """Run every cross-check for ``arm`` on ``samples`` fresh random states and torques.

    * mass matrix: ``mj_fullM`` vs :func:`dynamics.mass_matrix`;
    * bias: ``qfrc_bias`` vs :func:`dynamics.bias` (C + G);
    * qacc: MuJoCo's forward dynamics (``mj_forward``, damping included) vs :func:`dynamics.qacc`;
    * energy: ``data.energy`` vs :func:`dynamics.energy`, and the unforced drift (:func:`energy_drift`) over
      ``energy_duration`` s of RK4 at 1 ms;
    * linearization: ``mjd_transitionFD`` (see :func:`mujoco_linearization`) vs :func:`dynamics.linearize` at
      the upright (tau = 0) and at ``samples // 10`` random states and torques.
    """

    with captured_mujoco_warnings() as messages:
        report, *conditioning = _run_arm_checks(arm, samples=samples, seed=seed, energy_duration=energy_duration)
        return finished(report, messages, *conditioning)


def _run_arm_checks(arm: Arm, *, samples: int, seed: int | None, energy_duration: float) -> ArmCheckReport:
    if not isinstance(arm, Arm):
        raise ParameterError(f"arm must be an Arm, got {type(arm).__name__}")
    if isinstance(samples, bool) or not isinstance(samples, int) or not 1 <= samples <= MAX_SAMPLES:
        raise ParameterError(f"samples must be an integer in [1, {MAX_SAMPLES}], got {samples!r}")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ParameterError(f"seed must be an integer >= 0 or None, got {seed!r}")
    rigid = _without(arm, "friction")
    n = arm.n
    rng = np.random.default_rng(seed)
    z, tau = random_states(rigid, samples, rng)
    model = load(rigid)
    data = mujoco.MjData(model)
    adr = _addresses(model, rigid)
    dadr = adr[1]
    full = np.empty((model.nv, model.nv))
    M = np.empty((samples, n, n))
    bias = np.empty((samples, n))
    acc = np.empty((samples, n))
    mj_energy = np.empty(samples)
    for i in range(samples):
        _set(model, data, adr, z[i], tau[i])
        mujoco.mj_fullM(model, data, full)
        M[i] = full[np.ix_(dadr, dadr)]
        bias[i] = data.qfrc_bias[dadr]
        acc[i] = data.qacc[dadr]
        mj_energy[i] = data.energy.sum()  # potential + kinetic; the base is at the world origin

    # a 1 s timestep: the velocity rows of the Euler map are exact for any h, and a large h keeps the
    # division by h from amplifying the round-off of the finite differences
    euler = load(rigid, integrator="Euler", timestep=1.0)
    euler.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    edata = mujoco.MjData(euler)

    q, qd = z[:, :n], z[:, n:]
    M_ana = dynamics.mass_matrix(rigid, q)
    condition = float(np.max(np.linalg.cond(M_ana)))

    def lin_error(z0, tau0) -> tuple[float, float]:
        A_mj, B_mj = mujoco_linearization(euler, edata, rigid, z0, tau0)
        A, B = dynamics.linearize(rigid, z0, tau0)
        a = dynamics.qacc(rigid, z0, tau0)
        return (linearization_error(A_mj, B_mj, A, B),
                linearization_round_off(z0[n:], a, condition, A, B, h=euler.opt.timestep))

    lin_random, round_off = np.max([lin_error(z[i], tau[i]) for i in range(max(1, samples // 10))], axis=0)
    lin_upright, round_off_upright = lin_error(np.zeros(2 * n), np.zeros(len(arm.active)))
    E = dynamics.energy(rigid, z)
    return ArmCheckReport(
        arm=arm.name,
        links=n,
        joints=arm.joints,
        mujoco_version=mujoco.__version__,
        samples=samples,
        seed=seed,
        max_mass_matrix_error=float(rel_error(M, M_ana).max()),
        max_bias_error=float(rel_error(bias, dynamics.bias(rigid, q, qd)).max()),
        max_qacc_error=float(rel_error(acc, dynamics.qacc(rigid, z, tau)).max()),
        max_energy_error=float(np.max(np.abs(mj_energy - E)) / np.max(np.abs(E))),
        max_linearization_error=lin_upright,
        max_linearization_error_random_states=float(lin_random),
        **energy_drift(arm, duration=energy_duration),
    ), condition, float(round_off), round_off_upright


def random_arm(n: int, rng: np.random.Generator, *, damping: bool = True, limits: bool = True) -> Arm:
    """A random valid arm of ``n`` links for property tests, physically moderate so that RK4 at 1 ms keeps its
    energy: joint kinds at random (at least one of each), masses in [0.5, 2] kg, lengths in [0.5, 1.5] m, com in
    [0.25, 0.75] of the length, inertia between 0.5 and 2 times a thin rod's m L^2 / 12 [kg m^2]; with
    ``damping``, each joint damped with probability 1/2 (0 to 0.5 N m s/rad) and given friction with
    probability 1/4 (0 to 0.3 N m); with ``limits``, each active joint given a torque limit (5 to 300 N m)
    with probability 1/2."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise ParameterError(f"n must be an integer >= 2, got {n!r}")
    kinds = list(rng.choice(JOINT_KINDS, size=n))
    if len(set(kinds)) < 2:  # force at least one of each kind
        kinds[int(rng.integers(n))] = JOINT_KINDS[1 - JOINT_KINDS.index(kinds[0])]
    links = []
    for kind in kinds:
        m, L = rng.uniform(0.5, 2.0), rng.uniform(0.5, 1.5)
        links.append(Link(
            mass=m, length=L, com=rng.uniform(0.25, 0.75) * L, inertia=rng.uniform(0.5, 2.0) * m * L * L / 12,
            joint=str(kind),
            damping=rng.uniform(0.0, 0.5) if damping and rng.random() < 0.5 else 0.0,
            friction=rng.uniform(0.0, 0.3) if damping and rng.random() < 0.25 else 0.0,
            torque_limit=rng.uniform(5.0, 300.0) if limits and kind == ACTIVE and rng.random() < 0.5 else None))
    return Arm(links=tuple(links), gravity=9.8, name=f"random {n}-link arm")
