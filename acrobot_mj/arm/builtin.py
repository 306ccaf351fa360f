"""The built-in arms, by name (:data:`ARMS`), and :func:`arm_from` (a built-in name or a TOML file).

* ``paper``: the paper's Acrobot (21), :data:`acrobot_mj.arm.params.PAPER` (J1 = 0.0833, g = 9.8);
* ``paper-printed``: (21) as printed, :data:`acrobot_mj.arm.params.PAPER_PRINTED` (J1 = 0.083);
* ``pendubot``: the paper's two links with the shoulder active and the elbow passive;
* ``double-pendulum-c1``: the double_pendulum project's design C.1 acrobot as their benchmarks simulate it (6 N m
  elbow), converted by :mod:`acrobot_mj.arm.double_pendulum`;
* ``three-link-passive-first``, ``three-link-passive-middle``, ``four-link-mixed``, ``three-link-passive-pair``
  (joints P-P-A), ``four-link-passive-middle-pair`` (A-P-P-A): the TOML files
  ``models/<name>.toml`` (shipped as ``acrobot_mj.models``, beside each arm's MJCF), whose comments give the
  source of their numbers (uniform rods: com = L/2, J = m L^2 / 12).
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path
from types import MappingProxyType

from acrobot_mj.errors import ParameterError
from acrobot_mj.arm.params import PAPER, PAPER_PRINTED
from .description import ACTIVE, PASSIVE, Arm, load_toml, loads_toml
from .double_pendulum import benchmark_arm

__all__ = ["ARMS", "DEFAULT", "arm_from", "builtin_toml_path"]

DEFAULT = "paper"  #: the arm used wherever none is chosen

_TOML_ARMS = ("three-link-passive-first", "three-link-passive-middle", "four-link-mixed", "three-link-passive-pair",
              "four-link-passive-middle-pair")


def builtin_toml_path(name: str) -> Path:
    """Path of the shipped TOML file of a built-in multi-link arm (found through importlib.resources)."""
    if name not in _TOML_ARMS:
        raise ParameterError(f"no shipped TOML file for {name!r}; shipped: {', '.join(_TOML_ARMS)}")
    return Path(str(importlib.resources.files("acrobot_mj.models").joinpath(f"{name}.toml")))


def _shipped(name: str) -> Arm:
    path = builtin_toml_path(name)
    return loads_toml(path.read_text(encoding="utf-8"), source=path.name)


#: Built-in arm name -> :class:`Arm` (read-only).
ARMS = MappingProxyType({
    "paper": Arm.from_params(PAPER, name="the paper's Acrobot (21), J1 = 0.0833, g = 9.8"),
    "paper-printed": Arm.from_params(PAPER_PRINTED, name="the paper's Acrobot (21) as printed, J1 = 0.083"),
    "pendubot": Arm.from_params(PAPER, joints=(ACTIVE, PASSIVE),
                                name="Pendubot: the paper's links (21), shoulder active, elbow passive"),
    "double-pendulum-c1": benchmark_arm(),
    **{name: _shipped(name) for name in _TOML_ARMS},
})


def arm_from(spec) -> Arm:
    """The arm named by ``spec``: an :class:`Arm` (returned as is), a built-in name of :data:`ARMS`, or the path
    of a ``.toml`` file (:func:`~acrobot_mj.arm.description.load_toml`).

    Raises:
      ParameterError: an unknown name (the message lists the built-in ones) or a bad file.
    """
    if isinstance(spec, Arm):
        return spec
    if isinstance(spec, str) and spec in ARMS:
        return ARMS[spec]
    if isinstance(spec, (str, Path)) and str(spec).endswith(".toml"):
        return load_toml(spec)
    raise ParameterError(f"arm must be a built-in name ({', '.join(ARMS)}) or a .toml file, got {spec!r}")
