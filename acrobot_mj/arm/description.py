"""The description of a planar arm of n >= 2 links in the vertical plane: :class:`Arm`, :class:`Link`.

An arm is a serial chain of rigid links turning about parallel horizontal hinges, link 1 hinged to the world.
Each :class:`Link` carries the joint at its base. Conventions (the Acrobot's, :mod:`acrobot_mj.arm.paper_model`):
``q_i`` [rad] is joint i's angle of link i relative to link i - 1 (link 1: from the upward vertical), and
``q = 0`` has every link pointing straight up.

The same arm loads from a TOML file (:func:`load_toml`, format in ``docs/arm-format.md``); a bad file is refused
with a :class:`~acrobot_mj.errors.ParameterError` whose one-line message names the file, the link and the field.
:meth:`Arm.from_params` and :meth:`Arm.to_params` convert from and to the two-link
:class:`~acrobot_mj.arm.params.AcrobotParams`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
from dataclasses import dataclass
from pathlib import Path

import tomllib

from acrobot_mj.errors import ParameterError
from acrobot_mj.arm.params import MAX_VALUE, MIN_VALUE, AcrobotParams

__all__ = ["PASSIVE", "ACTIVE", "JOINT_KINDS", "Link", "Arm", "load_toml", "loads_toml", "to_toml"]

PASSIVE = "passive"  #: an unactuated hinge
ACTIVE = "active"  #: a hinge driven by a torque motor
JOINT_KINDS = (PASSIVE, ACTIVE)

#: Link fields: name -> (meaning, unit); the first five are required in a TOML file.
LINK_FIELDS = {
    "mass": ("mass", "kg"),
    "length": ("length from this link's joint to the next joint", "m"),
    "com": ("distance from this link's joint to its centre of mass", "m"),
    "inertia": ("moment of inertia about the centre of mass (hinge axis)", "kg m^2"),
    "joint": ("the joint at this link's base, 'passive' or 'active'", ""),
    "damping": ("viscous damping of the joint", "N m s/rad"),
    "friction": ("Coulomb friction of the joint", "N m"),
    "torque_limit": ("largest torque magnitude of an active joint's motor", "N m"),
}
REQUIRED_LINK_FIELDS = ("mass", "length", "com", "inertia", "joint")
ARM_FIELDS = ("name", "gravity", "links")
#: every mass, length, inertia and gravity lies in [MIN_VALUE, MAX_VALUE] of its SI unit, and every damping,
#: friction and torque limit is at most MAX_VALUE: the range of :class:`AcrobotParams`, the arms this package
#: models. Within it no quantity of the model (mass matrix, gravity torques, energies) overflows or falls below
#: what MuJoCo resolves; the mass matrix can still be ill-conditioned (``acrobot-mj check`` reports it).


def _real(field: str, value, unit: str) -> float:
    """``value`` as a finite float (Python or numpy real scalar), else a ParameterError naming ``field``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(f"{field} must be a number [{unit}], got {value!r}")
    try:
        x = float(value)
    except OverflowError:  # an integer beyond the float range
        x = math.inf
    if not math.isfinite(x):
        raise ParameterError(f"{field} must be a finite number [{unit}], got {x!r}")
    return x


def _in_range(field: str, x: float, unit: str, *, lowest: float) -> float:
    """``x`` if it lies in [lowest, MAX_VALUE] (``(0, MAX_VALUE]`` for lowest None), else a ParameterError."""
    if (x > 0 if lowest is None else x >= lowest) and x <= MAX_VALUE:
        return x
    span = f"(0, {MAX_VALUE:g}]" if lowest is None else f"[{lowest:g}, {MAX_VALUE:g}]"
    raise ParameterError(f"{field} must lie in {span} {unit}, the range of arms this package models, got {x!r}")


@dataclass(frozen=True, slots=True)
class Link:
    """One rigid link and the hinge at its base.

    Attributes:
      mass: [kg], > 0.
      length: joint-to-next-joint distance [m], > 0.
      com: joint-to-centre-of-mass distance along the link [m], in [0, length].
      inertia: moment of inertia about the centre of mass, around the hinge axis [kg m^2], > 0.
      joint: ``"passive"`` or ``"active"`` (a torque motor).
      damping: viscous joint damping [N m s/rad], >= 0.
      friction: Coulomb joint friction [N m], >= 0 (simulated by MuJoCo only; not in the analytic model).
      torque_limit: for an active joint, the motor's largest |torque| [N m], > 0, or None for unlimited.
    """

    mass: float
    length: float
    com: float
    inertia: float
    joint: str
    damping: float = 0.0
    friction: float = 0.0
    torque_limit: float | None = None

    def __post_init__(self) -> None:
        for name in ("mass", "length", "inertia"):
            x = _real(name, getattr(self, name), LINK_FIELDS[name][1])
            if x <= 0:
                raise ParameterError(f"{name} must be > 0 [{LINK_FIELDS[name][1]}], got {getattr(self, name)!r}")
            object.__setattr__(self, name, _in_range(name, x, LINK_FIELDS[name][1], lowest=MIN_VALUE))
        for name in ("damping", "friction"):
            x = _real(name, getattr(self, name), LINK_FIELDS[name][1])
            if x < 0:
                raise ParameterError(f"{name} must be >= 0 [{LINK_FIELDS[name][1]}], got {getattr(self, name)!r}")
            object.__setattr__(self, name, _in_range(name, x, LINK_FIELDS[name][1], lowest=0))
        com = _real("com", self.com, "m")
        if not 0.0 <= com <= self.length:
            raise ParameterError(f"com must lie on the link, in [0, length] = [0, {self.length!r}] m, got {self.com!r}")
        object.__setattr__(self, "com", com)
        if not isinstance(self.joint, str) or self.joint not in JOINT_KINDS:
            raise ParameterError(f"joint must be 'passive' or 'active', got {self.joint!r}")
        if self.torque_limit is not None:
            if self.joint == PASSIVE:
                raise ParameterError("torque_limit is for active joints only; this joint is passive")
            limit = _real("torque_limit", self.torque_limit, "N m")
            if limit <= 0:
                raise ParameterError(f"torque_limit must be > 0 [N m], got {self.torque_limit!r}")
            object.__setattr__(self, "torque_limit", _in_range("torque_limit", limit, "N m", lowest=None))

    @property
    def active(self) -> bool:
        return self.joint == ACTIVE

    def as_dict(self) -> dict:
        """The fields as a plain dict, optional ones only where set (the TOML table of this link)."""
        d = {name: getattr(self, name) for name in REQUIRED_LINK_FIELDS}
        d.update({name: getattr(self, name) for name in ("damping", "friction") if getattr(self, name)})
        if self.torque_limit is not None:
            d["torque_limit"] = self.torque_limit
        return d


@dataclass(frozen=True, slots=True)
class Arm:
    """A validated, immutable planar arm: links from the base outwards, gravity, a name.

    Attributes:
      links: tuple of at least two :class:`Link`; at least one joint passive and one active.
      gravity: acceleration of gravity [m/s^2], > 0, acting downwards (-z in MuJoCo).
      name: a human-readable description.

    Derived: :attr:`n` links, :attr:`joints` (kinds), :attr:`active` and :attr:`passive` (0-based joint indices,
    ascending; the actuator order, so ``tau[k]`` is the torque of joint ``active[k]``).
    """

    links: tuple
    gravity: float = 9.8
    name: str = "arm"

    def __post_init__(self) -> None:
        if isinstance(self.links, (str, bytes)) or not hasattr(self.links, "__iter__"):
            raise ParameterError(f"links must be a sequence of Link, got {self.links!r}")
        links = tuple(self.links)
        for i, link in enumerate(links, 1):
            if not isinstance(link, Link):
                raise ParameterError(f"link {i}: must be a Link, got {type(link).__name__}")
        object.__setattr__(self, "links", links)
        g = _real("gravity", self.gravity, "m/s^2")
        if g <= 0:
            raise ParameterError(f"gravity must be > 0 [m/s^2], got {self.gravity!r}")
        object.__setattr__(self, "gravity", _in_range("gravity", g, "m/s^2", lowest=MIN_VALUE))
        if not isinstance(self.name, str):
            raise ParameterError(f"name must be a string, got {self.name!r}")
        if len(links) < 2:
            raise ParameterError(f"links: an arm needs at least 2 links, got {len(links)}")
        if not any(link.joint == ACTIVE for link in links):
            raise ParameterError("links: no active joint; at least one joint must be 'active'")
        if not any(link.joint == PASSIVE for link in links):
            raise ParameterError("links: no passive joint; at least one joint must be 'passive' (else it is not"
                                 " underactuated)")

    @property
    def n(self) -> int:
        """Number of links (= joints = degrees of freedom)."""
        return len(self.links)

    @property
    def joints(self) -> tuple:
        """The joint kinds, ``"passive"`` or ``"active"``, from the base outwards."""
        return tuple(link.joint for link in self.links)

    @property
    def active(self) -> tuple:
        """0-based indices of the active joints, ascending (the actuator and ``tau`` order)."""
        return tuple(i for i, link in enumerate(self.links) if link.active)

    @property
    def passive(self) -> tuple:
        """0-based indices of the passive joints, ascending."""
        return tuple(i for i, link in enumerate(self.links) if not link.active)

    @property
    def lossless(self) -> bool:
        """Whether no link sets damping, friction or a torque limit (what :class:`AcrobotParams` cannot hold)."""
        return not any(link.damping or link.friction or link.torque_limit is not None for link in self.links)

    @property
    def reach(self) -> float:
        """Sum of the link lengths [m]: the distance of the tip from the base when the arm is straight."""
        return math.fsum(link.length for link in self.links)

    def replace(self, **changes) -> "Arm":
        """A validated copy with some of ``links``, ``gravity``, ``name`` changed."""
        unknown = sorted(set(changes) - set(ARM_FIELDS))
        if unknown:
            raise ParameterError(f"unknown arm field(s) {unknown}; allowed: {list(ARM_FIELDS)}")
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        """``{"name", "gravity", "links": [link dicts]}``: the content of the arm's TOML file (JSON-friendly)."""
        return {"name": self.name, "gravity": self.gravity, "links": [link.as_dict() for link in self.links]}

    @classmethod
    def from_dict(cls, data) -> "Arm":
        """The arm of a dict in the TOML file's layout; a bad entry raises ParameterError naming link and field."""
        if not isinstance(data, dict):
            raise ParameterError(f"an arm must be a table with keys {list(ARM_FIELDS)}, got {type(data).__name__}")
        unknown = [k for k in data if k not in ARM_FIELDS]
        if unknown:
            raise ParameterError(f"unknown key {unknown[0]!r} (allowed: {', '.join(ARM_FIELDS)})")
        for key in ARM_FIELDS:
            if key not in data:
                raise ParameterError(f"missing {key!r}")
        raw = data["links"]
        if not isinstance(raw, list) or not all(isinstance(x, dict) for x in raw):
            raise ParameterError("links must be an array of tables ([[links]] sections)")
        links = []
        for i, entry in enumerate(raw, 1):
            unknown = [k for k in entry if k not in LINK_FIELDS]
            if unknown:
                raise ParameterError(f"link {i}: unknown key {unknown[0]!r} (allowed: {', '.join(LINK_FIELDS)})")
            missing = [k for k in REQUIRED_LINK_FIELDS if k not in entry]
            if missing:
                raise ParameterError(f"link {i}: missing {missing[0]!r} ({LINK_FIELDS[missing[0]][0]})")
            try:
                links.append(Link(**entry))
            except ParameterError as exc:
                raise ParameterError(f"link {i}: {exc}") from None
        return cls(links=tuple(links), gravity=data["gravity"], name=data["name"])

    @classmethod
    def from_params(cls, params: AcrobotParams, *, joints=(PASSIVE, ACTIVE), name: str = "two-link arm") -> "Arm":
        """The two-link arm of :class:`AcrobotParams` (link j: m_j, L_j, l_j, J_j; gravity g).

        ``joints`` defaults to the Acrobot's (passive shoulder, active elbow); ``("active", "passive")`` is the
        Pendubot.
        """
        if not isinstance(params, AcrobotParams):
            raise ParameterError(f"params must be an AcrobotParams, got {type(params).__name__}")
        p = params
        if isinstance(joints, str) or len(tuple(joints)) != 2:
            raise ParameterError(f"joints must be 2 joint kinds (shoulder, elbow), got {joints!r}")
        j1, j2 = joints
        links = (Link(mass=p.m1, length=p.L1, com=p.l1, inertia=p.J1, joint=j1),
                 Link(mass=p.m2, length=p.L2, com=p.l2, inertia=p.J2, joint=j2))
        return cls(links=links, gravity=p.g, name=name)

    def to_params(self, *, inertial_only: bool = False) -> AcrobotParams:
        """The :class:`AcrobotParams` of a two-link Acrobot (passive shoulder, active elbow, no damping, friction
        or torque limit: AcrobotParams has none); any other arm raises ParameterError. With ``inertial_only`` the
        links' damping, friction and torque limit are left out instead of refused (masses, lengths, inertias)."""
        if self.joints != (PASSIVE, ACTIVE):
            raise ParameterError(f"only a two-link arm with joints (passive, active) is an Acrobot; this arm has"
                                 f" joints {self.joints}")
        if not (self.lossless or inertial_only):
            raise ParameterError("AcrobotParams has no damping, friction or torque limit; this arm sets one")
        a, b = self.links
        try:
            return AcrobotParams(m1=a.mass, m2=b.mass, L1=a.length, L2=b.length, l1=a.com, l2=b.com,
                                 J1=a.inertia, J2=b.inertia, g=self.gravity)
        except ParameterError as exc:  # e.g. com = 0, allowed for an Arm, not for AcrobotParams
            raise ParameterError(f"this arm is not a valid AcrobotParams: {exc}") from None


# --- TOML -------------------------------------------------------------------------------------------------


def loads_toml(text: str, *, source: str = "<string>") -> Arm:
    """The arm of TOML text; errors are ParameterError("``source``: ...") on one line."""
    if text.startswith("\ufeff"):
        raise ParameterError(f"{source}: not valid TOML: the file starts with a UTF-8 byte-order mark (BOM), which"
                             " TOML does not allow; save it as UTF-8 without BOM")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{source}: not valid TOML: {str(exc).splitlines()[0]}") from None
    try:
        return Arm.from_dict(data)
    except ParameterError as exc:
        raise ParameterError(f"{source}: {exc}") from None


def load_toml(path) -> Arm:
    """The arm of the TOML file ``path`` (format: ``docs/arm-format.md``).

    Raises:
      ParameterError: one line naming the file, and the link and field where one is at fault, e.g.
        ``arm.toml: link 2: mass must be > 0 [kg], got -1``; also for a missing or unreadable file and for
        TOML syntax errors.
    """
    source = str(path)
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise ParameterError(f"{source}: no such file") from None
    except IsADirectoryError:
        raise ParameterError(f"{source}: is a directory, not a TOML file") from None
    except OSError as exc:
        raise ParameterError(f"{source}: cannot read: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ParameterError(f"{source}: not valid TOML: the file is not UTF-8 text") from None
    return loads_toml(text, source=source)


def _toml_value(x) -> str:
    if isinstance(x, str):
        return json.dumps(x, ensure_ascii=False)  # a TOML basic string: JSON's escapes are TOML's
    return repr(float(x))


def to_toml(arm: Arm) -> str:
    """The TOML text of ``arm``; :func:`loads_toml` of it gives back an equal arm."""
    d = arm.as_dict()
    lines = [f"name = {_toml_value(d['name'])}", f"gravity = {_toml_value(d['gravity'])}  # m/s^2"]
    for i, link in enumerate(d["links"], 1):
        lines += ["", f"[[links]]  # link {i}"]
        lines += [f"{key} = {_toml_value(value)}" for key, value in link.items()]
    return "\n".join(lines) + "\n"
