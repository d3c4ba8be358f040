"""Record an episode to MP4 from a scene camera (``mobilize run --video PATH``).

A step hook renders the task's scene camera (``<task>_scene_camera``, or the first camera of
the model) at ``fps`` frames per simulated second and writes H.264-compatible ``mp4v`` with
OpenCV. Rendering is headless (EGL).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import mujoco
import numpy as np

from core.errors import ConfigError


class VideoRecorder:
    """Use as ``episode.step_hooks.append(recorder)``; call :meth:`close` at the end."""

    def __init__(self, path: Path, model: mujoco.MjModel, camera: str | None = None, fps: float = 30.0,
                 size: tuple[int, int] = (360, 480)) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if camera is None:
            names = [model.camera(i).name for i in range(model.ncam)]
            scene = [n for n in names if n.endswith("_scene_camera")]
            if not names:
                raise ConfigError("the scene has no camera to record a video from")
            camera = scene[0] if scene else names[0]
        self.camera = camera
        self.period = 1.0 / fps
        self.next_frame = 0.0
        h, w = size
        h = min(h, model.vis.global_.offheight)
        w = min(w, model.vis.global_.offwidth)
        self.renderer = mujoco.Renderer(model, h, w)
        self.writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
        if not self.writer.isOpened():
            raise ConfigError(f"cannot open {self.path} for writing an MP4 video")
        self.frames = 0

    def __call__(self, episode) -> None:
        t = episode.data.time
        if t + 1e-9 < self.next_frame:
            return
        self.next_frame += self.period
        self.renderer.update_scene(episode.data, camera=self.camera)
        rgb = self.renderer.render()
        self.writer.write(np.ascontiguousarray(rgb[..., ::-1]))
        self.frames += 1

    def close(self) -> None:
        self.writer.release()
        self.renderer.close()
