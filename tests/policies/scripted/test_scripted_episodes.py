"""One full scripted episode per task on the hand-held gripper, from the shipped configs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from core import geometry as geo
from core.config import load_config, resolve
from core.registry import default_registry
from core.runtime.episode import Episode, EpisodeSettings
from core.runtime.run import build_parts
from core.umi import tcp_heading
from policies.scripted.push import ARRIVED_M
from tasks.cup_rearrangement import scene as cup_scene

CONFIGS = Path(__file__).resolve().parents[3] / "configs"


def run(config: str, seed: int, hook=None, end_on_success: bool = False, episode_length_s: float | None = None):
    resolved = resolve(load_config(CONFIGS / config), default_registry())
    parts = build_parts(resolved, seed)
    smoothing = resolved.config.run.smoothing_window_s
    settings = EpisodeSettings(seed=seed, smoothing_window_s=smoothing, end_on_success=end_on_success,
                               episode_length_s=episode_length_s)  # fmt: skip
    episode = Episode(parts, settings)
    if hook is not None:
        episode.step_hooks.append(lambda ep: hook(ep, parts))
    return episode.run(), parts, episode


def phases(parts) -> list[str]:
    return [p for _, p in parts.policy.behaviour.history]


def test_cup_episode_succeeds():
    result, parts, ep = run("cup_umi_gripper.toml", seed=11)
    assert result.success and result.survived
    assert phases(parts) == ["pick", "lift", "carry", "done"]
    assert result.position_error < 0.005  # m: the hand tracks the expert's 0.25 m/s moves closely


def test_cup_episode_reaches_its_success_and_ends_there_with_end_on_success():
    """The episode above: it runs to the time limit and records when the cup had rested on the
    saucer for 0.5 s; with ``end_on_success`` the same episode ends right there, a success; with
    a time limit before the 0.5 s are up, the success at the end counts as reached there."""
    held_since = []

    def watch(ep, parts):
        if not parts.task.success(ep.model, ep.data):
            held_since.clear()
        elif not held_since:
            held_since.append(ep.clock.now)

    full, parts, _ = run("cup_umi_gripper.toml", seed=11, hook=watch)
    assert full.success and full.termination == "time_limit" and full.duration_s == pytest.approx(20.0)
    assert full.success_reached_s == pytest.approx(held_since[0] + 0.5, abs=0.025)  # one control tick
    stopped, _, _ = run("cup_umi_gripper.toml", seed=11, end_on_success=True)
    assert stopped.success and stopped.survived and stopped.termination == "success" and stopped.unmet == []
    assert stopped.duration_s == pytest.approx(full.success_reached_s, abs=0.006)
    assert stopped.success_reached_s == full.success_reached_s < parts.task.episode_length_s - 2.0
    assert [kind for _, kind, _ in stopped.events] == ["success_reached", "termination"]
    # a time limit 0.2 s after the cup came to rest: a success, reached at the end
    short, _, _ = run("cup_umi_gripper.toml", seed=11, episode_length_s=round(held_since[0] + 0.2, 2))
    assert short.success and short.success_reached_s == pytest.approx(short.duration_s)
    assert ("the task's success holds at the time limit") in [reason for _, _, reason in short.events]


def test_fixed_side_cup_demonstration_ends_at_wrist_yaw_plus_90():
    starts = []

    def first_handle(ep, parts):
        if not starts:
            starts.append(cup_scene.handle_yaw(parts.task.privileged_state(ep.model, ep.data)["cup_pose"][:3, :3]))

    for seed in (0, 3):  # scenes where the default rule (cup_umi_gripper_decoys.toml) ends at yaw -90 deg
        starts.clear()
        result, parts, ep = run("cup_umi_gripper_decoys_fixed_side.toml", seed=seed, hook=first_handle)
        assert result.success
        assert phases(parts) == ["pick", "lift", "carry", "done"]
        assert abs(geo.wrap_angle(starts[0] - np.pi / 2)) > np.radians(15)  # the cup had to be turned
        yaw = tcp_heading(ep.true_T_task_tcp()[:3, :3])
        assert np.degrees(abs(geo.wrap_angle(yaw - np.pi / 2))) < 8.0


def test_cup_expert_regrasps_a_cup_knocked_out_of_the_hand():
    state = {"knocked": False}

    def knock(ep, parts):
        b = parts.policy.behaviour
        if not state["knocked"] and b.phase == "carry" and ep.data.time > b.history[-1][0] + 0.5:
            state["knocked"] = True
            saucer = parts.task._poses(ep.model, ep.data)[1][:2, 3]
            away = -saucer / max(np.linalg.norm(saucer), 1e-3) * 0.12  # the table's other side
            parts.task.set_object_pose(ep.model, ep.data, "cup_pose", cup_scene.cup_transform(away[0], away[1], 1.0, 1e-4))

    result, parts, _ = run("cup_umi_gripper.toml", seed=0, hook=knock)
    assert state["knocked"]
    assert phases(parts) == ["pick", "lift", "carry", "pick", "lift", "carry", "done"]
    assert result.success


def test_push_episode_succeeds():
    result, parts, ep = run("push_umi_gripper.toml", seed=3)
    assert result.success and result.survived
    assert phases(parts)[:2] == ["approach", "push"] and phases(parts)[-1] == "done"
    state = parts.task.privileged_state(ep.model, ep.data)
    miss = np.linalg.norm(state["kettlebell_pose"][:2, 3] - state["goal_position"][:2])
    # the expert stops within ARRIVED_M (10 cm) of the centre, 5 cm inside the 15 cm region
    assert miss < ARRIVED_M + 0.01


def test_toss_episode_lands_in_the_bin():
    result, parts, ep = run("toss_umi_gripper.toml", seed=5)
    assert result.success and result.survived
    assert phases(parts) == ["pick", "lift", "windup", "throw", "done"]
    state = parts.task.privileged_state(ep.model, ep.data)
    inside = np.abs(state["ball_position"][:2] - state["bin_position"][:2]) < float(state["bin_half_size"])
    assert inside.all()
    assert 1.8 < parts.policy.behaviour.release_speed < 2.6  # m/s, ballistic for 0.9 m


@pytest.mark.slow
@pytest.mark.parametrize("config", ["cup_umi_gripper.toml", "push_umi_gripper.toml", "toss_umi_gripper.toml"])
def test_ten_seeds_succeed(config):
    assert all(run(config, seed)[0].success for seed in range(100, 110))
