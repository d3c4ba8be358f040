"""``mobilize collect``: record demonstrations in the UMI dataset layout from simulated episodes.

Each episode of a run config (normally the ``scripted`` expert on the hand-held ``umi_gripper``,
as a person would collect UMI data) runs through the real runtime while a step hook records,
at the UMI camera rate (59.94 fps by default), the wrist-camera image, the true TCP pose in the
task frame (UMI gets it from SLAM) and the gripper width, by default the demonstrator's
command at that frame (:mod:`.expert_commands`), and the simulator's object poses (the task's
``privileged_state`` entries that are ``(4, 4)`` poses; UMI's readers ignore them, encoder
pre-training may use them as targets). Only successful episodes are kept
(``--keep-failures`` keeps all). The result is written with
:class:`policies.umi_diffusion.dataset.DatasetWriter`, one episode at a time (an
interrupted collection keeps the episodes it finished).

With ``--learner CONFIG`` the policy of that run config drives the robot while the
demonstrator plans in the background and takes over where the learner strays too far
(DAgger, :class:`~.expert_commands.ShadowedPolicy`); all episodes are kept, since the
learner's failures are the states it needs the expert's commands at.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import mujoco
import numpy as np

from core.config import ResolvedRun, load_config, resolve
from core.registry import BuildContext, default_registry
from core.runtime.episode import Episode
from core.runtime.jobs import add_jobs_argument, ordered_in_workers
from core.runtime.run import build_parts, episode_settings
from policies.umi_diffusion.dataset import DatasetWriter
from policies.umi_diffusion.expert_commands import CommandRecorder, ShadowedPolicy, expert_share
from policies.umi_diffusion.perturb import PerturbedPolicy

UMI_CAMERA_FPS = 59.94


class DemoRecorder:
    """Step hook sampling image, TCP pose and gripper width every ``1 / fps`` s of sim time, and
    the expert's command when given its ``commands`` recorder."""

    def __init__(self, episode: Episode, image_size: int, fps: float = UMI_CAMERA_FPS, camera: str = "wrist_camera",
                 commands: CommandRecorder | None = None):  # fmt: skip
        self.period = 1.0 / fps
        self.commands = commands
        self.commanded_poses: list[np.ndarray] = []
        self.commanded_widths: list[float] = []
        self.next_t = 0.0
        self.camera = camera
        self.renderer = mujoco.Renderer(episode.model, image_size, image_size)
        self.images: list[np.ndarray] = []
        self.poses: list[np.ndarray] = []
        self.widths: list[float] = []
        self.object_poses: dict[str, list[np.ndarray]] = {}

    def __call__(self, episode: Episode) -> None:
        t = episode.data.time
        if t + 1e-9 < self.next_t:
            return
        self.next_t += self.period
        self.renderer.update_scene(episode.data, camera=self.camera)
        self.images.append(self.renderer.render().copy())
        self.poses.append(episode.true_T_task_tcp())
        self.widths.append(episode.actuator.gripper_width())
        state = episode.parts.task.privileged_state(episode.model, episode.data)
        for name, value in state.items():
            if np.shape(value) == (4, 4):
                self.object_poses.setdefault(name, []).append(np.array(value, dtype=np.float64))
        if self.commands is not None:
            T, w = self.commands.command(t)
            self.commanded_poses.append(T)
            self.commanded_widths.append(w)

    def episode(self) -> dict[str, np.ndarray]:
        out = {
            "camera0_rgb": np.stack(self.images),
            "T_task_tcp": np.stack(self.poses),
            "gripper_width": np.array(self.widths),
        }
        if self.commands is not None:
            out["commanded_T_task_tcp"] = np.stack(self.commanded_poses)
            out["commanded_gripper_width"] = np.array(self.commanded_widths)
        if self.object_poses:
            out["object_poses"] = {name: np.stack(v) for name, v in self.object_poses.items()}
        return out

    def close(self) -> None:
        self.renderer.close()


@dataclass(frozen=True)
class EpisodeRecipe:
    """How each episode of a collection is driven and recorded (everything but its seed): the
    demonstrator's run, the DAgger learner's (or None), the recorder's settings and the noise
    injection. Sent whole to worker processes."""

    resolved: ResolvedRun
    learner_run: ResolvedRun | None
    image_size: int
    fps: float
    commands: bool
    perturb_m: float
    perturb_rad: float
    perturb_time_constant_s: float
    takeover_m: float
    takeover_rad: float


@dataclass
class RecordedEpisode:
    """One collected episode: whether it succeeded, its arrays (:meth:`DemoRecorder.episode`) and,
    in a DAgger round, how many of the learner's predictions there were and how many the expert drove."""

    seed: int
    success: bool
    data: dict
    frames: int
    predictions: int | None = None
    expert_predictions: int | None = None


def record_episode(recipe: EpisodeRecipe, seed: int) -> RecordedEpisode:
    """Run one episode of ``recipe`` with ``seed`` and record it (in this process or a worker)."""
    resolved = recipe.resolved
    parts = build_parts(resolved, seed)
    recorder_of_commands = CommandRecorder(parts.policy) if recipe.commands else None
    driver = recorder_of_commands or parts.policy  # the expert's own, unperturbed commands
    if recipe.perturb_m > 0 or recipe.perturb_rad > 0:
        driver = PerturbedPolicy(driver, recipe.perturb_m, recipe.perturb_rad, recipe.perturb_time_constant_s)
    if recipe.learner_run is not None:
        context = BuildContext(embodiment=parts.embodiment, task_name=resolved.task.entry.name, seed=seed)
        driver = ShadowedPolicy(recipe.learner_run.policy.build(context), recorder_of_commands, recipe.takeover_m,
                                recipe.takeover_rad)  # fmt: skip
    parts = replace(parts, policy=driver)
    episode = Episode(parts, episode_settings(resolved, parts, seed))
    recorder = DemoRecorder(episode, recipe.image_size, recipe.fps, commands=recorder_of_commands)
    episode.step_hooks.append(recorder)
    try:
        result = episode.run()
    finally:
        recorder.close()
        parts.odometry.close()
    shadowed = isinstance(driver, ShadowedPolicy)
    return RecordedEpisode(
        seed=seed, success=result.success, data=recorder.episode(), frames=len(recorder.images),
        predictions=driver.predictions if shadowed else None,
        expert_predictions=driver.expert_predictions if shadowed else None,
    )


def collect(config: Path, out: Path, episodes: int, image_size: int = 96, fps: float = UMI_CAMERA_FPS,
            keep_failures: bool = False, seed: int | None = None, log=print, perturb_m: float = 0.0,
            perturb_rad: float = 0.0, perturb_time_constant_s: float = 0.5, commands: bool = True,
            learner: Path | None = None, takeover_m: float = 0.03, takeover_rad: float = 0.3,
            jobs: int = 1) -> dict[str, float]:  # fmt: skip
    """Run ``episodes`` episodes of ``config`` and write the kept ones to ``out`` (zarr). With
    ``perturb_m`` / ``perturb_rad`` the expert's commands get smooth random offsets
    (:mod:`.perturb`); with ``commands`` the expert's (unperturbed) commands are recorded; with
    ``learner`` (a run config) its policy drives and the expert commands in the background,
    taking over beyond ``takeover_m`` / ``takeover_rad`` (DAgger, :mod:`.expert_commands`;
    needs ``commands``, keeps every episode). ``jobs``: worker processes recording episodes side
    by side; they are written in seed order, so the dataset is the one ``jobs = 1`` writes."""
    resolved = resolve(load_config(config), default_registry(), source=str(config))
    learner_run = None if learner is None else resolve(load_config(learner), default_registry(), source=str(learner))
    if learner_run is not None and not commands:
        raise SystemExit("--learner records the expert's commands at the learner's states: it cannot run with --no-commands")
    if learner_run is not None and (perturb_m > 0 or perturb_rad > 0):
        raise SystemExit("--learner and --perturb-m/--perturb-rad are two ways to collect off-path states; use one")
    keep_failures = keep_failures or learner_run is not None
    first_seed = resolved.config.run.seed if seed is None else seed
    recipe = EpisodeRecipe(resolved, learner_run, image_size, fps, commands, perturb_m, perturb_rad,
                           perturb_time_constant_s, takeover_m, takeover_rad)  # fmt: skip
    writer: DatasetWriter | None = None  # opened at the first kept episode: never an empty dataset
    successes, start = 0, time.perf_counter()
    predictions = expert_predictions = 0  # DAgger: over the whole round
    seeds = [first_seed + k for k in range(episodes)]
    try:
        for k, recorded in enumerate(ordered_in_workers(record_episode, [(recipe, seed) for seed in seeds], jobs)):
            successes += recorded.success
            if recorded.success or keep_failures:
                writer = writer or DatasetWriter(out)
                writer.append(recorded.data)  # on disk now: an interruption keeps it
            share = ""
            if recorded.predictions is not None:
                predictions += recorded.predictions
                expert_predictions += recorded.expert_predictions
                share = f", expert drove {expert_share(recorded.expert_predictions, recorded.predictions):.0%}"
            log(f"episode {k + 1}/{episodes} seed {recorded.seed}: {'success' if recorded.success else 'failure'}"
                f"{share}, {recorded.frames} frames, kept {len(writer) if writer else 0}, "
                f"{time.perf_counter() - start:.0f} s")  # fmt: skip
    finally:
        if writer is not None:
            writer.close()
    if writer is None:
        raise SystemExit("no episode succeeded: nothing to write (use --keep-failures to write them anyway)")
    log(f"wrote {out}: {len(writer)} episodes, {writer.frames} frames of {image_size}x{image_size} px at {fps:g} fps")
    summary = {"episodes": float(episodes), "kept": float(len(writer)), "success_rate": successes / episodes}
    if learner_run is not None:
        summary["expert_share"] = expert_share(expert_predictions, predictions)
        log(f"DAgger round: the expert drove {summary['expert_share']:.1%} of {predictions} predictions; "
            f"{successes} of {episodes} episodes succeeded with its help")  # fmt: skip
    return summary


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", type=Path, help="run config of the demonstrator (e.g. configs/cup_umi_gripper.toml)")
    parser.add_argument("out", type=Path, help="output dataset (.zarr directory or .zarr.zip)")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--image-size", type=int, default=96, help="square wrist-camera images [px] (UMI: 224)")
    parser.add_argument("--fps", type=float, default=UMI_CAMERA_FPS, help="recording rate [Hz]")
    parser.add_argument("--seed", type=int, help="seed of the first episode (default: the config's)")
    parser.add_argument("--keep-failures", action="store_true", help="also keep episodes that failed")
    parser.add_argument("--perturb-m", type=float, default=0.0,
                        help="noise injection: std [m] of a smooth random offset added to the expert's commanded TCP "
                             "positions (0: none)")
    parser.add_argument("--perturb-rad", type=float, default=0.0,
                        help="noise injection: std [rad] of the offset rotation of the commanded TCP (0: none)")
    parser.add_argument("--perturb-time-constant-s", type=float, default=0.5,
                        help="correlation time [s] of the noise injection")
    parser.add_argument("--no-commands", dest="commands", action="store_false",
                        help="record only UMI's arrays, not the demonstrator's commanded poses")
    parser.add_argument("--learner", type=Path,
                        help="DAgger: a run config whose policy drives while the demonstrator plans in the background "
                             "and takes over beyond --takeover-m/--takeover-rad; keeps every episode")
    parser.add_argument("--takeover-m", type=float, default=0.03,
                        help="DAgger: the expert drives while the learner is farther than this from its command [m]")
    parser.add_argument("--takeover-rad", type=float, default=0.3,
                        help="DAgger: ... or turned farther than this [rad]")
    add_jobs_argument(parser)


def run(args: argparse.Namespace) -> int:
    collect(args.config, args.out, args.episodes, args.image_size, args.fps, args.keep_failures, args.seed,
            perturb_m=args.perturb_m, perturb_rad=args.perturb_rad,
            perturb_time_constant_s=args.perturb_time_constant_s, commands=args.commands, learner=args.learner,
            takeover_m=args.takeover_m, takeover_rad=args.takeover_rad, jobs=args.jobs)  # fmt: skip
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(p)
    sys.exit(run(p.parse_args()))
