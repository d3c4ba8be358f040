"""The scripted toss on the Go2 + ARX5 (``configs/toss_go2_arx5.toml``) throws the ball into the
bin's region: it leaves the hand near the planned speed, not dropped (see ``policies.scripted.toss``),
and flies most of the way (it lands about 25 cm short of the bin's centre, within the task's 40 cm)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from core.config import load_config, resolve
from core.registry import default_registry
from core.runtime.episode import Episode, EpisodeSettings
from core.runtime.run import build_parts
from tasks.ball_toss.release import ReleaseProbe

CONFIG = Path(__file__).resolve().parents[3] / "configs" / "toss_go2_arx5.toml"


def test_go2_throws_the_ball_towards_the_bin():
    resolved = resolve(load_config(CONFIG), default_registry())
    parts = build_parts(resolved, 3)
    episode = Episode(parts, EpisodeSettings(seed=3, smoothing_window_s=resolved.config.run.smoothing_window_s))
    probe = ReleaseProbe()
    episode.step_hooks.append(probe)
    result = episode.run()
    assert result.success and result.survived
    state = parts.task.privileged_state(episode.model, episode.data)
    assert np.linalg.norm(state["ball_position"][:2] - state["bin_position"][:2]) < 0.35  # m
    v = probe.velocity
    assert v is not None
    planned = parts.policy.behaviour.release_speed
    assert np.linalg.norm(v) > 0.8 * planned  # thrown (a drop leaves at a fraction of it)
    assert np.hypot(v[0], v[1]) > 0.6  # m/s towards the bin: with the hand's earlier release point, 0.15
