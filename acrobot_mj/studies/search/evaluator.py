"""The batched closed-loop evaluator of the search, for any arm (the paper's two-link Acrobot is n = 2).

A candidate is a plan of :class:`~acrobot_mj.controllers.planned.PlannedController` as an array of shape (nu, 4):
one row ``(p1, p2, p3, end_turns)`` per active joint (in ``arm.active`` order), each joint's start angle that of
the initial state, its end angle 2 pi end_turns (:meth:`Plan.for_arm <acrobot_mj.controllers.planned.Plan.for_arm>`).
A batch has shape (m, nu, 4); the paper's (p1, p2, p3) are the plans ``(p1, p2, p3, -1)`` of its elbow
(:func:`~acrobot_mj.studies.search.common.paper_candidates`).

* **Same model code.** A numba kernel (``prange`` over candidates) built only from the package's ``@jitable``
  kernels: :func:`~acrobot_mj.controllers.planned.tracking_torque_kernel` (the plan (9)-(11) and the collocated
  tracking law (16); the accelerations it gives come from the same solve,
  :func:`~acrobot_mj.arm.kernels.active_torque_kernel`), :func:`~acrobot_mj.controllers.planned.in_box_kernel`
  (the switch (13) over all joints), :func:`~acrobot_mj.controllers.planned.box_ratio_kernel` (the margin) and the
  RK4 of :func:`~acrobot_mj.arm.kernels.rk4_stage_kernel` and :func:`~acrobot_mj.arm.kernels.rk4_combine_kernel`.
  No formula is written here. For a lossless two-link Acrobot (the paper's arm) the stage physics is the paper's
  closed form, :func:`~acrobot_mj.arm.paper_model.drift_input_terms` (6)-(8) and
  :func:`~acrobot_mj.controllers.paper.pd_tracking_torque` (16): the same model as the n-link one to round-off
  (``tests/test_search.py`` holds the two equal), at a fraction of its cost. Every array of the step loop is on
  the stack, so numba counts no references in the loop.
* **Same integrator as MuJoCo.** Classic RK4 at the fixed step with MuJoCo's Butcher table and weights (1/6, 1/3,
  1/3, 1/6, summed in MuJoCo's order), time advanced as ``t += h``, the controller evaluated at each of the four
  stages with the stage state and time (t, t + h/2, t + h/2, t + h), exactly what MuJoCo's RK4 does with the
  control callback. The switch is latched at the first stage state in the box (13), as the controllers do; the
  state at the horizon is checked too (the runner calls the controller there). With a ``control_period`` of k
  timesteps, as ``simulate(control_period=...)`` (a zero-order hold): the law, the switch test, the margin's
  ratio and the peak torque at the start of every k-th step only, from the state there, and its torques held over
  the RK4 stages of the k steps (the accelerations of the held torques from the same model:
  :func:`~acrobot_mj.arm.kernels.qacc_kernel`, or the closed form's (6)-(8) on a lossless two-link arm). On a
  hinge-only model it agrees with MuJoCo to ~1e-10 (agreement to rounding, not bitwise: the physics functions are
  the closed form).
* **Per candidate:** ``switched``, ``switch_time`` [s], ``peak_torque`` (m, nu) [N m] (largest |tau| of each motor
  over the step-start (first-stage) torques while tracking: what MuJoCo's log records up to the switch; held,
  every torque applied),
  ``margin`` (below), ``status`` (failed / switched / diverged: non-finite state, |qdot| > 1e4 rad/s or
  |q| > 1e9 rad), ``steps``.
* **Early stop.** A candidate that switched is integrated only for the margin window after the switch; a
  failure runs to the horizon.

The margin. The switch happens on the boundary of the box, so depth is measured on the *tracking-only*
trajectory (the tracker kept on as if no switch happened), with the box ratio r(z) = max_i |e_i| / alpha_i over
the 2n errors of (13) (``in_box(z) <=> r(z) <= 1``): a candidate that switched at t_s has ``margin = 1 - min r``
over the entry state and the step-start states at times in [t_s, t_s + window] (1 = through the centre of the
box, 0 = grazing); one that did not switch has ``margin = 1 - min r`` over all step starts up to the horizon,
which is < 0 (-0.02 = a near miss by 2 % of a half-width). So |margin| is how far the verdict is from flipping,
in units of the box half-widths; verdicts are claimed to agree with MuJoCo for ``|margin| >= MARGIN_THRESHOLD``
(``search verify`` measures it).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numba.core import cgutils, types
from numba.extending import intrinsic
from numba.np.arrayobj import populate_array

from acrobot_mj.arm import dynamics, kernels
from acrobot_mj.arm.builtin import arm_from
from acrobot_mj.arm import paper_model
from acrobot_mj.arm.description import ACTIVE, PASSIVE, Arm
from acrobot_mj.arm.params import PAPER
from acrobot_mj.controllers import planned
from acrobot_mj.controllers.paper import PAPER_KD, PAPER_KP, SWITCHING_RULES, TWO_PI, pd_tracking_torque
from acrobot_mj.controllers.planned import MAX_END_TURNS, Plan, checked_alpha, hanging_state
from acrobot_mj.controllers.trajectory import planned_terms
from acrobot_mj.errors import ParameterError, positive_number
from acrobot_mj.studies.parallel import map_prefix
from acrobot_mj.studies.search.common import HORIZON, STATUS, WINDOW, hold_steps

__all__ = ["Evaluation", "check_plans", "evaluate", "evaluate_chunked", "plan_of", "initial_state_of"]

_FAILED, _SWITCHED, _DIVERGED = 0, 1, 2
_VMAX = 1e4  # |qdot| beyond this [rad/s] counts as diverged


class Evaluation(NamedTuple):
    """Results of :func:`evaluate` for m candidates.

    Attributes:
      plans: the candidates, (m, nu, 4) rows (p1 [-], p2 [rad/s], p3 [1/s], end_turns) per active joint.
      switched: (m,) whether (13) was reached within the horizon.
      switch_time: (m,) time of the switch [s]; NaN where not switched.
      peak_torque: (m, nu) largest |tau| [N m] of each motor's step-start torques up to the switch (over the whole
        horizon for a failure; up to the divergence for a diverged candidate).
      margin: (m,) depth in the box [-]: in [0, 1] if switched, < 0 if not.
      status: (m,) index into :data:`~acrobot_mj.studies.search.common.STATUS`.
      steps: (m,) RK4 steps integrated (for speed accounting).
    """

    plans: np.ndarray
    switched: np.ndarray
    switch_time: np.ndarray
    peak_torque: np.ndarray
    margin: np.ndarray
    status: np.ndarray
    steps: np.ndarray

    def __len__(self) -> int:  # noqa: D105
        return int(self.plans.shape[0])

    @property
    def p(self) -> np.ndarray:
        """(m, 3) the first active joint's (p1, p2, p3): the paper's candidates on its arm."""
        return self.plans[:, 0, :3]

    def row(self, i: int, *, flat: bool = False) -> dict:
        """Candidate i as plain Python values: ``params`` (nu lists of p1, p2, p3, end_turns), ``switched``,
        ``switch_time`` (None when not switched), ``peak_torque`` (nu), ``margin``, ``status``. ``flat``: a
        one-motor candidate as the paper writes it, ``p1``, ``p2``, ``p3`` and one ``peak_torque``."""
        st = float(self.switch_time[i])
        figures = {"switched": bool(self.switched[i]), "switch_time": None if math.isnan(st) else st}
        if flat:
            r = self.plans[i, 0]
            return {"p1": float(r[0]), "p2": float(r[1]), "p3": float(r[2])} | figures | {
                "peak_torque": float(self.peak_torque[i, 0]), "margin": float(self.margin[i]),
                "status": STATUS[int(self.status[i])]}
        return {"params": [[float(r[0]), float(r[1]), float(r[2]), int(round(r[3]))] for r in self.plans[i]]} | (
            figures | {"peak_torque": [float(x) for x in self.peak_torque[i]], "margin": float(self.margin[i]),
                       "status": STATUS[int(self.status[i])]})

    def take(self, idx) -> "Evaluation":
        """The candidates at ``idx`` (index array or boolean mask)."""
        return Evaluation(*(np.asarray(f)[idx] for f in self))

    @staticmethod
    def concat(parts, nu: int) -> "Evaluation":
        """One :class:`Evaluation` of several, in order (empty with nu motors if there are none)."""
        parts = list(parts)
        if not parts:
            return Evaluation(np.empty((0, nu, 4)), np.empty(0, bool), np.empty(0), np.empty((0, nu)),
                              np.empty(0), np.empty(0, np.int8), np.empty(0, np.int64))
        return Evaluation(*(np.concatenate(fs) for fs in zip(*parts)))


# --- the kernel ---------------------------------------------------------------------------------------------

# No fastmath: with reassociation and contraction allowed, LLVM rounds differently when a kernel is compiled in
# the process than when it is loaded from numba's disk cache, so a result would depend on the cache's state; without
# them the rounding is IEEE's, the same everywhere. Module-level functions, not closures: numba's disk cache keys a
# closure on its cells, which differ per process.
_OPTS = {"fastmath": False, "error_model": "numpy"}
# the box kernels, compiled inline into the search's kernel (the same functions the controller calls); the tracking
# kernel is called, not inlined (inlined, numba's IR check loses a variable of active_torque_kernel's loops)
_in_box = numba.njit(inline="always", **_OPTS)(planned.in_box_kernel)
_box_ratio = numba.njit(inline="always", **_OPTS)(planned.box_ratio_kernel)


@intrinsic
def _scratch(typingctx, shape):
    """A C-contiguous float64 array of ``shape`` (an int or a tuple of ints) on the calling function's stack, valid
    until it returns (call it outside loops: each call takes stack). It owns no memory, so numba counts no
    references on it (on a heap array, an atomic operation wherever an inlined kernel takes it: most of the step
    loop's cost), and LLVM may keep its elements in registers."""
    if isinstance(shape, types.Integer):
        ndim = 1
    elif isinstance(shape, types.UniTuple) and isinstance(shape.dtype, types.Integer):
        ndim = shape.count
    else:
        return None
    array = types.Array(types.float64, ndim, "C")

    def codegen(context, builder, sig, args):
        (shape_type,), (value,) = sig.args, args
        if isinstance(shape_type, types.Integer):
            dims = [context.cast(builder, value, shape_type, types.intp)]
        else:
            dims = [context.cast(builder, d, shape_type.dtype, types.intp) for d in cgutils.unpack_tuple(builder, value)]
        total = context.get_constant(types.intp, 1)
        for d in dims:
            total = builder.mul(total, d)
        data = builder.alloca(context.get_value_type(types.float64), size=total)
        strides, stride = [], context.get_constant(types.intp, 8)
        for d in reversed(dims):
            strides.insert(0, stride)
            stride = builder.mul(stride, d)
        out = context.make_array(array)(context, builder)
        populate_array(out, data=data, shape=dims, strides=strides, itemsize=context.get_constant(types.intp, 8),
                       meminfo=None)
        return out._getvalue()

    return array(shape), codegen


@intrinsic
def _scratch_copy(typingctx, source):
    """A copy of the C-contiguous array ``source`` on the calling function's stack (as :func:`_scratch`)."""
    if not isinstance(source, types.Array) or source.layout != "C":
        return None
    array = types.Array(source.dtype, source.ndim, "C")

    def codegen(context, builder, sig, args):
        src = context.make_array(sig.args[0])(context, builder, value=args[0])
        data = builder.alloca(context.get_value_type(source.dtype), size=src.nitems)
        cgutils.raw_memcpy(builder, data, src.data, src.nitems, context.get_abi_sizeof(
            context.get_value_type(source.dtype)))
        out = context.make_array(array)(context, builder)
        populate_array(out, data=data, shape=src.shape, strides=src.strides, itemsize=src.itemsize, meminfo=None)
        return out._getvalue()

    return array(source), codegen


@numba.njit(inline="always", **_OPTS)
def _rate_ratio(w, alpha):
    # the rate half of box_ratio_kernel: a lower bound of the ratio that needs no fmod
    rr_n = w.shape[0]  # (local names unique: the kernel is inlined into its callers)
    rr_r = 0.0
    for rr_i in range(rr_n):
        rr_r = max(rr_r, abs(w[rr_i]) / alpha[rr_n + rr_i])
    return rr_r


@numba.njit(inline="always", **_OPTS)
def _closed_acc(kc, y, w, tau, acc, stage):
    # the closed form's accelerations (6)-(8) (acc[stage]) of the elbow torque tau[0] at the stage state (y, w)
    ca_g1, ca_g2, ca_h1, ca_h2 = paper_model.drift_input_terms(y[0], y[1], w[0], w[1], kc)
    acc[stage, 0], acc[stage, 1] = ca_g1 + ca_h1 * tau[0], ca_g2 + ca_h2 * tau[0]


@numba.njit(inline="always", **_OPTS)
def _held_stage(k, kc, closed, y, w, tau, qdd, work, acc, stage):
    # the accelerations (acc[stage]) that the held torques tau give at the stage state (y, w); qdd: (n,) scratch
    # of the n-link forward dynamics (local names unique: the kernel is inlined into its callers)
    if closed:
        _closed_acc(kc, y, w, tau, acc, stage)
    else:
        kernels.qacc_kernel(k, y, w, tau, qdd, work)
        for hs_j in range(y.shape[0]):
            acc[stage, hs_j] = qdd[hs_j]


@numba.njit(inline="always", **_OPTS)
def _stage(k, kc, closed, t, y, w, plan, Kp, Kd, tau, v, work, pwork, ref, acc, stage):
    # the tracking torques (tau) of RK4 stage ``stage`` and the accelerations they give on the model (acc[stage])
    # (local names unique: the kernel is inlined into its callers)
    if closed:
        # a lossless two-link Acrobot: the paper's closed form (1)-(8) and (16), the same model as the n-link one
        # to round-off at a quarter of its cost; stages 2 and 3 share their plan terms (ref[1]), and stage 4's
        # (ref[0]) are the next step's stage 1's
        if stage == 1 or stage == 3:
            sg_r = 1 if stage == 1 else 0
            ref[sg_r, 0], ref[sg_r, 1], ref[sg_r, 2] = planned_terms(t, plan[0, 0], plan[0, 1], plan[0, 2],
                                                                     plan[0, 3], plan[0, 4])
        sg_u = 1 if stage == 1 or stage == 2 else 0
        tau[0] = pd_tracking_torque(y[0], y[1], w[0], w[1], ref[sg_u, 0], ref[sg_u, 1], ref[sg_u, 2], Kp, Kd, kc)
        _closed_acc(kc, y, w, tau, acc, stage)
    else:
        # any arm: v on the active joints, the passive ones left in pwork by active_torque_kernel (no second
        # forward-dynamics solve)
        planned.tracking_torque_kernel(k, t, y, w, plan, Kp, Kd, tau, v, work, pwork)
        sg_n = y.shape[0]
        for sg_a in range(k.active.shape[0]):
            acc[stage, k.active[sg_a]] = v[sg_a]
        for sg_i in range(k.passive.shape[0]):
            acc[stage, k.passive[sg_i]] = pwork[sg_n + 1, sg_i]


@numba.njit(cache=True, **_OPTS)
def _run_one(c, z0, nsteps, h, hold, wsteps, Kp, Kd, box, use_rem, terms, kc, closed, peak):
    # every array the step loop reads or writes is on the stack (the arguments are copied in); hold 0: the law at
    # every stage; hold k >= 1: the law at the start of every k-th step, its torques held over the k steps
    k = dynamics.ArmTerms(_scratch_copy(terms.H), _scratch_copy(terms.gbeta), _scratch_copy(terms.damping),
                          _scratch_copy(terms.active), _scratch_copy(terms.passive))
    n = z0.shape[0] // 2
    nu = c.shape[0]
    plan, qe, alpha = _scratch((nu, 5)), _scratch(n), _scratch(2 * n)
    for j in range(n):
        qe[j], alpha[j], alpha[n + j] = 0.0, box[j], box[n + j]
    for a in range(nu):
        j = k.active[a]
        plan[a, 0], plan[a, 1], plan[a, 2] = c[a, 0], c[a, 1], c[a, 2]
        plan[a, 3], plan[a, 4] = z0[j], TWO_PI * c[a, 3]
        qe[j] = plan[a, 4]
    q, qd, y, w = _scratch(n), _scratch(n), _scratch(n), _scratch(n)
    for j in range(n):
        q[j], qd[j] = z0[j], z0[n + j]
    acc, vel = _scratch((4, n)), _scratch((4, n))  # the stages' accelerations and rates (vel[0] = qd)
    tau, v, qdd = _scratch(nu), _scratch(nu), _scratch(n)
    work, pwork = _scratch(kernels.work_shape(n)), _scratch(kernels.active_work_shape(n))
    ref = _scratch((2, 3))  # the closed form's plan terms at the step's start and middle
    if closed:
        ref[0, 0], ref[0, 1], ref[0, 2] = planned_terms(0.0, plan[0, 0], plan[0, 1], plan[0, 2], plan[0, 3],
                                                        plan[0, 4])
    for a in range(nu):
        peak[a] = 0.0
    t = 0.0
    hh = 0.5 * h
    switched = False
    ts = np.nan
    rmin = np.inf
    stop = nsteps
    status = _FAILED
    steps = 0
    for i in range(nsteps):
        if i >= stop:
            break
        # stage 1 at (t, z): the controller's call (every step, or every hold-th step), else the held torques
        if hold == 0 or i % hold == 0:
            if not switched and _in_box(q, qd, qe, alpha, use_rem):
                switched, ts, stop = True, t, i + wsteps
            if _rate_ratio(qd, alpha) < rmin:  # the ratio is >= its rate half: skip the fmod otherwise
                rmin = min(rmin, _box_ratio(q, qd, qe, alpha, use_rem))
            if hold != 0 and closed:  # the plan terms at t (per stage, the last step's stage 4 left them)
                ref[0, 0], ref[0, 1], ref[0, 2] = planned_terms(t, plan[0, 0], plan[0, 1], plan[0, 2], plan[0, 3],
                                                                plan[0, 4])
            _stage(k, kc, closed, t, q, qd, plan, Kp, Kd, tau, v, work, pwork, ref, acc, 0)
            if not switched:
                for a in range(nu):
                    peak[a] = max(peak[a], abs(tau[a]))
        else:
            _held_stage(k, kc, closed, q, qd, tau, qdd, work, acc, 0)
        for j in range(n):
            vel[0, j] = qd[j]
        # stages 2, 3 at t + h/2 and 4 at t + h
        for stage in range(1, 4):
            ts_s = t + hh if stage < 3 else t + h
            kernels.rk4_stage_kernel(q, qd, vel, acc, stage, h, y, w)
            for j in range(n):
                vel[stage, j] = w[j]
            if hold != 0:
                _held_stage(k, kc, closed, y, w, tau, qdd, work, acc, stage)
                continue
            if not switched and _in_box(y, w, qe, alpha, use_rem):
                # the window starts at the next step start for a switch at the step's end
                switched, ts, stop = True, ts_s, i + wsteps + (1 if stage == 3 else 0)
                rmin = min(rmin, _box_ratio(y, w, qe, alpha, use_rem))
            _stage(k, kc, closed, ts_s, y, w, plan, Kp, Kd, tau, v, work, pwork, ref, acc, stage)
        kernels.rk4_combine_kernel(q, qd, vel, acc, h)
        finite = True
        for j in range(n):
            if not (abs(qd[j]) < _VMAX and abs(q[j]) < 1e9):
                finite = False
        t = t + h
        steps += 1
        if not finite:
            status = _DIVERGED
            break
    if status != _DIVERGED:
        if not switched and _in_box(q, qd, qe, alpha, use_rem):
            switched, ts = True, t  # the runner calls the controller at the final state too
        rmin = min(rmin, _box_ratio(q, qd, qe, alpha, use_rem))
        status = _SWITCHED if switched else _FAILED
    return ts, 1.0 - rmin, status, steps


@numba.njit(cache=True, parallel=True, **_OPTS)
def _batch(C, z0, nsteps, h, hold, wsteps, Kp, Kd, alpha, use_rem, k, kc, closed, out_ts, out_peak, out_margin,
           out_status, out_steps):
    for m in numba.prange(C.shape[0]):
        ts, margin, status, steps = _run_one(C[m], z0, nsteps, h, hold, wsteps, Kp, Kd, alpha, use_rem, k, kc,
                                              closed, out_peak[m])
        out_ts[m] = ts
        out_margin[m] = margin
        out_status[m] = status
        out_steps[m] = steps


# --- the front ends -------------------------------------------------------------------------------------------


def _closed_form(arm: Arm):
    """(coefficients, True) of the paper's closed form for a lossless two-link Acrobot, else (the paper's, False)."""
    if arm.joints == (PASSIVE, ACTIVE) and arm.lossless:
        return paper_model.coefficients(arm.to_params()), True
    return paper_model.coefficients(PAPER), False


def check_plans(arm: Arm, candidates) -> np.ndarray:
    """``candidates`` as a float array (m, nu, 4) of rows (p1, p2, p3, end_turns) valid for ``arm``; a single
    plan (nu, 4) is one candidate. Else ParameterError naming the candidate and what is allowed."""
    nu = len(arm.active)
    try:
        c = np.array(candidates, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"candidates must be numbers (p1, p2, p3, end_turns), got {candidates!r}") from exc
    if c.ndim == 2 and c.shape == (nu, 4):
        c = c[None]
    if c.ndim != 3 or c.shape[1:] != (nu, 4):
        raise ParameterError(f"candidates must have shape (m, {nu}, 4): for each of the {nu} active joints"
                             f" {[j + 1 for j in arm.active]} a row (p1, p2, p3, end_turns); got shape {c.shape}")
    flat = c.reshape(-1, 4)
    with np.errstate(invalid="ignore"):
        checks = (("finite", np.all(np.isfinite(flat), axis=1)),
                  ("p1 in the open interval (0, 1)", (flat[:, 0] > 0) & (flat[:, 0] < 1)),
                  ("p2 > 0 rad/s", flat[:, 1] > 0), ("p3 > 0 1/s", flat[:, 2] > 0),
                  (f"a whole number of end turns from -{MAX_END_TURNS} to {MAX_END_TURNS}",
                   (flat[:, 3] == np.round(flat[:, 3])) & (np.abs(flat[:, 3]) <= MAX_END_TURNS)))
    for name, ok in checks:
        if not np.all(ok):
            i = int(np.flatnonzero(~ok)[0])
            raise ParameterError(f"candidate {i // nu}, joint {arm.active[i % nu] + 1}: (p1, p2, p3, end_turns) ="
                                 f" {flat[i].tolist()}: must be {name}")
    return np.ascontiguousarray(c)


def initial_state_of(arm: Arm, initial_state=None) -> np.ndarray:
    """The start z [rad, rad/s] of a search on ``arm``: ``initial_state`` checked, or hanging at rest (22)."""
    z0 = hanging_state(arm) if initial_state is None else np.asarray(initial_state, dtype=float)
    if z0.shape != (2 * arm.n,) or not np.all(np.isfinite(z0)):
        raise ParameterError(f"initial_state must be {2 * arm.n} finite numbers (q, qdot), got {initial_state!r}")
    return np.ascontiguousarray(z0)


def evaluate(arm, candidates, *, horizon: float = HORIZON, timestep: float = 1e-3, window: float = WINDOW,
             Kp: float = PAPER_KP, Kd: float = PAPER_KD, alpha=None, switching: str = "rem",
             initial_state=None, control_period: float | None = None) -> Evaluation:
    """Evaluate the closed loop of :class:`~acrobot_mj.controllers.planned.PlannedController` (tracking until
    (13)) for every candidate plan of ``arm`` (name, TOML file or :class:`Arm`).

    Args:
      candidates: (m, nu, 4) or (nu, 4) rows (p1 [-], p2 [rad/s], p3 [1/s], end_turns) per active joint.
      horizon: (13) must be reached by this time [s], rounded to whole timesteps; timestep: RK4 step [s]
        (MuJoCo's ``opt.timestep``); window: how long after the switch the tracking-only run is continued to
        measure the margin [s].
      Kp, Kd, alpha, switching: as :class:`PlannedController` (defaults the paper's (24), MATLAB-``rem`` box).
      initial_state: z at t = 0 [rad, rad/s] (default hanging, (22)); the plans start at its angles.
      control_period: the controller's sampling period [s], a whole number k of timesteps, as
        ``simulate(control_period=...)``: the law (and the switch test (13), the margin, the peak torque) at the
        start of every k-th step with the state there, its torques held over the k steps' RK4 stages; None (the
        default): the law at every RK4 stage.

    Returns:
      an :class:`Evaluation`. The first call compiles the kernel (numba, cached on disk: once per install).
    """
    arm = arm_from(arm)
    c = check_plans(arm, candidates)
    horizon, timestep, window, Kp, Kd = (positive_number(name, v) for name, v in (
        ("horizon", horizon), ("timestep", timestep), ("window", window), ("Kp", Kp), ("Kd", Kd)))
    a = checked_alpha(arm.n, alpha)
    if switching not in SWITCHING_RULES:
        raise ParameterError(f"switching must be one of {SWITCHING_RULES}, got {switching!r}")
    z0 = initial_state_of(arm, initial_state)
    hold = hold_steps(control_period, timestep)
    nsteps = int(round(horizon / timestep))
    if nsteps < 1:
        raise ParameterError(f"horizon ({horizon} s) must be at least one timestep ({timestep} s)")
    wsteps = max(1, int(round(window / timestep)))
    m, nu = c.shape[0], c.shape[1]
    ts, peak, margin = np.empty(m), np.empty((m, nu)), np.empty(m)
    status, steps = np.empty(m, np.int8), np.empty(m, np.int64)
    if m:
        with numba.parallel_chunksize(8):  # switched candidates stop early: small chunks balance the threads
            kc, closed = _closed_form(arm)
            _batch(c, z0, nsteps, float(timestep), hold, wsteps, float(Kp), float(Kd), a, switching == "rem",
                   dynamics.terms(arm), kc, closed, ts, peak, margin, status, steps)
    return Evaluation(c, status == _SWITCHED, ts, peak, margin, status, steps)


def evaluate_task(task) -> Evaluation:
    """:func:`evaluate` of one task ``(arm, candidates, keywords)``, the unit of work of an engine's map."""
    arm, c, kwargs = task
    return evaluate(arm, c, **kwargs)


def evaluate_chunked(arm, candidates, *, chunk: int = 1024, progress: bool = False, desc: str = "search",
                     engine=None, **kwargs) -> tuple[Evaluation, bool]:
    """:func:`evaluate` in chunks of ``chunk`` candidates, one task each on ``engine`` (an
    :class:`~acrobot_mj.studies.parallel.Engine`; None: this process), a tqdm bar on stderr when ``progress``.
    The result does not depend on the engine: every candidate is evaluated on its own. Ctrl-C (KeyboardInterrupt)
    stops the evaluation and keeps the chunks finished from the first.

    Returns ``(evaluation, interrupted)``; the evaluation holds the first ``len(evaluation)`` candidates.
    """
    arm = arm_from(arm)
    c = check_plans(arm, candidates)
    tasks = [(arm, c[start:start + chunk], kwargs) for start in range(0, len(c), chunk)]
    parts, interrupted = map_prefix(engine, evaluate_task, tasks, progress=progress, desc=desc, unit="cand",
                                    weights=[len(t[1]) for t in tasks], what="chunk")
    return Evaluation.concat(parts, c.shape[1]), interrupted


def plan_of(arm, rows, *, initial_state=None) -> Plan:
    """The :class:`Plan` of one candidate (nu, 4), starting at the angles of ``initial_state`` (default hanging)."""
    arm = arm_from(arm)
    return Plan.for_arm(arm, check_plans(arm, rows)[0], start=initial_state_of(arm, initial_state))
