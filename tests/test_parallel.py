"""The parallel engine (acrobot_mj.studies.parallel): the same results in this process, on a local Dask cluster and
on a Dask scheduler with two workers on localhost (started here as `dask scheduler` and `dask worker` processes)."""

import contextlib
import http.server
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import background
from acrobot_mj.studies import parallel
from acrobot_mj.studies.parallel import Engine, TaskError, run_tasks

BIN = Path(sys.executable).parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    """The address of a Dask scheduler on localhost with two one-thread workers (killed at the end, also when
    the run is interrupted: tests/background.py)."""
    from distributed import Client

    # numba's kernels are written to its disk cache first: the workers and CLI runs load them instead of compiling
    subprocess.run([sys.executable, "-c", "from acrobot_mj.studies import search; search.evaluate('paper', [[[0.5, 9, 5, -1]]],"
                    " horizon=0.01)"], check=True, timeout=300)
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    log = open(tmp_path_factory.mktemp("dask") / "dask.log", "w")
    env = os.environ | {"PYTHONPATH": str(Path(__file__).parent)}  # both unpickle this module's functions
    procs = [background.start([BIN / "dask", "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], stdout=log, stderr=log, env=env)]
    try:
        for _ in range(2):
            procs.append(background.start([BIN / "dask", "worker", address, "--nworkers", "1", "--nthreads", "1",
                                           "--no-dashboard", "--no-nanny"], stdout=log, stderr=log, env=env))
        deadline = time.monotonic() + 60
        while True:
            try:
                client = Client(address, timeout=2)
                break
            except OSError:
                assert time.monotonic() < deadline, "the scheduler did not start"
        client.wait_for_workers(2, timeout=60)
        client.close()
        yield address
    finally:
        for p in procs:  # no nanny: each worker is the process itself, and nothing is left behind
            background.stop(p)
        log.close()


def _as_at_a_terminal():
    """In the child, before exec: SIGINT at its default, as a shell gives it. A pytest-xdist worker ignores SIGINT,
    and an ignored signal stays ignored across exec (Python then installs no KeyboardInterrupt handler)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads process groups from /proc")
@pytest.mark.parametrize("how", [signal.SIGINT, signal.SIGKILL])
def test_a_background_process_dies_with_an_interrupted_or_killed_test_run(how):
    """What the scheduler fixture starts (tests/background.py) is gone when the test run is stopped: by Ctrl-C
    (at-exit cleanup) or killed outright (Linux's parent-death signal)."""
    code = ("import sys, time; sys.path.insert(0, sys.argv[1]); import background;"
            " p = background.start([sys.executable, '-c', 'import time; time.sleep(120)']);"
            " print(p.pid, flush=True); time.sleep(120)")
    run = subprocess.Popen([sys.executable, "-c", code, str(Path(__file__).parent)], stdout=subprocess.PIPE, text=True,
                           preexec_fn=_as_at_a_terminal)
    try:
        child = int(run.stdout.readline())
        assert _group(child) == [child]
        run.send_signal(how)
        run.wait(timeout=30)
        deadline = time.monotonic() + 10
        while _group(child) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _group(child) == []
    finally:
        run.kill()
        run.wait()
        run.stdout.close()


def _draw(seed):
    """A task whose result depends on its own seed alone, and the process that ran it."""
    return np.random.default_rng(seed).random(3).tolist(), os.getpid()


def _fails_at_3(i):
    if i == 3:
        raise ValueError("no good")
    return i


def _interrupts_at_3(i):
    if i == 3:
        raise KeyboardInterrupt
    return i


def test_local_cluster_gives_the_loop_s_results_in_task_order_with_no_more_workers_than_tasks():
    seeds = list(range(20, 0, -1))
    here = run_tasks(_draw, seeds, jobs=1)
    assert {pid for _, pid in here} == {os.getpid()}
    assert [r for r, _ in here] == [np.random.default_rng(s).random(3).tolist() for s in seeds]
    with Engine(jobs=8) as engine:
        two = engine.map(_draw, seeds[:2])
        assert len(engine._client.scheduler_info()["workers"]) == 2  # capped by the work
        out = engine.map(_draw, seeds)
    assert [r for r, _ in out] == [r for r, _ in here] and [r for r, _ in two] == [r for r, _ in here[:2]]
    assert os.getpid() not in {pid for _, pid in out} and len({pid for _, pid in out + two}) == 2


def _slow_draw(seed):
    time.sleep(0.05)
    return _draw(seed)


def _slow_fails_at_15(i):
    time.sleep(0.05)
    return _fails_at_3(i - 12)


def test_by_default_a_map_starts_here_and_a_cluster_only_for_work_worth_one(monkeypatch):
    """jobs=None (the studies' default): the tasks run in this process while the work left is estimated (the
    shorter of the last two tasks' times, times the tasks left) at no more than LOCAL_WORTH; past it, the tasks
    left run on a local cluster, the results in task order as in the loop, and a task that raises there is named
    by its index among all the tasks."""
    import distributed

    seeds = list(range(20, 0, -1))
    here = [r for r, _ in run_tasks(_draw, seeds, jobs=1)]
    real_cluster, started = distributed.LocalCluster, []

    def cluster(*args, **kwargs):
        started.append(kwargs["n_workers"])
        return real_cluster(*args, **kwargs)

    monkeypatch.setattr(distributed, "LocalCluster", cluster)
    monkeypatch.setattr(parallel, "cores", lambda: 2)
    for work, tasks in ((parallel.LOCAL_WORTH, _draw), (1.5, _slow_draw)):  # 20 x 50 ms: about 0.9 s after two
        monkeypatch.setattr(parallel, "LOCAL_WORTH", work)
        out = run_tasks(tasks, seeds, jobs=None)
        assert started == [] and [r for r, _ in out] == here and {pid for _, pid in out} == {os.getpid()}
    monkeypatch.setattr(parallel, "LOCAL_WORTH", 0.5)
    slow = run_tasks(_slow_draw, seeds, jobs=None)
    assert started == [2] and [r for r, _ in slow] == here
    pids = [pid for _, pid in slow]
    assert pids[:2] == [os.getpid()] * 2 and os.getpid() not in pids[2:]
    with pytest.raises(TaskError, match="task 15 \\(of 20, counted from 0\\) failed: ValueError: no good"):
        run_tasks(_slow_fails_at_15, range(20), jobs=None)
    assert started == [2, 2]


_KERNEL_THREADS = """
import os, sys

import numba  # imported by the main module: each worker imports it again when it starts, before NUMBA_NUM_THREADS is set

from acrobot_mj.studies import search
from acrobot_mj.studies.parallel import Engine


def threads(_):
    search.evaluate("paper", search.paper_candidates([0.5, 9.0, 5.0]), horizon=0.01)
    return numba.get_num_threads(), os.getpid()


if __name__ == "__main__":
    for jobs in (1, 2):
        with Engine(jobs=jobs, in_process=False, threads=1) as engine:
            out = engine.map(threads, range(4))
        print(jobs, sorted({n for n, _ in out}), len({pid for _, pid in out}))
"""


def test_a_local_clusters_workers_run_their_kernels_on_the_threads_they_were_given(tmp_path):
    """Workers of one numba thread each run a task's parallel kernel on one thread, also when the main module
    imports numba (the workers import it again before the cluster sets NUMBA_NUM_THREADS, and numba then ran the
    kernel on every core in each worker: two workers were no faster than one)."""
    script = tmp_path / "threads.py"
    script.write_text(_KERNEL_THREADS)
    run = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split("\n")[:2] == ["1 [1] 1", "2 [1] 2"], run.stdout + run.stderr


def test_a_local_cluster_starts_while_another_holds_the_default_dashboard_port():
    """Two commands at once: the second local cluster's dashboard must not need port 8787 (a busy 8787 made the
    cluster fail to start under warnings-as-errors, and printed a warning otherwise)."""
    import warnings

    held = socket.socket()
    try:
        held.bind(("", 8787))
        held.listen()
    except OSError:
        pass  # already taken by something else: the same situation
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert [r for r, _ in run_tasks(_draw, [1, 2], jobs=2)] == [r for r, _ in run_tasks(_draw, [1, 2])]
    finally:
        held.close()


@pytest.mark.xdist_group("parallel-scheduler")  # shares the module fixture's run: one worker
def test_a_task_that_raises_is_named_by_its_index_in_one_line(scheduler):
    for kw in ({"jobs": 1}, {"scheduler": scheduler}):
        with pytest.raises(TaskError) as exc:
            run_tasks(_fails_at_3, range(6), what="run", **kw)
        e = exc.value
        assert e.index == 3 and e.total == 6 and "\n" not in str(e), kw
        assert str(e) == "run 3 (of 6, counted from 0) failed: ValueError: no good"
        assert 3 not in e.partial and all(e.partial[i] == i for i in e.partial)
        assert set(e.partial) == {0, 1, 2} or "scheduler" in kw  # on workers, others may finish first or not at all


@pytest.mark.xdist_group("parallel-scheduler")  # shares the module fixture's run: one worker
def test_ctrl_c_keeps_what_finished_in_process_and_on_a_scheduler(scheduler):
    with pytest.raises(KeyboardInterrupt) as exc:
        run_tasks(_interrupts_at_3, range(10), jobs=1)
    assert exc.value.partial == {0: 0, 1: 1, 2: 2} and exc.value.total == 10

    seen = []

    def stop_after_3(i, r):  # Ctrl-C arrives in this process while the map waits for results
        seen.append(i)
        if len(seen) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt) as exc:
        run_tasks(_draw, range(200), scheduler=scheduler, on_result=stop_after_3)
    partial = exc.value.partial
    assert sorted(partial) == sorted(seen) and exc.value.total == 200
    assert all(partial[i][0] == np.random.default_rng(i).random(3).tolist() for i in partial)
    assert len(partial) < 200


def _cli_both(a, b, *, cwd):
    """stdout of ``acrobot-mj A`` and ``acrobot-mj B``, run at the same time as fresh processes."""
    procs = [subprocess.Popen([BIN / "acrobot-mj", *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, cwd=cwd) for args in (a, b)]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (_, err) in zip(procs, outs):
        assert p.returncode == 0, err
    return [out for out, _ in outs]


@pytest.mark.xdist_group("parallel-scheduler")  # shares the module fixture's run: one worker
def test_search_map_on_the_scheduler_equals_the_in_process_run(scheduler, tmp_path):
    grid = ["search", "map", "--p2", "8:11:12", "--p3", "4:7:90", "--json"]  # 1080 candidates: 2 chunks
    here, there = map(json.loads, _cli_both([*grid, "--jobs", "1", "--out-dir", "here"],
                                            [*grid, "--scheduler", scheduler, "--out-dir", "there"], cwd=tmp_path))
    assert (tmp_path / here.pop("csv")).read_bytes() == (tmp_path / there.pop("csv")).read_bytes()
    here.pop("png"), there.pop("png")
    assert here == there and here["evaluated"] == 1080


@pytest.mark.slow
@pytest.mark.xdist_group("parallel-scheduler")  # shares the module fixture's run: one worker
def test_robustness_on_the_scheduler_equals_the_in_process_run(scheduler, tmp_path):
    """The issue's command, with one controller and two categories (the full one runs 400 runs of 10 s): several
    levels, several seeded repetitions per level, several pulse profiles."""
    args = ["robustness", "--levels", "3", "--reps", "2", "--profiles", "3", "--controllers", "spong",
            "--categories", "torque_noise", "perturbation", "--json", "--no-progress"]  # 9 runs, each seeded
    here, there = map(json.loads, _cli_both([*args, "--jobs", "1"], [*args, "--scheduler", scheduler], cwd=tmp_path))
    assert here == there and here["controllers"]["spong"]["categories"]["torque_noise"]["runs"] == 6
    assert here["controllers"]["spong"]["categories"]["perturbation"]["runs"] == 3


def test_an_unreachable_scheduler_is_one_line_and_exit_2(main_cli, monkeypatch, tmp_path):
    monkeypatch.setattr(parallel, "CONNECT_TIMEOUT", 1.0)
    t0 = time.monotonic()
    rc, out, err = main_cli("search", "map", "--p2", "8:9:2", "--p3", "5:6:2", "--scheduler",
                            f"tcp://127.0.0.1:{_free_port()}", "--out-dir", tmp_path / "o")
    assert rc == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert "--scheduler tcp://127.0.0.1:" in err and "cannot reach a Dask scheduler" in err
    assert time.monotonic() - t0 < 10 and not (tmp_path / "o").exists()


@contextlib.contextmanager
def _not_a_scheduler(kind):
    """``(port, accepted)`` of a server on localhost that accepts connections but does not speak Dask: ``silent``
    (never replies), ``http`` (python's http.server) or ``garbage`` (answers every connection with 0xff bytes);
    ``accepted`` gets the time.monotonic() of each connection it accepts."""
    accepted = []
    if kind == "http":
        class Quiet(http.server.SimpleHTTPRequestHandler):
            def log_message(self, *args):
                pass

        class Server(http.server.ThreadingHTTPServer):
            def verify_request(self, request, client_address):
                accepted.append(time.monotonic())
                return True

        server = Server(("127.0.0.1", 0), Quiet)
        thread = threading.Thread(target=server.serve_forever, daemon=True)
        thread.start()
        try:
            yield server.server_address[1], accepted
        finally:
            server.shutdown()
            server.server_close()
        return
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen()
    held = []

    def serve():
        while True:
            try:
                conn, _ = listener.accept()
            except OSError:  # closed at the end
                return
            accepted.append(time.monotonic())
            held.append(conn)
            if kind == "garbage":
                with contextlib.suppress(OSError):
                    conn.sendall(b"\xff" * 4096)

    threading.Thread(target=serve, daemon=True).start()
    try:
        yield listener.getsockname()[1], accepted
    finally:
        listener.close()
        for conn in held:
            conn.close()


_ROBUSTNESS = ["robustness", "--controllers", "spong", "--categories", "torque_noise", "--levels", "2", "--reps", "1"]
_OPTIMIZE = ["search", "optimize", "--arm", "three-link-passive-first", "--budget", "100"]


@pytest.mark.parametrize("kind, command, process", [("silent", _ROBUSTNESS, True), ("http", _ROBUSTNESS, False),
                                                    ("garbage", _ROBUSTNESS, False), ("silent", _OPTIMIZE, False),
                                                    ("http", _OPTIMIZE, True)])
def test_an_address_that_does_not_speak_dask_is_one_line_and_exit_2(kind, command, process, tmp_path, main_cli,
                                                                      monkeypatch):
    """A port that accepts connections but never answers, or answers as something else (a web server, noise):
    the command stops with one line naming the address, at most two connect timeouts after it connected (the
    connection, then the answer), and writes nothing. Two cases run the console script as a fresh process (with
    the package's timeout), the others ``main`` in this process (conftest's ``main_cli``: the same status and
    output), with a timeout of 1 s."""
    if not process:
        monkeypatch.setattr(parallel, "CONNECT_TIMEOUT", 1.0)
    with _not_a_scheduler(kind) as (port, accepted):
        address = f"tcp://127.0.0.1:{port}"
        argv = [*command, "--scheduler", address, "--out-dir", "o"]
        t0 = time.monotonic()
        if process:
            run = subprocess.run([BIN / "acrobot-mj", *argv], capture_output=True, text=True, cwd=tmp_path,
                                 timeout=120)
            rc, out, err = run.returncode, run.stdout, run.stderr
        else:
            rc, out, err = main_cli(*argv, cwd=tmp_path)
        end = time.monotonic()
    assert rc == 2 and out == "", (rc, out, err[-2000:])
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err[-2000:]
    assert f"--scheduler {address}" in err and "memory" not in err
    assert "does not answer as a Dask scheduler" in err
    assert accepted and end - accepted[0] < 2 * parallel.CONNECT_TIMEOUT + 5, (end - accepted[0], end - t0)
    assert end - t0 < 60 and not (tmp_path / "o").exists()


def _group(pgid: int) -> list[int]:
    """The live processes (not zombies) of process group ``pgid``."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            fields = stat.rsplit(")", 1)[1].split()  # after "pid (name)": state, ppid, pgrp, ...
            if int(fields[2]) == pgid and fields[0] != "Z":
                found.append(int(entry.name))
    return found


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads process groups from /proc")
@pytest.mark.parametrize("after", [1.0, 6.0])  # while the workers start, and while they run
def test_ctrl_c_on_robustness_is_one_line_and_leaves_no_process(after, tmp_path):
    """Ctrl-C at a terminal signals the whole process group: the command's local Dask workers too. The command
    stops with its one line, no worker prints a traceback, and no process of the group is left."""
    # 210 runs of robust2 (about 15 s on two workers): still running when the signal comes
    cmd = [BIN / "acrobot-mj", "robustness", "--controllers", "robust2", "--categories", "torque_noise", "--levels",
           "21", "--reps", "10", "--jobs", "2"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                         start_new_session=True, preexec_fn=_as_at_a_terminal)
    try:
        deadline = time.monotonic() + 120
        while len(_group(p.pid)) < 3:  # the command and at least two more: its worker processes have started
            assert p.poll() is None and time.monotonic() < deadline, "no worker started"
            time.sleep(0.1)
        time.sleep(after)
        os.killpg(p.pid, signal.SIGINT)
        out, err = p.communicate(timeout=60)
        deadline = time.monotonic() + 20
        while _group(p.pid) and time.monotonic() < deadline:
            time.sleep(0.2)
        left = _group(p.pid)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 130 and "Traceback" not in err and len(err.strip().splitlines()) == 1, err[-3000:]
    assert err.startswith("acrobot-mj robustness: interrupted") and out == ""
    assert left == []


def _dies_once(task):
    """Kills its worker process the first time it runs (a marker file remembers), then returns its value."""
    marker, value = task
    if value == 2 and not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(1)
    return value


@pytest.mark.xdist_group("parallel-scheduler")  # shares the module fixture's run: one worker
def test_a_task_whose_worker_dies_is_run_again(scheduler, tmp_path):
    marker = str(tmp_path / "died")
    assert run_tasks(_dies_once, [(marker, v) for v in range(5)], scheduler=scheduler) == list(range(5))
    assert os.path.exists(marker)


@pytest.mark.slow
def test_a_search_compiled_afresh_equals_one_loaded_from_numbas_cache(tmp_path):
    """A worker with a cold numba cache compiles the kernels, one with a warm cache loads them: the same bytes
    (the kernels use IEEE rounding; with fastmath's reassociation the two differed in the 13th digit). In a
    parallel run on a cold cache the warm-up's part 1 compiled the search kernel and evaluated
    ``numba_warmup.SEARCH_MAP`` with it; this worker loads it from the cache and evaluates the same map. Otherwise
    two processes of ``search map`` on a fresh cache folder compare their CSVs."""
    from conftest import warmup_result
    from numba_warmup import DIGEST_LINE, search_digest

    warm = warmup_result(1)
    lines = [] if warm is None else [x for x in warm[1].splitlines() if x.startswith(DIGEST_LINE + ": ")]
    if lines and lines[-1].endswith(" compiled"):
        digest, fresh = search_digest()
        assert not fresh  # loaded from the cache the warm-up wrote
        assert digest == lines[-1].split()[-2]
        return
    env = os.environ | {"NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    outs = []
    for name in ("fresh", "cached"):
        run = subprocess.run([BIN / "acrobot-mj", "search", "map", "--p2", "6:12:8", "--p3", "3:8:6", "--out-dir",
                              name, "--json"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stderr[-500:]
        outs.append((tmp_path / json.loads(run.stdout)["csv"]).read_bytes())
    assert any((tmp_path / "numba").rglob("*.nbc"))  # the second run did load from the cache
    assert outs[0] == outs[1]
