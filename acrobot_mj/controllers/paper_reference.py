"""The paper's closed loop (16) -> (13) -> (19) integrated by scipy's DOP853 on the analytic model
:mod:`acrobot_mj.arm.paper_model`, with a terminal event at the switching box (13): :func:`reference_swingup`.
The TVLQR controller designs its gains along it; :mod:`acrobot_mj.sim.reference` holds it with the reference of
any controller, against which MuJoCo's runs are tested.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from acrobot_mj.arm import paper_model
from acrobot_mj.arm.params import INITIAL_STATE, PAPER, AcrobotParams
from acrobot_mj.controllers.paper import HybridController, box_errors

__all__ = ["ReferenceSolution", "box_ratio", "box_event", "reference_swingup"]


@dataclass(frozen=True)
class ReferenceSolution:
    """The scipy solution of the paper's closed loop.

    Attributes:
      switch_time: time at which (13) first holds [s], or None within the horizon.
      switch_state: z at the switch, or None.
      tracking: dense-output ``OdeSolution`` of the tracking phase, valid on [0, switch_time or t_end].
      balancing: dense output of the balancing phase, or None.
      t_end: the horizon [s].
    """

    switch_time: float | None
    switch_state: np.ndarray | None
    tracking: object
    balancing: object | None
    t_end: float

    def __call__(self, t) -> np.ndarray:
        """The state z at times ``t`` [s] (shape (len(t), 4))."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.empty((t.size, 4))
        before = t <= (self.switch_time if self.switch_time is not None else np.inf)
        if before.any():
            out[before] = self.tracking(t[before]).T
        if (~before).any():
            out[~before] = self.balancing(t[~before]).T
        return out


def box_ratio(controller: HybridController, z):
    """``max_i |e_i| / alpha_i`` over the four errors of (13) (angles folded as in control.in_box) for states z of
    shape (..., 4): <= 1 exactly inside the box; shape ``z.shape[:-1]``."""
    z = np.asarray(z)
    e1, e2 = box_errors(z[..., 0], z[..., 1], controller.q1e, controller.trajectory.q2e,
                        controller.switching == "rem")
    return np.max(np.abs(np.stack([e1, e2, z[..., 2], z[..., 3]], -1)) / np.asarray(controller.alpha), -1)


def box_event(controller: HybridController):
    """A continuous function of z that is <= 0 exactly inside the box (13), folded as in control.in_box."""

    def event(t, z):
        return float(box_ratio(controller, z) - 1.0)

    event.terminal = True
    event.direction = -1
    return event


def reference_swingup(controller: HybridController | None = None, *, params: AcrobotParams = PAPER,
                      initial_state=INITIAL_STATE, t_end: float = 10.0, rtol: float = 1e-12,
                      atol: float = 1e-12) -> ReferenceSolution:
    """Integrate the paper's closed loop (16) -> (13) -> (19) on the analytic model with ``params``.

    Args:
      controller: supplies the trajectory, gains, box and K (default: the paper's with (26)).
      params: the simulated arm's parameters.
      initial_state: z at t = 0 (default (22)).
      t_end: horizon [s]; rtol, atol: solve_ivp tolerances.
    """
    from scipy.integrate import solve_ivp  # scipy.integrate takes a second to import; the CLI's parser needs none

    c = controller or HybridController()

    def tracking(t, z):
        return paper_model.state_derivative(z, c.tracking_torque(t, z), params)

    def balancing(t, z):
        return paper_model.state_derivative(z, c.balancing_torque(z), params)

    event = box_event(c)
    z0 = np.asarray(initial_state, dtype=float)
    first = solve_ivp(tracking, (0.0, t_end), z0, method="DOP853", rtol=rtol, atol=atol, dense_output=True,
                      events=event)
    if first.status != 1:
        return ReferenceSolution(None, None, first.sol, None, t_end)
    ts, zs = float(first.t_events[0][0]), first.y_events[0][0]
    second = solve_ivp(balancing, (ts, t_end), zs, method="DOP853", rtol=rtol, atol=atol, dense_output=True)
    return ReferenceSolution(ts, zs, first.sol, second.sol, t_end)
