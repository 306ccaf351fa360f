"""Choose MuJoCo's OpenGL backend for offscreen rendering, before ``mujoco`` is imported.

MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is first imported, so the choice must be made before that:
:func:`ensure_backend` respects a set ``MUJOCO_GL``; when it is unset it probes EGL, then OSMesa, each in a
fresh subprocess (a failing probe cannot poison this process), and sets ``MUJOCO_GL`` to the first that
renders. This module does not import ``mujoco`` itself.
"""

from __future__ import annotations

import os
import subprocess
import sys

from acrobot_mj.errors import RenderError

__all__ = ["BACKENDS", "DEBIAN_PACKAGES", "probe", "install_hint", "check_variable", "ensure_backend",
           "require_rendering"]

#: the offscreen backends tried, in order, when ``MUJOCO_GL`` is unset
BACKENDS = ("egl", "osmesa")
#: Debian/Ubuntu packages that provide each backend (Mesa's software renderer, no GPU needed)
DEBIAN_PACKAGES = {"egl": ("libegl1", "libegl-mesa0", "libgl1-mesa-dri"), "osmesa": ("libosmesa6",)}
#: values of MUJOCO_GL that mujoco 4.0 to 4.2 accepts on Linux besides the offscreen ones (glfw/glx need a display)
_OTHER_VALUES = ("glfw", "glx", "enable", "enabled", "on", "true", "1")
DISABLED_VALUES = ("disable", "disabled", "off", "false", "0")
_RENDERS: set = set()  # backends that rendered a probe frame in this process's environment

_PROBE = (
    "import mujoco\n"
    "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"1\"/></worldbody></mujoco>')\n"
    "r = mujoco.Renderer(m, 16, 16)\n"
    "d = mujoco.MjData(m)\n"
    "mujoco.mj_forward(m, d)\n"
    "r.update_scene(d)\n"
    "r.render()\n"
    "r.close()\n"
)


def probe(backend: str, *, timeout: float = 60.0) -> str | None:
    """Try to render one 16x16 frame with ``MUJOCO_GL=backend`` in a fresh Python subprocess.

    Returns None when it works, else a one-line reason (the last line of the subprocess's error output).

    Args:
      backend: a value for ``MUJOCO_GL`` ("egl", "osmesa", ...).
      timeout: give up after this long [s].
    """
    env = dict(os.environ, MUJOCO_GL=backend)
    try:
        run = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True,
                             timeout=timeout)
    except subprocess.TimeoutExpired:
        return f"no frame within {timeout:g} s"
    if run.returncode == 0:
        return None
    lines = [line.strip() for line in run.stderr.splitlines() if line.strip()]
    reason = lines[-1] if lines else f"exit status {run.returncode}"
    return reason if len(reason) <= 200 else reason[:197] + "..."


def install_hint() -> str:
    """What to install for offscreen rendering on Debian/Ubuntu (one line)."""
    egl, osmesa = (" ".join(DEBIAN_PACKAGES[b]) for b in BACKENDS)
    return f"install the Debian packages with `apt-get install {egl}` (EGL) or `apt-get install {osmesa}` (OSMesa)"


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def check_variable() -> str:
    """The value of ``MUJOCO_GL`` (lower case, "" when unset) if ``import mujoco`` accepts it, else a RenderError.

    ``mujoco`` refuses an unknown value at import with a traceback; this names the value and the allowed ones
    first. "disable" and its synonyms are accepted here: they only forbid rendering.
    """
    value = os.environ.get("MUJOCO_GL", "").strip().lower()
    if value and value not in BACKENDS + _OTHER_VALUES + DISABLED_VALUES:
        raise RenderError(f"MUJOCO_GL={value!r} is not a value MuJoCo accepts; set it to one of"
                          f" {', '.join(BACKENDS + _OTHER_VALUES[:2])} (egl and osmesa render offscreen) or"
                          " disable, or unset it to pick one automatically")
    return value


def ensure_backend() -> str:
    """Make sure MuJoCo will render offscreen; returns the backend name (the value of ``MUJOCO_GL``).

    - ``MUJOCO_GL`` set: respected as it is (it must be a value MuJoCo knows and not "disable").
    - unset, ``mujoco`` not imported yet: EGL, then OSMesa, are probed (:func:`probe`) and ``MUJOCO_GL`` is set
      to the first that works; the choice is kept for the rest of the process.
    - unset, ``mujoco`` already imported: MuJoCo has settled on GLFW, which works only with a display; with
      one, "glfw" is returned, without one this raises.

    Raises:
      RenderError: the variable has an unknown value, no backend works (the message names what was tried
        and the packages to install), or ``mujoco`` was imported too early.
    """
    value = check_variable()
    if value:
        if value in DISABLED_VALUES:
            raise RenderError(f"rendering is disabled by MUJOCO_GL={value!r}; set MUJOCO_GL to one of"
                              f" {', '.join(BACKENDS)} or unset it to pick one automatically")
        return value
    if "mujoco" in sys.modules:
        if _has_display():
            return "glfw"
        raise RenderError("mujoco was imported before an offscreen OpenGL backend was chosen (MUJOCO_GL is unset"
                          " and there is no display); call acrobot_mj.viz.gl.ensure_backend() before the first"
                          " `import mujoco`, or start Python with MUJOCO_GL=egl (or osmesa)")
    tried = []
    for backend in BACKENDS:
        reason = probe(backend)
        if reason is None:
            os.environ["MUJOCO_GL"] = backend
            _RENDERS.add(backend)
            return backend
        tried.append(f"{backend}: {reason}")
    raise RenderError(f"no offscreen OpenGL backend works (tried {'; '.join(tried)}); {install_hint()},"
                      " or set MUJOCO_GL to a backend that works here")


def require_rendering() -> str:
    """:func:`ensure_backend`, and proof that the chosen backend renders: for work that renders only at its end.

    A backend named by ``MUJOCO_GL`` is respected without a test by :func:`ensure_backend`; here it must also
    render one frame (:func:`probe`, once per process), so that a command can refuse before its work instead
    of failing after it. Returns the backend name.

    Raises:
      RenderError: as :func:`ensure_backend`, or the backend cannot render here (the message names it, the
        reason and what to install).
    """
    backend = ensure_backend()
    if backend not in _RENDERS:
        reason = probe(backend)
        if reason is not None:
            raise RenderError(f"MUJOCO_GL={backend!r} cannot render here ({reason}); {install_hint()}, or set"
                              " MUJOCO_GL to a backend that works here (egl, osmesa)")
        _RENDERS.add(backend)
    return backend
