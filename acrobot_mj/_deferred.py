"""Signals held back for a short section that must not be cut in the middle (starting a local cluster,
replacing a set of files): :func:`signals_deferred`."""

from __future__ import annotations

import contextlib
import signal
import threading

__all__ = ["signals_deferred"]


@contextlib.contextmanager
def signals_deferred():
    """For the ``with`` block: SIGINT, SIGTERM and SIGHUP that have a Python handler (Ctrl-C's KeyboardInterrupt,
    the CLI's Terminated) are recorded instead of handled; on exit the handlers are restored and the first signal
    recorded is handled then (its exception raised after the block). Outside the main thread: no effect."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list = []
    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None)):
        if sig is not None and callable(signal.getsignal(sig)):
            previous[sig] = signal.signal(sig, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
        if caught:
            previous[caught[0]](caught[0], None)
