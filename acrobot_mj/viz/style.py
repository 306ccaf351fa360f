"""One look for every figure and video: a colour per controller, kept the same wherever a controller appears.

Colours are sRGB triples in [0, 1] (matplotlib takes them as they are; the video overlay scales them by 255).
"""

from __future__ import annotations

import zlib

__all__ = ["CONTROLLER_COLORS", "controller_color", "REFERENCE_GREY", "FIGURE_FORMATS"]

#: The built-in controllers' colours (Okabe-Ito palette, readable by colour-blind readers), by spec and label.
CONTROLLER_COLORS: dict[str, tuple[float, float, float]] = {
    "paper": (0.000, 0.447, 0.698),        # blue
    "search-best": (0.835, 0.369, 0.000),  # vermillion
    "spong": (0.000, 0.620, 0.451),        # bluish green
    "robust": (0.800, 0.475, 0.655),       # reddish purple
    "robust2": (0.902, 0.624, 0.000),      # orange
}

#: Colours for any other controller, taken in order of first appearance.
_OTHERS: tuple[tuple[float, float, float], ...] = (
    (0.337, 0.706, 0.914),  # sky blue
    (0.941, 0.894, 0.259),  # yellow
    (0.35, 0.35, 0.35),     # dark grey
    (0.55, 0.34, 0.16),     # brown
)

#: Reference lines (planned trajectory, targets, limits).
REFERENCE_GREY = (0.45, 0.45, 0.45)

#: The file formats of every figure, the first the default (vector PDF and SVG for papers).
FIGURE_FORMATS = ("png", "pdf", "svg")


def controller_color(name: str, *, others: list[str] | None = None) -> tuple[float, float, float]:
    """The colour of controller ``name`` (a spec such as ``robust2:leave=3e4`` or a label).

    A built-in's variants (``spong:20``, ``robust2:...``) take the built-in's colour; any other name takes the
    next of a fixed cycle in the order of ``others`` (the list of every unknown name of the figure), so one
    figure never gives two controllers the same colour unless it shows more than four unknown ones.
    """
    base = name.split(":", 1)[0].strip()
    if base in CONTROLLER_COLORS:
        return CONTROLLER_COLORS[base]
    index = others.index(name) if others and name in others else zlib.crc32(name.encode())
    return _OTHERS[index % len(_OTHERS)]
