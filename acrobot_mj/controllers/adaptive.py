"""robust2 (:class:`RobustController`): the TVLQR swing-up along the paper's plan
(:class:`acrobot_mj.controllers.tvlqr.TVLQRController`) fed by a state estimator
(:class:`acrobot_mj.controllers.estimator.StateEstimator`), with a balancer on the partially feedback-linearized
arm redesigned on the model identified during the run (:class:`acrobot_mj.controllers.identifier.ModelIdentifier`),
and an energy-based recovery.

The measurements behind the defaults, and what was tried and dropped, are in ``docs/research/log.md``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numba
import numpy as np

from acrobot_mj._jit import entry_point
from acrobot_mj.arm import paper_model
from acrobot_mj.arm.params import PAPER, AcrobotParams
from acrobot_mj.controllers.paper import (PAPER_POLES, SwitchEvent, damped_pfl_torque, place_gain,
                                          pole_placement_torque, validate_poles, wrap_angle)
from acrobot_mj.controllers.tvlqr import TVLQRController, diag_weights, positive_value, pfl_linearize
from acrobot_mj.errors import ParameterError
from acrobot_mj.controllers.energy import SpongController, cost_to_go_kernel
from acrobot_mj.controllers.estimator import StateEstimator, float_tuple
from acrobot_mj.controllers.identifier import ModelIdentifier

__all__ = ["RobustController", "critical_shoulder_damping", "ROBUST_BALANCERS", "robust_balancing_kernel"]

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


@numba.njit(cache=True, error_model="numpy")
def _wrapped_cost(q1, q2, qd1, qd2, S):
    """:meth:`RobustController.cost_to_go` compiled: ``x' S x`` of the state with its angles wrapped."""
    return cost_to_go_kernel(wrap_angle(q1), wrap_angle(q2), qd1, qd2, S)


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
        if not _COMPILED:
            _COMPILED["balance"] = entry_point(robust_balancing_kernel, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, True,
                                               self._k, 0.0, 0.0)
            _COMPILED["cost"] = entry_point(_wrapped_cost, 0.0, 0.0, 0.0, 0.0, np.eye(4))
        self.t_f = self.plan.t_f
        self.reset()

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
        self.mode = 0
        self.recoveries = 0  # hand-overs to the recovery (from balancing or an aborted plan)
        self._t0 = None  # start time of the current step [s]
        self._z0 = None  # state estimate at the step start
        self._dz = None  # its nominal rate under the step's torque
        self._tau0 = None
        self._hooked = False
        self.identifier.reset()
        self.identification = None  # the fit in use by the balancer (None: the nominal model)
        self._Kb, self._k_bal = self._Kb_nominal, self._k
        self._damping = (0.0, 0.0)  # joint damping [N m s/rad] the balancer is designed on and cancels
        self._unfit = 0.0  # time balanced [s] since the last attempt at a fit, while none is accepted
        self._taus: deque = deque(maxlen=64)  # first-stage torque of the most recent steps [N m]
        self._modes: deque = deque(maxlen=64)  # and the mode that computed it
        self._zm = None  # the previous step's measurement

    def cost_to_go(self, z) -> float:
        """The balancing LQR's cost-to-go ``x' S x`` of the wrapped state [-]."""
        return self.recovery.cost_to_go(z)

    def _cost(self, z) -> float:
        """:meth:`cost_to_go` of a 4-tuple of floats, compiled (the same number)."""
        return _COMPILED["cost"](z[0], z[1], z[2], z[3], self.S)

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

    def start_step(self, t: float, z, control: bool = True) -> tuple | None:
        """:meth:`begin_step` and then, with ``control``, the step's first call, for a runner that computes the
        step's later stages itself (the compiled callback's robust2 kind; needs ``estimate``): returns the numbers
        they are computed from, in the order of :data:`acrobot_mj.sim._callback.ROBUST2_STEP` -- the step's start
        time t0 [s], the estimate z0 there and its nominal rate dz, the torque [N m] and the mode, the balancer's
        gain, coefficients and damping [N m s/rad] -- or None without ``control``."""
        self.begin_step(t, z)
        if not control:
            return None
        tau, mode = self(t, z)
        return (self._t0, *self._z0, *self._dz, tau, mode, *self._Kb, *self._k_bal, *self._damping)

    def _start_step(self, t: float, z) -> None:
        h = self.timestep if self._t0 is None else max(t - self._t0, 1e-12)
        if self._tau0 is not None:
            self._taus.append(self._tau0)
            self._modes.append(self._mode0)
        z = float_tuple(z)
        ze = self.estimator.update(z, h) if self.estimate else z
        self._observe(z, h)
        if self.mode == 0 and t >= self.t_f:
            self.plan.switch = SwitchEvent(float(t), ze)
            self.mode = 1 if self.leave is None or self._cost(ze) <= self.leave else 2
            if self.mode == 1:
                self._retune()
        elif self.mode == 1 and self.leave is not None and self._cost(ze) > self.leave:
            self.mode, self.recoveries = 2, self.recoveries + 1
        elif self.mode == 2 and self._cost(ze) < self.enter:
            self.mode = 1
            self._retune()
        elif self.mode == 1 and self.retune_every is not None and self.identification is None:
            self._unfit += h
            if self._unfit >= self.retune_every - 1e-9:
                self._retune()
        self._t0, self._z0, self._tau0 = t, ze, None

    def _observe(self, z, h: float) -> None:
        """Give the identifier the previous measurement with the torque that acted at its (delayed) time, if that
        torque came from the swing-up or the balancer (the recovery's saturated, fast-switching torque is left
        out: within a step it varies too much for the difference formulas)."""
        if not (self.identify and self.balancer == "pfl"):
            return
        d = self.estimator.delay_steps if self.estimate else 0
        if self._zm is not None and d is not None and len(self._modes) >= d + 1:
            if self._modes[-(d + 1)] == 2:
                self.identifier.gap()
            else:
                self.identifier.add(self._zm[:2], self._hm, self._taus[-(d + 1)])
        self._zm, self._hm = z, h

    def _retune(self) -> None:
        """On entering balancing (and every ``retune_every`` s of balancing while no fit is accepted): redesign the
        balancer on the identified model -- coefficients and, with ``identify_damping``, the joint damping (the
        gain placed on the damped shoulder, the damping cancelled in the torque) -- when the fit is accepted."""
        if not (self.identify and self.balancer == "pfl"):
            return
        self._unfit = 0.0
        fit = self.identifier.solve()
        if fit is None or not fit.accepted:
            return
        damping = tuple(max(float(b), 0.0) for b in fit.damping) if self.identify_damping else (0.0, 0.0)
        try:
            K = place_gain(*pfl_linearize(fit.coefficients, np.zeros(4), 0.0, damping[0]), self.balance_poles)
        except ParameterError:  # the identified arm is not controllable enough for these poles: keep the last
            return
        self.identification, self._k_bal, self._damping = fit, fit.coefficients, damping
        self._Kb = tuple(float(x) for x in K)

    def _torque(self, t: float, z) -> float:
        if self.mode == 0:
            return self.plan.swing_up_torque(t, z)
        if self.mode == 1:
            return self.balancing_torque(z)
        # the elbow angle wrapped: the PFL part drives q2 to the nearest multiple of 2 pi, not to 0
        u = self.recovery.swing_up_torque((z[0], wrap_angle(z[1]), z[2], z[3]))
        return min(max(u, -self.recovery_limit), self.recovery_limit)

    def __call__(self, t: float, z) -> tuple[float, int]:
        """Torque [N m] and mode at time t [s]; z the measured state (used through the estimator)."""
        if not self._hooked and t != self._t0:
            self._start_step(t, z)
        first = self._tau0 is None  # the step's first call
        if not self.estimate:
            ze = z
        elif first or t == self._t0:
            ze = self._z0
        else:  # a later RK4 stage of the step: the step-start estimate moved on at its nominal rate
            s, z0, dz = t - self._t0, self._z0, self._dz
            ze = (z0[0] + s * dz[0], z0[1] + s * dz[1], z0[2] + s * dz[2], z0[3] + s * dz[3])
        mode = self.mode
        tau = self.balancing_torque(ze) if mode == 1 else self._torque(t, ze)
        if mode == 0 and first and self.abort_torque is not None and abs(tau) > self.abort_torque:
            self.mode, self.recoveries = 2, self.recoveries + 1
            tau = self._torque(t, ze)
        if self.torque_limit is not None:
            tau = min(max(tau, -self.torque_limit), self.torque_limit)
        if first:
            self._tau0, self._mode0 = tau, self.mode
            if self.estimate:
                self.estimator.record_torque(tau)
                self._dz = self.estimator.rate(self._z0, tau)
        return tau, self.mode
