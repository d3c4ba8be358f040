"""Closed-loop runs of ``placo_wbc`` on the floor scene (tests, benchmarks, examples).

The world frame is the task frame; odometry is ground truth (no latency) unless a reading
function is given. Physics at 200 Hz, the controller every ``round(1 / (rate_hz * dt))``
steps; its preview is sampled from ``target(t) -> T_task_tcp (4, 4)`` at the controller's
preview offsets.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from core import geometry as geo
from core.values import JointCommand, OdometryReading, PreviewTargets
from embodiments.go2_arx5.floor import FloorScene, floor_scene
from embodiments.go2_arx5.placo_wbc.config import PlacoWbcOptions
from embodiments.go2_arx5.placo_wbc.controller import PlacoWbc


@dataclass
class RunLog:
    """Per controller step: time [s], target and TCP ``(4, 4)`` in the task frame, commands,
    measured joints ``(18,)``, foot positions ``(4, 3)`` and base height [m]."""

    t: list[float] = field(default_factory=list)
    target: list[np.ndarray] = field(default_factory=list)
    tcp: list[np.ndarray] = field(default_factory=list)
    commands: list[JointCommand] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)
    feet: list[np.ndarray] = field(default_factory=list)
    base_height: list[float] = field(default_factory=list)

    def position_errors(self) -> np.ndarray:
        return np.array([np.linalg.norm(a[:3, 3] - b[:3, 3]) for a, b in zip(self.tcp, self.target)])

    def orientation_errors(self) -> np.ndarray:
        return np.array([float(geo.geodesic_angle(a[:3, :3], b[:3, :3])) for a, b in zip(self.tcp, self.target)])


def ground_truth_odometry(scene: FloorScene, t: float) -> OdometryReading:
    return OdometryReading(stamp=t, T_task_base=scene.actuator.T_world_base(), valid=True)


def converged_ik(T_target: np.ndarray, iterations: int = 300) -> tuple[FloorScene, PlacoWbc]:
    """A fresh floor scene and a default-options controller whose IK alone (no physics) was
    solved ``iterations`` times from the default stance towards ``T_target`` ``(4, 4)``
    (world = task frame): the pose the robot would take for it, in ``controller.ik``."""
    scene = floor_scene()
    controller = PlacoWbc(PlacoWbcOptions(), embodiment=scene.embodiment)
    controller.reset(scene.actuator.read_state(0.0))
    controller.ik.set_tcp_target(T_target)
    for _ in range(iterations):
        controller.ik.set_base_reference(controller.gait.base_reference())
        controller.ik.solve()
    return scene, controller


@dataclass
class PushWalk:
    """The outcome of :func:`push_walk`: the scene and controller as it ended, the log, and
    the window ``[t_move, t_move + moving_s]`` [s] in which the target moved."""

    scene: FloorScene
    controller: PlacoWbc
    log: RunLog
    t_move: float
    moving_s: float
    base_x0: float  #: base x at the start [m]


def push_walk(
    options: PlacoWbcOptions, speed: float, distance: float, hand_force_n: float = 0.0,
    reach_s: float = 3.0, settle_s: float = 1.0, after_s: float = 2.0, heading_rad: float = 0.0,
) -> PushWalk:  # fmt: skip
    """The hand carried along the floor at the kettlebell push's pose: it moves down to the pose
    (finger tips 2.5 cm up, 0.45 m ahead of the base, pointing down) over ``reach_s``, holds it
    ``settle_s``, then the target moves ``distance`` [m] straight ahead (+x) at ``speed`` [m/s]
    while a constant ``hand_force_n`` [N] pushes the gripper back (-x), as the bell does; the run
    goes on ``after_s`` after the target stops. ``heading_rad``: the gripper turned this much
    about the vertical from the walking direction."""
    from policies.scripted.poses import tcp_forward
    from policies.scripted.push import PUSH_HEIGHT_M, PUSH_PITCH_RAD

    scene = floor_scene()
    controller = PlacoWbc(options, embodiment=scene.embodiment)
    T_start = scene.actuator.T_world_tcp()
    T_push = tcp_forward(heading_rad, [0.45, 0.0, PUSH_HEIGHT_M], PUSH_PITCH_RAD)
    t_move, moving_s = reach_s + settle_s, distance / speed

    def target(t: float) -> np.ndarray:
        T = T_push.copy()
        T[:3, 3] = T_start[:3, 3] + min(t / reach_s, 1.0) * (T_push[:3, 3] - T_start[:3, 3])
        T[0, 3] += float(np.clip((t - t_move) * speed, 0.0, distance))
        return T

    x0 = float(scene.actuator.T_world_base()[0, 3])
    log = run(scene, controller, target, t_move)
    scene.data.xfrc_applied[scene.model.body("gripper").id, :3] = [-hand_force_n, 0.0, 0.0]  # kept by mj_step
    log = run(scene, controller, target, moving_s + after_s, log=log)
    return PushWalk(scene, controller, log, t_move, moving_s, x0)


def run(
    scene: FloorScene,
    controller: PlacoWbc,
    target: Callable[[float], np.ndarray] | None,
    duration_s: float,
    gripper_width: float = 0.05,
    odometry: Callable[[FloorScene, float], OdometryReading] = ground_truth_odometry,
    log: RunLog | None = None,
) -> RunLog:
    """Run ``duration_s`` seconds; ``target`` None sends no preview. Returns the log."""
    log = log if log is not None else RunLog()
    dt = scene.model.opt.timestep
    decimation = max(1, round(1.0 / (controller.rate_hz * dt)))
    foot_sites = [scene.model.site(f).id for f in scene.embodiment.foot_frames]
    if scene.data.time == 0.0:
        controller.reset(scene.actuator.read_state(0.0))
    for i in range(round(duration_s / dt)):
        if i % decimation == 0:
            t = scene.data.time
            state = scene.actuator.read_state(t)
            preview = None
            if target is not None:
                times = t + controller.preview_offsets
                T = np.stack([target(tt) for tt in times])
                preview = PreviewTargets(now=t, times=times, T_task_tcp=T, gripper_width=np.full(len(times), gripper_width))
            cmd = controller.step(state, odometry(scene, t), preview)
            scene.actuator.set_command(cmd)
            log.t.append(t)
            log.target.append(target(t) if target is not None else np.full((4, 4), np.nan))
            log.tcp.append(scene.actuator.T_world_tcp())
            log.commands.append(cmd)
            log.q.append(state.q)
            log.feet.append(scene.data.site_xpos[foot_sites].copy())
            log.base_height.append(state.base_height)
        scene.step()
    return log
