from acrobot_mj.viz import gl
from acrobot_mj.errors import RenderError

# MuJoCo reads MUJOCO_GL once, at its first import: choose the offscreen backend (EGL, then OSMesa) before that.
# Without one, only the render tests fail, with this message (tests/test_render.py).
try:
    GL_BACKEND, GL_ERROR = gl.ensure_backend(), None
except RenderError as exc:  # pragma: no cover - CI installs the GL libraries (scripts/setup.sh)
    GL_BACKEND, GL_ERROR = None, exc

import mujoco
import numpy as np
import pytest

from acrobot_mj.arm.model import Handles, load


@pytest.fixture
def rng():
    return np.random.default_rng(20261214)


@pytest.fixture(scope="module")
def mj():
    """(model, data, handles) of the shipped paper model."""
    m = load()
    return m, mujoco.MjData(m), Handles.of(m)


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
    (tests/test_cli.py::test_the_console_script_is_main checks it on examples); every command of README.md also
    runs as a real process (tests/test_readme.py). An exception escaping ``main`` fails the test, as its traceback
    on stderr would fail the check for one line. Costs no interpreter start, no imports and no compilation.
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
