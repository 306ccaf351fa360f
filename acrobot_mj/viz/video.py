"""MP4 videos of logged runs: H.264 (yuv420p) written atomically and read back, runs side by side, notebooks.

Videos are written and shown with mediapy and read back with imageio, both through ffmpeg: the ``ffmpeg`` on
the PATH if there is one, else the binary that imageio-ffmpeg installs with pip. The frames are
:class:`acrobot_mj.viz.frames.FrameRenderer`'s, at the times of :func:`acrobot_mj.viz.options.frame_times`.

Use it from Python or a notebook::

    from acrobot_mj.viz import frames, video
    from acrobot_mj.controllers.paper import HybridController
    from acrobot_mj.sim.runner import simulate
    from acrobot_mj.controllers.trajectory import PAPER_26

    log = simulate(HybridController(PAPER_26), duration=8.0).log
    video.render_video(log, "swingup.mp4")                   # H.264, yuv420p, 768x432, 30 frames/s
    first = next(frames.frames(log, width=320, height=180))  # (180, 320, 3) uint8
    video.show_video(log, width=320, height=180)             # in a Jupyter notebook: the video inline
"""

from __future__ import annotations

import contextlib
import gc
try:
    import fcntl
except ImportError:  # not on Windows
    fcntl = None
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Iterator

import numpy as np

from acrobot_mj._deferred import signals_deferred
from acrobot_mj.errors import ParameterError, RenderError
from acrobot_mj.arm.params import PAPER, AcrobotParams
from acrobot_mj.files import atomic_write
from acrobot_mj.viz.frames import FrameRenderer, common_torque_scale, frames, write_png
from acrobot_mj.viz.options import (CAMERA, FPS, HEIGHT, PANEL_HEIGHT, PANEL_WIDTH, TRAIL, WIDTH, check_options,
                                    frame_times)
from acrobot_mj.viz.style import controller_color

if TYPE_CHECKING:  # pragma: no cover
    from acrobot_mj.sim.runner import SimLog

__all__ = ["VideoInfo", "render_video", "render_side_by_side", "show_video", "probe_video", "read_frames"]

X264_CRF = 20  #: H.264 quality: libx264's constant rate factor (0 = lossless .. 51)
#: further ffmpeg options for libx264: speed preset; one encoding thread (the renderer needs the other cores, and
#: x264's frame threads spend about a sixth more CPU for the same file); MP4 index at the front (plays while loading)
X264_OPTIONS = ("-preset", "veryfast", "-threads", "1", "-movflags", "+faststart")
READBACK_TOL = 12.0  #: largest mean |difference| [0-255] between the first frame rendered and the one read back


def _use_ffmpeg() -> None:
    """Point mediapy at imageio-ffmpeg's pip-installed ffmpeg when it finds none itself (none on the PATH)."""
    import mediapy

    if not mediapy.video_is_available():
        import imageio_ffmpeg

        mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())


def show_video(log: "SimLog", *, fps: float = FPS, title: str | None = None, return_html: bool = False,
               **options):
    """Show ``log`` as an inline H.264 video in a Jupyter notebook (``mediapy.show_video``).

    Args:
      log: the run to show; fps: frame rate [frames/s]; title: text above the video.
      return_html: return the HTML (a ``<video>`` element with the MP4 embedded) instead of displaying it.
      options: go to :class:`FrameRenderer` (width, height [pixels], camera, params, trail, overlay, title).

    Returns:
      The HTML string if ``return_html``, else None.
    """
    import mediapy

    check_options(fps=fps)
    _use_ffmpeg()
    return mediapy.show_video(list(frames(log, fps=fps, **options)), fps=fps, title=title, codec="h264",
                              return_html=return_html)


@dataclass(frozen=True)
class VideoInfo:
    """What :func:`render_video` wrote.

    Attributes:
      path: the MP4 file.
      frames: number of frames.
      fps: frame rate [frames/s].
      width, height: frame size [pixels].
      duration: ``frames / fps`` [s].
      codec, pix_fmt: as ffmpeg reads them back from the file ("h264", "yuv420p").
      stills: PNG path -> time of the frame [s].
      render_seconds: wall time of rendering and encoding [s].
    """

    path: Path
    frames: int
    fps: float
    width: int
    height: int
    duration: float
    codec: str
    pix_fmt: str
    stills: dict
    render_seconds: float


def _open_video(path):
    """imageio's ffmpeg reader of an MP4 file, whatever its name ends in (the temporary file ends in .part)."""
    import imageio.v3 as iio

    return iio.imopen(str(path), "r", plugin="FFMPEG", extension=".mp4")


def _reading(path, read):
    """``read()`` with imageio's ffmpeg reader of ``path``; its errors become a one-line RenderError.

    imageio-ffmpeg leaves the pipes of an ffmpeg that ended by itself (at the end of the file, or on an error) to
    the garbage collector, which warns: they are freed here with that warning silenced.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ResourceWarning)
        try:
            return read()
        except (OSError, RuntimeError, ValueError, KeyError) as exc:
            last = (str(exc).strip().splitlines() or [type(exc).__name__])[-1]
        gc.collect()  # the failed reader's frames hold the pipes
    raise RenderError(f"ffmpeg cannot read {str(path)!r} as a video: {last}")


def probe_video(path) -> dict:
    """What ffmpeg reads from a video file (through imageio): ``codec``, ``pix_fmt``, ``size`` (width, height)
    [pixels] and ``frames`` (counted by remuxing the stream, without decoding it).

    Raises:
      RenderError: ffmpeg cannot read the file as a video.
    """
    def read():
        with _open_video(path) as video:
            return video.metadata(), video.legacy_get_reader().count_frames()

    meta, count = _reading(path, read)
    return {"codec": str(meta["codec"]).split()[0], "pix_fmt": str(meta["pix_fmt"]).split("(")[0],
            "size": tuple(int(x) for x in meta["size"]), "frames": int(count)}


def read_frames(path) -> Iterator[np.ndarray]:
    """The decoded frames of a video file (imageio), each (height, width, 3) uint8 RGB.

    Raises:
      RenderError: ffmpeg cannot read the file as a video.
    """
    import imageio.v3 as iio

    frames_in = iio.imiter(str(path), plugin="FFMPEG", extension=".mp4")
    while (frame := _reading(path, lambda: next(frames_in, None))) is not None:
        yield frame


def _read_back(path) -> tuple[tuple, int, np.ndarray]:
    """What ffmpeg reads from the video file ``path`` (imageio-ffmpeg's binary): (codec, pixel format, (width,
    height)), the number of frames (its video packets, counted without decoding them) and the first frame decoded,
    (height, width, 3) uint8 RGB.

    Raises:
      RenderError: ffmpeg cannot read the file as a video.
    """
    import subprocess

    import imageio_ffmpeg

    def read():
        frames_in = imageio_ffmpeg.read_frames(str(path), output_params=["-frames:v", "1"])
        meta = next(frames_in)
        width, height = (int(x) for x in meta["size"])
        first = np.frombuffer(next(frames_in), np.uint8).reshape(height, width, 3)
        frames_in.close()
        run = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-nostats", "-i", str(path), "-map",
                              "0:v:0", "-c", "copy", "-f", "null", "-progress", "pipe:1", "-"],
                             capture_output=True, text=True)
        counts = [line.split("=", 1)[1] for line in run.stdout.splitlines() if line.startswith("frame=")]
        if run.returncode or not counts:
            raise RuntimeError((run.stderr.strip().splitlines() or ["ffmpeg counted no frames"])[-1])
        return (str(meta["codec"]).split()[0], str(meta["pix_fmt"]).split("(")[0], (width, height)), int(counts[-1]), first

    return _reading(path, read)


def render_video(log: "SimLog", path, *, width: int = WIDTH, height: int = HEIGHT, fps: float = FPS,
                 camera: str = CAMERA, params: AcrobotParams = PAPER, trail: float = TRAIL,
                 overlay: bool = True, title: str | None = None, stills: dict | None = None,
                 progress: bool = False, arm=None, color=None) -> VideoInfo:
    """Render ``log`` to an H.264 (yuv420p) MP4 at ``path``, atomically, and optionally PNG stills.

    Frames are rendered and piped to ffmpeg (the binary of imageio-ffmpeg) as they are made, so encoding runs
    in parallel on another core. The video goes to a temporary file in the same folder, is read back
    (codec, pixel format, frame count) and only then renamed to ``path``: an interrupted or failed render
    leaves no file under ``path`` and keeps an existing one.

    Args:
      log: the run to show.
      path: output file ending in ``.mp4``; its folder is created.
      width, height, fps, camera, trail: see :func:`check_options` ([pixels], [frames/s], [s]).
      params: the simulated arm's parameters; arm: any :class:`~acrobot_mj.arm.description.Arm` instead.
      overlay, title, color: see :class:`FrameRenderer`.
      stills: PNG path -> time [s] of frames to save as well, e.g. built from :func:`key_times`.
      progress: show a progress bar (tqdm) on stderr.

    Returns:
      :class:`VideoInfo`.

    Raises:
      ParameterError: a bad option. RenderError: no offscreen backend, or ffmpeg wrote something else.
    """
    path = Path(path)
    check_options(width=width, height=height, fps=fps, camera=camera, trail=trail, path=path)
    stills = {Path(p): float(t) for p, t in (stills or {}).items()}
    for p in stills:
        if p.suffix.lower() != ".png":
            raise ParameterError(f"still files must end in .png, got {str(p)!r}")
    times = frame_times(log, fps)
    start = time.perf_counter()
    with FrameRenderer(log, width=width, height=height, camera=camera, params=params, trail=trail,
                       overlay=overlay, title=title, arm=arm, color=color, incremental=True) as fr:

        _encode(path, (fr.render(float(t)) for t in times), len(times), width=width, height=height, fps=fps,
                progress=progress)
        fr.incremental = False  # a still is its frame drawn whole
        for p, t in stills.items():
            write_png(p, fr.render(t))
    return VideoInfo(path=path, frames=len(times), fps=float(fps), width=width, height=height,
                     duration=len(times) / fps, codec="h264", pix_fmt="yuv420p", stills=stills,
                     render_seconds=time.perf_counter() - start)


@contextlib.contextmanager
def _ffmpeg_errors(path: Path):
    """ffmpeg failing or ending early while writing ``path`` (mediapy's RuntimeError, a broken pipe) -> RenderError."""
    try:
        yield
    except (RuntimeError, BrokenPipeError) as exc:
        detail = (str(exc).strip().splitlines() or [type(exc).__name__])[-1]
        raise RenderError(f"ffmpeg could not write the video {str(path)!r}: {detail}") from exc


def _widen_pipe(writer, size: int) -> None:
    """Make the pipe to ffmpeg hold ``size`` bytes (a frame) where the system allows it (Linux, up to
    /proc/sys/fs/pipe-max-size), so that a frame is handed over while ffmpeg still encodes the one before."""
    if hasattr(fcntl, "F_SETPIPE_SZ"):
        with contextlib.suppress(OSError):  # above the system's limit: the pipe keeps its size
            fcntl.fcntl(writer._proc.stdin.fileno(), fcntl.F_SETPIPE_SZ, size)


def _encode(path: Path, frames_iter, n_frames: int, *, width: int, height: int, fps: float,
            progress: bool = False) -> None:
    """Write ``n_frames`` RGB frames as H.264 yuv420p (mediapy's VideoWriter) into a temporary file, renamed to
    ``path`` only after the file read back (imageio-ffmpeg) has the expected codec, pixel format, size and number
    of frames, and its first frame is the first one rendered."""
    import mediapy

    _use_ffmpeg()
    first: list = [None]

    def write(tmp: Path) -> None:
        seq = frames_iter
        if progress:
            from tqdm import tqdm

            seq = tqdm(frames_iter, total=n_frames, desc="render", unit="frame", leave=False)
        writer = mediapy.VideoWriter(tmp, (height, width), fps=fps, codec="libx264", crf=X264_CRF,
                                     encoded_format="yuv420p", ffmpeg_args=[*X264_OPTIONS, "-f", "mp4"])
        try:
            # a signal is held while ffmpeg starts: cut there, ffmpeg would run on unwaited for and could create
            # the temporary file after its removal
            with signals_deferred(), _ffmpeg_errors(path):
                writer.__enter__()
            _widen_pipe(writer, height * width * 3)
            for frame in seq:  # rendering errors pass through; the writer's are ffmpeg's
                with _ffmpeg_errors(path):
                    writer.add_image(frame)
                if first[0] is None:
                    first[0] = frame
        except BaseException:
            with contextlib.suppress(Exception):
                writer.close()  # waits for ffmpeg, so that it has stopped writing before the file is removed
            raise
        with _ffmpeg_errors(path):
            writer.close()
        (codec, pix_fmt, size), decoded, shown = _read_back(tmp)
        got = (codec, pix_fmt, size, decoded)
        want = ("h264", "yuv420p", (width, height), n_frames)
        if got != want:
            raise RenderError(f"ffmpeg wrote (codec, pixel format, size, frames) = {got}, expected {want}")
        diff = float(np.abs(shown.astype(float) - first[0]).mean())
        if diff > READBACK_TOL:
            raise RenderError(f"the first frame read back from {str(path)!r} differs from the one rendered by"
                              f" {diff:.1f} on average (0-255), more than {READBACK_TOL:g}")

    atomic_write(path, write)


def render_side_by_side(logs, labels, path, *, width: int = PANEL_WIDTH, height: int = PANEL_HEIGHT,
                        fps: float = FPS, camera: str = CAMERA, params: AcrobotParams = PAPER, trail: float = TRAIL,
                        colors=None, progress: bool = False) -> VideoInfo:
    """Two (or more) runs side by side in one MP4, each panel ``width`` x ``height`` [pixels] with its label as title.

    The panels share the clock: frame k shows every run at t = k / fps, up to the shortest run's end. They share
    the torque scale too (:func:`common_torque_scale`), so equal bars are equal torques. ``colors``: one sRGB
    colour per run for its title and torque bar (default :func:`acrobot_mj.viz.style.controller_color` of the
    labels). Two default panels make a 768 x 432 (16:9) frame.
    """
    path = Path(path)
    if len(logs) != len(labels) or len(logs) < 2:
        raise ParameterError(f"need two or more logs with one label each, got {len(logs)} logs, {len(labels)} labels")
    colors = [controller_color(lb, others=list(labels)) for lb in labels] if colors is None else list(colors)
    if len(colors) != len(logs):
        raise ParameterError(f"need one colour per log, got {len(colors)} colours for {len(logs)} logs")
    check_options(width=width * len(logs), height=height, fps=fps, camera=camera, trail=trail, path=path)
    check_options(width=width, height=height, fps=fps, camera=camera, trail=trail)
    shortest = min(logs, key=lambda lg: lg.t[-1])
    times = frame_times(shortest, fps)
    scale = common_torque_scale(logs)
    start = time.perf_counter()
    renderers = []
    try:
        for lg, label, colour in zip(logs, labels, colors):
            renderers.append(FrameRenderer(lg, width=width, height=height, camera=camera, params=params, trail=trail,
                                           title=label, color=colour, torque_scale=scale, incremental=True))
        frames_iter = (np.concatenate([r.render(float(t)) for r in renderers], axis=1) for t in times)
        _encode(path, frames_iter, len(times), width=width * len(logs), height=height, fps=fps, progress=progress)
    finally:
        for r in renderers:
            r.close()
    return VideoInfo(path=path, frames=len(times), fps=float(fps), width=width * len(logs), height=height,
                     duration=len(times) / fps, codec="h264", pix_fmt="yuv420p", stills={},
                     render_seconds=time.perf_counter() - start)
