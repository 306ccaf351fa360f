"""Measurements behind the README's "what caps the score": linear facts about balancing this arm.

Run: ``.venv/bin/python scripts/robustness_limits.py [--quick] [--json]`` (full size about 15 s).

1. Simultaneous stabilization: how many of the 105 variations of the model category (m1 l1, J1, m2 l2, m2, J2 x
   0.75 ... 1.25, 21 levels each; ``acrobot_mj.studies.robustness.cases.model_variation``) one balancing gain designed on the
   nominal model keeps stable at the upright, (a) for the torque law ``tau = -K z`` over random gains around the
   nominal LQR gain, (b) for the law of robust2 (``v = q2ddot = -K z`` made exact on the nominal model, then
   applied to the true arm) over a grid of real pole sets.
2. The ratio K1 / K2 of the position gains over that grid: a linear balancer at rest holds q2 = -(K1 / K2) q1,
   so a shoulder stuck by friction at q1 would leave the elbow (K1 / K2) times as far off (the friction runs do
   not stick, though: they end in a limit cycle, item 6).
3. The swing-up's tracking loop under a wrong elbow inertia: the first time the TVLQR swing-up of
   ``acrobot_mj.controllers.tvlqr.TVLQRController`` (fed the true state, no estimator, no abort) asks more than 10 kN m on
   the arm with J2 x 0.75, at a 2 ms and a 0.5 ms step.
4. The elbow swing needed after a shoulder pulse: the linear closed loop's peak |q2| after an impulse of a
   7 N m, 70 ms Gaussian pulse (``a sigma sqrt(2 pi)`` [N m s]) on the shoulder, for several balancers.
5. Shoulder damping: the damping at which the nominal "pfl" balancer (the paper's poles) turns unstable on the
   damped arm (bisection on the linearization), and the critical damping of
   ``acrobot_mj.controllers.adaptive.critical_shoulder_damping`` where no gain is stable (the unstable mode meets the
   right-half-plane zero sqrt(d2 / N12) of the elbow-to-shoulder transfer).
6. Shoulder Coulomb friction: robust2 runs of the model category at four friction levels; the largest |q2| and
   |q2dot| over the last 2 s (a limit cycle whose size grows in proportion to the friction; the success test
   looks only at the final state, so whether such a run passes depends on the cycle's phase at t = 10 s).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math

import numpy as np

from acrobot_mj.arm import paper_model as dynamics
from acrobot_mj.arm.params import PAPER
from acrobot_mj.controllers.paper import pfl_torque, place_gain
from acrobot_mj.controllers.tvlqr import pfl_linearize
from acrobot_mj.studies.robustness.cases import cases, model_variation
from acrobot_mj.studies.robustness.runs import disturbed_run

VARIABLES = ("m1l1", "J1", "m2l2", "m2", "J2")
POLE_VALUES = (1, 1.5, 2, 2.5, 3, 4, 5, 6, 8, 10, 15, 20)


def variations(levels: int = 21):
    return [model_variation(v, f)[0] for v in VARIABLES for f in np.linspace(0.75, 1.25, levels)]


def torque_law_search(arms, samples: int, seed: int = 0, screen: int = 6) -> dict:
    """Random gains (log-normal around the nominal LQR gain, then refined around the best): the most variations
    stable at once and the best worst-case spectral abscissa [1/s] (> 0: some variation unstable).

    Each gain's eigenvalues are computed first on the ``screen`` variations that were the least stable under the
    current best gain; on all of them only where that could change the outcome: where the screen's worst is below
    the best so far, or where the screen leaves more variations possibly stable than the most found so far. The
    others can move neither figure (a maximum over all variations is at least the maximum over some), so the result
    is the one every eigenvalue would give, bit for bit (``np.linalg.eigvals`` computes each matrix alone), in a
    quarter of the time (tests/test_scripts.py compares the two)."""
    import control

    A = np.array([dynamics.linearize(p)[0] for p in arms])
    B = np.array([dynamics.linearize(p)[1][:, 0] for p in arms])
    A0, B0 = dynamics.linearize(PAPER)
    K0 = np.asarray(control.lqr(A0, B0, np.diag((10.0, 10.0, 1.0, 1.0)), 1.0)[0]).ravel()
    rng = np.random.default_rng(seed)
    every = np.arange(len(arms))

    def abscissa(K, which):  # [gain, variation]
        return np.linalg.eigvals(A[None, which] - B[None, which, :, None] * K[:, None, None, :]).real.max(-1)

    best_margin, best_count, centre = math.inf, 0, K0
    first = np.argsort(-abscissa(centre[None], every)[0], kind="stable")[:screen]
    rounds, per = 30, max(samples // 30, 1)
    for i in range(rounds):
        K = centre * np.exp(rng.normal(0.0, 3.0 if i < rounds // 3 else 0.3, (per, 4)))
        part = abscissa(K, first)
        need = (part.max(-1) < best_margin) | (len(arms) - (part >= 0).sum(-1) > best_count)
        if not need.any():
            continue
        K = K[need]
        full = abscissa(K, every)
        worst = full.max(-1)
        j = int(np.argmin(worst))
        best_count = max(best_count, int((full < 0).sum(-1).max()))
        if worst[j] < best_margin:
            best_margin, centre = float(worst[j]), K[j]
            first = np.argsort(-full[j], kind="stable")[:screen]
    return {"gains": rounds * per, "most_stable": best_count, "best_worst_abscissa": best_margin,
            "best_gain": [float(x) for x in centre]}


def pfl_law_grid(arms, values=POLE_VALUES) -> dict:
    """Every set of 4 distinct real poles from ``values`` for robust2's law: the most variations stable at once
    and the smallest K1 / K2. The closed loop's Jacobian on each variation by a complex step, all pole sets at once."""
    k_nom = dynamics.coefficients(PAPER)
    A0, B0 = pfl_linearize(PAPER, np.zeros(4), 0.0)
    h = 1e-30
    sets = list(itertools.combinations(values, 4))
    K = np.array([place_gain(A0, B0, [-x for x in poles]) for poles in sets])  # (sets, 4)
    z = np.broadcast_to((1j * h * np.eye(4))[:, None, :], (4, len(sets), 4))  # [step direction, set, state]
    v = -(z.transpose(1, 0, 2) @ K[:, :, None])[..., 0].T  # -(z @ K) of each set: [direction, set]
    tau = pfl_torque(z[..., 0], z[..., 1], z[..., 2], z[..., 3], v, k_nom)
    stable = np.zeros(len(sets), dtype=int)
    for p in arms:
        J = (dynamics.state_derivative(z, tau, p).imag / h).transpose(1, 2, 0)  # [set, derivative, direction]
        stable += np.linalg.eigvals(J).real.max(-1) < 0
    best = int(np.argmax(stable))  # the first of the most stable
    return {"pole_sets": len(sets), "most_stable": int(stable[best]),
            "best_poles": sets[best] if stable[best] else None, "min_K1_over_K2": float(min(K[:, 0] / K[:, 1]))}


def swingup_runaway(factor: float = 0.75, limit: float = 1e4) -> dict:
    """Time [s] at which the TVLQR swing-up first asks more than ``limit`` N m on the arm with J2 x factor."""
    from acrobot_mj.controllers.tvlqr import TVLQRController
    from acrobot_mj.sim.runner import simulate

    arm = model_variation("J2", factor)[0]
    out = {}
    for dt in (2e-3, 5e-4):
        log = simulate(TVLQRController(), model_error=arm, duration=0.2, timestep=dt, compiled=False).log
        over = np.flatnonzero(np.abs(log.tau) > limit)
        out[f"{dt * 1e3:g} ms"] = float(log.t[over[0]]) if over.size else None
    return out


def impulse_elbow_swing(amplitude: float = 7.0, width: float = 0.07) -> dict:
    """Peak |q2| [rad] of the linear closed loop after a shoulder impulse ``amplitude width sqrt(2 pi)``."""
    import control

    J = amplitude * width * math.sqrt(2.0 * math.pi)
    dqd = np.linalg.solve(dynamics.mass_matrix(np.zeros(2), PAPER), [J, 0.0])
    x0 = np.array([0.0, 0.0, dqd[0], dqd[1]])
    A, B = dynamics.linearize(PAPER)
    Ap, Bp = pfl_linearize(PAPER, np.zeros(4), 0.0)
    loops = {"torque LQR Q=(10,10,1,1) R=1": A - B @ np.asarray(control.lqr(A, B, np.diag((10, 10, 1, 1)), 1)[0]),
             "torque LQR Q=(10,10,1,1) R=0.01": A - B @ np.asarray(control.lqr(A, B, np.diag((10, 10, 1, 1)), .01)[0]),
             "pfl poles (-3,-4,-5,-6)": Ap - Bp @ place_gain(Ap, Bp, (-3, -4, -5, -6)).reshape(1, 4),
             "pfl poles (-2,-3,-4,-5)": Ap - Bp @ place_gain(Ap, Bp, (-2, -3, -4, -5)).reshape(1, 4),
             "pfl LQR Q=(10,1000,1,100) R=1e-3": Ap - Bp @ np.asarray(
                 control.lqr(Ap, Bp, np.diag((10, 1000, 1, 100)), 1e-3)[0])}
    return {"impulse_Nms": J, "peak_q2_rad": {name: _peak_q2(M, x0) for name, M in loops.items()}}


def _peak_q2(M, x0, duration: float = 3.0, samples: int = 601) -> float:
    """max |q2(t)| [rad] of x' = M x from x0 at ``samples`` times evenly spaced over [0, duration] s: the samples
    x(t + h) = expm(M h) x(t), one matrix exponential for all the samples."""
    from scipy.linalg import expm

    step, x, peak = expm(M * (duration / (samples - 1))), x0, abs(x0[1])
    for _ in range(samples - 1):
        x = step @ x
        peak = max(peak, abs(x[1]))
    return float(peak)


def shoulder_damping() -> dict:
    """Damping [N m s/rad] where the nominal pfl balancer turns unstable; the critical damping and its mode."""
    from acrobot_mj.controllers.adaptive import RobustController, critical_shoulder_damping

    K = np.asarray(RobustController().K_balance, dtype=float).reshape(1, 4)

    def unstable(b):
        A, B = pfl_linearize(PAPER, np.zeros(4), 0.0, b)
        return np.max(np.linalg.eigvals(A - B @ K).real) > 0

    lo, hi = 0.0, 10.0
    assert not unstable(lo) and unstable(hi)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
    beta, s = critical_shoulder_damping(PAPER)
    A0 = pfl_linearize(PAPER, np.zeros(4), 0.0)[0]
    return {"nominal_pfl_unstable_above": hi, "critical": beta, "zero": s,
            "unstable_pole_undamped": float(max(np.linalg.eigvals(A0).real))}


def friction_limit_cycle(levels=(4, 8, 12, 16)) -> dict:
    """robust2 at shoulder friction levels of the model category: the largest |q2|, |q2dot| in the last 2 s."""
    from acrobot_mj.controllers.paper import wrap_angle
    from acrobot_mj.controllers.adaptive import RobustController

    out = {}
    for case in (c for c in cases("model") if c.variable == "c1" and c.level in levels):
        r = disturbed_run(RobustController(), case)
        late = r.log.t >= r.log.t[-1] - 2.0
        z = r.log.z[late]
        out[f"{case.value:.3f}"] = {"max_q2": float(np.max(np.abs(wrap_angle(z[:, 1])))),
                                    "max_q2dot": float(np.max(np.abs(z[:, 3])))}
    return out


def measure(quick: bool = False) -> dict:
    arms = variations(5 if quick else 21)
    return {"variations": len(arms),
            "torque_law": torque_law_search(arms, 3000 if quick else 90000),
            "pfl_law": pfl_law_grid(arms, (2, 3, 4, 5, 6, 10) if quick else POLE_VALUES),
            "swingup_runaway_s": swingup_runaway(),
            "impulse": impulse_elbow_swing(),
            "shoulder_damping": shoulder_damping(),
            "friction_limit_cycle": friction_limit_cycle()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="5 levels per variable, fewer gains and pole sets")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()
    out = measure(args.quick)
    print(json.dumps(out, indent=1) if args.json else out)


if __name__ == "__main__":
    main()
