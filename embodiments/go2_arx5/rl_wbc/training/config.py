"""The training configuration: one TOML file, validated completely before anything is built.

Every section forbids unknown keys, so a misspelt reward, randomisation term or PPO setting is
refused with the list of valid names (:func:`load_training_config`). Defaults are the paper's
numbers (facts section 5); ``configs/cpu_small.toml`` shrinks what a 2-core CPU can afford.
Units: lengths m, angles rad, times s, forces N, masses kg.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from core.errors import ConfigError
from core.toml_file import read_toml
from embodiments.go2_arx5.rl_wbc.observation import ObservationLayout


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid")


class EnvConfig(_Section):
    """The vectorised environment."""

    num_envs: int = Field(4096, gt=0, description="parallel simulations")
    num_threads: int = Field(0, ge=0, description="mujoco.batch threads (0: all CPUs)")
    episode_length_s: float = Field(7.0, gt=0.0, description="episode length [s] (time-out)")
    decimation: int = Field(4, ge=1, description="physics steps (5 ms) per policy step: 4 -> 50 Hz")
    motor_delay_s: float = Field(0.02, ge=0.0, description="motor-execution latency [s] (facts: 20 ms)")
    target_frame: Literal["task", "body"] = Field(
        "task", description="targets fixed in the task frame (paper) or carried along with the base (ablation)"
    )
    preview: bool = Field(True, description="False: no-preview ablation, only the first preview time is observed")
    observation: ObservationLayout = Field(default_factory=ObservationLayout)
    critic_privileged: bool = Field(True, description="give the critic base velocity, height, foot forces, true error")
    gripper_width_m: float = Field(0.05, ge=0.0, le=0.085, description="gripper opening held during training [m]")

    def actor_layout(self) -> ObservationLayout:
        """The actor's layout after the no-preview switch."""
        if self.preview:
            return self.observation
        return self.observation.model_copy(update={"preview_times": self.observation.preview_times[:1]})


class RewardWeights(_Section):
    """Weight of each reward term; 0 switches a term off (facts section 5)."""

    pose: float = Field(4.0, description="4 exp(-|dp|^2/sigma_p) exp(-angle/sigma_o)")
    action_rate: float = Field(-0.05, description="sum (a_t - a_t-1)^2")
    joint_acc: float = Field(-2.5e-7, description="sum ((qd_t - qd_t-1)/dt)^2 [rad^2/s^4]")
    collision: float = Field(-1.0, description="number of penalised bodies in contact")
    joint_limit: float = Field(-10.0, description="sum of angles beyond 90 % of each joint's range [rad]")
    torque: float = Field(-1e-4, description="sum tau^2 [N^2 m^2] (mean over the physics steps)")
    foot_load_std: float = Field(-1.0, description="std of the four foot forces / robot weight")
    feet_under_hips: float = Field(-1.0, description="sum over feet of the horizontal foot-to-hip distance [m]")
    arm_alignment: float = Field(-1.0, description="joint1^2 + joint5^2 [rad^2] (keep the gripper aligned with the body)")
    base_height: float = Field(-0.5, description="(base height - target)^2 [m^2]")
    base_tilt: float = Field(-1.0, description="gx^2 + gy^2 of gravity in the base frame")


class RewardConfig(_Section):
    weights: RewardWeights = Field(default_factory=RewardWeights)
    scale: float = Field(0.02, gt=0.0, description="factor on the clipped total (the policy period, s)")
    clip_at_zero: bool = Field(True, description="clip the total reward at >= 0 before scaling (facts)")
    base_height_target_m: float = Field(0.35, gt=0.0, description="base height target [m] (facts)")
    soft_limit_ratio: float = Field(0.9, gt=0.0, le=1.0, description="share of each joint range that is free")
    collision_force_n: float = Field(1.0, gt=0.0, description="contact force that counts as a collision [N]")
    collision_bodies: tuple[str, ...] = Field(
        ("FL_calf", "FR_calf", "RL_calf", "RR_calf", "link6", "gripper", "finger_left", "finger_right"),
        description="bodies whose contacts are penalised (not terminal)",
    )


class CurriculumConfig(_Section):
    """Sigma curriculum: sigma = values[i] for the last i whose threshold exceeds the EMA error."""

    enabled: bool = Field(True, description="False: the sigmas stay at the first values")
    pos_sigmas_m2: tuple[float, ...] = (2.0, 1.0, 0.5, 0.1, 0.05, 0.01, 0.005)
    pos_thresholds_m: tuple[float, ...] = (100.0, 1.0, 0.8, 0.5, 0.4, 0.2, 0.1)
    orn_sigmas_rad: tuple[float, ...] = (8.0, 4.0, 2.0, 1.0, 0.5)
    orn_thresholds_rad: tuple[float, ...] = (100.0, 1.0, 0.8, 0.6, 0.2)
    ema_rate: float = Field(0.01, gt=0.0, le=1.0, description="EMA weight of each step's mean error over all envs")
    initial_pos_error_m: float = Field(1.0, gt=0.0, description="EMA start: training begins with the broad sigmas")
    initial_orn_error_rad: float = Field(1.0, gt=0.0, description="EMA start of the orientation error")

    @model_validator(mode="after")
    def _lengths(self) -> CurriculumConfig:
        for a, b in (("pos_sigmas_m2", "pos_thresholds_m"), ("orn_sigmas_rad", "orn_thresholds_rad")):
            if len(getattr(self, a)) != len(getattr(self, b)) or not getattr(self, a):
                raise ValueError(f"{a} and {b} need the same, non-zero length")
        return self


class TerminationConfig(_Section):
    contact_force_n: float = Field(1.0, gt=0.0, description="contact force that ends the episode [N]")
    bodies: tuple[str, ...] = Field(
        ("base", "arm_base", "FL_hip", "FR_hip", "RL_hip", "RR_hip", "FL_thigh", "FR_thigh", "RL_thigh", "RR_thigh",
         "link1", "link2", "link3", "link4", "link5"),
        description="bodies whose contact ends the episode (the model has no separate head)",
    )  # fmt: skip
    min_base_height_m: float | None = Field(
        None, gt=0.0, description="also end it when the base is lower than this [m] (a fall; not in the paper)"
    )
    max_base_tilt_rad: float | None = Field(
        None, gt=0.0, description="also end it when the base tilts more than this from vertical [rad] (not in the paper)"
    )


class Range(_Section):
    enabled: bool = True
    low: float
    high: float

    @model_validator(mode="after")
    def _ordered(self) -> Range:
        if self.high < self.low:
            raise ValueError(f"high {self.high} < low {self.low}")
        return self


def _range(name: str, low: float, high: float, doc: str) -> type[Range]:
    """A :class:`Range` subclass whose bounds default to ``(low, high)``."""
    return type(name, (Range,), {"__annotations__": {"low": float, "high": float}, "low": low, "high": high,
                                 "__doc__": doc})  # fmt: skip


FrictionRange = _range("FrictionRange", 0.1, 8.0, "sliding friction coefficient of every geom")
GainScale = _range("GainScale", 0.5, 1.5, "factor on the PD gain of each joint")
DampingRange = _range("DampingRange", 0.01, 0.5, "joint damping [N m s/rad]")
JointFrictionRange = _range("JointFrictionRange", 0.0, 0.05, "joint friction loss [N m]")
LatencyRange = _range("LatencyRange", 0.0, 0.02, "odometry pose latency [s] (paper: 10 ms)")


class BodyOffset(_Section):
    enabled: bool = True
    magnitude: float = Field(ge=0.0, description="uniform in [-magnitude, magnitude] (kg or m per axis)")
    bodies: tuple[str, ...] = ("base", "link1", "link2", "link3", "link4", "link5", "link6")


class AddedMass(BodyOffset):
    magnitude: float = Field(0.25, ge=0.0, description="added mass uniform in +- this [kg]")


class ComOffset(BodyOffset):
    magnitude: float = Field(0.1, ge=0.0, description="centre-of-mass shift uniform in +- this per axis [m]")


class Push(_Section):
    enabled: bool = True
    interval_s: float = Field(5.0, gt=0.0)
    linear_m_s: float = Field(1.0, ge=0.0, description="uniform +- on the base x, y velocity [m/s]")
    angular_rad_s: float = Field(1.0, ge=0.0, description="uniform +- on each base angular rate [rad/s]")


class PoseJump(_Section):
    enabled: bool = True
    interval_s: float = Field(4.0, gt=0.0)
    xy_sigma_m: float = Field(0.1, ge=0.0)
    yaw_sigma_rad: float = Field(0.5, ge=0.0)


class Jitter(_Section):
    enabled: bool = True
    max_substeps: int = Field(1, ge=0, description="the command takes effect up to this many 5 ms steps early/late")


class InitPose(_Section):
    enabled: bool = True
    xy_m: float = Field(0.1, ge=0.0, description="uniform +- on the start position [m]")
    yaw_rad: float = Field(0.05, ge=0.0, description="uniform +- on the start heading [rad]")


class RandomizationConfig(_Section):
    """Domain randomisation; each term has ``enabled`` (facts section 5, paper table 6)."""

    friction: FrictionRange = Field(default_factory=FrictionRange)
    added_mass_kg: AddedMass = Field(default_factory=AddedMass)
    com_offset_m: ComOffset = Field(default_factory=ComOffset)
    kp_scale: GainScale = Field(default_factory=GainScale)
    kd_scale: GainScale = Field(default_factory=GainScale)
    joint_damping: DampingRange = Field(default_factory=DampingRange)
    joint_friction: JointFrictionRange = Field(default_factory=JointFrictionRange)
    push: Push = Field(default_factory=Push)
    pose_jump: PoseJump = Field(default_factory=PoseJump)
    pose_latency_s: LatencyRange = Field(default_factory=LatencyRange)
    control_jitter: Jitter = Field(default_factory=Jitter)
    init_pose: InitPose = Field(default_factory=InitPose)


class RandomRecipe(_Section):
    """Random waypoints (facts: 400 x 15 s; x, y in +-0.5 m around the start, z 0.02-0.6 m, 0.05-2 m/s)."""

    count: int = Field(400, ge=0)
    duration_s: float = Field(15.0, gt=0.0)
    xy_half_range_m: float = Field(0.5, ge=0.0, description="waypoint x, y offset from the start TCP [m]")
    z_range_m: tuple[float, float] = Field((0.02, 0.6), description="waypoint height above the floor [m]")
    speed_range_m_s: tuple[float, float] = Field((0.05, 2.0), description="mean speed of each segment [m/s]")
    max_tilt_rad: float = Field(0.5, ge=0.0, description="waypoint orientation: random rotation up to this from the start")
    max_angular_speed_rad_s: float = Field(3.0, gt=0.0)


class PushingRecipe(_Section):
    """Pushing (facts: 200 x 10 s, TCP at 0.05 m moving 1-15 m along x)."""

    count: int = Field(0, ge=0)
    duration_s: float = Field(10.0, gt=0.0)
    height_m: float = Field(0.05, ge=0.0)
    distance_range_m: tuple[float, float] = (1.0, 15.0)
    descend_s: float = Field(1.5, gt=0.0, description="time to go from the start pose down to the push height [s]")


class UmiFileSource(_Section):
    """Recorded TCP trajectories (.npz: ee_pos, ee_axis_angle, episode_ends, frequency_hz = 200):
    one file or a list of files (each placed by its own stance)."""

    path: Path | list[Path] | None = None
    lead_in_s: float = Field(1.0, ge=0.0, description="blend from the robot's start pose to the first recorded pose [s]")

    @property
    def files(self) -> list[Path]:
        """The recorded files, in order (none without ``path``)."""
        if self.path is None:
            return []
        return list(self.path) if isinstance(self.path, list) else [self.path]


class TrajectoryConfig(_Section):
    random: RandomRecipe = Field(default_factory=RandomRecipe)
    pushing: PushingRecipe = Field(default_factory=PushingRecipe)
    umi: UmiFileSource = Field(default_factory=UmiFileSource)
    seed: int = 0


class PpoConfig(_Section):
    """rsl-rl PPO and network (facts: MLP 128-64-32 ELU; gamma 0.99, lambda 0.95, clip 0.2, ...)."""

    num_steps_per_env: int = Field(24, gt=0)
    num_learning_epochs: int = Field(32, gt=0)
    num_mini_batches: int = Field(4, gt=0)
    clip_param: float = 0.2
    gamma: float = 0.99
    lam: float = 0.95
    entropy_coef: float = 0.01
    value_loss_coef: float = 1.0
    learning_rate: float = 1e-3
    schedule: Literal["adaptive", "fixed"] = "adaptive"
    desired_kl: float = 0.01
    max_grad_norm: float = 1.0
    actor_hidden_dims: tuple[int, ...] = (128, 64, 32)
    critic_hidden_dims: tuple[int, ...] = (128, 64, 32)
    activation: Literal["elu"] = "elu"
    init_noise_std: float = Field(1.0, gt=0.0)
    obs_normalization: bool = True


class RunnerConfig(_Section):
    max_iterations: int = Field(1500, gt=0)
    save_interval: int = Field(50, gt=0, description="iterations between checkpoints")
    eval_interval: int = Field(50, gt=0, description="iterations between evaluations (deterministic policy)")
    eval_envs: int = Field(64, gt=0, description="episodes per evaluation")
    eval_episode_s: float = Field(7.0, gt=0.0)
    torch_threads: int = Field(1, ge=1, description="torch intra-op threads (the physics uses the others)")
    seed: int = 0


class TrainingConfig(_Section):
    name: str = "rl_wbc"
    env: EnvConfig = Field(default_factory=EnvConfig)
    rewards: RewardConfig = Field(default_factory=RewardConfig)
    curriculum: CurriculumConfig = Field(default_factory=CurriculumConfig)
    termination: TerminationConfig = Field(default_factory=TerminationConfig)
    randomization: RandomizationConfig = Field(default_factory=RandomizationConfig)
    trajectories: TrajectoryConfig = Field(default_factory=TrajectoryConfig)
    ppo: PpoConfig = Field(default_factory=PpoConfig)
    runner: RunnerConfig = Field(default_factory=RunnerConfig)


def _valid_names(model: type[BaseModel], loc: tuple) -> str:
    """Field names of the (nested) section at ``loc`` (for the error message)."""
    for part in loc[:-1]:
        field = model.model_fields.get(str(part))
        ann = getattr(field, "annotation", None) if field else None
        if not (isinstance(ann, type) and issubclass(ann, BaseModel)):
            break
        model = ann
    return ", ".join(model.model_fields)


def parse_training_config(raw: dict, source: str = "<config>") -> TrainingConfig:
    """Validate a raw dict; errors name the key, the problem and the valid names."""
    try:
        return TrainingConfig.model_validate(raw)
    except ValidationError as exc:
        lines = []
        for err in exc.errors():
            loc = ".".join(str(p) for p in err["loc"])
            hint = f" (valid: {_valid_names(TrainingConfig, err['loc'])})" if err["type"] == "extra_forbidden" else ""
            lines.append(f"  {loc}: {err['msg']}{hint}")
        raise ConfigError(f"{source}: invalid training config:\n" + "\n".join(lines)) from None


def _merged(base: dict, override: dict) -> dict:
    """``base`` with ``override``'s keys replacing its own, tables merged key by key."""
    out = dict(base)
    for key, value in override.items():
        out[key] = _merged(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def resolved_training_table(path: str | Path, _chain: tuple[Path, ...] = ()) -> dict:
    """The raw TOML table of a training config with ``extends`` applied: ``extends = "FILE"``
    (relative to the config) names a config whose values this one starts from and overrides,
    table by table, so that an ablation states only what it changes."""
    path = Path(path)
    raw = read_toml(path, "training config", "see embodiments/go2_arx5/rl_wbc/training/configs/")
    parent = raw.pop("extends", None)
    if parent is None:
        return raw
    if not isinstance(parent, str):
        raise ConfigError(f"{path}: extends must be a file name (a string), got {parent!r}")
    parent_path = (path.parent / parent).resolve()
    chain = (*_chain, path.resolve())
    if parent_path in chain:
        raise ConfigError(f"{path}: extends {parent!r} makes a cycle: " + " -> ".join(p.name for p in (*chain, parent_path)))
    return _merged(resolved_training_table(parent_path, chain), raw)


def load_training_config(path: str | Path) -> TrainingConfig:
    """Read and validate a TOML training config, ``extends`` applied (nothing is built before
    this succeeds)."""
    return parse_training_config(resolved_training_table(path), str(path))
