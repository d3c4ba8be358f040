"""Benchmark: one ``ik`` controller step on the UR5e, against one bare ``mj_step`` of the scene.

The controller tracks a moving target (a 0.1 m circle at 0.25 Hz with a wrist roll) in the
closed loop of the pedestal scene; only ``IKController.step`` is timed (median and p99 over
``--steps`` calls), then ``mj_step`` of the same compiled scene is timed the same way.
Target: median <= 0.2 ms. Run: ``python benchmarks/ik_step.py``.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from core import geometry as geo
from core.sim.scene import compile_scene
from core.values import OdometryReading, PreviewTargets
from embodiments.ur5e.demo_scene import PedestalScene
from embodiments.ur5e.embodiment import UR5e
from embodiments.ur5e.ik.config import IKOptions
from embodiments.ur5e.ik.controller import IKController


def circle(T0: np.ndarray, t: float) -> np.ndarray:
    """A target moving on a 0.1 m circle at 0.25 Hz, rolling +-0.3 rad about the tool axis."""
    w = 2.0 * np.pi * 0.25
    p = T0[:3, 3] + np.array([0.1 * np.sin(w * t), 0.1 * (1.0 - np.cos(w * t)), 0.05 * np.sin(2 * w * t)])
    R = T0[:3, :3] @ geo.rotvec_to_matrix(np.array([0.0, 0.0, 0.3 * np.sin(w * t)]))
    return geo.make_transform(R, p)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="controller steps to time")
    parser.add_argument("--rate", type=float, default=50.0, help="controller rate [Hz]")
    args = parser.parse_args()

    emb, task = UR5e(), PedestalScene()
    model, data = compile_scene(task, emb)
    act = emb.make_actuator(model, data)
    q0 = emb.default_joint_positions()
    act.set_joint_positions(q0, 0.04)
    act.reset(q0, 0.04)
    ctrl = IKController(emb.arm_kinematics(), IKOptions(rate_hz=args.rate), emb.gripper_range)
    odometry = OdometryReading(0.0, task.robot_placement(emb), True)
    state = act.read_state(data.time)
    ctrl.reset(state)
    T0 = odometry.T_task_base @ state.T_base_tcp
    decimation = max(1, round(1.0 / args.rate / model.opt.timestep))

    step_times, iterations = [], []
    for _ in range(args.steps):
        state = act.read_state(data.time)
        times = data.time + ctrl.preview_offsets
        preview = PreviewTargets(data.time, times, np.stack([circle(T0, t) for t in times]), np.full(times.size, 0.04))
        t0 = time.perf_counter()
        cmd = ctrl.step(state, odometry, preview)
        step_times.append(time.perf_counter() - t0)
        iterations.append(ctrl.last_result.iterations)
        act.set_command(cmd)
        for _ in range(decimation):
            act.apply()
            mujoco.mj_step(model, data)

    mj_times = []
    for _ in range(args.steps):
        t0 = time.perf_counter()
        mujoco.mj_step(model, data)
        mj_times.append(time.perf_counter() - t0)

    ik_ms, mj_ms = np.array(step_times) * 1e3, np.array(mj_times) * 1e3
    print(f"ik step   : median {np.median(ik_ms):.4f} ms, p99 {np.percentile(ik_ms, 99):.4f} ms "
          f"({args.steps} steps at {args.rate:g} Hz, called every {decimation} physics steps of "
          f"{model.opt.timestep * 1e3:g} ms; solver iterations median {np.median(iterations):.0f}, max {np.max(iterations)})")
    print(f"mj_step   : median {np.median(mj_ms):.4f} ms, p99 {np.percentile(mj_ms, 99):.4f} ms (same scene)")
    print(f"ratio     : ik step / mj_step = {np.median(ik_ms) / np.median(mj_ms):.2f} (medians)")
    print(f"target    : median <= 0.2 ms -> {'met' if np.median(ik_ms) <= 0.2 else 'NOT met'}")


if __name__ == "__main__":
    main()
