"""Rendering: offscreen frames (RGB, depth) and MuJoCo's interactive viewer.

The OpenGL backend is picked when rendering starts, not at import (importing exocrutch leaves ``MUJOCO_GL``
alone): see ``exocrutch.glbackend``.

Offscreen frames come from Gymnasium's ``OffScreenViewer`` (the renderer of its MuJoCo environments: overlays,
markers, RGB and depth), with only its backend choice replaced: its own fallback takes ``glfw`` on a machine
without a display, where GLFW's context creation does not fail but every frame does.

Not Gymnasium's ``MujocoRenderer`` itself: it builds the plain ``OffScreenViewer`` (that backend fallback) and, for
``"human"``, its own GLFW ``WindowViewer``, where this opens MuJoCo's full viewer (``mujoco.viewer``).
"""

from __future__ import annotations

import os
import threading
import warnings
from pathlib import Path

import mujoco
import numpy as np
from gymnasium.envs.mujoco.mujoco_rendering import OffScreenViewer

from exocrutch.glbackend import INSTALL_HINT, RenderError, first_line, gl_context, has_display, requested_backend

__all__ = ["Offscreen", "RenderError", "ViewerWindow", "offscreen", "open_viewer", "standing_image"]


class Offscreen(OffScreenViewer):
    """Gymnasium's offscreen renderer on the backend ``glbackend.gl_context`` picks.

    ``rgb(camera)`` is an ``(H, W, 3)`` uint8 frame, ``depth(camera)`` an ``(H, W)`` float32 distance from the
    camera plane [m]; ``set_overlay(gridpos, left, right)`` draws two text columns at a corner of every frame
    from then on (Gymnasium's ``add_overlay`` appends to them instead)."""

    def _get_opengl_backend(self, width: int, height: int):
        self.backend, self.opengl_context = gl_context(width, height)

    def free(self):
        if getattr(self, "opengl_context", None) is not None:  # not if the context never opened
            super().free()
            self.opengl_context = None

    def set_overlay(self, gridpos: int, left: str, right: str = "") -> None:
        self._overlays[gridpos] = [left, right]

    def clear_overlays(self) -> None:
        self._overlays.clear()

    def rgb(self, camera: str | int) -> np.ndarray:
        return self.render("rgb_array", camera_id=self._camera_id(camera)).copy()

    def depth(self, camera: str | int) -> np.ndarray:
        """Metric depth: the z-buffer (near plane 0, far plane 1) mapped back through the perspective projection."""
        z = self.render("depth_array", camera_id=self._camera_id(camera)).astype(np.float64)
        extent = self.model.stat.extent
        near, far = self.model.vis.map.znear * extent, self.model.vis.map.zfar * extent
        return (near / (1.0 - z * (1.0 - near / far))).astype(np.float32)

    def _camera_id(self, camera: str | int) -> int:
        return camera if isinstance(camera, int) else self.model.camera(camera).id


def offscreen(model: mujoco.MjModel, data: mujoco.MjData, width: int, height: int) -> Offscreen:
    """An :class:`Offscreen` renderer of ``data``; the model's offscreen framebuffer grows to fit if needed."""
    requested_backend()  # a bad MUJOCO_GL fails here, before any OpenGL state
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    try:
        return Offscreen(model, data, width, height)
    except RenderError:
        raise
    except Exception as e:  # noqa: BLE001 - MuJoCo's FatalError when the context is not usable
        raise RenderError(f"rendering failed ({first_line(e)}); {INSTALL_HINT}, or set MUJOCO_GL") from None


class ViewerWindow:
    """``mujoco.viewer``'s passive handle (``cam``, ``user_scn``, ``lock``, ``sync``, ``is_running`` ... pass
    through), whose ``close`` also waits for the viewer's threads to end: a process that exits while the window
    is still being torn down can crash in GLFW's exit handler."""

    def __init__(self, handle, threads):
        self._handle, self._threads = handle, threads

    def __getattr__(self, name):
        return getattr(self._handle, name)

    def close(self, timeout_s: float = 10.0) -> None:
        self._handle.close()
        for thread in self._threads:
            thread.join(timeout_s)


def open_viewer(model: mujoco.MjModel, data: mujoco.MjData, **kwargs) -> ViewerWindow:
    """MuJoCo's interactive viewer on ``model``/``data`` (``mujoco.viewer.launch_passive``; ``kwargs`` go there):
    a window that shows ``data`` at each ``sync()``. Without a display, a one-line RenderError (the viewer's own
    start would fail in its thread and leave the caller waiting)."""
    if not has_display():
        raise RenderError("render_mode='human' opens MuJoCo's viewer window and needs a display (DISPLAY is not "
                          "set); headless, use render_mode='rgb_array' or `exocrutch play RUN --video out.mp4`")
    import glfw

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if not glfw.init():
            raise RenderError(f"cannot open a window on DISPLAY={os.environ.get('DISPLAY')!r} (GLFW cannot "
                              "initialise); headless, use `exocrutch play RUN --video out.mp4`")
    import mujoco.viewer

    before = set(threading.enumerate())
    handle = mujoco.viewer.launch_passive(model, data, **kwargs)
    return ViewerWindow(handle, [t for t in threading.enumerate() if t not in before])


#: what the model picture's legend names, by colour
MODEL_LEGEND = ("grey: exoskeleton, motors", "silver: crutches", "red: contact springs")


def standing_image(model: mujoco.MjModel, path: Path, height: int = 480, width: int = 480) -> Path:
    """PNG of the model in its ``stand`` keyframe, front view beside side view, each labelled, with a legend."""
    import imageio.v3 as iio

    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
    mujoco.mj_forward(model, data)
    r = offscreen(model, data, width, height)
    try:
        left, right = mujoco.mjtGridPos.mjGRID_TOPLEFT, mujoco.mjtGridPos.mjGRID_TOPRIGHT
        r.set_overlay(left, "front view")
        front = r.rgb("front")
        r.set_overlay(left, "side view\nwalks to the right")
        r.set_overlay(right, "\n".join(MODEL_LEGEND))
        side = r.rgb("side")
    finally:
        r.close()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(path, np.concatenate([front, side], axis=1))
    return path
