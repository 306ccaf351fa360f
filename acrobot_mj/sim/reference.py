"""An independent reference for the closed loop: scipy's DOP853 (8th order, tight tolerances) on the analytic
model :mod:`acrobot_mj.arm.paper_model`. MuJoCo plays no part here, so the agreement of
:func:`acrobot_mj.sim.runner.simulate` with these solutions tests the whole MuJoCo closed loop: model, callback,
RK4 and controller.

* :func:`reference_swingup`: the paper's closed loop, with a terminal event at the switching box (13); the
  balancing phase continues from the event state.
* :func:`reference_run`: any controller of the common interface ``controller(t, z) -> (tau, phase)`` with
  ``reset()``, in continuous time (the torque is the controller's output at every state, as MuJoCo's callback
  at every RK4 stage gives it in the limit of small steps). Controllers that latch a phase are handled by
  probing: every evaluation inside the solver calls a fresh copy of the controller as it was at the last phase
  change, so trial stages and rejected steps never latch anything; after each accepted step the phase is
  checked along the step's dense output at points at most ``resolution`` apart, the first change is located by
  bisection (to 1e-12 s), the controller itself is called there (its latch, if any, happens at that state) and
  the integration restarts from that time and state (for the Spong and the paper's controllers, whose phase is
  a function of the state, the checks are screened in batch and the controller is called only near the set
  where its phase changes: the same first change). A visit to a latching set shorter than ``resolution``
  can be missed. Where the unlatched copies would slide along the set's boundary (the solver's steps shrink
  below :data:`GRAZE_STEP` with evaluations on the other side), the change happens at the earliest evaluated
  state on the other side, as MuJoCo's RK4 latches at a stage state. The controller's state may change only together with its phase (a latch): a controller that
  keeps other state between calls (a filter, a delay) has no continuous-time closed loop to compare with.
  On the paper's model, the Spong and the paper's controllers run through :mod:`acrobot_mj.sim.dop853` (scipy's
  DOP853 compiled with their compiled torque laws: the same steps, states and phase changes, to the bit).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import DOP853, OdeSolution

from acrobot_mj.arm import dynamics as arm_dynamics
from acrobot_mj.arm import paper_model
from acrobot_mj.arm.description import Arm
from acrobot_mj.controllers.protocol import acrobot_torque, as_controller
from acrobot_mj.controllers.planned import hanging_state
from acrobot_mj.arm.params import INITIAL_STATE, PAPER, AcrobotParams
from acrobot_mj.errors import ParameterError, positive_number
from acrobot_mj.controllers.energy import SpongController
from acrobot_mj.controllers.paper import HybridController
from acrobot_mj.controllers.paper_reference import ReferenceSolution, box_ratio, reference_swingup
from acrobot_mj.sim.dop853 import CompiledDOP853, closed_loop_law, cost_screen, solution_at, torques
from acrobot_mj.sim.logfile import SimLog, log_columns
from acrobot_mj.sim.runner import planned_reference

__all__ = ["ReferenceSolution", "reference_swingup", "ReferenceSegment", "ReferenceRun", "reference_run"]

#: an accepted step shorter than this [s] whose evaluations saw another phase, though its dense output does not,
#: means the solution slides along the set where the phase changes: the change is taken there
GRAZE_STEP = 1e-9


@dataclass(frozen=True)
class ReferenceSegment:
    """One stretch of a :class:`ReferenceRun` between phase changes.

    Attributes:
      t0, t1: start and end [s]; phase: the controller's phase on it; controller: a copy of the controller as it
      was from t0 on (probe it with fresh copies); solution: dense output, valid on [t0, t1].
    """

    t0: float
    t1: float
    phase: int
    controller: object
    solution: object

    def torque(self, t: float, z) -> tuple[float, int]:
        """The controller's output at (t, z) on this segment, without changing the stored copy."""
        return _Probe(self.controller, self.phase)(t, z)


@dataclass(frozen=True)
class ReferenceRun:
    """The scipy solution of a closed loop with any controller (see :func:`reference_run`).

    Attributes:
      segments: the stretches between phase changes, in time order.
      t_end: the horizon [s].
      phases: the controller's phase names.
    """

    segments: tuple
    t_end: float
    phases: tuple

    @property
    def phase_changes(self) -> tuple:
        """``(time [s], new phase)`` of every phase change."""
        return tuple((s.t0, s.phase) for s in self.segments[1:])

    def _segment_index(self, t) -> np.ndarray:
        starts = np.array([s.t0 for s in self.segments])
        return np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(self.segments) - 1)

    def __call__(self, t) -> np.ndarray:
        """The state z at times ``t`` [s] in [0, t_end] (shape (len(t), 2n))."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.empty((t.size, self.segments[0].solution(self.segments[0].t0).shape[0]))
        index = self._segment_index(t)
        for i in np.unique(index):
            out[index == i] = solution_at(self.segments[i].solution, t[index == i])
        return out

    def log(self, dt: float = 1e-3) -> SimLog:
        """The solution sampled every ``dt`` [s] from 0 to t_end as a :class:`~acrobot_mj.sim.runner.SimLog`
        (torque and phase: the controller's output at each sample), for :mod:`acrobot_mj.studies.metrics`."""
        dt = positive_number("dt", dt)
        n = int(round(self.t_end / dt))
        if n < 1 or abs(n * dt - self.t_end) > 1e-9 * max(1.0, self.t_end):
            raise ParameterError(f"dt ({dt} s) must divide the horizon ({self.t_end} s) into whole steps")
        t = np.arange(n + 1) * dt
        z = self(t)
        taus, phase = [None] * (n + 1), np.empty(n + 1, dtype=int)
        index = self._segment_index(t)
        for i in np.unique(index):
            segment, at = self.segments[i], np.flatnonzero(index == i)
            law = closed_loop_law(segment.controller, segment.phase, PAPER)  # the torque only: any model
            if law is not None:  # the probe's outputs, compiled
                tau_i, phase[at] = torques(law, t[at], z[at])
                for k, x in zip(at, tau_i.tolist()):
                    taus[k] = x
                continue
            probe = _Probe(segment.controller, segment.phase)
            for k in at:
                taus[k], phase[k] = probe(t[k], z[k])
        tau = np.array(taus, dtype=float).reshape(n + 1, -1)
        controller = self.segments[0].controller
        arm = getattr(controller, "arm", None)  # an n-link controller's arm; the two-link ones drive the elbow
        active = (1,) if arm is None else tuple(arm.active)
        return SimLog(t, z, tau, phase, planned_reference(controller, t, tau.shape[1]), self.phases,
                      log_columns(z.shape[1] // 2, active, commanded=False))


def reference_run(controller, *, params: AcrobotParams | Arm = PAPER, initial_state=None, t_end: float = 10.0,
                  rtol: float = 1e-12, atol: float = 1e-12, resolution: float = 1e-4,
                  max_changes: int = 100_000) -> ReferenceRun:
    """Integrate the closed loop of any controller ``controller(t, z) -> (tau, phase)`` on the analytic model.

    Args:
      controller: reset first; called (and so latched) only at phase changes, probed through copies elsewhere.
      params: the simulated arm: an :class:`AcrobotParams` (the model (1)-(8)) or any
        :class:`~acrobot_mj.arm.description.Arm` (the n-link model :mod:`acrobot_mj.arm.dynamics`; torques (nu,)).
      initial_state: z at t = 0 [rad, rad/s] (default hanging at rest: (22) for the Acrobot).
      t_end: horizon [s]; rtol, atol: DOP853 tolerances.
      resolution: largest spacing [s] of the phase checks along each accepted step.
      max_changes: the most phase changes allowed (a guard against chattering between phases).
    """
    t_end = positive_number("t_end", t_end)
    resolution = positive_number("resolution", resolution)
    if isinstance(params, Arm):
        dim = 2 * params.n
        z = hanging_state(params) if initial_state is None else np.asarray(initial_state, dtype=float)
    elif isinstance(params, AcrobotParams):
        dim = 4
        z = np.asarray(INITIAL_STATE if initial_state is None else initial_state, dtype=float)
    else:
        raise ParameterError(f"params must be an AcrobotParams or an Arm, got {type(params).__name__}")
    if z.shape != (dim,) or not np.all(np.isfinite(z)):
        raise ParameterError(f"initial_state must be {dim} finite numbers (q, qdot), got {initial_state!r}")
    controller = as_controller(controller)
    controller.reset()
    t = 0.0
    phase = int(controller(t, z)[1])
    segments = []
    while True:
        snapshot = copy.deepcopy(controller)
        segment, change = _integrate_segment(snapshot, phase, t, z, t_end, params, rtol, atol, resolution)
        segments.append(segment)
        if change is None:
            break
        if len(segments) > max_changes:
            raise ParameterError(f"the controller changed phase more than max_changes = {max_changes} times")
        t, z = change
        phase = int(controller(t, z)[1])
    return ReferenceRun(tuple(segments), t_end, tuple(getattr(controller, "phases", ("phase 0",))))


class _Probe:
    """Calls a copy of ``snapshot`` (a SpongController itself: its calls change nothing); the copy is replaced by a
    fresh one after any call whose phase differs from ``phase`` (the only calls that may have latched something), so
    the snapshot itself never changes.
    ``other`` keeps the earliest ``(t, z)`` of such a call since the last :meth:`clear`."""

    def __init__(self, snapshot, phase: int) -> None:
        self.snapshot, self.phase = snapshot, phase
        self.stateless = type(snapshot) is SpongController  # its calls change nothing: no copies needed
        self.scratch = snapshot if self.stateless else copy.deepcopy(snapshot)
        self.other = None

    def clear(self) -> None:
        self.other = None

    def __call__(self, t, z) -> tuple[float, int]:
        tau, phase = self.scratch(t, z)
        if phase != self.phase:
            if not self.stateless:
                self.scratch = copy.deepcopy(self.snapshot)
            if self.other is None or t < self.other[0]:
                self.other = (float(t), np.array(z, dtype=float))
        if isinstance(tau, float):
            return float(tau), int(phase)
        one = np.size(tau) == 1  # a one-motor arm's array of one torque
        return (acrobot_torque(tau) if one else np.asarray(tau, dtype=float)), int(phase)


def _phase_screen(controller, phase: int):
    """For the controllers whose phase is a function of the state alone (or latched for good): a test of states
    (m, 2n) -> bool (m,), True where a call at that state certainly returns ``phase`` -- decided in batch, with a
    margin of relative 1e-9 (1e-6 for the cost-to-go) over the batch's rounding, so the controller itself is
    called only at the states near the set where its phase changes. None: the controller is called at every state.
    """
    if type(controller) is SpongController:  # balancing exactly where the cost-to-go < the threshold
        edge, S = controller.balancing_threshold, controller.S
        if phase == 1:
            return lambda z: cost_screen(z, S, edge * (1.0 - 1e-6), True)
        return lambda z: cost_screen(z, S, edge * (1.0 + 1e-6), False)
    if type(controller) is HybridController:  # (13) latches balancing for good
        if phase == 1:
            return lambda z: np.ones(len(z), dtype=bool)
        return lambda z: box_ratio(controller, z) > 1.0 + 1e-9
    return None


def _compiled_law(controller, phase, params):
    """The law of :class:`~acrobot_mj.sim.dop853.CompiledDOP853` for the controllers whose torque law is
    compiled, on the paper's model; None for the others (integrated by scipy's DOP853 through the probe)."""
    return closed_loop_law(controller, phase, params) if isinstance(params, AcrobotParams) else None


def _integrate_segment(snapshot, phase, t0, z0, t_end, params, rtol, atol, resolution):
    """DOP853 from (t0, z0) with the torque of copies of ``snapshot``, up to t_end or the first state whose phase
    differs from ``phase``; returns the segment and that ``(t, z)`` (None at t_end)."""
    probe = _Probe(snapshot, phase)
    screen = _phase_screen(snapshot, phase)

    law = _compiled_law(snapshot, phase, params) if t0 < t_end else None
    if law is not None:  # the same solver compiled, with the controller's compiled law
        solver = CompiledDOP853(law, t0, z0, t_end, phase=phase, rtol=rtol, atol=atol, resolution=resolution)
    elif isinstance(params, Arm):
        def rhs(t, z):
            return arm_dynamics.state_derivative(params, z, probe(t, z)[0])
    else:
        coeffs = paper_model.coefficients(params)

        def rhs(t, z):
            return paper_model.one_state_derivative(z, probe(t, z)[0], coeffs)

    if law is None:
        solver = DOP853(rhs, t0, z0, t_end, rtol=rtol, atol=atol)
    times, pieces = [t0], []
    while solver.status == "running":
        probe.clear()
        message = solver.step()
        if law is not None:
            probe.other = solver.other
        if solver.status == "failed":
            raise ParameterError(f"the reference integration failed at t = {solver.t:.6g} s: {message}")
        piece = solver.dense_output()
        t_a, t_b = solver.t_old, solver.t
        if law is not None:
            checks, states = solver.checks, solver.states
        else:
            checks = np.linspace(t_a, t_b, max(1, math.ceil((t_b - t_a) / resolution)) + 1)
            states = piece(checks[1:]).T
        for k in (range(len(states)) if screen is None else np.flatnonzero(~screen(states))):
            zk = states[k]
            if probe(checks[k + 1], zk)[1] == phase:
                continue
            lo, hi = checks[k], checks[k + 1]
            while hi - lo > 1e-12:  # bisect: phase unchanged at lo, changed at hi
                mid = 0.5 * (lo + hi)
                if probe(mid, piece(mid))[1] == phase:
                    lo = mid
                else:
                    hi = mid
            times.append(hi)
            pieces.append(piece)
            return (ReferenceSegment(t0, hi, phase, snapshot, OdeSolution(times, pieces)),
                    (float(hi), np.asarray(piece(hi), dtype=float)))
        if probe.other is not None and t_a < probe.other[0] <= t_b and t_b - t_a < GRAZE_STEP:
            # sliding along the set where the phase changes: the change happens at the first state of it seen
            t_s, z_s = probe.other
            times.append(t_s)
            pieces.append(piece)
            return ReferenceSegment(t0, t_s, phase, snapshot, OdeSolution(times, pieces)), (t_s, z_s)
        times.append(t_b)
        pieces.append(piece)
    return ReferenceSegment(t0, float(times[-1]), phase, snapshot, OdeSolution(times, pieces)), None
