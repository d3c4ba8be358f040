"""Config interpolation without eval: references, arithmetic, refusals, UMI's own config."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st
from omegaconf import OmegaConf

from core.errors import CheckpointError
from policies.umi_diffusion.interpolation import Unresolved, cfg_get, evaluate_arithmetic, resolve_config
from policies.umi_diffusion.umi_config import make_umi_cfg


def test_umi_config_resolves_like_omegaconf_with_umis_eval_resolver():
    cfg = make_umi_cfg(obs_down_sample_steps=3, low_dim_obs_horizon=2, img_obs_horizon=1)
    ours = resolve_config(OmegaConf.to_container(cfg, resolve=False))
    obs = cfg_get(ours, "policy.shape_meta.obs")
    assert obs["camera0_rgb"]["horizon"] == 1
    assert obs["robot0_eef_pos"]["horizon"] == 2
    assert obs["robot0_eef_pos"]["down_sample_steps"] == 3
    # (0.125 - 0.0001) * dataset_frequeny(0)
    assert obs["robot0_eef_pos"]["latency_steps"] == 0.0
    assert cfg_get(ours, "task_name") == "umi"
    assert cfg_get(ours, "policy.obs_encoder.shape_meta") == cfg_get(ours, "shape_meta")
    # the run directory needs hydra's ${now:...}: unresolved, and only an error when used
    assert isinstance(ours["multi_run"]["run_dir"], Unresolved)
    with pytest.raises(CheckpointError, match="resolver 'now' is not evaluated"):
        cfg_get(ours, "multi_run.run_dir")


def test_resolution_matches_omegaconf_on_the_reference_parts():
    """OmegaConf itself (no eval resolver registered) resolves the plain references identically."""
    cfg = make_umi_cfg()
    plain = OmegaConf.to_container(cfg, resolve=False)
    ours = resolve_config(plain)
    for key in ("task_name", "policy.shape_meta.action.horizon", "policy.shape_meta.obs.camera0_rgb.down_sample_steps",
                "task.dataset.pose_repr.obs_pose_repr"):  # fmt: skip
        assert cfg_get(ours, key) == OmegaConf.select(cfg, key)


def test_relative_references_and_text_interpolation():
    tree = {"a": {"h": 2, "b": {"x": "${..h}", "y": "${.z}", "z": 5, "s": "n=${..h}!"}}, "l": [7, "${l.0}", "${l[0]}"]}
    r = resolve_config(tree)
    assert r["a"]["b"] == {"x": 2, "y": 5, "z": 5, "s": "n=2!"}
    assert r["l"] == [7, 7, 7]


def test_cycles_and_missing_keys_become_errors_naming_the_key():
    r = resolve_config({"a": "${b}", "b": "${a}", "c": "${nope.x}"})
    with pytest.raises(CheckpointError, match="interpolation cycle: a -> b -> a"):
        cfg_get(r, "a")
    with pytest.raises(CheckpointError, match="no key 'nope'"):
        cfg_get(r, "c")
    with pytest.raises(CheckpointError, match=r"no 'policy' \(needed: 'policy.x'\)"):
        cfg_get(r, "policy.x")
    assert cfg_get(r, "policy.x", 4) == 4


@pytest.mark.parametrize(
    "expr",
    ["__import__('os').system('true')", "open('/etc/passwd').read()", "(lambda: 1)()", "[1, 2]", "'a' * 3",
     "x + 1", "(1).__class__", "9 ** 9 ** 9", "1 if True else 2"],
)  # fmt: skip
def test_eval_refuses_everything_but_arithmetic(expr):
    with pytest.raises(CheckpointError, match="eval expression"):
        evaluate_arithmetic(expr)


@given(st.integers(-1000, 1000), st.integers(-1000, 1000), st.floats(-1e3, 1e3, allow_nan=False))
def test_eval_agrees_with_python_on_arithmetic(a, b, c):
    expr = f"({a} - {b}) * {c!r} + max({a}, {b}) // 7 - abs({b}) % 5 + round({c!r}) / 2"
    assert evaluate_arithmetic(expr) == pytest.approx((a - b) * c + max(a, b) // 7 - abs(b) % 5 + round(c) / 2)


def test_eval_inside_config_with_nested_references():
    tree = {"n": 3, "m": 2.5, "v": "${eval:'${n} * (${m} + 1) - 2 ** ${n}'}", "w": '${eval:"min(${n}, 2)"}'}
    r = resolve_config(tree)
    assert r["v"] == 3 * 3.5 - 8
    assert r["w"] == 2
