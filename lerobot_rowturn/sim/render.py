"""Offscreen rendering of the robot's cameras (and a bird's-eye view) with one GL context.

The cameras of the rig (`envs.cameras`) are drawn side by side into one offscreen buffer that is read back
once, which is cheaper on a CPU renderer than a `mujoco.Renderer` call per camera. Static geoms given with
their bounding boxes (the corn's mesh pieces) are left out of a camera's scene when their box is wholly
outside its view, which changes no pixel and saves a CPU renderer the vertex work of the field behind and
beside each camera.
The GL context is created on first use (so envs can be built in a parent process and used in
forkserver workers) and the MuJoCo render context is rebuilt whenever the model changes (every reset).
"""

from __future__ import annotations

import importlib
import os
from typing import Any

import mujoco
import numpy as np

from lerobot_rowturn.envs.cameras import Rig

CORN_GROUP = 1
"""Geom group of the corn meshes, hidden from above so the robot under the canopy stays visible."""
UNUSED_DETAIL_GROUP = 4
"""Geom group of the corn meshes at the detail levels not drawn now (`world.CornPieces`), and of those
out of the view of the camera being drawn."""
HIDDEN_GROUPS = (3, UNUSED_DETAIL_GROUP)
"""Geom groups never drawn: colliders, unused detail levels."""


def in_view(
    corners: np.ndarray, pos: np.ndarray, mat: np.ndarray, fovy_deg: float, aspect: float
) -> np.ndarray:
    """Which boxes, (k, 8, 3) world corners, a camera at ``pos`` with axes ``mat`` (3x3, columns: right, up,
    backwards; MuJoCo's) may see: False only for a box wholly outside one side of its view."""
    p = (corners - pos) @ mat  # camera coordinates
    depth = -p[..., 2]
    half_y = np.tan(np.deg2rad(fovy_deg) / 2) * depth
    half_x = aspect * half_y
    outside = (
        (depth <= 0).all(1)
        | (p[..., 0] > half_x).all(1)
        | (p[..., 0] < -half_x).all(1)
        | (p[..., 1] > half_y).all(1)
        | (p[..., 1] < -half_y).all(1)
    )
    return ~outside


def _gl_context(width: int, height: int):
    """A GL context for the backend MUJOCO_GL names (default EGL), whatever was imported first."""
    backend = os.environ.get("MUJOCO_GL", "egl").lower()
    if backend in ("egl", "osmesa"):
        return importlib.import_module(f"mujoco.{backend}").GLContext(width, height)
    return mujoco.GLContext(width, height)


class CameraRig:
    """Renders the model's cameras of a rig, each at its own image size, into (H, W, 3) uint8 arrays."""

    def __init__(self, cameras: Rig) -> None:
        self.cameras = cameras
        self._left = np.cumsum([0, *(c.width for c in cameras)])
        """Each camera's first column in the buffer, and the buffer's width last."""
        self._height = max(c.height for c in cameras)
        self._gl: Any = None
        self._ctx: mujoco.MjrContext | None = None
        self._model: mujoco.MjModel | None = None
        self._scene: mujoco.MjvScene | None = None
        self._option = mujoco.MjvOption()
        for g in HIDDEN_GROUPS:
            self._option.geomgroup[g] = 0
        self._top_option = mujoco.MjvOption()
        for g in (*HIDDEN_GROUPS, CORN_GROUP):
            self._top_option.geomgroup[g] = 0
        self._cams = [mujoco.MjvCamera() for _ in cameras]
        self._free = mujoco.MjvCamera()
        self._buffer: np.ndarray = np.empty(0, np.uint8)

    def _bind(self, model: mujoco.MjModel) -> None:
        if self._gl is None:
            self._gl = _gl_context(model.vis.global_.offwidth, model.vis.global_.offheight)
        self._gl.make_current()
        if self._model is model:
            return
        if self._ctx is not None:
            self._ctx.free()
        self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        self._scene = mujoco.MjvScene(model, maxgeom=model.ngeom + 100)
        for cam, spec in zip(self._cams, self.cameras, strict=True):
            cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            cam.fixedcamid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, spec.name)
            if cam.fixedcamid < 0:
                raise ValueError(f"model has no camera named {spec.name!r}")
        self._model = model

    def render(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        cullable: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> list[np.ndarray]:
        """Each camera's image, (H, W, 3) uint8 at its size; ``cullable``: (geom ids, (k, 8, 3) world
        corners of their bounding boxes) of static geoms to leave out of the cameras that cannot see them."""
        self._bind(model)
        height, width = self._height, int(self._left[-1])
        scene = self._scene
        assert scene is not None
        lights: list[tuple[np.ndarray, np.ndarray]] = []
        for i, (cam, spec) in enumerate(zip(self._cams, self.cameras, strict=True)):
            self._update_scene(model, data, cam, cullable, spec.width / spec.height)
            # The headlight shines from the first camera in every view, as when the scene was updated once.
            if i == 0:
                lights = [(light.pos.copy(), light.dir.copy()) for light in scene.lights[: scene.nlight]]
            else:
                for light, (pos, direction) in zip(scene.lights[: scene.nlight], lights, strict=True):
                    light.pos[:], light.dir[:] = pos, direction
            mujoco.mjr_render(
                mujoco.MjrRect(int(self._left[i]), 0, spec.width, spec.height), scene, self._ctx
            )
        if self._buffer.shape != (height, width, 3):
            self._buffer = np.empty((height, width, 3), np.uint8)
        mujoco.mjr_readPixels(self._buffer, None, mujoco.MjrRect(0, 0, width, height), self._ctx)
        # GL's rows run bottom-up; each camera fills the bottom rows of its columns.
        return [
            self._buffer[c.height - 1 :: -1, x : x + c.width].copy()
            for c, x in zip(self.cameras, self._left, strict=False)
        ]

    def _update_scene(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        cam: mujoco.MjvCamera,
        cullable: tuple[np.ndarray, np.ndarray] | None,
        aspect: float,
    ) -> None:
        """The scene as ``cam`` sees it, without the ``cullable`` geoms wholly out of its view."""
        if cullable is None:
            mujoco.mjv_updateScene(
                model, data, self._option, None, cam, mujoco.mjtCatBit.mjCAT_ALL, self._scene
            )
            return
        ids, corners = cullable
        groups = model.geom_group[ids]
        k = cam.fixedcamid
        seen = in_view(corners, data.cam_xpos[k], data.cam_xmat[k].reshape(3, 3), model.cam_fovy[k], aspect)
        model.geom_group[ids[~seen]] = UNUSED_DETAIL_GROUP
        mujoco.mjv_updateScene(model, data, self._option, None, cam, mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        model.geom_group[ids] = groups

    def render_birdseye(
        self, model: mujoco.MjModel, data: mujoco.MjData, lookat: np.ndarray, distance: float, size: int
    ) -> np.ndarray:
        """A top-down view of the soil and robot centred on ``lookat``, as (size, size, 3) uint8, +x up."""
        self._bind(model)
        size = min(size, model.vis.global_.offheight, model.vis.global_.offwidth)
        cam = self._free
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = lookat
        cam.distance, cam.elevation, cam.azimuth = distance, -90.0, 0.0
        mujoco.mjv_updateScene(
            model, data, self._top_option, None, cam, mujoco.mjtCatBit.mjCAT_ALL, self._scene
        )
        mujoco.mjr_render(mujoco.MjrRect(0, 0, size, size), self._scene, self._ctx)
        img = np.empty((size, size, 3), np.uint8)
        mujoco.mjr_readPixels(img, None, mujoco.MjrRect(0, 0, size, size), self._ctx)
        return img[::-1].copy()

    def close(self) -> None:
        if self._ctx is not None:
            self._ctx.free()
            self._ctx = None
        if self._gl is not None:
            self._gl.free()
            self._gl = None
        self._model = self._scene = None
