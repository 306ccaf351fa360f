"""The MJCF model of the vertical Acrobot, built from :class:`~acrobot_mj.arm.params.AcrobotParams`.

The text comes from the package's one generator, :func:`acrobot_mj.arm.mjcf.mjcf`, of the two-link arm of the
parameters. The canonical file ``models/acrobot.xml`` is :func:`mjcf` of :data:`~acrobot_mj.arm.params.PAPER` (a
test proves it); build the model for any other parameters from Python with ``load(PAPER.replace(m2=1.1))``.

Conventions: the shoulder is at the world origin, the arm moves in the x-z plane, both hinges turn about the
world y axis, and with ``qpos = 0`` both links point straight up (+z); ``qpos`` is the paper's ``q`` and
``qvel`` its ``qdot``. Link inertias are explicit ``<inertial>`` elements (geoms are for looks only, they carry
no mass and no contacts). By default there is no damping, friction, armature, joint limit, control limit or contact.

Every element is named; code outside this module uses the names through :class:`Handles`, never indices.

Compiling and MuJoCo's control callback: the compiler runs the pipeline, ``mjcb_control`` included, on an
internal ``mjData`` that has no Python object, so while any *Python* callable is installed as the callback
every compile fails ("Python exception raised"; google-deepmind/mujoco#1014). :func:`load` therefore compiles
with a C-ABI stand-in installed for a Python callback: it serves the MjData bound by
:func:`acrobot_mj.sim.runner.installed` (in every thread) and skips all others, the compiler's included. Limit: a
*foreign* Python callback is not called for its own MjData during that compile (about a millisecond), which
matters only for a simulation stepping in another thread at that moment.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import importlib.resources
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import mujoco
import numpy as np

from acrobot_mj.errors import ParameterError
from acrobot_mj.arm.description import Arm
from acrobot_mj.arm.mjcf import INTEGRATORS, joint_name, names
from acrobot_mj.arm.mjcf import mjcf as arm_mjcf
from acrobot_mj.arm.params import PAPER, AcrobotParams

__all__ = [
    "SHOULDER",
    "ELBOW",
    "ACTUATOR",
    "LINK1",
    "LINK2",
    "TIP",
    "CAMERAS",
    "INTEGRATORS",
    "mjcf",
    "simulated_arm",
    "packaged_model_path",
    "load",
    "skip_unused_stages",
    "with_losses",
    "params_of",
    "Handles",
]

SHOULDER = "shoulder"  #: passive hinge between the world and link 1
ELBOW = "elbow"  #: actuated hinge between link 1 and link 2
ACTUATOR = "elbow_motor"  #: torque motor on the elbow, ctrl = tau [N m]
LINK1 = "link1"
LINK2 = "link2"
TIP = "tip"  #: site at the free end of link 2
CAMERAS = ("side", "side_close")  #: fixed side cameras; "side" frames the whole 3 m arm in every pose
ARM_NAME = "The vertical Acrobot of AcrobotParams"  #: the arm's name in the leading comment of :func:`mjcf`

def _joint_values(name: str, values, n: int, unit: str) -> list | None:
    """``values`` (n numbers >= 0 [unit], one per joint from the base) as floats; None stays None."""
    if values is None:
        return None
    v = np.asarray(values, dtype=float)
    if v.shape != (n,) or not np.all(np.isfinite(v)) or np.any(v < 0):
        joints = "shoulder, elbow" if n == 2 else "one per joint, from the base"
        raise ParameterError(f"{name} must be {n} finite numbers >= 0 {unit} ({joints}), got {values!r}")
    return [float(x) for x in v]


def with_losses(arm: Arm, *, damping=None, frictionloss=None) -> Arm:
    """``arm`` with its joints' viscous damping [N m s/rad] and Coulomb friction [N m] (n values each, from the
    base) replaced; None keeps the arm's own."""
    d = _joint_values("damping", damping, arm.n, "N m s/rad")
    f = _joint_values("frictionloss", frictionloss, arm.n, "N m")
    if d is None and f is None:
        return arm
    return arm.replace(links=tuple(dataclasses.replace(link, damping=link.damping if d is None else d[j],
                                                       friction=link.friction if f is None else f[j])
                                   for j, link in enumerate(arm.links)))


def mjcf(params: AcrobotParams = PAPER, *, timestep: float = 1e-3, integrator: str = "RK4",
         damping=None, frictionloss=None) -> str:
    """The MJCF text of the Acrobot for ``params``: :func:`acrobot_mj.arm.mjcf.mjcf` of
    :meth:`Arm.from_params <acrobot_mj.arm.description.Arm.from_params>` with the joints' damping and friction,
    and the cameras fixed where they frame the paper's 3 m arm (also for a longer variant).

    Args:
      params: the physical parameters (masses [kg], lengths [m], inertias [kg m^2], g [m/s^2]).
      timestep: physics timestep [s], > 0.
      integrator: one of :data:`INTEGRATORS` ("RK4" by default, as in the paper's high-precision solve).
      damping: viscous joint damping (shoulder, elbow) [N m s/rad], >= 0; 0 in the paper's arm. For robustness
        studies of the *simulated* arm only: the analytic model (1)-(8) has none.
      frictionloss: Coulomb (dry) joint friction (shoulder, elbow) [N m], >= 0; 0 in the paper's arm.
    """
    return arm_mjcf(simulated_arm(params, damping=damping, frictionloss=frictionloss), timestep=timestep,
                    integrator=integrator, fixed_cameras=True)


def simulated_arm(params: AcrobotParams = PAPER, *, damping=None, frictionloss=None,
                  name: str = ARM_NAME) -> Arm:
    """The :class:`~acrobot_mj.arm.description.Arm` that :func:`mjcf` builds: the two links of ``params`` with
    the joints' viscous damping [N m s/rad] and Coulomb friction [N m] (shoulder, elbow)."""
    return with_losses(Arm.from_params(params, name=name), damping=damping, frictionloss=frictionloss)


def packaged_model_path() -> Path:
    """Path of the shipped ``acrobot.xml`` (found through importlib.resources, also after a wheel install)."""
    return Path(str(importlib.resources.files("acrobot_mj.models").joinpath("acrobot.xml")))


#: Held while MuJoCo's process-global control callback is changed (by :func:`load` and ``simulate.installed``).
CALLBACK_LOCK = threading.RLock()
#: MjData address -> zero-argument callable that serves its control callback while a model compiles (filled by
#: ``simulate.installed``; the callable must not raise).
served_while_compiling: dict = {}

_CONTROL = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)


class CCallback(_CONTROL):
    """A C-ABI control callback ``f(model_address, data_address)`` for ``mujoco.set_mjcb_control``.

    A thread that entered MuJoCo's Python trampoline just before a Python callback was replaced by this one
    calls it with the Python objects instead: ``python(model, data)`` (an attribute) then runs.
    """

    _flags_, _argtypes_, _restype_ = _CONTROL._flags_, _CONTROL._argtypes_, _CONTROL._restype_

    def __call__(self, model, data) -> None:
        self.python(model, data)


def _serve_while_compiling(model_address, data_address) -> None:
    serve = served_while_compiling.get(data_address)
    if serve is not None:
        serve()


_COMPILE_STAND_IN = CCallback(_serve_while_compiling)


@contextlib.contextmanager
def _compilable():
    """Replace a Python control callback by the C-ABI stand-in for the ``with`` block (see the module doc)."""
    with CALLBACK_LOCK:
        current = mujoco.get_mjcb_control()
        swap = current is not None and not isinstance(current, ctypes._CFuncPtr)
        if swap:
            _COMPILE_STAND_IN.python = current
            mujoco.set_mjcb_control(_COMPILE_STAND_IN)
        try:
            yield
        finally:
            if swap:
                mujoco.set_mjcb_control(current)


def load(arm: Arm | AcrobotParams | None = None, *, timestep: float = 1e-3, integrator: str = "RK4",
         damping=None, frictionloss=None) -> mujoco.MjModel:
    """Compile the MuJoCo model of an arm: the package's one loader.

    Args:
      arm: an :class:`~acrobot_mj.arm.description.Arm` (:func:`acrobot_mj.arm.mjcf.mjcf` of it), an
        :class:`~acrobot_mj.arm.params.AcrobotParams` (:func:`mjcf` of it: the two-link Acrobot, cameras fixed),
        or None: the shipped ``acrobot.xml`` (the paper's arm) when every option is at its default.
      timestep: physics timestep [s], > 0; integrator: one of :data:`INTEGRATORS`.
      damping, frictionloss: viscous [N m s/rad] and Coulomb [N m] friction of the n joints (from the base),
        replacing the arm's own; None keeps them.

    Safe while a control callback is installed, also inside ``simulate.installed`` and in threads (see the
    module doc); MuJoCo's refusal (e.g. an inertia below mjMINVAL) becomes a one-line ParameterError.
    """
    plain = damping is None and frictionloss is None
    if arm is None and timestep == 1e-3 and integrator == "RK4" and plain:
        with _compilable():
            return mujoco.MjModel.from_xml_path(str(packaged_model_path()))
    if arm is None or isinstance(arm, AcrobotParams):
        params = PAPER if arm is None else arm
        xml = arm_mjcf(with_losses(simulated_arm(params), damping=damping, frictionloss=frictionloss),
                       timestep=timestep, integrator=integrator, fixed_cameras=True)
        what = f"with {params}"
    elif isinstance(arm, Arm):
        xml = arm_mjcf(with_losses(arm, damping=damping, frictionloss=frictionloss), timestep=timestep,
                       integrator=integrator)
        what = repr(arm.name)
    else:
        raise ParameterError(f"arm must be an Arm or AcrobotParams, got {type(arm).__name__}")
    try:
        with _compilable():
            return mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:  # MuJoCo's compiler refuses what it cannot simulate, e.g. an inertia below mjMINVAL
        raise ParameterError(f"MuJoCo cannot compile the arm {what}: {str(exc).splitlines()[0]}") from None


def skip_unused_stages(model: mujoco.MjModel) -> mujoco.MjModel:
    """Turn off, in place, the stages of MuJoCo's step that cannot change this model's motion: the energy
    (``data.energy``, which the runs do not read) and, when the model has no source of constraints (contacts
    disabled, no joint or tendon limits, no friction loss, no equality), the constraint stage, whose solution is
    then ``qacc = qacc_smooth``. The states are the same bit for bit (tests/test_simulate.py); the step is about
    15 % faster on the two-link arm. Returns ``model``."""
    model.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_ENERGY)
    no_contact = bool(model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT) or not np.any(
        (model.geom_contype != 0) | (model.geom_conaffinity != 0))
    if (no_contact and model.neq == 0 and not np.any(model.jnt_limited) and not np.any(model.dof_frictionloss)
            and not np.any(model.tendon_limited) and not np.any(model.tendon_frictionloss)):
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    return model


def params_of(model: mujoco.MjModel) -> AcrobotParams:
    """Read the physical parameters back from a compiled model (the inverse of :func:`mjcf`)."""
    b1, b2 = model.body(LINK1), model.body(LINK2)
    tip = model.site(TIP)
    return AcrobotParams(
        m1=float(b1.mass[0]),
        m2=float(b2.mass[0]),
        L1=float(b2.pos[2]),
        L2=float(tip.pos[2]),
        l1=float(b1.ipos[2]),
        l2=float(b2.ipos[2]),
        J1=float(b1.inertia[1]),
        J2=float(b2.inertia[1]),
        g=float(-model.opt.gravity[2]),
    )


@dataclass(frozen=True)
class Handles:
    """Named access to one compiled model's joints, motors, tip site and cameras, for any arm.

    Build once per model (``Handles.of(model, arm)``) and use its index arrays in hot loops, e.g.
    ``d.qpos[h.qpos]`` is q (``(q1, q2)`` for the Acrobot).
    """

    qpos: np.ndarray  #: qpos addresses of the joints, from the base
    dof: np.ndarray  #: dof addresses of the joints, from the base
    actuators: np.ndarray  #: ids of the motors, in ``arm.active`` order (the Acrobot's: the elbow motor)
    tip: int  #: site id of the tip
    cameras: dict  #: camera name -> id

    @classmethod
    def of(cls, model: mujoco.MjModel, arm: Arm | None = None) -> "Handles":
        """The handles of ``model``, compiled from ``arm`` (the names of :func:`acrobot_mj.arm.mjcf.names`);
        without ``arm``, the model's joints of those names (shoulder, elbow, joint3, ... as far as they go) and the
        motors of the ones that have one."""
        if arm is None:
            joints = []
            while len(joints) < model.njnt and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT,
                                                                   joint_name(len(joints))) >= 0:
                joints.append(joint_name(len(joints)))
            motors = [f"{j}_motor" for j in joints
                      if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{j}_motor") >= 0]
        else:
            nm = names(arm)
            joints, motors = nm.joints, nm.motors
        jnts = [model.joint(j) for j in joints]
        motors = [int(model.actuator(m).id) for m in motors]
        return cls(qpos=np.array([int(j.qposadr[0]) for j in jnts]), dof=np.array([int(j.dofadr[0]) for j in jnts]),
                   actuators=np.array(motors, dtype=int), tip=int(model.site(TIP).id),
                   cameras={name: int(model.camera(name).id) for name in CAMERAS})

    def state(self, data: mujoco.MjData) -> np.ndarray:
        """``z = (q, qdot)`` [rad, rad/s] of ``data`` (the paper's ``(q1, q2, q1dot, q2dot)`` for the Acrobot)."""
        return np.concatenate([data.qpos[self.qpos], data.qvel[self.dof]])

    def set_state(self, model: mujoco.MjModel, data: mujoco.MjData, z, *, time: float = 0.0) -> None:
        """Set ``qpos, qvel`` from ``z`` (2n values) and the time [s], and run ``mj_forward``."""
        n = self.qpos.shape[0]
        z = np.asarray(z, dtype=float)
        if z.shape != (2 * n,) or not np.all(np.isfinite(z)):
            what = "q1, q2, q1dot, q2dot" if n == 2 else "q, qdot"
            raise ParameterError(f"state must be {2 * n} finite numbers ({what}), got {z!r}")
        data.qpos[self.qpos] = z[:n]
        data.qvel[self.dof] = z[n:]
        data.time = time
        mujoco.mj_forward(model, data)

    def mass_matrix(self, model: mujoco.MjModel, data: mujoco.MjData, out: np.ndarray | None = None) -> np.ndarray:
        """MuJoCo's joint-space inertia matrix (``mj_fullM``) of the joints, shape (n, n) [kg m^2]."""
        full = np.empty((model.nv, model.nv)) if out is None else out
        mujoco.mj_fullM(model, data, full)
        return full[np.ix_(self.dof, self.dof)]


@contextlib.contextmanager
def captured_mujoco_warnings() -> Iterator[list]:
    """Collect MuJoCo's warning messages instead of letting it print them and write MUJOCO_LOG.TXT.

    ``simulate`` puts them into its :class:`DivergenceError`, the checks into their report; the previous handler is
    restored on exit.
    """
    warning_messages.clear()
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(warning_messages.append)
    try:
        yield warning_messages
    finally:
        mujoco.set_mju_user_warning(previous)


warning_messages: list = []  # MuJoCo's messages during the current run (see captured_mujoco_warnings)
