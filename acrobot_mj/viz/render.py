"""Offscreen MP4 videos and PNG stills of a logged swing-up, with MuJoCo's renderer (EGL or OSMesa).

The physics runs at its own timestep (:func:`~acrobot_mj.sim.runner.simulate`); the video samples the log at its
frame rate: frame ``k`` shows the log sample nearest to ``t = k / fps`` [s], so the video plays in real time.
Each frame shows the whole arm from the side camera in a render-only scene (:func:`scene_model`: a gradient sky,
a floor with a faint grid, a stand at the shoulder and a faint ghost of the arm at ``q = 0``, the upright target),
the path of the endpoint over the last ``trail`` seconds as a trail that fades out (like the paper's Fig. 6), and
an overlay with the time, the controller's phase (its own ``phases`` names) and the motor torque [N m] as a
number and a bar on a labelled scale (one scale for every panel of :func:`render_side_by_side`).

Use it from Python or a notebook::

    from acrobot_mj.viz import render
    from acrobot_mj.controllers.paper import HybridController
    from acrobot_mj.sim.runner import simulate
    from acrobot_mj.controllers.trajectory import PAPER_26

    log = simulate(HybridController(PAPER_26), duration=8.0).log
    render.render_video(log, "swingup.mp4")             # H.264, yuv420p, 768x432, 30 frames/s
    first = next(render.frames(log, width=320, height=180))  # (180, 320, 3) uint8
    render.show_video(log, width=320, height=180)       # in a Jupyter notebook: the video inline

Videos are written and shown with mediapy and read back with imageio, both through ffmpeg: the ``ffmpeg`` on
the PATH if there is one, else the binary that imageio-ffmpeg installs with pip. Stills are PNG files written by
imageio; the overlay's text is drawn with Pillow.

The OpenGL backend is chosen by :func:`acrobot_mj.viz.gl.ensure_backend` before ``mujoco`` is imported; this
module therefore imports ``mujoco`` (and the modules that import it) only inside its functions.
"""

from __future__ import annotations

import contextlib
import gc
import math
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Iterator

import numpy as np

from acrobot_mj.errors import ParameterError, RenderError
from acrobot_mj.viz.gl import ensure_backend, install_hint
from acrobot_mj.arm.params import PAPER, AcrobotParams
from acrobot_mj.controllers.paper import HybridController
from acrobot_mj.controllers.trajectory import PAPER_26
from acrobot_mj.files import atomic_write
from acrobot_mj.viz.style import controller_color

if TYPE_CHECKING:  # pragma: no cover
    from acrobot_mj.sim.runner import SimLog

__all__ = [
    "WIDTH",
    "HEIGHT",
    "FPS",
    "PANEL_WIDTH",
    "PANEL_HEIGHT",
    "CAMERA",
    "TRAIL",
    "scene_model",
    "common_torque_scale",
    "nice_ceiling",
    "bar_lengths",
    "phase_label",
    "check_options",
    "frame_times",
    "key_times",
    "FrameRenderer",
    "frames",
    "write_png",
    "probe_video",
    "read_frames",
    "show_video",
    "VideoInfo",
    "render_video",
    "render_side_by_side",
    "BenchResult",
    "benchmark_fps",
]

#: the overlay lists every motor's torque up to this many motors, else the largest (the bars show each)
TORQUES_LISTED = 3
#: the overlay's box takes at most this fraction of the frame's width
OVERLAY_WIDTH = 0.6
WIDTH, HEIGHT = 768, 432  #: default frame size [pixels] (16:9; the pixels of 640 x 480 within 8 %, so the render speed is kept)
PANEL_WIDTH, PANEL_HEIGHT = 384, 432  #: default panel size of :func:`render_side_by_side` [pixels] (two: 16:9)
FPS = 30.0  #: default frame rate [frames/s]
CAMERA = "side"  #: default camera (frames the whole 3 m arm in every pose)
TRAIL = 1.5  #: default length of the endpoint trail [s]
MIN_SIZE = 16  #: smallest frame side [pixels]
MAX_SIZE = 16384  #: largest frame side the command line parses [pixels] (the model's buffer is the real limit)
MAX_FPS = 240.0  #: largest frame rate [frames/s]
TRAIL_DT = 0.01  #: spacing of the trail's points [s]
TRAIL_DEPTH = 0.3  #: the trail is pushed this far behind the tip along the camera ray [m] (same image point)

# the render-only scene (scene_model); colours are sRGB in [0, 1]
WALL_RGB = (0.70, 0.72, 0.76)  #: the back wall's material (lit by the model's lights; no texture, no skybox: in software
#: OpenGL either costs more than the whole arm)
WALL_BEHIND = 0.7  #: the wall is this many camera distances behind the arm's plane
WALL_ASPECT = 3.0  #: the wall fills frames up to this width / height
FLOOR_RGB = (0.90, 0.91, 0.92)  #: floor colour
GRID_RGB = (0.74, 0.76, 0.80)  #: floor grid lines, every GRID_STEP
GRID_STEP = 0.5  #: floor grid spacing [m]
FLOOR_EMISSION = 0.3  #: the floor's own light (a grazing view of a lit plane is dark otherwise)
FLOOR_GAP = 0.4  #: the floor is this far below the lowest point the arm can reach [m]
STAND_RGB = (0.36, 0.38, 0.42)  #: the stand that holds the shoulder
GHOST_ALPHA = 0.25  #: opacity of the ghost of the arm at q = 0 (the upright target), in the links' colours
GHOST_DEPTH = 0.35  #: the ghost is drawn this far behind the arm's plane [m] (never in front of a link)

TRAIL_RGB = (0.80, 0.10, 0.10)  #: colour of the trail (the tip site's red); it fades out by transparency
#: colours of the phase names, by phase index (the controller's ``phases`` name them)
PHASE_RGB = ((25, 80, 190), (20, 135, 60), (185, 70, 20), (120, 60, 160))
_TEXT_RGB = (30, 30, 30)
_TICK_RGB = (90, 90, 90)
TITLE_WIDTH = 0.42  #: the title is broken into lines no wider than this fraction of the frame
_PANEL_ALPHA = 0.6  #: opacity of the white panel behind the overlay text
X264_CRF = 20  #: H.264 quality: libx264's constant rate factor (0 = lossless .. 51)
#: further ffmpeg options for libx264: speed preset, MP4 index at the front (plays while loading)
X264_OPTIONS = ("-preset", "veryfast", "-movflags", "+faststart")
READBACK_TOL = 12.0  #: largest mean |difference| [0-255] between the last frame rendered and the one read back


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


def _nearest(t_log: np.ndarray, t) -> np.ndarray:
    """Index of the log sample nearest to each time in ``t`` (t_log increasing)."""
    t = np.asarray(t, dtype=float)
    i = np.clip(np.searchsorted(t_log, t), 1, len(t_log) - 1)
    return np.where(np.abs(t_log[i - 1] - t) <= np.abs(t_log[i] - t), i - 1, i)


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except (TypeError, ImportError):  # pragma: no cover - Pillow without FreeType: fixed-size bitmap font
        return ImageFont.load_default()


def scene_model(arm, *, fixed_cameras: bool = False) -> "mujoco.MjModel":
    """The model the videos draw: :func:`acrobot_mj.arm.mjcf.mjcf` of ``arm`` with render-only scenery.

    Added to the world body (none of it moves, has mass or collides: ``contype = conaffinity = 0``): a plain back
    wall WALL_BEHIND x the camera distance behind the arm, a floor FLOOR_GAP [m] below the arm's reach with a faint
    grid every GRID_STEP [m] up to the wall, a stand from the floor up to the shoulder behind the arm, and a faint
    ghost of the arm at ``q = 0`` (the upright target) GHOST_DEPTH [m] behind the arm's plane. The arm's bodies,
    joints and inertias are those of the physics model, so its mass matrix, bias forces and accelerations are the
    same bit for bit. The wall replaces the skybox, which costs more than the whole arm in software OpenGL.
    ``fixed_cameras`` as in :func:`~acrobot_mj.arm.mjcf.mjcf` (the two-link models of
    :func:`acrobot_mj.arm.model.mjcf` keep the paper's framing).
    """
    import mujoco

    from acrobot_mj.arm.mjcf import mjcf  # MUJOCO_GL: mujoco loads when the scene is made, after the OpenGL backend is chosen

    spec = mujoco.MjSpec.from_string(mjcf(arm, fixed_cameras=fixed_cameras))
    cam = spec.camera(CAMERA)
    distance = float(np.linalg.norm(cam.pos))  # [m] from the camera to the arm's plane
    wall_y = WALL_BEHIND * distance  # [m]
    half_h = 1.1 * (distance + wall_y) * math.tan(math.radians(cam.fovy) / 2)  # the wall fills the view ...
    half_w = WALL_ASPECT * half_h  # ... up to this aspect ratio
    floor = -(arm.reach + FLOOR_GAP)  # [m]
    tex2d, builtin = mujoco.mjtTexture.mjTEXTURE_2D, mujoco.mjtBuiltin
    spec.add_texture(name="grid", type=tex2d, builtin=builtin.mjBUILTIN_CHECKER, mark=mujoco.mjtMark.mjMARK_EDGE,
                     rgb1=FLOOR_RGB, rgb2=FLOOR_RGB, markrgb=GRID_RGB, width=256, height=256)
    rgb = mujoco.mjtTextureRole.mjTEXROLE_RGB
    spec.add_material(name="wall", rgba=[*WALL_RGB, 1.0], specular=0.0, shininess=0.0)
    grid = spec.add_material(name="floor", texuniform=True, texrepeat=[0.5 / GRID_STEP] * 2, emission=FLOOR_EMISSION,
                             specular=0.0, shininess=0.0)
    grid.textures[rgb] = "grid"
    spec.add_material(name="stand", rgba=[*STAND_RGB, 1.0], specular=0.2)
    world, plane, box = spec.worldbody, mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_BOX
    static = {"contype": 0, "conaffinity": 0, "group": 0}
    # plane size[2] is the spacing of the quads a plane is drawn with: a few large quads are the fastest
    world.add_geom(name="wall", type=plane, size=[half_w, half_h, half_h], pos=[0, wall_y, 0],
                   euler=[math.pi / 2, 0, 0], material="wall", **static)
    near = -0.5 * distance  # [m]: the floor starts behind the camera
    world.add_geom(name="floor", type=plane, size=[half_w, (wall_y - near) / 2, half_w / 4],
                   pos=[0, (wall_y + near) / 2, floor], material="floor", **static)
    world.add_geom(name="stand_post", type=box, size=[0.05, 0.05, -floor / 2], pos=[0, 0.22, floor / 2],
                   material="stand", **static)
    world.add_geom(name="stand_foot", type=box, size=[0.45, 0.3, 0.04], pos=[0, 0.22, floor + 0.04],
                   material="stand", **static)
    z = 0.0
    for i, link in enumerate(arm.links):  # each link's capsule, in its own colour made faint, stacked upright
        geom = spec.geom(f"link{i + 1}")
        ghost = spec.add_material(name=f"ghost{i + 1}", rgba=[*spec.material(geom.material).rgba[:3], GHOST_ALPHA],
                                  specular=0.0)
        world.add_geom(name=ghost.name, type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=geom.size,
                       fromto=[0, GHOST_DEPTH, z, 0, GHOST_DEPTH, z + link.length], material=ghost.name, **static)
        z += link.length
    return spec.compile()


def common_torque_scale(logs) -> float:
    """The torque [N m] a full half-bar stands for, one for all ``logs``: their peak |torque| rounded up to
    1, 2, 2.5 or 5 x 10^k N m (see :func:`nice_ceiling`)."""
    return nice_ceiling(max(float(np.max(np.abs(lg.tau))) for lg in logs))


def nice_ceiling(x: float) -> float:
    """The smallest of 1, 2, 2.5, 5 x 10^k that is >= x (x > 0; 1 for x <= 0 or not finite)."""
    if not (x > 0 and math.isfinite(x)):
        return 1.0
    k = math.floor(math.log10(x))
    for step in (1.0, 2.0, 2.5, 5.0, 10.0):
        if step * 10.0 ** k >= x * (1 - 1e-12):
            return step * 10.0 ** k
    return 10.0 ** (k + 1)  # pragma: no cover - the loop returns at 10 x 10^k


def bar_lengths(tau, scale: float, half: int) -> np.ndarray:
    """Signed lengths [pixels] of the torque bars of torques ``tau`` [N m]: ``half`` pixels stand for ``scale``
    [N m], so a bar's length is proportional to its torque (clipped at +-half)."""
    frac = np.clip(np.atleast_1d(np.asarray(tau, dtype=float)) / float(scale), -1.0, 1.0)
    return np.rint(half * frac).astype(int)


def phase_label(log: "SimLog", i: int) -> str:
    """The name of the phase of log sample ``i``: the controller's own ``phases`` name, as the log keeps it."""
    k = int(log.phase[i])
    return str(log.phases[k]) if 0 <= k < len(log.phases) else f"phase {k}"


def _format_torque(tau: float) -> str:
    """A torque [N m] with its sign and one decimal (none from 1000 N m on); never "-0.0"."""
    tau = 0.0 if round(tau, 1) == 0 else tau
    return f"{tau:+.1f}" if abs(tau) < 1000 else f"{tau:+.0f}"


class FrameRenderer:
    """Draws frames of one logged run; reuses one MuJoCo offscreen renderer. Close it (or use ``with``).

    Args:
      log: the run (:class:`~acrobot_mj.sim.runner.SimLog`).
      width, height: frame size [pixels] (see :func:`check_options`).
      camera: camera name, one of :data:`acrobot_mj.arm.model.CAMERAS`.
      params: the parameters of the simulated arm (lengths set the picture).
      arm: instead of ``params``, any :class:`~acrobot_mj.arm.description.Arm` (all links drawn); the log's z
        then holds its 2n entries and tau one column per motor.
      trail: length of the fading endpoint trail [s]; 0 draws none.
      overlay: draw time, phase and torque in the top-left corner.
      title: optional text in the bottom-left corner (e.g. the controller), in ``color``.
      color: the controller's colour, sRGB in [0, 1], for the title and the torque bar (default the paper's
        method's, :func:`acrobot_mj.viz.style.controller_color`).
      torque_scale: the torque [N m] a full half-bar stands for (default: the log's peak |torque| rounded up by
        :func:`nice_ceiling`); give panels shown together one scale (:func:`common_torque_scale`).

    Raises:
      RenderError: no offscreen OpenGL backend (see :func:`acrobot_mj.viz.gl.ensure_backend`).
    """

    def __init__(self, log: "SimLog", *, width: int = WIDTH, height: int = HEIGHT, camera: str = CAMERA,
                 params: AcrobotParams = PAPER, trail: float = TRAIL, overlay: bool = True,
                 title: str | None = None, arm=None, color=None, torque_scale: float | None = None):
        ensure_backend()
        import mujoco

        from acrobot_mj.arm.model import Handles, simulated_arm  # MUJOCO_GL: mujoco loads when the scene is made, after the OpenGL backend is chosen
        self.model = scene_model(simulated_arm(params), fixed_cameras=True) if arm is None else scene_model(arm)
        arm = simulated_arm(params) if arm is None else arm
        h = Handles.of(self.model, arm)
        self._qpos, self._tip = h.qpos, h.tip
        check_options(width=width, height=height, camera=camera, trail=trail, model=self.model)
        if torque_scale is not None and not (isinstance(torque_scale, (int, float, np.number))
                                             and 0 < torque_scale < math.inf):
            raise ParameterError(f"torque_scale must be a finite number > 0 N m, got {torque_scale!r}")
        self.log, self.width, self.height, self.trail = log, width, height, float(trail)
        self.overlay, self.title = overlay, title
        rgb = controller_color("paper") if color is None else tuple(float(c) for c in color)
        self.color = tuple(int(round(255 * c)) for c in rgb)
        self._fixed_scale = None if torque_scale is None else float(torque_scale)
        self._mujoco = mujoco
        self.data = mujoco.MjData(self.model)
        self._camera = camera
        # the cameras are fixed to the world: place them once (mj_kinematics does not, mj_camlight does)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        cam = int(self.model.camera(camera).id)
        self._cam_pos = self.data.cam_xpos[cam].copy()
        self._cam_mat = self.data.cam_xmat[cam].copy()
        try:
            self._renderer = mujoco.Renderer(self.model, height, width)
        except Exception as exc:  # the backend was chosen but cannot make a context
            first = (str(exc).strip().splitlines() or [""])[0]
            raise RenderError(f"MuJoCo cannot open an offscreen renderer with MUJOCO_GL={ensure_backend()!r}"
                              f" ({type(exc).__name__}: {first}); {install_hint()}, or unset MUJOCO_GL to pick"
                              " a working backend automatically") from exc
        flags = self._renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False  # shadows cost 2/3 of the frame time in software GL
        flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False  # hidden by the wall (scene_model)
        self._layout(len(arm.active))
        self.set_log(log)

    def set_log(self, log, *, peak_torque: float | None = None) -> None:
        """Draw from ``log`` from now on (same arm and options), e.g. the latest samples of a live simulation.

        The torque bar's scale stays the ``torque_scale`` the renderer was made with, if any; else it is
        ``peak_torque`` [N m] (default the log's peak |torque|) rounded up by :func:`nice_ceiling`.
        """
        self.log = log
        if self._fixed_scale is not None:
            self.torque_scale = self._fixed_scale
        else:
            self.torque_scale = nice_ceiling(float(np.max(np.abs(log.tau))) if peak_torque is None
                                             else float(peak_torque))
        self._trail_t, self._trail_p = self._trail_points()

    # --- geometry -------------------------------------------------------------------------------------

    def _pose(self, i: int) -> None:
        """Set the arm to log sample ``i`` (positions only) and run the kinematics."""
        self.data.qpos[self._qpos] = self.log.z[i, :self._qpos.shape[0]]
        self._mujoco.mj_kinematics(self.model, self.data)

    def _behind(self, p: np.ndarray) -> np.ndarray:
        """Points moved TRAIL_DEPTH farther from the camera along its rays: same pixels, drawn behind the arm."""
        ray = p - self._cam_pos
        return p + ray * (TRAIL_DEPTH / np.linalg.norm(ray, axis=-1, keepdims=True))

    def _trail_points(self) -> tuple[np.ndarray, np.ndarray]:
        """Times [s] and world positions [m] of the tip every TRAIL_DT, shape (k,) and (k, 3)."""
        t = np.arange(self.log.t[0], self.log.t[-1] + 1e-12, TRAIL_DT)
        idx = _nearest(self.log.t, t)
        p = np.empty((len(t), 3))
        for j, i in enumerate(idx):
            self._pose(int(i))
            p[j] = self.data.site_xpos[self._tip]
        return self.log.t[idx], self._behind(p)

    def _add_trail(self, t: float, tip: np.ndarray) -> None:
        """Line segments through the tip's positions of the last ``trail`` seconds, fainter and thinner with age."""
        mujoco, scene = self._mujoco, self._renderer.scene
        lo, hi = np.searchsorted(self._trail_t, [t - self.trail, t], side="right")
        pts = np.vstack([self._trail_p[lo:hi], self._behind(tip)[None]])
        times = np.append(self._trail_t[lo:hi], t)
        n = min(len(pts) - 1, scene.maxgeom - scene.ngeom)
        if n <= 0:
            return
        pts, times = pts[-n - 1:], times[-n - 1:]
        fade = np.clip(1.0 - (t - 0.5 * (times[:-1] + times[1:])) / self.trail, 0.0, 1.0)
        rgba = np.empty((n, 4), np.float32)
        rgba[:, :3], rgba[:, 3] = TRAIL_RGB, fade
        width = 1.0 + (max(1.0, 3.0 * self.height / 480) - 1.0) * fade  # [pixels]
        line, zeros, eye = mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.eye(3).ravel()
        for k in range(n):
            g = scene.geoms[scene.ngeom]
            scene.ngeom += 1
            mujoco.mjv_initGeom(g, line, zeros, zeros, eye, rgba[k])
            mujoco.mjv_connector(g, line, width[k], pts[k], pts[k + 1])

    # --- frames ---------------------------------------------------------------------------------------

    def render(self, t: float) -> np.ndarray:
        """The frame at time ``t`` [s] (the log sample nearest to it), shape (height, width, 3), uint8 RGB."""
        i = int(_nearest(self.log.t, t))
        self._pose(i)
        self._renderer.update_scene(self.data, self._camera)
        if self.trail > 0:
            self._add_trail(float(self.log.t[i]), self.data.site_xpos[self._tip].copy())
        pixels = self._renderer.render()
        if self.overlay:
            self._draw_overlay(pixels, i)
        if self.title:
            self._draw_title(pixels)
        return pixels

    def _layout(self, n_motors: int) -> None:
        """Fonts and the overlay's box [pixels], from the frame height and the number of motors."""
        h = self.height
        self._font = _font(max(10, round(h / 24)))
        self._small = _font(max(9, round(h / 34)))
        self._font_px = getattr(self._font, "size", 11)  # [pixels]; 11: Pillow's bitmap font
        small_px = getattr(self._small, "size", 11)
        size = self._font_px
        self._margin, self._line, self._pad = round(h / 40), round(size * 1.3), max(2, round(size * 0.45))
        self._stroke = max(1, round(h / 360))
        # the box takes at most OVERLAY_WIDTH of the frame's width: the torques are listed where they fit
        cap = int(OVERLAY_WIDTH * self.width) - 2 * (self._margin + self._pad)
        self._list_torques = True
        self._list_torques = self._font.getlength(FrameRenderer._torque_text(self, [-888.8] * n_motors)) <= cap
        sample = FrameRenderer._torque_text(self, [-888.8] * n_motors)
        self._torque_font = self._font if self._font.getlength(sample) <= cap else self._small
        inner = max(self._torque_font.getlength(sample), self._small.getlength("-2500      0     +2500 N m"))
        self._inner = min(int(math.ceil(inner)), cap)
        self._half = self._inner // 2
        # the bars take at most a seventh of the frame's height, however many motors
        self._bar_h = max(1, min(max(3, round(h / 70)), int(h / 7 / (1.5 * n_motors))))
        bars = n_motors * self._bar_h + (n_motors - 1) * max(1, self._bar_h // 2)
        self._bars_y = self._pad + 3 * self._line + round(0.2 * self._line)
        self._ticks_y = self._bars_y + bars + max(2, round(0.25 * self._line))
        box_h = self._ticks_y + round(small_px * 1.25) + self._pad
        self._box = (self._margin, self._margin, min(self.width, self._margin + self._inner + 2 * self._pad),
                     min(h, self._margin + box_h))

    def _torque_text(self, taus) -> str:
        """The overlay's torque line [N m]: every motor's torque for up to :data:`TORQUES_LISTED` motors where the
        line fits the box, else the largest in magnitude and its motor (the bars show every one)."""
        taus = [float(v) for v in taus]
        if len(taus) == 1:
            return f"torque {_format_torque(taus[0])} N m"
        if len(taus) <= TORQUES_LISTED and getattr(self, "_list_torques", True):
            return "torques " + ", ".join(_format_torque(v) for v in taus) + " N m"
        k = max(range(len(taus)), key=lambda j: abs(taus[j]))
        return f"max {_format_torque(taus[k])} N m (motor {k + 1}/{len(taus)})"

    def _panel(self, pixels: np.ndarray, box) -> "Image.Image":
        """The region ``box`` = (x0, y0, x1, y1) of ``pixels`` lightened by a white panel, as a PIL image."""
        from PIL import Image

        x0, y0, x1, y1 = box
        region = pixels[y0:y1, x0:x1].astype(np.float32)
        region += (255.0 - region) * _PANEL_ALPHA
        return Image.fromarray(region.astype(np.uint8))

    def _draw_overlay(self, pixels: np.ndarray, i: int) -> None:
        """Time, phase name and torques with their bars, in place in the top-left box of ``pixels``."""
        from PIL import ImageDraw

        x0, y0, x1, y1 = self._box
        img = self._panel(pixels, self._box)
        draw = ImageDraw.Draw(img)
        pad, line, font = self._pad, self._line, self._font
        taus = np.atleast_1d(np.asarray(self.log.tau[i], dtype=float))
        k = int(self.log.phase[i])
        draw.text((pad, pad), f"t = {self.log.t[i]:5.2f} s", fill=_TEXT_RGB, font=font)
        draw.text((pad, pad + line), phase_label(self.log, i), fill=PHASE_RGB[k % len(PHASE_RGB)], font=font)
        text = self._torque_text(taus)
        draw.text((pad, pad + 2 * line), text, fill=_TEXT_RGB, font=self._torque_font)
        # one bar per motor, zero in the middle; half the bar's width stands for torque_scale
        cx, bh = pad + self._half, self._bar_h
        for j, length in enumerate(bar_lengths(taus, self.torque_scale, self._half)):
            y = self._bars_y + j * (bh + max(1, bh // 2))
            draw.rectangle([pad, y, pad + 2 * self._half, y + bh - 1], fill=(232, 232, 232))
            if length:
                draw.rectangle([min(cx, cx + length), y, max(cx, cx + length), y + bh - 1], fill=self.color)
            draw.line([cx, y - 1, cx, y + bh], fill=_TICK_RGB)
        s = f"{self.torque_scale:g}"
        ty = self._ticks_y
        draw.text((pad, ty), f"-{s}", fill=_TICK_RGB, font=self._small)
        draw.text((cx, ty), "0", fill=_TICK_RGB, font=self._small, anchor="ma")
        draw.text((pad + 2 * self._half, ty), f"+{s} N m", fill=_TICK_RGB, font=self._small, anchor="ra")
        pixels[y0:y1, x0:x1] = np.asarray(img)

    def _title_lines(self) -> list:
        """The title broken at spaces into lines of at most TITLE_WIDTH x the frame width (the stand stays clear)."""
        words, lines = self.title.split(" "), []
        limit = TITLE_WIDTH * self.width - 2 * self._pad
        for word in words:
            if lines and self._font.getlength(f"{lines[-1]} {word}") <= limit:
                lines[-1] = f"{lines[-1]} {word}"
            else:
                lines.append(word)
        return lines

    def _draw_title(self, pixels: np.ndarray) -> None:
        """The title in the controller's colour, in place in the bottom-left corner of ``pixels``."""
        from PIL import ImageDraw

        m, pad = self._margin, self._pad
        lines = self._title_lines()
        width = int(math.ceil(max(self._font.getlength(line) for line in lines))) + 2 * pad
        top = self.height - m - len(lines) * self._line - 2 * pad
        box = (m, max(0, top), min(self.width, m + width), self.height - m)
        img = self._panel(pixels, box)
        ImageDraw.Draw(img).multiline_text((pad, img.height - pad), "\n".join(lines), fill=self.color, font=self._font,
                                           anchor="ld", spacing=self._line - self._font_px, stroke_width=self._stroke,
                                           stroke_fill=(255, 255, 255))
        pixels[box[1]:box[3], box[0]:box[2]] = np.asarray(img)

    def close(self) -> None:
        """Free the OpenGL context (idempotent)."""
        r, self._renderer = getattr(self, "_renderer", None), None
        if r is not None:
            r.close()

    def __enter__(self) -> "FrameRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def frames(log: "SimLog", *, fps: float = FPS, times=None, **options) -> Iterator[np.ndarray]:
    """Frames of ``log`` at :func:`frame_times` (or at ``times`` [s]), each (height, width, 3) uint8 RGB.

    ``options`` go to :class:`FrameRenderer` (width, height, camera, params, trail, overlay, title, color). The
    renderer is closed when the generator is exhausted or closed.
    """
    if times is None:
        check_options(fps=fps)
        times = frame_times(log, fps)
    with FrameRenderer(log, **options) as fr:
        for t in times:
            yield fr.render(float(t))


def write_png(path, pixels: np.ndarray) -> Path:
    """Write an RGB frame (height, width, 3) uint8 as a PNG file (imageio), atomically; returns the path."""
    import imageio.v3 as iio

    return atomic_write(path, lambda tmp: iio.imwrite(tmp, pixels, extension=".png"))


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
                       overlay=overlay, title=title, arm=arm, color=color) as fr:

        _encode(path, (fr.render(float(t)) for t in times), len(times), width=width, height=height, fps=fps,
                progress=progress)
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


def _encode(path: Path, frames_iter, n_frames: int, *, width: int, height: int, fps: float,
            progress: bool = False) -> None:
    """Write ``n_frames`` RGB frames as H.264 yuv420p (mediapy's VideoWriter) into a temporary file, renamed to
    ``path`` only after the file read back (imageio) has the expected codec, pixel format, size and number of
    frames, and its last frame is the last one rendered."""
    import mediapy

    _use_ffmpeg()
    last: list = [None]

    def write(tmp: Path) -> None:
        seq = frames_iter
        if progress:
            from tqdm import tqdm

            seq = tqdm(frames_iter, total=n_frames, desc="render", unit="frame", leave=False)
        writer = mediapy.VideoWriter(tmp, (height, width), fps=fps, codec="libx264", crf=X264_CRF,
                                     encoded_format="yuv420p", ffmpeg_args=[*X264_OPTIONS, "-f", "mp4"])
        with _ffmpeg_errors(path):
            writer.__enter__()
        try:
            for frame in seq:  # rendering errors pass through; the writer's are ffmpeg's
                with _ffmpeg_errors(path):
                    writer.add_image(frame)
                last[0] = frame
        except BaseException:
            with contextlib.suppress(Exception):
                writer.close()
            raise
        with _ffmpeg_errors(path):
            writer.close()
        meta = probe_video(tmp)
        decoded, back = 0, None
        for back in read_frames(tmp):
            decoded += 1
        got = (meta["codec"], meta["pix_fmt"], meta["size"], decoded)
        want = ("h264", "yuv420p", (width, height), n_frames)
        if got != want:
            raise RenderError(f"ffmpeg wrote (codec, pixel format, size, frames) = {got}, expected {want}")
        diff = float(np.abs(back.astype(float) - last[0]).mean()) if n_frames else 0.0
        if diff > READBACK_TOL:
            raise RenderError(f"the last frame read back from {str(path)!r} differs from the one rendered by"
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
                                           title=label, color=colour, torque_scale=scale))
        frames_iter = (np.concatenate([r.render(float(t)) for r in renderers], axis=1) for t in times)
        _encode(path, frames_iter, len(times), width=width * len(logs), height=height, fps=fps, progress=progress)
    finally:
        for r in renderers:
            r.close()
    return VideoInfo(path=path, frames=len(times), fps=float(fps), width=width * len(logs), height=height,
                     duration=len(times) / fps, codec="h264", pix_fmt="yuv420p", stills={},
                     render_seconds=time.perf_counter() - start)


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

    from acrobot_mj.sim.runner import simulate  # MUJOCO_GL: mujoco loads when the scene is made, after the OpenGL backend is chosen
    backend = ensure_backend()
    check_options(width=width, height=height, fps=fps, camera=camera)
    simulate(HybridController(PAPER_26), duration=min(seconds, 0.1))  # warm up (imports, compiled kernels)
    t0 = time.perf_counter()
    log = simulate(HybridController(PAPER_26), duration=seconds).log
    sim_s = time.perf_counter() - t0
    times = frame_times(log, fps)
    with FrameRenderer(log, width=width, height=height, camera=camera) as fr:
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
