"""Replaying a demonstration's own action chunks through the policy's I/O reproduces it.

The network is replaced by the demonstration: each prediction returns the action chunk of the
frame at the observation time, which is exactly what training regresses to. Everything else
is real: the scripted demonstration collected on the simulated UMI gripper, the observation
history, action decoding, anchoring, the gripper squeeze, the runtime's trajectory merging and
the controller. A policy that predicted perfectly could do no better than this.

Chunks built from the *measured* poses (UMI's actions) need the planned anchor and the squeeze;
chunks built from the expert's *commanded* poses (recorded by ``collect``) succeed as UMI runs
them, composed onto the observed pose with the widths as they are. And what the network is
given during the replay is what training gives it for the same frame.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from core.config import PluginChoice, load_config, resolve
from core.registry import default_registry
from core.runtime.episode import Episode, EpisodeSettings
from core.runtime.run import build_parts
from core.runtime.safety import SafetyConfig
from policies.umi_diffusion.collect import collect
from policies.umi_diffusion.dataset import make_sample, open_dataset
from policies.umi_diffusion.fixtures import write_fixture_checkpoint

CONFIG = "configs/cup_umi_diffusion.toml"
SEED = 0
CHECKPOINT = "policies/umi_diffusion/assets/tiny_random.ckpt"  # its network is not used


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    path = tmp_path_factory.mktemp("demo") / "cup.zarr"
    collect("configs/cup_umi_gripper.toml", path, episodes=1, image_size=32, seed=SEED, log=lambda _: None)
    return open_dataset(path)


@pytest.fixture(scope="module")
def measured(demo):
    """The same demonstration without the expert's commands: actions from the measured poses."""
    return replace(demo, commanded_T_task_tcp=None, commanded_gripper_width=None)


def _replay(ds, inputs=None, episode_length_s=None, **options):
    """Run the episode with the network replaced by the demonstration; ``inputs``, a list, gets
    ``(frame, network input batch)`` of every prediction."""
    cfg = load_config(CONFIG)
    opts = {"checkpoint": CHECKPOINT, "augmentation": "deterministic", "num_threads": 1} | options
    # the hand-held gripper starts at the ready pose: no move first, and no hold after the release
    # (a run wrapper, tested on its own): the policy object is the plugin's own
    cfg = cfg.with_run(seed=SEED, start_at_ready_pose=False, hold_after_release_m=None)
    cfg = cfg.model_copy(update={"policy": PluginChoice(name="umi_diffusion", options=opts)})
    resolved = resolve(cfg, default_registry(), source=CONFIG)
    parts = build_parts(resolved, SEED)
    policy = parts.policy
    bounds, last = ds.episode_bounds(), len(ds) - 1
    now = {"t": 0.0}
    predict = policy.predict

    def timed_predict(obs):
        now["t"] = obs.t
        return predict(obs)

    def demonstrated_chunk(batch, generator=None, initial_sample=None, samples_per_observation=1):
        assert samples_per_observation == 1, "the replay stands in for one sample per prediction"
        i = min(int(round(now["t"] * 59.94)), last)
        if inputs is not None:
            inputs.append((i, {k: v[0].numpy().copy() for k, v in batch.items()}, policy.spec))
        return torch.from_numpy(make_sample(ds, policy.spec, i, bounds, images=False)[1])[None]

    policy.predict, policy.model.predict_action = timed_predict, demonstrated_chunk
    safety = SafetyConfig.model_validate({**parts.embodiment.safety_overrides(), **resolved.config.safety})
    episode = Episode(parts, EpisodeSettings(seed=SEED, episode_length_s=episode_length_s or cfg.run.episode_length_s,
                                             smoothing_window_s=cfg.run.smoothing_window_s, safety=safety))  # fmt: skip
    result = episode.run()
    T_cup, _ = parts.task._poses(episode.model, episode.data)
    return result, T_cup[:3, 3], parts.task.unmet_conditions(episode.model, episode.data)


def test_commanded_chunks_succeed_as_umi_runs_them(demo):
    assert demo.commanded_T_task_tcp is not None
    result, _, unmet = _replay(demo, anchor="observed", gripper_width_offset_m=0.0)
    assert result.success, unmet


def test_measured_chunks_succeed_with_the_planned_anchor_and_the_squeeze(measured):
    result, _, unmet = _replay(measured, anchor="planned", gripper_width_offset_m=0.01)
    assert result.success, unmet


def test_measured_chunks_composed_onto_the_measured_pose_lose_the_lag_at_every_replan(measured):
    """UMI's anchoring on a lagging controller: the approach falls centimetres short and the cup
    is never picked up."""
    result, cup, unmet = _replay(measured, anchor="observed", gripper_width_offset_m=0.01)
    assert not result.success
    grasp = measured.T_task_tcp[int(np.argmax(measured.gripper_width < 0.07)), :3, 3]
    assert np.linalg.norm(cup[:2] - grasp[:2]) < 0.01, "expected the cup to stay where it stood"


def test_measured_chunks_without_the_squeeze_do_not_lift_the_cup(measured):
    result, cup, unmet = _replay(measured, anchor="planned", gripper_width_offset_m=0.0)
    assert not result.success and "cup not centred on the saucer" in unmet


def test_the_deployed_observations_are_the_training_samples_of_the_same_frame(demo, tmp_path):
    """What the network sees while the demonstration is replayed equals what training gives it
    for the frame at the observation time: the same image history (no frame offset: a frame
    earlier or later matches worse while the arm moves), the same relative poses and widths.
    A train/deploy mismatch (timing, crop, frames, conventions) fails here, not in success rates."""
    size = demo.images.shape[1]  # a checkpoint trained on these images has their size (train-policy)
    checkpoint = write_fixture_checkpoint(tmp_path / "matching.ckpt", image_size=size)
    inputs = []
    _replay(demo, inputs=inputs, episode_length_s=1.2, checkpoint=str(checkpoint), anchor="observed",
            gripper_width_offset_m=0.0)  # fmt: skip
    bounds, last = demo.episode_bounds(), len(demo) - 1
    assert len(inputs) >= 5
    for i, batch, spec in inputs[1:]:  # frame 0: the arm has not moved yet, every shift matches
        training = make_sample(demo, spec, i, bounds)[0]
        assert batch.keys() == training.keys()
        for key, value in batch.items():
            if key in {k.name for k in spec.rgb_keys}:
                shifted = {s: make_sample(demo, spec, int(np.clip(i + s, 0, last)), bounds)[0][key] for s in range(-3, 4)}
                mismatch = {s: float(np.abs(value - image).mean()) for s, image in shifted.items()}
                assert mismatch[0] < 0.01 and mismatch[0] == min(mismatch.values()), (i, key, mismatch)
            else:
                np.testing.assert_allclose(value, training[key], atol=0.01, err_msg=f"frame {i}: {key}")
