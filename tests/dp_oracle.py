"""The double_pendulum project's simulator, plant and robustness benchmark, ported to plain numpy: a test oracle.

Ported from dfki-ric-underactuated-lab/double_pendulum at commit 1e8544e67f3da72a51ee52fbbb278e131ce2a43f, with the
same operation order and formulas:

* ``src/python/double_pendulum/model/plant.py``: :class:`DoublePendulumPlant` (formulas "UnderactuatedLecture").
* ``src/python/double_pendulum/simulation/simulation.py``: :class:`Simulator` (``simulate``, ``controller_step``,
  ``get_measurement``, ``get_real_applied_u``, ``step`` with the Runge-Kutta integrator, the data recorder).
* ``src/python/double_pendulum/simulation/perturbations.py``: :func:`get_gaussian_perturbation_array`,
  :func:`get_random_gauss_perturbation_array`.
* ``src/python/double_pendulum/utils/wrap_angles.py``: :func:`wrap_angles_top`;
  ``src/python/double_pendulum/analysis/utils.py``: :func:`get_par_list`.
* ``src/python/double_pendulum/analysis/benchmark.py`` (``benchmarker``: which plant parameter each model
  variable changes, the simulator settings of each category, ``check_goal_success``) and
  ``leaderboard/acrobot/robustness_v2/benchmark_controller.py`` and ``sim_parameters.py`` (levels, eps,
  ``check_only_final_state``, the nominal parameters): :func:`their_levels`, :func:`benchmark_run`,
  :func:`check_goal_success`.
* ``src/python/double_pendulum/controller/lqr/lqr_controller.py`` and ``lqr.py``: :class:`LQRController`, minimal
  (K from this plant's ``linear_matrices`` at the goal; theirs takes the same matrices from the symbolic plant).

Departures: their global ``np.random`` is an injected ``numpy.random.Generator`` ``rng`` with the same calls in the
same order (``normal(loc, scale, shape)``, ``random()`` for ``rand()``, ``random((2, n))`` for ``rand(2, n)``,
``shuffle``, ``uniform(lo, hi, size=...)``); the simulator's real-time flag, its Euler integrator and animation are
left out. States are theirs: q1 = 0 hanging, goal (pi, 0, 0, 0). Nothing here imports MuJoCo or acrobot_mj.

Checked once against their code at that commit (their ``benchmarker`` with its ``np.random`` calls served by the
same Generator, spong:6 through :class:`FromOurs`, one level of every model variable and every other category,
10 s): the same states bit for bit.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

#: their design C.1, model 1.0 parameters (``model_parameters.yml``) as ``robustness_v2/sim_parameters.py`` sets
#: them: torque limit [0, 6], no motor inertia, damping or Coulomb friction
MPAR = {"m": [0.5234602302310271, 0.6255677234174437], "l": [0.2, 0.3], "r": [0.2, 0.25569305436052964],
        "b": [0.0, 0.0], "cf": [0.0, 0.0], "g": 9.81, "I": [0.031887199591513114, 0.05086984812807257],
        "Ir": 0.0, "gr": 6.0, "tl": [0.0, 6.0]}
#: their robustness_v2 settings: dt [s], t_final [s], x0, goal, eps (check_only_final_state = True)
DT, T_FINAL = 0.002, 10.0
X0 = [0.0, 0.0, 0.0, 0.0]
GOAL = [np.pi, 0.0, 0.0, 0.0]
EPS = [0.35, 0.35, 1.0, 1.0]
N_VAR = 21


# --- model/plant.py -------------------------------------------------------------------------------------------


class DoublePendulumPlant:
    """Their ``DoublePendulumPlant``: ``M qdd + C qd = G + B tau - F``, I about the joints, motor inertia Ir with
    gear ratio gr, ``F = b qd + cf arctan(100 qd)``; B = diag(0, 1) when ``torque_limit[0] == 0``."""

    def __init__(self, mass=(1.0, 1.0), length=(0.5, 0.5), com=(0.5, 0.5), damping=(0.1, 0.1), gravity=9.81,
                 coulomb_fric=(0.0, 0.0), inertia=(None, None), motor_inertia=0.0, gear_ratio=6,
                 torque_limit=(np.inf, np.inf)):
        self.m = mass
        self.l = length
        self.com = com
        self.b = damping
        self.g = gravity
        self.coulomb_fric = coulomb_fric
        self.I = []
        self.Ir = motor_inertia
        self.gr = gear_ratio
        self.torque_limit = torque_limit
        for i in range(len(inertia)):
            if inertia[i] is None:
                self.I.append(mass[i] * com[i] * com[i])
            else:
                self.I.append(inertia[i])
        self.dof = 2
        self.n_actuators = 2
        if torque_limit[0] == 0:
            self.B = np.array([[0, 0], [0, 1]])
        elif torque_limit[1] == 0:
            self.B = np.array([[1, 0], [0, 0]])
        else:
            self.B = np.array([[1, 0], [0, 1]])

    def mass_matrix(self, x):
        pos = np.copy(x[:self.dof])
        m00 = self.I[0] + self.I[1] + self.m[1] * self.l[0] ** 2.0 + \
            2 * self.m[1] * self.l[0] * self.com[1] * np.cos(pos[1]) + \
            self.gr ** 2.0 * self.Ir + self.Ir
        m01 = self.I[1] + self.m[1] * self.l[0] * self.com[1] * np.cos(pos[1]) - \
            self.gr * self.Ir
        m10 = self.I[1] + self.m[1] * self.l[0] * self.com[1] * np.cos(pos[1]) - \
            self.gr * self.Ir
        m11 = self.I[1] + self.gr ** 2.0 * self.Ir
        return np.array([[m00, m01], [m10, m11]])

    def coriolis_matrix(self, x):
        pos = np.copy(x[:self.dof])
        vel = np.copy(x[self.dof:])
        C00 = -2 * self.m[1] * self.l[0] * self.com[1] * np.sin(pos[1]) * vel[1]
        C01 = -self.m[1] * self.l[0] * self.com[1] * np.sin(pos[1]) * vel[1]
        C10 = self.m[1] * self.l[0] * self.com[1] * np.sin(pos[1]) * vel[0]
        C11 = 0
        return np.array([[C00, C01], [C10, C11]])

    def gravity_vector(self, x):
        pos = np.copy(x[:self.dof])
        G0 = -self.m[0] * self.g * self.com[0] * np.sin(pos[0]) - \
            self.m[1] * self.g * (self.l[0] * np.sin(pos[0]) +
                                  self.com[1] * np.sin(pos[0] + pos[1]))
        G1 = -self.m[1] * self.g * self.com[1] * np.sin(pos[0] + pos[1])
        return np.array([G0, G1])

    def coulomb_vector(self, x):
        vel = np.copy(x[self.dof:])
        F = np.zeros(self.dof)
        for i in range(self.dof):
            F[i] = self.b[i] * vel[i] + self.coulomb_fric[i] * np.arctan(100 * vel[i])
        return F

    def forward_dynamics(self, x, tau):
        """Joint accelerations [rad/s^2] for the state x (theirs) and the torques tau (2,) [N m]."""
        vel = np.copy(x[self.dof:])
        M = self.mass_matrix(x)
        C = self.coriolis_matrix(x)
        G = self.gravity_vector(x)
        F = self.coulomb_vector(x)
        Minv = np.linalg.inv(M)
        force = G + self.B.dot(tau) - C.dot(vel)
        friction = F
        return Minv.dot(force - friction)

    def rhs(self, t, state, tau):
        accn = self.forward_dynamics(state, tau)
        res = np.zeros(2 * self.dof)
        res[0] = state[2]
        res[1] = state[3]
        res[2] = accn[0]
        res[3] = accn[1]
        return res

    # the linearization (their get_Minvx, get_Cx, get_Gx, get_Fx, get_Alin, get_Blin), for the LQR gain
    def get_Minvx(self, x, tau):
        Minvx = np.zeros((2 * self.dof, self.dof, self.dof))
        den = -self.I[0] * self.I[1] - self.I[1] * self.l[0] ** 2. * self.m[1] + \
            (self.l[0] * self.m[1] * self.com[1] * np.cos(x[1])) ** 2.
        h1 = self.l[0] * self.m[1] * self.com[1]
        Minvx[1, 0, 0] = -2. * self.I[1] * h1 ** 2. * np.sin(x[1]) * np.cos(x[1]) / den ** 2.
        Minvx[1, 0, 1] = 2 * h1 ** 2. * (self.I[1] + h1 * np.cos(x[1])) * np.cos(x[1]) * np.sin(x[1]) / den ** 2. - \
            h1 * np.sin(x[1]) / den
        Minvx[1, 1, 0] = 2 * h1 ** 2. * (self.I[1] + h1 * np.cos(x[1])) * np.cos(x[1]) * np.sin(x[1]) / den ** 2. - \
            h1 * np.sin(x[1]) / den
        Minvx[1, 1, 1] = 2 * h1 ** 2 * (-self.I[0] - self.I[1] - self.l[0] ** 2. * self.m[1]
                                        - 2 * h1 * np.cos(x[1])) * np.cos(x[1]) * np.sin(x[1]) / den ** 2. + \
            2 * h1 * np.sin(x[1]) / den
        return Minvx

    def get_Cx(self, x, tau):
        Cx = np.zeros((2 * self.dof, self.dof, self.dof))
        h1 = self.l[0] * self.m[1] * self.com[1]
        Cx[1, 0, 0] = -2. * h1 * np.cos(x[1]) * x[3]
        Cx[1, 0, 1] = -h1 * np.cos(x[1]) * x[3]
        Cx[1, 1, 0] = h1 * np.cos(x[1]) * x[2]
        Cx[2, 1, 0] = h1 * np.sin(x[1])
        Cx[3, 0, 0] = -2 * h1 * np.sin(x[1])
        Cx[3, 0, 1] = -h1 * np.sin(x[1])
        return Cx

    def get_Gx(self, x, tau):
        Gx = np.zeros((self.dof, 2 * self.dof))
        Gx[0, 0] = -self.g * self.m[0] * self.com[0] * np.cos(x[0]) - \
            self.g * self.m[1] * (self.l[0] * np.cos(x[0]) + self.com[1] * np.cos(x[0] + x[1]))
        Gx[0, 1] = -self.g * self.m[1] * self.com[1] * np.cos(x[0] + x[1])
        Gx[1, 0] = -self.g * self.m[1] * self.com[1] * np.cos(x[0] + x[1])
        Gx[1, 1] = -self.g * self.m[1] * self.com[1] * np.cos(x[0] + x[1])
        return Gx

    def get_Fx(self, x, tau):
        Fx = np.zeros((self.dof, 2 * self.dof))
        Fx[0, 2] = self.b[0] + 100 * self.coulomb_fric[0] / (1 + (100 * x[2]) ** 2)
        Fx[1, 3] = self.b[1] + 100 * self.coulomb_fric[1] / (1 + (100 * x[3]) ** 2)
        return Fx

    def linear_matrices(self, x0, u0):
        """A (4, 4), B (4, 2) of the linearization ``xd = A x + B u`` at (x0, u0)."""
        x0 = np.asarray(x0, dtype=float)
        u0 = np.asarray(u0, dtype=float)
        M = self.mass_matrix(x0)
        C = self.coriolis_matrix(x0)
        G = self.gravity_vector(x0)
        F = self.coulomb_vector(x0)
        Minv = np.linalg.inv(M)
        Minvx = self.get_Minvx(x0, u0)
        Cx = self.get_Cx(x0, u0)
        Gx = self.get_Gx(x0, u0)
        Fx = self.get_Fx(x0, u0)
        Alin = np.zeros((2 * self.dof, 2 * self.dof))
        Alin[0, 2] = 1.
        Alin[1, 3] = 1.
        qddx = np.zeros((self.dof, 2 * self.dof))
        qddx[0, 2] = 1.
        qddx[1, 3] = 1.
        lower = np.dot(Minvx, (np.dot(self.B, u0) - np.dot(C, x0[2:]) + G - F)).T + \
            np.dot(Minv, -np.dot(Cx, x0[2:]).T - np.dot(C, qddx) + Gx - Fx)
        Alin[2:, :] = lower
        Blin = np.zeros((2 * self.dof, self.dof))
        Blin[2:, :] = np.dot(Minv, self.B)
        return Alin, Blin


# --- simulation/simulation.py ---------------------------------------------------------------------------------


class Simulator:
    """Their ``Simulator``; ``rng`` (a ``numpy.random.Generator``) replaces their global ``np.random``."""

    def __init__(self, plant, rng):
        self.plant = plant
        self.rng = rng
        self.x = np.zeros(2 * self.plant.dof)
        self.t = 0.0
        self.reset()

    def set_state(self, t, x):
        self.x = np.copy(x)
        self.t = t

    def reset_data_recorder(self):
        self.t_values = []
        self.x_values = []
        self.tau_values = []
        self.meas_x_values = []
        self.con_u_values = []

    def record_data(self, t, x, tau=None):
        self.t_values.append(t)
        self.x_values.append(list(x))
        if tau is not None:
            self.tau_values.append(list(tau))

    def get_trajectory_data(self):
        return np.asarray(self.t_values), np.asarray(self.x_values), np.asarray(self.tau_values)

    def set_process_noise(self, process_noise_sigmas=(0.0, 0.0, 0.0, 0.0)):
        self.process_noise_sigmas = process_noise_sigmas

    def set_measurement_parameters(self, C=np.eye(4), D=np.zeros((4, 2)), meas_noise_sigmas=(0.0, 0.0, 0.0, 0.0),
                                   delay=0.0, delay_mode="None"):
        self.meas_C = C
        self.meas_D = D
        self.meas_noise_sigmas = meas_noise_sigmas
        self.delay = delay
        self.delay_mode = delay_mode

    def set_motor_parameters(self, u_noise_sigmas=(0.0, 0.0), u_responsiveness=1.0):
        self.u_noise_sigmas = u_noise_sigmas
        self.u_responsiveness = u_responsiveness

    def set_disturbances(self, perturbation_array=([], [])):
        self.perturbation_array = perturbation_array

    def reset(self):
        self.process_noise_sigmas = [0.0, 0.0, 0.0, 0.0]
        self.meas_C = np.eye(4)
        self.meas_D = np.zeros((4, 2))
        self.meas_noise_sigmas = [0.0, 0.0, 0.0, 0.0]
        self.delay = 0.0
        self.delay_mode = "None"
        self.u_noise_sigmas = [0.0, 0.0]
        self.u_responsiveness = 1.0
        self.perturbation_array = [[], []]
        self.reset_data_recorder()

    def runge_integrator(self, y, dt, t, tau):
        k1 = self.plant.rhs(t, y, tau)
        k2 = self.plant.rhs(t + 0.5 * dt, y + 0.5 * dt * k1, tau)
        k3 = self.plant.rhs(t + 0.5 * dt, y + 0.5 * dt * k2, tau)
        k4 = self.plant.rhs(t + dt, y + dt * k3, tau)
        return (k1 + 2.0 * (k2 + k3) + k4) / 6.0

    def step(self, tau, dt):
        """One RK4 step with tau held, then their process noise (4 normals, drawn even at sigma 0)."""
        self.x = np.add(self.x, dt * self.runge_integrator(self.x, dt, self.t, tau), casting="unsafe")
        self.x = self.rng.normal(self.x, self.process_noise_sigmas, np.shape(self.x))
        self.t += dt
        self.record_data(self.t, self.x.copy(), tau)

    def get_control_u(self, controller, x, t, dt):
        if controller is not None:
            u = controller.get_control_output(x=x, t=t)
        else:
            u = np.zeros(self.plant.n_actuators)
        self.con_u_values.append(np.copy(u))
        return u

    def get_measurement(self, dt):
        x_meas = np.copy(self.x)
        n_delay = int(self.delay / dt) + 1
        if n_delay > 1:
            len_X = len(self.x_values)
            if self.delay_mode == "posvel":
                x_meas = np.copy(self.x_values[max(-n_delay, -len_X)])
            elif self.delay_mode == "vel":
                x_meas[2:] = self.x_values[max(-n_delay, -len_X)][2:]
        if len(self.tau_values) > n_delay:
            u = np.asarray(self.tau_values[-n_delay])
        else:
            u = np.zeros(self.plant.n_actuators)
        x_meas = np.dot(self.meas_C, x_meas) + np.dot(self.meas_D, u)
        x_meas = self.rng.normal(x_meas, self.meas_noise_sigmas, np.shape(self.x))
        self.meas_x_values.append(np.copy(x_meas))
        return x_meas

    def get_real_applied_u(self, u, t, dt):
        nu = np.copy(u)
        if len(self.tau_values) > 0:
            last_u = np.asarray(self.tau_values[-1])
        else:
            last_u = np.zeros(self.plant.n_actuators)
        nu = last_u + self.u_responsiveness * (nu - last_u)
        nu = self.rng.normal(nu, self.u_noise_sigmas, np.shape(nu))
        nu[0] = np.clip(nu[0], -self.plant.torque_limit[0], self.plant.torque_limit[0])
        nu[1] = np.clip(nu[1], -self.plant.torque_limit[1], self.plant.torque_limit[1])
        pert_index = int(t / dt)
        if pert_index < len(self.perturbation_array[0]):
            nu[0] += self.perturbation_array[0][pert_index]
        if pert_index < len(self.perturbation_array[1]):
            nu[1] += self.perturbation_array[1][pert_index]
        return nu

    def controller_step(self, dt, controller=None):
        x_meas = self.get_measurement(dt)
        u = self.get_control_u(controller, x_meas, self.t, dt)
        nu = self.get_real_applied_u(u, self.t, dt)
        self.step(nu, dt)

    def simulate(self, t0, x0, tf, dt, controller=None):
        """Their loop ``while t < tf`` (t accumulated by ``t += dt``); returns the recorded T, X, U lists."""
        self.set_state(t0, x0)
        self.reset_data_recorder()
        self.record_data(t0, np.copy(x0), None)
        while self.t < tf:
            self.controller_step(dt, controller)
        return self.t_values, self.x_values, self.tau_values


# --- simulation/perturbations.py ------------------------------------------------------------------------------


def get_gaussian_perturbation_array(tmax, dt, mu=([], []), sigma=([], []), amplitude=([], [])):
    t = np.arange(0, tmax, dt)
    gauss = [[], []]
    perturbation_array = []
    for j in range(2):
        for i in range(len(mu[j])):
            g = amplitude[j][i] * np.exp(-np.power(t - mu[j][i], 2.0) / (2 * sigma[j][i] ** 2.0))
            gauss[j].append(g)
        if len(gauss[j]) > 0:
            perturbation_array.append(np.sum(gauss[j], axis=0))
        else:
            perturbation_array.append([])
    return np.asarray(perturbation_array)


def get_random_gauss_perturbation_array(rng, tmax, dt, n_per_joint=3, min_t_dist=1.0, sigma_minmax=(0.01, 0.05),
                                        amplitude_min_max=(0.1, 1.0)):
    """``(perturbation_array (2, N), mu, sigma, amplitudes)`` drawn from ``rng`` in their order."""
    n = 2 * n_per_joint
    wiggle_room = (tmax - (n + 1) * min_t_dist) / n
    mu = []
    for i in range(n):
        if i == 0:
            mu.append(min_t_dist + rng.random() * wiggle_room)
        else:
            mu.append(mu[-1] + min_t_dist + rng.random() * wiggle_room)
    rng.shuffle(mu)
    mu = np.reshape(mu, (2, n_per_joint))
    sigma = sigma_minmax[0] + rng.random((2, n_per_joint)) * (sigma_minmax[1] - sigma_minmax[0])
    amp_range = amplitude_min_max[1] - amplitude_min_max[0]
    amplitudes = rng.uniform(-amp_range, amp_range, size=(2, n_per_joint))
    amplitudes += amplitude_min_max[0] * np.sign(amplitudes)
    return get_gaussian_perturbation_array(tmax, dt, mu, sigma, amplitudes), mu, sigma, amplitudes


# --- utils/wrap_angles.py, analysis/utils.py ------------------------------------------------------------------


def wrap_angles_top(x):
    y = np.copy(x)
    y[0] = x[0] % (2 * np.pi)
    y[1] = (x[1] + np.pi) % (2 * np.pi) - np.pi
    return y


def get_par_list(x0, min_rel, max_rel, n):
    if x0 != 0:
        if n % 2 == 0:
            n = n + 1
        li = np.linspace(min_rel, max_rel, n)
    else:
        li = np.linspace(0, max_rel, n)
    return li * x0


# --- controller/lqr: their LQRController, minimal --------------------------------------------------------------


class LQRController:
    """Their ``LQRController`` for the goal (pi, 0, 0, 0): ``u = -K y`` on the wrapped error y, the failure value
    where the cost-to-go ``y' S y`` exceeds the cut, each torque clipped to the limit. K, S from the continuous
    Riccati equation (their ``lqr``) on the plant's linearization at the goal."""

    def __init__(self, mpar=MPAR, Q=np.eye(4), R=0.01 * np.eye(2), failure_value=np.nan, cost_to_go_cut=15.0):
        self.torque_limit = mpar["tl"]
        plant = DoublePendulumPlant(mass=mpar["m"], length=mpar["l"], com=mpar["r"], damping=mpar["b"],
                                    gravity=mpar["g"], coulomb_fric=mpar["cf"], inertia=mpar["I"],
                                    torque_limit=mpar["tl"])
        y = list(GOAL)
        y[0] = y[0] % (2 * np.pi)
        y[1] = (y[1] + np.pi) % (2 * np.pi) - np.pi
        self.xd = np.asarray(y)
        self.failure_value = failure_value
        self.cost_to_go_cut = cost_to_go_cut
        A, B = plant.linear_matrices(x0=self.xd, u0=[0.0, 0.0])
        X = scipy.linalg.solve_continuous_are(A, B, Q, R)
        self.K = scipy.linalg.inv(R) @ (B.T @ X)
        self.S = X

    def reset(self):
        pass

    def init(self):
        pass

    def get_control_output(self, x, t=None):
        y = np.asarray(x).copy().astype(float)
        y[0] = (y[0] + np.pi - self.xd[0]) % (2 * np.pi) - (np.pi - self.xd[0])
        y[1] = (y[1] + np.pi - self.xd[1]) % (2 * np.pi) - (np.pi - self.xd[1])
        y -= self.xd
        u = -self.K.dot(y)
        if y.dot(self.S.dot(y)) > self.cost_to_go_cut:
            u = [self.failure_value, self.failure_value]
        u = np.array(u, dtype=float)
        u[0] = np.clip(u[0], -self.torque_limit[0], self.torque_limit[0])
        u[1] = np.clip(u[1], -self.torque_limit[1], self.torque_limit[1])
        return u


class FromOurs:
    """One of acrobot-mj's controllers (``controller(t, z) -> (tau, phase)``, ``reset()``, z with q1 = 0 upright)
    as theirs: ``get_control_output(x, t)`` -> ``[0, tau]`` for their state x (q1 = 0 hanging), with
    ``z1 = x1 + q1_offset`` [rad]: -pi or pi, whichever the run being compared starts from (our hanging start is
    q1 = pi, theirs 0)."""

    def __init__(self, controller, q1_offset=-np.pi):
        self.controller = controller
        self.q1_offset = q1_offset

    def reset(self):
        self.controller.reset()

    def init(self):
        pass

    def get_control_output(self, x, t=None):
        z = np.array(x, dtype=float)
        z[0] += self.q1_offset
        tau = self.controller(t, z)[0]
        return np.array([0.0, float(np.ravel(tau)[0])])


# --- analysis/benchmark.py with robustness_v2/benchmark_controller.py -------------------------------------------


def their_levels(variable):
    """The 21 levels of one model variable (``benchmark_controller.py``) or of a category (its name)."""
    m, r, inertia = MPAR["m"], MPAR["r"], MPAR["I"]
    return {
        "Ir": np.linspace(0.0, 1e-4, N_VAR),
        "m1r1": get_par_list(m[0] * r[0], 0.75, 1.25, N_VAR),
        "I1": get_par_list(inertia[0], 0.75, 1.25, N_VAR),
        "b1": np.linspace(-0.1, 0.1, N_VAR),
        "cf1": np.linspace(-0.2, 0.2, N_VAR),
        "m2r2": get_par_list(m[1] * r[1], 0.75, 1.25, N_VAR),
        "m2": get_par_list(m[1], 0.75, 1.25, N_VAR),
        "I2": get_par_list(inertia[1], 0.75, 1.25, N_VAR),
        "b2": np.linspace(-0.1, 0.1, N_VAR),
        "cf2": np.linspace(-0.2, 0.2, N_VAR),
        "velocity_noise": np.linspace(0.0, 0.5, N_VAR),
        "torque_noise": np.linspace(0.0, 1.1, N_VAR),
        "torque_response": np.linspace(0.1, 2.0, N_VAR),
        "delay": np.linspace(0.0, 0.04, N_VAR),
    }[variable]


def model_plant(variable=None, var=None, mpar=MPAR):
    """The plant of ``benchmarker.check_modelpar_robustness`` for one model variable at the value ``var`` (their
    meaning: e.g. m1r1 sets r1 = var / m1, I fixed; Ir the motor inertia); None: the nominal plant."""
    kw = {"mass": list(mpar["m"]), "length": mpar["l"], "com": list(mpar["r"]), "damping": list(mpar["b"]),
          "gravity": mpar["g"], "coulomb_fric": list(mpar["cf"]), "inertia": list(mpar["I"]),
          "motor_inertia": mpar["Ir"], "torque_limit": mpar["tl"]}
    if variable == "Ir":
        kw["motor_inertia"] = var
    elif variable == "m1r1":
        kw["com"][0] = var / mpar["m"][0]
    elif variable == "m2r2":
        kw["com"][1] = var / mpar["m"][1]
    elif variable == "m2":
        kw["mass"][1] = var
    elif variable in ("I1", "I2"):
        kw["inertia"][int(variable[1]) - 1] = var
    elif variable in ("b1", "b2"):
        kw["damping"][int(variable[1]) - 1] = var
    elif variable in ("cf1", "cf2"):
        kw["coulomb_fric"][int(variable[2]) - 1] = var
    elif variable is not None:
        raise ValueError(f"unknown model variable {variable!r}")
    return DoublePendulumPlant(**kw)


def benchmark_run(controller, category, value=None, *, variable=None, noise_rng=None, pulse_rng=None,
                  x0=X0, t_final=T_FINAL, dt=DT, mpar=MPAR):
    """One run of their benchmark: ``(T, X, U)`` arrays (their states) of ``controller`` (theirs, or
    :class:`FromOurs`) in ``category`` ("nominal", "model", "velocity_noise", "torque_noise", "torque_response",
    "delay", "perturbation") at the level ``value`` (model: of ``variable``, their names). ``noise_rng`` serves
    the simulator's draws, ``pulse_rng`` the perturbation profile (their ``get_random_gauss_perturbation_array``
    with the robustness_v2 settings, drawn before the run)."""
    noise_rng = np.random.default_rng(0) if noise_rng is None else noise_rng
    plant = model_plant(variable if category == "model" else None, value, mpar)
    sim = Simulator(plant, noise_rng)
    controller.reset()
    controller.init()
    if category == "velocity_noise":
        sim.set_measurement_parameters(meas_noise_sigmas=[0.0, 0.0, value, value])
    elif category == "torque_noise":
        u_noise_sigmas = np.zeros(len(mpar["tl"]))
        for i in range(len(mpar["tl"])):
            if mpar["tl"][i] != 0.0:
                u_noise_sigmas[i] = value
        sim.set_motor_parameters(u_noise_sigmas=u_noise_sigmas)
    elif category == "torque_response":
        sim.set_motor_parameters(u_responsiveness=value)
    elif category == "delay":
        sim.set_measurement_parameters(delay=value, delay_mode="posvel")
    elif category == "perturbation":
        pa = get_random_gauss_perturbation_array(pulse_rng, t_final, dt, 3, 1.0, [0.05, 0.1], [0.5, 5.0])[0]
        sim.set_disturbances(pa)
    elif category not in ("nominal", "model"):
        raise ValueError(f"unknown category {category!r}")
    T, X, U = sim.simulate(t0=0.0, x0=x0, tf=t_final, dt=dt, controller=controller)
    return np.asarray(T), np.asarray(X), np.asarray(U)


def check_goal_success(X, goal=GOAL, epsilon=EPS):
    """Their ``check_goal_success`` with ``goal_check_method="epsilon"``, ``check_only_final_state=True``."""
    lp = wrap_angles_top(X[-1])
    return bool(np.abs(lp[0] - goal[0]) < epsilon[0] and np.abs(lp[1] - goal[1]) < epsilon[1]
                and np.abs(lp[2] - goal[2]) < epsilon[2] and np.abs(lp[3] - goal[3]) < epsilon[3])
