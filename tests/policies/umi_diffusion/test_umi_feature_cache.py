"""The frozen encoder's features on disk: reused bit for bit, never across encoders or frames, never executed."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from core.errors import ConfigError
from policies.umi_diffusion.augment import ImageTransform
from policies.umi_diffusion.checkpoint import read_checkpoint
from policies.umi_diffusion.dataset import make_sample, open_dataset, open_datasets, write_episodes
from policies.umi_diffusion.feature_cache import FeatureCache, encoder_digest, episode_digest
from policies.umi_diffusion.fixtures import fixture_spec
from policies.umi_diffusion.model import UmiDiffusionModel
from policies.umi_diffusion.pretrain import cached_features
from policies.umi_diffusion.train import fit_normalizer, train_policy
from tests.policies.umi_diffusion.test_umi_pretrain import IMAGE, _episodes

CPU = torch.device("cpu")


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds")
    a = write_episodes(root / "a.zarr", _episodes(2, seed=0))
    b = write_episodes(root / "b.zarr", _episodes(3, seed=1))
    return a, b


def _model(ds, seed: int = 0) -> UmiDiffusionModel:
    torch.manual_seed(seed)
    spec = fixture_spec("small", image_size=IMAGE)
    model = UmiDiffusionModel(spec, ImageTransform(spec.augment, "umi", torch.Generator().manual_seed(1)))
    bounds = ds.episode_bounds()
    fit_normalizer(model, [make_sample(ds, spec, i, bounds) for i in range(len(ds))])
    return model.eval()


class _CountingEncoder:
    """Counts the frames the model's image encoder is run on."""

    def __init__(self, model: UmiDiffusionModel) -> None:
        self.frames = 0
        inner = model.obs_encoder.raw_image_features

        def counted(key, images, transform=None):
            self.frames += images.shape[0]
            return inner(key, images, transform)

        model.obs_encoder.raw_image_features = counted


def test_cached_features_are_bit_for_bit_the_computed_ones_and_skip_the_encoder(datasets, tmp_path):
    a, _ = datasets
    ds = open_dataset(a)
    model = _model(ds)
    plain = cached_features(model, ds, CPU, log=None)["camera0_rgb"]
    cache = FeatureCache(tmp_path / "cache")
    first = cached_features(model, ds, CPU, log=None, cache=cache)["camera0_rgb"]
    assert (cache.hits, cache.misses) == (0, 2)
    assert torch.equal(first, plain), "writing the cache does not change the features"
    counter = _CountingEncoder(model)
    lines: list[str] = []
    cache = FeatureCache(tmp_path / "cache")
    second = cached_features(model, ds, CPU, log=lines.append, cache=cache)["camera0_rgb"]
    assert (cache.hits, cache.misses) == (2, 0) and counter.frames == 0
    assert torch.equal(second, plain)
    assert lines[-1].endswith(f"80 frames read from {tmp_path / 'cache'}, 0 computed")
    files = list((tmp_path / "cache").rglob("*.npy"))
    assert len(files) == 2 and all(np.load(f).shape == (40, plain.shape[1]) for f in files)


def test_episodes_are_found_again_in_another_pooling_and_only_new_ones_are_computed(datasets, tmp_path):
    a, b = datasets
    ds_a = open_dataset(a)
    model = _model(ds_a)
    cache = FeatureCache(tmp_path)
    cached_features(model, ds_a, CPU, log=None, cache=cache)
    pooled = open_datasets([b, a])
    counter = _CountingEncoder(model)
    cache = FeatureCache(tmp_path)
    got = cached_features(model, pooled, CPU, log=None, cache=cache)["camera0_rgb"]
    assert (cache.hits, cache.misses) == (2, 3)
    assert counter.frames == 120, "only b's three episodes of 40 frames are encoded"
    torch.testing.assert_close(got, cached_features(model, pooled, CPU, log=None)["camera0_rgb"], rtol=0, atol=0)


def test_another_encoder_or_other_frames_miss(datasets, tmp_path):
    a, _ = datasets
    ds = open_dataset(a)
    model = _model(ds)
    cached_features(model, ds, CPU, log=None, cache=FeatureCache(tmp_path))
    with torch.no_grad():
        next(model.obs_encoder.key_model_map["camera0_rgb"].parameters()).add_(1e-3)
    cache = FeatureCache(tmp_path)
    cached_features(model, ds, CPU, log=None, cache=cache)
    assert (cache.hits, cache.misses) == (0, 2), "a changed weight is another encoder"
    assert len([d for d in tmp_path.iterdir() if d.is_dir()]) == 2
    ds.images[45, 3, 3, 0] ^= 1  # one bit of one frame of the second episode
    cache = FeatureCache(tmp_path)
    cached_features(model, ds, CPU, log=None, cache=cache)
    assert (cache.hits, cache.misses) == (1, 1)


def test_transform_settings_are_part_of_the_encoder_and_feature_statistics_are_not(datasets):
    a, _ = datasets
    model = _model(open_dataset(a))
    encoder = model.obs_encoder.key_model_map["camera0_rgb"]
    settings_ = {**model.spec.augment.to_dict(), "mode": "deterministic"}
    before = encoder_digest(encoder, settings_, (3, IMAGE, IMAGE))
    assert before == encoder_digest(encoder, settings_, (3, IMAGE, IMAGE))
    assert before != encoder_digest(encoder, {**settings_, "mode": "umi"}, (3, IMAGE, IMAGE))
    assert before != encoder_digest(encoder, settings_, (3, IMAGE + 4, IMAGE + 4))
    encoder.set_feature_statistics(torch.full_like(encoder.feature_mean, 0.1), torch.full_like(encoder.feature_std, 2.0))
    assert before == encoder_digest(encoder, settings_, (3, IMAGE, IMAGE)), "the cache holds unstandardised features"


def test_features_read_back_are_standardised_with_the_encoders_current_statistics(datasets, tmp_path):
    """The cache holds the keypoints before standardisation. A fine-tuned policy's encoder has
    the same weights and new statistics: it reads the cache its frozen encoder filled, and gets
    bit for bit the features it would compute."""
    a, _ = datasets
    ds = open_dataset(a)
    model = _model(ds)
    encoder = model.obs_encoder.key_model_map["camera0_rgb"]
    encoder.set_feature_statistics(torch.full_like(encoder.feature_mean, 0.1), torch.full_like(encoder.feature_std, 0.5))
    cache = FeatureCache(tmp_path)
    before = cached_features(model, ds, CPU, log=None, cache=cache)["camera0_rgb"]
    digest = encoder_digest(encoder, {**model.spec.augment.to_dict(), "mode": "deterministic"}, (3, IMAGE, IMAGE))
    stored = torch.cat([cache.load(digest, episode_digest(ds.images[s:e]), int(e - s))
                        for s, e in zip(ds.episode_starts(), ds.episode_ends)])  # fmt: skip
    torch.testing.assert_close(stored, before * 0.5 + 0.1, rtol=0, atol=1e-6)
    assert float(stored.abs().max()) <= 1.0, "keypoints lie in [-1, 1]"
    encoder.set_feature_statistics(stored.mean(0), stored.std(0))
    counter = _CountingEncoder(model)
    cache = FeatureCache(tmp_path)
    after = cached_features(model, ds, CPU, log=None, cache=cache)["camera0_rgb"]
    assert (cache.hits, cache.misses) == (2, 0) and counter.frames == 0
    assert torch.equal(after, cached_features(model, ds, CPU, log=None)["camera0_rgb"])
    assert float(after.mean(0).abs().max()) < 1e-4 and float((after.std(0) - 1).abs().max()) < 1e-4


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2 * 4 * 4 * 3 - 1), st.integers(1, 255))
def test_any_changed_byte_changes_the_episode_digest(at, flip):
    frames = np.arange(2 * 4 * 4 * 3, dtype=np.uint8).reshape(2, 4, 4, 3)
    other = frames.copy()
    other.reshape(-1)[at] ^= flip
    assert episode_digest(frames) != episode_digest(other)
    assert episode_digest(frames) != episode_digest(frames[:1]), "the shape counts"


class _Payload:
    ran = False

    def __reduce__(self):
        return (_mark_ran, ())


def _mark_ran():
    _Payload.ran = True
    return 0


@pytest.mark.parametrize("bad", ["truncated", "shape", "nan", "pickle"])
def test_a_bad_cache_file_is_reported_recomputed_and_replaced(datasets, tmp_path, caplog, bad):
    a, _ = datasets
    ds = open_dataset(a)
    model = _model(ds)
    want = cached_features(model, ds, CPU, log=None, cache=FeatureCache(tmp_path))["camera0_rgb"]
    path = sorted(tmp_path.rglob("*.npy"))[0]
    if bad == "truncated":
        path.write_bytes(path.read_bytes()[:100])
    elif bad == "shape":
        np.save(path, np.zeros((39, want.shape[1]), np.float32))
    elif bad == "nan":
        np.save(path, np.full((40, want.shape[1]), np.nan, np.float32))
    else:
        with open(path, "wb") as f:
            np.save(f, np.array([_Payload()], dtype=object), allow_pickle=True)
        assert b"_mark_ran" in path.read_bytes()
    cache = FeatureCache(tmp_path)
    with caplog.at_level("WARNING"):
        got = cached_features(model, ds, CPU, log=None, cache=cache)["camera0_rgb"]
    assert not _Payload.ran, "no code runs from a cache file"
    assert torch.equal(got, want) and (cache.hits, cache.misses) == (1, 1)
    assert str(path) in caplog.text and "computing it again" in caplog.text
    assert np.load(path, allow_pickle=False).shape == (40, want.shape[1]), "the bad file is replaced"
    assert not list(tmp_path.rglob("*.tmp"))


def test_a_file_in_place_of_the_cache_directory_is_refused(tmp_path):
    (tmp_path / "f").write_text("")
    with pytest.raises(NotADirectoryError, match="is not a directory"):
        FeatureCache(tmp_path / "f")


def test_training_with_the_cache_writes_the_same_checkpoint_and_reads_it_back(datasets, tmp_path, capsys):
    from core.cli import main

    a, b = datasets
    encoder = tmp_path / "encoder.ckpt"
    assert main(["train-policy", str(a), str(encoder), "--size", "small", "--steps", "0",
                 "--encoder-pretrain-steps", "2", "--encoder-pretrain-batch-size", "4"]) == 0  # fmt: skip
    common = [str(a), str(b), "--size", "small", "--steps", "3", "--batch-size", "8", "--encoder-from", str(encoder)]
    outs = {}
    for run in ("plain", "fill", "reuse"):
        outs[run] = tmp_path / f"{run}.ckpt"
        cache = [] if run == "plain" else ["--feature-cache", str(tmp_path / "cache")]
        capsys.readouterr()
        assert main(["train-policy", *common[:2], str(outs[run]), *common[2:], *cache]) == 0
        out = capsys.readouterr().out
        if run == "reuse":
            assert "200 frames read from" in out and ", 0 computed" in out
        if run == "fill":
            assert "0 frames read from" in out and ", 200 computed" in out
    weights = {run: read_checkpoint(path).state_dicts["ema_model"] for run, path in outs.items()}
    for run in ("fill", "reuse"):
        assert weights[run].keys() == weights["plain"].keys()
        assert all(torch.equal(v, weights["plain"][k]) for k, v in weights[run].items()), run
    frozen, fitted = (read_checkpoint(p).state_dicts["ema_model"] for p in (encoder, outs["plain"]))
    stats = "obs_encoder.key_model_map.camera0_rgb.feature_std"
    assert not torch.equal(frozen[stats], fitted[stats]), "the U-Net training fitted new statistics"
    tuned = tmp_path / "tuned.ckpt"
    assert main(["train-policy", *common[:2], str(tuned), "--size", "small", "--steps", "1", "--batch-size", "8",
                 "--init-from", str(outs["plain"]), "--feature-cache", str(tmp_path / "cache")]) == 0  # fmt: skip
    assert "200 frames read from" in capsys.readouterr().out, "fine-tuning finds the frozen encoder's features"


def test_the_cache_is_refused_where_nothing_is_frozen(datasets, tmp_path):
    a, _ = datasets
    with pytest.raises(ConfigError, match="feature_cache keeps a frozen encoder's features"):
        train_policy(a, tmp_path / "x.ckpt", steps=2, size="small", feature_cache=tmp_path / "cache", log=None)
