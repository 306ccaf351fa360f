"""The options of a video and of its frames: the defaults, their check, and when the frames sample a log.

The physics runs at its own timestep (:func:`~acrobot_mj.sim.runner.simulate`); a video samples the log at its
frame rate: frame ``k`` shows the log sample nearest to ``t = k / fps`` [s], so the video plays in real time.

:func:`check_options` loads the model (it holds the offscreen buffer's size): it imports ``mujoco`` inside the
function, after the OpenGL backend is chosen (:mod:`acrobot_mj.viz.gl`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from acrobot_mj.errors import ParameterError

if TYPE_CHECKING:  # pragma: no cover
    from acrobot_mj.sim.runner import SimLog

__all__ = ["WIDTH", "HEIGHT", "FPS", "PANEL_WIDTH", "PANEL_HEIGHT", "CAMERA", "TRAIL", "MIN_SIZE", "MAX_SIZE",
           "MAX_FPS", "KEY_TIMES", "check_options", "frame_times", "key_times"]

WIDTH, HEIGHT = 768, 432  #: default frame size [pixels] (16:9)
PANEL_WIDTH, PANEL_HEIGHT = 384, 432  #: default panel size of a side-by-side video [pixels] (two: 16:9)
FPS = 30.0  #: default frame rate [frames/s]
CAMERA = "side"  #: default camera (frames the whole 3 m arm in every pose)
TRAIL = 1.5  #: default length of the endpoint trail [s]
MIN_SIZE = 16  #: smallest frame side [pixels]
MAX_SIZE = 16384  #: largest frame side the command line parses [pixels] (the model's buffer is the real limit)
MAX_FPS = 240.0  #: largest frame rate [frames/s]


def _positive_int(name: str, value, lo: int, hi: int, *, even: bool = False) -> int:
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, bool) and lo <= value <= hi
    if not ok or (even and value % 2):
        what = "an even integer" if even else "an integer"
        extra = " (H.264 in yuv420p needs even sizes)" if even else ""
        raise ParameterError(f"{name} must be {what} from {lo} to {hi}{extra}, got {value!r}")
    return int(value)


def check_options(*, width: int = WIDTH, height: int = HEIGHT, fps: float = FPS, camera: str = CAMERA,
                  trail: float = TRAIL, path=None, model=None) -> None:
    """Validate video options; raises :class:`~acrobot_mj.errors.ParameterError` with a one-line message.

    Args:
      width, height: frame size [pixels]; even, from 16 up to the model's offscreen buffer
        (``<global offwidth=... offheight=...>``, 1920 x 1080 in the shipped model).
      fps: frame rate [frames/s], in (0, 240].
      camera: one of the model's cameras (:data:`acrobot_mj.arm.model.CAMERAS`).
      trail: length of the endpoint trail [s], >= 0.
      path: the output file, which must end in ``.mp4`` (None: not checked).
      model: the compiled model whose buffer size is the limit (default: the shipped model).
    """
    from acrobot_mj.arm import model as model_mod  # MUJOCO_GL: mujoco loads when the scene is made, after the OpenGL backend is chosen

    m = model_mod.load() if model is None else model
    _positive_int("width", width, MIN_SIZE, int(m.vis.global_.offwidth), even=True)
    _positive_int("height", height, MIN_SIZE, int(m.vis.global_.offheight), even=True)
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.number)) or not (0 < fps <= MAX_FPS):
        raise ParameterError(f"fps must be a number in (0, {MAX_FPS:g}] frames/s, got {fps!r}")
    cameras = [m.camera(i).name for i in range(m.ncam)]
    if camera not in cameras:
        raise ParameterError(f"camera must be one of {', '.join(cameras)}; got {camera!r}")
    if isinstance(trail, bool) or not isinstance(trail, (int, float, np.number)) or not (0 <= trail < math.inf):
        raise ParameterError(f"trail must be a finite number >= 0 s, got {trail!r}")
    if path is not None and Path(path).suffix.lower() != ".mp4":
        raise ParameterError(f"the video file must end in .mp4, got {str(path)!r}")


def frame_times(log: "SimLog", fps: float = FPS) -> np.ndarray:
    """Times of the video frames [s]: ``k / fps`` for k = 0 .. N - 1, N = floor(duration x fps).

    The video then lasts ``N / fps`` = the log's duration when that is a whole number of frames.
    """
    duration = float(log.t[-1] - log.t[0])
    n = int(math.floor(duration * fps + 1e-9))
    if n < 1:
        raise ParameterError(f"a {duration:g} s run at {fps:g} frames/s gives no frame; use fps >= {1 / duration:.3g}"
                             " or a longer duration")
    return log.t[0] + np.arange(n) / fps


#: names of the key times of :func:`key_times`
KEY_TIMES = ("start", "switch", "end")


def key_times(log: "SimLog") -> dict[str, float]:
    """Times [s] worth a still: ``start``, ``switch`` (first phase change, if any) and ``end`` of the log
    (the names of :data:`KEY_TIMES`)."""
    out = {"start": float(log.t[0])}
    later = np.flatnonzero(log.phase != log.phase[0])
    if later.size:
        out["switch"] = float(log.t[later[0]])
    out["end"] = float(log.t[-1])
    return out
