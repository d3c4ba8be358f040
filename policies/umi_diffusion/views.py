"""``mobilize collect-views``: wrist-camera views of many new scenes, for encoder pre-training.

A demonstration set shows the encoder a few hundred scenes, each from the one path the expert
took. This collector shows it thousands: for every scene (a task reset of its own seed) it
stages ``views_per_scene`` states copied from random frames of a **reference** dataset (a
``mobilize collect`` set with object poses) and renders the wrist camera of the hand-held
gripper in each. No physics runs: the gripper and the objects are teleported, so a view costs a
forward pass and a render.

A reference frame is carried into the new scene relative to the object it is about
(:func:`reference_phases`): the **manipulated** object is the one that travels farthest in the
reference episode, the **target** the other object nearest to where it ends.

* before the grasp (the first close of the gripper, :func:`~.pretrain.key_frames`) the TCP keeps
  its pose relative to the manipulated object, which stays where the new scene put it;
* while held, the TCP keeps its pose relative to the target and the manipulated object its
  pose relative to the TCP (it is carried);
* after the release, the TCP and the manipulated object keep their poses relative to the target.

Every other object stays where the new scene put it. Then the TCP pose gets a random offset
(``perturb_m`` per axis [m], ``perturb_rad`` per rotation-vector axis [rad], carried objects
move with it), so the views also cover the states beside the expert's path a learner visits.
The reference frame is drawn by phase (``phase_weights``, :data:`PHASE_WEIGHTS`).
The result is a UMI-layout dataset, one episode per scene, with the true TCP poses, the gripper
widths and the object poses: what ``train-policy --encoder-pretrain-views`` needs. Its frames
are not a motion: they are no demonstrations.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import mujoco
import numpy as np

from core import geometry as geo
from core.capabilities import Capability
from core.config import load_config, resolve
from core.errors import ConfigError
from core.registry import default_registry
from core.runtime.episode import Episode
from core.runtime.run import build_parts, episode_settings
from embodiments.umi_gripper.embodiment import pose_to_q
from policies.umi_diffusion.dataset import DatasetWriter, UmiDataset, open_dataset
from policies.umi_diffusion.pretrain import key_frames

#: phases of a reference frame (see the module docstring)
APPROACH, HELD, RELEASED = 0, 1, 2
#: a perturbed TCP is kept at least this high above the table top, unless its reference was lower [m]
MIN_TCP_HEIGHT_M = 0.01
#: default share of the views staged from each phase (approach, held, released): a reference
#: episode spends most of its frames after the release, the grasp needs the views before it
PHASE_WEIGHTS = (0.5, 0.3, 0.2)
#: scenes between two progress lines
PROGRESS_SCENES = 100


@dataclass(frozen=True)
class ReferencePhases:
    """Which objects a reference dataset's frames are about (see the module docstring)."""

    manipulated: str
    target: str
    #: ``(N,)`` phase of every frame: :data:`APPROACH`, :data:`HELD` or :data:`RELEASED`
    phase: np.ndarray


def reference_phases(ds: UmiDataset) -> ReferencePhases:
    """The manipulated object, its target and each frame's phase in reference dataset ``ds``."""
    poses = ds.object_poses or {}
    if len(poses) < 2:
        raise ConfigError(f"a reference dataset needs the poses of at least two objects (it has: {', '.join(poses) or 'none'}); "
                          "collect it with `mobilize collect` on a task that reports them")  # fmt: skip
    starts = ds.episode_starts()
    last = ds.episode_ends - 1
    travel = {name: float(np.median(np.linalg.norm(T[last, :3, 3] - T[starts, :3, 3], axis=-1))) for name, T in poses.items()}
    manipulated = max(travel, key=travel.get)
    end = poses[manipulated][last, :2, 3]
    gaps = {name: float(np.median(np.linalg.norm(T[last, :2, 3] - end, axis=-1))) for name, T in poses.items()
            if name != manipulated}  # fmt: skip
    target = min(gaps, key=gaps.get)
    phase = np.full(len(ds), APPROACH, dtype=np.int8)
    for s, e in zip(starts, ds.episode_ends):
        close, reopen = key_frames(ds.gripper_width[s:e])
        if close < reopen:
            phase[s + close : s + reopen] = HELD
            phase[s + reopen : e] = RELEASED
    return ReferencePhases(manipulated, target, phase)


def staged_poses(
    ds: UmiDataset, phases: ReferencePhases, j: int, scene: dict[str, np.ndarray], offset: np.ndarray
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """``(T_task_tcp, {object: T_task_object})`` of reference frame ``j`` carried into a new scene
    whose objects rest at ``scene`` ``{name: (4, 4)}`` (task frame), the TCP then moved by
    ``offset`` ``(4, 4)`` (applied in the task frame about the TCP; carried objects move with it)."""
    ref = {name: T[j] for name, T in ds.object_poses.items()}
    m, t = phases.manipulated, phases.target
    anchor = m if phases.phase[j] == APPROACH else t
    T_tcp = scene[anchor] @ geo.relative_transform(ref[anchor], ds.T_task_tcp[j])
    moved = T_tcp.copy()
    moved[:3, :3] = offset[:3, :3] @ T_tcp[:3, :3]
    moved[:3, 3] = T_tcp[:3, 3] + offset[:3, 3]
    moved[2, 3] = max(moved[2, 3], min(T_tcp[2, 3], MIN_TCP_HEIGHT_M))
    objects = dict(scene)
    if phases.phase[j] == HELD:
        objects[m] = moved @ geo.relative_transform(ds.T_task_tcp[j], ref[m])
    elif phases.phase[j] == RELEASED:
        objects[m] = scene[t] @ geo.relative_transform(ref[t], ref[m])
    return moved, objects


def reference_sampler(phases: ReferencePhases, weights: tuple[float, float, float]):
    """``rng -> frame index`` of the reference: a phase drawn with ``weights`` (phases without
    frames are left out and the rest renormalised), then a frame of it uniformly."""
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (3,) or np.any(w < 0) or not np.isfinite(w).all() or w.sum() <= 0:
        raise ConfigError(f"phase weights are three non-negative numbers, not all zero (approach, held, released), "
                          f"got {weights}")  # fmt: skip
    frames = [np.flatnonzero(phases.phase == k) for k in (APPROACH, HELD, RELEASED)]
    w = np.where([len(f) > 0 for f in frames], w, 0.0)
    if w.sum() <= 0:
        raise ConfigError(f"the reference has no frame in the phases of positive weight {weights}; give another phase weight")
    w = w / w.sum()

    def sample(rng: np.random.Generator) -> int:
        f = frames[int(rng.choice(3, p=w))]
        return int(f[rng.integers(len(f))])

    return sample


def random_offset(rng: np.random.Generator, perturb_m: float, perturb_rad: float) -> np.ndarray:
    """A ``(4, 4)`` offset: Gaussian translation of std ``perturb_m`` [m] and rotation vector of
    std ``perturb_rad`` [rad], per axis."""
    return geo.make_transform(geo.rotvec_to_matrix(rng.normal(0.0, perturb_rad, 3)), rng.normal(0.0, perturb_m, 3))


def collect_views(config: Path, reference: Path, out: Path, scenes: int, views_per_scene: int = 16,
                  image_size: int = 96, seed: int | None = None, perturb_m: float = 0.02, perturb_rad: float = 0.1,
                  phase_weights: tuple[float, float, float] = PHASE_WEIGHTS, camera: str = "wrist_camera",
                  log=print) -> dict[str, float]:  # fmt: skip
    """Write ``scenes`` episodes of ``views_per_scene`` staged views each to ``out`` (see the
    module docstring); scene ``k`` is the task reset of seed ``seed + k`` (default: the config's).
    ``log`` (None: quiet) gets a line every :data:`PROGRESS_SCENES` scenes."""
    log = log or (lambda line: None)
    if scenes < 1 or views_per_scene < 1:
        raise ConfigError(f"need at least one scene and one view per scene, got {scenes} and {views_per_scene}")
    if perturb_m < 0 or perturb_rad < 0:
        raise ConfigError(f"perturbations are standard deviations: >= 0, got {perturb_m} m and {perturb_rad} rad")
    resolved = resolve(load_config(config), default_registry(), source=str(config))
    ref = open_dataset(reference, images=False)
    phases = reference_phases(ref)
    sample = reference_sampler(phases, phase_weights)
    first_seed = resolved.config.run.seed if seed is None else seed
    parts = build_parts(resolved, first_seed)
    if not parts.embodiment.has(Capability.FLOATING):
        raise ConfigError(f"collect-views teleports the gripper: the run config's embodiment must be floating "
                          f"(umi_gripper), not {parts.embodiment.name!r}")  # fmt: skip
    settings = episode_settings(resolved, parts, first_seed)
    episode = Episode(parts, settings)
    task, actuator = parts.task, episode.actuator
    T_base_task = geo.invert_transform(actuator.T_world_base()) @ task.T_world_task
    renderer = mujoco.Renderer(episode.model, image_size, image_size)
    rng = np.random.default_rng(first_seed)
    log(f"reference {reference}: {len(ref)} frames, manipulated object {phases.manipulated!r}, target {phases.target!r}; "
        f"approach/held/released {np.bincount(phases.phase, minlength=3).tolist()} frames")  # fmt: skip
    start = time.perf_counter()
    try:
        with DatasetWriter(out) as writer:
            for k in range(scenes):
                episode.settings = replace(settings, seed=first_seed + k)
                episode.reset()
                scene = {name: T for name, T in task.privileged_state(episode.model, episode.data).items()
                         if np.shape(T) == (4, 4)}  # fmt: skip
                missing = sorted(set(ref.object_poses) - set(scene))
                if missing:
                    raise ConfigError(f"the reference dataset has object poses {missing} the run config's task does not report")
                frames: dict[str, list] = {"camera0_rgb": [], "T_task_tcp": [], "gripper_width": []}
                object_poses: dict[str, list] = {name: [] for name in ref.object_poses}
                for _ in range(views_per_scene):
                    j = sample(rng)
                    T_tcp, objects = staged_poses(ref, phases, j, scene, random_offset(rng, perturb_m, perturb_rad))
                    for name, T in objects.items():
                        task.set_object_pose(episode.model, episode.data, name, T)
                    actuator.set_joint_positions(pose_to_q(T_base_task @ T_tcp), float(ref.gripper_width[j]))
                    renderer.update_scene(episode.data, camera=camera)
                    frames["camera0_rgb"].append(renderer.render().copy())
                    frames["T_task_tcp"].append(episode.true_T_task_tcp())
                    frames["gripper_width"].append(actuator.gripper_width())
                    state = task.privileged_state(episode.model, episode.data)
                    for name in object_poses:
                        object_poses[name].append(state[name])
                writer.append({**{key: np.stack(v) for key, v in frames.items()},
                               "object_poses": {name: np.stack(v) for name, v in object_poses.items()}})  # fmt: skip
                if (k + 1) % PROGRESS_SCENES == 0 or k + 1 == scenes:
                    rate = writer.frames / (time.perf_counter() - start)
                    log(f"scene {k + 1}/{scenes}: {writer.frames} views, {rate:.0f} views/s, "
                        f"{(scenes - k - 1) * views_per_scene / rate / 60:.1f} min left")  # fmt: skip
    finally:
        renderer.close()
        parts.odometry.close()
    log(f"wrote {out}: {scenes} scenes, {scenes * views_per_scene} views of {image_size}x{image_size} px")
    return {"scenes": float(scenes), "views": float(scenes * views_per_scene), "seconds": time.perf_counter() - start}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", type=Path, help="run config with the hand-held gripper (e.g. configs/cup_umi_gripper.toml)")
    parser.add_argument("reference", type=Path, help="`mobilize collect` dataset with object poses whose states are staged")
    parser.add_argument("out", type=Path, help="output dataset (.zarr directory or .zarr.zip)")
    parser.add_argument("--scenes", type=int, default=1000, help="task resets (seeds seed, seed + 1, ...)")
    parser.add_argument("--views-per-scene", type=int, default=16)
    parser.add_argument("--image-size", type=int, default=96, help="square wrist-camera images [px]; match the demonstrations")
    parser.add_argument("--seed", type=int, help="seed of the first scene (default: the config's); keep evaluation seeds out")
    parser.add_argument("--perturb-m", type=float, default=0.02, help="std of the TCP's random offset per axis [m]")
    parser.add_argument("--perturb-rad", type=float, default=0.1, help="std of the TCP's random rotation per axis [rad]")
    parser.add_argument("--phase-weights", type=lambda s: tuple(float(x) for x in s.split(",")), default=PHASE_WEIGHTS,
                        help="shares of the views staged before the grasp, while held and after the release "
                             f"(default {','.join(map(str, PHASE_WEIGHTS))})")


def run(args: argparse.Namespace) -> int:
    collect_views(args.config, args.reference, args.out, args.scenes, args.views_per_scene, args.image_size, args.seed,
                  args.perturb_m, args.perturb_rad, args.phase_weights)  # fmt: skip
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(p)
    sys.exit(run(p.parse_args()))
