from acrobot_mj.viz import gl
from acrobot_mj.errors import RenderError

# MuJoCo reads MUJOCO_GL once, at its first import: choose the offscreen backend (EGL, then OSMesa) before that.
# Without one, only the render tests fail, with this message (tests/test_render.py).
try:
    GL_BACKEND, GL_ERROR = gl.ensure_backend(), None
except RenderError as exc:  # pragma: no cover - CI installs the GL libraries (scripts/setup.sh)
    GL_BACKEND, GL_ERROR = None, exc

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest

from acrobot_mj.arm.model import Handles, load


# --- pytest-xdist (scripts/test.sh runs the suite with -n CORES --dist loadgroup) -------------------------------


def pytest_configure(config):
    """On the controller of a parallel run, before any worker starts: fill numba's disk cache with the package's
    kernels (tests/numba_warmup.py, its parts side by side), so that the workers load them instead of compiling
    the same kernel twice at once. Only a speed-up: if a part fails, its kernels compile where the tests need them."""
    if (hasattr(config, "workerinput") or config.getoption("dist", "no") == "no"
            or (config.getoption("numprocesses", 0) or 0) < 2 or config.option.collectonly):
        return
    from numba_warmup import RUNS

    t0 = time.perf_counter()
    parts = [subprocess.Popen([sys.executable, str(Path(__file__).with_name("numba_warmup.py")), str(i)],
                              cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for i in range(len(RUNS))]
    outputs = [p.communicate()[0].strip().splitlines() for p in parts]
    failed = [f"part {i}: {out[-1:]}" for i, (p, out) in enumerate(zip(parts, outputs)) if p.returncode != 0]
    print(f"numba cache warm-up (tests/numba_warmup.py): {time.perf_counter() - t0:.1f} s"
          + (f"; FAILED {'; '.join(failed)}" if failed else ""), file=sys.stderr)
    # the workers (started after this hook, with this environment) read the parts' outcome in tests/test_xdist.py
    os.environ[WARMUP_RESULT] = json.dumps([[p.returncode, "\n".join(out[-20:])] for p, out in zip(parts, outputs)])


#: environment variable holding, in a parallel run, [exit status, last output lines] of each warm-up part
WARMUP_RESULT = "ACROBOT_MJ_TEST_NUMBA_WARMUP"


def warmup_result(part: int):
    """(exit status, last output lines) of warm-up part ``part`` as run before this run's workers started, or
    None in a run without the warm-up (serial, or a single worker)."""
    result = os.environ.get(WARMUP_RESULT)
    return None if result is None else tuple(json.loads(result)[part])


def pytest_collection_modifyitems(config, items):
    """On a pytest-xdist worker, the tests marked slow first (in file order; every worker sorts alike): the long
    ones start early and the short ones fill the end, so that the workers finish together. A serial run keeps the
    file order."""
    if hasattr(config, "workerinput"):
        items.sort(key=lambda item: item.get_closest_marker("slow") is None)


@pytest.fixture
def rng():
    return np.random.default_rng(20261214)


@pytest.fixture(scope="module")
def mj():
    """(model, data, handles) of the shipped paper model."""
    m = load()
    return m, mujoco.MjData(m), Handles.of(m)


@pytest.fixture(scope="module")
def shared_tvlqr_designs():
    """For the module: each :class:`~acrobot_mj.controllers.tvlqr.TVLQRController` design (a reference swing-up,
    a linearization at every grid point and a Riccati sweep: seconds) is made once per set of field values; a later
    construction with the same values gets a deep copy of that design's attributes, so it is the object a fresh
    construction gives (a pure function of its fields), and runs, states and mistakes are not shared. A
    construction that is refused (ParameterError) is refused each time."""
    import copy
    import dataclasses

    from acrobot_mj.controllers.tvlqr import TVLQRController

    designed, design = {}, TVLQRController.__post_init__

    def post_init(self):
        key = tuple((f.name, repr(getattr(self, f.name))) for f in dataclasses.fields(self))
        if key not in designed:
            design(self)
            designed[key] = copy.deepcopy(vars(self))
        vars(self).update(copy.deepcopy(designed[key]))

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(TVLQRController, "__post_init__", post_init)
        yield designed


@pytest.fixture(autouse=True)
def no_callback_left_behind():
    """Every test must leave MuJoCo's process-global control callback as it found it (None)."""
    assert mujoco.get_mjcb_control() is None
    yield
    left = mujoco.get_mjcb_control()
    mujoco.set_mjcb_control(None)
    assert left is None, "a test left a control callback installed"


@pytest.fixture(scope="session")
def gl_backend():
    """The offscreen OpenGL backend chosen above; a test that needs one fails (it is not skipped) without it."""
    if GL_ERROR is not None:
        pytest.fail(str(GL_ERROR))
    return GL_BACKEND


@pytest.fixture
def main_cli(capfd, monkeypatch):
    """``run(*args, cwd=None) -> (exit status, stdout, stderr)``: ``acrobot-mj ARGS`` through its entry point
    :func:`acrobot_mj.cli.main` in this process (in folder ``cwd``), its output read at file descriptors 1 and 2
    (so output of MuJoCo's C code counts too).

    The console script and ``python -m acrobot_mj.cli`` are ``sys.exit(main())``: the same status and output
    (tests/test_cli.py::test_the_console_script_is_main checks it on examples); every command of README.md and
    of the docs pages also runs as a real process (tests/test_readme.py). An exception escaping ``main`` fails the
    test, as its traceback on stderr would fail the check for one line. Costs no interpreter start, no imports and
    no compilation.
    """
    from acrobot_mj.cli import main

    def run(*args, cwd=None):
        if cwd is not None:
            monkeypatch.chdir(cwd)
        capfd.readouterr()
        try:
            rc = main([str(a) for a in args])
        except SystemExit as exc:  # argparse's usage errors and --help
            rc = exc.code
        out = capfd.readouterr()
        return rc, out.out, out.err

    return run


# --- README commands: each run once per session, in its own fresh copy of the checkout ----------------------------

REPO = Path(__file__).resolve().parents[1]
VENV = REPO / ".venv"
#: copied into nothing: the checkout's own environment, outputs, caches and the package (the installed one runs)
NOT_COPIED = (".git", ".venv", "results", "out", "build", "dist", ".pytest_cache", "__pycache__", "*.egg-info",
              "acrobot_mj", "*.part", "MUJOCO_LOG.TXT")
TIMEOUT = 1800  # [s] per command: a hang fails instead of blocking the suite


def _checkout_copy(parent: Path) -> Path:
    """A fresh copy of the checkout in ``parent/acrobot-mj`` with .venv linked (see tests/test_readme.py)."""
    if not (VENV / "bin" / "python").exists():
        pytest.fail(f"no {VENV}/bin/python: run `bash scripts/setup.sh` first")
    work = parent / "acrobot-mj"
    shutil.copytree(REPO, work, ignore=shutil.ignore_patterns(*NOT_COPIED), symlinks=True)
    (work / ".venv").symlink_to(VENV, target_is_directory=True)
    # scripts/setup.sh re-installs when its stamp is missing or older than pyproject.toml; the copy must never
    # install itself into the shared .venv (the copy is deleted after the test)
    stamp = VENV / ".acrobot-mj-installed"
    if not stamp.exists():
        pytest.fail(f"{VENV} was not made by scripts/setup.sh (no {stamp.name}): run `bash scripts/setup.sh`")
    t = stamp.stat().st_mtime_ns
    if (work / "pyproject.toml").stat().st_mtime_ns >= t:
        os.utime(work / "pyproject.toml", ns=(t - 10**9, t - 10**9))
    return work


def _run_timed(argv, cwd, timing_name, env=None) -> subprocess.CompletedProcess:
    """``subprocess.run`` with captured text output and TIMEOUT; prints the wall time (seen with -s or -rP)."""
    t0 = time.perf_counter()
    try:
        run = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT, env=env)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{timing_name}: no result within {TIMEOUT} s")
    print(f"README {timing_name}: {time.perf_counter() - t0:.1f} s")
    return run


class ReadmeRuns:
    """``runs(command) -> (CompletedProcess, folder)``: a README command run literally (``bash -c COMMAND``) in a
    fresh copy of the checkout, once per session; tests/test_readme.py checks every such run, and a test of the
    same command elsewhere makes its own assertions on the same run instead of starting another one.

    Once per session is once per pytest-xdist worker: every test reading a run carries
    ``pytest.mark.xdist_group(test_readme.run_group(command))``, so that they all run on one worker."""

    timed = staticmethod(_run_timed)

    def __init__(self, factory):
        self._factory, self._runs = factory, {}

    def __call__(self, command: str, env=None):
        key = command.partition(" #")[0].strip()
        if key not in self._runs:
            work = _checkout_copy(self._factory.mktemp("readme"))
            self._runs[key] = (_run_timed(["bash", "-c", command], work, key, env), work)
        return self._runs[key]


@pytest.fixture(scope="session")
def readme_runs(tmp_path_factory):
    return ReadmeRuns(tmp_path_factory)


@pytest.fixture
def checkout_copy(tmp_path):
    """A fresh copy of the checkout (see tests/test_readme.py) with .venv linked; returns its path."""
    return _checkout_copy(tmp_path)


@pytest.fixture(scope="session")
def display_env():
    """The environment for a command that opens a window (``acrobot-mj view``): this one with DISPLAY set to a
    virtual X server (Xvfb, started on a free display number for the session) and MUJOCO_GL unset (the viewer
    uses GLFW). Without Xvfb the test is skipped, except in CI (CI=true), where it fails: CI must run it."""
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        message = "Xvfb is not installed (scripts/setup.sh installs the Debian package xvfb when run as root)"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(message)
        pytest.skip(message)
    read, write = os.pipe()
    server = subprocess.Popen([xvfb, "-displayfd", str(write), "-screen", "0", "1280x720x24", "-nolisten", "tcp"],
                              pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write)
    with os.fdopen(read) as pipe:
        number = pipe.readline().strip()  # Xvfb writes the display number once it accepts connections
    if not number:
        pytest.fail(f"Xvfb did not start (exit status {server.wait(10)})")
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "WAYLAND_DISPLAY")}
    env["DISPLAY"] = f":{number}"
    yield env
    server.terminate()
    try:
        server.wait(10)
    except subprocess.TimeoutExpired:  # pragma: no cover
        server.kill()
        server.wait()
