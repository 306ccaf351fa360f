"""python-control's designs -- pole placement and LQR -- kept on disk.

Each result is stored under the SHA-256 of the design's name, its input arrays (dtype, shape, bytes) and the
versions of python-control, scipy and numpy, so a process that needs a gain an earlier process designed reads the
same float64 arrays back instead of importing python-control (about 2 s of a command's start). A result is only
ever what python-control returned for those inputs; errors are not stored.

The folder is ``$ACROBOT_MJ_CACHE`` if set (``off``: nothing is stored or read), else ``$XDG_CACHE_HOME/acrobot-mj``
or ``~/.cache/acrobot-mj``, under ``designs/``; deleting it only costs the designs' time again. Files are written
atomically; an unreadable one is designed again; where nothing can be written the design is simply not kept.
"""

from __future__ import annotations

import functools
import hashlib
import os
from pathlib import Path
from typing import Callable

import numpy as np

from acrobot_mj.files import atomic_write

__all__ = ["place", "lqr", "cache_folder"]

#: the environment variable naming the cache's folder (``off``: no cache)
CACHE_VARIABLE = "ACROBOT_MJ_CACHE"


def cache_folder() -> Path | None:
    """The folder of the stored designs, or None when ``$ACROBOT_MJ_CACHE`` is ``off``."""
    chosen = os.environ.get(CACHE_VARIABLE, "").strip()
    if chosen.lower() == "off":
        return None
    if chosen:
        return Path(chosen).expanduser() / "designs"
    base = os.environ.get("XDG_CACHE_HOME", "").strip() or Path.home() / ".cache"
    return Path(base) / "acrobot-mj" / "designs"


@functools.lru_cache(maxsize=1)
def _versions() -> bytes:
    from importlib.metadata import version

    return "|".join(f"{name} {version(name)}" for name in ("control", "scipy", "numpy")).encode()


def _key(name: str, inputs) -> str:
    h = hashlib.sha256(name.encode() + b"\0" + _versions())
    for x in inputs:
        a = np.ascontiguousarray(x)
        h.update(f"\0{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _memo(name: str, inputs, design: Callable[[], tuple]) -> tuple:
    """``design()`` (a tuple of arrays), or the arrays it returned for the same inputs in an earlier process."""
    folder = cache_folder()
    path = None if folder is None else folder / f"{name}-{_key(name, inputs)}.npz"
    if path is not None and path.is_file():
        try:
            with np.load(path) as stored:
                return tuple(stored[f"a{i}"] for i in range(len(stored.files)))
        except (OSError, ValueError, KeyError, EOFError):
            pass  # unreadable (e.g. cut short by a full disk): designed again below
    result = tuple(np.asarray(x) for x in design())
    if path is not None:
        def write(tmp: Path) -> None:
            with open(tmp, "wb") as f:
                np.savez(f, **{f"a{i}": x for i, x in enumerate(result)})

        try:
            atomic_write(path, write)
        except (OSError, ValueError):
            pass  # a read-only or full cache: the design is not kept
    return result


def place(A, B, poles) -> np.ndarray:
    """python-control's ``place(A, B, poles)``: the gain (m, n) [float64]; python-control's argument errors are
    raised as ValueError."""
    A, B, p = np.asarray(A, dtype=float), np.asarray(B, dtype=float), np.asarray(poles)

    def design():
        import control  # python-control, only when the design is not stored

        try:
            return (np.asarray(control.place(A, B, p), dtype=float),)
        except (control.ControlArgument, control.ControlDimension) as exc:
            raise ValueError(str(exc)) from None

    return _memo("place", (A, B, p), design)[0]


def lqr(A, B, Q, R) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """python-control's ``lqr(A, B, Q, R)``: (K (m, n), S (n, n), E (n,)) as float64 / complex arrays."""
    A, B, Q, R = (np.asarray(x, dtype=float) for x in (A, B, Q, R))

    def design():
        import control  # python-control, only when the design is not stored

        K, S, E = control.lqr(A, B, Q, R)
        return np.asarray(K, dtype=float), np.asarray(S, dtype=float), np.asarray(E)

    return _memo("lqr", (A, B, Q, R), design)
