"""Files written safely: :func:`atomic_write` (never a partial file under the name) and :func:`check_writable`
(refuse an output that cannot be written before any work is done). The bottom layer: every other layer uses it."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Callable

from acrobot_mj.errors import ParameterError

__all__ = ["atomic_write", "check_writable"]


def _target(path: Path) -> Path:
    """The file a write to ``path`` replaces: ``path`` itself, or the end of its chain of symlinks."""
    if not path.is_symlink():
        return path
    try:
        return path.resolve(strict=False)
    except (OSError, RuntimeError) as exc:  # a symlink loop
        raise ParameterError(f"cannot write {str(path)!r}: it is a symlink that leads nowhere ({exc})") from None


def check_writable(path, *, folder: bool = False) -> Path:
    """Refuse, before any work is done, an output ``path`` that cannot be written.

    For a file: it must not be a folder or a read-only file (no write permission bit, or none for this user),
    and its nearest existing ancestor must be a writable folder; a symlink is checked at its target (see
    :func:`atomic_write`). With ``folder=True`` the path itself is (or will be created as) a folder.
    """
    path = Path(path)
    target = path if folder else _target(path)
    if not folder and target.is_dir():
        raise ParameterError(f"cannot write {str(path)!r}: it is a folder; give a file name")
    if folder and path.exists() and not path.is_dir():
        raise ParameterError(f"cannot use {str(path)!r} as the output folder: it is a file")
    if not folder and target.exists() and (not os.access(target, os.W_OK) or not target.stat().st_mode & 0o222):
        raise ParameterError(f"cannot write {str(path)!r}: the file is read-only; make it writable (chmod u+w) to"
                             " replace it, or give another name")
    ancestor = target if folder else target.parent
    ancestor = ancestor.absolute()
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ParameterError(f"cannot write under {str(path)!r}: {str(ancestor)!r} is a file, not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ParameterError(f"cannot write under {str(path)!r}: no write permission in {str(ancestor)!r}")
    return path


def atomic_write(path, write: Callable[[Path], None]) -> Path:
    """Write a file atomically: ``write(tmp)`` into a hidden temporary file in the same folder, then rename.

    An interrupted or failed write never leaves a partial file under ``path`` (and never replaces an
    existing good one); the temporary file is removed on any exception, KeyboardInterrupt included (the CLI
    turns SIGTERM and SIGHUP into one). A read-only ``path`` is refused (:func:`check_writable`). A symlink is
    written through: its target is replaced atomically and the link stays. An ``OSError`` of the write that
    names no file (a full disk, say) is raised again naming ``path``. Returns ``path``.
    """
    path = check_writable(path)
    target = _target(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=target.suffix + ".part", dir=target.parent)
    os.close(fd)
    try:
        try:
            write(Path(tmp))
        except OSError as exc:
            if exc.filename not in (None, tmp, str(tmp)):
                raise
            reason = exc.strerror or (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise OSError(exc.errno, reason, str(path)) from exc
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual permissions
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return path
