"""Frames of a logged run, rendered offscreen with MuJoCo (EGL or OSMesa), and PNG stills.

Each frame (:class:`FrameRenderer`) shows the whole arm from the side camera in the render-only scene
(:func:`acrobot_mj.viz.scene.scene_model`), the path of the endpoint over the last ``trail`` seconds as a trail
that fades out (like the paper's Fig. 6), and an overlay with the time, the controller's phase (its own
``phases`` names) and the motor torque [N m] as a number and a bar on a labelled scale (one scale for every panel
shown together, :func:`common_torque_scale`). The overlay's text is drawn with Pillow; stills are PNG files
written by imageio. Each frame is drawn anew only in the box of what moves, the arm and its trail
(:class:`acrobot_mj.viz.offscreen.Offscreen`).

The OpenGL backend is chosen by :func:`acrobot_mj.viz.gl.ensure_backend` before ``mujoco`` is imported; this
module therefore imports ``mujoco`` (and the modules that import it) only inside its functions.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Iterator

import numpy as np

from acrobot_mj.errors import ParameterError, RenderError
from acrobot_mj.viz.gl import ensure_backend, install_hint
from acrobot_mj.arm.params import PAPER, AcrobotParams
from acrobot_mj.files import atomic_write
from acrobot_mj.viz.options import CAMERA, FPS, HEIGHT, TRAIL, WIDTH, check_options, frame_times
from acrobot_mj.viz.offscreen import Offscreen
from acrobot_mj.viz.scene import fit_tessellation, scene_model
from acrobot_mj.viz.style import controller_color

if TYPE_CHECKING:  # pragma: no cover
    from acrobot_mj.sim.runner import SimLog

__all__ = ["TORQUES_LISTED", "FrameRenderer", "frames", "write_png", "common_torque_scale", "nice_ceiling",
           "bar_lengths", "phase_label"]

#: the overlay lists every motor's torque up to this many motors, else the largest (the bars show each)
TORQUES_LISTED = 3
#: the overlay's box takes at most this fraction of the frame's width
OVERLAY_WIDTH = 0.6
TRAIL_DT = 0.01  #: spacing of the trail's points [s]
TRAIL_DEPTH = 0.3  #: the trail is pushed this far behind the tip along the camera ray [m] (same image point)

TRAIL_RGB = (0.80, 0.10, 0.10)  #: colour of the trail (the tip site's red); it fades out by transparency
#: colours of the phase names, by phase index (the controller's ``phases`` name them)
PHASE_RGB = ((25, 80, 190), (20, 135, 60), (185, 70, 20), (120, 60, 160))
_TEXT_RGB = (30, 30, 30)
_TICK_RGB = (90, 90, 90)
TITLE_WIDTH = 0.42  #: the title is broken into lines no wider than this fraction of the frame
_PANEL_ALPHA = 0.6  #: opacity of the white panel behind the overlay text
_LEVELS = np.arange(256, dtype=np.float32)
_LIGHTER = (_LEVELS + (255.0 - _LEVELS) * _PANEL_ALPHA).astype(np.uint8)  #: a level [0-255] under the panel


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
      incremental: draw each frame anew only in the box of what moves and of what moved in the frame before, as a
        video's frames are drawn (:class:`~acrobot_mj.viz.offscreen.Offscreen`; then a frame depends on the one
        before by rounding on a few pixels); False: every frame drawn whole, the same whatever came before.

    Raises:
      RenderError: no offscreen OpenGL backend (see :func:`acrobot_mj.viz.gl.ensure_backend`).
    """

    def __init__(self, log: "SimLog", *, width: int = WIDTH, height: int = HEIGHT, camera: str = CAMERA,
                 params: AcrobotParams = PAPER, trail: float = TRAIL, overlay: bool = True,
                 title: str | None = None, arm=None, color=None, torque_scale: float | None = None,
                 incremental: bool = False):
        ensure_backend()
        import mujoco

        from acrobot_mj.arm.model import Handles, simulated_arm  # MUJOCO_GL: mujoco loads when the scene is made, after the OpenGL backend is chosen
        sizes = all(type(v) is int or isinstance(v, np.integer) for v in (width, height))
        frame = (int(width), int(height)) if sizes else None  # check_options below refuses what does not fit
        self.model = (scene_model(simulated_arm(params), fixed_cameras=True, frame=frame) if arm is None
                      else scene_model(arm, frame=frame))
        arm = simulated_arm(params) if arm is None else arm
        h = Handles.of(self.model, arm)
        self._qpos, self._tip = h.qpos, h.tip
        check_options(width=width, height=height, camera=camera, trail=trail, model=self.model)
        if torque_scale is not None and not (isinstance(torque_scale, (int, float, np.number))
                                             and 0 < torque_scale < math.inf):
            raise ParameterError(f"torque_scale must be a finite number > 0 N m, got {torque_scale!r}")
        self.log, self.width, self.height, self.trail = log, width, height, float(trail)
        self.overlay, self.title, self.incremental = overlay, title, bool(incremental)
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
        self.model.vis.quality.shadowsize = 0  # no shadow map: the frames draw no shadows (below)
        self._focal = 0.5 * self.height / math.tan(math.radians(float(self.model.cam_fovy[cam])) / 2)  # [pixels]
        if int(self.model.cam_projection[cam]) == 0:  # a pinhole camera: round geoms with the facets they need
            fit_tessellation(self.model, self.data, self._cam_pos, self._cam_mat, self._focal)
        try:
            self._renderer = Offscreen(self.model, width, height, camera)
        except Exception as exc:  # the backend was chosen but cannot make a context
            first = (str(exc).strip().splitlines() or [""])[0]
            raise RenderError(f"MuJoCo cannot open an offscreen renderer with MUJOCO_GL={ensure_backend()!r}"
                              f" ({type(exc).__name__}: {first}); {install_hint()}, or unset MUJOCO_GL to pick"
                              " a working backend automatically") from exc
        flags = self._renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False  # shadows cost 2/3 of the frame time in software GL
        flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False  # hidden by the wall (scene_model)
        self._scratch, self._slots = mujoco.MjvGeom(), None  # the trail's (_add_trail)
        self._moving(cam)
        self._labels: dict = {}  # the overlay's recurring texts (_label)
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
        self._trail_t, self._trail_p, self._trail_seg = self._trail_points()

    # --- geometry -------------------------------------------------------------------------------------

    def _pose(self, i: int) -> None:
        """Set the arm to log sample ``i`` (positions only) and run the kinematics."""
        self.data.qpos[self._qpos] = self.log.z[i, :self._qpos.shape[0]]
        self._mujoco.mj_kinematics(self.model, self.data)

    def _behind(self, p: np.ndarray) -> np.ndarray:
        """Points moved TRAIL_DEPTH farther from the camera along its rays: same pixels, drawn behind the arm."""
        ray = p - self._cam_pos
        return p + ray * (TRAIL_DEPTH / np.linalg.norm(ray, axis=-1, keepdims=True))

    def _trail_points(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Times [s] and world positions [m] of the tip every TRAIL_DT, shape (k,) and (k, 3), and the position,
        orientation and length of the line from each point to the next, shape (k - 1, 13) (mjv_connector's)."""
        t = np.arange(self.log.t[0], self.log.t[-1] + 1e-12, TRAIL_DT)
        idx = _nearest(self.log.t, t)
        p = np.empty((len(t), 3))
        for j, i in enumerate(idx):
            self._pose(int(i))
            p[j] = self.data.site_xpos[self._tip]
        p = self._behind(p)
        return self.log.t[idx], p, np.array([self._segment(p[j], p[j + 1]) for j in range(len(p) - 1)]).reshape(-1, 13)

    def _segment(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The line from ``a`` to ``b`` [m] as MuJoCo draws it: pos (3), mat (9) and length (1), float32."""
        g, mujoco = self._scratch, self._mujoco
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, 1.0, a, b)
        return np.concatenate([g.pos, g.mat.ravel(), g.size[2:]])

    def _trail_slots(self, first: int, count: int) -> dict:
        """Line geoms in ``scene.geoms[first:first + count]`` and views of their pos, mat, size and rgba as arrays
        (count, 3), (count, 9), (count, 3), (count, 4): the slots are one C array, so one view spans them all.

        The slots stay lines while ``mjv_updateScene`` fills the scene up to ``first`` only (it writes no slot
        beyond its own geoms), so they are set up once, not every frame."""
        mujoco, geoms = self._mujoco, self._renderer.scene.geoms
        line, zeros, eye, rgba = mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.eye(3).ravel(), np.ones(4, np.float32)
        for g in geoms[first:first + count]:
            mujoco.mjv_initGeom(g, line, zeros, zeros, eye, rgba)
        views = {}
        for name in ("pos", "mat", "size", "rgba"):
            head, tail = getattr(geoms[first], name).reshape(-1), getattr(geoms[first + count - 1], name)
            stride = (tail.ctypes.data - head.ctypes.data) // max(1, count - 1)
            if count > 1 and getattr(geoms[first + 1], name).ctypes.data != head.ctypes.data + stride:
                raise RenderError("MuJoCo's scene geoms are not one array")  # pragma: no cover - they are
            views[name] = np.lib.stride_tricks.as_strided(head, (count, head.size), (stride, head.strides[0]))
        return {"first": first, "count": count, **views}

    def _add_trail(self, t: float, tip: np.ndarray) -> None:
        """Line segments through the tip's positions of the last ``trail`` seconds, fainter and thinner with age."""
        scene = self._renderer.scene
        lo, hi = np.searchsorted(self._trail_t, [t - self.trail, t], side="right")
        n = min(hi - lo, scene.maxgeom - scene.ngeom)  # segments, each ending at the next point or at the tip
        if n <= 0:
            return
        times = np.append(self._trail_t[hi - n:hi], t)  # [s] of the points: the segments' ends
        fade = np.clip(1.0 - (t - 0.5 * (times[:-1] + times[1:])) / self.trail, 0.0, 1.0)
        width = 1.0 + (max(1.0, 3.0 * self.height / 480) - 1.0) * fade  # [pixels]
        slots = self._slots
        if slots is None or slots["first"] != scene.ngeom or slots["count"] < n:
            count = min(scene.maxgeom - scene.ngeom, max(n, int(math.ceil(self.trail / TRAIL_DT)) + 2))
            slots = self._slots = self._trail_slots(scene.ngeom, count)
        self._trail_now = np.vstack([self._trail_p[hi - n:hi], self._behind(tip)[None]])
        seg = np.concatenate([self._trail_seg[hi - n:hi - 1],
                              self._segment(self._trail_p[hi - 1], self._behind(tip))[None]])
        slots["pos"][:n] = seg[:, :3]
        slots["mat"][:n] = seg[:, 3:12]
        slots["size"][:n, :2] = width[:, None]
        slots["size"][:n, 2] = seg[:, 12]
        slots["rgba"][:n, :3] = TRAIL_RGB
        slots["rgba"][:n, 3] = fade
        scene.ngeom += n

    def _moving(self, cam: int) -> None:
        """What moves in the frame (the geoms and sites of the arm's bodies) and the camera's pinhole projection."""
        m, option = self.model, self._renderer.option
        shown = np.flatnonzero(np.asarray(option.geomgroup)[np.clip(m.geom_group, 0, 5)])
        sites = np.flatnonzero(np.asarray(option.sitegroup)[np.clip(m.site_group, 0, 5)])
        self._moving_geoms = shown[m.geom_bodyid[shown] != 0]
        self._moving_sites = sites[m.site_bodyid[sites] != 0]
        # a capsule, and the cylinder inside it, is the hull of the spheres at the ends of its axis
        types = m.geom_type[self._moving_geoms]
        rods = np.isin(types, (self._mujoco.mjtGeom.mjGEOM_CAPSULE, self._mujoco.mjtGeom.mjGEOM_CYLINDER))
        self._rods, self._balls = self._moving_geoms[rods], self._moving_geoms[~rods]
        # the scene holds these and nothing else (no decoration of MuJoCo's own): else every frame is drawn whole
        perspective = int(m.cam_projection[cam]) == 0 and not np.any(m.cam_sensorsize[cam])  # a pinhole of fovy
        known = perspective and np.all(m.geom_rbound[self._moving_geoms] > 0)
        self._scene_geoms = len(shown) + len(sites) if known else -1

    def _moving_box(self) -> tuple[int, int, int, int] | None:
        """The box (x0, y0, x1, y1) [pixels, y down] holding the moving geoms and sites (their bounding spheres; a
        capsule's or cylinder's: the spheres at the ends of its axis) and the trail's points, with a margin for
        antialiasing and line width; None if one is behind the camera."""
        m, d, rods = self.model, self.data, self._rods
        axis = d.geom_xmat[rods].reshape(-1, 3, 3)[:, :, 2] * m.geom_size[rods, 1:2]  # centre to end [m]
        centres = np.vstack([d.geom_xpos[rods] + axis, d.geom_xpos[rods] - axis, d.geom_xpos[self._balls],
                             d.site_xpos[self._moving_sites], self._trail_now])
        radii = np.concatenate([m.geom_size[rods, 0], m.geom_size[rods, 0], m.geom_rbound[self._balls],
                                np.linalg.norm(m.site_size[self._moving_sites], axis=1), np.zeros(len(self._trail_now))])
        local = (centres - self._cam_pos) @ self._cam_mat.reshape(3, 3)  # camera frame: x right, y up, looking -z
        depth = -local[:, 2] - radii  # [m] to the nearest point of each sphere
        if not len(depth) or np.any(depth < 1e-3):
            return None
        u = 0.5 * self.width + self._focal * local[:, 0] / -local[:, 2]
        v = 0.5 * self.height - self._focal * local[:, 1] / -local[:, 2]
        r = self._focal * radii / depth + 4 + max(1.0, 3.0 * self.height / 480)  # [pixels]
        return (math.floor(np.min(u - r)), math.floor(np.min(v - r)), math.ceil(np.max(u + r)) + 1,
                math.ceil(np.max(v + r)) + 1)

    # --- frames ---------------------------------------------------------------------------------------

    def render(self, t: float) -> np.ndarray:
        """The frame at time ``t`` [s] (the log sample nearest to it), shape (height, width, 3), uint8 RGB."""
        i = int(_nearest(self.log.t, t))
        self._pose(i)
        self._renderer.update_scene(self.data)
        ngeom, self._trail_now = self._renderer.scene.ngeom, np.empty((0, 3))
        if self.trail > 0:
            self._add_trail(float(self.log.t[i]), self.data.site_xpos[self._tip].copy())
        moving = self.incremental and ngeom == self._scene_geoms
        pixels = self._renderer.render(self._moving_box() if moving else None)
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
        return Image.fromarray(_LIGHTER.take(pixels[y0:y1, x0:x1]))

    def _label(self, img: "Image.Image", xy, text: str, fill, font, anchor=None) -> None:
        """``ImageDraw.text`` of a text that recurs from frame to frame (the same pixels): its glyphs' coverage
        is drawn once and kept, then blended with ``fill`` as Pillow blends text."""
        from PIL import Image, ImageDraw

        key = (xy, text, fill, id(font), anchor, img.size)
        if key not in self._labels:
            if len(self._labels) > 64:  # pragma: no cover - a few labels per renderer
                self._labels.clear()
            mask = Image.new("L", img.size, 0)
            ImageDraw.Draw(mask).text(xy, text, fill=255, font=font, anchor=anchor)
            box = mask.getbbox()
            self._labels[key] = (box, mask.crop(box) if box else None)
        box, mask = self._labels[key]
        if box:
            img.paste(fill, box, mask)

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
        self._label(img, (pad, pad + line), phase_label(self.log, i), PHASE_RGB[k % len(PHASE_RGB)], font)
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
        self._label(img, (pad, ty), f"-{s}", _TICK_RGB, self._small)
        self._label(img, (cx, ty), "0", _TICK_RGB, self._small, anchor="ma")
        self._label(img, (pad + 2 * self._half, ty), f"+{s} N m", _TICK_RGB, self._small, anchor="ra")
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

    ``options`` go to :class:`FrameRenderer` (width, height, camera, params, trail, overlay, title, color;
    ``incremental`` is True unless given). The renderer is closed when the generator is exhausted or closed.
    """
    if times is None:
        check_options(fps=fps)
        times = frame_times(log, fps)
    with FrameRenderer(log, **{"incremental": True, **options}) as fr:
        for t in times:
            yield fr.render(float(t))


def write_png(path, pixels: np.ndarray) -> Path:
    """Write an RGB frame (height, width, 3) uint8 as a PNG file (imageio), atomically; returns the path."""
    import imageio.v3 as iio

    return atomic_write(path, lambda tmp: iio.imwrite(tmp, pixels, extension=".png"))
