"""How the command line shows results to a person: numbers rounded to their meaningful digits with units,
aligned ``label: value`` lines, one-line summaries, and progress bars only on a terminal.

``--json`` output does not come here: it keeps every number at full precision (:func:`~acrobot_mj.cli._common.print_json`).
"""

from __future__ import annotations

import math
import sys
from typing import Iterable, Sequence


def number(x, sig: int = 4, *, group: bool = True) -> str:
    """``x`` with ``sig`` significant digits: ``281.9``, ``0.0833``, ``1.2e-09``; 1000 and more grouped by
    thousands (``152,000``) unless not ``group``; None as ``none``, a bool as ``True``/``False``, a non-finite
    value as ``inf``/``nan``."""
    if x is None:
        return "none"
    if isinstance(x, bool):
        return str(x)
    x = float(x)
    if not math.isfinite(x):
        return str(x)
    if x == 0:
        return "0"
    exponent = math.floor(math.log10(abs(x)))
    if exponent >= sig - 1 and exponent < 15:  # an integer part that holds every meaningful digit
        return f"{round(x, sig - 1 - exponent):{',' if group else ''}.0f}"
    if exponent < -3:
        return f"{x:.{sig - 1}e}"
    return f"{x:.{sig}g}"


def fixed(x, resolution: float) -> str:
    """``x`` to the decimals of ``resolution`` (e.g. a time on a 1 ms grid: 3 decimals, ``4.108``)."""
    if x is None:
        return "none"
    decimals = max(0, -math.floor(math.log10(resolution) + 1e-9))
    return f"{float(x):.{decimals}f}"


def quantity(x, unit: str = "", *, sig: int = 4, resolution: float | None = None) -> str:
    """A number with its unit: ``4.108 s``, ``281.9 N m``; None is ``none`` (no unit)."""
    if x is None:
        return "none"
    text = fixed(x, resolution) if resolution is not None else number(x, sig)
    return f"{text} {unit}" if unit else text


def vector(xs: Iterable, unit: str = "", *, sig: int = 3) -> str:
    """A vector with its unit: ``(0.1, -0.2) rad``, each entry to ``sig`` significant digits, not grouped by
    thousands (the commas separate the entries: ``(96900, 141000) N m``)."""
    text = "(" + ", ".join(number(x, sig, group=False) for x in xs) + ")"
    return f"{text} {unit}" if unit else text


def state(z: Sequence, *, sig: int = 3) -> str:
    """A state (q1..qn, q1dot..qndot): ``q = (0.1, -0.2) rad, qdot = (0, 0) rad/s``."""
    n = len(z) // 2
    return f"q = {vector(z[:n], 'rad', sig=sig)}, qdot = {vector(z[n:], 'rad/s', sig=sig)}"


def fields(rows: Iterable[tuple[str, str]], *, indent: int = 0) -> str:
    """``label: value`` lines, the labels right-aligned to the longest (one string, ending in a newline)."""
    rows = list(rows)
    width = max((len(label) for label, _ in rows), default=0) + indent
    return "".join(f"{label:>{width}s}: {value}\n" for label, value in rows)


def run_summary(summary: dict, *, timestep: float = 1e-3) -> list[tuple[str, str]]:
    """The ``(label, value)`` rows of a run's summary (``Summary.as_dict()`` of the two-link or any arm's run):
    the switch time to the timestep's digits, peak and final torque [N m], the final error [rad, rad/s]."""
    def torque(x, sig):  # one motor: a number; several: a vector
        if isinstance(x, (list, tuple)) and len(x) == 1:
            x = x[0]
        return vector(x, "N m", sig=sig) if isinstance(x, (list, tuple)) else quantity(x, "N m", sig=sig)

    return [("switched", str(summary["switched"])),
            ("switch time", quantity(summary["switch_time"], "s", resolution=timestep)),
            ("peak torque", torque(summary["peak_torque"], 4)),
            ("balanced", str(summary["balanced"])),
            ("final error", state(summary["final_error"], sig=2)),
            ("final torque", torque(summary["final_torque"], 2))]


def show_progress(args=None) -> bool:
    """Whether a command draws progress bars: only when standard error is a terminal (logs and pipes stay
    clean), and not for ``--json`` or ``--no-progress``."""
    if args is not None and (getattr(args, "json", False) or getattr(args, "no_progress", False)):
        return False
    stream = sys.stderr
    return bool(stream is not None and hasattr(stream, "isatty") and stream.isatty())
