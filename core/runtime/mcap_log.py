"""Episode logging to MCAP with Foxglove schemas.

Topics (all stamped with the run clock, ``log_time`` in ns of simulated time):

* ``/tcp`` (``foxglove.PoseInFrame``, frame ``task``): the TCP as measured;
* ``/target`` (``foxglove.PoseInFrame``): the tracked target at the current time;
* ``/target_trajectory`` (``foxglove.PosesInFrame``): each new merged trajectory;
* ``/joints`` (``foxglove.JointStates``): positions, velocities, efforts;
* ``/odometry`` (``foxglove.PoseInFrame``, frame ``task``): ``T_task_base`` as the source gave it;
* ``/camera/<name>`` (``foxglove.CompressedImage``, JPEG): camera frames;
* ``/events`` (JSON): safety interventions, holds, episode result (the last event, ``result``,
  with the task's object state at the end, ``final_state``); :func:`read_events` reads them back.

Each episode owns its own ``foxglove.Context`` (no global state). :meth:`EpisodeLog.close`
finalises the file; the runtime calls it in a ``finally`` so an episode interrupted by an
exception or Ctrl-C still leaves a valid file with everything logged up to then.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    import foxglove
    import foxglove.messages as fm
    from foxglove.channels import (
        CompressedImageChannel,
        JointStatesChannel,
        PoseInFrameChannel,
        PosesInFrameChannel,
    )

from core import geometry as geo

JPEG_QUALITY = 85
EVENT_SCHEMA = foxglove.Schema(
    name="mobilize.Event",
    encoding="jsonschema",
    data=json.dumps({
        "type": "object",
        "properties": {"t": {"type": "number", "description": "run clock [s]"}, "kind": {"type": "string"}},
        "required": ["t", "kind"],
    }).encode(),
)


def _stamp(t: float) -> fm.Timestamp:
    sec = int(np.floor(t))
    return fm.Timestamp(sec=sec, nsec=int(round((t - sec) * 1e9)) % 1_000_000_000)


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def _pose(T: np.ndarray) -> fm.Pose:
    p, q = geo.transform_to_pose(T)
    return fm.Pose(
        position=fm.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
        orientation=fm.Quaternion(w=float(q[0]), x=float(q[1]), y=float(q[2]), z=float(q[3])),
    )


class EpisodeLog:
    """One MCAP file for one episode. Use as a context manager."""

    def __init__(self, path: Path, joint_names: tuple[str, ...], log_images: bool = True) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.joint_names = tuple(joint_names)
        self.log_images = log_images
        self._ctx = foxglove.Context()
        self._writer = foxglove.open_mcap(str(self.path), allow_overwrite=True, context=self._ctx)
        self._tcp = PoseInFrameChannel("/tcp", context=self._ctx)
        self._target = PoseInFrameChannel("/target", context=self._ctx)
        self._trajectory = PosesInFrameChannel("/target_trajectory", context=self._ctx)
        self._joints = JointStatesChannel("/joints", context=self._ctx)
        self._odometry = PoseInFrameChannel("/odometry", context=self._ctx)
        self._events = foxglove.Channel(
            "/events", schema=EVENT_SCHEMA, message_encoding="json", context=self._ctx
        )
        self._cameras: dict[str, Any] = {}
        self._closed = False

    def __enter__(self) -> EpisodeLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def tcp(self, t: float, T_task_tcp: np.ndarray) -> None:
        self._tcp.log(fm.PoseInFrame(timestamp=_stamp(t), frame_id="task", pose=_pose(T_task_tcp)), log_time=_ns(t))

    def target(self, t: float, T_task_target: np.ndarray) -> None:
        self._target.log(
            fm.PoseInFrame(timestamp=_stamp(t), frame_id="task", pose=_pose(T_task_target)), log_time=_ns(t)
        )

    def trajectory(self, t: float, T_task_tcp: np.ndarray) -> None:
        poses = [_pose(T) for T in T_task_tcp]
        self._trajectory.log(fm.PosesInFrame(timestamp=_stamp(t), frame_id="task", poses=poses), log_time=_ns(t))

    def joints(self, t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> None:
        joints = [
            fm.JointState(name=n, position=float(a), velocity=float(b), effort=float(c))
            for n, a, b, c in zip(self.joint_names, q, qd, tau)
        ]
        self._joints.log(fm.JointStates(timestamp=_stamp(t), joints=joints), log_time=_ns(t))

    def odometry(self, t: float, stamp: float, T_task_base: np.ndarray, valid: bool) -> None:
        frame = "task" if valid else "task(invalid)"
        self._odometry.log(
            fm.PoseInFrame(timestamp=_stamp(stamp), frame_id=frame, pose=_pose(T_task_base)), log_time=_ns(t)
        )

    def image(self, t: float, name: str, rgb: np.ndarray) -> None:
        if not self.log_images:
            return
        channel = self._cameras.get(name)
        if channel is None:
            channel = self._cameras[name] = CompressedImageChannel(f"/camera/{name}", context=self._ctx)
        ok, jpeg = cv2.imencode(".jpg", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        if ok:
            channel.log(
                fm.CompressedImage(timestamp=_stamp(t), frame_id=name, data=jpeg.tobytes(), format="jpeg"),
                log_time=_ns(t),
            )

    def event(self, t: float, kind: str, **fields: Any) -> None:
        payload = {"t": t, "kind": kind, **fields}
        self._events.log(json.dumps(payload, default=_jsonable).encode(), log_time=_ns(t))

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._writer.close()


def read_events(path: str | Path) -> list[dict[str, Any]]:
    """The ``/events`` of an episode log, in time order (JSON objects; arrays come back as
    nested lists). A file that is not an MCAP log is refused with its path named."""
    try:
        with open(path, "rb") as f:
            return [json.loads(message.data) for _, _, message in make_reader(f).iter_messages(topics=["/events"])]
    except (McapError, json.JSONDecodeError, UnicodeDecodeError) as error:
        detail = str(error) or f"{type(error).__name__}, the file ends early"
        raise ValueError(f"{path} is not a readable episode log (MCAP with JSON /events): {detail}") from None


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    return str(x)
