"""UMI observations from the runtime's :class:`~core.values.Observation` history (facts §8).

For the latest observation time ``t`` and each key with ``horizon`` H and stride ``dt``
(``down_sample_steps / 59.94`` s), the history supplies the observations nearest to
``t - (H-1-i) dt``, ``i = 0..H-1`` (oldest first), and the policy inputs are, as UMI's
``get_real_umi_obs_dict``:

* ``camera0_rgb`` ``(H, 3, h, w)``: the camera image resized to cover ``h x w`` and centre
  cropped (OpenCV area filter when shrinking, bilinear when enlarging), as float in [0, 1];
* ``robot0_eef_pos`` ``(H, 3)`` / ``robot0_eef_rot_axis_angle`` ``(H, 6)`` rot6d (or ``(H, 3)``
  rotation vectors): each TCP pose relative to the **latest** one, ``inv(T_t) @ T_i``;
* ``robot0_gripper_width`` ``(H, 1)`` [m];
* ``robot0_eef_rot_axis_angle_wrt_start`` / ``robot0_eef_pos_wrt_start``: relative to the
  episode's first TCP pose, ``inv(T_start) @ T_i``.

Poses are taken in the task frame; relative poses do not depend on that choice.

Missing history: before the episode has lasted ``(H-1) dt`` the oldest observation is
repeated (what UMI's sampler does at an episode start). When the history has a gap (the
runtime delivered observations less often than every ``dt``) the nearest older observation is
used and a warning names the gap once per episode; feed every observation through
``UmiDiffusionPolicy.observe`` to avoid it.
"""

from __future__ import annotations

import logging
import math
from collections import deque

import cv2
import numpy as np

from core import geometry as geo
from core.errors import ConfigError
from core.values import Observation
from policies.umi_diffusion.spec import ObsKey, PolicySpec

logger = logging.getLogger(__name__)


def prepare_image(rgb: np.ndarray, size: tuple[int, int], name: str = "camera") -> np.ndarray:
    """``(H, W, 3)`` uint8 RGB -> ``(3, h, w)`` float32 in [0, 1] (cover-resize, centre crop)."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ConfigError(f"camera {name!r} image has shape {rgb.shape} and dtype {rgb.dtype}; expected (H, W, 3) uint8 RGB")
    oh, ow = size
    ih, iw = rgb.shape[:2]
    if (ih, iw) != (oh, ow):
        if iw / ih >= ow / oh:  # wider than the target: match heights
            rh, rw = oh, math.ceil(oh / ih * iw)
            interp = cv2.INTER_LINEAR if oh > ih else cv2.INTER_AREA
        else:
            rw, rh = ow, math.ceil(ow / iw * ih)
            interp = cv2.INTER_LINEAR if ow > iw else cv2.INTER_AREA
        resized = cv2.resize(rgb, (rw, rh), interpolation=interp)
        top, left = (rh - oh) // 2, (rw - ow) // 2
        rgb = resized[top : top + oh, left : left + ow]
    return np.ascontiguousarray(np.moveaxis(rgb, -1, 0), dtype=np.float32) / 255.0


class ObservationHistory:
    """The recent :class:`Observation` s of one episode, oldest first."""

    def __init__(self, keep_s: float, tolerance_s: float) -> None:
        self.keep_s = float(keep_s)
        self.tolerance_s = float(tolerance_s)
        self._items: deque[Observation] = deque()
        self._warned = False

    def reset(self) -> None:
        self._items.clear()
        self._warned = False

    def __len__(self) -> int:
        return len(self._items)

    def add(self, obs: Observation) -> None:
        """Append ``obs`` (one at an already stored time replaces it); forget what is too old."""
        while self._items and self._items[-1].t >= obs.t:
            if self._items[-1].t > obs.t + 1e-9:
                raise ConfigError(
                    f"observation at t={obs.t:.6f} s is older than the last one ({self._items[-1].t:.6f} s); "
                    "observations must arrive in time order (reset the policy between episodes)"
                )
            self._items.pop()
        self._items.append(obs)
        while self._items and self._items[0].t < obs.t - self.keep_s:
            self._items.popleft()

    def at(self, times: np.ndarray) -> list[Observation]:
        """The stored observation nearest each time (see the module docstring for gaps)."""
        if not self._items:
            raise ConfigError("the observation history is empty; observe or predict first")
        stamps = np.array([o.t for o in self._items])
        out = []
        for t in np.asarray(times, dtype=np.float64):
            if t <= stamps[0]:
                out.append(self._items[0])  # before the episode's first observation: repeat it
                continue
            i = int(np.argmin(np.abs(stamps - t)))
            if abs(stamps[i] - t) > self.tolerance_s and not self._warned:
                self._warned = True
                logger.warning(
                    "observation history has a gap: wanted t=%.3f s, nearest stored t=%.3f s (%.0f ms away, "
                    "tolerance %.0f ms); the policy was trained with observations %.0f ms apart -- call "
                    "observe() for every camera frame or raise the policy rate", t, stamps[i],
                    1e3 * abs(stamps[i] - t), 1e3 * self.tolerance_s, 2e3 * self.tolerance_s,
                )  # fmt: skip
            out.append(self._items[i])
        return out


def low_dim_obs(
    key: ObsKey, T_task_tcp: np.ndarray, widths: np.ndarray, T_task_ref: np.ndarray, T_task_start: np.ndarray
) -> np.ndarray:
    """``(H, d)`` values of a low-dim key from the TCP poses ``(H, 4, 4)`` and widths ``(H,)`` of its frames.

    Shared by inference (:func:`assemble_observation`) and training (:mod:`.dataset`).
    """
    if key.name == "robot0_gripper_width":
        return np.asarray(widths, dtype=np.float64).reshape(-1, 1)
    base = T_task_start if key.name.endswith("_wrt_start") else T_task_ref
    rel = geo.relative_transform(base, T_task_tcp)
    if key.name.startswith("robot0_eef_pos"):
        return rel[:, :3, 3]
    R = rel[:, :3, :3]
    return geo.matrix_to_rot6d(R) if key.shape[0] == 6 else geo.matrix_to_rotvec(R)


def assemble_observation(
    spec: PolicySpec,
    history: ObservationHistory,
    t: float,
    T_task_start: np.ndarray,
    camera: str,
    dt_overrides: dict[str, float] | None = None,
) -> dict[str, np.ndarray]:
    """Policy inputs ``{key: (H, ...)}`` at time ``t`` (the latest observation's time)."""
    latest = history.at(np.array([t]))[0]
    T_ref = latest.T_task_tcp
    out: dict[str, np.ndarray] = {}
    for key in (*spec.rgb_keys, *spec.low_dim_keys):
        dt = (dt_overrides or {}).get(key.name, key.dt(spec.frame_rate_hz))
        frames = history.at(t - dt * np.arange(key.horizon - 1, -1, -1))
        if key.kind == "rgb":
            images = []
            for o in frames:
                if camera not in o.images:
                    raise ConfigError(
                        f"observation at t={o.t:.3f} s has no camera {camera!r} (it has {sorted(o.images)}); "
                        "the policy's observation_spec asks for it"
                    )
                images.append(prepare_image(o.images[camera].rgb, key.shape[1:], camera))
            out[key.name] = np.stack(images)
            continue
        T = np.stack([o.T_task_tcp for o in frames])
        widths = np.array([o.gripper_width for o in frames])
        out[key.name] = low_dim_obs(key, T, widths, T_ref, T_task_start)
    return {k: v.astype(np.float32) for k, v in out.items()}
