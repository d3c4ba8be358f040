"""UMI-layout demonstration datasets (zarr v2) and the training samples drawn from them (facts §8).

Layout (one zarr v2 group, a directory or a ``.zarr.zip``; ``N`` frames in all, episodes
stored back to back)::

    meta/episode_ends             (E,)          int64, exclusive end frame of each episode
    data/camera0_rgb              (N, S, S, 3)  uint8 RGB (S = 224 for UMI)
    data/robot0_eef_pos           (N, 3)        float32, TCP position [m], task frame
    data/robot0_eef_rot_axis_angle (N, 3)       float32, TCP rotation vector [rad], task frame
    data/robot0_gripper_width     (N, 1)        float32, finger opening [m]
    data/robot0_demo_start_pose   (N, 6)        float32, the episode's first TCP pose (pos, rotvec)
    data/robot0_demo_end_pose     (N, 6)        float32, the episode's last TCP pose

Optional expert commands (``mobilize collect``, :mod:`.expert_commands`; UMI's readers ignore
them), where the demonstrator commanded the TCP at each frame::

    data/commanded_eef_pos        (N, 3)        float32, commanded TCP position [m], task frame
    data/commanded_eef_rot_axis_angle (N, 3)    float32, commanded TCP rotation vector [rad]
    data/commanded_gripper_width  (N, 1)        float32, commanded finger opening [m]

Optional simulator object poses (``mobilize collect``; ground truth, for encoder pre-training
targets only, see :mod:`.pretrain`), for each pose ``NAME`` of the task's privileged state::

    data/object_NAME_pos          (N, 3)        float32, object position [m], task frame
    data/object_NAME_rot_axis_angle (N, 3)      float32, object rotation vector [rad], task frame

Frames are at UMI's camera rate (59.94 fps; a simulated dataset may use any rate, then the
checkpoint's ``dt`` is ``down_sample_steps / 59.94`` s by convention and the sim should record
at 59.94 fps to match). UMI compresses images with JPEG-XL (``imagecodecs``); here every array
uses numcodecs' **Blosc/zstd** (lossless, in numcodecs itself), and readers accept whatever
compressor zarr can decode.

A training sample at frame ``i`` of an episode ``[s, e)``: observation frames
``i - (H-1-h) * d`` (clamped to ``s``: the first frame repeats, as UMI pads), action frames
``i + k * d``, ``k = 0..15`` (clamped to ``e - 1``: the last pose repeats; the *commanded*
poses and widths when the dataset has them, else the measured ones), all poses relative to the
measured pose of frame ``i`` (``*_wrt_start`` relative to ``demo_start_pose``) -- the same functions as at
inference (:mod:`.action`, core geometry). Latency shifts (UMI's ``latency_steps``) are 0 in
UMI's own config (``dataset_frequeny: 0``) and are not applied.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import zarr
from numcodecs import Blosc

from core import geometry as geo
from core.errors import CheckpointError
from policies.umi_diffusion.action import encode_actions
from policies.umi_diffusion.frames import DiskFrames
from policies.umi_diffusion.observation import low_dim_obs, prepare_image
from policies.umi_diffusion.spec import ObsKey, PolicySpec

DATA_KEYS = (
    "camera0_rgb",
    "robot0_eef_pos",
    "robot0_eef_rot_axis_angle",
    "robot0_gripper_width",
    "robot0_demo_start_pose",
    "robot0_demo_end_pose",
)
COMMAND_KEYS = ("commanded_eef_pos", "commanded_eef_rot_axis_angle", "commanded_gripper_width")
OBJECT_PREFIX, OBJECT_POS, OBJECT_ROT = "object_", "_pos", "_rot_axis_angle"
#: lossless compressor used for every array (JPEG-XL in UMI; see the module docstring)
COMPRESSOR = Blosc(cname="zstd", clevel=5, shuffle=Blosc.SHUFFLE)


def _pose_columns(T: np.ndarray, pos_key: str, rot_key: str) -> dict[str, np.ndarray]:
    """``{pos_key: (N, 3) position, rot_key: (N, 3) rotation vector}`` of poses ``T`` ``(N, 4, 4)``."""
    T = np.asarray(T, dtype=np.float64)
    return {pos_key: T[:, :3, 3], rot_key: geo.matrix_to_rotvec(T[:, :3, :3])}


def _read_poses(d: zarr.Group, pos_key: str, rot_key: str) -> np.ndarray:
    """``(N, 4, 4)`` poses from the arrays ``data/pos_key`` and ``data/rot_key`` (see :func:`_pose_columns`)."""
    return geo.make_transform(geo.rotvec_to_matrix(d[rot_key][:].astype(np.float64)), d[pos_key][:].astype(np.float64))


def _episode_columns(ep: dict[str, np.ndarray], commanded: bool) -> dict[str, np.ndarray]:
    """The dataset arrays of one episode (see :func:`write_episodes` for its keys)."""
    tcp = _pose_columns(ep["T_task_tcp"], "robot0_eef_pos", "robot0_eef_rot_axis_angle")
    pose = np.concatenate(list(tcp.values()), axis=-1)
    cols = {
        "camera0_rgb": np.asarray(ep["camera0_rgb"], dtype=np.uint8),
        **tcp,
        "robot0_gripper_width": np.asarray(ep["gripper_width"]).reshape(-1, 1),
        "robot0_demo_start_pose": np.repeat(pose[:1], len(pose), axis=0),
        "robot0_demo_end_pose": np.repeat(pose[-1:], len(pose), axis=0),
    }
    if commanded:
        cols.update(_pose_columns(ep["commanded_T_task_tcp"], "commanded_eef_pos", "commanded_eef_rot_axis_angle"))
        cols["commanded_gripper_width"] = np.asarray(ep["commanded_gripper_width"]).reshape(-1, 1)
    for name, poses in ep.get("object_poses", {}).items():
        cols.update(_pose_columns(poses, OBJECT_PREFIX + name + OBJECT_POS, OBJECT_PREFIX + name + OBJECT_ROT))
    return {k: (v if k == "camera0_rgb" else v.astype(np.float32)) for k, v in cols.items()}


class DatasetWriter:
    """Appends episodes to a UMI-layout dataset as they come (``with DatasetWriter(path) as w:
    w.append(episode)``), so a long collection holds one episode in memory and a crash loses
    only the episode under way.

    A directory store is complete on disk after every :meth:`append` (``meta/episode_ends`` is
    rewritten last). A path ending in ``.zip`` is written to a directory beside it and packed
    into the zip store by :meth:`close`. The first episode decides whether the expert's commands
    are stored; every later one must match (see :func:`write_episodes`).
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self.zipped = self.path.suffix == ".zip"
        self._dir = self.path.with_name(self.path.name + ".partial") if self.zipped else self.path
        self._root = zarr.group(store=zarr.DirectoryStore(str(self._dir)), overwrite=True)
        self._data = self._root.create_group("data")
        self._ends: list[int] = []
        self.commanded: bool | None = None
        self.objects: tuple[str, ...] | None = None

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __len__(self) -> int:
        return len(self._ends)

    @property
    def frames(self) -> int:
        return self._ends[-1] if self._ends else 0

    def append(self, ep: dict[str, np.ndarray]) -> None:
        commanded = "commanded_T_task_tcp" in ep
        if self.commanded is None:
            self.commanded = commanded
        elif commanded != self.commanded:
            raise ValueError("either every episode has the expert's commands or none does")
        objects = tuple(sorted(ep.get("object_poses", {})))
        if self.objects is None:
            self.objects = objects
        elif objects != self.objects:
            raise ValueError(f"every episode must have the same object poses: {self.objects} first, then {objects}")
        for key, arr in _episode_columns(ep, commanded).items():
            if key in self._data:
                self._data[key].append(arr)
            else:
                chunks = (1, *arr.shape[1:]) if key == "camera0_rgb" else (4096, *arr.shape[1:])
                self._data.array(key, arr, chunks=chunks, compressor=COMPRESSOR)
        self._ends.append(self.frames + len(ep["gripper_width"]))
        self._root.array("meta/episode_ends", np.array(self._ends, dtype=np.int64), compressor=COMPRESSOR,
                         overwrite=True)  # fmt: skip

    def close(self) -> Path:
        """Finish the dataset (pack the zip store); returns its path."""
        if self.zipped and self._dir.exists():
            store = zarr.ZipStore(str(self.path), mode="w")
            try:
                zarr.copy_store(zarr.DirectoryStore(str(self._dir)), store)
            finally:
                store.close()
            shutil.rmtree(self._dir)
        return self.path


def write_episodes(
    path: str | os.PathLike,
    episodes: list[dict[str, np.ndarray]],
) -> Path:
    """Write episodes ``{"camera0_rgb" (T,S,S,3) uint8, "T_task_tcp" (T,4,4), "gripper_width" (T,)}``,
    with the expert's commands when every episode also has ``"commanded_T_task_tcp" (T,4,4)`` and
    ``"commanded_gripper_width" (T,)`` (:class:`DatasetWriter`, all at once).

    A path ending in ``.zip`` is written as a zarr zip store, anything else as a directory.
    """
    has_commands = [("commanded_T_task_tcp" in ep) for ep in episodes]
    if any(has_commands) and not all(has_commands):
        raise ValueError("either every episode has the expert's commands or none does")
    with DatasetWriter(path) as writer:
        for ep in episodes:
            writer.append(ep)
    return Path(path)


#: camera frames copied at a time by :func:`open_datasets` (about 230 MB of 96 px frames)
IMAGE_READ_FRAMES = 8192

@dataclass
class UmiDataset:
    """The arrays of a UMI-layout dataset, loaded into memory (``open_dataset``)."""

    episode_ends: np.ndarray
    #: ``(N, H, W, 3)`` uint8 camera frames, in memory or read on demand (``DiskFrames``)
    images: np.ndarray | DiskFrames
    T_task_tcp: np.ndarray
    gripper_width: np.ndarray
    T_task_start: np.ndarray
    #: the expert's commands (see the module docstring), ``(N, 4, 4)`` and ``(N,)``, or None
    commanded_T_task_tcp: np.ndarray | None = None
    commanded_gripper_width: np.ndarray | None = None
    #: the simulator's object poses (see the module docstring), ``{name: (N, 4, 4)}``, task frame
    object_poses: dict[str, np.ndarray] | None = None

    def __len__(self) -> int:
        return int(self.episode_ends[-1]) if len(self.episode_ends) else 0

    def episode_starts(self) -> np.ndarray:
        """``(E,)`` first frame of each episode (``episode_ends`` are one past the last)."""
        return np.concatenate([[0], self.episode_ends[:-1]]).astype(np.int64)

    def episode_bounds(self) -> np.ndarray:
        """``(N, 2)`` ``[start, end)`` of the episode each frame belongs to."""
        starts = self.episode_starts()
        idx = np.searchsorted(self.episode_ends, np.arange(len(self)), side="right")
        return np.stack([starts[idx], self.episode_ends[idx]], axis=-1)


def _open_store(path: Path) -> zarr.storage.BaseStore:
    if not path.exists():
        raise CheckpointError(f"dataset {path} does not exist")
    return zarr.ZipStore(str(path), mode="r") if path.suffix == ".zip" else zarr.DirectoryStore(str(path))


def open_dataset(path: str | os.PathLike, images: bool = True) -> UmiDataset:
    """Read a UMI-layout zarr (directory or ``.zip``); errors name the missing array. Without
    ``images`` the camera frames are not read (``images`` is then ``(N, 0, 0, 3)``): the poses alone."""
    path = Path(path)
    store = _open_store(path)
    try:
        root = zarr.open_group(store=store, mode="r")
        for group, keys in (("meta", ("episode_ends",)), ("data", DATA_KEYS)):
            for key in keys:
                if f"{group}/{key}" not in root:
                    raise CheckpointError(f"dataset {path} lacks {group}/{key} (UMI layout: see policies.umi_diffusion.dataset)")
        d = root["data"]

        def pose(p: np.ndarray) -> np.ndarray:
            return geo.make_transform(geo.rotvec_to_matrix(p[:, 3:]), p[:, :3])

        out = UmiDataset(
            episode_ends=root["meta/episode_ends"][:].astype(np.int64),
            images=d["camera0_rgb"][:] if images else np.zeros((len(d["camera0_rgb"]), 0, 0, 3), np.uint8),
            T_task_tcp=_read_poses(d, "robot0_eef_pos", "robot0_eef_rot_axis_angle"),
            gripper_width=d["robot0_gripper_width"][:].astype(np.float64).reshape(-1),
            T_task_start=pose(d["robot0_demo_start_pose"][:].astype(np.float64)),
        )
        present = [k for k in COMMAND_KEYS if k in d]
        if present and len(present) < len(COMMAND_KEYS):
            missing = sorted(set(COMMAND_KEYS) - set(present))
            raise CheckpointError(f"dataset {path} has expert commands but lacks data/{', data/'.join(missing)}")
        if present:
            out.commanded_T_task_tcp = _read_poses(d, "commanded_eef_pos", "commanded_eef_rot_axis_angle")
            out.commanded_gripper_width = d["commanded_gripper_width"][:].astype(np.float64).reshape(-1)
        names = sorted(k[len(OBJECT_PREFIX):-len(OBJECT_POS)] for k in d.array_keys()
                       if k.startswith(OBJECT_PREFIX) and k.endswith(OBJECT_POS))  # fmt: skip
        if names:
            out.object_poses = {}
            for name in names:
                pos, rot = OBJECT_PREFIX + name + OBJECT_POS, OBJECT_PREFIX + name + OBJECT_ROT
                if rot not in d:
                    raise CheckpointError(f"dataset {path} has data/{pos} but lacks data/{rot}")
                out.object_poses[name] = _read_poses(d, pos, rot)
    finally:
        store.close()
    n = len(out)
    columns = {"camera0_rgb": out.images, "robot0_eef_pos": out.T_task_tcp, "robot0_gripper_width": out.gripper_width}
    if out.commanded_T_task_tcp is not None:
        columns.update(commanded_eef_pos=out.commanded_T_task_tcp, commanded_gripper_width=out.commanded_gripper_width)
    for name, arr in (out.object_poses or {}).items():
        columns[OBJECT_PREFIX + name + OBJECT_POS] = arr
    for name, arr in columns.items():
        if len(arr) != n:
            raise CheckpointError(f"dataset {path}: data/{name} has {len(arr)} frames, meta/episode_ends says {n}")
    return out


def open_datasets(paths: Sequence[str | os.PathLike], images: bool | str = True) -> UmiDataset:
    """The datasets at ``paths`` as one (:func:`concatenate` of :func:`open_dataset`), each camera
    frame read once, straight into the one image array: memory peaks at the frames' total
    (12.8 GB for 465,000 frames of 96 px), where concatenating loaded datasets needs twice that.
    ``images="disk"``: the frames stay on disk and are read when indexed
    (:class:`~policies.umi_diffusion.frames.DiskFrames`), for a training that reads each
    episode's frames once."""
    paths = [Path(p) for p in paths]
    parts = [open_dataset(p, images=False) for p in paths]
    ds = concatenate(parts)
    if not images:
        return ds
    if images == "disk":
        ds.images = DiskFrames([_open_store(p) for p in paths], paths)
        return ds
    frames: np.ndarray | None = None
    at = 0
    for path, part in zip(paths, parts):
        store = _open_store(path)
        try:
            camera = zarr.open_group(store=store, mode="r")["data/camera0_rgb"]
            if frames is None:
                frames = np.empty((len(ds), *camera.shape[1:]), dtype=camera.dtype)
            elif tuple(camera.shape[1:]) != frames.shape[1:]:
                raise CheckpointError(f"datasets have different image shapes {[frames.shape[1:], tuple(camera.shape[1:])]}; "
                                      "collect them with one --image-size")  # fmt: skip
            for start in range(0, len(part), IMAGE_READ_FRAMES):
                end = min(start + IMAGE_READ_FRAMES, len(part))
                frames[at + start : at + end] = camera[start:end]
        finally:
            store.close()
        at += len(part)
    ds.images = frames
    return ds


def concatenate(datasets: list[UmiDataset]) -> UmiDataset:
    """One dataset of the episodes of ``datasets``, in order. The expert's commands are kept only
    when every part has them (else the measured poses serve as actions for all)."""
    if not datasets:
        raise ValueError("no datasets to concatenate")
    if len(datasets) == 1:
        return datasets[0]
    sizes = {d.images.shape[1:] for d in datasets}
    if len(sizes) > 1:
        raise CheckpointError(f"datasets have different image shapes {sorted(sizes)}; collect them with one --image-size")
    offsets = np.cumsum([0] + [len(d) for d in datasets[:-1]])
    commanded = all(d.commanded_T_task_tcp is not None for d in datasets)
    names = set.intersection(*(set(d.object_poses or {}) for d in datasets))
    objects = {n: np.concatenate([d.object_poses[n] for d in datasets]) for n in sorted(names)} or None
    return UmiDataset(
        episode_ends=np.concatenate([d.episode_ends + o for d, o in zip(datasets, offsets)]),
        images=np.concatenate([d.images for d in datasets]),
        T_task_tcp=np.concatenate([d.T_task_tcp for d in datasets]),
        gripper_width=np.concatenate([d.gripper_width for d in datasets]),
        T_task_start=np.concatenate([d.T_task_start for d in datasets]),
        commanded_T_task_tcp=np.concatenate([d.commanded_T_task_tcp for d in datasets]) if commanded else None,
        commanded_gripper_width=np.concatenate([d.commanded_gripper_width for d in datasets]) if commanded else None,
        object_poses=objects,
    )


def history_frames(key: ObsKey, i: int, bounds: np.ndarray) -> np.ndarray:
    """``(H,)`` frame indices of observation ``key`` for a sample at frame ``i``, oldest first."""
    s, e = bounds[i]
    return np.clip(i - key.down_sample_steps * np.arange(key.horizon - 1, -1, -1), s, e - 1)


def make_sample(
    ds: UmiDataset, spec: PolicySpec, i: int, bounds: np.ndarray, images: bool = True
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """``(observations {key: (H, ...)}, actions (horizon, 10))`` of frame ``i`` (see the module
    docstring); without ``images`` the camera streams are left out."""
    s, e = bounds[i]
    T_ref = ds.T_task_tcp[i]
    obs: dict[str, np.ndarray] = {}
    for key in (*(spec.rgb_keys if images else ()), *spec.low_dim_keys):
        idx = history_frames(key, i, bounds)
        if key.kind == "rgb":
            obs[key.name] = np.stack([prepare_image(ds.images[j], key.shape[1:]) for j in idx])
            continue
        obs[key.name] = low_dim_obs(key, ds.T_task_tcp[idx], ds.gripper_width[idx], T_ref, ds.T_task_start[i])
    act_idx = np.clip(i + spec.action_down_sample_steps * np.arange(spec.action_horizon), s, e - 1)
    if ds.commanded_T_task_tcp is not None:
        actions = encode_actions(ds.commanded_T_task_tcp[act_idx], ds.commanded_gripper_width[act_idx], T_ref)
    else:
        actions = encode_actions(ds.T_task_tcp[act_idx], ds.gripper_width[act_idx], T_ref)
    return {k: v.astype(np.float32) for k, v in obs.items()}, actions.astype(np.float32)


def sample_batch(
    ds: UmiDataset, spec: PolicySpec, idx: np.ndarray, bounds: np.ndarray, device: torch.device
) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
    """Training samples of frames ``idx``: ``({key: (B, H, ...)}, actions (B, horizon, 10))`` on ``device``."""
    samples = [make_sample(ds, spec, int(i), bounds) for i in idx]
    obs = {k: torch.from_numpy(np.stack([s[0][k] for s in samples])).to(device) for k in samples[0][0]}
    return obs, torch.from_numpy(np.stack([s[1] for s in samples])).to(device)
