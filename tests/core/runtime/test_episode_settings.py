"""``episode_settings``: the one mapping from a run config to an episode's settings (runs, collection)."""

from __future__ import annotations

from pathlib import Path

from core.config import parse_config, resolve
from core.registry import default_registry
from core.runtime.run import build_parts, episode_settings
from core.runtime.safety import SafetyConfig

RUN = {"episode_length_s": 7.5, "smoothing_window_s": 0.25, "trajectory_interpolation": "pchip",
       "policy_latency_s": 0.03, "success_hold_s": 0.2, "end_on_success": True, "log_images": False,
       "tcp_response_of": "umi_gripper"}  # fmt: skip


def test_every_run_field_and_the_safety_thresholds_reach_the_episode():
    config = parse_config({"run": RUN, "embodiment": {"name": "ur5e"}, "policy": {"name": "scripted"},
                           "task": {"name": "cup_rearrangement"}, "safety": {"max_odometry_age_s": 0.2}})  # fmt: skip
    resolved = resolve(config, default_registry())
    parts = build_parts(resolved, 4)
    settings = episode_settings(resolved, parts, 4, Path("episode.mcap"))
    assert settings.seed == 4 and settings.log_path == Path("episode.mcap")
    for name in ("episode_length_s", "smoothing_window_s", "trajectory_interpolation", "policy_latency_s",
                 "success_hold_s", "end_on_success", "log_images"):  # fmt: skip
        assert getattr(settings, name) == RUN[name], name
    assert settings.tcp_response is not None and settings.tcp_response == resolved.tcp_response
    assert settings.safety.max_odometry_age_s == 0.2  # [safety] over the defaults
    assert settings.safety.max_odometry_jump_m == SafetyConfig().max_odometry_jump_m
    assert episode_settings(resolved, parts, 4).log_path is None
