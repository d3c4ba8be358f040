"""Training trajectories: the random recipe, the pushing recipe and recorded (UMI-like) files.

All come out at 200 Hz in the world frame of the training scene, starting at (or blending in
from) the robot's nominal start TCP pose ``T_start`` (default stance at the origin, facing +x).

* **random** (facts: 400 x 15 s): waypoints with ``x, y`` uniform within ``+-xy_half_range_m``
  of the start TCP, height ``z`` uniform in ``z_range_m`` above the floor, orientation the start
  orientation turned by a uniformly random axis and an angle up to ``max_tilt_rad``; each segment
  runs at a mean speed uniform in ``speed_range_m_s`` (and at most ``max_angular_speed_rad_s``)
  with a minimum-jerk profile (at rest at every waypoint). The orientation range is not in the
  facts; it is this project's choice.
* **pushing** (facts: 200 x 10 s): down from the start pose to ``height_m`` in ``descend_s``
  (minimum jerk), then straight along +x at constant speed for a distance uniform in
  ``distance_range_m``, orientation held.
* **umi**: ``.npz`` files of recorded TCP trajectories (see :func:`load_recorded`), each placed by
  :func:`anchor_recorded` and preceded by a ``lead_in_s`` blend from ``T_start``. A file that
  carries ``T_task_stance`` (the floor frame under the legged robot where its task stands one,
  written by ``mobilize record-trajectories``) is moved rigidly so the trajectories sit where
  that task has them relative to the robot: heights above the floor kept, as the paper's
  loader keeps them.
  Without it, the trajectories are translated so the first recorded position is the start TCP
  position, orientations as recorded (the file's frame must be gravity-aligned, z up).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from core import geometry as geo
from core.errors import TrajectoryError
from core.npz import read_npz
from embodiments.go2_arx5.rl_wbc.training.config import PushingRecipe, RandomRecipe, TrajectoryConfig
from embodiments.go2_arx5.rl_wbc.training.trajectory_bank import TRAJECTORY_DT, TRAJECTORY_RATE_HZ, TrajectoryBank

MIN_SEGMENT_S = 0.2  # shortest waypoint-to-waypoint segment [s]
RATE_TOLERANCE_HZ = 1e-3


def _min_jerk(tau: np.ndarray) -> np.ndarray:
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)


def _sample_knots(
    knot_t: np.ndarray, knot_p: np.ndarray, knot_q: np.ndarray, duration_s: float, linear: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Sample piecewise segments between knots at 200 Hz on ``[0, duration_s]``.

    Each segment uses a minimum-jerk time profile, or a linear one where ``linear[i]``.
    """
    t = np.arange(int(round(duration_s / TRAJECTORY_DT)) + 1) * TRAJECTORY_DT
    seg = np.clip(np.searchsorted(knot_t, t, side="right") - 1, 0, len(knot_t) - 2)
    tau = np.clip((t - knot_t[seg]) / (knot_t[seg + 1] - knot_t[seg]), 0.0, 1.0)
    s = _min_jerk(tau) if linear is None else np.where(linear[seg], tau, _min_jerk(tau))
    p = knot_p[seg] + s[:, None] * (knot_p[seg + 1] - knot_p[seg])
    q = geo.quat_slerp(knot_q[seg], knot_q[seg + 1], s)
    return p, q


def _random_rotation(rng: np.random.Generator, max_angle: float) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return geo.rotvec_to_matrix(axis * rng.uniform(0.0, max_angle))


def random_trajectory(rng: np.random.Generator, r: RandomRecipe, T_start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One trajectory of the random recipe (module docstring)."""
    p0, R0 = T_start[:3, 3], T_start[:3, :3]
    times, ps, Rs = [0.0], [p0], [R0]
    while times[-1] < r.duration_s:
        p = np.array([p0[0] + rng.uniform(-r.xy_half_range_m, r.xy_half_range_m),
                      p0[1] + rng.uniform(-r.xy_half_range_m, r.xy_half_range_m), rng.uniform(*r.z_range_m)])  # fmt: skip
        R = _random_rotation(rng, r.max_tilt_rad) @ R0
        speed = rng.uniform(*r.speed_range_m_s)
        angle = float(geo.geodesic_angle(R, Rs[-1]))
        duration = max(np.linalg.norm(p - ps[-1]) / speed, angle / r.max_angular_speed_rad_s, MIN_SEGMENT_S)
        times.append(times[-1] + duration)
        ps.append(p)
        Rs.append(R)
    return _sample_knots(np.array(times), np.array(ps), geo.matrix_to_quat(np.array(Rs)), r.duration_s)


def pushing_trajectory(rng: np.random.Generator, r: PushingRecipe, T_start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One trajectory of the pushing recipe (module docstring)."""
    p0 = T_start[:3, 3]
    down = np.array([p0[0], p0[1], r.height_m])
    end = down + np.array([rng.uniform(*r.distance_range_m), 0.0, 0.0])
    t1 = min(r.descend_s, 0.5 * r.duration_s)
    q0 = geo.matrix_to_quat(T_start[:3, :3])
    knots_t = np.array([0.0, t1, r.duration_s])
    return _sample_knots(knots_t, np.array([p0, down, end]), np.array([q0, q0, q0]), r.duration_s,
                         linear=np.array([False, True]))  # fmt: skip


def load_recorded(path: str | Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """Read recorded TCP trajectories: ``[(positions (T, 3), quats (T, 4))]``.

    The ``.npz`` (read with ``allow_pickle=False``) holds ``ee_pos`` ``(T, 3)`` [m] and
    ``ee_axis_angle`` ``(T, 3)`` [rad] (rotation vectors), all trajectories concatenated;
    ``episode_ends`` ``(M,)`` the end index of each (optional: one trajectory); and
    ``frequency_hz`` (0-d), which must be 200 (resample other rates before training).
    """
    path = Path(path)
    arrays = read_npz(path, TrajectoryError, "trajectory file")
    missing = [k for k in ("ee_pos", "ee_axis_angle", "frequency_hz") if k not in arrays]
    if missing:
        raise TrajectoryError(f"{path}: missing arrays {missing}; needs ee_pos (T,3), ee_axis_angle (T,3), "
                              "frequency_hz and optionally episode_ends (M,)")  # fmt: skip
    rate = arrays["frequency_hz"]
    if rate.shape != () or abs(float(rate) - TRAJECTORY_RATE_HZ) > RATE_TOLERANCE_HZ:
        raise TrajectoryError(f"{path}: frequency_hz is {rate}, trajectories must be sampled at "
                              f"{TRAJECTORY_RATE_HZ:g} Hz; resample them first")  # fmt: skip
    pos, rotvec = arrays["ee_pos"], arrays["ee_axis_angle"]
    for name, arr in (("ee_pos", pos), ("ee_axis_angle", rotvec)):
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise TrajectoryError(f"{path}: {name} must have shape (T, 3), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise TrajectoryError(f"{path}: {name} contains NaN or Inf")
    if pos.shape != rotvec.shape:
        raise TrajectoryError(f"{path}: ee_pos {pos.shape} and ee_axis_angle {rotvec.shape} differ in length")
    ends = arrays.get("episode_ends", np.array([pos.shape[0]]))
    if ends.ndim != 1 or ends.size == 0 or np.any(np.diff(ends) <= 0) or ends[0] <= 1 or ends[-1] != pos.shape[0]:
        raise TrajectoryError(f"{path}: episode_ends must be increasing end indices ending at {pos.shape[0]}, got {ends}")
    starts = np.concatenate([[0], ends[:-1]])
    if np.any(ends - starts < 2):
        raise TrajectoryError(f"{path}: every trajectory needs at least 2 samples")
    quats = geo.rotvec_to_quat(rotvec)
    return [(pos[a:b].astype(np.float64), quats[a:b]) for a, b in zip(starts, ends)]


def recorded_stance(path: str | Path) -> np.ndarray | None:
    """The optional ``T_task_stance`` ``(4, 4)`` of a recorded-trajectory file: the floor frame
    under the standing robot the trajectories were recorded for (origin on the floor below the
    base, z up, x along its heading; :func:`embodiments.go2_arx5.stance.floor_frame`), in the
    file's task frame; None if absent. It must be rigid and level (a rotation about z only)."""
    path = Path(path)
    arrays = read_npz(path, TrajectoryError, "trajectory file")
    if "T_task_stance" not in arrays:
        return None
    T = np.asarray(arrays["T_task_stance"], dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise TrajectoryError(f"{path}: T_task_stance must be a finite (4, 4) transform, got shape {T.shape}")
    if not geo.is_rigid(T) or abs(T[2, 2] - 1.0) > 1e-6:
        raise TrajectoryError(f"{path}: T_task_stance must be a rigid, level transform (a rotation about z only)")
    return T


def save_recorded(
    path: str | Path, trajectories: list[tuple[np.ndarray, np.ndarray]], T_task_stance: np.ndarray | None = None
) -> Path:
    """Write ``[(ee_pos (T, 3) [m], ee_axis_angle (T, 3) [rad])]`` (200 Hz) in the format of
    :func:`load_recorded`, with the optional ``T_task_stance`` of :func:`recorded_stance`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pos = np.concatenate([np.asarray(p, float) for p, _ in trajectories])
    rotvec = np.concatenate([np.asarray(r, float) for _, r in trajectories])
    ends = np.cumsum([len(p) for p, _ in trajectories])
    extra = {} if T_task_stance is None else {"T_task_stance": np.asarray(T_task_stance, dtype=np.float64)}
    with path.open("wb") as f:
        np.savez(f, ee_pos=pos, ee_axis_angle=rotvec, episode_ends=ends, frequency_hz=np.array(TRAJECTORY_RATE_HZ),
                 **extra)  # fmt: skip
    return path


def anchor_recorded(
    pos: np.ndarray,
    quat: np.ndarray,
    T_start: np.ndarray,
    lead_in_s: float,
    T_task_stance: np.ndarray | None = None,
    T_world_stance: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Place a recorded trajectory (positions ``(T, 3)`` [m], wxyz quats ``(T, 4)``, file frame)
    in the world of ``T_start`` (the robot's start TCP pose) and prepend the lead-in blend.

    With the file's ``T_task_stance`` and the floor frame under the robot here,
    ``T_world_stance`` (both ``(4, 4)``), the trajectory is moved by
    ``T_world_stance @ inv(T_task_stance)``: it is where the recording's task has it relative to
    the robot. Without them it is translated so its first position is the start TCP position.
    """
    if (T_task_stance is None) != (T_world_stance is None):
        raise ValueError("anchor_recorded needs both T_task_stance and T_world_stance, or neither")
    if T_task_stance is not None:
        M = T_world_stance @ geo.invert_transform(T_task_stance)
        pos = geo.transform_points(M, pos)
        quat = geo.quat_multiply(geo.matrix_to_quat(M[:3, :3]), quat)
    else:
        pos = pos - pos[0] + T_start[:3, 3]
    if lead_in_s <= 0.0:
        return pos, quat
    q0 = geo.matrix_to_quat(T_start[:3, :3])
    p_in, q_in = _sample_knots(np.array([0.0, lead_in_s]), np.array([T_start[:3, 3], pos[0]]),
                               np.array([q0, quat[0]]), lead_in_s)  # fmt: skip
    return np.concatenate([p_in[:-1], pos]), np.concatenate([q_in[:-1], quat])


def placed_recordings(
    path: str | Path, T_start: np.ndarray, lead_in_s: float, T_world_stance: np.ndarray | None
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Every trajectory of a recorded file, placed by :func:`anchor_recorded` (by the file's
    ``T_task_stance`` and ``T_world_stance`` when the file has one) with its lead-in."""
    T_task_stance = recorded_stance(path)
    if T_task_stance is not None and T_world_stance is None:
        raise ValueError(f"{path} is placed by its stance: pass the floor frame under the robot (T_world_stance)")
    placement = {} if T_task_stance is None else {"T_task_stance": T_task_stance, "T_world_stance": T_world_stance}
    return [anchor_recorded(p, q, T_start, lead_in_s, **placement) for p, q in load_recorded(path)]


def build_bank(cfg: TrajectoryConfig, T_start: np.ndarray, T_world_stance: np.ndarray) -> TrajectoryBank:
    """All enabled sources in one bank (reproducible from ``cfg.seed``); ``T_start`` is the
    robot's start TCP pose, ``T_world_stance`` the floor frame under it (for placed recordings)."""
    rng = np.random.default_rng(cfg.seed)
    items, sources = [], []
    for _ in range(cfg.random.count):
        items.append(random_trajectory(rng, cfg.random, T_start))
        sources.append("random")
    for _ in range(cfg.pushing.count):
        items.append(pushing_trajectory(rng, cfg.pushing, T_start))
        sources.append("pushing")
    for path in cfg.umi.files:
        recorded = placed_recordings(path, T_start, cfg.umi.lead_in_s, T_world_stance)
        items.extend(recorded)
        sources.extend(["umi"] * len(recorded))
    return TrajectoryBank.from_list(items, sources)
