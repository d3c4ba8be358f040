"""Everything needed to rebuild and run a UMI policy, read from a checkpoint's config and weights.

:class:`PolicySpec` is derived once from ``cfg`` (``policy.shape_meta``,
``policy.obs_encoder``, ``policy.noise_scheduler``, the U-Net settings, ``task.pose_repr``)
and the state dict (image encoder widths and depth, normaliser fields), checked for consistency, and
serialised as the JSON half of a converted checkpoint (:mod:`.convert`).

Timing (facts §2): UMI samples its observations and actions every ``down_sample_steps``
frames of a 59.94 fps camera, so ``dt = down_sample_steps / 59.94`` s (3 frames: 50.05 ms).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import torch

from core.errors import CheckpointError
from policies.umi_diffusion.augment import MODES, AugmentConfig
from policies.umi_diffusion.checkpoint import RawCheckpoint
from policies.umi_diffusion.ddim import SchedulerConfig
from policies.umi_diffusion.encoder import EncoderConfig, encoder_config, encoder_from_dict, encoder_to_dict
from policies.umi_diffusion.interpolation import cfg_get
from policies.umi_diffusion.normalizer import LinearNormalizer
from policies.umi_diffusion.unet import UnetConfig

#: frame rate of the GoPro that recorded UMI data [frames/s]
UMI_FRAME_RATE_HZ = 59.94
#: the format version written into converted specs
SPEC_VERSION = 1
#: observation keys this plugin knows how to compute (observation.py)
SUPPORTED_RGB = ("camera0_rgb",)
#: per low-dim key, the shapes it may have (rotations: rot6d (6,) or a rotation vector (3,))
_LOW_DIM_SHAPES = {
    "robot0_eef_pos": ((3,),),
    "robot0_eef_rot_axis_angle": ((6,), (3,)),
    "robot0_gripper_width": ((1,),),
    "robot0_eef_rot_axis_angle_wrt_start": ((6,), (3,)),
    "robot0_eef_pos_wrt_start": ((3,),),
}
SUPPORTED_LOW_DIM = tuple(_LOW_DIM_SHAPES)
ENCODER_PREFIX = "obs_encoder.key_model_map."


@dataclass(frozen=True)
class ObsKey:
    """One observation stream: ``shape`` per step, ``horizon`` steps, ``down_sample_steps`` frames apart."""

    name: str
    kind: str  #: "rgb" or "low_dim"
    shape: tuple[int, ...]
    horizon: int
    down_sample_steps: int
    ignore_by_policy: bool = False

    def dt(self, frame_rate_hz: float = UMI_FRAME_RATE_HZ) -> float:
        """Time between two history steps [s]."""
        return self.down_sample_steps / frame_rate_hz


@dataclass(frozen=True)
class PolicySpec:
    """A UMI diffusion policy's architecture and I/O contract (see the module docstring)."""

    obs: tuple[ObsKey, ...]
    action_dim: int
    action_horizon: int
    action_down_sample_steps: int
    model_name: str
    encoder: EncoderConfig
    unet: UnetConfig
    scheduler: SchedulerConfig
    num_inference_steps: int
    augment: AugmentConfig
    normalizer_dims: dict[str, int]
    normalizer_stats: dict[str, tuple[str, ...]] = field(default_factory=dict)
    weights: str = "ema_model"
    n_action_steps: int | None = None
    frame_rate_hz: float = UMI_FRAME_RATE_HZ
    #: the image transform the U-Net's training saw, when the checkpoint records it
    #: (``cfg.training.unet_image_transform``: ``"deterministic"`` for a U-Net trained on a frozen
    #: encoder's cached centre-crop features, ``train-policy``'s); None: not recorded (UMI's files)
    unet_image_transform: str | None = None

    # --- derived ------------------------------------------------------------------------

    @property
    def rgb_keys(self) -> tuple[ObsKey, ...]:
        return tuple(sorted((k for k in self.obs if k.kind == "rgb"), key=lambda k: k.name))

    @property
    def low_dim_keys(self) -> tuple[ObsKey, ...]:
        """Low-dim keys the encoder uses, **sorted by name** (their order in the condition)."""
        return tuple(sorted((k for k in self.obs if k.kind == "low_dim" and not k.ignore_by_policy),
                            key=lambda k: k.name))  # fmt: skip

    @property
    def image_size(self) -> tuple[int, int]:
        """``(height, width)`` px of the camera images."""
        _, h, w = self.rgb_keys[0].shape
        return h, w

    @property
    def action_dt(self) -> float:
        """Time between action steps [s]."""
        return self.action_down_sample_steps / self.frame_rate_hz

    @property
    def obs_dt(self) -> float:
        """Time between observation history steps [s] (the largest stride over the keys)."""
        return max(k.dt(self.frame_rate_hz) for k in self.obs)

    def key(self, name: str) -> ObsKey:
        for k in self.obs:
            if k.name == name:
                return k
        raise CheckpointError(f"the policy has no observation {name!r}; it has {[k.name for k in self.obs]}")

    # --- (de)serialisation --------------------------------------------------------------

    def to_dict(self) -> dict:
        d = {
            "version": SPEC_VERSION,
            "obs": [asdict(k) | {"shape": list(k.shape)} for k in self.obs],
            "action_dim": self.action_dim,
            "action_horizon": self.action_horizon,
            "action_down_sample_steps": self.action_down_sample_steps,
            "model_name": self.model_name,
            "encoder": encoder_to_dict(self.encoder),
            "unet": self.unet.to_dict(),
            "scheduler": self.scheduler.to_dict(),
            "num_inference_steps": self.num_inference_steps,
            "augment": self.augment.to_dict(),
            "normalizer_dims": dict(self.normalizer_dims),
            "normalizer_stats": {k: list(v) for k, v in self.normalizer_stats.items()},
            "weights": self.weights,
            "n_action_steps": self.n_action_steps,
            "frame_rate_hz": self.frame_rate_hz,
            "unet_image_transform": self.unet_image_transform,
            "dt_obs_s": self.obs_dt,
            "dt_action_s": self.action_dt,
        }
        return d

    @classmethod
    def from_dict(cls, d: dict) -> PolicySpec:
        if d.get("version") != SPEC_VERSION:
            raise CheckpointError(f"policy spec version {d.get('version')!r} is not supported (expected {SPEC_VERSION})")
        try:
            aug = {k: (tuple(v) if isinstance(v, list) else v) for k, v in d["augment"].items()}
            return cls(
                obs=tuple(ObsKey(**(k | {"shape": tuple(k["shape"])})) for k in d["obs"]),
                action_dim=int(d["action_dim"]),
                action_horizon=int(d["action_horizon"]),
                action_down_sample_steps=int(d["action_down_sample_steps"]),
                model_name=d["model_name"],
                encoder=encoder_from_dict(d["encoder"] if "encoder" in d else d["vit"]),
                unet=UnetConfig(**(d["unet"] | {"down_dims": tuple(d["unet"]["down_dims"])})),
                scheduler=SchedulerConfig(**d["scheduler"]),
                num_inference_steps=int(d["num_inference_steps"]),
                augment=AugmentConfig(**aug),
                normalizer_dims={k: int(v) for k, v in d["normalizer_dims"].items()},
                normalizer_stats={k: tuple(v) for k, v in d.get("normalizer_stats", {}).items()},
                weights=d.get("weights", "model"),
                n_action_steps=d.get("n_action_steps"),
                frame_rate_hz=float(d.get("frame_rate_hz", UMI_FRAME_RATE_HZ)),
                unet_image_transform=_image_transform(d.get("unet_image_transform"), "policy spec"),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise CheckpointError(f"malformed policy spec: {type(exc).__name__}: {exc}") from None

    # --- from a UMI checkpoint ----------------------------------------------------------

    @classmethod
    def from_checkpoint(cls, ckpt: RawCheckpoint, weights: str = "auto") -> PolicySpec:
        """Read and cross-check the spec of a UMI checkpoint (errors name the config key)."""
        weights = ckpt.weights_name(weights)
        sd = ckpt.state_dicts[weights]
        model_name = str(ckpt.get("policy.obs_encoder.model_name"))
        rgb = sorted(k for k, a in ckpt.get("policy.shape_meta.obs").items() if a.get("type", "low_dim") == "rgb")
        if not rgb:
            raise CheckpointError(f"{ckpt.path}: the policy has no image observation")
        obs_meta = ckpt.get("policy.shape_meta.obs")
        encoders = {encoder_config(model_name, sd, f"{ENCODER_PREFIX}{k}.", int(obs_meta[k]["shape"][-1])) for k in rgb}
        if len(encoders) != 1:
            raise CheckpointError(f"{ckpt.path}: the image streams {rgb} have different encoder architectures")
        dims, stats = LinearNormalizer.layout_from_state_dict(sd)
        spec = cls.from_config(ckpt.cfg, encoders.pop(), dims, stats, weights, str(ckpt.path))
        spec.check_state_dict_layout(sd, str(ckpt.path))
        return spec

    @classmethod
    def from_config(
        cls,
        cfg: dict,
        encoder_cfg: EncoderConfig,
        normalizer_dims: dict[str, int] | None = None,
        normalizer_stats: dict[str, tuple[str, ...]] | None = None,
        weights: str = "model",
        source: str = "config",
    ) -> PolicySpec:
        """The spec a *resolved* UMI config describes, with the given image encoder architecture.

        ``normalizer_dims`` defaults to UMI's layout: ``(1,)`` for images, the last dimension
        for low-dim fields and the action.
        """

        def get(key: str, default=...):
            return cfg_get(cfg, key) if default is ... else cfg_get(cfg, key, default)

        policy = get("policy")
        target = str(policy.get("_target_", ""))
        if not target.endswith("DiffusionUnetTimmPolicy"):
            raise CheckpointError(f"{source}: policy {target!r} is not supported; only DiffusionUnetTimmPolicy is")
        if not get("policy.obs_as_global_cond", True):
            raise CheckpointError(f"{source}: policy.obs_as_global_cond is False; UMI policies condition globally")
        for key in ("obs_pose_repr", "action_pose_repr"):
            repr_ = get(f"task.pose_repr.{key}")
            if repr_ not in ("relative", "rel"):
                raise CheckpointError(f"{source}: task.pose_repr.{key} is {repr_!r}; only 'relative' poses are supported")
        shape_meta = get("policy.shape_meta")
        obs = tuple(_obs_key(name, attr) for name, attr in shape_meta["obs"].items())
        action = shape_meta["action"]
        encoder = get("policy.obs_encoder")
        if encoder.get("global_pool", "") != "":
            raise CheckpointError(f"{source}: obs_encoder.global_pool must be '' (UMI), got {encoder['global_pool']!r}")
        if bool(encoder.get("share_rgb_model", False)):
            raise CheckpointError(f"{source}: share_rgb_model=True is not supported")
        for k in obs:
            size = encoder_cfg.img_size
            if k.kind == "rgb" and (k.shape[1], k.shape[2]) != (size, size):
                raise CheckpointError(
                    f"{source}: shape_meta says {k.name} is {k.shape}, but the image encoder takes {size}x{size} images"
                )
        if normalizer_dims is None:
            normalizer_dims = {k.name: (1 if k.kind == "rgb" else k.shape[-1]) for k in obs}
            normalizer_dims["action"] = int(action["shape"][0])
        spec = cls(
            obs=obs,
            action_dim=int(action["shape"][0]),
            action_horizon=int(action["horizon"]),
            action_down_sample_steps=int(action.get("down_sample_steps", get("task.obs_down_sample_steps"))),
            model_name=str(encoder["model_name"]),
            encoder=encoder_cfg,
            unet=UnetConfig(
                input_dim=int(action["shape"][0]),
                global_cond_dim=0,
                diffusion_step_embed_dim=int(get("policy.diffusion_step_embed_dim")),
                down_dims=tuple(int(x) for x in get("policy.down_dims")),
                kernel_size=int(get("policy.kernel_size")),
                n_groups=int(get("policy.n_groups")),
                cond_predict_scale=bool(get("policy.cond_predict_scale")),
                global_cond_mlp_dim=int(get("policy.global_cond_mlp_dim", 0)),
            ),
            scheduler=SchedulerConfig.from_cfg(get("policy.noise_scheduler")),
            num_inference_steps=int(get("policy.num_inference_steps")),
            augment=AugmentConfig.from_cfg(encoder.get("transforms")),
            normalizer_dims=dict(normalizer_dims),
            normalizer_stats=dict(normalizer_stats or {}),
            weights=weights,
            n_action_steps=get("n_action_steps", None),
            unet_image_transform=_image_transform(get("training.unet_image_transform", None), source),
        )
        return spec.with_global_cond()

    def with_global_cond(self) -> PolicySpec:
        """The spec with ``unet.global_cond_dim`` computed from the observations."""
        g = sum(k.horizon * self.encoder.feature_dim for k in self.rgb_keys)
        g += sum(k.horizon * math.prod(k.shape) for k in self.low_dim_keys)
        return replace(self, unet=replace(self.unet, global_cond_dim=int(g)))

    def required_normalizer_fields(self) -> list[str]:
        return sorted([k.name for k in self.rgb_keys] + [k.name for k in self.low_dim_keys] + ["action"])

    def check_state_dict_layout(self, sd: dict[str, torch.Tensor], source: str) -> None:
        """Normaliser fields present and the U-Net condition width consistent with the observations."""
        missing = [f for f in self.required_normalizer_fields() if f not in self.normalizer_dims]
        if missing:
            raise CheckpointError(
                f"{source}: the normalizer has no entry for {missing} (expected "
                f"'normalizer.params_dict.<field>.{{scale,offset}}' for {self.required_normalizer_fields()}; "
                f"found {sorted(self.normalizer_dims)})"
            )
        key = "model.mid_modules.0.cond_encoder.1.weight"
        if key not in sd:
            raise CheckpointError(f"{source}: the weights have no {key!r}: not a ConditionalUnet1D under 'model.'")
        observations = (
            f"observations {self.unet.global_cond_dim} "
            f"({', '.join(f'{k.name} {k.horizon}x{k.shape}' for k in self.obs if not k.ignore_by_policy)})"
        )
        mlp, mlp_key = self.unet.global_cond_mlp_dim, "model.global_cond_encoder.0.weight"
        if mlp and mlp_key not in sd:
            raise CheckpointError(f"{source}: the config sets policy.global_cond_mlp_dim = {mlp}, but the weights have "
                                  f"no {mlp_key!r}: remove the setting or use the checkpoint it was trained with")
        if not mlp and mlp_key in sd:
            raise CheckpointError(f"{source}: the weights have a condition MLP ({mlp_key!r}, "
                                  f"{int(sd[mlp_key].shape[0])} wide), but the config has no policy.global_cond_mlp_dim: "
                                  "set it to that width")  # fmt: skip
        if mlp and tuple(sd[mlp_key].shape) != (mlp, self.unet.global_cond_dim):
            raise CheckpointError(f"{source}: the condition MLP's first layer is {tuple(sd[mlp_key].shape)}, but "
                                  f"policy.global_cond_mlp_dim = {mlp} and the {observations} need "
                                  f"({mlp}, {self.unet.global_cond_dim})")  # fmt: skip
        width = int(sd[key].shape[1])
        want = self.unet.film_cond_dim
        if width != want:
            inputs = f"condition MLP {mlp}" if mlp else observations
            raise CheckpointError(
                f"{source}: the U-Net's condition is {width} wide, but step embedding "
                f"{self.unet.diffusion_step_embed_dim} + {inputs} = {want}"
            )


def _image_transform(value, source: str) -> str | None:
    """A recorded ``unet_image_transform``: None or one of :data:`~.augment.MODES`."""
    if value is None or value in MODES:
        return value
    raise CheckpointError(
        f"{source}: training.unet_image_transform is {value!r}; expected one of {', '.join(MODES)} (or no entry)"
    )


def _obs_key(name: str, attr: dict) -> ObsKey:
    kind = attr.get("type", "low_dim")
    shape = tuple(int(s) for s in attr["shape"])
    if kind == "rgb":
        if name not in SUPPORTED_RGB or len(shape) != 3 or shape[0] != 3:
            raise CheckpointError(
                f"image observation {name!r} with shape {shape} is not supported; supported: "
                f"{SUPPORTED_RGB} with shape (3, H, W)"
            )
    elif kind == "low_dim":
        ignored = bool(attr.get("ignore_by_policy", False))
        if name not in SUPPORTED_LOW_DIM and not ignored:
            raise CheckpointError(
                f"observation {name!r} is not supported; this plugin computes {SUPPORTED_LOW_DIM}"
            )
        allowed = _LOW_DIM_SHAPES.get(name, ())
        if not ignored and shape not in allowed:
            raise CheckpointError(f"observation {name!r} has shape {shape}; supported: {list(allowed)}")
    else:
        raise CheckpointError(f"observation {name!r} has type {kind!r}; expected 'rgb' or 'low_dim'")
    return ObsKey(
        name=name,
        kind=kind,
        shape=shape,
        horizon=int(attr.get("horizon", 1)),
        down_sample_steps=int(attr.get("down_sample_steps", 1)),
        ignore_by_policy=bool(attr.get("ignore_by_policy", False)),
    )
