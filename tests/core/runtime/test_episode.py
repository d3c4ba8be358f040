"""The episode loop end to end on the reach skeleton, and its MCAP log read independently."""

from __future__ import annotations

import json

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from core.config import parse_config, resolve
from core.registry import default_registry
from core.runtime.episode import Episode, EpisodeSettings
from core.runtime.mcap_log import read_events
from core.runtime.run import build_parts, run_episodes

TARGETS = "tasks/reach/assets/reach_square.npz"


def reach_config(**run):
    return parse_config({
        "run": run,
        "embodiment": {"name": "umi_gripper"},
        "policy": {"name": "replay", "options": {"path": TARGETS}},
        "task": {"name": "reach", "options": {"targets": TARGETS}},
    })


@pytest.fixture(scope="module")
def resolved():
    return resolve(reach_config(), default_registry())


def test_reach_episode_succeeds_and_tracks(resolved, tmp_path):
    summary = run_episodes(resolved, episodes=1, output_dir=tmp_path)
    result = summary.results[0]
    assert result.success and result.survived
    assert result.duration_s == pytest.approx(11.0, abs=0.01)
    assert result.position_error < 0.01  # m: the hand lags the 0.1 m/s square by a few mm
    assert result.orientation_error < 0.02  # rad
    # the square starts where it ends: its success is only reached once the goal is due (8 s in
    # the file, after the replay's approach), not at the start
    assert 8.5 < result.success_reached_s < result.duration_s


def test_a_stiff_arm_given_the_hand_held_gripper_s_response_follows_the_gripper_s_path():
    """The reach square on the gripper and on a UR5e, with and without ``tcp_response_of``:
    after the approach (2 s) the UR5e's TCP keeps to the gripper's path twice as closely."""
    paths = {}
    for name, response in (("umi_gripper", None), ("ur5e", None), ("ur5e", "umi_gripper")):
        config = reach_config(log_mcap=False, tcp_response_of=response)
        config = config.model_copy(update={"embodiment": config.embodiment.model_copy(update={"name": name})})
        samples = []

        def probe(k, episode, samples=samples):
            episode.step_hooks.append(lambda e: samples.append([e.clock.now, *e.true_T_task_tcp()[:3, 3]]))

        summary = run_episodes(resolve(config, default_registry()), episodes=1, on_start=probe)
        assert summary.results[0].success
        paths[name, response] = np.array(samples)
    gripper = paths["umi_gripper", None]
    after = gripper[:, 0] > 2.0

    def distance(path):
        return np.linalg.norm(path[after, 1:] - gripper[after, 1:], axis=1).mean()

    stiff, responding = distance(paths["ur5e", None]), distance(paths["ur5e", "umi_gripper"])
    assert stiff > 0.002  # m: the stiff arm runs ahead of the hand's lag
    assert responding < 0.6 * stiff


def test_the_safety_layer_checks_the_plan_and_the_controller_gets_the_response():
    """With ``tcp_response_of``, start gating, jump checks and clipping see the planned targets
    (a far first target is still caught), and only what they pass is filtered."""
    config = reach_config(log_mcap=False, tcp_response_of="umi_gripper", episode_length_s=2.0)
    config = config.model_copy(update={"embodiment": config.embodiment.model_copy(update={"name": "ur5e"})})
    resolved = resolve(config, default_registry())
    episode = Episode(build_parts(resolved, 0), EpisodeSettings(episode_length_s=2.0, tcp_response=resolved.tcp_response))
    checked, tracked = [], []
    check, step = episode.safety.check, episode.parts.controller.step

    def spy_check(state, reading, preview):
        if preview is not None:
            planned = episode.buffer.preview(preview.now, episode.parts.controller.preview_offsets)
            checked.append(np.abs(preview.T_task_tcp - planned.T_task_tcp).max())
        return check(state, reading, preview)

    def spy_step(state, reading, preview):
        planned = episode.buffer.preview(preview.now, episode.parts.controller.preview_offsets)
        tracked.append(np.linalg.norm(preview.T_task_tcp[0][:3, 3] - planned.T_task_tcp[0][:3, 3]))
        return step(state, reading, preview)

    episode.safety.check, episode.parts.controller.step = spy_check, spy_step
    episode.run()
    assert checked and max(checked) == 0.0  # the safety layer saw the plan itself
    assert tracked and max(tracked) > 0.001  # the controller got the response, trailing the plan


def test_on_start_attaches_probes_to_each_episode_before_it_runs(resolved, tmp_path):
    seen, steps = [], []

    def on_start(k, episode):
        seen.append((k, episode.clock.now, episode.model.opt.timestep))
        episode.step_hooks.append(lambda e: steps.append(k))

    summary = run_episodes(resolved, episodes=2, output_dir=tmp_path, on_start=on_start)
    assert [k for k, _, _ in seen] == [0, 1] and all(t == 0.0 for _, t, _ in seen)
    # the probe ran after every physics step of its own episode, and only of its own
    n_steps = round(summary.results[0].duration_s / seen[0][2])
    assert steps.count(0) == steps.count(1) == n_steps == 2200


def test_mcap_log_is_readable_by_an_independent_reader(resolved, tmp_path):
    summary = run_episodes(resolved, episodes=1, output_dir=tmp_path)
    path = summary.results[0].log_path
    topics, schemas, decoded, events = {}, {}, {}, []
    factory = DecoderFactory()
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            topics[channel.topic] = topics.get(channel.topic, 0) + 1
            schemas[channel.topic] = schema.name if schema else None
            if channel.message_encoding == "json":
                events.append(json.loads(message.data))
            elif channel.topic not in decoded:
                decoded[channel.topic] = factory.decoder_for(channel.message_encoding, schema)(message.data)
    assert schemas["/tcp"] == "foxglove.PoseInFrame"
    assert schemas["/joints"] == "foxglove.JointStates"
    assert schemas["/odometry"] == "foxglove.PoseInFrame"
    assert schemas["/target_trajectory"] == "foxglove.PosesInFrame"
    assert topics["/tcp"] == 550  # 11 s at 50 Hz
    assert decoded["/tcp"].frame_id == "task"
    assert len(decoded["/joints"].joints) == 7
    assert schemas["/events"] == "mobilize.Event"
    assert events[-1]["kind"] == "result" and events[-1]["success"] is True


def test_episode_is_deterministic_for_a_seed(resolved):
    a = Episode(build_parts(resolved, 3), EpisodeSettings(seed=3)).run()
    b = Episode(build_parts(resolved, 3), EpisodeSettings(seed=3)).run()
    assert a.position_error == b.position_error and a.orientation_error == b.orientation_error


def test_interrupted_episode_leaves_a_valid_log(resolved, tmp_path):
    """Ctrl-C in the middle of an episode: the MCAP file is finalised with what was logged."""
    log = tmp_path / "interrupted.mcap"
    episode = Episode(build_parts(resolved, 0), EpisodeSettings(log_path=log))

    def interrupt(ep):
        if ep.clock.now >= 2.0:
            raise KeyboardInterrupt

    episode.step_hooks.append(interrupt)
    with pytest.raises(KeyboardInterrupt):
        episode.run()
    with open(log, "rb") as f:
        reader = make_reader(f)
        stamps = [m.log_time for _, c, m in reader.iter_messages(topics=["/tcp"])]
        summary = reader.get_summary()
    assert summary is not None, "the file must have its summary section (closed properly)"
    assert len(stamps) == 100 and max(stamps) / 1e9 == pytest.approx(1.98, abs=1e-6)


def test_stale_odometry_holds_and_is_recorded(resolved):
    """Odometry frozen from t=5 s on (mid-square): the safety layer holds the pose and logs why."""
    parts = build_parts(resolved, 0)
    source = parts.odometry
    original = source.observe

    def freeze(t, T):
        if t < 5.0:
            original(t, T)

    source.observe = freeze
    episode = Episode(parts, EpisodeSettings())
    result = episode.run()
    reasons = [r for _, kind, r in result.events if kind == "safety"]
    assert any(r.startswith("stale odometry") for r in reasons), reasons
    assert not result.success  # the hand stopped at a corner of the square, away from the goal


def test_cameras_requested_by_a_policy_are_rendered(resolved):
    from core.interfaces.policy import ObservationSpec

    parts = build_parts(resolved, 0)
    seen = []
    policy = parts.policy
    policy.observation_spec = ObservationSpec(cameras={"wrist_camera": (96, 128)})
    predict = policy.predict

    def spy(obs):
        seen.append(obs.images["wrist_camera"].rgb)
        return predict(obs)

    policy.predict = spy
    Episode(parts, EpisodeSettings(episode_length_s=0.3)).run()
    assert seen and seen[0].shape == (96, 128, 3) and seen[0].dtype == np.uint8
    assert seen[0].std() > 1.0  # a real picture, not a blank buffer


def test_a_failed_episode_names_the_unmet_success_conditions(tmp_path):
    """Half a second of the scripted cup expert: the cup is not on its saucer yet, and the
    result, its log and its progress line say which conditions are unmet, and the log says
    where the objects ended."""
    from core.runtime.run import outcome

    config = parse_config({
        "run": {"episode_length_s": 0.5},
        "embodiment": {"name": "umi_gripper"},
        "policy": {"name": "scripted"},
        "task": {"name": "cup_rearrangement"},
    })  # fmt: skip
    result = run_episodes(resolve(config, default_registry()), episodes=1, output_dir=tmp_path).results[0]
    assert not result.success and result.survived
    assert "cup not centred on the saucer" in result.unmet and "cup not touching the saucer" in result.unmet
    assert outcome(result) == f"failure (time_limit: {result.unmet[0]}, +{len(result.unmet) - 1} more)"
    with open(result.log_path, "rb") as f:
        events = [json.loads(m.data) for _, c, m in make_reader(f).iter_messages(topics=["/events"])]
    assert events[-1]["kind"] == "result" and events[-1]["unmet"] == result.unmet
    assert read_events(result.log_path) == events
    # the objects' final state is in the result event: after half a second of the pick the cup
    # still stands where the seed's reset put it, and the saucer too
    fresh = Episode(build_parts(resolve(config, default_registry()), result.seed), EpisodeSettings(seed=result.seed))
    fresh.reset()
    at_reset = fresh.parts.task.privileged_state(fresh.model, fresh.data)
    final = {name: np.array(value) for name, value in events[-1]["final_state"].items()}
    assert final.keys() == at_reset.keys()
    for name in ("cup_pose", "saucer_pose"):
        assert final[name].shape == (4, 4)
        assert np.linalg.norm(final[name][:3, 3] - at_reset[name][:3, 3]) < 1e-3
        np.testing.assert_allclose(final[name][:3, :3], at_reset[name][:3, :3], atol=1e-3)
    assert final["cup_radius"] == pytest.approx(float(at_reset["cup_radius"]))


def test_reading_events_of_a_broken_log_names_the_file(resolved, tmp_path):
    log = run_episodes(resolved, episodes=1, output_dir=tmp_path).results[0].log_path
    whole = open(log, "rb").read()
    assert read_events(log)[-1]["kind"] == "result"
    for name, payload in [("garbage.mcap", b"not an episode log" * 4), ("truncated.mcap", whole[: len(whole) - 10])]:
        broken = tmp_path / name
        broken.write_bytes(payload)
        with pytest.raises(ValueError, match=f"{name} is not a readable episode log"):
            read_events(broken)
