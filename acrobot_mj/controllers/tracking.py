"""A time-varying LQR (TVLQR) that tracks a given state and torque trajectory on any arm, then an LQR at the upright.

Conventions (:mod:`acrobot_mj.arm.dynamics`): ``z = (q, qdot)`` of length 2n [rad, rad/s], ``q = 0`` upright;
``u``, ``tau`` (nu,) [N m] the torques of the active joints ``arm.active`` in joint order.

* **The trajectory** (nodes ``t_0 < ... < t_N`` [s], states ``z_k``, torques ``u_k``): between nodes the torque
  is linear and the state a cubic Hermite interpolant with the model's derivative ``f(z_k, u_k)``
  (:func:`~acrobot_mj.arm.dynamics.state_derivative`) as its slope at the nodes, the interpolant of Hermite-Simpson
  collocation (a collocation plan is reproduced between its nodes; a sampled smooth run to O(h^4), h the node
  spacing). Before ``t_0`` the first node is held.
* **Tracking**, ``t < t_N``: ``tau = u*(t) - K(t) (z - z*(t))``. The angle errors are not wrapped: the plan's
  angles are absolute, and a swing-up may lag its plan by more than half a turn, where a wrapped error would
  push the wrong way.
* **The gain**: ``K(t) = R^-1 B(t)' S(t)`` with the Riccati differential equation
  ``-dS/dt = A' S + S A - S B R^-1 B' S + Q`` integrated backwards from ``S(t_N) = S_f`` by RK4, stored on a
  uniform grid of step <= ``grid_step`` (a step split where the equation is too stiff for it); ``(A, B)`` is the
  exact linearization (:func:`~acrobot_mj.arm.dynamics.linearize`) at each node ``(z_k, u_k)``, linear in t
  between nodes; ``S_f`` is the cost-to-go of the final LQR (python-control ``lqr``, ``Q_final``, ``R``, on the
  upright linearization). At a call the gain is interpolated linearly on the grid (a numba kernel: no
  python-control, no allocation but the returned torques).
* **Balancing**, from the first call with ``t >= t_N`` on (latched, :attr:`TrajectoryTVLQR.switch`):
  ``tau = -K_f (z - z_eq)``, the final LQR's gain, z_eq the nearest upright equilibrium (every angle wrapped to
  [-pi, pi)).
* ``torque_limit`` saturates both laws, motor by motor.

The defaults: ``Q = diag(10 per angle [1/rad^2], 1 per rate [s^2/rad^2])``, R from the arm's effective motor
inertias (:func:`default_torque_weight`, 0.0145 [1/(N m)^2] for the paper's arm) and ``Q_final = Q``. On the
swing-ups of the paper's method (the paper's arm, the Pendubot, both three-link arms, sampled every 10 ms) they
track through a 20 % heavier link 1, a start 0.05 rad off and a torque held over 5 ms; R = I fails a 10 %
heavier link 1 on the paper's arm, and one R = 0.01 I for every arm makes the double_pendulum arm's fastest pole
1000 rad/s, which a 2 ms hold (its benchmark's 500 Hz) destabilizes (measured in ``docs/research/log.md``).
The slowest pole of the final LQR is near -2.2 rad/s on the built-in arms (-3.4 on the double_pendulum arm),
nearly whatever the weights: from the edge of the box (13) balancing takes about 3 s to settle within 1e-3.

The trajectory must end within ``end_tol`` (default the switching box (13),
:func:`~acrobot_mj.controllers.planned.default_alpha`) of an upright equilibrium at rest, the region where the
paper hands over to its linear stabilizer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from acrobot_mj._jit import jitable
from acrobot_mj.arm import dynamics
from acrobot_mj.arm.description import Arm
from acrobot_mj.controllers import designs
from acrobot_mj.controllers.base import SwitchEvent, saturate, wrap_angle
from acrobot_mj.controllers.planned import balancing_torque_kernel, default_alpha
from acrobot_mj.controllers.tvlqr import grid_point
from acrobot_mj.errors import ParameterError, positive_number

__all__ = ["TrajectoryTVLQR", "BANDWIDTH", "default_weights", "default_torque_weight", "node_interval", "node_value",
           "hermite_state_kernel"]


#: the rate-loop bandwidth [rad/s] that the default torque weight :func:`default_torque_weight` aims at
BANDWIDTH = 50.0


def default_weights(n: int) -> np.ndarray:
    """The default state weight Q (2n, 2n): 10 on every angle [1/rad^2], 1 on every rate [s^2/rad^2]."""
    return np.diag([10.0] * n + [1.0] * n)


def default_torque_weight(arm: Arm) -> np.ndarray:
    """The default torque weight R (nu, nu) [1/(N m)^2]: ``diag(1 / (BANDWIDTH J_a)^2)``, J_a = 1 / (N^-1)_aa the
    effective inertia [kg m^2] of active joint a at the upright: with the rate weight 1 of :func:`default_weights`
    the rate loop of every motor, ``sqrt(1 / R_aa) / J_a``, is about as fast on any arm (the final LQR's fastest
    pole is 56 to 161 rad/s on the built-in arms)."""
    N_inv = np.linalg.inv(dynamics.mass_matrix(arm, np.zeros(arm.n)))
    return np.diag([1.0 / (BANDWIDTH / N_inv[a, a]) ** 2 for a in arm.active])


@jitable
def node_interval(times, t):
    """``(i, s)``: the node interval i (0 ... N - 1) holding t [s] (clamped to [t_0, t_N]) and the fraction s in
    [0, 1] of the way through it."""
    last = times.shape[0] - 2
    i = min(max(np.searchsorted(times, t, side="right") - 1, 0), last)
    s = (t - times[i]) / (times[i + 1] - times[i])
    return i, min(max(s, 0.0), 1.0)


@jitable
def hermite_state_kernel(times, states, slopes, t, out):
    """z*(t) into out (2n,): the cubic Hermite interpolant of ``states`` (N+1, 2n) with ``slopes`` (N+1, 2n) =
    dz/dt at the nodes ``times`` [s]; the first or last node outside [t_0, t_N]."""
    i, s = node_interval(times, t)
    h = times[i + 1] - times[i]
    s2 = s * s
    s3 = s2 * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
    for k in range(out.shape[0]):
        out[k] = (h00 * states[i, k] + h10 * h * slopes[i, k] + h01 * states[i + 1, k]
                  + h11 * h * slopes[i + 1, k])
    return i, s


@numba.njit(cache=True, error_model="numpy")
def _control(t, z, switched, times, states, slopes, torques, gains, dt, m, K_final, limit, zs, out):
    """One call: the torques into out and the phase (0 tracking, 1 balancing)."""
    n = z.shape[0] // 2
    t0, t_f = times[0], times[times.shape[0] - 1]
    if not switched and t < t_f:
        i, s = hermite_state_kernel(times, states, slopes, t, zs)
        j, w = grid_point(t - t0, t_f - t0, dt, m)
        for a in range(out.shape[0]):
            u = torques[i, a] + s * (torques[i + 1, a] - torques[i, a])
            for k in range(2 * n):
                u -= (gains[j, a, k] + w * (gains[j + 1, a, k] - gains[j, a, k])) * (z[k] - zs[k])
            out[a] = u
        phase = 0
    else:
        balancing_torque_kernel(K_final, z[:n], z[n:], out)
        phase = 1
    for a in range(out.shape[0]):
        out[a] = saturate(out[a], limit[a])
    return phase


def _finite_array(name: str, value, shape: tuple, what: str) -> np.ndarray:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be an array of numbers of shape {shape} ({what}), got"
                             f" {type(value).__name__}") from None
    if a.shape != shape:
        raise ParameterError(f"{name} must have shape {shape} ({what}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{name} must be finite ({what}); it has NaN or inf")
    return a


def _torque_limit(value, nu: int) -> np.ndarray:
    """The saturation of each of nu motors [N m] (inf: none) from None, one number or nu numbers."""
    if value is None:
        return np.full(nu, math.inf)
    try:
        a = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        a = np.array([])
    if a.size == 1:
        a = np.full(nu, a[0])
    if a.shape != (nu,) or not np.all(a > 0) or np.any(np.isnan(a)):
        raise ParameterError(f"torque_limit must be a number > 0 or {nu} of them (one per motor) [N m], or None,"
                             f" got {value!r}")
    return a


def _weight(name: str, value, size: int, *, definite: bool) -> np.ndarray:
    """A symmetric weight matrix (size, size): from a matrix, ``size`` diagonal entries or one number."""
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a matrix of numbers, got {type(value).__name__}") from None
    if a.ndim == 0:
        a = np.full(size, float(a))
    if a.shape == (size,):
        a = np.diag(a)
    if a.shape != (size, size) or not np.all(np.isfinite(a)):
        raise ParameterError(f"{name} must be a finite {size} x {size} matrix, {size} diagonal entries or one"
                             f" number, got shape {a.shape}")
    if not np.allclose(a, a.T, rtol=1e-12, atol=0.0):
        raise ParameterError(f"{name} must be symmetric")
    low = float(np.min(np.linalg.eigvalsh(a)))
    if low <= 0 if definite else low < -1e-12 * max(1.0, float(np.max(np.abs(a)))):
        raise ParameterError(f"{name} must be positive {'definite' if definite else 'semidefinite'}, its smallest"
                             f" eigenvalue is {low:.3g}")
    return (a + a.T) / 2


@jitable
def node_value(times, X, t):
    """``X`` (N+1, ...) at time t [s], linear between the nodes ``times`` (the first or last node outside)."""
    i, s = node_interval(times, t)
    return X[i] + s * (X[i + 1] - X[i])


@jitable
def _riccati_rate(S, A, B, Q, R_inv, out, SB, W):
    """``out = dS/dt = -(A' S + S A - S B R^-1 B' S + Q)`` (2n, 2n); SB, W: (2n, nu) scratch. Every sum in index
    order (no BLAS, whose kernels sum in a CPU-dependent order: the same gains on every machine)."""
    m, nu = B.shape
    for i in range(m):
        for a in range(nu):
            acc = 0.0
            for k in range(m):
                acc += S[i, k] * B[k, a]
            SB[i, a] = acc
    for i in range(m):
        for a in range(nu):
            acc = 0.0
            for b in range(nu):
                acc += SB[i, b] * R_inv[b, a]
            W[i, a] = acc
    for i in range(m):
        for j in range(m):
            acc = Q[i, j]
            for k in range(m):
                acc += A[k, i] * S[k, j] + S[i, k] * A[k, j]
            for a in range(nu):
                acc -= W[i, a] * SB[j, a]
            out[i, j] = -acc


@jitable
def _gain(S, B, R_inv, out):
    """``out = R^-1 B' S`` (nu, 2n), sums in index order."""
    m, nu = B.shape
    for a in range(nu):
        for j in range(m):
            acc = 0.0
            for b in range(nu):
                for k in range(m):
                    acc += R_inv[a, b] * B[k, b] * S[k, j]
            out[a, j] = acc


@numba.njit(cache=True, error_model="numpy")
def _riccati_grid(times, A, B, Q, R_inv, tg, S_f, out, gains):
    """S on the grid ``tg`` into out (M+1, 2n, 2n) and ``K = R^-1 B' S`` into gains (M+1, nu, 2n): RK4 backwards
    from ``S(tg[M]) = S_f``, (A, B) linear between the nodes, each grid step split into substeps h with
    ``|h| 2 max|eig(A - B K)| <= 1`` (the fastest rate of the equation's linearization in S). Returns the grid
    index where S stopped being finite, or -1."""
    m, nu = B.shape[1], B.shape[2]
    M = tg.shape[0] - 1
    SB, W, K = np.empty((m, nu)), np.empty((m, nu)), np.empty((nu, m))
    k1, k2, k3, k4 = np.empty((m, m)), np.empty((m, m)), np.empty((m, m)), np.empty((m, m))
    s = S_f.copy()
    out[M] = s
    _gain(s, node_value(times, B, tg[M]), R_inv, gains[M])
    for g in range(M, 0, -1):
        Bg = node_value(times, B, tg[g])
        _gain(s, Bg, R_inv, K)
        Acl = node_value(times, A, tg[g]) - Bg @ K
        rate = 2.0 * np.max(np.abs(np.linalg.eigvals(Acl.astype(np.complex128))))
        sub = max(1, int(math.ceil((tg[g] - tg[g - 1]) * rate)))
        h = (tg[g - 1] - tg[g]) / sub
        for j in range(sub):
            t = tg[g] + j * h
            A0, B0 = node_value(times, A, t), node_value(times, B, t)
            A1, B1 = node_value(times, A, t + h / 2), node_value(times, B, t + h / 2)
            A2, B2 = node_value(times, A, t + h), node_value(times, B, t + h)
            _riccati_rate(s, A0, B0, Q, R_inv, k1, SB, W)
            _riccati_rate(s + h / 2 * k1, A1, B1, Q, R_inv, k2, SB, W)
            _riccati_rate(s + h / 2 * k2, A1, B1, Q, R_inv, k3, SB, W)
            _riccati_rate(s + h * k3, A2, B2, Q, R_inv, k4, SB, W)
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            s = (s + s.T) / 2
        if not np.all(np.isfinite(s)):
            return g - 1
        out[g - 1] = s
        _gain(s, node_value(times, B, tg[g - 1]), R_inv, gains[g - 1])
    return -1


@dataclass
class TrajectoryTVLQR:
    """TVLQR along a state and torque trajectory of any arm, then the LQR at the upright (module docstring).

    Args:
      arm: the arm the controller is designed for.
      times: node times (N+1,) [s], strictly increasing, N >= 1.
      states: node states (N+1, 2n) [rad, rad/s], absolute angles (q = 0 upright, not wrapped); the last within
        ``end_tol`` of an upright equilibrium at rest.
      torques: node torques of the active joints (N+1, nu) [N m] ((N+1,) for one motor).
      Q: tracking weight on the state error (2n, 2n), 2n diagonal entries or a number (default
        :func:`default_weights`); positive semidefinite.
      R: weight on the torque (nu, nu), nu diagonal entries or a number [1/(N m)^2] (default
        :func:`default_torque_weight`); positive definite.
      Q_final: the final LQR's state weight (default Q); positive semidefinite.
      torque_limit: largest |tau| [N m] of every motor (a number or nu numbers), or None for none (a simulated
        motor clamps at the arm's own ``torque_limit`` in any case).
      end_tol: the end state's largest distance from the upright at rest, n angles [rad] then n rates [rad/s]
        (default :func:`~acrobot_mj.controllers.planned.default_alpha`, the box (13)).
      grid_step: largest step of the Riccati grid [s] (the gain is linear between grid points).

    ``controller(t, z) -> (tau (nu,) [N m], phase)``, phase 0 tracking, 1 balancing; ``reset()``.

    Raises:
      ParameterError: bad shapes, non-increasing times, NaN, an end state away from the upright, weights that
        are not symmetric definite, a final LQR that does not exist (one line each).
    """

    arm: Arm
    times: np.ndarray
    states: np.ndarray
    torques: np.ndarray
    Q: np.ndarray | None = None
    R: np.ndarray | None = None
    Q_final: np.ndarray | None = None
    torque_limit: float | tuple | None = None
    end_tol: tuple | None = None
    grid_step: float = 1e-3
    switch: SwitchEvent | None = field(default=None, init=False)

    phases = ("tracking", "balancing")

    def __post_init__(self) -> None:
        if not isinstance(self.arm, Arm):
            raise ParameterError(f"arm must be an Arm, got {type(self.arm).__name__}")
        n, nu = self.arm.n, len(self.arm.active)
        t = np.array(self.times, dtype=float) if np.ndim(self.times) == 1 else None
        if t is None or t.size < 2:
            raise ParameterError(f"times must be a 1-D array of at least 2 node times [s], got shape"
                                 f" {np.shape(self.times)}")
        if not np.all(np.isfinite(t)):
            raise ParameterError("times must be finite; they have NaN or inf")
        if np.any(np.diff(t) <= 0):
            k = int(np.argmax(np.diff(t) <= 0))
            raise ParameterError(f"times must be strictly increasing: times[{k + 1}] = {float(t[k + 1])!r} s"
                                 f" follows times[{k}] = {float(t[k])!r} s")
        size = t.size
        z = _finite_array("states", self.states, (size, 2 * n), f"one state (q, qdot) of 2n = {2 * n} per node")
        torques = self.torques
        if nu == 1 and np.ndim(torques) == 1:
            torques = np.reshape(torques, (-1, 1))
        joints = [j + 1 for j in self.arm.active]
        u = _finite_array("torques", torques, (size, nu), f"one torque per active joint {joints} per node")
        tol = np.array(default_alpha(n) if self.end_tol is None else self.end_tol, dtype=float)
        if tol.shape != (2 * n,) or not np.all(tol > 0):
            raise ParameterError(f"end_tol must be 2n = {2 * n} numbers > 0 (n angles [rad], n rates [rad/s])")
        self.end_tol = tuple(float(x) for x in tol)
        err = np.concatenate([wrap_angle(z[-1, :n]), z[-1, n:]])
        if np.any(np.abs(err) > tol):
            k = int(np.argmax(np.abs(err) / tol))
            what = f"q{k + 1}" if k < n else f"q{k - n + 1}dot"
            raise ParameterError(f"the trajectory must end at an upright equilibrium at rest (within end_tol): its"
                                 f" last state has {what} {err[k]:+.3g} {'rad' if k < n else 'rad/s'} from it"
                                 f" (tolerance {tol[k]:g})")
        Q = _weight("Q", default_weights(n) if self.Q is None else self.Q, 2 * n, definite=False)
        R = _weight("R", default_torque_weight(self.arm) if self.R is None else self.R, nu, definite=True)
        Qf = _weight("Q_final", Q if self.Q_final is None else self.Q_final, 2 * n, definite=False)
        self.Q, self.R, self.Q_final = Q, R, Qf
        self.grid_step = positive_number("grid_step", self.grid_step)
        self._limit = _torque_limit(self.torque_limit, nu)
        self.times, self.states, self.torques = t, z, u
        self.slopes = dynamics.state_derivative(self.arm, z, u)
        lin = [dynamics.linearize(self.arm, zk, uk) for zk, uk in zip(z, u)]
        self._A, self._B = np.array([a for a, _ in lin]), np.array([b for _, b in lin])
        A_up, B_up = dynamics.linearize(self.arm)
        try:
            K_f, S_f, _ = designs.lqr(A_up, B_up, Qf, R)
        except Exception as exc:  # python-control: not stabilizable, or no solution of the Riccati equation
            raise ParameterError(f"the final LQR has no solution at the upright of {self.arm.name!r}:"
                                 f" {' '.join(str(exc).split())}") from None
        self.K_final, self.S_final = np.ascontiguousarray(K_f, dtype=float), np.asarray(S_f, dtype=float)
        self.grid_t, self.grid_S, self.gains = self._riccati(S_f)
        self._dt, self._m = float(self.grid_t[1] - self.grid_t[0]), self.grid_t.size - 1
        self._zs, self._out = np.zeros(2 * n), np.zeros(nu)

    def _riccati(self, S_f):
        """The grid ``(t (M+1,), S (M+1, 2n, 2n), K (M+1, nu, 2n))`` of the Riccati solution and the gain
        (:func:`_riccati_grid`)."""
        t0, t_f = self.times[0], self.times[-1]
        m = max(1, int(math.ceil((t_f - t0) / self.grid_step - 1e-9)))
        tg = np.linspace(t0, t_f, m + 1)
        S = np.empty((m + 1,) + S_f.shape)
        K = np.empty((m + 1, self._B.shape[2], S_f.shape[0]))
        with np.errstate(all="ignore"):  # a diverging solution is reported below, not as numpy warnings
            bad = _riccati_grid(self.times, self._A, self._B, self.Q, np.linalg.inv(self.R), tg,
                                np.ascontiguousarray(S_f, dtype=float), S, K)
        if bad >= 0:
            raise ParameterError(f"the Riccati equation diverges at t = {tg[bad]:.4g} s (its solution is not"
                                 " finite); try a larger R or a smaller Q")
        return tg, S, K

    def linearization(self, t: float):
        """``(A (2n, 2n), B (2n, nu))`` at time t [s]: the nodes' linearizations, linear in t between nodes."""
        return node_value(self.times, self._A, float(t)), node_value(self.times, self._B, float(t))

    @property
    def t_f(self) -> float:
        """The trajectory's end [s], where balancing takes over."""
        return float(self.times[-1])

    @property
    def nu(self) -> int:
        return len(self.arm.active)

    def reset(self) -> None:
        """Forget the switch (a new run starts in the tracking phase)."""
        self.switch = None

    def nominal(self, t: float):
        """The planned state z*(t) (2n,) [rad, rad/s] and torque u*(t) (nu,) [N m] (held outside [t_0, t_N])."""
        zs = np.zeros(2 * self.arm.n)
        hermite_state_kernel(self.times, self.states, self.slopes, float(t), zs)
        return zs, node_value(self.times, self.torques, float(t))

    def gain(self, t: float) -> np.ndarray:
        """K(t) (nu, 2n) [N m/rad, N m s/rad], interpolated on the Riccati grid (held outside [t_0, t_N])."""
        j, w = grid_point(float(t) - self.times[0], self.t_f - self.times[0], self._dt, self._m)
        return self.gains[j] + w * (self.gains[j + 1] - self.gains[j])

    def __call__(self, t: float, z) -> tuple[np.ndarray, int]:
        """Torques (nu,) [N m] and phase at time t [s] and measured state z (2n,) [rad, rad/s]."""
        z = np.asarray(z, dtype=float)
        phase = _control(float(t), z, self.switch is not None, self.times, self.states, self.slopes, self.torques,
                         self.gains, self._dt, self._m, self.K_final, self._limit, self._zs, self._out)
        if phase and self.switch is None:
            self.switch = SwitchEvent(float(t), tuple(float(x) for x in z))
        return self._out.copy(), phase
