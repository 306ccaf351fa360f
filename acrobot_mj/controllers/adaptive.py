"""robust2 (:class:`RobustController`): the TVLQR swing-up along the paper's plan
(:class:`acrobot_mj.controllers.tvlqr.TVLQRController`) fed by a state estimator
(:class:`acrobot_mj.controllers.estimator.StateEstimator`), with a balancer on the partially feedback-linearized
arm redesigned on the model identified during the run (:class:`acrobot_mj.controllers.identifier.ModelIdentifier`),
and an energy-based recovery.

The measurements behind the defaults, and what was tried and dropped, are in ``docs/research/log.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from acrobot_mj._jit import entry_point, jitable
from acrobot_mj.arm import paper_model
from acrobot_mj.arm.params import PAPER, AcrobotParams
from acrobot_mj.controllers.paper import (PAPER_POLES, SwitchEvent, damped_pfl_torque, place_gain,
                                          pole_placement_torque, validate_poles, wrap_angle)
from acrobot_mj.controllers.base import saturate
from acrobot_mj.controllers.tvlqr import (TVLQRController, diag_weights, positive_value, pfl_linearize,
                                          swing_up_kernel)
from acrobot_mj.errors import ParameterError
from acrobot_mj.controllers.energy import SpongController, cost_to_go_kernel, spong_kernel
from acrobot_mj.controllers.estimator import (STATE_NAMES as ESTIMATOR_STATE, StateEstimator, nominal_rate,
                                              record_kernel, update_kernel)
from acrobot_mj.controllers.identifier import COUNT_NAMES, ModelIdentifier, add_kernel, gap_kernel

__all__ = ["RobustController", "critical_shoulder_damping", "ROBUST_BALANCERS", "robust_balancing_kernel",
           "start_kernel", "call_kernel", "STATE_NAMES", "STEP_NAMES", "RETUNE", "SWITCHED", "GROW"]

#: balancers of :class:`RobustController`: pole placement on the feedback-linearized arm, or the torque LQR
ROBUST_BALANCERS = ("pfl", "lqr")


def critical_shoulder_damping(params: AcrobotParams = PAPER) -> tuple[float, float]:
    """``(beta, s)``: the viscous shoulder damping beta [N m s/rad] at which the upright can be stabilized by no
    controller of the elbow, and the unstable mode s [1/s] that it leaves.

    Linearized at the upright, the shoulder row of (1) with damping beta reads
    ``N11 s^2 q1 + beta s q1 - (d1 + d2) q1 = (d2 - N12 s^2) q2``: the elbow acts on the shoulder through a
    transfer function with the zero ``s = sqrt(d2 / N12)`` in the right half plane, and the falling shoulder has
    the unstable pole ``p(beta)``, the positive root of ``N11 p^2 + beta p - (d1 + d2)``. Where the two meet,
    ``beta = (d1 + d2 - N11 s^2) / s``, the unstable mode is uncontrollable from the elbow (PBH rank test on
    :func:`pfl_linearize`): every gain leaves it in place, and no single gain is stable on both sides of it
    (the sign of the elbow's gain has to flip). Coulomb friction on the shoulder acts like a damping that takes
    every value as the shoulder velocity goes through zero, which is why no linear balancer removes the
    limit cycle it causes. For the paper's (21): beta = 2.38 N m s/rad, s = 2.05 1/s.
    """
    k = paper_model.coefficients(params)
    n11, n12, _ = paper_model.inertia_terms(0.0, k)
    s = math.sqrt(k.d2 / n12)
    return float((k.d1 + k.d2 - n11 * s * s) / s), float(s)


@numba.njit(cache=True, error_model="numpy")
def robust_balancing_kernel(q1, q2, qd1, qd2, K0, K1, K2, K3, pfl, k, b1, b2):
    """:meth:`RobustController.balancing_torque` compiled (the same operations; also the compiled callback's)."""
    u = pole_placement_torque(q1, q2, qd1, qd2, K0, K1, K2, K3)
    if not pfl:
        return u
    return damped_pfl_torque(q1, q2, qd1, qd2, u, k, b1, b2)


@jitable
def _wrapped_cost(q1, q2, qd1, qd2, S):
    """:meth:`RobustController.cost_to_go` compiled: ``x' S x`` of the state with its angles wrapped."""
    return cost_to_go_kernel(wrap_angle(q1), wrap_angle(q2), qd1, qd2, S)


#: the controller's array (:attr:`RobustController.state`, float64): its settings (flags 1/0; a missing limit inf),
#: the recovery's gains, the plan's grid step [s] and intervals, the nominal coefficients, the recovery LQR's gain
#: K, then its state: the mode, the
#: recoveries, whether a step has begun and had its first call, whether a fit is in use, the time balanced since
#: the last attempt at a fit [s], the previous measured angles and step [s], the steps in the torque ring, then what
#: the compiled callback reads (:data:`STEP_NAMES`), then the rings of the last steps' first torques and modes
STATE_NAMES = ("estimate", "identify", "pfl", "t_f", "has_leave", "leave", "enter", "has_retune", "retune_every",
               "abort", "limit", "timestep", "recovery_limit", "k_e", "k_p", "k_d", "E_desired", "dt", "grid", "ka",
               "kb", "kc", "kd1", "kd2", "K_1", "K_2", "K_3", "K_4", "mode", "recoveries", "begun", "called",
               "fitted", "unfit", "has_zm", "zm_1", "zm_2", "hm", "ring")
#: the numbers of a step, from its start and its first call: the estimate and its nominal rate, the torque and mode,
#: the balancer's gain, coefficients and damping
STEP_NAMES = ("t0", "z0_1", "z0_2", "z0_3", "z0_4", "dz_1", "dz_2", "dz_3", "dz_4", "tau", "mode0", "Kb_1", "Kb_2",
              "Kb_3", "Kb_4", "kb_a", "kb_b", "kb_c", "kb_d1", "kb_d2", "b1", "b2")
RING = 64  # steps of first torques and modes kept (more than the estimator's largest delay + 1)
_I = {name: i for i, name in enumerate(STATE_NAMES + STEP_NAMES)}
(_EST, _IDENT, _PFL, _TF, _HAS_LEAVE, _LEAVE, _ENTER, _HAS_RETUNE, _RETUNE, _ABORT, _LIMIT, _TIMESTEP, _RLIM, _KE,
 _DT, _GRID, _KA, _RK, _MODE, _RECOV, _BEGUN, _CALLED, _FITTED, _UNFIT, _HAS_ZM, _ZM, _HM, _NRING) = (
    _I[n] for n in ("estimate", "identify", "pfl", "t_f", "has_leave", "leave", "enter", "has_retune",
                    "retune_every", "abort", "limit", "timestep", "recovery_limit", "k_e", "dt", "grid", "ka", "K_1",
                    "mode", "recoveries", "begun", "called", "fitted", "unfit", "has_zm", "zm_1", "hm", "ring"))
_OUT = len(STATE_NAMES)
_T0, _Z0, _DZ, _TAU0, _MODE0, _KB, _KBAL, _B = (_I[n] for n in ("t0", "z0_1", "dz_1", "tau", "mode0", "Kb_1", "kb_a",
                                                                  "b1"))
_DELAY_E, _KA_E = ESTIMATOR_STATE.index("delay"), ESTIMATOR_STATE.index("ka")
_ADDED_I, _CAP_I = COUNT_NAMES.index("added"), COUNT_NAMES.index("cap")
_TAUS = _OUT + len(STEP_NAMES)
_MODES = _TAUS + RING
STATE_SIZE = _MODES + RING
#: what :func:`start_kernel` asks of Python: a redesign (:meth:`RobustController._retune`), the switch event, room for
#: the identifier's next sample
RETUNE, SWITCHED, GROW = 1, 2, 4
_UNUSED = (0.0, 0.0, 0.0, 0.0)  # the measurement passed to call_kernel when it uses the estimate


@jitable
def _coefficients(c, at):
    return paper_model.Coefficients(c[at], c[at + 1], c[at + 2], c[at + 3], c[at + 4])


@jitable
def _mode_torque(c, S, plan_z, plan_v, gains, t, mode, z0, z1, z2, z3):
    """The torque [N m] of ``mode`` at time t [s] and estimate z, before the torque limit: the plan's swing-up, the
    balancer, or the recovery (the elbow angle wrapped: its PFL part drives q2 to the nearest multiple of 2 pi)."""
    if mode == 0:
        return swing_up_kernel(t, z0, z1, z2, z3, plan_z, plan_v, gains, c[_TF], c[_DT], int(c[_GRID]),
                               _coefficients(c, _KA))
    if mode == 1:
        return robust_balancing_kernel(z0, z1, z2, z3, c[_KB], c[_KB + 1], c[_KB + 2], c[_KB + 3], c[_PFL] != 0.0,
                                       _coefficients(c, _KBAL), c[_B], c[_B + 1])
    u, _ = spong_kernel(z0, wrap_angle(z1), z2, z3, c[_RK:_RK + 4], S, -math.inf, c[_RLIM], _coefficients(c, _KA),
                        c[_KE], c[_KE + 1], c[_KE + 2], c[_KE + 3])
    return u


@jitable
def _observe(c, est, counts, store, m0, m1, h):
    """Give the identifier the previous measurement with the torque that acted at its (delayed) time, if that
    torque came from the swing-up or the balancer (the recovery's saturated, fast-switching torque is left out:
    within a step it varies too much for the difference formulas); GROW when its store is then full."""
    if c[_IDENT] == 0.0:
        return 0
    d = int(est[_DELAY_E]) if c[_EST] != 0.0 else 0
    n = int(c[_NRING])
    if c[_HAS_ZM] != 0.0 and d >= 0 and n >= d + 1:
        i = (n - (d + 1)) % RING
        if c[_MODES + i] == 2.0:
            gap_kernel(counts)
        else:
            add_kernel(counts, store, c[_ZM], c[_ZM + 1], c[_HM], c[_TAUS + i])
    c[_HAS_ZM], c[_ZM], c[_ZM + 1], c[_HM] = 1.0, m0, m1, h
    cap = int(counts[_CAP_I])
    kept = min(int(counts[_ADDED_I]), cap)
    return GROW if kept >= store.shape[0] and store.shape[0] < cap else 0


@jitable
def start_kernel(c, est, counts, store, S, t, m0, m1, m2, m3):
    """:meth:`RobustController.begin_step` on the arrays of the controller (c), its estimator and identifier, with
    the measurement m at time t [s]: the estimate, the identifier's sample, the mode. Returns the flags of what
    Python has to do (:data:`RETUNE`, :data:`SWITCHED`, :data:`GROW`)."""
    h = c[_TIMESTEP]
    if c[_BEGUN] != 0.0:
        h = t - c[_T0]
        if 1e-12 > h:  # max(t - t0, 1e-12) as Python takes it
            h = 1e-12
    if c[_CALLED] != 0.0:
        n = int(c[_NRING])
        c[_TAUS + n % RING], c[_MODES + n % RING] = c[_TAU0], c[_MODE0]
        c[_NRING] = n + 1
    if c[_EST] != 0.0:
        z0, z1, z2, z3 = update_kernel(est, m0, m1, m2, m3, h)
    else:
        z0, z1, z2, z3 = m0, m1, m2, m3
    flags = _observe(c, est, counts, store, m0, m1, h)
    retune = c[_IDENT] != 0.0
    mode = c[_MODE]
    if mode == 0.0 and t >= c[_TF]:
        flags |= SWITCHED
        c[_MODE] = 1.0 if c[_HAS_LEAVE] == 0.0 or _wrapped_cost(z0, z1, z2, z3, S) <= c[_LEAVE] else 2.0
        if c[_MODE] == 1.0 and retune:
            flags |= RETUNE
    elif mode == 1.0 and c[_HAS_LEAVE] != 0.0 and _wrapped_cost(z0, z1, z2, z3, S) > c[_LEAVE]:
        c[_MODE], c[_RECOV] = 2.0, c[_RECOV] + 1.0
    elif mode == 2.0 and _wrapped_cost(z0, z1, z2, z3, S) < c[_ENTER]:
        c[_MODE] = 1.0
        if retune:
            flags |= RETUNE
    elif mode == 1.0 and c[_HAS_RETUNE] != 0.0 and c[_FITTED] == 0.0:
        c[_UNFIT] += h
        if c[_UNFIT] >= c[_RETUNE] - 1e-9 and retune:
            flags |= RETUNE
    c[_BEGUN], c[_CALLED], c[_T0] = 1.0, 0.0, t
    c[_Z0], c[_Z0 + 1], c[_Z0 + 2], c[_Z0 + 3] = z0, z1, z2, z3
    return flags


@jitable
def call_kernel(c, est, S, plan_z, plan_v, gains, t, m0, m1, m2, m3):
    """:meth:`RobustController.__call__` after the step's start: ``(tau [N m], mode)`` at time t [s] (m the
    measured state, used without the estimator); on the step's first call it also records the torque and the
    estimate's nominal rate."""
    first = c[_CALLED] == 0.0
    if c[_EST] == 0.0:
        z0, z1, z2, z3 = m0, m1, m2, m3
    elif first or t == c[_T0]:
        z0, z1, z2, z3 = c[_Z0], c[_Z0 + 1], c[_Z0 + 2], c[_Z0 + 3]
    else:  # a later RK4 stage of the step: the step-start estimate moved on at its nominal rate
        s = t - c[_T0]
        z0, z1, z2, z3 = (c[_Z0] + s * c[_DZ], c[_Z0 + 1] + s * c[_DZ + 1], c[_Z0 + 2] + s * c[_DZ + 2],
                          c[_Z0 + 3] + s * c[_DZ + 3])
    mode = int(c[_MODE])
    tau = _mode_torque(c, S, plan_z, plan_v, gains, t, mode, z0, z1, z2, z3)
    if mode == 0 and first and abs(tau) > c[_ABORT]:
        c[_MODE], c[_RECOV] = 2.0, c[_RECOV] + 1.0
        tau = _mode_torque(c, S, plan_z, plan_v, gains, t, 2, z0, z1, z2, z3)
    tau = saturate(tau, c[_LIMIT])
    if first:
        c[_CALLED], c[_TAU0], c[_MODE0] = 1.0, tau, c[_MODE]
        if c[_EST] != 0.0:
            record_kernel(est, tau)
            d = nominal_rate(z0, z1, z2, z3, tau, _coefficients(est, _KA_E))
            c[_DZ], c[_DZ + 1], c[_DZ + 2], c[_DZ + 3] = d[0], d[1], d[2], d[3]
    return tau, int(c[_MODE])


@numba.njit(cache=True, error_model="numpy")
def _start(c, est, counts, store, S, t, m0, m1, m2, m3):
    return start_kernel(c, est, counts, store, S, t, m0, m1, m2, m3)


@numba.njit(cache=True, error_model="numpy")
def _call(c, est, S, plan_z, plan_v, gains, t, m0, m1, m2, m3):
    return call_kernel(c, est, S, plan_z, plan_v, gains, t, m0, m1, m2, m3)


#: :func:`robust_balancing_kernel`'s machine code, called without numba's type dispatch (filled by the first controller)
_COMPILED: dict = {}


@dataclass
class RobustController:
    """robust2: the TVLQR swing-up along the paper's plan (:class:`TVLQRController`) fed by a state estimator,
    with a balancer on the feedback-linearized arm redesigned on the model identified during the run, and an
    energy-based recovery swing-up (benchmark name ``robust2``).

    Parts added to :class:`TVLQRController` (what each was measured to do: ``docs/research/log.md``):

    * a :class:`StateEstimator` (``estimate``): the current state from delayed measurements with noisy
      velocities, on the nominal model;
    * the balancer: ``balancer="pfl"`` places ``balance_poles`` on the partially feedback-linearized arm (input
      v = q2ddot, :func:`pfl_linearize`) and makes it exact on the model by ``tau = (v - g2) / h2``
      (:meth:`balancing_torque`); "lqr" is the torque LQR with ``Q_balance``, ``R_balance``;
    * identification (``identify``): a :class:`ModelIdentifier` fits (a, b, c, d1, d2) and the joint friction to
      the measured motion; each entry into balancing redesigns the "pfl" balancer (gain and cancellation) on an
      accepted fit, with ``identify_damping`` also for the identified joint damping (placed on the damped arm,
      cancelled by :func:`acrobot_mj.controllers.paper.damped_pfl_torque`); while no fit is accepted it is retried every
      ``retune_every`` seconds of balancing;
    * a recovery: when balancing leaves the region ``x' S x > leave`` (S the cost-to-go of the LQR with
      ``Q_balance``, ``R_balance``), the energy-shaping swing-up of :class:`acrobot_mj.controllers.energy.SpongController`
      (limited to ``recovery_limit``) takes over until ``x' S x < enter``; a planned swing-up whose TVLQR asks
      for more than ``abort_torque`` hands over to it at once.

    Args:
      params: the controller's nominal model. tvlqr: keyword arguments of the :class:`TVLQRController` plan.
      estimate: use the :class:`StateEstimator`; False feeds the measured state through.
      velocity_weight: weight of the measured velocities in the estimate, in [0, 1] (0: angle increments only).
      balancer: "pfl" (pole placement on the feedback-linearized arm, the default) or "lqr" (the torque LQR with
        Q_balance, R_balance).
      balance_poles: closed-loop poles of the "pfl" balancer [1/s] (default: the paper's (-3, -4, -5, -6)).
      identify: redesign the "pfl" balancer on the identified model at each entry into balancing (the "lqr"
        balancer is never redesigned).
      identify_damping: include the identified joint damping in that design (and cancel it in the torque).
      retune_every: while no fit is accepted, retry it every this many seconds of balancing [s]; None: only at
        each entry.
      Q_balance, R_balance: LQR weights (on q1, q2, q1dot, q2dot [1/rad^2, s^2/rad^2] and on the torque
        [1/(N m)^2]) of the recovery law's balancing LQR; its cost-to-go ``x' S x`` [-] decides the mode.
      leave: cost-to-go above which balancing gives up for the recovery [-]; None: never.
      enter: cost-to-go below which the recovery hands back to balancing [-].
      recovery_limit: torque limit of the recovery swing-up [N m]; k_e [s], k_p [1/s^2], k_d [1/s]: its
        energy-shaping and collocated-PFL gains.
      abort_torque: planned-swing-up torque [N m] above which the plan is abandoned for the recovery; None: never.
      torque_limit: saturation of every torque [N m], or None.
      timestep: the physics step assumed before the second step is seen [s].

    Everything it remembers from step to step is in float arrays (:attr:`state`, the estimator's and the
    identifier's), which the compiled :func:`start_kernel` (once per step) and :func:`call_kernel` (every call)
    update; Python runs the redesigns (:meth:`identifier.solve <ModelIdentifier.solve>`, the pole placement).

    Modes (``phases``): 0 the planned swing-up (t < t_f), 1 balancing, 2 recovery. The mode is chosen once per
    physics step (in :meth:`begin_step`, or at a call with a new time when no runner calls it). ``recoveries``
    counts the hand-overs to the recovery. At the nominal model it is the paper's run: switch at t_f = 4.108 s,
    inside (13) from 4.356 s, peak 282 N m.
    """

    params: AcrobotParams = PAPER
    tvlqr: dict = field(default_factory=dict)
    estimate: bool = True
    velocity_weight: float = 0.0
    balancer: str = "pfl"
    balance_poles: tuple = PAPER_POLES
    identify: bool = True
    identify_damping: bool = True
    retune_every: float | None = 0.2
    Q_balance: tuple = (10.0, 10.0, 1.0, 1.0)
    R_balance: float = 1.0
    leave: float | None = 1e6
    enter: float = 1e3
    recovery_limit: float = 280.0
    k_e: float = 5.0
    k_p: float = 50.0
    k_d: float = 5.0
    abort_torque: float | None = 500.0
    torque_limit: float | None = None
    timestep: float = 2e-3

    phases = ("swing-up", "balancing", "recovery")

    def __post_init__(self) -> None:
        for name in ("R_balance", "enter", "recovery_limit", "k_e", "k_p", "k_d", "timestep"):
            setattr(self, name, positive_value(name, getattr(self, name)))
        for name in ("leave", "abort_torque", "torque_limit", "retune_every"):
            if getattr(self, name) is not None:
                setattr(self, name, positive_value(name, getattr(self, name)))
        if not 0.0 <= float(self.velocity_weight) <= 1.0:
            raise ParameterError(f"velocity_weight must be in [0, 1], got {self.velocity_weight!r}")
        for name in ("estimate", "identify", "identify_damping"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"{name} must be True or False, got {getattr(self, name)!r}")
        self.balance_poles = tuple(complex(x) if complex(x).imag else float(complex(x).real)
                                   for x in validate_poles(self.balance_poles))
        self.plan = TVLQRController(params=self.params, **self.tvlqr)
        # the recovery law's LQR (Q_balance, R_balance) is the balancer; its cost-to-go decides the mode
        self.recovery = SpongController(params=self.params, torque_limit=self.recovery_limit, k_e=self.k_e,
                                        k_p=self.k_p, k_d=self.k_d, Q=tuple(diag_weights("Q_balance", self.Q_balance)),
                                        R=self.R_balance)
        self.S = self.recovery.S
        if self.balancer not in ROBUST_BALANCERS:
            raise ParameterError(f"balancer must be one of {ROBUST_BALANCERS}, got {self.balancer!r}")
        if self.balancer == "pfl":  # v = q2ddot = -K_v (z - z*), tau = (v - g2) / h2
            self.K_balance = place_gain(*pfl_linearize(self.params, np.zeros(4), 0.0), self.balance_poles)
        else:  # tau = -K_b (z - z*), the recovery law's LQR
            self.K_balance = self.recovery.K
        self._Kb_nominal = tuple(float(x) for x in self.K_balance)
        self.estimator = StateEstimator(self.params, velocity_weight=self.velocity_weight)
        self.identifier = ModelIdentifier(self.params)
        self._k = paper_model.coefficients(self.params)
        plan, rec = self.plan, self.recovery
        self._arrays = tuple(np.ascontiguousarray(x, dtype=float) for x in (self.S, plan.plan_z, plan.plan_v,
                                                                           plan.gains))
        settings = dict(estimate=self.estimate, identify=self.identify and self.balancer == "pfl",
                        pfl=self.balancer == "pfl", t_f=plan.t_f, has_leave=self.leave is not None,
                        leave=0.0 if self.leave is None else self.leave, enter=self.enter,
                        has_retune=self.retune_every is not None,
                        retune_every=0.0 if self.retune_every is None else self.retune_every,
                        abort=math.inf if self.abort_torque is None else self.abort_torque,
                        limit=math.inf if self.torque_limit is None else self.torque_limit, timestep=self.timestep,
                        recovery_limit=self.recovery_limit, k_e=rec.k_e, k_p=rec.k_p, k_d=rec.k_d,
                        E_desired=rec.E_desired, dt=plan._dt, grid=plan._n)
        settings.update(zip(("ka", "kb", "kc", "kd1", "kd2"), self._k))
        settings.update(zip(("K_1", "K_2", "K_3", "K_4"), np.asarray(rec.K, dtype=float).ravel()))
        self._settings = np.array([float(settings[name]) for name in STATE_NAMES[:_MODE]])
        self.t_f = self.plan.t_f
        self.reset()
        if not _COMPILED:  # compiled (or loaded) on copies of the new state
            _COMPILED["balance"] = entry_point(robust_balancing_kernel, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, True,
                                               self._k, 0.0, 0.0)
            ident = self.identifier
            c, est = self.state.copy(), self.estimator.state.copy()
            arrays = (est, ident.counts.copy(), ident.store.copy(), *self._arrays)
            _COMPILED["start"] = entry_point(_start, c, *arrays[:4], 0.0, 0.0, 0.0, 0.0, 0.0)
            _COMPILED["call"] = entry_point(_call, c, est, *self._arrays, 0.0, 0.0, 0.0, 0.0, 0.0)

    @property
    def switch(self):
        return self.plan.switch

    @property
    def trajectory(self):
        return self.plan.trajectory

    def reset(self) -> None:
        """A new run: swing-up mode, empty estimator."""
        self.plan.reset()
        self.estimator.reset()
        self.identifier.reset()
        self.state = np.zeros(STATE_SIZE)  # laid out as STATE_NAMES, STEP_NAMES, then the rings
        self.state[:_MODE] = self._settings
        self._hooked = False
        self.identification = None  # the fit in use by the balancer (None: the nominal model)
        self._use(self._Kb_nominal, self._k, (0.0, 0.0))  # the joint damping [N m s/rad] designed on and cancelled

    def _use(self, K, k, damping) -> None:
        """The balancer's gain, the coefficients and the joint damping it is designed on."""
        self._Kb, self._k_bal, self._damping = K, k, damping
        c = self.state
        c[_KB:_KB + 4], c[_KBAL:_KBAL + 5], c[_B:_B + 2] = K, k, damping

    @property
    def mode(self) -> int:
        """The mode of the current step (0 the planned swing-up, 1 balancing, 2 recovery)."""
        return int(self.state[_MODE])

    @property
    def recoveries(self) -> int:
        """The hand-overs to the recovery (from balancing or an aborted plan)."""
        return int(self.state[_RECOV])

    def cost_to_go(self, z) -> float:
        """The balancing LQR's cost-to-go ``x' S x`` of the wrapped state [-]."""
        return self.recovery.cost_to_go(z)

    def balancing_torque(self, z) -> float:
        """The balancer's torque [N m] at state z: "pfl" ``tau = (v - g2) / h2`` with ``v = -K (z - z*)``, "lqr"
        ``tau = -K (z - z*)``; z* the nearest upright equilibrium, K = :attr:`K_balance`."""
        K, (b1, b2) = self._Kb, self._damping  # -K (z - z*), then the damped PFL
        return _COMPILED["balance"](z[0], z[1], z[2], z[3], K[0], K[1], K[2], K[3], self.balancer == "pfl",
                                    self._k_bal, b1, b2)  # the entry point converts the numbers to floats

    def begin_step(self, t: float, z) -> None:
        """Once per physics step with the measured state: update the estimate and the mode."""
        self._hooked = True
        self._start_step(t, z)

    def hook(self) -> None:
        """Declare that a runner begins every physics step (:meth:`begin_step`, or the compiled callback's step
        loop, :func:`start_kernel` on :attr:`kernel_arrays` then :meth:`handle`): a call never begins one."""
        self._hooked = True

    @property
    def kernel_arrays(self) -> tuple:
        """``(state, estimator state, S, plan_z, plan_v, gains)``: the arrays :func:`start_kernel` and
        :func:`call_kernel` compute on (the identifier's ``counts`` and ``store`` besides), valid until
        :meth:`reset`."""
        return (self.state, self.estimator.state, *self._arrays)

    def _start_step(self, t: float, z) -> None:
        z0, z1, z2, z3 = z  # numbers: the entry point converts them as float() does
        ident = self.identifier
        flags = _COMPILED["start"](self.state, self.estimator.state, ident.counts, ident.store, self._arrays[0],
                                   float(t), z0, z1, z2, z3)
        if flags:
            self.handle(flags, t)

    def handle(self, flags: int, t: float) -> None:
        """What the start of the step at time t [s] leaves to Python (the ``flags`` :func:`start_kernel` returns):
        the switch event, the redesign, room for the identifier's next sample."""
        if flags & SWITCHED:
            self.plan.switch = SwitchEvent(float(t), tuple(self.state[_Z0:_Z0 + 4].tolist()))
        if flags & RETUNE:
            self._retune()
        if flags & GROW:
            self.identifier.grow()

    def _retune(self) -> None:
        """On entering balancing (and every ``retune_every`` s of balancing while no fit is accepted): redesign the
        balancer on the identified model -- coefficients and, with ``identify_damping``, the joint damping (the
        gain placed on the damped shoulder, the damping cancelled in the torque) -- when the fit is accepted."""
        if not (self.identify and self.balancer == "pfl"):
            return
        self.state[_UNFIT] = 0.0
        fit = self.identifier.solve()
        if fit is None or not fit.accepted:
            return
        damping = tuple(max(float(b), 0.0) for b in fit.damping) if self.identify_damping else (0.0, 0.0)
        try:
            K = place_gain(*pfl_linearize(fit.coefficients, np.zeros(4), 0.0, damping[0]), self.balance_poles)
        except ParameterError:  # the identified arm is not controllable enough for these poles: keep the last
            return
        self.identification = fit
        self.state[_FITTED] = 1.0
        self._use(tuple(float(x) for x in K), fit.coefficients, damping)

    def __call__(self, t: float, z) -> tuple[float, int]:
        """Torque [N m] and mode at time t [s]; z the measured state (used through the estimator)."""
        c = self.state
        if not self._hooked and (c[_BEGUN] == 0.0 or t != c[_T0]):
            self._start_step(t, z)
        z0, z1, z2, z3 = z if c[_EST] == 0.0 else _UNUSED  # with the estimator the estimate stands for z
        return _COMPILED["call"](c, self.estimator.state, *self._arrays, float(t), z0, z1, z2, z3)
