"""Run a resolved config: build fresh plugins per episode, run them, summarise.

Episode ``k`` uses seed ``run.seed + k`` and writes ``<output_dir>/episode_<k>.mcap``; episodes
may run side by side in worker processes (``jobs``).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from core.config import ResolvedRun
from core.errors import ConfigError
from core.registry import BuildContext
from core.runtime.episode import Episode, EpisodeParts, EpisodeSettings
from core.runtime.hold_after_release import HoldAfterRelease
from core.runtime.jobs import ordered_in_workers
from core.runtime.metrics import EpisodeResult, RunSummary
from core.runtime.ready_pose import ReadyPoseFirst
from core.runtime.safety import SafetyConfig


def build_parts(resolved: ResolvedRun, seed: int, run_dir: Path | None = None) -> EpisodeParts:
    """Fresh plugin instances for one episode."""
    task_name = resolved.task.entry.name
    embodiment = resolved.embodiment.build(BuildContext(task_name=task_name, seed=seed, run_dir=run_dir))
    context = BuildContext(embodiment=embodiment, task_name=task_name, seed=seed, run_dir=run_dir)
    parts = EpisodeParts(
        embodiment=embodiment,
        controller=resolved.controller.build(context),
        odometry=resolved.odometry.build(context),
        policy=resolved.policy.build(context),
        task=resolved.task.build(context),
    )
    if resolved.config.run.hold_after_release_m is not None:
        parts.policy = HoldAfterRelease(parts.policy, resolved.config.run.hold_after_release_m)
    if resolved.config.run.start_at_ready_pose:
        T_task_ready = parts.task.ready_tcp_pose()
        if T_task_ready is None:
            raise ConfigError(f"[run] start_at_ready_pose: task {task_name!r} has no ready pose; remove the option")
        parts.policy = ReadyPoseFirst(parts.policy, T_task_ready)
    return parts


def episode_settings(resolved: ResolvedRun, parts: EpisodeParts, seed: int, log_path: Path | None = None) -> EpisodeSettings:
    """The run config's settings for one episode of ``parts`` with ``seed``: its ``[run]`` fields,
    the safety layer's thresholds (``[safety]`` over the embodiment's overrides over the defaults)
    and the TCP response; an MCAP log at ``log_path`` (None: none)."""
    cfg = resolved.config.run
    return EpisodeSettings(
        seed=seed,
        episode_length_s=cfg.episode_length_s,
        smoothing_window_s=cfg.smoothing_window_s,
        trajectory_interpolation=cfg.trajectory_interpolation,
        policy_latency_s=cfg.policy_latency_s,
        success_hold_s=cfg.success_hold_s,
        end_on_success=cfg.end_on_success,
        safety=SafetyConfig.model_validate({**parts.embodiment.safety_overrides(), **resolved.config.safety}),
        log_path=log_path,
        log_images=cfg.log_images,
        tcp_response=resolved.tcp_response,
    )


def run_episodes(
    resolved: ResolvedRun,
    episodes: int | None = None,
    on_episode: Callable[[int, EpisodeResult], None] | None = None,
    output_dir: Path | None = None,
    video: Path | None = None,
    on_start: Callable[[int, Episode], None] | None = None,
    jobs: int = 1,
) -> RunSummary:
    """Run the config's episodes (or ``episodes``) and return the summary.

    With ``video``, episode 0 is also recorded to that MP4 file from the scene camera.
    ``on_start(k, episode)`` is called with each episode before it runs (to attach probes to
    ``episode.step_hooks``).

    ``jobs > 1`` runs the episodes in that many worker processes
    (:func:`~core.runtime.jobs.ordered_in_workers`). Each episode is a function of its seed
    alone, so the results are those of ``jobs = 1``, episode for episode, and ``on_episode`` is
    called here in seed order. ``video`` and ``on_start`` need the episode in this process: with
    them ``jobs`` must be 1.
    """
    cfg = resolved.config.run
    out = Path(output_dir or cfg.output_dir)
    n = episodes or cfg.episodes
    if jobs > 1 and (video is not None or on_start is not None):
        raise ValueError("a video or an on_start hook needs the episodes in this process: run them with jobs = 1")
    calls = [(resolved, k, out, video if k == 0 else None, on_start) for k in range(n)]
    results = []
    for k, result in enumerate(ordered_in_workers(run_episode, calls, jobs)):
        results.append(result)
        if on_episode is not None:
            on_episode(k, result)
    return RunSummary(results)


def run_episode(
    resolved: ResolvedRun, k: int, out: Path, video: Path | None = None,
    on_start: Callable[[int, Episode], None] | None = None,
) -> EpisodeResult:
    """Episode ``k`` of the run (seed ``run.seed + k``, log ``out/episode_<k>.mcap``), from fresh plugins."""
    cfg = resolved.config.run
    seed = cfg.seed + k
    parts = build_parts(resolved, seed, out)
    episode = Episode(parts, episode_settings(resolved, parts, seed, out / f"episode_{k:03d}.mcap" if cfg.log_mcap else None))
    recorder = None
    if video is not None:
        from core.runtime.video import VideoRecorder

        recorder = VideoRecorder(video, episode.model)
        episode.step_hooks.append(recorder)
    if on_start is not None:
        on_start(k, episode)
    try:
        return episode.run()
    finally:
        parts.odometry.close()
        if recorder is not None:
            recorder.close()


def outcome(result: EpisodeResult) -> str:
    """``success``, or ``failure (<termination>)``, then the task's first unmet condition and how
    many more there are (all of them: ``result.unmet`` and the log's result event)."""
    if result.success:
        return "success"
    first, *more = result.unmet or [""]
    unmet = f": {first}" + (f", +{len(more)} more" if more else "") if first else ""
    return f"failure ({result.termination}{unmet})"


def episode_line(label: str, k: int, n: int, result: EpisodeResult) -> str:
    """One progress line for episode ``k`` (0-based) of ``n``: seed, outcome, mean TCP error [cm]."""
    return f"  {label} {k + 1}/{n} seed {result.seed}: {outcome(result)}, {100 * result.position_error:.2f} cm"
