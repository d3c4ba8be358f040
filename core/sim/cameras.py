"""Offscreen rendering of the cameras a policy asked for.

Rendering is headless: ``MUJOCO_GL`` defaults to ``egl`` (set in :mod:`core`, before MuJoCo
is imported) when the user has not chosen a backend. One ``mujoco.Renderer`` per image size
is created lazily and freed by :meth:`CameraRig.close`.
"""

from __future__ import annotations

import mujoco
import numpy as np

from core.errors import ConfigError


class CameraRig:
    """Renders ``cameras`` (name -> (height, width) px) from a compiled model."""

    def __init__(self, model: mujoco.MjModel, cameras: dict[str, tuple[int, int]]) -> None:
        self.model = model
        self.cameras = dict(cameras)
        for name in self.cameras:
            if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name) < 0:
                valid = [model.camera(i).name for i in range(model.ncam)]
                raise ConfigError(f"the policy asks for camera {name!r}, which the scene lacks; cameras: {valid}")
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}

    def render(self, data: mujoco.MjData) -> dict[str, np.ndarray]:
        """``(H, W, 3)`` uint8 RGB per camera."""
        out = {}
        for name, (h, w) in self.cameras.items():
            renderer = self._renderers.get((h, w))
            if renderer is None:
                renderer = self._renderers[(h, w)] = mujoco.Renderer(self.model, h, w)
            renderer.update_scene(data, camera=name)
            out[name] = renderer.render().copy()
        return out

    def close(self) -> None:
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()
