"""Background processes for tests (a Dask scheduler and its workers) that never outlive the test run."""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import os
import signal
import subprocess
import sys


def _die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    """Linux: SIGKILL this process when the process that started it dies, however it dies."""
    with contextlib.suppress(Exception):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


def start(cmd, **kwargs) -> subprocess.Popen:
    """``subprocess.Popen(cmd, **kwargs)`` in a process group of its own (Ctrl-C at the terminal does not reach
    it), killed with its group by :func:`stop`, at the interpreter's exit (an interrupted or failed run) and,
    on Linux, when this process dies."""
    p = subprocess.Popen(cmd, start_new_session=True,
                         preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None, **kwargs)
    atexit.register(stop, p)
    return p


def stop(p: subprocess.Popen, timeout: float = 20) -> None:
    """Kill the process group of ``p`` (started by :func:`start`) and reap ``p``."""
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(p.pid, signal.SIGKILL)
    with contextlib.suppress(subprocess.TimeoutExpired):
        p.wait(timeout=timeout)
