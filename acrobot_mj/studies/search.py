"""A fast batched search over the trajectory parameters (p1, p2, p3), verified in MuJoCo.

The paper picks (p1, p2, p3) of (9) "by attempts". This module evaluates the closed-loop swing-up -- PD tracking
(16) of the plan (9)-(11) until the switching box (13) holds -- for thousands of candidates at once, and
re-runs every candidate it reports in MuJoCo (:func:`acrobot_mj.sim.runner.simulate`).

The evaluator (:func:`evaluate`)
--------------------------------
* **Same model code.** A numba kernel (``prange`` over candidates) built only from the package's ``@jitable``
  kernels: :func:`~acrobot_mj.arm.paper_model.drift_input_terms` (6)-(8), :func:`~acrobot_mj.controllers.trajectory.planned_terms`
  (9)-(11), :func:`~acrobot_mj.controllers.paper.pd_tracking_torque` (16), :func:`~acrobot_mj.controllers.paper.in_box` (13) and
  :func:`~acrobot_mj.controllers.paper.box_errors`. No formula is written here.
* **Same integrator as MuJoCo.** Classic RK4 on (q, qdot) at the same fixed step (1 ms), with MuJoCo's
  Butcher table and weights (the sums written in MuJoCo's order; agreement is to rounding, not bitwise: the
  physics functions are the closed form, MuJoCo's are its own), time advanced as ``t += h``, and the controller evaluated at each of the
  four stages with the stage state and stage time (t, t + h/2, t + h/2, t + h) -- exactly what MuJoCo's RK4
  does with the control callback. The switch is latched at the first stage whose state is in (13), as in
  :class:`~acrobot_mj.controllers.paper.HybridController`; the state at the horizon is checked too (``simulate`` calls
  the controller there). On this hinge-only model the kernel agrees with MuJoCo to ~1e-10.
* **Per candidate:** ``switched`` ((13) reached within the horizon), ``switch_time`` [s], ``peak_torque``
  [N m] = the largest |tau| of the step-start (first-stage) torques while tracking, i.e. the torque MuJoCo's log
  records up to the switch, and ``margin`` (below).
* **Early stop.** A candidate that switched is integrated only for the margin window after the switch; a
  failure runs to the horizon. A non-finite state or |qdot| > 1e4 rad/s marks the candidate ``diverged``.

The margin
----------
The switch happens on the boundary of the box, so depth is measured on the *tracking-only* trajectory (the
tracker (16) kept on as if no switch happened). With the box ratio

    r(z) = max( |e1| / alpha1, |e2| / alpha2, |q1dot| / alpha3, |q2dot| / alpha4 ),

e1, e2 the folded angle errors of (13) (so ``in_box(z) <=> r(z) <= 1``),

* a candidate that switched at t_s has ``margin = 1 - min r`` over the entry state and the step-start states
  at times in [t_s, t_s + window] (window 0.5 s): 1 = through the centre of the box, 0 = grazing. It is the
  depth reached within the window (the stabilizer takes over at t_s anyway); for (26) the tracking-only
  state is still going deeper at the end of the window;
* a candidate that did not switch has ``margin = 1 - min r`` over all step-start states up to the horizon,
  which is < 0: how far it stayed outside (-0.02 = a near miss by 2 % of a half-width).

So |margin| is how far the verdict is from flipping, in units of the box half-widths. Verdicts are claimed to
agree with MuJoCo for ``|margin| >= MARGIN_THRESHOLD``; ``search verify`` measures it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from acrobot_mj.controllers import paper as control
from acrobot_mj.arm import paper_model as dynamics
from acrobot_mj._jit import jitable
from acrobot_mj.controllers.paper import (PAPER_ALPHA, PAPER_KD, PAPER_KP, box_errors, in_box, pd_tracking_torque,
                                          HybridController)
from acrobot_mj.errors import ParameterError, positive_number, positive_vector, DivergenceError
from acrobot_mj.arm.params import INITIAL_STATE, PAPER, AcrobotParams
from acrobot_mj.controllers.trajectory import planned_terms, Trajectory
from acrobot_mj.files import atomic_write
from acrobot_mj.studies.parallel import map_prefix, Engine, is_ctrl_c
from acrobot_mj.viz.figures import load_pyplot, save_figure, figure_legend, figure_file
from acrobot_mj.viz.style import controller_color

__all__ = [
    "MARGIN_THRESHOLD",
    "HORIZON",
    "WINDOW",
    "STATUS",
    "box_ratio",
    "Evaluation",
    "evaluate",
    "evaluate_chunked",
    "verify",
    "benchmark",
    "run_map",
    "optimize",
    "whole_steps",
    "robustness",
    "pareto_front",
]

#: |margin| above which verdicts agree with MuJoCo (measured by ``acrobot-mj search verify``) [-]
MARGIN_THRESHOLD = 0.05
#: default horizon: (13) must be reached within this time [s]
HORIZON = 10.0
#: default window after the switch over which the margin is measured [s]
WINDOW = 0.5
#: status codes of :attr:`Evaluation.status`
STATUS = ("failed", "switched", "diverged")
_FAILED, _SWITCHED, _DIVERGED = 0, 1, 2
_VMAX = 1e4  # |qdot| beyond this [rad/s] counts as diverged


@jitable
def box_ratio(q1, q2, qd1, qd2, q1e, q2e, a0, a1, a2, a3, use_rem):
    """``max_i |e_i| / alpha_i`` for the errors of (13) [-]: ``in_box(...) <=> box_ratio(...) <= 1``.

    Angles [rad] folded by :func:`~acrobot_mj.controllers.paper.box_errors`; velocities [rad/s]; a0..a3 the half-widths.
    """
    e1, e2 = box_errors(q1, q2, q1e, q2e, use_rem)
    return max(max(np.abs(e1) / a0, np.abs(e2) / a1), max(np.abs(qd1) / a2, np.abs(qd2) / a3))


class Evaluation(NamedTuple):
    """Results of :func:`evaluate` for n candidates; every field is an array of shape (n,) (``p``: (n, 3)).

    Attributes:
      p: the candidates (p1 [-], p2 [rad/s], p3 [1/s]), shape (n, 3).
      switched: whether (13) was reached within the horizon.
      switch_time: time of the switch [s]; NaN where not switched.
      peak_torque: largest |tau| [N m] of the step-start torques up to the switch (over the whole horizon for
        a failure; up to the divergence for a diverged candidate).
      margin: depth in the box (see the module docstring) [-]: in [0, 1] if switched, < 0 if not.
      status: index into :data:`STATUS` (failed, switched, diverged).
      steps: RK4 steps integrated for the candidate (for speed accounting).
    """

    p: np.ndarray
    switched: np.ndarray
    switch_time: np.ndarray
    peak_torque: np.ndarray
    margin: np.ndarray
    status: np.ndarray
    steps: np.ndarray

    def __len__(self) -> int:  # noqa: D105
        return int(self.p.shape[0])

    def row(self, i: int) -> dict:
        """Candidate i as a dict of plain Python values (switch_time None when not switched)."""
        st = float(self.switch_time[i])
        return {"p1": float(self.p[i, 0]), "p2": float(self.p[i, 1]), "p3": float(self.p[i, 2]),
                "switched": bool(self.switched[i]), "switch_time": None if math.isnan(st) else st,
                "peak_torque": float(self.peak_torque[i]), "margin": float(self.margin[i]),
                "status": STATUS[int(self.status[i])]}

    def take(self, idx) -> "Evaluation":
        """The candidates at ``idx`` (index array or boolean mask)."""
        return Evaluation(*(np.asarray(f)[idx] for f in self))

    @staticmethod
    def concat(parts) -> "Evaluation":
        """One :class:`Evaluation` of several, in order."""
        parts = list(parts)
        if not parts:
            return Evaluation(np.empty((0, 3)), *(np.empty(0, dt) for dt in (bool, float, float, float, np.int8,
                                                                            np.int64)))
        return Evaluation(*(np.concatenate(fs) for fs in zip(*parts)))


# --- the kernel ---------------------------------------------------------------------------------------------

# No fastmath: with reassociation and contraction allowed, LLVM rounds differently when a kernel is compiled in
# the process than when it is loaded from numba's disk cache (margins differed in the 13th digit), so a result
# would depend on the cache's state and on which worker ran it; without them the rounding is IEEE's, the same
# everywhere, for about 11 % of the kernel's speed (1069 against 1194 candidates/s, interleaved on a quiet
# machine; 'contract' alone was deterministic on one machine but FMA depends on the CPU). The kernels are module-level functions (not closures), so numba's
# disk cache holds them across processes.
_FM = False


@numba.njit(cache=True, fastmath=_FM)
def _enters(q1, q2, v1, v2, q1e, q2e, a0, a1, a2, a3, use_rem):
    # the velocity half of (13) is a necessary condition and costs no fmod; the decision is in_box's
    if abs(v1) > a2 or abs(v2) > a3:
        return False
    return in_box(q1, q2, v1, v2, q1e, q2e, a0, a1, a2, a3, use_rem)


@numba.njit(cache=True, fastmath=_FM)
def _run_one(p1, p2, p3, z0, n, h, wsteps, Kp, Kd, a0, a1, a2, a3, q1e, q2s, q2e, use_rem, k):
    q1, q2, v1, v2 = z0[0], z0[1], z0[2], z0[3]
    t = 0.0
    hh = 0.5 * h
    b0, b1 = 1.0 / 6.0, 1.0 / 3.0  # MuJoCo's RK4 weights (1/6, 1/3, 1/3, 1/6)
    ref, ref_d, ref_dd = planned_terms(t, p1, p2, p3, q2s, q2e)
    switched = False
    ts = np.nan
    peak = 0.0
    rmin = np.inf
    stop = n
    status = 0
    steps = 0
    for i in range(n):
        if i >= stop:
            break
        # stage 1 at (t, z)
        if not switched and _enters(q1, q2, v1, v2, q1e, q2e, a0, a1, a2, a3, use_rem):
            switched, ts, stop = True, t, i + wsteps
            rmin = min(rmin, box_ratio(q1, q2, v1, v2, q1e, q2e, a0, a1, a2, a3, use_rem))
        if max(abs(v1) / a2, abs(v2) / a3) < rmin:  # r >= the velocity part: skip the fmod otherwise
            rmin = min(rmin, box_ratio(q1, q2, v1, v2, q1e, q2e, a0, a1, a2, a3, use_rem))
        tau = pd_tracking_torque(q1, q2, v1, v2, ref, ref_d, ref_dd, Kp, Kd, k)
        if not switched:
            peak = max(peak, abs(tau))
        g1, g2, h1, h2 = dynamics.drift_input_terms(q1, q2, v1, v2, k)
        ka1, ka2 = g1 + h1 * tau, g2 + h2 * tau
        # stages 2 and 3 at t + h/2 share the plan
        rh, rh_d, rh_dd = planned_terms(t + hh, p1, p2, p3, q2s, q2e)
        y1, y2, w1, w2 = q1 + h * (0.5 * v1), q2 + h * (0.5 * v2), v1 + h * (0.5 * ka1), v2 + h * (0.5 * ka2)
        if not switched and _enters(y1, y2, w1, w2, q1e, q2e, a0, a1, a2, a3, use_rem):
            switched, ts, stop = True, t + hh, i + wsteps
            rmin = min(rmin, box_ratio(y1, y2, w1, w2, q1e, q2e, a0, a1, a2, a3, use_rem))
        tau = pd_tracking_torque(y1, y2, w1, w2, rh, rh_d, rh_dd, Kp, Kd, k)
        g1, g2, h1, h2 = dynamics.drift_input_terms(y1, y2, w1, w2, k)
        kb1, kb2, kbv1, kbv2 = g1 + h1 * tau, g2 + h2 * tau, w1, w2
        y1, y2, w1, w2 = q1 + h * (0.5 * kbv1), q2 + h * (0.5 * kbv2), v1 + h * (0.5 * kb1), v2 + h * (0.5 * kb2)
        if not switched and _enters(y1, y2, w1, w2, q1e, q2e, a0, a1, a2, a3, use_rem):
            switched, ts, stop = True, t + hh, i + wsteps
            rmin = min(rmin, box_ratio(y1, y2, w1, w2, q1e, q2e, a0, a1, a2, a3, use_rem))
        tau = pd_tracking_torque(y1, y2, w1, w2, rh, rh_d, rh_dd, Kp, Kd, k)
        g1, g2, h1, h2 = dynamics.drift_input_terms(y1, y2, w1, w2, k)
        kc1, kc2, kcv1, kcv2 = g1 + h1 * tau, g2 + h2 * tau, w1, w2
        # stage 4 at t + h; its plan is the next step's stage-1 plan
        tn = t + h
        ref, ref_d, ref_dd = planned_terms(tn, p1, p2, p3, q2s, q2e)
        y1, y2, w1, w2 = q1 + h * kcv1, q2 + h * kcv2, v1 + h * kc1, v2 + h * kc2
        if not switched and _enters(y1, y2, w1, w2, q1e, q2e, a0, a1, a2, a3, use_rem):
            switched, ts, stop = True, tn, i + 1 + wsteps  # the window starts at the next step start
            rmin = min(rmin, box_ratio(y1, y2, w1, w2, q1e, q2e, a0, a1, a2, a3, use_rem))
        tau = pd_tracking_torque(y1, y2, w1, w2, ref, ref_d, ref_dd, Kp, Kd, k)
        g1, g2, h1, h2 = dynamics.drift_input_terms(y1, y2, w1, w2, k)
        kd1, kd2 = g1 + h1 * tau, g2 + h2 * tau
        q1 = q1 + h * (((b0 * v1 + b1 * kbv1) + b1 * kcv1) + b0 * w1)
        q2 = q2 + h * (((b0 * v2 + b1 * kbv2) + b1 * kcv2) + b0 * w2)
        v1 = v1 + h * (((b0 * ka1 + b1 * kb1) + b1 * kc1) + b0 * kd1)
        v2 = v2 + h * (((b0 * ka2 + b1 * kb2) + b1 * kc2) + b0 * kd2)
        t = tn
        steps += 1
        if not (abs(v1) < _VMAX and abs(v2) < _VMAX and abs(q1) < 1e9 and abs(q2) < 1e9):
            status = _DIVERGED
            break
    if status != _DIVERGED:
        if not switched and _enters(q1, q2, v1, v2, q1e, q2e, a0, a1, a2, a3, use_rem):
            switched, ts = True, t  # simulate() calls the controller at the final state too
        # the last step-start sample (at the horizon, or at the end of the window)
        rmin = min(rmin, box_ratio(q1, q2, v1, v2, q1e, q2e, a0, a1, a2, a3, use_rem))
        status = _SWITCHED if switched else _FAILED
    return ts, peak, 1.0 - rmin, status, steps


@numba.njit(cache=True, parallel=True)
def _batch(P, z0, n, h, wsteps, Kp, Kd, a0, a1, a2, a3, q1e, q2s, q2e, use_rem, k,
           out_ts, out_peak, out_margin, out_status, out_steps):
    for j in numba.prange(P.shape[0]):
        ts, peak, margin, status, steps = _run_one(P[j, 0], P[j, 1], P[j, 2], z0, n, h, wsteps, Kp, Kd,
                                                   a0, a1, a2, a3, q1e, q2s, q2e, use_rem, k)
        out_ts[j] = ts
        out_peak[j] = peak
        out_margin[j] = margin
        out_status[j] = status
        out_steps[j] = steps


def _kernel():
    return _batch


def check_candidates(p) -> np.ndarray:
    """``p`` as a float array of shape (n, 3), each row (p1, p2, p3) valid for (9); else ParameterError."""
    try:
        p = np.asarray(p, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"candidates must be numbers (p1, p2, p3), got {p!r}") from exc
    if p.ndim == 1 and p.shape == (3,):
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != 3:
        raise ParameterError(f"candidates must have shape (n, 3): rows (p1, p2, p3); got shape {p.shape}")
    bad = ~np.all(np.isfinite(p), axis=1)
    for name, ok in (("finite", ~bad), ("p1 in the open interval (0, 1)", (p[:, 0] > 0) & (p[:, 0] < 1)),
                     ("p2 > 0 rad/s", p[:, 1] > 0), ("p3 > 0 1/s", p[:, 2] > 0)):
        if not np.all(ok):
            i = int(np.flatnonzero(~ok)[0])
            raise ParameterError(f"candidate {i} (p1, p2, p3) = {p[i].tolist()}: must be {name}")
    return np.ascontiguousarray(p)


def evaluate(
    p,
    *,
    horizon: float = HORIZON,
    timestep: float = 1e-3,
    window: float = WINDOW,
    params: AcrobotParams = PAPER,
    Kp: float = PAPER_KP,
    Kd: float = PAPER_KD,
    alpha=PAPER_ALPHA,
    q1e: float = 0.0,
    q2s: float = 0.0,
    q2e: float = -2.0 * math.pi,
    switching: str = "rem",
    initial_state=INITIAL_STATE,
) -> Evaluation:
    """Evaluate the closed-loop swing-up (16) + (13) for every candidate row of ``p`` (shape (n, 3) or (3,)).

    The defaults are those of :class:`~acrobot_mj.controllers.paper.HybridController` and
    :func:`~acrobot_mj.sim.runner.simulate`: the paper's (21), (22), (24), MATLAB-``rem`` box, RK4 at 1 ms.

    Args:
      p: candidates (p1 [-], p2 [rad/s], p3 [1/s]), shape (n, 3).
      horizon: (13) must be reached by this time [s]; rounded to whole timesteps.
      timestep: RK4 step [s] (MuJoCo's ``opt.timestep``).
      window: how long after the switch the tracking-only run is continued to measure the margin [s].
      params: the model (the same for the simulated arm and the controller, as in ``simulate``).
      Kp, Kd, alpha, q1e, q2s, q2e, switching: see :class:`~acrobot_mj.controllers.paper.HybridController` and
        :class:`~acrobot_mj.controllers.trajectory.Trajectory`.
      initial_state: z at t = 0 [rad, rad/s].

    Returns:
      an :class:`Evaluation` with arrays of shape (n,).

    The first call compiles the kernel (numba, cached on disk: a few seconds once per install).
    """
    p = check_candidates(p)
    horizon, timestep, window, Kp, Kd = (positive_number(name, v) for name, v in (
        ("horizon", horizon), ("timestep", timestep), ("window", window), ("Kp", Kp), ("Kd", Kd)))
    a = np.array(positive_vector("alpha", alpha, 4, "q1, q2, q1dot, q2dot"))
    if switching not in control.SWITCHING_RULES:
        raise ParameterError(f"switching must be one of {control.SWITCHING_RULES}, got {switching!r}")
    z0 = np.asarray(initial_state, dtype=float)
    if z0.shape != (4,) or not np.all(np.isfinite(z0)):
        raise ParameterError(f"initial_state must be 4 finite numbers (q1, q2, q1dot, q2dot), got {initial_state!r}")
    n = int(round(horizon / timestep))
    if n < 1:
        raise ParameterError(f"horizon ({horizon} s) must be at least one timestep ({timestep} s)")
    wsteps = max(1, int(round(window / timestep)))
    m = p.shape[0]
    ts, peak, margin = np.empty(m), np.empty(m), np.empty(m)
    status, steps = np.empty(m, np.int8), np.empty(m, np.int64)
    if m:
        import numba

        with numba.parallel_chunksize(8):  # switched candidates stop early: small chunks balance the threads
            _kernel()(p, z0, n, float(timestep), wsteps, float(Kp), float(Kd), a[0], a[1], a[2], a[3], float(q1e),
                      float(q2s), float(q2e), switching == "rem", dynamics.coefficients(params),
                      ts, peak, margin, status, steps)
    return Evaluation(p, status == _SWITCHED, ts, peak, margin, status, steps)


# --- chunked evaluation: progress bar, Ctrl-C keeps what was found ----------------------------------------

#: the search box of ``optimize`` and ``verify``: (low, high) of p1 [-], p2 [rad/s], p3 [1/s]
SEARCH_BOUNDS = ((0.05, 0.95), (0.5, 20.0), (0.5, 20.0))


def _evaluate_chunk(task) -> Evaluation:
    p, kwargs = task
    return evaluate(p, **kwargs)


def evaluate_chunked(p, *, chunk: int = 1024, progress: bool = False, desc: str = "search", engine=None,
                     **kwargs) -> tuple[Evaluation, bool]:
    """:func:`evaluate` in chunks of ``chunk`` candidates, one task each on ``engine`` (an
    :class:`~acrobot_mj.studies.parallel.Engine`; None: this process), with a tqdm bar on stderr when ``progress``.
    The result does not depend on the engine: every candidate is evaluated on its own.

    Ctrl-C (KeyboardInterrupt) stops the evaluation and returns what was evaluated: the chunks finished from the first.

    Returns:
      ``(evaluation, interrupted)``; the evaluation holds the first ``len(evaluation)`` rows of ``p``.
    """
    p = check_candidates(p)
    tasks = [(p[start:start + chunk], kwargs) for start in range(0, len(p), chunk)]
    parts, interrupted = map_prefix(engine, _evaluate_chunk, tasks, progress=progress, desc=desc, unit="cand",
                                    weights=[len(t[0]) for t in tasks], what="chunk")
    return Evaluation.concat(parts), interrupted


# --- MuJoCo verification ----------------------------------------------------------------------------------

#: switch times must agree with MuJoCo within this [s]
SWITCH_TIME_TOL = 0.010


def mujoco_run(p1: float, p2: float, p3: float, *, duration: float = HORIZON) -> dict:
    """Run (p1, p2, p3) with :class:`~acrobot_mj.controllers.paper.HybridController` in MuJoCo (``simulate``, RK4 1 ms).

    Returns:
      dict with ``mujoco_switched``, ``mujoco_switch_time`` [s] (None if not switched),
      ``mujoco_peak_torque`` [N m] (largest logged |tau| while tracking, i.e. up to the switch),
      ``mujoco_peak_torque_run`` [N m] (over the whole run, stabilizer included), ``mujoco_balanced``
      (final state within 1e-3 of upright) and ``mujoco_duration`` [s]; ``mujoco_diverged`` if MuJoCo diverged.
    """
    from acrobot_mj.sim.runner import simulate  # CLI start-up: the parser reads this module; mujoco loads when it runs
    try:
        r = simulate(HybridController(Trajectory(p1, p2, p3)), duration=duration)
    except DivergenceError:
        return {"mujoco_switched": False, "mujoco_switch_time": None, "mujoco_peak_torque": None,
                "mujoco_peak_torque_run": None, "mujoco_balanced": False, "mujoco_duration": duration,
                "mujoco_diverged": True}
    s, log = r.summary, r.log
    tracking = log.phase == 0
    return {"mujoco_switched": s.switched, "mujoco_switch_time": s.switch_time,
            "mujoco_peak_torque": float(np.max(np.abs(log.tau[tracking]))) if tracking.any() else 0.0,
            "mujoco_peak_torque_run": max(s.peak_torque), "mujoco_balanced": s.balanced,
            "mujoco_duration": duration, "mujoco_diverged": False}


def agrees(row: dict, mj: dict, *, tol: float = SWITCH_TIME_TOL) -> bool:
    """Same verdict as MuJoCo, and (if switched) switch times within ``tol`` [s]."""
    if row["switched"] != mj["mujoco_switched"]:
        return False
    return not row["switched"] or abs(row["switch_time"] - mj["mujoco_switch_time"]) <= tol


def _verified_row(task) -> dict:
    """One candidate's row with the figures of its MuJoCo run (:func:`mujoco_run`) and ``agrees``."""
    row, horizon = task
    row = dict(row)
    row.update(mujoco_run(row["p1"], row["p2"], row["p3"], duration=horizon))
    row["agrees"] = agrees(row, row)
    return row


def verify(samples: int = 200, *, seed: int | None = 0, threshold: float = MARGIN_THRESHOLD,
           bounds=SEARCH_BOUNDS, horizon: float = HORIZON, pool: int = 20000, progress: bool = False, jobs: int = 1,
           scheduler: str | None = None) -> dict:
    """Measure the evaluator's agreement with MuJoCo on a random sample.

    A pool of ``pool`` candidates uniform in ``bounds`` is evaluated; ``samples`` of them are drawn at random,
    half among those the evaluator says switched and half among the others (a stratified random sample: a
    uniform one would hold only ~5 % successes), and each is run in MuJoCo for the full horizon. ``jobs``,
    ``scheduler``: where the pool's chunks and the MuJoCo runs are done
    (:class:`~acrobot_mj.studies.parallel.Engine`); the sample is drawn here, so the result is the same. Ctrl-C
    keeps the rows verified from the first.

    Returns:
      dict with the counts, ``verdict_agreement`` (all), ``verdict_agreement_above_threshold`` (|margin| >=
      threshold), ``switched_agreement_above_threshold`` (margin >= threshold: the successes),
      ``max_switch_time_difference`` [s] (over candidates both say switched), ``interrupted``, and ``rows``
      (one dict per candidate: the evaluator's and MuJoCo's figures).
    """
    if not (isinstance(samples, int) and samples >= 2):
        raise ParameterError(f"samples must be an integer >= 2, got {samples!r}")
    if samples > pool // 10:
        raise ParameterError(f"samples must be at most {pool // 10} (a tenth of the pool of {pool} candidates it is"
                             f" drawn from), got {samples}")
    rng = np.random.default_rng(seed)
    lo, hi = np.array(bounds, dtype=float).T
    cands = lo + (hi - lo) * rng.random((pool, 3))
    with Engine(jobs=jobs, scheduler=scheduler) as engine:
        chunks = [(cands[i:i + 1024], {"horizon": horizon}) for i in range(0, pool, 1024)]
        ev = Evaluation.concat(engine.map(_evaluate_chunk, chunks, what="chunk"))
        ok, bad = np.flatnonzero(ev.switched), np.flatnonzero(~ev.switched)
        n_ok = min(samples // 2, ok.size)
        idx = np.concatenate([rng.choice(ok, n_ok, replace=False), rng.choice(bad, samples - n_ok, replace=False)])
        rng.shuffle(idx)
        rows, interrupted = map_prefix(engine, _verified_row, [(ev.row(int(i)), horizon) for i in idx],
                                       progress=progress, desc="verify (MuJoCo)", unit="run", what="MuJoCo run")
    return agreement_stats(rows, threshold=threshold) | {"seed": seed, "horizon": horizon, "pool": pool,
                                                          "interrupted": interrupted, "rows": rows}


def agreement_stats(rows: list[dict], *, threshold: float = MARGIN_THRESHOLD, keys=("p1", "p2", "p3")) -> dict:
    """Agreement figures of a list of verified rows (see :func:`verify`); ``keys`` name a candidate's parameters."""
    def frac(sel):
        return float(np.mean([r["agrees"] for r in sel])) if sel else None

    above = [r for r in rows if abs(r["margin"]) >= threshold]
    dts = [abs(r["switch_time"] - r["mujoco_switch_time"]) for r in rows
           if r["switched"] and r["mujoco_switched"]]
    return {
        "samples": len(rows),
        "threshold": threshold,
        "switched": sum(r["switched"] for r in rows),
        "mujoco_switched": sum(r["mujoco_switched"] for r in rows),
        "above_threshold": len(above),
        "verdict_agreement": frac(rows),
        "verdict_agreement_above_threshold": frac(above),
        "switched_above_threshold": sum(r["margin"] >= threshold for r in rows),
        "switched_agreement_above_threshold": frac([r for r in above if r["margin"] > 0]),
        "disagreements": [{k: r[k] for k in tuple(keys) + ("margin", "switch_time", "mujoco_switch_time")}
                          for r in rows if not r["agrees"]],
        "max_switch_time_difference": max(dts) if dts else None,
    }


# --- benchmark --------------------------------------------------------------------------------------------


def benchmark(*, candidates: int = 2000, repeats: int = 5, bare_steps: int = 20000, seed: int = 0,
              horizon: float = HORIZON) -> dict:
    """Evaluator speed against bare ``mj_step``, measured side by side.

    Each repeat times a Python loop of ``bare_steps`` calls of ``mujoco.mj_step`` on the same model (RK4, 1 ms,
    no controller callback), then :func:`evaluate` on ``candidates`` random candidates in
    :data:`SEARCH_BOUNDS` (fresh ones each repeat, same seed stream). Medians over the repeats.

    Returns:
      dict with ``candidate_steps_per_s`` (RK4 steps the evaluator integrated per second; switched
      candidates stop early, so this counts the steps really done), ``candidates_per_s``, ``bare_steps_per_s``,
      ``speedup`` (median of the per-repeat ratios), ``compile_s`` (first call, includes numba's cache load or
      compile), the raw per-repeat figures and the thread count.
    """
    import time

    import mujoco
    import numba

    from acrobot_mj.arm.model import INTEGRATORS, load  # CLI start-up: the parser reads this module; mujoco loads when it runs

    rng = np.random.default_rng(seed)
    lo, hi = np.array(SEARCH_BOUNDS).T
    t0 = time.perf_counter()
    evaluate(np.array([[0.5, 9.0, 5.0]]), horizon=0.01)
    compile_s = time.perf_counter() - t0
    model = load()
    data = mujoco.MjData(model)
    bare, cand_steps, cand = [], [], []
    for _ in range(repeats):
        mujoco.mj_resetData(model, data)
        t0 = time.perf_counter()
        for _ in range(bare_steps):
            mujoco.mj_step(model, data)
        bare.append(bare_steps / (time.perf_counter() - t0))
        p = lo + (hi - lo) * rng.random((candidates, 3))
        t0 = time.perf_counter()
        ev = evaluate(p, horizon=horizon)
        dt = time.perf_counter() - t0
        cand_steps.append(float(ev.steps.sum()) / dt)
        cand.append(candidates / dt)
    ratios = [c / b for c, b in zip(cand_steps, bare)]
    return {
        "candidate_steps_per_s": float(np.median(cand_steps)),
        "candidates_per_s": float(np.median(cand)),
        "bare_steps_per_s": float(np.median(bare)),
        "speedup": float(np.median(ratios)),
        "compile_s": compile_s,
        "threads": numba.get_num_threads(),
        "candidates": candidates,
        "horizon": horizon,
        "repeats": repeats,
        "per_repeat": {"candidate_steps_per_s": cand_steps, "bare_steps_per_s": bare, "speedup": ratios},
        "model": {"integrator": next(k for k, v in INTEGRATORS.items() if v == model.opt.integrator),
                  "timestep": float(model.opt.timestep)},
    }


# --- CSV --------------------------------------------------------------------------------------------------

CSV_COLUMNS = ("p1", "p2", "p3", "status", "switched", "switch_time", "peak_torque", "margin")


def write_csv(path, rows: list[dict], columns=None):
    """Write dict rows as CSV (header row; None as empty; floats with 17 significant digits), atomically."""
    import csv

    columns = list(columns or (rows[0].keys() if rows else CSV_COLUMNS))

    def fmt(v):
        if v is None:
            return ""
        if isinstance(v, (bool, np.bool_)):
            return "1" if v else "0"
        if isinstance(v, (float, np.floating)):
            return "" if math.isnan(v) else f"{v:.17g}"
        return str(v)

    def write(tmp):
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(columns)
            w.writerows([fmt(r.get(c)) for c in columns] for r in rows)

    return atomic_write(path, write)


# --- map over (p2, p3) ------------------------------------------------------------------------------------


def parse_range(text: str, name: str) -> np.ndarray:
    """``"A:B:N"`` -> N evenly spaced values from A to B (inclusive), for ``--p2`` / ``--p3``.

    Allowed: numbers 0 < A < B and an integer 2 <= N <= :data:`MAX_GRID`, or A = B with N = 1.
    """
    form = f"{name} must be A:B:N (numbers 0 < A < B and an integer N >= 2, or A:A:1), got {text!r}"
    parts = str(text).split(":")
    if len(parts) != 3:
        raise ParameterError(form)
    try:
        a, b = float(parts[0]), float(parts[1])
        n = int(parts[2])
    except ValueError:
        raise ParameterError(form) from None
    if not (math.isfinite(a) and math.isfinite(b)) or a <= 0 or n < 1 or (n == 1) != (a == b) or a > b:
        raise ParameterError(form)
    if n > MAX_GRID:  # refused before anything of that size is allocated
        raise ParameterError(f"{name} asks for N = {n} values; the grid may hold at most {MAX_GRID} candidates")
    return np.linspace(a, b, n)


#: the grid of ``search map`` may hold at most this many candidates
MAX_GRID = 1_000_000


def grid(p1: float, p2s, p3s) -> np.ndarray:
    """Candidates of the (p2, p3) grid at fixed p1, shape (len(p2s) * len(p3s), 3), p3 varying fastest."""
    p1 = float(p1)
    if not (math.isfinite(p1) and 0.0 < p1 < 1.0):
        raise ParameterError(f"p1 must lie in the open interval (0, 1), got {p1!r}")
    p2s, p3s = np.asarray(p2s, float), np.asarray(p3s, float)
    if p2s.size * p3s.size > MAX_GRID:
        raise ParameterError(f"the grid has {p2s.size} x {p3s.size} = {p2s.size * p3s.size} candidates; at most"
                             f" {MAX_GRID} are allowed (use a smaller N in --p2 A:B:N or M in --p3 C:D:M)")
    P2, P3 = np.meshgrid(p2s, p3s, indexing="ij")
    return np.column_stack([np.full(P2.size, p1), P2.ravel(), P3.ravel()])


def map_figure(ev: Evaluation, p2s, p3s, path, *, threshold: float = MARGIN_THRESHOLD, marks=None,
               axes=("p2", "p3"), title=None, torque_label="peak torque up to the switch [N m]"):
    """Heatmaps of the switch time [s] (left) and the peak torque [N m] (right) over (p2, p3) at fixed p1.

    ``ev`` holds the grid of :func:`grid` (possibly only its first rows, after Ctrl-C: the rest stays white).
    Failures are grey and diverged candidates black in both panels; fragile cells (|margin| < threshold) are
    dotted red; ``marks`` maps a label to (p2, p3) (default the paper's (23) and (26)). ``axes`` names the two
    gridded parameters (any two of p1, p2, p3), ``title`` replaces the default title. Writes the figure
    atomically in the format of the suffix of ``path`` (png, pdf or svg) and returns its path.
    """
    from matplotlib.colors import ListedColormap, LogNorm

    plt = load_pyplot()
    p2s, p3s = np.asarray(p2s, float), np.asarray(p3s, float)
    shape, full = (p2s.size, p3s.size), p2s.size * p3s.size

    def grid_of(values):
        out = np.full(full, np.nan)
        out[: len(ev)] = values
        return out.reshape(shape).T  # rows p3, columns p2

    status = grid_of(ev.status.astype(float))
    margin = grid_of(ev.margin)
    p1 = float(ev.p[0, 0]) if len(ev) else float("nan")

    def edges(v):
        if v.size == 1:
            return np.array([v[0] - 0.5, v[0] + 0.5])
        mid = 0.5 * (v[1:] + v[:-1])
        return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])

    X, Y = edges(p2s), edges(p3s)
    G2, G3 = np.meshgrid(p2s, p3s)
    fragile = np.isfinite(margin) & (np.abs(margin) < threshold)
    marks = {"(23)": (4.0, 8.0), "(26)": (9.0, 5.0)} if marks is None else marks
    units = {"p1": r"$p_1$ [-]", "p2": r"$p_2$ [rad/s]", "p3": r"$p_3$ [1/s]"}
    fig, panels_ = plt.subplots(1, 2, figsize=(15, 6.2), sharey=True)
    panels = ((grid_of(ev.switch_time), "viridis", None, "switch time [s]"),
              (grid_of(np.where(ev.switched, ev.peak_torque, np.nan)), "magma_r", "log",
               torque_label))
    for ax, (values, cmap, scale, label) in zip(panels_, panels):
        ax.pcolormesh(X, Y, np.where(status == _FAILED, 1.0, np.nan), cmap=ListedColormap(["0.85"]), vmin=0, vmax=1)
        ax.pcolormesh(X, Y, np.where(status == _DIVERGED, 1.0, np.nan), cmap=ListedColormap(["k"]), vmin=0, vmax=1)
        norm = None
        if scale == "log" and np.isfinite(values).any():
            norm = LogNorm(vmin=max(1.0, np.nanmin(values)), vmax=max(2.0, np.nanmax(values)))
        mesh = ax.pcolormesh(X, Y, values, cmap=cmap, norm=norm)
        fig.colorbar(mesh, ax=ax, label=label, pad=0.02)
        if fragile.any():
            ax.plot(G2[fragile], G3[fragile], ".", ms=2, color="r", alpha=0.6,
                    label=f"fragile: |margin| < {threshold:g}")
        for (name, (m2, m3)), style in zip(marks.items(), ("X", "*", "P", "D")):
            inside = X[0] <= m2 <= X[-1] and Y[0] <= m3 <= Y[-1]
            ax.plot(m2, m3, style, ms=14, mec="k", mfc="w" if name == "(23)" else "gold",
                    label=f"paper {name}: p2 = {m2:g}, p3 = {m3:g}" + ("" if inside else " (outside the grid)"))
            if inside:
                ax.annotate(name, (m2, m3), xytext=(7, 7), textcoords="offset points", fontsize=11, weight="bold")
        ax.plot([], [], "s", color="0.85", label="no switch within the horizon")
        if (status == _DIVERGED).any():
            ax.plot([], [], "s", color="k", label="diverged")
        ax.set(xlabel=units[axes[0]], xlim=(X[0], X[-1]), ylim=(Y[0], Y[-1]), title=label)
    panels_[0].set_ylabel(units[axes[1]])
    done = "" if len(ev) == full else f"  [interrupted: {len(ev)} of {full} candidates evaluated]"
    fig.suptitle((title or f"Swing-up (16) + switch (13) over (p2, p3) at p1 = {p1:g}, MuJoCo-equivalent RK4 1 ms")
                 + done)
    fig.tight_layout()
    figure_legend(fig, panels_)
    return save_figure(fig, path)


def map_paths(p1: float, out_dir, *, fmt: str = "png"):
    """The CSV and the figure (format ``fmt``: png, pdf or svg) that :func:`run_map` writes for ``p1`` into
    ``out_dir``."""
    from pathlib import Path

    stem = Path(out_dir) / f"search_map_p1_{float(p1):g}"
    return stem.with_name(stem.name + ".csv"), figure_file(stem, fmt)


def run_map(p1: float, p2s, p3s, *, out_dir="results/search", progress: bool = False,
            threshold: float = MARGIN_THRESHOLD, horizon: float = HORIZON, jobs: int = 1,
            scheduler: str | None = None, fmt: str = "png") -> dict:
    """Evaluate the (p2, p3) grid at p1, write the heatmap (format ``fmt``: png, pdf or svg) and the CSV of every
    candidate. ``jobs``, ``scheduler``: where the chunks of candidates are evaluated
    (:class:`~acrobot_mj.studies.parallel.Engine`).

    Returns:
      dict with ``png``, ``csv`` (paths), ``evaluated``, ``grid`` (N x M), ``switched``, ``interrupted``,
      ``fastest`` (the row with the smallest switch time and margin >= threshold, or None) and ``paper`` (rows
      of (23) and (26) evaluated on their own).
    """
    from pathlib import Path

    P = grid(p1, p2s, p3s)
    with Engine(jobs=jobs, scheduler=scheduler) as engine:
        ev, interrupted = evaluate_chunked(P, progress=progress, desc="search map", horizon=horizon, engine=engine)
    csv_file, png_file = map_paths(p1, out_dir, fmt=fmt)
    rows = [ev.row(i) for i in range(len(ev))]
    csv_path = write_csv(csv_file, rows, CSV_COLUMNS)
    png = map_figure(ev, p2s, p3s, png_file, threshold=threshold)
    good = np.flatnonzero(ev.switched & (ev.margin >= threshold))
    fastest = ev.row(int(good[np.argmin(ev.switch_time[good])])) if good.size else None
    paper = evaluate([[0.5, 4.0, 8.0], [0.5, 9.0, 5.0]], horizon=horizon)
    return {"png": str(png), "csv": str(csv_path), "p1": float(p1), "grid": [len(p2s), len(p3s)],
            "evaluated": len(ev), "switched": int(ev.switched.sum()), "interrupted": interrupted,
            "threshold": threshold, "fastest": fastest,
            "paper": {"(23)": paper.row(0), "(26)": paper.row(1)}}


# --- optimize ---------------------------------------------------------------------------------------------


def pareto_front(switch_time, peak_torque) -> np.ndarray:
    """Indices of the non-dominated points (smaller switch time [s] and smaller peak torque [N m] are better),
    sorted by switch time; arrays of shape (n,), NaN entries ignored."""
    ts, pk = np.asarray(switch_time, float), np.asarray(peak_torque, float)
    idx = np.flatnonzero(np.isfinite(ts) & np.isfinite(pk))
    idx = idx[np.lexsort((pk[idx], ts[idx]))]
    front, best = [], np.inf
    for i in idx:
        if pk[i] < best:
            front.append(i)
            best = pk[i]
    return np.array(front, dtype=int)


def _score(ev: Evaluation, max_torque: float, threshold: float, horizon: float) -> np.ndarray:
    """Lower is better: the switch time [s] if feasible, else horizon + the constraint violations."""
    excess = np.maximum(ev.peak_torque / max_torque - 1.0, 0.0) + np.maximum(threshold - ev.margin, 0.0)
    feasible = ev.switched & (excess == 0)
    return np.where(feasible, ev.switch_time, horizon + 1.0 + np.where(ev.switched, 0.0, 1.0) + excess)


def robustness(p, *, rel: float = 0.01, samples: int = 256, seed: int | None = 0, horizon: float = HORIZON) -> dict:
    """Parametric fragility of one candidate: evaluate ``samples`` perturbations p * (1 + U(-rel, rel)).

    The margin measures depth in the box along one trajectory; this measures what a small change of (p1, p2,
    p3) does. Returns dict with ``rel``, ``switched_fraction`` and the range of the switch times [s] of the
    perturbed candidates that switched (``switch_time_min``, ``switch_time_max``).
    """
    p = check_candidates(p)[0]
    rng = np.random.default_rng(seed)
    q = p * (1.0 + rel * rng.uniform(-1.0, 1.0, (samples, 3)))
    q[:, 0] = np.clip(q[:, 0], 1e-6, 1 - 1e-6)
    ev = evaluate(q, horizon=horizon)
    ts = ev.switch_time[ev.switched]
    return {"rel": rel, "switched_fraction": float(ev.switched.mean()),
            "switch_time_min": float(ts.min()) if ts.size else None,
            "switch_time_max": float(ts.max()) if ts.size else None}


class OptimizeResult(NamedTuple):
    """Result of :func:`optimize`.

    Attributes:
      candidates: verified candidates, best (smallest switch time) first: dicts with p1, p2, p3, switch_time
        [s], peak_torque [N m], margin [-], the MuJoCo figures of :func:`mujoco_run` and ``robustness_1pct``
        (the fraction of 256 perturbations of p by up to 1 % that still switch, :func:`robustness`).
      rejected: candidates the evaluator proposed but MuJoCo did not confirm (same fields, ``agrees`` False).
      front: the Pareto front of switch time against peak torque (margin >= threshold), each point verified
        in MuJoCo (``agrees`` tells whether MuJoCo confirmed it).
      evaluations: everything evaluated (an :class:`Evaluation`).
      interrupted: whether Ctrl-C stopped the search or its verification early.
    """

    candidates: list
    rejected: list
    front: list
    evaluations: Evaluation
    interrupted: bool


#: ``optimize`` accepts budgets from MIN_BUDGET to MAX_BUDGET candidates
MIN_BUDGET, MAX_BUDGET = 100, 1_000_000


def whole_steps(duration: float, timestep: float = 1e-3) -> float:
    """The shortest duration [s] of whole timesteps [s] that is at least ``duration`` [s] (up to round-off).

    Switch times lie on the RK4 stage grid (half steps), so ``switch_time + settle`` is in general not a whole
    number of steps, which :func:`~acrobot_mj.sim.runner.simulate` requires.
    """
    n = max(1, math.ceil(duration / timestep - 1e-6))
    return n * timestep


#: optimize's local refinement: rounds, and the number of best points each round samples around
ROUNDS, N_ELITE = 8, 16


def refinement_rounds(budget: int, n_global: int, width):
    """``(size, sigma, label)`` of each local round of optimize (this module's and ``arm_search``'s): ROUNDS
    rounds of a whole number of points per elite, then what they leave of the budget; ``sigma`` the clouds'
    standard deviation, shrinking from 5 % to 0.3 % of the box's ``width``."""
    per_round = (budget - n_global) // ROUNDS
    per_round -= per_round % min(N_ELITE, per_round)  # a whole number of points per elite
    for k in range(ROUNDS + 1):
        size = per_round if k < ROUNDS else budget - n_global - ROUNDS * per_round
        sigma = width * 0.05 * (0.3 / 5.0) ** (min(k, ROUNDS - 1) / max(1, ROUNDS - 1))
        yield size, sigma, (f"optimize: refine {k + 1}/{ROUNDS}" if k < ROUNDS else "optimize: refine, rest of the budget")


def _cloud_centres(elite: np.ndarray, size: int) -> np.ndarray:
    """``size`` centres for a refinement cloud: the elites repeated (best first), the remainder to the best."""
    n = min(len(elite), size)
    return np.concatenate([np.repeat(elite[:n], size // n, axis=0), elite[: size % n]])


def optimize(*, max_torque: float = 180.0, budget: int = 20000, seed: int | None = 0,
             threshold: float = MARGIN_THRESHOLD, horizon: float = HORIZON, bounds=SEARCH_BOUNDS, top: int = 5,
             front_size: int = 25, settle: float = 4.0, progress: bool = False, jobs: int = 1,
             scheduler: str | None = None) -> OptimizeResult:
    """Smallest switch time with peak torque <= max_torque and margin >= threshold, over (p1, p2, p3).

    Method (sampling plus refinement, all batched): half the budget is a Latin-hypercube sample of ``bounds``;
    the other half goes to 8 rounds of local refinement, each sampling Gaussian clouds around the 16 best
    candidates so far (score: the switch time if feasible, else the horizon plus the constraint violations),
    with a spread shrinking from 5 % to 0.3 % of the box; what the rounds leave of the budget (they use a whole
    number of points per elite) is a last cloud at the smallest spread. Exactly ``budget`` candidates are
    evaluated (``MIN_BUDGET <= budget <= MAX_BUDGET``). Reproducible with ``seed``.

    Verification: the feasible candidates are re-run in MuJoCo (:func:`mujoco_run`, for switch time +
    ``settle`` seconds, rounded up to whole timesteps) best first, skipping near-duplicates (within 1 % of the
    box of a verified one), until ``top`` are confirmed: same verdict, switch time within 10 ms, MuJoCo's peak
    torque up to the switch <= max_torque, and the stabilizer balances the arm (final error <= 1e-3). The
    Pareto front (thinned to ``front_size`` points) is verified the same way (without the torque limit).

    Ctrl-C (KeyboardInterrupt) stops the stage it falls in and keeps what was found: during sampling or
    refinement the rest of the search is skipped and what was evaluated is verified; during verification the
    candidates and front points verified so far are kept and the rest is skipped. ``interrupted`` tells.
    SIGTERM and SIGHUP (:func:`~acrobot_mj.studies.parallel.is_ctrl_c`) propagate.

    ``jobs``, ``scheduler``: where the chunks of candidates are evaluated
    (:class:`~acrobot_mj.studies.parallel.Engine`); every candidate is drawn here, so the result is the same.
    """
    from scipy.stats import qmc

    max_torque, threshold, horizon = (positive_number(name, v) for name, v in (
        ("max_torque", max_torque), ("threshold", threshold), ("horizon", horizon)))
    if not (isinstance(budget, (int, np.integer)) and not isinstance(budget, bool)
            and MIN_BUDGET <= budget <= MAX_BUDGET):
        raise ParameterError(f"budget must be an integer from {MIN_BUDGET} to {MAX_BUDGET} (candidates to"
                             f" evaluate), got {budget!r}")
    budget = int(budget)
    rng = np.random.default_rng(seed)
    lo, hi = np.array(bounds, dtype=float).T
    width = hi - lo
    with Engine(jobs=jobs, scheduler=scheduler) as engine:
        n_global = budget // 2
        p = lo + width * qmc.LatinHypercube(d=3, seed=rng).random(n_global)
        ev, interrupted = evaluate_chunked(p, progress=progress, desc="optimize: sampling", horizon=horizon,
                                           engine=engine)
        parts = [ev]
        for size, sigma, desc in refinement_rounds(budget, n_global, width):
            if interrupted or size == 0:
                break
            allev = Evaluation.concat(parts)
            score = _score(allev, max_torque, threshold, horizon)
            elite = allev.p[np.argsort(score, kind="stable")[:N_ELITE]]
            cloud = _cloud_centres(elite, size)
            cloud = cloud + rng.normal(size=cloud.shape) * sigma
            cloud = np.clip(cloud, lo, hi)
            ev, interrupted = evaluate_chunked(cloud, progress=progress, desc=desc, horizon=horizon, engine=engine)
            parts.append(ev)
    allev = Evaluation.concat(parts)

    def verified(i: int, *, limit: float | None):
        row = allev.row(i)
        duration = whole_steps(row["switch_time"] + settle) if row["switched"] else horizon
        row.update(mujoco_run(row["p1"], row["p2"], row["p3"], duration=duration))
        row["agrees"] = bool(agrees(row, row) and row["mujoco_balanced"]
                             and (limit is None or row["mujoco_peak_torque"] <= limit))
        return row

    score = _score(allev, max_torque, threshold, horizon)
    order = np.argsort(score, kind="stable")
    order = order[score[order] < horizon]  # the feasible ones
    robust = np.flatnonzero(allev.switched & (allev.margin >= threshold))
    front_idx = robust[pareto_front(allev.switch_time[robust], allev.peak_torque[robust])]
    if front_idx.size > front_size:
        front_idx = front_idx[np.unique(np.linspace(0, front_idx.size - 1, front_size).round().astype(int))]
    candidates, rejected, front, tried = [], [], [], 0
    try:
        for i in order:
            if len(candidates) >= top or tried >= 10 * top:
                break
            if any(np.all(np.abs(allev.p[i] - np.array([c["p1"], c["p2"], c["p3"]])) <= 0.01 * width)
                   for c in candidates):
                continue
            tried += 1
            row = verified(int(i), limit=max_torque)
            row["robustness_1pct"] = robustness(allev.p[i], rel=0.01, seed=seed,
                                                horizon=horizon)["switched_fraction"]
            (candidates if row["agrees"] else rejected).append(row)
        for i in front_idx:
            front.append(verified(int(i), limit=None))
    except KeyboardInterrupt as exc:
        if not is_ctrl_c(exc):  # SIGTERM, SIGHUP: the command stops
            raise
        interrupted = True
    return OptimizeResult(candidates, rejected, front, allev, interrupted)


def pareto_figure(result: OptimizeResult, path, *, max_torque: float, threshold: float = MARGIN_THRESHOLD):
    """Switch time [s] against peak torque [N m]: all robust successes, the verified Pareto front, (26). Writes the
    figure atomically in the format of the suffix of ``path`` (png, pdf or svg) and returns its path."""
    plt = load_pyplot()
    ev = result.evaluations
    ok = ev.switched & (ev.margin >= threshold)
    fig, ax = plt.subplots(figsize=(8, 5.5))
    ax.scatter(ev.switch_time[ok], ev.peak_torque[ok], s=3, color="0.7", alpha=0.5,
               label=f"evaluated, switched, margin >= {threshold:g} ({int(ok.sum())})")
    f = result.front
    if f:
        ax.step([r["switch_time"] for r in f], [r["peak_torque"] for r in f], where="post", color="0.2", lw=1)
        for agreed, style, lab in ((True, "o", "Pareto front, confirmed in MuJoCo"),
                                   (False, "x", "Pareto front, not confirmed")):
            sel = [r for r in f if r["agrees"] == agreed]
            if sel:
                ax.plot([r["switch_time"] for r in sel], [r["peak_torque"] for r in sel], style, color="0.2",
                        label=lab)
    if result.candidates:
        b = result.candidates[0]
        ax.plot(b["switch_time"], b["peak_torque"], "D", ms=9, color=controller_color("search-best"), mec="k",
                label=f"best verified: p = ({b['p1']:.3f}, {b['p2']:.3f}, {b['p3']:.3f})")
    p26 = evaluate([[0.5, 9.0, 5.0]])
    ax.plot(p26.switch_time[0], p26.peak_torque[0], "*", ms=15, color=controller_color("paper"), mec="k",
            label="paper (26)")
    ax.axhline(max_torque, color="k", ls=":", lw=1, label=f"torque limit {max_torque:g} N m")
    ax.set(xlabel="switch time [s]", ylabel="peak torque up to the switch [N m]", yscale="log",
           title="Pareto front: switch time vs peak torque")
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    figure_legend(fig, [ax], ncol=2)
    return save_figure(fig, path)


#: The best verified candidate found by ``acrobot-mj search optimize --max-torque 180 --budget 20000 --seed 0``
#: (MuJoCo: switch at 3.632 s, peak torque 140.1 N m, balanced). ``tests/test_search.py`` re-verifies it in
#: MuJoCo; re-run that command to reproduce it.
BEST_KNOWN = (0.9063872621968516, 10.516559149039741, 13.482405738115451)


def best_known_candidate():
    """:data:`BEST_KNOWN` as a :class:`~acrobot_mj.controllers.trajectory.Trajectory` (used by ``compare``, ``robustness``)."""
    return Trajectory(*BEST_KNOWN)
