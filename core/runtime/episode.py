"""The episode loop: one clock drives physics, controller and policy (facts §2).

Per physics tick (200 Hz):

1. ground truth ``T_task_base`` goes to the odometry source (simulated sources use it);
2. when the policy is due (its ``rate_hz``), an :class:`~core.values.Observation` is assembled
   (TCP from odometry + kinematics, gripper width, the cameras the policy asked for,
   privileged state for scripted experts) and ``predict`` is called; the trajectory becomes
   available ``policy_latency_s`` later (simulated inference time), is put into the task
   frame and merged into the :class:`~core.trajectory.TrajectoryBuffer`;
3. when the controller is due (its ``rate_hz``), odometry is read, the buffer is sampled at the
   controller's preview offsets, the :class:`~core.runtime.safety.SafetyLayer` checks the
   inputs (on the plan itself: start gating, jumps and clipping see the targets as planned),
   the targets it passes run through ``tcp_response`` when one is set (:mod:`core.tcp_response`;
   a hold restarts it at the measured TCP), and the command goes to the embodiment's actuator
   (which applies its own delay); the embodiment is asked whether the robot has fallen (``fall_reason``);
4. the actuator writes ``data.ctrl`` and MuJoCo steps; the task's ``failure`` or a fall ends
   the episode early, with that reason as its termination; the time limit is the episode
   length after the policy's ``started_at`` (a robot's move to the ready pose is not counted;
   a policy that never starts ends the episode at twice the length);
5. the task's success conditions are checked at the controller rate; the first time they have
   held ``success_hold_s`` without a break is the result's ``success_reached_s`` (or the end,
   for an episode that ends in success before its hold ran that long: a success at the time
   limit is always reached). With
   ``end_on_success`` the episode then ends, termination ``"success"`` (an operator stopping
   the robot when the task is done); otherwise it runs on, and success is judged at the time
   limit (a policy that puts the cup down right and picks it up again fails there).

The MCAP log is closed in a ``finally``: an exception or Ctrl-C leaves a valid file.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from core import geometry as geo
from core.clock import Schedule, SimClock
from core.errors import TrajectoryError
from core.interfaces import Controller, Embodiment, OdometrySource, Task, TrajectoryPolicy
from core.runtime.mcap_log import EpisodeLog
from core.runtime.metrics import EpisodeResult, TrackingMetrics
from core.runtime.safety import SafetyConfig, SafetyLayer
from core.sim.cameras import CameraRig
from core.sim.scene import compile_scene
from core.tcp_response import TcpResponse, TcpResponseFilter
from core.trajectory import Interpolation, Trajectory, TrajectoryBuffer
from core.values import CameraFrame, Observation, OdometryReading, PreviewTargets, RobotState

#: times closer than this [s] count as equal (the time limit against the clock's ticks)
TIME_EPS_S = 1e-9
#: a camera frame is logged at most this often [s] (the policy may render more often)
LOG_IMAGE_PERIOD_S = 0.2


@dataclass
class EpisodeSettings:
    """Per-episode knobs. Times in seconds."""

    seed: int = 0
    episode_length_s: float | None = None
    smoothing_window_s: float = 0.1
    trajectory_interpolation: Interpolation = "linear"
    policy_latency_s: float = 0.0
    success_hold_s: float = 0.5
    end_on_success: bool = False
    log_path: Path | None = None
    log_images: bool = True
    safety: SafetyConfig | None = None
    #: run the tracked target through this body's response first (:mod:`core.tcp_response`)
    tcp_response: TcpResponse | None = None


@dataclass
class EpisodeParts:
    """The plugin instances an episode runs with (fresh ones per episode)."""

    embodiment: Embodiment
    controller: Controller
    odometry: OdometrySource
    policy: TrajectoryPolicy
    task: Task


class Episode:
    """One seeded episode in MuJoCo. ``run()`` returns an :class:`EpisodeResult`."""

    def __init__(self, parts: EpisodeParts, settings: EpisodeSettings) -> None:
        self.parts = parts
        self.settings = settings
        self.model, self.data = compile_scene(parts.task, parts.embodiment)
        self.actuator = parts.embodiment.make_actuator(self.model, self.data)
        self.clock = SimClock(self.model.opt.timestep)
        self.buffer = TrajectoryBuffer(settings.smoothing_window_s, settings.trajectory_interpolation)
        self.metrics = TrackingMetrics()
        safety = settings.safety or SafetyConfig.model_validate(parts.embodiment.safety_overrides())
        self.safety = SafetyLayer(safety, parts.embodiment)
        self.response = (None if settings.tcp_response is None else
                         TcpResponseFilter(settings.tcp_response, 1.0 / parts.controller.rate_hz))  # fmt: skip
        self.T_task_world = geo.invert_transform(parts.task.T_world_task)
        self.cameras = CameraRig(self.model, parts.policy.observation_spec.cameras)
        self._pending: deque[tuple[float, Trajectory]] = deque()
        self.events: list[tuple[float, str, str]] = []
        #: called after every physics step with the episode (fault injection, probes)
        self.step_hooks: list[Callable[[Episode], None]] = []

    # --- helpers ------------------------------------------------------------------------

    def true_T_task_base(self) -> np.ndarray:
        return self.T_task_world @ self.actuator.T_world_base()

    def true_T_task_tcp(self) -> np.ndarray:
        return self.T_task_world @ self.actuator.T_world_tcp()

    def record(self, t: float, kind: str, reason: str, log: EpisodeLog | None) -> None:
        self.events.append((t, kind, reason))
        if log is not None:
            log.event(t, kind, reason=reason)

    # --- the loop -----------------------------------------------------------------------

    def reset(self) -> None:
        p = self.parts
        rng = np.random.default_rng(self.settings.seed)
        mujoco.mj_resetData(self.model, self.data)
        q0 = p.embodiment.default_joint_positions()
        width0 = p.embodiment.gripper_range[1]
        self.actuator.set_joint_positions(q0, width0)
        p.task.reset(self.model, self.data, rng)
        mujoco.mj_forward(self.model, self.data)
        self.actuator.reset(q0, width0)
        self.clock.reset()
        p.odometry.reset(0.0, self.true_T_task_base(), rng)
        p.controller.reset(self.actuator.read_state(0.0))
        p.policy.reset(self.settings.seed)
        self.buffer.reset()
        self.safety.reset()
        if self.response is not None:
            self.response.reset()

    def observation(self, t: float, state, odometry) -> Observation:
        T_task_tcp = odometry.T_task_base @ state.T_base_tcp
        images = {
            name: CameraFrame(t, name, rgb) for name, rgb in self.cameras.render(self.data).items()
        }
        privileged = {}
        if self.parts.policy.observation_spec.privileged:
            privileged = self.parts.task.privileged_state(self.model, self.data)
            privileged["T_task_base"] = self.true_T_task_base()
        return Observation(t, T_task_tcp, state.gripper_width, images, privileged)

    def _predict(self, obs: Observation, log: EpisodeLog | None) -> Trajectory | None:
        """Call the policy; a crash or a malformed trajectory is logged and dropped (the
        buffer keeps the previous one and the watchdog holds if it goes on)."""
        try:
            traj = self.parts.policy.predict(obs)
            if not isinstance(traj, Trajectory):
                raise TrajectoryError(f"predict returned {type(traj).__name__}, not a Trajectory")
            if traj.frame == "tcp":
                traj = traj.in_frame(obs.T_task_tcp, "task")
            elif traj.frame != "task":
                raise TrajectoryError(f"trajectory frame {traj.frame!r} is neither 'task' nor 'tcp'")
            finished = self.parts.policy.finished_at
            if finished is not None and not any(kind == "policy_finished" for _, kind, _ in self.events):
                self.record(finished, "policy_finished", "the policy declared its task done and holds", log)
            return traj
        except TrajectoryError as exc:
            reason = f"policy output rejected: {exc}"
        except Exception as exc:  # a crashing policy must not take the robot down with it
            reason = f"policy raised {type(exc).__name__}: {exc}"
        if not self.events or self.events[-1][2] != reason:
            self.record(obs.t, "policy_fault", reason, log)
        return None

    def _respond(self, preview: PreviewTargets | None, state: RobotState,
                 reading: OdometryReading) -> PreviewTargets | None:  # fmt: skip
        """The preview the safety layer passed, through the settings' TCP response when one is
        set (started at the measured TCP); no preview resets it (the controller then holds).
        Invalid odometry never gets here: the safety layer holds on it."""
        if self.response is None:
            return preview
        if preview is None:
            self.response.reset()
            return None
        if self.response.T is None:
            self.response.start(reading.T_task_base @ state.T_base_tcp)
        return self.response.step(preview)

    def run(self) -> EpisodeResult:
        p, s = self.parts, self.settings
        wall0 = time.perf_counter()
        self.reset()
        length = s.episode_length_s or p.task.episode_length_s
        max_ticks = int(round(2 * length / self.clock.dt))  # a policy that never starts
        policy_schedule = Schedule(p.policy.rate_hz)
        period = p.policy.observation_period_s
        observe_schedule = Schedule(1.0 / period) if period else None
        control_schedule = Schedule(p.controller.rate_hz)
        log = EpisodeLog(s.log_path, p.embodiment.joint_names, s.log_images) if s.log_path else None
        termination = "time_limit"
        fall = ""  # the embodiment's fall reason, checked at the control rate
        done_since: float | None = None  # when the task's success last began to hold
        reached: float | None = None  # when it had first held success_hold_s
        last_image_log = -np.inf
        try:
            for _ in range(max_ticks):
                t = self.clock.now
                start = p.policy.started_at
                if start is not None and t >= start + length - TIME_EPS_S:
                    break
                p.odometry.observe(t, self.true_T_task_base())
                state = None
                predict_now = policy_schedule.due(t)
                if observe_schedule is not None and observe_schedule.due(t) and not predict_now:
                    state = self.actuator.read_state(t)
                    reading = p.odometry.read(t)
                    if reading.valid:
                        p.policy.observe(self.observation(t, state, reading))
                if predict_now:
                    state = self.actuator.read_state(t)
                    reading = p.odometry.read(t)
                    if reading.valid:
                        obs = self.observation(t, state, reading)
                        traj = self._predict(obs, log)
                        if traj is not None:
                            self._pending.append((t + s.policy_latency_s, traj))
                        if log is not None and t - last_image_log >= LOG_IMAGE_PERIOD_S:
                            last_image_log = t
                            for frame in obs.images.values():
                                log.image(t, frame.name, frame.rgb)
                while self._pending and self._pending[0][0] <= t + TIME_EPS_S:
                    _, traj = self._pending.popleft()
                    merged = self.buffer.merge(traj, t)
                    self.safety.trajectory_received(t)
                    if log is not None:
                        log.trajectory(t, merged.transforms())
                if control_schedule.due(t):
                    state = state or self.actuator.read_state(t)
                    reading = p.odometry.read(t)
                    preview = self.buffer.preview(t, p.controller.preview_offsets)
                    decision = self.safety.check(state, reading, preview)
                    if decision.intervention:
                        self.record(t, "safety", decision.reason, log)
                    if decision.hold:
                        if self.response is not None:
                            self.response.reset()
                        command = self.safety.hold_command(state)
                    else:
                        targets = self._respond(decision.preview, state, reading)
                        command = self.safety.limit(p.controller.step(state, reading, targets), state)
                    self.actuator.set_command(command)
                    fall = p.embodiment.fall_reason(self.actuator.T_world_base())
                    if reached is None:
                        holds = p.task.success(self.model, self.data)
                        done_since = (t if done_since is None else done_since) if holds else None
                    T_task_tcp = self.true_T_task_tcp()
                    if preview is not None:
                        T_target = self.buffer.current.sample_transforms(t)[0]
                        self.metrics.add(T_task_tcp, T_target)
                        if log is not None:
                            log.target(t, T_target)
                    if log is not None:
                        log.tcp(t, T_task_tcp)
                        log.joints(t, state.q, state.qd, state.tau)
                        log.odometry(t, reading.stamp, reading.T_task_base, reading.valid)
                self.actuator.apply()
                mujoco.mj_step(self.model, self.data)
                self.clock.advance()
                for hook in self.step_hooks:
                    hook(self)
                if not np.all(np.isfinite(self.data.qpos)):
                    termination = "simulation_diverged"
                    self.record(self.clock.now, "termination", termination, log)
                    break
                failure = p.task.failure(self.model, self.data) or fall
                if failure:
                    termination = failure
                    self.record(self.clock.now, "termination", failure, log)
                    break
                held = done_since is not None and self.clock.now - done_since >= s.success_hold_s - TIME_EPS_S
                if reached is None and held:
                    reached = self.clock.now
                    self.record(reached, "success_reached", f"the task's success held {s.success_hold_s:g} s", log)
                    if s.end_on_success:
                        termination = "success"
                        self.record(reached, "termination", "success", log)
                        break
            survived = termination in ("time_limit", "success")
            unmet = list(p.task.unmet_conditions(self.model, self.data)) if termination == "time_limit" else []
            success = termination == "success" or (termination == "time_limit" and not unmet)
            if success and reached is None:  # it came to hold within the last success_hold_s
                reached = self.clock.now
                self.record(reached, "success_reached", "the task's success holds at the time limit", log)
            result = EpisodeResult(
                seed=s.seed,
                success=success,
                survived=survived,
                duration_s=self.clock.now,
                position_error=self.metrics.mean_position_error,
                orientation_error=self.metrics.mean_orientation_error,
                wall_time_s=time.perf_counter() - wall0,
                log_path=str(s.log_path) if s.log_path else None,
                events=list(self.events),
                termination=termination,
                unmet=unmet,
                success_reached_s=reached,
            )
            if log is not None:
                log.event(self.clock.now, "result", success=success, termination=termination, unmet=unmet,
                          position_error=result.position_error, orientation_error=result.orientation_error,
                          final_state=p.task.privileged_state(self.model, self.data))
            return result
        finally:
            if log is not None:
                log.close()
            self.cameras.close()
