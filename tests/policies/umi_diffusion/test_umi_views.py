"""``mobilize collect-views``: reference states carried into new scenes, rendered in MuJoCo."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from core import geometry as geo
from core.cli import main
from core.errors import ConfigError
from core.umi import R_TCP_DOWN, T_CAMERA_TCP
from embodiments.umi_gripper.geometry import WRIST_CAMERA_FOVY
from policies.umi_diffusion.augment import ImageTransform
from policies.umi_diffusion.dataset import UmiDataset, make_sample, open_dataset, write_episodes
from policies.umi_diffusion.fixtures import fixture_spec
from policies.umi_diffusion.loader import load_model
from policies.umi_diffusion.model import UmiDiffusionModel
from policies.umi_diffusion.pretrain import object_targets, parse_objects, pretrain_encoder_on_views
from policies.umi_diffusion.train import fit_normalizer, train_policy
from policies.umi_diffusion.views import (
    APPROACH,
    HELD,
    MIN_TCP_HEIGHT_M,
    RELEASED,
    collect_views,
    random_offset,
    reference_phases,
    reference_sampler,
    staged_poses,
)
from tasks.cup_rearrangement import scene as cup_scene

OPEN, CLOSED = 0.085, 0.055
#: frames per phase of the synthetic reference episodes
APPROACH_N, HELD_N, RELEASED_N = 8, 6, 6
IMAGE = 48


def _reference_episode(seed: int) -> dict[str, np.ndarray]:
    """A pick-and-place in the cup task's geometry: the TCP comes down over the cup, carries it
    to the saucer (the cup rigid in the gripper), lets go and rises. Poses in the task frame."""
    rng = np.random.default_rng(seed)
    cup0 = cup_scene.cup_transform(*rng.uniform(-0.15, 0.15, 2), rng.uniform(-np.pi, np.pi))
    saucer = geo.make_transform(geo.yaw_rotation(rng.uniform(-np.pi, np.pi)), np.array([*rng.uniform(-0.15, 0.15, 2), 0.0]))
    grasp = geo.make_transform(R_TCP_DOWN @ geo.yaw_rotation(rng.uniform(-1, 1)).T, np.array([0.0, 0.0, 0.04]))
    tcp, cup, widths = [], [], []
    for h in np.linspace(0.2, 0.0, APPROACH_N):  # down onto the cup
        tcp.append(cup0 @ geo.make_transform(p=np.array([0.0, 0.0, h])) @ grasp)
        cup.append(cup0)
        widths.append(OPEN)
    on_saucer = saucer @ geo.make_transform(p=np.array([0.0, 0.0, cup_scene.SAUCER_THICKNESS]))
    T_tcp_cup = geo.relative_transform(tcp[-1], cup0)
    for a in np.linspace(0.0, 1.0, HELD_N):  # carried: rigid in the gripper
        mid = cup0.copy()
        mid[:3, :3] = (on_saucer[:3, :3] if a > 0.5 else cup0[:3, :3])
        mid[:3, 3] = (1 - a) * cup0[:3, 3] + a * on_saucer[:3, 3] + np.array([0.0, 0.0, 0.1 * np.sin(np.pi * a)])
        tcp.append(mid @ geo.invert_transform(T_tcp_cup))
        cup.append(mid)
        widths.append(CLOSED)
    for h in np.linspace(0.0, 0.15, RELEASED_N):  # released: the cup stays, the TCP rises
        tcp.append(geo.make_transform(p=np.array([0.0, 0.0, h])) @ tcp[APPROACH_N + HELD_N - 1])
        cup.append(cup[-1])
        widths.append(OPEN)
    n = len(tcp)
    return {"camera0_rgb": np.zeros((n, 8, 8, 3), np.uint8), "T_task_tcp": np.stack(tcp),
            "gripper_width": np.array(widths),
            "object_poses": {"cup_pose": np.stack(cup), "saucer_pose": saucer[None].repeat(n, 0)}}  # fmt: skip


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    path = write_episodes(tmp_path_factory.mktemp("ref") / "ref.zarr", [_reference_episode(s) for s in range(3)])
    return path, open_dataset(path)


def _scene(seed: int) -> dict[str, np.ndarray]:
    ep = _reference_episode(100 + seed)
    return {name: poses[0] for name, poses in ep["object_poses"].items()}


def test_phases_follow_the_grasp_and_the_release(reference):
    _, ds = reference
    phases = reference_phases(ds)
    assert (phases.manipulated, phases.target) == ("cup_pose", "saucer_pose")
    one = [APPROACH] * APPROACH_N + [HELD] * HELD_N + [RELEASED] * RELEASED_N
    np.testing.assert_array_equal(phases.phase, one * 3)


def test_a_reference_needs_two_objects(tmp_path):
    ep = _reference_episode(0)
    ep["object_poses"] = {"cup_pose": ep["object_poses"]["cup_pose"]}
    ds = open_dataset(write_episodes(tmp_path / "one.zarr", [ep]))
    with pytest.raises(ConfigError, match="at least two objects"):
        reference_phases(ds)


@settings(max_examples=40, deadline=None)
@given(j=st.integers(0, 3 * (APPROACH_N + HELD_N + RELEASED_N) - 1), seed=st.integers(0, 50))
def test_staged_states_keep_each_phases_relative_pose(reference, j, seed):
    """Unperturbed, a staged state is the reference frame moved with the object it is about:
    the TCP to the cup before the grasp and to the saucer after it; the carried cup to the TCP;
    the released cup to the saucer; objects the frame is not about stay where the scene put them."""
    _, ds = reference
    phases = reference_phases(ds)
    scene = _scene(seed)
    T_tcp, objects = staged_poses(ds, phases, j, scene, np.eye(4))
    ref = {name: T[j] for name, T in ds.object_poses.items()}

    def rel(a, b):
        return geo.relative_transform(a, b)

    np.testing.assert_allclose(objects["saucer_pose"], scene["saucer_pose"], atol=1e-12)
    if phases.phase[j] == APPROACH:
        np.testing.assert_allclose(objects["cup_pose"], scene["cup_pose"], atol=1e-12)
        np.testing.assert_allclose(rel(scene["cup_pose"], T_tcp), rel(ref["cup_pose"], ds.T_task_tcp[j]), atol=1e-9)
    else:
        np.testing.assert_allclose(rel(scene["saucer_pose"], T_tcp), rel(ref["saucer_pose"], ds.T_task_tcp[j]), atol=1e-9)
        np.testing.assert_allclose(rel(scene["saucer_pose"], objects["cup_pose"]), rel(ref["saucer_pose"], ref["cup_pose"]),
                                   atol=1e-9)  # fmt: skip
    # the object targets of a staged frame equal the reference frame's: the encoder is taught the same geometry
    staged = UmiDataset(np.array([1]), np.zeros((1, 0, 0, 3), np.uint8), T_tcp[None], np.zeros(1), T_tcp[None],
                        object_poses={k: v[None] for k, v in objects.items()})  # fmt: skip
    objs = parse_objects("cup_pose,saucer_pose:position")
    staged_targets, reference_targets = object_targets(staged, np.array([0]), objs), object_targets(ds, np.array([j]), objs)
    # the cup's place in the TCP frame is the reference's in every phase; the saucer's too once it is the anchor
    same = slice(None) if phases.phase[j] != APPROACH else slice(0, 9)
    np.testing.assert_allclose(staged_targets[:, same], reference_targets[:, same], atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(j=st.integers(0, APPROACH_N + HELD_N + RELEASED_N - 1), seed=st.integers(0, 1000))
def test_an_offset_moves_the_tcp_and_what_it_carries(reference, j, seed):
    _, ds = reference
    phases = reference_phases(ds)
    scene = _scene(seed)
    offset = random_offset(np.random.default_rng(seed), 0.03, 0.2)
    plain_tcp, plain = staged_poses(ds, phases, j, scene, np.eye(4))
    T_tcp, objects = staged_poses(ds, phases, j, scene, offset)
    np.testing.assert_allclose(T_tcp[:3, :3], offset[:3, :3] @ plain_tcp[:3, :3], atol=1e-12)
    want = plain_tcp[:3, 3] + offset[:3, 3]
    np.testing.assert_allclose(T_tcp[:2, 3], want[:2], atol=1e-12)
    assert T_tcp[2, 3] == pytest.approx(max(want[2], min(plain_tcp[2, 3], MIN_TCP_HEIGHT_M)))
    if phases.phase[j] == HELD:
        np.testing.assert_allclose(geo.relative_transform(T_tcp, objects["cup_pose"]),
                                   geo.relative_transform(plain_tcp, plain["cup_pose"]), atol=1e-9)  # fmt: skip
    else:
        np.testing.assert_allclose(objects["cup_pose"], plain["cup_pose"], atol=1e-12)


def test_the_sampler_draws_phases_by_weight(reference):
    _, ds = reference
    phases = reference_phases(ds)
    rng = np.random.default_rng(0)
    only_held = reference_sampler(phases, (0.0, 1.0, 0.0))
    assert all(phases.phase[only_held(rng)] == HELD for _ in range(200))
    mixed = reference_sampler(phases, (0.5, 0.3, 0.2))
    drawn = np.bincount([phases.phase[mixed(rng)] for _ in range(4000)], minlength=3) / 4000
    np.testing.assert_allclose(drawn, [0.5, 0.3, 0.2], atol=0.03)
    for bad in ((1.0, -1.0, 0.0), (0.0, 0.0, 0.0), (1.0, 1.0)):
        with pytest.raises(ConfigError, match="phase weight"):
            reference_sampler(phases, bad)


def _project(p_tcp: np.ndarray, size: int) -> np.ndarray | None:
    """Pixel (column, row) of a TCP-frame point in the wrist camera (pinhole of the camera's
    fovy); None behind the camera."""
    p = T_CAMERA_TCP[:3, :3] @ p_tcp + T_CAMERA_TCP[:3, 3]
    if p[2] < 0.01:
        return None
    f = size / 2 / np.tan(np.deg2rad(WRIST_CAMERA_FOVY) / 2)
    return np.array([f * p[0] / p[2] + size / 2, f * p[1] / p[2] + size / 2])


def test_collected_views_show_the_objects_where_their_labels_say(reference, tmp_path):
    """End to end in MuJoCo: the recorded cup pose, put through the camera model, lands on the
    cup in a segmentation render of the same state (two independent paths: the label and the
    rasteriser); the same seed gives the same views."""
    ref_path, _ = reference
    out = tmp_path / "views.zarr"
    stats = collect_views("configs/cup_umi_gripper.toml", ref_path, out, scenes=3, views_per_scene=6, image_size=IMAGE,
                          seed=500, phase_weights=(1.0, 0.0, 0.0), log=None)  # fmt: skip
    assert stats["views"] == 18
    views = open_dataset(out)
    assert views.images.shape == (18, IMAGE, IMAGE, 3) and list(views.episode_ends) == [6, 12, 18]
    cup = views.object_poses["cup_pose"]
    np.testing.assert_allclose(cup[:, 2, 3], 1e-4, atol=1e-6)  # before the grasp: on the table, as reset
    assert len({tuple(np.round(c[:2, 3], 6)) for c in cup}) == 3, "one scene per episode, each its own"
    # the cup's centre, through the label, against a segmentation render of the recorded state
    from core.config import load_config, resolve
    from core.registry import default_registry
    from core.runtime.episode import Episode, EpisodeSettings
    from core.runtime.run import build_parts
    from embodiments.umi_gripper.embodiment import pose_to_q

    resolved = resolve(load_config("configs/cup_umi_gripper.toml"), default_registry())
    parts = build_parts(resolved, 500)
    episode = Episode(parts, EpisodeSettings(seed=500))
    episode.reset()
    renderer = mujoco.Renderer(episode.model, IMAGE, IMAGE)
    renderer.enable_segmentation_rendering()
    cup_body = episode.model.body(cup_scene.CUP_BODY).id
    cup_geoms = {g for g in range(episode.model.ngeom) if episode.model.geom_bodyid[g] == cup_body}
    T_base_task = geo.invert_transform(episode.actuator.T_world_base()) @ parts.task.T_world_task
    hits, inside = 0, 0
    for i in range(len(views)):
        for name, poses in views.object_poses.items():
            parts.task.set_object_pose(episode.model, episode.data, name, poses[i])
        episode.actuator.set_joint_positions(pose_to_q(T_base_task @ views.T_task_tcp[i]), views.gripper_width[i])
        renderer.update_scene(episode.data, camera="wrist_camera")
        seg = renderer.render()[..., 0]
        T_tcp_cup = geo.relative_transform(views.T_task_tcp[i], cup[i])
        pixel = _project(geo.transform_points(T_tcp_cup, np.array([0.0, 0.0, cup_scene.CUP_HEIGHT / 2])), IMAGE)
        if pixel is None:
            continue
        u, v = pixel.round().astype(int)
        if 2 <= u < IMAGE - 2 and 2 <= v < IMAGE - 2:
            inside += 1
            hits += bool(set(seg[v - 2 : v + 3, u - 2 : u + 3].ravel()) & cup_geoms)
    renderer.close()
    assert inside >= 12 and hits >= 0.9 * inside, f"the cup is at its labelled pixel in {hits} of {inside} views"
    again = tmp_path / "again.zarr"
    collect_views("configs/cup_umi_gripper.toml", ref_path, again, scenes=3, views_per_scene=6, image_size=IMAGE,
                  seed=500, phase_weights=(1.0, 0.0, 0.0), log=None)  # fmt: skip
    np.testing.assert_array_equal(open_dataset(again).images, views.images)


def test_collect_views_refuses_a_fixed_arm_and_bad_counts(reference, tmp_path):
    ref_path, _ = reference
    with pytest.raises(ConfigError, match="floating"):
        collect_views("configs/cup_ur5e.toml", ref_path, tmp_path / "v.zarr", scenes=1, log=None)
    with pytest.raises(ConfigError, match="at least one scene"):
        collect_views("configs/cup_umi_gripper.toml", ref_path, tmp_path / "v.zarr", scenes=0, log=None)


def test_pretraining_on_views_fits_object_poses_from_images_alone(reference, tmp_path):
    """The views stage regresses the object poses from the image features; the policy's low-dim
    inputs play no part (a view is no motion). Through `train-policy` it then trains the U-Net."""
    ref_path, _ = reference
    views_path = tmp_path / "views.zarr"
    assert main(["collect-views", "configs/cup_umi_gripper.toml", str(ref_path), str(views_path), "--scenes", "4",
                 "--views-per-scene", "8", "--image-size", "32", "--seed", "700"]) == 0  # fmt: skip
    views = open_dataset(views_path)
    spec = fixture_spec("small", image_size=32)
    torch.manual_seed(0)
    model = UmiDiffusionModel(spec, ImageTransform(spec.augment, "deterministic"))
    fit_normalizer(model, [make_sample(views, spec, i, views.episode_bounds()) for i in range(len(views))])
    losses = pretrain_encoder_on_views(model, views, parse_objects("cup_pose,saucer_pose:position"), steps=200,
                                       batch_size=16, rng=np.random.default_rng(0), device=torch.device("cpu"),
                                       log=None)  # fmt: skip
    assert np.mean(losses[-10:]) < 0.5 * np.mean(losses[:10])
    with pytest.raises(ConfigError, match="--encoder-pretrain-objects"):
        pretrain_encoder_on_views(model, views, (), steps=1, batch_size=2, rng=np.random.default_rng(0),
                                  device=torch.device("cpu"))  # fmt: skip
    demos = write_episodes(tmp_path / "demos.zarr", [{**_reference_episode(9), "camera0_rgb": views.images[:20]}])
    lines: list[str] = []
    train_policy(demos, tmp_path / "p.ckpt", steps=2, batch_size=4, size="small", encoder_pretrain_steps=3,
                 encoder_pretrain_batch_size=4, encoder_pretrain_objects="cup_pose", encoder_pretrain_views=[views_path],
                 log=lines.append)  # fmt: skip
    assert any(line.startswith("pre-training the image encoder on 32 views") for line in lines)
    assert any("encoder pre-training (views)" in line for line in lines)
    with pytest.raises(ConfigError, match="encoder_pretrain_objects too"):
        train_policy(demos, tmp_path / "q.ckpt", steps=1, size="small", encoder_pretrain_steps=3,
                     encoder_pretrain_views=[views_path], log=None)  # fmt: skip


def test_encoder_only_mode_writes_the_pre_trained_encoder_that_encoder_from_copies(reference, tmp_path):
    """``steps = 0`` with a pre-training stage: no U-Net step, no feature cache; the checkpoint's
    encoder is the pre-trained one and seeds a U-Net training through ``encoder_from``."""
    ref_path, _ = reference
    views_path = tmp_path / "views.zarr"
    assert main(["collect-views", "configs/cup_umi_gripper.toml", str(ref_path), str(views_path), "--scenes", "3",
                 "--views-per-scene", "8", "--image-size", "32", "--seed", "710"]) == 0  # fmt: skip
    views = open_dataset(views_path)
    demos = write_episodes(tmp_path / "demos.zarr", [{**_reference_episode(9), "camera0_rgb": views.images[:20]}])
    lines: list[str] = []
    enc = tmp_path / "enc.ckpt"
    result = train_policy(demos, enc, steps=0, size="small", encoder_pretrain_steps=5, encoder_pretrain_batch_size=4,
                          encoder_pretrain_objects="cup_pose", encoder_pretrain_views=[views_path],
                          log=lines.append)  # fmt: skip
    assert result.steps == 0 and result.losses == []
    assert not any(line.startswith("caching") or line.startswith("step ") for line in lines)
    trained, _ = load_model(enc)
    torch.manual_seed(0)  # train_policy's seed: the network as it was initialised there
    fresh = UmiDiffusionModel(trained.spec)
    for k, v in fresh.model.state_dict().items():  # the U-Net: untouched
        torch.testing.assert_close(trained.model.state_dict()[k], v)
    key = trained.spec.rgb_keys[0].name
    got = trained.obs_encoder.key_model_map[key].state_dict()
    init = fresh.obs_encoder.key_model_map[key].state_dict()
    assert any(not torch.allclose(got[k], init[k]) for k in got)  # the encoder: pre-trained
    # the same pre-training followed by U-Net steps gives the same encoder weights (the U-Net
    # trains after it, on the frozen encoder): steps = 0 only skips the U-Net
    with_unet = tmp_path / "with_unet.ckpt"
    train_policy(demos, with_unet, steps=1, batch_size=4, size="small", encoder_pretrain_steps=5,
                 encoder_pretrain_batch_size=4, encoder_pretrain_objects="cup_pose",
                 encoder_pretrain_views=[views_path], log=None)  # fmt: skip
    same = load_model(with_unet)[0].obs_encoder.key_model_map[key].state_dict()
    for k in got:
        if k not in ("feature_mean", "feature_std"):
            torch.testing.assert_close(same[k], got[k], rtol=0, atol=0)
    # it seeds a U-Net training: the copied encoder's weights are the ones written (its output
    # statistics, feature_mean / feature_std, are then set from the demonstrations' features)
    out = tmp_path / "policy.ckpt"
    train_policy(demos, out, steps=2, batch_size=4, size="small", encoder_from=enc, log=None)
    copied = load_model(out)[0].obs_encoder.key_model_map[key].state_dict()
    statistics = {"feature_mean", "feature_std"}
    assert statistics <= set(got)
    for k in got:
        if k not in statistics:
            torch.testing.assert_close(copied[k], got[k])
    assert not torch.allclose(copied["feature_mean"], got["feature_mean"])
    with pytest.raises(ConfigError, match="encoder-only mode"):
        train_policy(demos, tmp_path / "x.ckpt", steps=0, size="small", log=None)
    with pytest.raises(ConfigError, match="steps must be >= 0"):
        train_policy(demos, tmp_path / "x.ckpt", steps=-1, size="small", log=None)
