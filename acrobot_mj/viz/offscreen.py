"""MuJoCo's offscreen renderer, redrawing only the part of the frame where something moved.

:class:`Offscreen` renders a scene from one fixed camera into a frame it keeps. Given the box [pixels] of what
moves in this frame, it redraws only that box and the box of the previous frame (which uncovers what moved
away), with the camera's frustum cut down to the box, and pastes the pixels into the kept frame: everything
else in the frame stands still, so it keeps its pixels. Software OpenGL (Mesa's llvmpipe) spends its time per
pixel, so a smaller box is a faster frame; the pixels are those of a whole frame up to rounding (at most 1 of
255 on a few pixels).

It imports ``mujoco`` inside its functions, after the OpenGL backend is chosen (:mod:`acrobot_mj.viz.gl`).
"""

from __future__ import annotations

import threading

import numpy as np

__all__ = ["Offscreen", "FULL_FRAME"]

#: a box covering more than this fraction of the frame is drawn as the whole frame
FULL_FRAME = 0.75
#: OpenGL contexts of closed renderers, kept for the next renderer of the same backend and size in the same thread
#: (at most SPARE_CONTEXTS per thread): a new context costs Mesa's llvmpipe ~0.2 s, the shaders compiled afresh
_spare = threading.local()
SPARE_CONTEXTS = 2


def _context(mujoco, width: int, height: int):
    """(an OpenGL context of this size, its key): a spare one of this thread if there is one, else a new one."""
    key = (mujoco.GLContext, width, height)
    spare = _spare.__dict__.setdefault("contexts", [])
    for i, (k, gl) in enumerate(spare):
        if k == key:
            del spare[i]
            return gl, key
    return mujoco.GLContext(width, height), key


class Offscreen:
    """Frames of ``model`` seen from its fixed camera ``camera``, (height, width, 3) uint8 RGB.

    Args:
      model: the compiled model (its offscreen buffer holds the frame).
      width, height: frame size [pixels].
      camera: the name of a camera fixed to the world.
      max_geom: room in the scene for geoms (the model's and any added after :meth:`update_scene`).

    Raises whatever MuJoCo raises when it cannot open an OpenGL context.
    """

    def __init__(self, model, width: int, height: int, camera: str, *, max_geom: int = 10000):
        import mujoco

        self._mujoco, self.model, self.width, self.height = mujoco, model, int(width), int(height)
        self._gl, self._key = _context(mujoco, self.width, self.height)
        self._thread = threading.get_ident()
        try:
            self._gl.make_current()
            self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._con)
        except BaseException:
            self._gl.free()
            raise
        self.scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self.option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._camera.fixedcamid = int(model.camera(camera).id)
        self._frame: np.ndarray | None = None  # the last frame, as drawn
        self._box: tuple | None = None  # the box of what moved in it

    def update_scene(self, data) -> None:
        """Fill the scene from ``data`` (its geoms, sites, lights) as seen from the camera."""
        mujoco = self._mujoco
        mujoco.mjv_updateScene(self.model, data, self.option, None, self._camera, mujoco.mjtCatBit.mjCAT_ALL,
                               self.scene)

    def render(self, box=None) -> np.ndarray:
        """The frame of the scene as it is (a new array).

        ``box`` = (x0, y0, x1, y1) [pixels, x to the right, y down, x1 and y1 excluded] holds everything that
        moves in this frame; None: unknown (the whole frame is drawn). Only this box and the previous frame's are
        drawn anew, unless they cover more than :data:`FULL_FRAME` of the frame.
        """
        w, h = self.width, self.height
        if box is not None:
            x0, y0, x1, y1 = (int(v) for v in box)
            box = (max(0, x0), max(0, y0), min(w, x1), min(h, y1))
        if self._frame is None or box is None or self._box is None:
            draw = (0, 0, w, h)
        else:
            draw = tuple(f(a, b) for f, a, b in zip((min, min, max, max), box, self._box))
            if (draw[2] - draw[0]) * (draw[3] - draw[1]) > FULL_FRAME * w * h:
                draw = (0, 0, w, h)
        self._box = box
        x0, y0, x1, y1 = draw
        if x1 > x0 and y1 > y0:
            pixels = self._draw(x0, y0, x1, y1)
            if self._frame is None or (x1 - x0, y1 - y0) == (w, h):
                self._frame = pixels
            else:
                self._frame[y0:y1, x0:x1] = pixels
        return self._frame.copy()

    def _draw(self, x0: int, y0: int, x1: int, y1: int) -> np.ndarray:
        """Pixels (y1 - y0, x1 - x0, 3) of the box of the frame: the camera's frustum cut to the box, drawn in it."""
        mujoco, w, h = self._mujoco, self.width, self.height
        if (x0, y0, x1, y1) != (0, 0, w, h):
            for cam in self.scene.camera:  # its frustum: center and half width at the near plane [m]
                bottom, top = cam.frustum_bottom, cam.frustum_top
                half = cam.frustum_width or 0.5 * (top - bottom) * w / h
                left = cam.frustum_center - half + 2 * half * x0 / w
                right = cam.frustum_center - half + 2 * half * x1 / w
                cam.frustum_center, cam.frustum_width = 0.5 * (left + right), 0.5 * (right - left)
                cam.frustum_bottom = bottom + (top - bottom) * (h - y1) / h  # OpenGL's rows count from the bottom
                cam.frustum_top = bottom + (top - bottom) * (h - y0) / h
        rect = mujoco.MjrRect(x0, h - y1, x1 - x0, y1 - y0)
        out = np.empty((y1 - y0, x1 - x0, 3), np.uint8)
        self._gl.make_current()
        mujoco.mjr_render(rect, self.scene, self._con)
        mujoco.mjr_readPixels(out, None, rect, self._con)
        return out[::-1].copy()

    def close(self, *, keep: bool = True) -> None:
        """Free MuJoCo's GL objects (with their context current); the OpenGL context is kept for this thread's next
        renderer of this size (``keep``, and closed in the thread that made it) or freed. Idempotent."""
        con, self._con = getattr(self, "_con", None), None
        gl, self._gl = getattr(self, "_gl", None), None
        if con is not None and gl is not None:
            with gl.as_current():
                con.free()
        if gl is None:
            return
        spare = _spare.__dict__.setdefault("contexts", [])
        if keep and self._thread == threading.get_ident() and len(spare) < SPARE_CONTEXTS:
            spare.append((self._key, gl))
        else:
            gl.free()

    def __del__(self) -> None:
        self.close(keep=False)  # the garbage collector may run in any thread
