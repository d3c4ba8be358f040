"""``mobilize eval-controller``: tracking metrics of a whole-body controller (paper Table 1).

Each episode runs through the real runtime (safety layer, actuator with motor delay, 200 Hz
MuJoCo) on a floor: the Go2 + ARX5 starts in its default stance, a trajectory from one of the
sets below is fed to the buffer at 10 Hz (1.5 s windows, no cross-fade), and the controller
tracks it. Sets (all at 200 Hz, task frame = the floor under the start pose, from the training
samplers so evaluation and training share one definition):

* ``random``: the paper's random-waypoint recipe; ``pushing``: the pushing recipe;
* ``file:PATH``: recorded TCP trajectories (``.npz``: ``ee_pos``, ``ee_axis_angle``,
  ``episode_ends``, ``frequency_hz``), e.g. from the scripted cup and toss experts
  (``mobilize record-trajectories``). A file with ``T_task_stance`` (where its task stands a
  legged robot) is placed as that task places it relative to the robot (heights above the
  floor kept); one without is translated onto the start TCP
  (:func:`~embodiments.go2_arx5.rl_wbc.training.samplers.anchor_recorded`).

Metrics per facts §5: position error (mean ``|p_tcp - p_target|``), orientation error (mean
geodesic angle), survival (no forbidden contact over 1 N on base, hips, thighs, arm links 1-5,
no fall), and power: the paper's literal ``sum |tau| * k * 30 V`` (**quirk**, kept to compare)
and the mechanical ``sum |tau * qd|`` beside it.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
from rich.table import Table

from core.console import make_console
from core.errors import ConfigError
from core.interfaces.policy import TrajectoryPolicy
from core.interfaces.task import Task
from core.registry import BuildContext, default_registry
from core.runtime.episode import Episode, EpisodeParts, EpisodeSettings
from core.runtime.jobs import add_jobs_argument, ordered_in_workers
from core.runtime.metrics import EpisodeResult
from core.runtime.safety import SafetyConfig
from core.trajectory import Trajectory
from embodiments.go2_arx5 import pinocchio_model as pm
from embodiments.go2_arx5.embodiment import Go2Arx5
from embodiments.go2_arx5.rl_wbc.training import samplers
from embodiments.go2_arx5.rl_wbc.training.config import PushingRecipe, RandomRecipe, TerminationConfig
from embodiments.go2_arx5.rl_wbc.training.metrics import SUPPLY_V, power_coefficients
from embodiments.go2_arx5.stance import floor_frame
from tasks.scene_kit import base_scene

#: paper Table 1 (toss trajectories, sim, 500 episodes of 17 s): pos cm, orn deg, survival %, power kW
PAPER_TABLE_1 = {
    "ours (full)": (2.12, 3.35, 98.4, 3.82),
    "no preview": (3.02, 4.23, 93.0, 4.74),
    "body-frame targets": (15.49, 15.55, 0.0, 3.95),
    "no UMI trajectories": (2.48, 15.67, 97.4, 3.69),
    "DeepWBC": (22.2, 66.22, 0.0, 5.92),
}


class FloorTrackTask(Task):
    """A floor; the robot stands at the origin; failure = forbidden contact (a fall ends the
    episode too: :meth:`~embodiments.go2_arx5.embodiment.Go2Arx5.fall_reason`)."""

    name = "eval_floor"

    def __init__(self, episode_length_s: float, termination: TerminationConfig) -> None:
        self.episode_length_s = episode_length_s
        self.termination = termination
        self._bodies: np.ndarray | None = None

    def build_scene(self) -> mujoco.MjSpec:
        return base_scene(self.name, camera_target=(0.3, 0.0, 0.3))

    def robot_placement(self, embodiment: Go2Arx5) -> np.ndarray:
        return embodiment.standing_base_transform()

    def reset(self, model, data, rng) -> None:
        self._bodies = np.array([model.body(b).id for b in self.termination.bodies])
        self._force = np.zeros(6)

    def success(self, model, data) -> bool:
        return True  # surviving to the time limit is the success of a tracking episode

    def failure(self, model, data) -> str:
        for i in range(data.ncon):
            c = data.contact[i]
            bodies = (model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2])
            hit = [b for b in bodies if b in self._bodies]
            if hit:
                mujoco.mj_contactForce(model, data, i, self._force)
                if abs(self._force[0]) > self.termination.contact_force_n:
                    return f"forbidden contact on {model.body(hit[0]).name}"
        return ""


class TrajectoryFeed(TrajectoryPolicy):
    """Feeds a fixed task-frame trajectory in windows (``horizon_s``) at ``rate_hz``."""

    def __init__(self, trajectory: Trajectory, rate_hz: float = 10.0, horizon_s: float = 1.5) -> None:
        self.trajectory = trajectory
        self.rate_hz = rate_hz
        self.horizon_s = horizon_s

    def predict(self, obs) -> Trajectory:
        times = self.trajectory.times
        inside = times[(times > obs.t) & (times < obs.t + self.horizon_s)]
        return self.trajectory.resample(np.concatenate([[obs.t], inside[::4], [obs.t + self.horizon_s]]))


@dataclass
class PowerProbe:
    """Step hook: mean literal (paper) and mechanical power [W] over the episode."""

    k: np.ndarray
    dof: np.ndarray
    literal: float = 0.0
    mechanical: float = 0.0
    n: int = 0

    def __call__(self, episode: Episode) -> None:
        tau = episode.data.qfrc_actuator[self.dof]
        qd = episode.data.qvel[self.dof]
        self.literal += float(np.abs(tau) @ self.k)
        self.mechanical += float(np.abs(tau * qd).sum())
        self.n += 1


def trajectory_set(name: str, count: int, duration_s: float, T_start: np.ndarray, seed: int,
                   T_world_stance: np.ndarray | None = None) -> list[Trajectory]:  # fmt: skip
    """``count`` task-frame trajectories of a set (see the module docstring); ``T_start`` is the
    start TCP pose, ``T_world_stance`` the floor frame under the robot (for placed recordings)."""
    rng = np.random.default_rng(seed)
    if name == "random":
        items = [samplers.random_trajectory(rng, RandomRecipe(duration_s=duration_s), T_start) for _ in range(count)]
    elif name == "pushing":
        items = [samplers.pushing_trajectory(rng, PushingRecipe(duration_s=duration_s), T_start) for _ in range(count)]
    elif name.startswith("file:"):
        items = samplers.placed_recordings(name[5:], T_start, 1.0, T_world_stance)
        items = [items[i % len(items)] for i in range(count)]
    else:
        raise ValueError(f"unknown trajectory set {name!r}; use random, pushing or file:PATH")
    out = []
    for p, q in items:
        n = min(len(p), int(round(duration_s * 200.0)) + 1)
        out.append(Trajectory(np.arange(n) / 200.0, p[:n], q[:n], np.full(n, 0.05)))
    return out


def start_tcp_pose(embodiment: Go2Arx5) -> np.ndarray:
    """``T_task_tcp`` at the default stance; the floor under the start is the task frame."""
    model = embodiment.pinocchio_model()
    data = model.createData()
    q0 = pm.configuration(embodiment.standing_base_transform(), embodiment.default_joint_positions())
    pin.framesForwardKinematics(model, data, q0)
    return pm.frame_transform(model, data, "tcp")


def world_stance(embodiment: Go2Arx5) -> np.ndarray:
    """``T_task_floor`` under the evaluation's standing robot (the identity: it stands at the origin)."""
    return floor_frame(embodiment.standing_base_transform(), embodiment.nominal_base_height())


def track_trajectory(controller: str, controller_options: dict, trajectory: Trajectory, duration_s: float,
                     seed: int) -> tuple[EpisodeResult, tuple[float, float, bool, float, float]]:
    """One tracking episode of ``trajectory`` (in this process or a worker): the episode's result
    and its row (position error [m], orientation error [rad], survived, mean power by the paper's
    formula and mechanical [W])."""
    registry = default_registry()
    embodiment = Go2Arx5()
    context = BuildContext(embodiment=embodiment, task_name="eval_floor", seed=seed)
    ctrl = registry.get("controllers", controller).build(controller_options, context)
    odometry = registry.get("odometry", "sim").build({}, context)
    parts = EpisodeParts(embodiment, ctrl, odometry, TrajectoryFeed(trajectory),
                         FloorTrackTask(duration_s, TerminationConfig()))  # fmt: skip
    safety = SafetyConfig.model_validate({**embodiment.safety_overrides(), "start_gate": False})
    episode = Episode(parts, EpisodeSettings(seed=seed, smoothing_window_s=0.0, safety=safety))
    probe = PowerProbe(power_coefficients(embodiment.joint_names) * SUPPLY_V, episode.actuator.dof_adr)
    episode.step_hooks.append(probe)
    result = episode.run()
    row = (result.position_error, result.orientation_error, result.survived,
           probe.literal / max(1, probe.n), probe.mechanical / max(1, probe.n))  # fmt: skip
    return result, row


def evaluate(controller: str, controller_options: dict, set_name: str, episodes: int, duration_s: float,
             seed: int = 0, progress=None, jobs: int = 1) -> dict[str, float]:
    """Run ``episodes`` tracking episodes (``jobs``: worker processes side by side, the same
    metrics); returns the Table 1 metrics of the set."""
    embodiment = Go2Arx5()
    T_task_tcp0 = start_tcp_pose(embodiment)
    trajectories = trajectory_set(set_name, episodes, duration_s, T_task_tcp0, seed, world_stance(embodiment))
    calls = [(controller, controller_options, traj, duration_s, seed + i) for i, traj in enumerate(trajectories)]
    rows = []
    for i, (result, row) in enumerate(ordered_in_workers(track_trajectory, calls, jobs)):
        rows.append(row)
        if progress is not None:
            progress(i, result)
    a = np.array(rows, dtype=float)
    return {
        "episodes": float(len(rows)),
        "pos_err_cm": 100 * float(np.nanmean(a[:, 0])),
        "orn_err_deg": float(np.degrees(np.nanmean(a[:, 1]))),
        "survival_pct": 100 * float(np.mean(a[:, 2])),
        "power_kw": float(np.mean(a[:, 3])) / 1e3,
        "mech_power_kw": float(np.mean(a[:, 4])) / 1e3,
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--controller", default="placo_wbc", help="controller plugin (placo_wbc, rl_wbc, ...)")
    parser.add_argument("--sets", default="random,pushing", help="comma-separated: random, pushing, file:PATH")
    parser.add_argument("--episodes", type=int, default=500, help="episodes per set (paper: 500)")
    parser.add_argument("--duration", type=float, default=17.0, help="episode length [s] (paper: 17)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--ablation", choices=("none", "zero_preview_offsets"), default="none",
                        help="rl_wbc only: every preview slot sampled at now (the published hardware quirk); "
                             "the no-preview and body-frame ablations are separate trainings (training config switches)")
    parser.add_argument("--controller-options", type=json.loads, default={}, metavar="JSON",
                        help='the controller\'s options as a JSON object, e.g. \'{"tcp_max_speed_m_s": 3.0}\' '
                             "(validated by the plugin)")
    parser.add_argument("--csv", type=Path, help="write the table as CSV")
    add_jobs_argument(parser)


def run(args: argparse.Namespace) -> int:
    console = make_console()
    options = args.controller_options
    if not isinstance(options, dict):
        raise ConfigError(f"--controller-options must be a JSON object, got {type(options).__name__}")
    options = dict(options)
    if args.ablation == "zero_preview_offsets":
        options["zero_preview_offsets"] = True
    shown = f" {json.dumps(options)}" if options else ""
    table = Table(title=f"tracking: {args.controller}{shown} on go2_arx5, {args.episodes} x {args.duration:g} s per set")
    for col in ("set / reference", "episodes", "pos err cm", "orn err deg", "survival %", "power kW (paper formula)",
                "mech power kW"):
        table.add_column(col, justify="right")
    results = {}
    for set_name in (s.strip() for s in args.sets.split(",") if s.strip()):
        start = time.perf_counter()

        def progress(i, result, set_name=set_name, start=start):
            if (i + 1) % 10 == 0 or i + 1 == args.episodes:
                console.print(f"  {set_name}: {i + 1}/{args.episodes} episodes, {time.perf_counter() - start:.0f} s")

        r = evaluate(args.controller, options, set_name, args.episodes, args.duration, args.seed, progress, args.jobs)
        results[set_name] = r
        table.add_row(set_name, f"{r['episodes']:.0f}", f"{r['pos_err_cm']:.2f}", f"{r['orn_err_deg']:.2f}",
                      f"{r['survival_pct']:.1f}", f"{r['power_kw']:.2f}", f"{r['mech_power_kw']:.3f}")
    for name, (p, o, s, w) in PAPER_TABLE_1.items():
        table.add_row(f"paper: {name}", "500", f"{p:.2f}", f"{o:.2f}", f"{s:.1f}", f"{w:.2f}", "-")
    console.print(table)
    if args.csv:
        args.csv.parent.mkdir(parents=True, exist_ok=True)
        with open(args.csv, "w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(["controller", "set", "episodes", "pos_err_cm", "orn_err_deg", "survival_pct", "power_kw",
                             "mech_power_kw"])
            for set_name, r in results.items():
                writer.writerow([args.controller, set_name, *(r[k] for k in ("episodes", "pos_err_cm", "orn_err_deg",
                                                                           "survival_pct", "power_kw", "mech_power_kw"))])
        console.print(f"wrote {args.csv}")
    return 0
