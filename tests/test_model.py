import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from acrobot_mj import PAPER, ParameterError
from acrobot_mj.arm import model
from acrobot_mj.arm.model import Handles

REPO = Path(__file__).resolve().parents[1]


def test_models_file_is_generated_from_the_parameter_object():
    assert (REPO / "models" / "acrobot.xml").read_text() == model.mjcf(PAPER)


def test_models_file_encodes_exactly_the_paper_parameters():
    m = mujoco.MjModel.from_xml_path(str(REPO / "models" / "acrobot.xml"))
    assert model.params_of(m) == PAPER
    # J about the hinge axis (y) through the centre of mass, centre of mass on the link axis at l_j
    np.testing.assert_array_equal(m.body(model.LINK1).ipos, [0, 0, PAPER.l1])
    np.testing.assert_array_equal(m.body(model.LINK2).ipos, [0, 0, PAPER.l2])
    np.testing.assert_array_equal(m.body(model.LINK1).iquat, [1, 0, 0, 0])
    np.testing.assert_array_equal(m.body(model.LINK2).iquat, [1, 0, 0, 0])


def _physics_arrays(m: mujoco.MjModel) -> dict:
    """Every array of the compiled model that the physics (or the named cameras and site) read, and the options."""
    arrays = {k: np.array(getattr(m, k)) for k in dir(m)
              if k.split("_")[0] in ("body", "jnt", "dof", "actuator", "site", "cam")
              and isinstance(getattr(m, k), np.ndarray)}
    arrays.update({"opt.timestep": m.opt.timestep, "opt.integrator": m.opt.integrator,
                   "opt.gravity": np.array(m.opt.gravity), "opt.disableflags": m.opt.disableflags,
                   "sizes": (m.nq, m.nv, m.nu, m.nbody, m.njnt, m.nsite, m.ncam)})
    return arrays


def test_generated_paper_model_compiles_to_the_models_file():
    """The compiled MJCF of PAPER equals the compiled models/acrobot.xml in every physics array, bit for bit."""
    generated = _physics_arrays(mujoco.MjModel.from_xml_string(model.mjcf(PAPER)))
    shipped = _physics_arrays(mujoco.MjModel.from_xml_path(str(REPO / "models" / "acrobot.xml")))
    assert generated.keys() == shipped.keys() and len(generated) > 40
    for name, value in shipped.items():
        np.testing.assert_array_equal(generated[name], value, err_msg=name)


def _variants():
    """Every simulated arm of the robustness study's model category, lengths x 0.75 .. 1.25, and joint damping
    and friction on either joint: ``(params, damping, frictionloss)``."""
    from acrobot_mj.studies.robustness.cases import levels, model_variation
    from acrobot_mj.studies.robustness.setup import MODEL_VARIABLES

    cases = [model_variation(var, v) for var in MODEL_VARIABLES for v in levels("model", variable=var)]
    for name in ("m1", "m2", "L1", "L2", "l1", "l2", "J1", "J2", "g"):
        cases += [(PAPER.replace(**{name: getattr(PAPER, name) * f}), (0.0, 0.0), (0.0, 0.0)) for f in (0.75, 1.25)]
    cases.append((PAPER.replace(L1=1.25 * PAPER.L1, L2=1.25 * PAPER.L2, l2=1.25 * PAPER.l2), (0.0, 0.0), (0.0, 0.0)))
    cases += [(PAPER, d, c) for d in ((0.0, 0.0), (0.3, 0.0), (0.0, 1.57))
              for c in ((0.0, 0.0), (0.2, 0.0), (0.0, 3.1))]
    return cases


def test_every_params_variant_compiles_to_exactly_its_parameters():
    """Masses, centres of mass, inertias, joint positions, damping, friction and gravity are the AcrobotParams
    fields and the options exactly; the cameras stay where they frame the paper's arm, also for a longer one."""
    paper = model.load()
    cases = _variants()
    assert len(cases) > 200 and max(p.L1 + p.L2 for p, _, _ in cases) == 3.75
    for p, damping, friction in cases:
        m = model.load(p, timestep=2e-3, integrator="Euler", damping=damping, frictionloss=friction)
        np.testing.assert_array_equal(m.body_mass, [0.0, p.m1, p.m2])
        np.testing.assert_array_equal(m.body_ipos, [[0, 0, 0], [0, 0, p.l1], [0, 0, p.l2]])
        np.testing.assert_array_equal(m.body_inertia[1:], [[p.J1, p.J1, p.J1 * 1e-3], [p.J2, p.J2, p.J2 * 1e-3]])
        np.testing.assert_array_equal(m.body_iquat[1:], [[1, 0, 0, 0]] * 2)
        np.testing.assert_array_equal(m.body_pos, [[0, 0, 0], [0, 0, 0], [0, 0, p.L1]])
        np.testing.assert_array_equal(m.site(model.TIP).pos[[0, 2]], [0, p.L2])
        np.testing.assert_array_equal(m.dof_damping, damping)
        np.testing.assert_array_equal(m.dof_frictionloss, friction)
        np.testing.assert_array_equal(m.opt.gravity, [0, 0, -p.g])
        assert m.opt.timestep == 2e-3 and m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
        for name in ("jnt_type", "jnt_axis", "jnt_pos", "jnt_limited", "jnt_stiffness", "dof_armature",
                     "actuator_trnid", "actuator_gear", "actuator_gainprm", "actuator_biasprm", "actuator_ctrllimited",
                     "actuator_forcelimited", "cam_pos", "cam_quat", "cam_fovy"):
            np.testing.assert_array_equal(getattr(m, name), getattr(paper, name), err_msg=name)
        Handles.of(m)  # the names stay
        assert model.params_of(m) == p


def test_packaged_path_is_the_models_file():
    assert model.packaged_model_path().read_text() == (REPO / "models" / "acrobot.xml").read_text()


def test_nothing_but_the_two_hinges_the_motor_and_gravity():
    m = model.load()
    assert m.nq == m.nv == 2 and m.nu == 1 and m.na == 0
    assert all(m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
    for arr in (m.dof_damping, m.dof_frictionloss, m.dof_armature, m.jnt_stiffness):
        np.testing.assert_array_equal(arr, 0.0)
    assert not m.jnt_limited.any() and not m.actuator_ctrllimited.any() and not m.actuator_forcelimited.any()
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert (m.geom_contype == 0).all() and (m.geom_conaffinity == 0).all()
    # the motor is a pure torque on the elbow: gain 1, no bias
    act = m.actuator(model.ACTUATOR)
    assert m.joint(int(act.trnid[0])).name == model.ELBOW
    assert act.gear[0] == 1.0 and act.gainprm[0] == 1.0 and not act.biasprm.any()
    # the shoulder is passive: no actuator acts on it
    assert all(m.joint(int(t)).name != model.SHOULDER for t in m.actuator_trnid[:, 0])
    np.testing.assert_allclose(m.opt.gravity, [0, 0, -PAPER.g], rtol=0, atol=0)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 and m.opt.timestep == 1e-3


def test_every_element_is_named_and_cameras_exist():
    m = model.load()
    for kind, count in (("body", m.nbody), ("joint", m.njnt), ("actuator", m.nu), ("geom", m.ngeom),
                        ("site", m.nsite), ("camera", m.ncam)):
        for i in range(1 if kind == "body" else 0, count):  # body 0 is the world
            assert getattr(m, kind)(i).name, f"{kind} {i} has no name"
    assert m.ncam >= 1 and set(model.CAMERAS) <= {m.camera(i).name for i in range(m.ncam)}


def test_qpos_is_the_paper_q(mj):
    """q = 0 upright; (pi, 0) hangs down; the tip sits at L1 + L2 above / below the shoulder."""
    m, d, h = mj
    h.set_state(m, d, [0, 0, 0, 0])
    np.testing.assert_allclose(d.site(model.TIP).xpos[[0, 2]], [0, PAPER.L1 + PAPER.L2], atol=1e-12)
    h.set_state(m, d, [np.pi, 0, 0, 0])
    np.testing.assert_allclose(d.site(model.TIP).xpos[[0, 2]], [0, -(PAPER.L1 + PAPER.L2)], atol=1e-12)


def test_side_camera_frames_the_whole_arm_in_every_pose(mj, rng):
    """Project the shoulder, elbow and tip through the 'side' camera at 2000 random poses: all inside the image."""
    m, d, h = mj
    cam = m.camera("side")
    aspect = 8 / 9  # the narrowest frame we render (a 384x432 side-by-side panel); wider frames see more
    half_h = np.tan(np.deg2rad(m.cam_fovy[cam.id]) / 2)
    for z in rng.uniform(-np.pi, np.pi, size=(2000, 2)):
        h.set_state(m, d, [z[0], z[1], 0, 0])
        R = d.cam_xmat[cam.id].reshape(3, 3)  # columns: camera x (right), y (up), z (backwards)
        for p in (np.zeros(3), d.body(model.LINK2).xpos, d.site(model.TIP).xpos):
            local = R.T @ (p - d.cam_xpos[cam.id])
            depth = -local[2]
            assert depth > 0
            assert abs(local[1] / depth) < 0.95 * half_h and abs(local[0] / depth) < 0.95 * half_h * aspect


def test_other_parameters_from_python_without_xml(mj):
    heavier = PAPER.replace(m2=1.1 * PAPER.m2, J2=1.1 * PAPER.J2)
    m = model.load(heavier)
    assert model.params_of(m) == heavier
    assert model.params_of(model.load(timestep=2e-3)) == PAPER
    assert model.load(integrator="Euler").opt.integrator == mujoco.mjtIntegrator.mjINT_EULER


@pytest.mark.parametrize("kw, match", [(dict(timestep=0), "timestep must be"), (dict(timestep=float("nan")), "timestep"),
                                       (dict(integrator="RK5"), "integrator must be one of")])
def test_bad_model_options(kw, match):
    with pytest.raises(ParameterError, match=match):
        model.mjcf(PAPER, **kw)


def test_handles_state_roundtrip(mj, rng):
    m, d, h = mj
    z = rng.normal(size=4)
    h.set_state(m, d, z)
    np.testing.assert_array_equal(h.state(d), z)
    with pytest.raises(ParameterError, match="4 finite numbers"):
        h.set_state(m, d, [0, 0, np.nan, 0])


@pytest.mark.slow
def test_model_found_after_a_regular_non_editable_install(tmp_path):
    """`pip install .` (not editable) into a fresh target: the MJCF is shipped in the wheel and loads."""
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target), str(REPO)],
                   check=True, capture_output=True, env={**os.environ, "PIP_DISABLE_PIP_VERSION_CHECK": "1"})
    code = ("import acrobot_mj, acrobot_mj.arm.model as m; from acrobot_mj import PAPER;"
            "p = m.packaged_model_path(); assert 'site' in str(p), p;"
            "assert m.params_of(m.load()) == PAPER; print(p)")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, cwd=tmp_path,
                         env={**os.environ, "PYTHONPATH": str(target)})
    assert Path(out.stdout.strip()).is_file()
