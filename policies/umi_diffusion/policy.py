"""``umi_diffusion``: a UMI diffusion-policy checkpoint as a :class:`TrajectoryPolicy`.

Each ``predict(obs)`` adds ``obs`` to the policy's own observation history, assembles the UMI
inputs at ``obs.t`` (:mod:`.observation`), samples an action chunk with DDIM (:mod:`.model`;
with ``consensus_samples`` K, K chunks and the one ``sample_selection`` picks,
:mod:`.consensus`) and returns it as a task-frame trajectory (:mod:`.action`): step ``k`` at
``obs.t + k * dt - latency``, relative poses composed onto ``obs.T_task_tcp`` (UMI) or, with
``anchor = "planned"``, onto the policy's previous plan at ``obs.t``.

Why the planned anchor: the actions are the demonstration's *measured* future poses relative to
the current one. A controller that lags its target by ``e`` when a new chunk arrives restarts
from the measured pose and so drops ``e`` at every re-plan; at 5 Hz on the simulated gripper,
replaying a demonstration's own action chunks fell 5 cm short of the cup and 0.23 rad short of
its wrist turn. Composing onto the previous plan keeps the commanded path continuous, while the
observations (the network's inputs) stay the measured ones; a plan that has drifted more than
``anchor_max_deviation_*`` from the measured pose (a blocked motion, a push) is dropped for the
measured pose.

``dt`` comes from the checkpoint (``down_sample_steps / 59.94`` s); overriding it is allowed
but logged as a warning, since the network was trained with that spacing. ``observe(obs)``
adds an observation without predicting: a runtime that renders the camera more often than it
asks for predictions gives the policy the history spacing it was trained with.
"""

from __future__ import annotations

import logging

import numpy as np
import torch

from core import geometry as geo
from core.interfaces.policy import ObservationSpec, TrajectoryPolicy
from core.registry import BuildContext
from core.trajectory import Trajectory
from core.values import Observation
from policies.umi_diffusion.action import decode_actions
from policies.umi_diffusion.augment import ImageTransform
from policies.umi_diffusion.config import UmiDiffusionOptions
from policies.umi_diffusion.consensus import coherent_index, medoid_index
from policies.umi_diffusion.ddim import DDIMSampler
from policies.umi_diffusion.image_transform import inference_image_transform
from policies.umi_diffusion.loader import load_model
from policies.umi_diffusion.observation import ObservationHistory, assemble_observation

logger = logging.getLogger(__name__)

#: a dt override closer than this to the checkpoint's value is not reported [s]
DT_MATCH_TOLERANCE_S = 1e-6
#: seconds of history kept beyond what the longest observation window needs
HISTORY_MARGIN_S = 0.5
#: a DDIM whose first timestep keeps more signal than this (``DDIMSampler.start_signal``) gets a
#: warning: 8 steps (0.22) sampled as well as UMI's 16 (0.12) on the shipped cup policy, 32 (0.53) badly
MAX_START_SIGNAL = 0.25


class UmiDiffusionPolicy(TrajectoryPolicy):
    """See the module docstring. ``factory(options, context)`` for the plugin registry."""

    def __init__(self, options: UmiDiffusionOptions, context: BuildContext | None = None) -> None:
        self.options = options
        if options.num_threads is not None:
            torch.set_num_threads(options.num_threads)
        self.device = torch.device(options.device)
        self._generator = torch.Generator(device="cpu")
        self.transform_generator = torch.Generator(device="cpu")
        self.model, self.spec = load_model(options.checkpoint, self.device, options.weights)
        #: the image transform run at inference ("umi" or "deterministic"; see ``augmentation``)
        self.augmentation = inference_image_transform(options.augmentation, self.spec, self.model, str(options.checkpoint))
        self.model.obs_encoder.transform = ImageTransform(self.spec.augment, self.augmentation, self.transform_generator)
        self.model.set_num_inference_steps(options.num_inference_steps)
        self._warn_about_the_first_timestep()
        self.model.compile_denoiser(options.denoiser_runtime, batch_size=options.consensus_samples)
        self.rate_hz = options.rate_hz
        #: the widest gripper opening in the training actions [m] (the normaliser's statistics)
        stats = self.model.normalizer.field("action").input_stats
        self.open_width = float(stats["max"][9]) if "max" in stats else float("inf")
        self.observation_spec = ObservationSpec(cameras={options.camera: self.spec.image_size})
        self.action_dt = self._dt("action_dt_s", options.action_dt_s, self.spec.action_dt)
        obs_dt = self._dt("obs_dt_s", options.obs_dt_s, self.spec.obs_dt)
        self._dt_overrides = {k.name: obs_dt for k in self.spec.obs} if options.obs_dt_s is not None else None
        window = max((k.horizon - 1) * (obs_dt if self._dt_overrides else k.dt(self.spec.frame_rate_hz))
                     for k in self.spec.obs)  # fmt: skip
        self.history = ObservationHistory(window + HISTORY_MARGIN_S, tolerance_s=0.5 * obs_dt)
        self.observation_period_s = obs_dt  # the runtime calls observe() at the checkpoint's rate
        self._T_task_start: np.ndarray | None = None
        self.reset(context.seed if context is not None else 0)

    def _warn_about_the_first_timestep(self) -> None:
        sampler = self.model.sampler
        if sampler.start_signal <= MAX_START_SIGNAL:
            return
        n_train = sampler.cfg.num_train_timesteps
        good = [n for n in range(2, n_train + 1) if DDIMSampler(sampler.cfg, n).start_signal <= MAX_START_SIGNAL]
        logger.warning(
            "num_inference_steps=%d starts DDIM at timestep %d of %d, a noise level that keeps %.2f of the signal "
            "(sqrt(alpha_bar)); its input is pure noise, so the first step misreads it and the samples suffer "
            "(32 steps, first timestep 31, halved the shipped cup policy's zero-shot successes). Step counts "
            "that start within %.2f: %s", sampler.num_inference_steps, int(sampler.timesteps[0]), n_train,
            sampler.start_signal, MAX_START_SIGNAL, ", ".join(map(str, good)),
        )  # fmt: skip

    def _dt(self, name: str, override: float | None, from_ckpt: float) -> float:
        if override is None:
            return from_ckpt
        if abs(override - from_ckpt) > DT_MATCH_TOLERANCE_S:
            logger.warning(
                "%s=%.4f s overrides the checkpoint's %.4f s (%d frames at %.2f fps): the network was trained "
                "with the latter", name, override, from_ckpt, round(from_ckpt * self.spec.frame_rate_hz),
                self.spec.frame_rate_hz,
            )  # fmt: skip
        return float(override)

    def reset(self, seed: int) -> None:
        """New episode: empty history, new start pose, noise and augmentation reseeded."""
        seed = self.options.seed if self.options.seed is not None else int(seed)
        self._generator.manual_seed(seed)
        self.transform_generator.manual_seed(seed + 1)
        # the episode's start is drawn in every mode, so the noise each prediction then draws
        # ("fresh") is the same stream whichever mode a run compares it with
        episode_sample = torch.randn((self.spec.action_horizon, self.spec.action_dim), generator=self._generator)
        starts = {"fresh": None, "episode": episode_sample, "zero": torch.zeros_like(episode_sample)}
        self._initial_sample = starts[self.options.initial_noise]
        self.history.reset()
        self._T_task_start = None
        self._plan: Trajectory | None = None

    def anchor_pose(self, obs: Observation) -> np.ndarray:
        """``(4, 4)`` task-frame pose the next action chunk is composed onto (see the module docstring)."""
        observed = np.asarray(obs.T_task_tcp, dtype=np.float64)
        plan = self._plan
        if self.options.anchor == "observed" or plan is None or not plan.start <= obs.t <= plan.end:
            return observed
        planned = plan.sample_transforms(obs.t)[0]
        drift_m = float(np.linalg.norm(planned[:3, 3] - observed[:3, 3]))
        drift_rad = float(geo.geodesic_angle(planned[:3, :3], observed[:3, :3]))
        if drift_m > self.options.anchor_max_deviation_m or drift_rad > self.options.anchor_max_deviation_rad:
            return observed
        return planned

    def observe(self, obs: Observation) -> None:
        """Add an observation to the history without predicting."""
        if self._T_task_start is None:
            self._T_task_start = np.array(obs.T_task_tcp, dtype=np.float64)
        self.history.add(obs)

    def predict(self, obs: Observation) -> Trajectory:
        self.observe(obs)
        inputs = assemble_observation(
            self.spec, self.history, obs.t, self._T_task_start, self.options.camera, self._dt_overrides
        )
        batch = {k: torch.from_numpy(v)[None].to(self.device) for k, v in inputs.items()}
        samples = self.model.predict_action(batch, self._generator, self._initial_sample,
                                            samples_per_observation=self.options.consensus_samples)  # fmt: skip
        self._plan = self._chosen_plan(samples, self.anchor_pose(obs), obs.t)
        return self._plan

    def _chosen_plan(self, samples: torch.Tensor, anchor: np.ndarray, t: float) -> Trajectory:
        """The task-frame plan of the one of ``samples`` ``(K, horizon, action_dim)`` that runs
        (``sample_selection``, :mod:`.consensus`), composed onto ``anchor`` at observation time
        ``t`` [s]; only the coherent choice decodes them all."""
        actions = samples.cpu().double().numpy()

        def plan(k: int) -> Trajectory:
            return decode_actions(actions[k], anchor, t, self.action_dt, self.options.latency_s,
                                  self.options.gripper_width_offset_m, self.open_width)  # fmt: skip

        if len(actions) == 1:
            return plan(0)
        if self.options.sample_selection == "coherent" and self._plan is not None:
            plans = [plan(k) for k in range(len(actions))]
            index = coherent_index(plans, self._plan, t)
            if index is not None:
                return plans[index]
        return plan(medoid_index(self.model.normalizer.field("action").normalize(samples)))
