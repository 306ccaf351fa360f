"""The physical parameters of the vertical Acrobot: the one source of truth for (21) and g.

Both the MJCF model (:mod:`acrobot_mj.arm.model`) and the analytic model (:mod:`acrobot_mj.arm.paper_model`) are built
from an :class:`AcrobotParams`; ``tests/test_model.py`` proves that the file shipped in ``models/`` encodes
exactly :data:`PAPER`.

Which values are "the paper's": (21) prints ``J1 = 0.083 kg m^2`` and gives no g. The gain (25) is reproduced
to every printed digit only with ``J1 = 0.0833`` and ``g = 9.8`` (the printed 0.083 is 0.0833 rounded); with the
printed 0.083 the gain differs by up to 0.25 (see ``docs/paper-errata.md``, E5). :data:`PAPER` therefore uses
0.0833 and 9.8; :data:`PAPER_PRINTED` holds the values exactly as printed.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass

from acrobot_mj.errors import ParameterError

__all__ = ["AcrobotParams", "PAPER", "PAPER_PRINTED", "INITIAL_STATE"]

_FIELDS_DOC = {
    "m1": ("mass of link 1 (passive)", "kg"),
    "m2": ("mass of link 2 (active)", "kg"),
    "L1": ("length of link 1", "m"),
    "L2": ("length of link 2", "m"),
    "l1": ("distance from the shoulder to the centre of mass of link 1", "m"),
    "l2": ("distance from the elbow to the centre of mass of link 2", "m"),
    "J1": ("moment of inertia of link 1 about its centre of mass (hinge axis)", "kg m^2"),
    "J2": ("moment of inertia of link 2 about its centre of mass (hinge axis)", "kg m^2"),
    "g": ("acceleration of gravity", "m/s^2"),
}
#: every field must lie in [MIN_VALUE, MAX_VALUE] in its SI unit: the arms this package models. Within it the
#: mass matrix N(q) keeps J2 / (J2 + m2 l2^2) >= 1e-12 of its scale, so no arm divides by zero or overflows
#: (tests/test_params.py); outside it some do (m2 = 1e300 overflows, J2 = 1e-6 with m2 = l2 = 1e6 is singular
#: to rounding), and g = 1e-300 leaves no usable dynamics.
MIN_VALUE, MAX_VALUE = 1e-3, 1e3


@dataclass(frozen=True, slots=True)
class AcrobotParams:
    """Masses, lengths, inertias of the two links and gravity, as in Table 1 and (21) of the paper.

    Attributes:
      m1, m2: link masses [kg], > 0.
      L1, L2: link lengths [m], > 0.
      l1, l2: joint-to-centre-of-mass distances [m], in (0, L_j].
      J1, J2: moments of inertia about the centre of mass, around the hinge axis [kg m^2], > 0.
      g: acceleration of gravity [m/s^2], > 0 (acting downwards; q = 0 is upright).

    Every field is a real number (Python or numpy scalar, stored as float) in [:data:`MIN_VALUE`,
    :data:`MAX_VALUE`] of its unit.

    The object is immutable and validated on construction; derive variants with :meth:`replace`, e.g.
    ``PAPER.replace(m2=1.1 * PAPER.m2)``.
    """

    m1: float = 1.0
    m2: float = 1.0
    L1: float = 1.0
    L2: float = 2.0
    l1: float = 0.5
    l2: float = 1.0
    J1: float = 0.0833
    J2: float = 0.33
    g: float = 9.8

    def __post_init__(self) -> None:
        for name in _FIELDS_DOC:
            value = getattr(self, name)
            meaning, unit = _FIELDS_DOC[name]
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ParameterError(f"{name} must be a real number [{unit}], got {value!r}")
            value = float(value)
            object.__setattr__(self, name, value)
            if not math.isfinite(value) or value <= 0.0:
                raise ParameterError(f"{name} ({meaning}) must be finite and > 0 {unit}, got {value!r}")
            if not MIN_VALUE <= value <= MAX_VALUE:
                raise ParameterError(f"{name} ({meaning}) must lie in [{MIN_VALUE:g}, {MAX_VALUE:g}] {unit}, the range"
                                     f" of arms this package models, got {value!r}")
        for j in (1, 2):
            lc, length = getattr(self, f"l{j}"), getattr(self, f"L{j}")
            if lc > length:
                raise ParameterError(
                    f"l{j} (centre of mass of link {j}) must lie on the link, in (0, L{j}] = (0, {length:g}] m,"
                    f" got {lc!r}"
                )

    def replace(self, **changes: float) -> "AcrobotParams":
        """A validated copy with some fields changed (unknown field names are refused)."""
        unknown = sorted(set(changes) - set(_FIELDS_DOC))
        if unknown:
            raise ParameterError(f"unknown parameter(s) {unknown}; allowed: {list(_FIELDS_DOC)}")
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        """The fields as a plain dict (JSON-friendly)."""
        return {name: getattr(self, name) for name in _FIELDS_DOC}

    @staticmethod
    def describe() -> dict[str, tuple[str, str]]:
        """Field name -> (meaning, unit)."""
        return dict(_FIELDS_DOC)


#: The paper's Acrobot (21) with J1 = 0.0833 and g = 9.8: the values that reproduce the gain (25) exactly.
PAPER = AcrobotParams()

#: (21) exactly as printed (J1 = 0.083), with g = 9.8.
PAPER_PRINTED = AcrobotParams(J1=0.083)

#: (22): the paper's initial state, both links hanging down at rest (q1, q2, q1dot, q2dot) [rad, rad/s].
INITIAL_STATE = (math.pi, 0.0, 0.0, 0.0)
