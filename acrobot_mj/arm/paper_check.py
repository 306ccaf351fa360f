"""Cross-checks of MuJoCo against the analytic model (1)-(8) and the linearization (18).

Each check draws fresh random states (and torques), evaluates MuJoCo's quantity through its public API and
the analytic one from :mod:`acrobot_mj.arm.paper_model`, and returns the largest relative error
``max |mujoco - analytic| / max |analytic|`` over the components of one sample, maximised over samples.
MuJoCo's warnings during the checks are collected into the report (none reaches the terminal or writes
``MUJOCO_LOG.TXT``). The sampling box and the bounds are :mod:`acrobot_mj.arm.check_bounds` (re-exported here).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from acrobot_mj.arm import paper_model
from acrobot_mj.arm.check_bounds import (ANGLE_RANGE, BOUNDS, EPS, FD_STEP, MAX_SAMPLES, NOT_CHECKABLE,
                                       SOLVE_ROUND_OFF, TORQUE_RANGE, VELOCITY_RANGE)
from acrobot_mj.arm.model import Handles, captured_mujoco_warnings, load
from acrobot_mj.errors import ParameterError
from acrobot_mj.arm.params import PAPER, AcrobotParams

__all__ = ["BOUNDS", "CheckReport", "random_states", "run_checks", "energy_drift", "mujoco_linearization"]


def linearization_round_off(v, a, condition: float, A, B, *, h: float = 1.0, eps: float = FD_STEP) -> float:
    """The relative error [-] that round-off alone can put into a centred-difference linearization (step ``eps``)
    of MuJoCo's Euler step (timestep ``h`` [s]) at velocities ``v`` [rad/s] and accelerations ``a`` [rad/s^2]
    of a mass matrix of condition number ``condition``: the velocity after the step, ``|v| + h cond |a|``, is
    known to EPS of itself; divided by ``2 eps h``, over the largest entry of (A, B) (:func:`linearization_error`)."""
    scale = EPS * (np.max(np.abs(v)) + h * condition * np.max(np.abs(a))) / (2 * eps * h)
    return float(scale * max(1 / np.max(np.abs(A)), 1 / np.max(np.abs(B))))


def scaled_bounds(condition: float, round_off: float, round_off_upright: float) -> dict:
    """The bound of each check for an arm whose mass matrix has condition number up to ``condition`` and whose
    linearizations carry the round-off ``round_off`` (random states) and ``round_off_upright``
    (:func:`linearization_round_off`): :data:`BOUNDS`, each raised to what round-off alone can reach where that
    is more (the accelerations to ``SOLVE_ROUND_OFF * EPS * condition``); the other checks are not scaled."""
    b = dict(BOUNDS)
    b["max_qacc_error"] = max(b["max_qacc_error"], SOLVE_ROUND_OFF * EPS * condition)
    b["max_linearization_error"] = max(b["max_linearization_error"], round_off_upright)
    b["max_linearization_error_random_states"] = max(b["max_linearization_error_random_states"], round_off)
    return b


def distinct_warnings(messages) -> tuple[tuple, int]:
    """``(first of each kind, count of all)`` of MuJoCo's warning messages; messages that differ only in their
    ``Time = ...`` are of one kind."""
    import re

    kinds: dict = {}
    for m in messages:
        kinds.setdefault(re.sub(r"\s*Time = [-+.\deE]+\.?\s*$", "", m), m)
    return tuple(kinds.values()), len(messages)


def random_states(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` random states z (n, 4) and torques tau (n,) from the sampling box."""
    lim = np.array([ANGLE_RANGE, ANGLE_RANGE, VELOCITY_RANGE, VELOCITY_RANGE])
    return rng.uniform(-lim, lim, size=(n, 4)), rng.uniform(-TORQUE_RANGE, TORQUE_RANGE, size=n)


def rel_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-sample relative error of a against the reference b: max-abs difference over max-abs of b."""
    axes = tuple(range(1, a.ndim))
    return np.max(np.abs(a - b), axis=axes) / np.max(np.abs(b), axis=axes)


def linearization_error(A_mj, B_mj, A, B) -> float:
    """Relative error of MuJoCo's linearization (A_mj, B_mj) against the analytic (A, B): the larger of the two
    max-abs differences, each over the max-abs of its reference."""
    return float(max(np.max(np.abs(A_mj - A)) / np.max(np.abs(A)), np.max(np.abs(B_mj - B)) / np.max(np.abs(B))))


def mujoco_linearization(model, data, handles: Handles, z0, tau0: float, *, eps: float = 1e-6):
    """Continuous-time (A, B) at (z0, tau0) from MuJoCo's ``mjd_transitionFD`` (centred differences).

    ``model`` must use MuJoCo's semi-implicit Euler integrator, whose one-step map
    ``v' = v + h a(q, v, u), q' = q + h v'`` gives the continuous derivatives exactly from the velocity rows:
    ``da/dq = Ad[v, q] / h``, ``da/dv = (Ad[v, v] - I) / h``, ``da/du = Bd[v] / h``.
    """
    nv = model.nv
    handles.set_state(model, data, z0)
    data.ctrl[handles.actuators[0]] = tau0
    mujoco.mj_forward(model, data)
    Ad = np.zeros((2 * nv, 2 * nv))
    Bd = np.zeros((2 * nv, model.nu))
    mujoco.mjd_transitionFD(model, data, eps, True, Ad, Bd, None, None)
    h = model.opt.timestep
    rows = nv + handles.dof
    cols = np.concatenate([handles.dof, nv + handles.dof])
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    A[2:, :] = Ad[np.ix_(rows, cols)] / h
    A[2:, 2:] -= np.eye(2) / h
    B = np.zeros((4, 1))
    B[2:, 0] = Bd[rows, handles.actuators[0]] / h
    return A, B


def unforced_energy_drift(model, data, state, energy, e_min: float, *, duration: float) -> dict:
    """Step ``model, data`` (already at the start) for ``duration`` [s] with the controls left as they are, and
    return the relative drift of ``energy`` (states (steps + 1, 2n) -> energies [J]) on the states
    ``state(data)``: ``max_t |E(t) - E(0)| / (E(0) - e_min)`` and the same at the end, with e_min the lowest
    possible energy [J]. The one energy-drift measurement of this check and of :mod:`acrobot_mj.arm.check`.
    """
    timestep = model.opt.timestep
    steps = int(round(duration / timestep))
    z = state(data)
    zs = np.empty((steps + 1, z.shape[0]))
    zs[0] = z
    for i in range(steps):
        mujoco.mj_step(model, data)
        zs[i + 1] = state(data)
    e = energy(zs)
    scale = e[0] - e_min
    return {
        "energy_drift": float(np.max(np.abs(e - e[0])) / scale),
        "energy_final_drift": float(abs(e[-1] - e[0]) / scale),
        "energy_duration_s": duration,
        "energy_timestep_s": timestep,
    }


def energy_drift(params: AcrobotParams = PAPER, *, z0=(math.pi - 1.0, 1.0, 0.0, 0.0), duration: float = 20.0,
                 timestep: float = 1e-3) -> dict:
    """Unforced (tau = 0) RK4 run: relative drift of the total energy of (1)-(2).

    The energy E = qdot' N qdot / 2 + V(q) is evaluated on MuJoCo's states with :func:`dynamics.energy`
    and measured from its lowest possible value ``-(d1 + d2)`` (both links hanging down), so the relative
    drift ``max_t |E(t) - E(0)| / (E(0) + d1 + d2)`` is well defined.
    """
    model = load(params, timestep=timestep, integrator="RK4")
    data = mujoco.MjData(model)
    h = Handles.of(model)
    h.set_state(model, data, z0)
    k = paper_model.coefficients(params)
    return unforced_energy_drift(model, data, h.state, lambda zs: paper_model.energy(zs, params), -(k.d1 + k.d2),
                                 duration=duration)


@dataclass(frozen=True)
class CheckReport:
    """Largest relative errors of MuJoCo against the analytic model (see :func:`run_checks`);
    ``mass_matrix_condition``, the largest condition number of the mass matrix over the samples, and
    ``bounds``, the bound each error is held to (:func:`scaled_bounds`; a bound of :data:`NOT_CHECKABLE` or more
    names the check in ``not_checkable``); ``mujoco_warnings``: the first message of each kind of MuJoCo's
    warnings during the checks (empty when there were none), ``mujoco_warning_count`` all of them."""

    mujoco_version: str
    samples: int
    seed: int | None
    max_mass_matrix_error: float
    max_bias_error: float
    max_qacc_error: float
    max_linearization_error: float
    max_linearization_error_random_states: float
    energy_drift: float
    energy_final_drift: float
    max_energy_error: float
    energy_duration_s: float
    energy_timestep_s: float
    mass_matrix_condition: float = 1.0
    bounds: dict = dataclasses.field(default_factory=lambda: dict(BOUNDS))
    mujoco_warnings: tuple = ()
    mujoco_warning_count: int = 0

    @property
    def not_checkable(self) -> tuple:
        """The checks whose bound leaves no digit to compare (:data:`NOT_CHECKABLE`)."""
        return tuple(k for k, b in self.bounds.items() if b >= NOT_CHECKABLE)

    @property
    def passed(self) -> bool:
        """Every checkable error within its bound and no MuJoCo warning."""
        return not self.mujoco_warnings and all(
            math.isfinite(getattr(self, k)) and getattr(self, k) <= b for k, b in self.bounds.items()
            if k not in self.not_checkable)

    def as_dict(self) -> dict:
        """The fields as JSON data, with ``not_checkable`` and ``passed``; a non-finite number is None."""
        d = asdict(self)
        d["mujoco_warnings"] = list(self.mujoco_warnings)
        d["not_checkable"] = list(self.not_checkable)
        d["passed"] = self.passed
        return {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in d.items()}


def finished(report: CheckReport, messages, condition: float, round_off: float, round_off_upright: float):
    """``report`` with the mass matrix's condition number, the bounds of :func:`scaled_bounds` and MuJoCo's
    warnings (:func:`distinct_warnings`)."""
    warnings, count = distinct_warnings(messages)
    return dataclasses.replace(report, mass_matrix_condition=float(condition), mujoco_warnings=warnings,
                               mujoco_warning_count=count,
                               bounds=scaled_bounds(condition, round_off, round_off_upright))


def run_checks(params: AcrobotParams = PAPER, *, samples: int = 1000, seed: int | None = None,
               energy_duration: float = 20.0, analytic_params: AcrobotParams | None = None) -> CheckReport:
    """Run every cross-check on ``samples`` fresh random states and torques.

    * mass matrix: ``mj_fullM`` vs N(q) of (3);
    * bias: ``qfrc_bias`` vs M + P of (4)-(5);
    * qacc: MuJoCo's forward dynamics vs g(z) + h(z) tau of (6)-(8);
    * linearization: ``mjd_transitionFD`` (made continuous, see :func:`mujoco_linearization`) vs (A, B) of
      :func:`dynamics.linearize`, at the upright target and at ``samples // 10`` random states and torques;
    * energy: MuJoCo's ``data.energy`` vs :func:`dynamics.energy` at the random states, and the unforced drift over ``energy_duration`` s of RK4 at 1 ms.

    MuJoCo's warnings (e.g. an unstable unforced run for an extreme arm, after which MuJoCo resets the state)
    are returned in ``mujoco_warnings``; a report with any warning does not pass.
    """

    with captured_mujoco_warnings() as messages:
        report, *conditioning = _run_checks(params, samples, seed, energy_duration, analytic_params)
        return finished(report, messages, *conditioning)


def _run_checks(params, samples, seed, energy_duration, analytic_params) -> CheckReport:
    ana = params if analytic_params is None else analytic_params
    if isinstance(samples, bool) or not isinstance(samples, int) or not 1 <= samples <= MAX_SAMPLES:
        raise ParameterError(f"samples must be an integer in [1, {MAX_SAMPLES}], got {samples!r}")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ParameterError(f"seed must be an integer >= 0 or None, got {seed!r}")
    rng = np.random.default_rng(seed)
    z, tau = random_states(samples, rng)
    model = load(params)
    data = mujoco.MjData(model)
    h = Handles.of(model)
    M = np.empty((samples, 2, 2))
    bias = np.empty((samples, 2))
    acc = np.empty((samples, 2))
    mj_energy = np.empty(samples)
    for i in range(samples):
        h.set_state(model, data, z[i])
        data.ctrl[h.actuators[0]] = tau[i]
        mujoco.mj_forward(model, data)
        M[i] = h.mass_matrix(model, data)
        bias[i] = data.qfrc_bias[h.dof]
        acc[i] = data.qacc[h.dof]
        mj_energy[i] = data.energy.sum()  # potential + kinetic; the shoulder is at the world origin

    # a 1 s timestep: the velocity rows of the Euler map are exact for any h, and a large h keeps the
    # division by h from amplifying the round-off of the finite differences
    euler = load(params, integrator="Euler", timestep=1.0)
    edata = mujoco.MjData(euler)
    eh = Handles.of(euler)

    M_ana = paper_model.mass_matrix(z[:, :2], ana)
    condition = float(np.max(np.linalg.cond(M_ana)))

    def lin_error(z0, tau0) -> tuple[float, float]:
        A_mj, B_mj = mujoco_linearization(euler, edata, eh, z0, tau0)
        A, B = paper_model.linearize(ana, z0, tau0)
        a = paper_model.qacc(np.asarray(z0, dtype=float)[None], np.atleast_1d(tau0), ana)[0]
        return (linearization_error(A_mj, B_mj, A, B),
                linearization_round_off(np.asarray(z0)[2:], a, condition, A, B, h=euler.opt.timestep))

    lin_random, round_off = np.max([lin_error(z[i], tau[i]) for i in range(max(1, samples // 10))], axis=0)
    lin_upright, round_off_upright = lin_error(np.zeros(4), 0.0)
    energy = energy_drift(params, duration=energy_duration)
    E = paper_model.energy(z, ana)
    return CheckReport(
        mujoco_version=mujoco.__version__,
        samples=samples,
        seed=seed,
        max_mass_matrix_error=float(rel_error(M, M_ana).max()),
        max_bias_error=float(rel_error(bias, paper_model.bias(z[:, :2], z[:, 2:], ana)).max()),
        max_qacc_error=float(rel_error(acc, paper_model.qacc(z, tau, ana)).max()),
        max_energy_error=float(np.max(np.abs(mj_energy - E)) / np.max(np.abs(E))),
        max_linearization_error=lin_upright,
        max_linearization_error_random_states=float(lin_random),
        **energy,
    ), condition, float(round_off), round_off_upright
