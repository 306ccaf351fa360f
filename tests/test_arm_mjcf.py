"""The MJCF of any arm: shipped files, the paper's model, names, motors only on active joints, options."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from acrobot_mj import ParameterError
from acrobot_mj.arm import model
from acrobot_mj.arm.model import load
from acrobot_mj.arm import ARMS, Arm, Link
from acrobot_mj.arm import mjcf as arm_mjcf
from acrobot_mj.arm.check import random_arm

REPO = Path(__file__).resolve().parents[1]


def _strip_comment(xml: str) -> str:
    assert xml.startswith("<!--")
    return xml[xml.index("-->") + 4:]


@pytest.mark.parametrize("name", [n for n in ARMS if n != "paper"])
def test_shipped_model_file_is_the_generators_output(name):
    path = REPO / "models" / arm_mjcf.model_file(name)
    assert path.read_text() == arm_mjcf.mjcf(ARMS[name]), \
        f"regenerate with: python -c \"from acrobot_mj.arm.mjcf import write_models; write_models('models')\""
    assert arm_mjcf.packaged_model_path(name) == path


def test_paper_arm_is_models_acrobot_xml_but_for_the_comment():
    """Same XML text after the leading comment (which names the generator), and an identical compiled model."""
    shipped = (REPO / "models" / "acrobot.xml").read_text()
    generated = arm_mjcf.mjcf(ARMS["paper"])
    assert _strip_comment(generated) == _strip_comment(shipped)
    assert arm_mjcf.packaged_model_path("paper") == REPO / "models" / "acrobot.xml"
    a = mujoco.MjModel.from_xml_string(generated)
    b = mujoco.MjModel.from_xml_path(str(REPO / "models" / "acrobot.xml"))
    for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_pos", "body_quat", "jnt_axis",
                  "jnt_type", "dof_damping", "dof_frictionloss", "dof_armature", "actuator_trnid", "actuator_gear",
                  "actuator_ctrllimited", "actuator_forcelimited", "site_pos", "geom_size", "cam_pos"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    assert a.opt.timestep == b.opt.timestep and a.opt.integrator == b.opt.integrator
    np.testing.assert_array_equal(a.opt.gravity, b.opt.gravity)
    assert model.params_of(a) == ARMS["paper"].to_params()


def test_fixed_cameras_keep_the_paper_framing_and_change_nothing_else():
    """Up to the paper's 3 m reach the option changes nothing; beyond it the default sets the cameras back in
    proportion to the reach, ``fixed_cameras`` keeps them where they are for the paper's arm."""
    short = Arm.from_params(model.PAPER.replace(m1=1.7, L2=1.3, l2=0.4, J2=0.05, g=9.81))
    assert arm_mjcf.mjcf(short) == arm_mjcf.mjcf(short, fixed_cameras=True)
    long = Arm.from_params(model.PAPER.replace(L2=3.0, l2=1.5))  # reach 4 m
    paper = load(ARMS["paper"])
    scaled = load(long)
    fixed = mujoco.MjModel.from_xml_string(arm_mjcf.mjcf(long, fixed_cameras=True))
    np.testing.assert_array_equal(fixed.cam_pos, paper.cam_pos)
    np.testing.assert_allclose(scaled.cam_pos, paper.cam_pos * 4.0 / 3.0, rtol=1e-5)
    for field in ("body_mass", "body_inertia", "body_ipos", "body_pos", "jnt_axis", "dof_damping", "site_pos",
                  "actuator_trnid", "cam_quat", "cam_fovy"):
        np.testing.assert_array_equal(getattr(fixed, field), getattr(scaled, field), err_msg=field)


@pytest.mark.parametrize("name", list(ARMS))
def test_every_element_is_named_and_inertials_are_the_arms(name):
    arm = ARMS[name]
    m = load(arm)
    nm = arm_mjcf.names(arm)
    assert m.nq == m.nv == m.njnt == arm.n and m.nu == len(arm.active) and m.na == 0
    for kind, count in (("body", m.nbody), ("joint", m.njnt), ("actuator", m.nu), ("geom", m.ngeom),
                        ("site", m.nsite), ("camera", m.ncam)):
        for i in range(1 if kind == "body" else 0, count):
            assert getattr(m, kind)(i).name, f"{kind} {i} has no name"
    assert set(nm.cameras) == {m.camera(i).name for i in range(m.ncam)}
    for i, link in enumerate(arm.links):
        body = m.body(nm.bodies[i])
        assert body.mass[0] == link.mass
        np.testing.assert_array_equal(body.ipos, [0, 0, link.com])
        np.testing.assert_array_equal(body.iquat, [1, 0, 0, 0])
        assert body.inertia[0] == body.inertia[1] == link.inertia
        np.testing.assert_array_equal(body.pos, [0, 0, arm.links[i - 1].length if i else 0.0])
        jnt = m.joint(nm.joints[i])
        assert int(jnt.bodyid[0]) == body.id and int(jnt.qposadr[0]) == i and int(jnt.dofadr[0]) == i
    np.testing.assert_array_equal(m.opt.gravity, [0, 0, -arm.gravity])
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 and m.opt.timestep == 1e-3


@pytest.mark.parametrize("name", list(ARMS))
def test_motor_on_each_active_joint_and_none_on_passive_ones(name):
    arm = ARMS[name]
    m = load(arm)
    nm = arm_mjcf.names(arm)
    driven = [m.joint(int(t)).name for t in m.actuator_trnid[:, 0]]
    assert driven == [nm.joints[j] for j in arm.active]
    for k in range(m.nu):
        act = m.actuator(nm.motors[k])
        assert act.gear[0] == 1.0 and act.gainprm[0] == 1.0 and not act.biasprm.any()
        limit = arm.links[arm.active[k]].torque_limit  # unlimited unless the link sets one
        assert bool(m.actuator_ctrllimited[k]) == bool(m.actuator_forcelimited[k]) == (limit is not None)
        if limit is not None:
            assert list(act.ctrlrange) == list(act.forcerange) == [-limit, limit]


def test_qpos_zero_is_upright_and_the_tip_is_at_the_reach():
    for arm in ARMS.values():
        m = load(arm)
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(d.site("tip").xpos[[0, 2]], [0, arm.reach], atol=1e-12)
        d.qpos[0] = np.pi
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(d.site("tip").xpos[[0, 2]], [0, -arm.reach], atol=1e-12)


def test_damping_friction_and_torque_limits_reach_the_model():
    links = (Link(mass=1.0, length=1.0, com=0.5, inertia=0.08, joint="passive", damping=0.2, friction=0.1),
             Link(mass=1.0, length=1.0, com=0.5, inertia=0.08, joint="active", torque_limit=7.5),
             Link(mass=1.0, length=1.0, com=0.5, inertia=0.08, joint="active", damping=0.05))
    m = load(Arm(links=links))
    np.testing.assert_array_equal(m.dof_damping, [0.2, 0.0, 0.05])
    np.testing.assert_array_equal(m.dof_frictionloss, [0.1, 0.0, 0.0])
    np.testing.assert_array_equal(m.actuator_ctrllimited, [1, 0])
    np.testing.assert_array_equal(m.actuator_forcelimited, [1, 0])
    np.testing.assert_array_equal(m.actuator_ctrlrange[0], [-7.5, 7.5])
    np.testing.assert_array_equal(m.actuator_forcerange[0], [-7.5, 7.5])
    d = mujoco.MjData(m)
    d.ctrl[:] = [100.0, 100.0]
    mujoco.mj_forward(m, d)
    np.testing.assert_array_equal(d.actuator_force, [7.5, 100.0])  # the limit clamps, unlimited does not


def test_random_arms_compile_and_cameras_frame_the_reach(rng):
    for n in range(2, 9):
        arm = random_arm(n, rng)
        m = load(arm)
        half_height = -m.cam_pos[m.camera("side").id][1] * np.tan(np.deg2rad(m.cam_fovy[0]) / 2)
        assert half_height > arm.reach  # the 'side' camera sees the arm in every pose


def test_comment_cannot_break_the_xml():
    arm = ARMS["paper"].replace(name="a -- tricky --- name\nwith a newline-")
    m = mujoco.MjModel.from_xml_string(arm_mjcf.mjcf(arm))
    assert m.nbody == 3


def test_bad_options_are_refused():
    with pytest.raises(ParameterError, match="timestep"):
        arm_mjcf.mjcf(ARMS["paper"], timestep=0.0)
    with pytest.raises(ParameterError, match="integrator"):
        arm_mjcf.mjcf(ARMS["paper"], integrator="RK45")
    with pytest.raises(ParameterError, match="must be an Arm"):
        arm_mjcf.mjcf(model.PAPER)
    with pytest.raises(ParameterError, match="unknown built-in arm"):
        arm_mjcf.model_file("nope")
    with pytest.raises(ParameterError, match=r"inertia must lie in \[0.001, 1000\] kg m\^2"):
        Link(mass=1.0, length=1.0, com=0.5, inertia=1e-20, joint="passive")  # below what MuJoCo compiles
