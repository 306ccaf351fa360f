"""What a run achieved: :class:`Summary` and :class:`SimResult`, for every arm."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from acrobot_mj.arm.description import ACTIVE, PASSIVE, Arm
from acrobot_mj.controllers.paper import wrap_angle
from acrobot_mj.sim.logfile import SimLog

__all__ = ["BALANCE_TOL", "Summary", "SimResult", "final_error", "summarize"]

#: Default tolerance for ``balanced``: every entry of the wrapped final error within this [rad, rad/s].
BALANCE_TOL = 1e-3


@dataclass(frozen=True)
class Summary:
    """What a run achieved.

    Attributes:
      switched: whether the controller left its first phase (for the paper's: whether (13) was reached).
      switch_time: time of the switch [s], or None.
      peak_torque: largest |tau| over the run of each motor [N m] (the applied torque, :attr:`SimLog.tau`), a
        tuple of nu values (one for the Acrobot's elbow).
      balanced: whether every entry of ``final_error`` is within ``balance_tol``.
      final_error: final state minus the nearest upright equilibrium, angles wrapped to [-pi, pi)
        [rad, rad/s], 2n values.
      final_torque: the applied torque of each motor at the final state [N m], a tuple of nu values.
      balance_tol: the tolerance used for ``balanced`` [rad, rad/s].
    """

    switched: bool
    switch_time: float | None
    peak_torque: tuple
    balanced: bool
    final_error: tuple
    final_torque: tuple
    balance_tol: float

    def as_dict(self) -> dict:
        """The summary as JSON data (tuples as lists), without ``balance_tol``."""
        return {"switched": self.switched, "switch_time": self.switch_time, "peak_torque": list(self.peak_torque),
                "balanced": self.balanced, "final_error": list(self.final_error),
                "final_torque": list(self.final_torque)}


def _is_acrobot(arm: Arm) -> bool:
    return arm.joints == (PASSIVE, ACTIVE)


@dataclass(frozen=True)
class SimResult:
    """A run: its :class:`~acrobot_mj.sim.logfile.SimLog`, its :class:`Summary`, the two arms and the callback
    statistics.

    Attributes:
      arm: the arm the controller is designed for.
      simulated_arm: the arm MuJoCo simulated; it differs from ``arm`` only under a model error (or joint
        damping and friction given to the run).
      callback_calls: control callbacks served; mass_matrix_checks, max_mass_matrix_error: with
        ``check_mass_matrix``, how often MuJoCo's mass matrix was compared with N(q) and the largest relative
        difference seen (0 and 0.0 without).
    """

    log: SimLog
    summary: Summary
    arm: Arm
    simulated_arm: Arm
    callback_calls: int
    mass_matrix_checks: int = 0
    max_mass_matrix_error: float = 0.0

    @property
    def model_error(self) -> dict[str, float]:
        """What differs in the simulated arm, name -> simulated value ({}: nothing): for a two-link Acrobot its
        :class:`~acrobot_mj.arm.params.AcrobotParams` names (``m2``, ...), ``gravity`` and ``link<i>.<field>``
        (1-based i) for the rest."""
        a, b = self.arm, self.simulated_arm
        out = {}
        if _is_acrobot(a):
            design = a.to_params(inertial_only=True).as_dict()
            out.update({k: v for k, v in b.to_params(inertial_only=True).as_dict().items() if v != design[k]})
            fields = ("damping", "friction", "torque_limit")
        else:
            if b.gravity != a.gravity:
                out["gravity"] = b.gravity
            fields = tuple(k for k in a.links[0].as_dict() if k != "joint")
        for i, (la, lb) in enumerate(zip(a.links, b.links), 1):
            da, db = la.as_dict(), lb.as_dict()
            out.update({f"link{i}.{k}": db.get(k) for k in fields if db.get(k) != da.get(k)})
        return out

    def as_dict(self) -> dict:
        """:meth:`Summary.as_dict` with ``arm`` (the name of the controller's arm), ``timestep`` and
        ``control_period`` [s] (None: the controller at every integrator stage), ``model_error``, and for a
        two-link Acrobot ``params`` and ``simulated_params`` (their AcrobotParams)."""
        meta = self.log.meta
        out = {**self.summary.as_dict(), "arm": self.arm.name, "timestep": meta.get("timestep"),
               "control_period": meta.get("control_period")}
        if _is_acrobot(self.arm):
            out["params"] = self.arm.to_params(inertial_only=True).as_dict()
        out["model_error"] = self.model_error
        if _is_acrobot(self.arm):
            out["simulated_params"] = self.simulated_arm.to_params(inertial_only=True).as_dict()
        return out


def final_error(z) -> np.ndarray:
    """State (q, qdot) of 2n values minus the nearest upright equilibrium (2 k_i pi, 0), angles wrapped
    [rad, rad/s]."""
    z = np.asarray(z, dtype=float)
    n = z.shape[-1] // 2
    return np.concatenate([wrap_angle(z[..., :n]), z[..., n:]], axis=-1)


def summarize(log: SimLog, controller=None, *, balance_tol: float = BALANCE_TOL) -> Summary:
    """The :class:`Summary` of a log (switch from the controller's record if it has one, else from the phases)."""
    switch = getattr(controller, "switch", None)
    if switch is not None:
        switched, switch_time = True, float(switch.time)
    else:
        later = np.flatnonzero(log.phase != log.phase[0])
        switched = later.size > 0
        switch_time = float(log.t[later[0]]) if switched else None
    err = final_error(log.z[-1])
    return Summary(
        switched=bool(switched),
        switch_time=switch_time,
        peak_torque=tuple(float(x) for x in np.max(np.abs(log.tau), axis=0)),
        balanced=bool(np.all(np.abs(err) <= balance_tol)),
        final_error=tuple(float(x) for x in err),
        final_torque=tuple(float(x) for x in log.tau[-1]),
        balance_tol=balance_tol,
    )
