"""The Gymnasium environment acrobot_mj.gym: Gymnasium's checker, the spaces of any arm, seeded resets, the reward
and observation against the state, the physics against the runner, divergence, copies, and the picture."""

import copy
import dataclasses
import math
import os
import pickle
import subprocess
import sys

import gymnasium
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import acrobot_mj.gym as agym
from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.arm.model import Handles, load
from acrobot_mj.controllers.planned import hanging_state
from acrobot_mj.studies.spec import build
from acrobot_mj.errors import ParameterError
from acrobot_mj.sim.runner import simulate

THREE = "three-link-passive-first"


def _wrapped(a):
    """Angles [rad] into [-pi, pi), computed apart from the package's wrap_angle."""
    return np.arctan2(np.sin(a), np.cos(a))


@pytest.fixture(scope="module")
def paper_controller():
    return build("paper")


# --- Gymnasium's checker and the registration -----------------------------------------------------------


@pytest.mark.render
@pytest.mark.usefixtures("gl_backend")
@pytest.mark.parametrize("arm", ["paper", THREE])
def test_check_env_passes_for_the_paper_arm_and_a_three_link_arm(arm):
    """check_env (it also renders a frame: an env made by gymnasium.make has a spec) passes; its only warning is
    its advice to normalize the action Box, which holds torques [N m] on purpose (RescaleAction does that)."""
    env = gymnasium.make(agym.ENV_ID, arm=arm)
    with pytest.warns(UserWarning, match="we recommend using a symmetric and normalized space") as seen:
        check_env(env.unwrapped)
    assert len(seen) == 1
    env.close()


def test_make_without_importing_the_module_first():
    code = ("import gymnasium, sys\n"
            "env = gymnasium.make('acrobot_mj.gym:acrobot_mj/VerticalAcrobot-v0', arm='three-link-passive-first')\n"
            "assert 'acrobot_mj.gym' in sys.modules\n"
            "print(env.spec.max_episode_steps, env.observation_space.shape, env.action_space.shape)\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "MUJOCO_GL": "disable"})
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["1000", "(9,)", "(2,)"]


def _headless_python(code):
    """Run ``code`` in a fresh Python with neither MUJOCO_GL nor a display; returns the finished process."""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY")}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env)


@pytest.mark.render
@pytest.mark.usefixtures("gl_backend")
def test_check_env_passes_without_a_display_or_mujoco_gl():
    """The env chooses the offscreen backend itself before MuJoCo's first import, as the CLI does: check_env,
    which makes a second env with render_mode="rgb_array" after the first has imported mujoco, renders."""
    code = ("import os, warnings, gymnasium\n"
            "from gymnasium.utils.env_checker import check_env\n"
            "import acrobot_mj.gym\n"
            "env = gymnasium.make('acrobot_mj/VerticalAcrobot-v0')\n"
            "with warnings.catch_warnings(record=True) as seen:\n"
            "    warnings.simplefilter('always')\n"
            "    check_env(env.unwrapped)\n"
            "assert all('symmetric and normalized' in str(w.message) for w in seen), [str(w.message) for w in seen]\n"
            "frame = gymnasium.make('acrobot_mj/VerticalAcrobot-v0', render_mode='rgb_array', width=64, height=48)\n"
            "frame.reset(seed=0)\n"
            "print(os.environ['MUJOCO_GL'], frame.render().shape)\n")
    run = _headless_python(code)
    assert run.returncode == 0, run.stderr
    backend, shape = run.stdout.split(maxsplit=1)
    assert backend in ("egl", "osmesa") and shape.strip() == "(48, 64, 3)"


def test_without_an_offscreen_backend_only_rendering_is_refused():
    """No backend renders (here: every probe fails, as without the OpenGL libraries): an env without render_mode
    steps, one with render_mode="rgb_array" raises the RenderError that says what was tried and what to install."""
    code = ("import acrobot_mj.viz.gl as gl\n"
            "gl.probe = lambda backend, **kw: 'libEGL.so.1: cannot open shared object file'\n"
            "from acrobot_mj.errors import RenderError\n"
            "import acrobot_mj.gym as agym\n"
            "env = agym.VerticalAcrobotEnv()\n"
            "env.reset(seed=0)\n"
            "assert env.step([1.0])[4]['time'] > 0\n"
            "try:\n"
            "    agym.VerticalAcrobotEnv(render_mode='rgb_array')\n"
            "except RenderError as exc:\n"
            "    print(exc)\n")
    run = _headless_python(code)
    assert run.returncode == 0, run.stderr
    assert "no offscreen OpenGL backend works (tried egl: libEGL.so.1: cannot open" in run.stdout
    assert "apt-get install" in run.stdout


# --- spaces, resets, observation and reward -------------------------------------------------------------


def test_the_action_box_holds_the_motor_torques_bounded_by_the_arm_limits():
    paper = gymnasium.make(agym.ENV_ID).unwrapped
    assert paper.action_space.shape == (1,) and np.array_equal(paper.action_space.high, [agym.TORQUE_BOUND])
    links = list(ARMS[THREE].links)
    links[2] = dataclasses.replace(links[2], torque_limit=40.0)  # joint 3 limited, joint 2 not
    env = agym.VerticalAcrobotEnv(ARMS[THREE].replace(links=tuple(links)), torque_bound=300.0)
    assert np.array_equal(env.action_space.high, [300.0, 40.0]) and np.array_equal(env.action_space.low, [-300, -40])
    assert env.observation_space.shape == (9,) and np.array_equal(env.observation_space.high[6:], [100.0] * 3)
    env.reset(seed=0)
    info = env.step([500.0, -50.0])[4]
    assert np.array_equal(info["torque"], [300.0, -40.0])  # clipped to the Box
    assert np.array_equal(env.data.ctrl, [300.0, -40.0])


def test_seeded_resets_reproduce_and_start_near_hanging():
    a, b = agym.VerticalAcrobotEnv(THREE), agym.VerticalAcrobotEnv(THREE)
    starts = []
    for seed in (0, 1, 2):
        oa, ia = a.reset(seed=seed)
        ob, ib = b.reset(seed=seed)
        assert np.array_equal(oa, ob) and np.array_equal(ia["state"], ib["state"]) and ia["time"] == 0.0
        starts.append(ia["state"])
        offset = ia["state"] - hanging_state(ARMS[THREE])
        assert np.all(np.abs(offset) <= agym.RESET_NOISE) and np.any(offset != 0)
    assert len({s.tobytes() for s in starts}) == 3
    assert not np.array_equal(a.reset()[1]["state"], starts[2])  # unseeded: the generator goes on
    z = np.array([0.3, -0.2, 0.1, 1.0, -2.0, 0.5])
    assert np.array_equal(a.reset(options={"initial_state": z})[1]["state"], z)
    with pytest.raises(ParameterError, match="initial_state must be 6 finite numbers"):
        a.reset(options={"initial_state": [0.0] * 4})


def test_observation_reward_and_info_follow_the_state(rng):
    """At random states and torques: the observation is (cos q_i, sin q_i pairs, qdot), the reward the documented
    quadratic cost of the state reached, the tip height the forward kinematics sum L_i cos(q_1 + .. + q_i)."""
    arm = ARMS[THREE]
    env = agym.VerticalAcrobotEnv(arm, frame_skip=3)
    lengths = np.array([link.length for link in arm.links])
    for _ in range(20):
        z0 = np.concatenate([rng.uniform(-20, 20, 3), rng.uniform(-5, 5, 3)])
        env.reset(options={"initial_state": z0})
        action = rng.uniform(-1500, 1500, 2)
        obs, reward, terminated, truncated, info = env.step(action)
        z = info["state"]
        assert not terminated and not truncated and info["time"] == pytest.approx(3e-3)
        assert np.allclose(obs, [math.cos(z[0]), math.sin(z[0]), math.cos(z[1]), math.sin(z[1]),
                                 math.cos(z[2]), math.sin(z[2]), *z[3:]], rtol=0, atol=1e-15)
        assert env.observation_space.contains(obs)
        tau = np.clip(action, -1000, 1000)
        cost = np.sum(_wrapped(z[:3]) ** 2) + 0.1 * np.sum(z[3:] ** 2) + 0.001 * np.sum((tau / 1000) ** 2)
        assert reward == pytest.approx(-cost, rel=1e-12) and reward >= -env.max_step_cost
        assert info["tip_height"] == pytest.approx(np.sum(lengths * np.cos(np.cumsum(z[:3]))), abs=1e-12)


def test_an_env_step_holds_the_torque_for_frame_skip_mujoco_steps():
    """The reference: the arm's model stepped frame_skip times by hand with the same ctrl."""
    arm = ARMS["paper"]
    env = agym.VerticalAcrobotEnv(arm, frame_skip=7)
    z0 = np.array([2.0, 0.5, -1.0, 3.0])
    env.reset(options={"initial_state": z0})
    model = load(arm)
    data = mujoco.MjData(model)
    h = Handles.of(model, arm)
    h.set_state(model, data, z0)
    for tau in (120.0, -35.0, 0.0):
        info = env.step([tau])[4]
        data.ctrl[:] = tau
        for _ in range(7):
            mujoco.mj_step(model, data)
        assert np.array_equal(info["state"], h.state(data)) and info["time"] == pytest.approx(data.time, abs=1e-15)
    assert env.dt == pytest.approx(7e-3) and env.metadata["render_fps"] == pytest.approx(1 / 7e-3)


def test_bad_arguments_are_refused_with_what_is_allowed():
    env = agym.VerticalAcrobotEnv()
    env.reset(seed=0)
    with pytest.raises(ParameterError, match=r"action must be 1 finite torques \[N m\]"):
        env.step([np.nan])
    with pytest.raises(ParameterError, match="action must be 1 finite torques"):
        env.step([1.0, 2.0])
    with pytest.raises(ParameterError, match="render_mode must be None or 'rgb_array'"):
        agym.VerticalAcrobotEnv(render_mode="human")
    with pytest.raises(ParameterError, match="frame_skip must be an integer >= 1"):
        agym.VerticalAcrobotEnv(frame_skip=0)
    with pytest.raises(ParameterError, match="arm must be a built-in name .*paper.* or a .toml file"):
        agym.VerticalAcrobotEnv("no-such-arm")


def test_bad_action_and_option_types_are_refused_with_what_is_allowed():
    """Gymnasium's builtin types: a TypeError for a value that is not real numbers or options that are not a
    dict, a ValueError for an unknown option or a bad initial_state; each message names what is allowed."""
    env = agym.VerticalAcrobotEnv()
    env.reset(seed=0)
    refusal = r"action must be real numbers \(int or float\), one torque \[N m\] per active joint \(1 in all\)"
    for action in ("abc", ["1.0"], [1.0 + 2.0j], np.array([1.0 + 0.0j]), [None], [True]):
        with pytest.raises(TypeError, match=refusal):
            env.step(action)
    assert env.step(np.array([3], dtype=np.int64))[4]["torque"].tolist() == [3.0]  # integers are real numbers
    for options in ([1, 2], "initial_state", 3):
        with pytest.raises(TypeError, match=r"options must be None or a dict with the key 'initial_state'"):
            env.reset(options=options)
    with pytest.raises(ValueError, match=r"unknown option 'initial_sate'; the only option is 'initial_state'"):
        env.reset(options={"initial_sate": [0.0] * 4})
    for z in ("abc", [0.0, 0.0, 0.0, 1j], [[0.0] * 4]):
        with pytest.raises(ValueError, match=r"initial_state must be 4 finite numbers \(q, qdot\) \[rad, rad/s\]"):
            env.reset(options={"initial_state": z})
    assert env.reset(options={})[1]["time"] == 0.0 and env.reset(options=None)[1]["time"] == 0.0


# --- copies ---------------------------------------------------------------------------------------------


def _trajectory(env, actions):
    """The observations, rewards, terminations, states and times of ``env`` stepped with ``actions``, and the
    state of the unseeded reset after them."""
    steps = [env.step(a) for a in actions]
    after_reset = env.reset()[1]["state"]
    return (np.array([s[0] for s in steps]), np.array([s[1] for s in steps]), np.array([s[2] for s in steps]),
            np.array([s[4]["state"] for s in steps]), np.array([s[4]["time"] for s in steps]), after_reset)


@pytest.mark.parametrize("duplicate", [lambda e: pickle.loads(pickle.dumps(e)), copy.deepcopy],
                         ids=["pickle", "deepcopy"])
def test_a_copy_continues_the_same_trajectory_bit_for_bit(duplicate, rng):
    """A copy taken mid-episode, given the same actions, repeats the original's observations, rewards, states and
    times exactly, and its unseeded reset draws the same start (the generator is copied too). The original runs
    first and alone, so a copy that shared state with it would start elsewhere. The wrapped env of
    gymnasium.make copies too, with its step count."""
    env = gymnasium.make(agym.ENV_ID, arm=THREE, max_episode_steps=500)
    env.reset(seed=4)
    for a in rng.uniform(-300, 300, (30, 2)):
        env.step(a)
    twin = duplicate(env)
    assert twin.unwrapped is not env.unwrapped and twin.unwrapped.data is not env.unwrapped.data
    assert twin.unwrapped.data.model is twin.unwrapped.model is not env.unwrapped.model
    assert twin.get_wrapper_attr("_elapsed_steps") == 30
    actions = rng.uniform(-300, 300, (200, 2))
    ours = _trajectory(env, actions)
    theirs = _trajectory(twin, actions)
    for a, b in zip(ours, theirs):
        assert np.array_equal(a, b)
    assert ours[4][-1] > ours[4][0] + 1.5 and not np.array_equal(ours[3][0], ours[3][-1])  # the arm moved on


# --- failure ends the episode ---------------------------------------------------------------------------


def test_a_diverging_simulation_terminates_and_does_not_look_upright():
    """A torque MuJoCo cannot integrate: MuJoCo warns and resets qpos to 0 (the upright); the env ends the
    episode, keeps the state from before the step and gives the failure reward."""
    env = agym.VerticalAcrobotEnv(torque_bound=1e15, max_speed=1e30, frame_skip=2)
    obs0, info0 = env.reset(seed=3)
    obs, reward, terminated, truncated, info = env.step([1e15])
    assert terminated and not truncated and "MuJoCo raised warnings" in info["termination"]
    assert np.array_equal(info["state"], info0["state"]) and np.array_equal(obs, obs0)
    assert obs[0] < -0.99  # cos q1: still hanging, not the upright MuJoCo reset to
    assert reward == -env.max_step_cost * agym.MAX_EPISODE_STEPS
    assert env.step([0.0])[4]["time"] == pytest.approx(2e-3)  # the restored state steps on normally


def test_a_rate_beyond_max_speed_terminates():
    env = agym.VerticalAcrobotEnv(max_speed=5.0)
    env.reset(options={"initial_state": [math.pi, 0.0, 0.0, 0.0]})
    for _ in range(200):
        obs, reward, terminated, truncated, info = env.step([100.0])
        if terminated:
            break
    assert terminated and "exceeds max_speed = 5 rad/s" in info["termination"]
    assert env.observation_space.contains(obs) and np.all(np.abs(info["state"][2:]) <= 5.0)


# --- the paper's controller as the policy ---------------------------------------------------------------


def _run_policy(env, controller, z0, steps):
    """States (steps + 1, 4), phases and rewards of ``controller`` as the policy, from z0."""
    controller.reset()
    obs, info = env.reset(options={"initial_state": z0})
    zs, phases, rewards = [info["state"]], [], []
    for _ in range(steps):
        tau, phase = controller(info["time"], info["state"])
        obs, reward, terminated, truncated, info = env.step(tau)
        assert not terminated, info.get("termination")
        zs.append(info["state"])
        phases.append(phase)
        rewards.append(reward)
    return np.array(zs), np.array(phases), np.array(rewards)


def test_with_euler_an_env_step_is_a_step_of_the_runner(paper_controller):
    """MuJoCo's Euler calls the control callback once per step, at its start: the runner's closed loop is then
    exactly the env's, with the action held for the step."""
    env = agym.VerticalAcrobotEnv(frame_skip=1, integrator="Euler")
    z0 = env.reset(seed=0)[1]["state"]
    zs, _, _ = _run_policy(env, paper_controller, z0, 1500)
    sim = simulate(build("paper"), initial_state=z0, duration=1.5, integrator="Euler")
    assert np.array_equal(zs, sim.log.z)


def test_the_paper_controller_as_the_policy_swings_up_and_balances(paper_controller):
    """frame_skip = 1, RK4, 6 s from a seeded start. The runner calls the controller at each of RK4's four stages,
    the env once per step (the torque held for the step), so the closed loops differ a little: from this start
    by up to 0.027 rad before the switch, which comes 0.08 s later in the env (4.105 s against 4.024 s), and by
    up to 0.31 rad and 1.3 rad/s in the transient after it; both balance."""
    env = gymnasium.make(agym.ENV_ID, frame_skip=1, max_episode_steps=6000).unwrapped
    z0 = env.reset(seed=0)[1]["state"]
    zs, phases, rewards = _run_policy(env, paper_controller, z0, 6000)
    sim = simulate(build("paper"), initial_state=z0, duration=6.0)
    assert sim.summary.switched
    switch = int(np.flatnonzero(phases == 1)[0])
    assert np.all(phases[switch:] == 1)  # balancing from the switch to the end
    assert abs(switch * 1e-3 - sim.summary.switch_time) < 0.3
    err = np.column_stack([_wrapped(zs[:, :2]), zs[:, 2:]])
    assert np.max(np.abs(err[switch:, :2])) < 0.6  # stays near the upright from the switch on
    assert np.max(np.abs(err[-500:, :2])) < 0.02 and np.max(np.abs(err[-500:])) < 0.1  # and settles
    assert np.max(np.abs(err[-1])) < 0.01 and rewards[-1] > -1e-4
    before = min(switch, int(round(sim.summary.switch_time * 1000)))
    assert np.max(np.abs(zs[:before, :2] - sim.log.z[:before, :2])) < 0.06


# --- the picture ----------------------------------------------------------------------------------------


@pytest.mark.render
@pytest.mark.usefixtures("gl_backend")
def test_render_draws_the_current_state_like_the_videos():
    env = gymnasium.make(agym.ENV_ID, render_mode="rgb_array", width=320, height=240)
    blue = np.array([0.12, 0.35, 0.80])  # link 1's material

    def link1_rows(frame):
        px = frame.astype(float) / 255
        chroma = px / np.maximum(px.sum(-1, keepdims=True), 1e-6)
        mask = (np.abs(chroma - blue / blue.sum()).max(-1) < 0.06) & (px.max(-1) > 0.25)
        return np.flatnonzero(mask.any(axis=1))

    env.reset(options={"initial_state": [math.pi, 0.0, 0.0, 0.0]})
    hanging = env.render()
    env.reset(options={"initial_state": [0.0, 0.0, 0.0, 0.0]})
    upright = env.render()
    assert hanging.shape == upright.shape == (240, 320, 3) and hanging.dtype == np.uint8
    assert np.array_equal(hanging[0, -1], upright[0, -1]) and hanging[0, -1].min() > 150  # the videos' light wall
    rows_h, rows_u = link1_rows(hanging), link1_rows(upright)
    assert rows_h.size > 10 and rows_u.size > 10
    assert rows_u.mean() + 20 < rows_h.mean()  # link 1 above the shoulder when upright, below it when hanging
    for _ in range(20):
        env.step([200.0])
    moved = env.render()
    assert np.abs(moved.astype(int) - upright).mean() > 0.1  # the picture follows the state
    twin = pickle.loads(pickle.dumps(env))  # with its own renderer, made when it first renders
    assert np.array_equal(twin.render(), moved)
    twin.close()
    env.close()
    env.close()
