"""The one engine of the parallel studies: a plain loop in this process, or Dask (dask.distributed).

:func:`run_tasks` (or an :class:`Engine` shared by several maps) returns ``[fn(task) for task in tasks]`` in task
order. Where the tasks run:

* ``jobs == 1`` and no scheduler: a plain loop in this process (Dask is not imported);
* ``jobs`` given (> 1): a ``distributed.LocalCluster`` of ``min(jobs, tasks)`` worker processes with one thread
  each (each worker's numba kernels get ``cores // workers`` threads), or, with ``scheduler`` (an address such as
  ``tcp://HOST:8786``), the workers of a running Dask scheduler;
* ``jobs=None`` (the studies' default: every core): the plain loop until the tasks left are estimated to take
  more than :data:`LOCAL_WORTH` seconds here (the shorter of the last two tasks' times, times the tasks left),
  then, for those, a local cluster of ``min(cores, tasks left)`` workers. A local cluster costs a small study
  more than it saves (its start, the workers' imports and set-up: about 4 s and 6 CPU s on two cores); a long
  study starts it after two tasks.

Results are the same whatever the number and placement of workers as long as a task's result depends on the task
alone: random numbers are drawn by the caller or seeded per task, never per worker; and the numba kernels
use IEEE rounding (no fastmath), so a worker that compiled them gives the same bits as one that loaded them
from numba's disk cache (tests/test_parallel.py). At most
:data:`IN_FLIGHT` futures per worker thread are pending at a time (a refill loop over ``as_completed``), so
a million tasks never make a million futures. A task whose worker dies is run again elsewhere (up to the
scheduler's ``allowed-failures``, and :data:`RETRIES` more times if it raises); a task that raises stops the map
with a :class:`TaskError` naming its index. Ctrl-C (KeyboardInterrupt, also :class:`acrobot_mj.cli._common.Terminated`)
cancels the pending tasks, shuts the local cluster down and re-raises the same exception with ``partial``
(task index -> result of every finished task) and ``total`` (the number of tasks) set on it; the local cluster's
workers block SIGINT, so a Ctrl-C sent to the whole process group reaches this process alone. A scheduler
address is asked who it is before a ``Client`` connects (:func:`connect`): whatever does not answer as a Dask
scheduler within :data:`CONNECT_TIMEOUT` s is refused in one line.

Per-worker set-up (e.g. building a controller once per process) belongs in the task function, cached in a
module-level dict keyed by something picklable and hashable (a controller spec): remote workers run it too.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from typing import Callable, Iterable

from acrobot_mj.errors import AcrobotError, ParameterError
from acrobot_mj._deferred import signals_deferred

__all__ = ["CONNECT_TIMEOUT", "WORKER_TIMEOUT", "RETRIES", "IN_FLIGHT", "CHUNKS_PER_THREAD", "LOCAL_WORTH",
           "TaskError", "Engine", "map_prefix", "run_tasks", "cores", "is_ctrl_c"]

#: seconds to reach a scheduler before giving up [s]
CONNECT_TIMEOUT = 5.0
#: seconds to wait for a scheduler to have at least one worker [s]
WORKER_TIMEOUT = 30.0
#: extra runs of a task that raised on a worker (a task whose worker died is rescheduled by Dask itself)
RETRIES = 1
#: pending futures per worker thread
IN_FLIGHT = 4
#: with automatic chunks (``chunk=None``), about this many chunks per worker thread
CHUNKS_PER_THREAD = 64
#: with ``jobs=None``, a map starts a local cluster once its tasks left are estimated to take longer than this in
#: this process [s] (docs/research/log.md: on two cores a cluster pays for itself from about 10 s of work)
LOCAL_WORTH = 10.0


class TaskError(AcrobotError, RuntimeError):
    """A task raised, or its workers kept dying.

    Attributes:
      index: the task's index in the list of tasks (0-based); total: the number of tasks.
      partial: task index -> result of every task that had finished.
    """

    def __init__(self, index: int, total: int, cause: BaseException, partial: dict, what: str = "task"):
        self.index, self.total, self.partial = index, total, partial
        text = " ".join(str(cause).split()) or "(no message)"
        super().__init__(f"{what} {index} (of {total}, counted from 0) failed: {type(cause).__name__}: {text}")


def cores() -> int:
    """The CPU cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


class Engine:
    """Where the tasks of one or more maps run (see the module docstring); use it as a context manager.

    Args:
      jobs: worker processes of the local cluster; 1 without ``scheduler``: this process; None (default): the
        cores, once a map's tasks left are estimated to take more than :data:`LOCAL_WORTH` s in this process.
      scheduler: address of a running Dask scheduler (``tcp://HOST:PORT``); then ``jobs`` is ignored.
      in_process: run in this process (default: when a map needs no more than one worker and there is no
        scheduler); False starts a local cluster even for one job (to measure Dask's own cost).
      threads: numba threads of each local worker (default: the cores shared out among the workers).

    The local cluster is started by the first map that needs more than one worker, with no more workers than that
    map has tasks, and shut down by :meth:`close`.
    """

    def __init__(self, *, jobs: int | None = None, scheduler: str | None = None, in_process: bool | None = None,
                 threads: int | None = None):
        if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
            raise ParameterError(f"jobs must be an integer >= 1, got {jobs!r}")
        self.jobs = cores() if jobs is None else jobs
        self._auto = jobs is None  # this process first, a local cluster once the work left is worth one
        self.scheduler = scheduler
        self.in_process = in_process
        self.threads = threads
        self._client = self._cluster = self._loop = None

    def __enter__(self) -> "Engine":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _here(self, n_tasks: int) -> bool:
        """Whether a map of ``n_tasks`` runs in this process (no cluster yet, and no more than one worker needed)."""
        if self._client is not None or self.scheduler is not None:
            return False
        return min(self.jobs, n_tasks) <= 1 if self.in_process is None else self.in_process

    def close(self) -> None:
        """Disconnect from the scheduler; shut the local cluster down."""
        client, cluster, loop = self._client, self._cluster, self._loop
        self._client = self._cluster = self._loop = None
        try:
            if client is not None:
                client.close()
            if cluster is not None:
                cluster.close()
        finally:
            if loop is not None:
                loop.stop()

    def _start(self, n_tasks: int):
        if self._client is not None:
            return self._client
        from distributed import Client

        if self.scheduler is not None:
            self._client = connect(self.scheduler)
            return self._client
        from distributed import LocalCluster

        n = min(self.jobs, max(1, n_tasks))  # no idle workers: each one costs a process and its memory
        threads = str(self.threads or max(1, cores() // n))
        # the dashboard on a free port: the default 8787 may be taken by another local cluster (a second command)
        with signals_deferred():  # an interrupted start would leave the cluster half made, to fail at exit
            self._loop = _loop_deaf_to_ctrl_c()
            self._cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                                         silence_logs=logging.CRITICAL, env={"NUMBA_NUM_THREADS": threads},
                                         loop=self._loop.loop)
            self._client = Client(self._cluster)
        return self._client

    def map(self, fn: Callable, tasks: Iterable, *, progress: bool = False, desc: str = "tasks",
            unit: str = "task", weights=None, what: str = "task", on_result: Callable | None = None,
            chunk: int | None = 1) -> list:
        """``[fn(task) for task in tasks]`` in task order (see the module docstring).

        Args:
          fn: a picklable function of one task (a module-level function; remote workers import its module).
          tasks: the tasks (picklable), a sequence or an iterable.
          progress: a tqdm bar on stderr (``desc``, ``unit``), advanced by ``weights[i]`` (default 1) when task i
            finishes.
          what: the word for a task in a :class:`TaskError` (e.g. "run").
          on_result: called as ``on_result(index, result)`` in this process when a task finishes.
          chunk: on workers, this many consecutive tasks run as one (a worker runs them in turn and returns their
            results together: a cluster's per-task cost paid once per chunk); None: about
            :data:`CHUNKS_PER_THREAD` chunks per worker thread. In this process tasks run one by one either way.

        Raises:
          TaskError: a task raised (the first to be seen); the pending tasks are cancelled.
          KeyboardInterrupt: Ctrl-C; with ``partial`` and ``total`` set on it (see the module docstring).
        """
        tasks = list(tasks)
        n = len(tasks)
        results: list = [None] * n
        finished: dict = {}
        here = self._here(n)
        here_first = (self._auto and not here and self._client is None and self.scheduler is None
                      and self.in_process is None)  # the first tasks here, then a local cluster for the rest
        if not here and not here_first and n:
            self._start(n)  # a bad scheduler address fails here, before any progress bar
        bar = None
        if progress:
            from tqdm import tqdm

            total = n if weights is None else sum(weights)
            bar = tqdm(total=total, desc=desc, unit=unit, unit_scale=weights is not None, leave=False)

        def done(i, r):
            results[i] = r
            finished[i] = r
            if bar is not None:
                bar.update(1 if weights is None else weights[i])
            if on_result is not None:
                on_result(i, r)

        try:
            k = 0  # the tasks before k ran here
            if here or here_first:
                took = []  # [s] the last two tasks
                for i, task in enumerate(tasks):
                    if here_first and len(took) == 2 and min(took) * (n - i) > LOCAL_WORTH:
                        break
                    t0 = time.perf_counter()
                    try:
                        r = fn(task)
                    except Exception as exc:
                        raise TaskError(i, n, exc, dict(finished), what) from exc
                    took = [*took[-1:], time.perf_counter() - t0]
                    done(i, r)
                    k = i + 1
            if not here and k < n:
                self._map_dask(fn, tasks, done, finished, what, chunk, k)
        except KeyboardInterrupt as exc:
            exc.partial, exc.total = dict(finished), n
            raise
        finally:
            if bar is not None:
                bar.close()
        return results

    def _map_dask(self, fn, tasks, done, finished, what, chunk, first: int = 0) -> None:
        """Tasks ``first ...`` of ``tasks`` on the cluster (started here if need be)."""
        from distributed import as_completed

        n = len(tasks)
        client = self._start(n - first)
        threads = max(1, sum(client.nthreads().values()))
        limit = IN_FLIGHT * threads
        size = max(1, (n - first) // (CHUNKS_PER_THREAD * threads)) if chunk is None else int(chunk)
        if size < 1:
            raise ParameterError(f"chunk must be an integer >= 1 or None, got {chunk!r}")
        pending: dict = {}
        ahead = as_completed()
        following = iter(range(first, n, size))

        def submit_next() -> None:
            i = next(following, None)
            if i is not None:
                f = client.submit(_run_chunk, fn, tasks[i:i + size], pure=False, retries=RETRIES)
                pending[f] = i
                ahead.add(f)

        try:
            for _ in range(min(limit, -(-(n - first) // size))):
                submit_next()
            for f in ahead:
                i = pending.pop(f)
                try:
                    r = f.result()
                except Exception as exc:
                    raise TaskError(i + getattr(exc, "chunk_index", 0), n, _cause(exc), dict(finished),
                                    what) from exc
                f.release()
                for j, x in enumerate(r):
                    done(i + j, x)
                submit_next()
        except BaseException:
            if pending:
                client.cancel(list(pending))
            raise


def _run_chunk(fn: Callable, tasks: list) -> list:
    """``[fn(task) for task in tasks]`` on a worker, its numba kernels on the worker's threads
    (:func:`_worker_threads`); an exception is raised with ``chunk_index``, the index of its task in ``tasks``."""
    _worker_threads()
    out = []
    for j, task in enumerate(tasks):
        try:
            out.append(fn(task))
        except Exception as exc:
            exc.chunk_index = j
            raise
    return out


def _worker_threads() -> None:
    """Run the calling thread's parallel numba kernels on NUMBA_NUM_THREADS threads, the number a local cluster
    gives each worker: a worker may import numba before that variable is set, and numba then runs them on every
    core in every worker (measured: one worker of one thread kept both cores busy). numba's configuration is read
    again here, before a task launches numba's threads. A worker without the variable (a remote scheduler's)
    keeps numba's default."""
    want = os.environ.get("NUMBA_NUM_THREADS", "")
    numba = sys.modules.get("numba")
    if not want.isdigit() or numba is None:
        return
    try:
        numba.config.reload_config()
    except RuntimeError:  # numba's threads were launched before with another number: keep them, use fewer
        pass
    n = max(1, min(int(want), numba.config.NUMBA_NUM_THREADS))
    if numba.get_num_threads() != n:
        numba.set_num_threads(n)


def _loop_deaf_to_ctrl_c():
    """A started ``distributed.utils.LoopRunner`` whose event-loop thread blocks SIGINT, for a local cluster.

    The threads that thread starts, and the worker processes they spawn, inherit the blocked signal: Ctrl-C at a
    terminal, sent to the whole process group, reaches this process alone, which cancels the tasks and shuts
    the cluster down (its workers would otherwise each die printing a KeyboardInterrupt traceback)."""
    import signal
    from multiprocessing import resource_tracker

    from distributed.utils import LoopRunner

    runner = LoopRunner()
    if not hasattr(signal, "pthread_sigmask"):  # Windows: no signal masks (and no process groups to signal)
        runner.start()
        return runner
    resource_tracker.ensure_running()  # started later, from the loop, it would unblock SIGINT in that thread
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        runner.start()  # the thread is created here, with this thread's mask
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
    return runner


def _cause(exc: BaseException) -> BaseException:
    """A readable cause for a task's failure (a worker killed too often says so)."""
    from distributed import KilledWorker

    if isinstance(exc, KilledWorker):
        return RuntimeError(f"its worker died each of the times it ran ({exc})")
    return exc


def connect(address: str):
    """A ``distributed.Client`` of the scheduler at ``address`` with at least one worker; a ParameterError (one
    line) if it cannot be reached within :data:`CONNECT_TIMEOUT` s, does not answer as a Dask scheduler within
    that time (a server of something else, a port that never replies), or has no worker within
    :data:`WORKER_TIMEOUT` s."""
    from distributed import Client

    _check_is_scheduler(address)
    try:
        client = Client(address, timeout=CONNECT_TIMEOUT)
    except Exception as exc:  # it answered the probe, then went away
        raise ParameterError(f"--scheduler {address}: cannot connect to the Dask scheduler there"
                             f" ({type(exc).__name__}: {' '.join(str(exc).split())})") from None
    try:
        client.wait_for_workers(1, timeout=WORKER_TIMEOUT)
    except (OSError, TimeoutError):
        client.close()
        raise ParameterError(f"--scheduler {address}: the scheduler has no worker after {WORKER_TIMEOUT:g} s; start"
                             f" some with `dask worker {address}`") from None
    return client


def _check_is_scheduler(address: str) -> None:
    """Ask ``address`` who it is (Dask's handshake, then its ``identity`` message); a ParameterError (one line)
    unless a Dask scheduler answers: the connection must open within :data:`CONNECT_TIMEOUT` s and the answer
    come within as many more. (``distributed.Client``'s timeout does not cover its handshake: a server that
    accepts the connection and never replies holds it forever, and one that sends other bytes is read as frames
    of any size.)"""
    import asyncio
    import threading

    from distributed import Security
    from distributed.comm import parse_address, registry

    stage, outcome = ["connect"], {}

    async def ask():
        scheme, loc = parse_address(address)
        connector = registry.get_backend(scheme).get_connector()
        security = Security().get_connection_args("client")  # as a Client's: TLS from Dask's configuration
        comm = await asyncio.wait_for(connector.connect(loc, deserialize=True, **security), CONNECT_TIMEOUT)
        stage[0] = "answer"
        try:
            return await asyncio.wait_for(_identity(comm), CONNECT_TIMEOUT)
        finally:
            comm.abort()

    def run():  # in a thread of its own: this works whether or not the caller runs an event loop
        try:
            outcome["reply"] = asyncio.run(ask())
        except BaseException as exc:  # noqa: BLE001 - reported below, in the caller's thread
            outcome["error"] = exc

    thread = threading.Thread(target=run, name="acrobot-mj scheduler probe", daemon=True)
    thread.start()
    thread.join(2 * CONNECT_TIMEOUT + 5)  # the timeouts of ask() end the thread first
    exc = outcome.get("error", None if "reply" in outcome else TimeoutError())
    if stage[0] == "connect" and exc is not None:
        if not isinstance(exc, (OSError, ValueError, TypeError)):  # refused, timed out, or not an address
            raise exc
        while exc.__cause__ is not None:  # distributed's CommClosedError wraps the socket's error
            exc = exc.__cause__
        why = (f"no connection within {CONNECT_TIMEOUT:g} s" if isinstance(exc, TimeoutError)
               else f"{type(exc).__name__}: {' '.join(str(exc).split())}")
        raise ParameterError(f"--scheduler {address}: cannot reach a Dask scheduler there ({why}); give its address"
                             " as tcp://HOST:PORT (`dask scheduler` prints it)") from None
    if exc is not None and not isinstance(exc, Exception):  # e.g. Ctrl-C
        raise exc
    reply = outcome.get("reply")
    kind = reply.get("type") if isinstance(reply, dict) else None
    if kind == "Scheduler":
        return
    what = (f"it answers as a Dask {kind}, not as the scheduler" if isinstance(kind, str) and kind
            else f"no answer within {CONNECT_TIMEOUT:g} s" if isinstance(exc, TimeoutError)
            else "it closed the connection without answering" if isinstance(exc, OSError)
            else "it accepts connections but answers something else")
    raise ParameterError(f"--scheduler {address}: {address} does not answer as a Dask scheduler ({what}); give the"
                         " address that `dask scheduler` prints, as tcp://HOST:PORT") from None


async def _identity(comm):
    """The ``identity`` reply of the Dask server at the other end of ``comm``, after Dask's handshake (as
    ``distributed.comm.connect`` does it)."""
    local = comm.handshake_info()
    await comm.write(local)
    comm.remote_info = await comm.read()
    comm.remote_info["address"], local["address"] = comm.peer_address, comm.local_address
    comm.local_info = local
    comm.handshake_options = comm.handshake_configuration(comm.local_info, comm.remote_info)
    await comm.write({"op": "identity", "reply": True})
    return await comm.read()


def is_ctrl_c(exc: BaseException) -> bool:
    """Whether a KeyboardInterrupt is Ctrl-C (SIGINT), after which a search stops and keeps what it found, rather
    than SIGTERM or SIGHUP (:class:`acrobot_mj.cli._common.Terminated`, with its ``signum``), which stop the
    command as every command stops."""
    import signal

    return isinstance(exc, KeyboardInterrupt) and getattr(exc, "signum", signal.SIGINT) == signal.SIGINT


def map_prefix(engine: Engine | None, fn: Callable, tasks, **kwargs) -> tuple[list, bool]:
    """:meth:`Engine.map` on ``engine`` (None: this process) that turns Ctrl-C into ``(results, True)``: the results
    of the longest run of finished tasks from the first; else ``(all results, False)``. SIGTERM and SIGHUP
    (:func:`is_ctrl_c`) propagate."""
    engine = Engine(jobs=1) if engine is None else engine
    try:
        return engine.map(fn, tasks, **kwargs), False
    except KeyboardInterrupt as exc:
        if not is_ctrl_c(exc):
            raise
        partial = getattr(exc, "partial", {})
        k = 0
        while k in partial:
            k += 1
        return [partial[i] for i in range(k)], True


def run_tasks(fn: Callable, tasks: Iterable, *, jobs: int | None = 1, scheduler: str | None = None,
              **kwargs) -> list:
    """``[fn(task) for task in tasks]`` in task order on a fresh :class:`Engine` (``jobs``, ``scheduler``);
    ``kwargs`` are those of :meth:`Engine.map` (progress, desc, unit, weights, what, on_result)."""
    with Engine(jobs=jobs, scheduler=scheduler) as engine:
        return engine.map(fn, tasks, **kwargs)
