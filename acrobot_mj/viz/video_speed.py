"""The speed of the video pipeline on this machine: physics, rendering alone, rendering with encoding."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from acrobot_mj.viz.gl import ensure_backend
from acrobot_mj.controllers.paper import HybridController
from acrobot_mj.controllers.trajectory import PAPER_26
from acrobot_mj.viz.frames import FrameRenderer
from acrobot_mj.viz.options import CAMERA, FPS, HEIGHT, WIDTH, check_options, frame_times
from acrobot_mj.viz.video import render_video

__all__ = ["BenchResult", "benchmark_fps"]


@dataclass(frozen=True)
class BenchResult:
    """Speed of the video pipeline on this machine (:func:`benchmark_fps`).

    Attributes:
      frames: frames rendered per pass; width, height [pixels]; fps: video frame rate [frames/s].
      simulate_seconds: wall time of the physics (1 ms RK4 with the paper's controller) [s].
      render_seconds: wall time of rendering the frames alone (no encoding) [s].
      video_seconds: wall time of :func:`render_video` (render, encode, read back) [s].
      render_fps: frames / render_seconds [frames/s].
      total_fps: frames / (simulate_seconds + video_seconds) [frames/s]; >= fps means faster than real time.
      backend: the MUJOCO_GL backend used.
    """

    frames: int
    width: int
    height: int
    fps: float
    simulate_seconds: float
    render_seconds: float
    video_seconds: float
    render_fps: float
    total_fps: float
    backend: str

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def benchmark_fps(seconds: float = 8.0, *, width: int = WIDTH, height: int = HEIGHT, fps: float = FPS,
                  camera: str = CAMERA) -> BenchResult:
    """Time the (26) swing-up: physics, rendering alone, and rendering + H.264 encoding to a temporary file.

    Args:
      seconds: simulated (and video) duration [s].
      width, height, fps, camera: video options (see :func:`check_options`).
    """
    import tempfile

    backend = ensure_backend()  # before mujoco loads (with the simulator)
    from acrobot_mj.sim.runner import simulate  # MUJOCO_GL: mujoco loads when the scene is made, after the OpenGL backend is chosen
    check_options(width=width, height=height, fps=fps, camera=camera)
    warm = simulate(HybridController(PAPER_26), duration=min(seconds, 0.1)).log  # warm up (imports, kernels)
    with tempfile.TemporaryDirectory() as tmp:  # and the video's imports (mediapy's matplotlib: about 1 s) and ffmpeg
        render_video(warm, Path(tmp) / "warm.mp4", width=64, height=36, fps=fps)
    t0 = time.perf_counter()
    log = simulate(HybridController(PAPER_26), duration=seconds).log
    sim_s = time.perf_counter() - t0
    times = frame_times(log, fps)
    with FrameRenderer(log, width=width, height=height, camera=camera, incremental=True) as fr:
        t0 = time.perf_counter()
        for t in times:
            fr.render(float(t))
        render_s = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        render_video(log, Path(tmp) / "bench.mp4", width=width, height=height, fps=fps, camera=camera)
        video_s = time.perf_counter() - t0
    n = len(times)
    return BenchResult(n, width, height, float(fps), sim_s, render_s, video_s, n / render_s,
                       n / (sim_s + video_s), backend)
