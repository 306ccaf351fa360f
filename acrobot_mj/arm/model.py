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
from acrobot_mj.arm.mjcf import INTEGRATORS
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
    "load_arm",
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

def _joint_values(damping, frictionloss) -> tuple:
    d = np.asarray(damping, dtype=float)
    f = np.asarray(frictionloss, dtype=float)
    if d.shape != (2,) or not np.all(np.isfinite(d)) or np.any(d < 0):
        raise ParameterError(f"damping must be 2 finite numbers >= 0 N m s/rad (shoulder, elbow), got {damping!r}")
    if f.shape != (2,) or not np.all(np.isfinite(f)) or np.any(f < 0):
        raise ParameterError(f"frictionloss must be 2 finite numbers >= 0 N m (shoulder, elbow), got {frictionloss!r}")
    return [float(x) for x in d], [float(x) for x in f]


def mjcf(params: AcrobotParams = PAPER, *, timestep: float = 1e-3, integrator: str = "RK4",
         damping=(0.0, 0.0), frictionloss=(0.0, 0.0)) -> str:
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


def simulated_arm(params: AcrobotParams = PAPER, *, damping=(0.0, 0.0), frictionloss=(0.0, 0.0),
                  name: str = ARM_NAME) -> Arm:
    """The :class:`~acrobot_mj.arm.description.Arm` that :func:`mjcf` builds: the two links of ``params`` with
    the joints' viscous damping [N m s/rad] and Coulomb friction [N m] (shoulder, elbow)."""
    d, f = _joint_values(damping, frictionloss)
    arm = Arm.from_params(params, name=name)
    return arm.replace(links=tuple(dataclasses.replace(link, damping=d[j], friction=f[j])
                                   for j, link in enumerate(arm.links)))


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


def load(
    params: AcrobotParams | None = None, *, timestep: float = 1e-3, integrator: str = "RK4",
    damping=(0.0, 0.0), frictionloss=(0.0, 0.0),
) -> mujoco.MjModel:
    """Compile the Acrobot model.

    With ``params=None`` and every option at its default, the shipped file is loaded; otherwise the MJCF is
    generated by :func:`mjcf` for ``params`` (default :data:`~acrobot_mj.arm.params.PAPER`) and the options. Safe
    while a control callback is installed, also inside ``simulate.installed`` and in threads (see the module doc).
    """
    plain = not np.any(damping) and not np.any(frictionloss)
    if params is None and timestep == 1e-3 and integrator == "RK4" and plain:
        with _compilable():
            return mujoco.MjModel.from_xml_path(str(packaged_model_path()))
    xml = mjcf(PAPER if params is None else params, timestep=timestep, integrator=integrator, damping=damping,
               frictionloss=frictionloss)
    try:
        with _compilable():
            return mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:  # MuJoCo's compiler refuses what it cannot simulate, e.g. an inertia below mjMINVAL
        first = str(exc).splitlines()[0]
        raise ParameterError(f"MuJoCo cannot compile the arm with {params}: {first}") from None


def load_arm(arm: Arm, *, timestep: float = 1e-3, integrator: str = "RK4") -> mujoco.MjModel:
    """Compile :func:`acrobot_mj.arm.mjcf.mjcf` of any ``arm`` (its joints' damping and friction included), safe
    while a control callback is installed, like :func:`load`; MuJoCo's refusal becomes a ParameterError."""
    xml = arm_mjcf(arm, timestep=timestep, integrator=integrator)
    try:
        with _compilable():
            return mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise ParameterError(f"MuJoCo cannot compile the arm {arm.name!r}: {str(exc).splitlines()[0]}") from None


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
    """Named access to one compiled model's joints, actuator, site and cameras.

    Build once per model (``Handles.of(model)``) and use its index arrays in hot loops, e.g.
    ``d.qpos[h.qpos]`` is ``(q1, q2)``.
    """

    qpos: np.ndarray  #: qpos addresses of (shoulder, elbow)
    dof: np.ndarray  #: dof addresses of (shoulder, elbow)
    actuator: int  #: id of the elbow motor
    tip: int  #: site id of the tip
    cameras: dict  #: camera name -> id

    @classmethod
    def of(cls, model: mujoco.MjModel) -> "Handles":
        jnts = [model.joint(name) for name in (SHOULDER, ELBOW)]
        return cls(
            qpos=np.array([int(j.qposadr[0]) for j in jnts]),
            dof=np.array([int(j.dofadr[0]) for j in jnts]),
            actuator=int(model.actuator(ACTUATOR).id),
            tip=int(model.site(TIP).id),
            cameras={name: int(model.camera(name).id) for name in CAMERAS},
        )

    def state(self, data: mujoco.MjData) -> np.ndarray:
        """The paper's state ``z = (q1, q2, q1dot, q2dot)`` [rad, rad/s] of ``data``."""
        return np.concatenate([data.qpos[self.qpos], data.qvel[self.dof]])

    def set_state(self, model: mujoco.MjModel, data: mujoco.MjData, z, *, time: float = 0.0) -> None:
        """Set ``qpos, qvel`` from ``z`` and the time [s], and run ``mj_forward``."""
        z = np.asarray(z, dtype=float)
        if z.shape != (4,) or not np.all(np.isfinite(z)):
            raise ParameterError(f"state must be 4 finite numbers (q1, q2, q1dot, q2dot), got {z!r}")
        data.qpos[self.qpos] = z[:2]
        data.qvel[self.dof] = z[2:]
        data.time = time
        mujoco.mj_forward(model, data)

    def mass_matrix(self, model: mujoco.MjModel, data: mujoco.MjData, out: np.ndarray | None = None) -> np.ndarray:
        """MuJoCo's joint-space inertia matrix (``mj_fullM``) for (shoulder, elbow), shape (2, 2) [kg m^2]."""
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
