"""The compiled control callback computes what the Python controller computes, and is just as isolated."""

import contextlib

import mujoco
import numpy as np
import pytest

from acrobot_mj import DivergenceError
from acrobot_mj.controllers.paper import HybridController
from acrobot_mj.sim.fastcb import CompiledBinding, data_offsets, supports
from acrobot_mj.arm.model import Handles, load
from acrobot_mj.sim.runner import installed, simulate
from acrobot_mj.controllers.trajectory import PAPER_23, PAPER_26, Trajectory


class Constant:
    phases = ("constant",)

    def __init__(self, tau):
        self.tau = tau

    def reset(self):
        pass

    def __call__(self, t, z):
        return self.tau, 0


@pytest.mark.parametrize("trajectory", [PAPER_26, PAPER_23, Trajectory(0.3, 7.0, 3.0)])
@pytest.mark.parametrize("switching", ["rem", "wrap"])
def test_compiled_and_python_paths_give_the_same_run(trajectory, switching):
    runs = {}
    for compiled in (False, True):
        c = HybridController(trajectory, switching=switching)
        runs[compiled] = (c, simulate(c, duration=6.0, compiled=compiled))
    (cp, rp), (cc, rc) = runs[False], runs[True]
    assert rp.callback_calls == rc.callback_calls == 4 * 6000
    assert rp.summary.switched == rc.summary.switched
    assert rp.summary.switch_time == rc.summary.switch_time
    if cp.switch is not None:
        np.testing.assert_allclose(cc.switch.state, cp.switch.state, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(rp.log.phase, rc.log.phase)
    np.testing.assert_array_equal(rp.log.t, rc.log.t)
    # the same arithmetic compiled by LLVM instead of run by numpy: equal to rounding
    np.testing.assert_allclose(rc.log.z, rp.log.z, rtol=0, atol=1e-11)
    np.testing.assert_allclose(rc.log.tau, rp.log.tau, rtol=0, atol=1e-9)


def test_compiled_path_with_euler_logs_every_step():
    r_py = simulate(HybridController(), duration=1.0, integrator="Euler", timestep=2e-4, compiled=False)
    r_c = simulate(HybridController(), duration=1.0, integrator="Euler", timestep=2e-4, compiled=True)
    assert r_c.callback_calls == 5000
    np.testing.assert_allclose(r_c.log.z, r_py.log.z, rtol=0, atol=1e-11)


def test_compiled_is_the_default_only_where_it_applies():
    from acrobot_mj import ParameterError

    assert supports(HybridController()) and not supports(Constant(0.0))
    with pytest.raises(ParameterError, match="no compiled callback for Constant"):
        simulate(Constant(0.0), duration=0.1, compiled=True)
    r = simulate(HybridController(), duration=0.5, check_mass_matrix=True)  # needs the Python callback
    assert r.mass_matrix_checks == r.callback_calls == 2000


def test_time_offset_points_at_the_time_field():
    import ctypes

    m = load()
    d = mujoco.MjData(m)
    off = data_offsets(d)
    for value in (0.0, 1.25, 1234.5678):
        d.time = value
        assert ctypes.c_double.from_address(d._address + off["time"]).value == value
    d2 = mujoco.MjData(m)
    assert data_offsets(d2) == off


def test_compiled_callback_uses_the_named_elements_of_a_model_with_other_layout():
    """A model whose qpos/ctrl have other entries first: the callback must still read shoulder/elbow and
    write the elbow motor (no magic indices)."""
    from acrobot_mj.arm import model as model_module

    xml = model_module.mjcf().replace('<worldbody>', '<worldbody><body name="dummy" pos="5 5 5"><joint name="slider"'
                                      ' type="slide" axis="1 0 0"/><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>'
                                      '</body>', 1).replace('<actuator>', '<actuator><motor name="dummy_motor"'
                                                            ' joint="slider"/>', 1)
    m = mujoco.MjModel.from_xml_string(xml)
    h = Handles.of(m)
    assert h.qpos.tolist() == [1, 2] and h.actuators[0] == 1
    results = {}
    for compiled in (False, True):
        d = mujoco.MjData(m)
        h.set_state(m, d, [np.pi, 0, 0, 0])
        with installed(m, d, HybridController(), compiled=compiled, log_capacity=10):
            for _ in range(5):
                mujoco.mj_step(m, d)
        assert d.ctrl[0] == 0.0 and d.qpos[0] == 0.0  # the dummy slider is untouched
        results[compiled] = h.state(d)
    np.testing.assert_allclose(results[True], results[False], rtol=0, atol=1e-13)


def test_compiled_and_python_bindings_interleave_without_crosstalk():
    m = load()
    h = Handles.of(m)
    d_fast, d_py = mujoco.MjData(m), mujoco.MjData(m)
    for d in (d_fast, d_py):
        h.set_state(m, d, [np.pi, 0, 0, 0])
    fast = HybridController(PAPER_26)
    with installed(m, d_fast, fast, compiled=True, log_capacity=100) as b:
        assert isinstance(b, CompiledBinding)
        assert mujoco.get_mjcb_control() is not None
        mujoco.mj_step(m, d_fast)
        with installed(m, d_py, Constant(7.0)):
            mujoco.mj_step(m, d_py)
            mujoco.mj_step(m, d_fast)
            assert d_py.ctrl[h.actuators[0]] == 7.0
        d_py.ctrl[:] = 0
        mujoco.mj_step(m, d_py)  # no binding for d_py any more: untouched by the compiled dispatcher
        assert d_py.ctrl[h.actuators[0]] == 0.0
        mujoco.mj_step(m, d_fast)
        assert b.calls == 12
    # the same 3 steps with the Python controller give the same state
    ref = mujoco.MjData(m)
    h.set_state(m, ref, [np.pi, 0, 0, 0])
    with installed(m, ref, HybridController(PAPER_26)):
        for _ in range(3):
            mujoco.mj_step(m, ref)
    np.testing.assert_allclose(h.state(d_fast), h.state(ref), rtol=0, atol=1e-13)
    assert mujoco.get_mjcb_control() is None


def test_foreign_callback_still_served_while_compiled_binding_is_active():
    m = load()
    d_fast, d_other = mujoco.MjData(m), mujoco.MjData(m)
    seen = []

    def foreign(model, data):
        seen.append(data is d_other)

    mujoco.set_mjcb_control(foreign)
    try:
        with installed(m, d_fast, HybridController(), compiled=True, log_capacity=10) as b:
            mujoco.mj_step(m, d_other)
            mujoco.mj_step(m, d_fast)
            assert b.calls == 4
        assert seen == [True] * 4 and mujoco.get_mjcb_control() is foreign
    finally:
        mujoco.set_mjcb_control(None)


def test_exception_in_the_block_leaves_no_callback():
    m = load()
    d = mujoco.MjData(m)
    with pytest.raises(KeyError):
        with installed(m, d, HybridController(), compiled=True, log_capacity=10):
            raise KeyError("boom")
    assert mujoco.get_mjcb_control() is None


def test_compiled_path_detects_divergence():
    wild = HybridController(PAPER_26, Kp=1e14, Kd=1e14)
    with pytest.raises(DivergenceError, match="simulation diverged"):
        simulate(wild, duration=2.0, compiled=True)


def test_a_binding_that_cannot_register_leaves_the_callback_as_it_was():
    """Registering one compiled binding more than the table holds fails and changes nothing."""
    from acrobot_mj.sim.fastcb import MAX_BINDINGS

    m = load()
    datas = [mujoco.MjData(m) for _ in range(MAX_BINDINGS + 1)]
    Handles.of(m).set_state(m, datas[0], [np.pi, 0, 0, 0])

    def foreign(model, data):
        pass

    for before in (None, foreign):
        mujoco.set_mjcb_control(before)
        try:
            with contextlib.ExitStack() as stack:
                for d in datas[:MAX_BINDINGS]:
                    stack.enter_context(installed(m, d, HybridController(), compiled=True, log_capacity=1))
                inside = mujoco.get_mjcb_control()
                with pytest.raises(RuntimeError, match=f"more than {MAX_BINDINGS} compiled controllers"):
                    with installed(m, datas[-1], HybridController(), compiled=True, log_capacity=1):
                        pass
                assert mujoco.get_mjcb_control() is inside  # the 16 bindings are still served
                datas[0].ctrl[:] = 0
                mujoco.mj_step(m, datas[0])
                assert datas[0].ctrl.any()
            assert mujoco.get_mjcb_control() is before
            # the failed binding left no slot behind: a new one registers and the last one restores `before`
            with installed(m, datas[-1], HybridController(), compiled=True, log_capacity=1):
                pass
            assert mujoco.get_mjcb_control() is before
        finally:
            mujoco.set_mjcb_control(None)
