"""Time one step of the ``placo_wbc`` whole-body controller (Go2 + ARX5) in closed loop.

The robot stands on the floor scene and tracks a slow circle (radius 0.1 m, 4 s period) in
front of its default TCP; only ``controller.step`` is timed (physics, state readout and
preview sampling are not). Baseline measured in the same run: one bare pinocchio forward
kinematics call (``framesForwardKinematics``) on the same model and configurations.

Run: ``python benchmarks/wbc_step.py [--steps N] [--options JSON]`` (``--options``: controller
options, for example ``'{"self_collision": false}'`` to time without the self-collision
constraint). Prints median and p99 [us] and the ratio
of the controller's median to the baseline's. Target: median <= 1 ms.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin
from pydantic import ValidationError

from core.values import OdometryReading, PreviewTargets
from embodiments.go2_arx5.floor import floor_scene
from embodiments.go2_arx5.placo_wbc.config import PlacoWbcOptions
from embodiments.go2_arx5.placo_wbc.controller import PlacoWbc

RADIUS_M = 0.1
PERIOD_S = 4.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000, help="controller steps to time (50 Hz)")
    parser.add_argument("--options", default="{}", help="placo_wbc options as a JSON object (default: none)")
    args = parser.parse_args()
    try:
        options = PlacoWbcOptions.model_validate_json(args.options)
    except ValidationError as exc:
        raise SystemExit(f"--options: {exc}") from None

    scene = floor_scene()
    controller = PlacoWbc(options, embodiment=scene.embodiment)
    T0 = scene.actuator.T_world_tcp()

    def target(t: float) -> np.ndarray:
        T = T0.copy()
        w = 2.0 * np.pi / PERIOD_S
        T[0, 3] += RADIUS_M * (1.0 - np.cos(w * t))
        T[2, 3] += RADIUS_M * np.sin(w * t)
        return T

    decimation = round(1.0 / (controller.rate_hz * scene.model.opt.timestep))
    controller.reset(scene.actuator.read_state(0.0))
    step_s, configs = [], []
    for i in range(args.steps + 50):  # the first 50 steps warm up and are not timed
        t = scene.data.time
        state = scene.actuator.read_state(t)
        times = t + controller.preview_offsets
        preview = PreviewTargets(t, times, np.stack([target(tt) for tt in times]), np.full(len(times), 0.05))
        odometry = OdometryReading(stamp=t, T_task_base=scene.actuator.T_world_base(), valid=True)
        t0 = time.perf_counter()
        cmd = controller.step(state, odometry, preview)
        dt = time.perf_counter() - t0
        if i >= 50:
            step_s.append(dt)
            configs.append(controller.ik.q)
        scene.actuator.set_command(cmd)
        for _ in range(decimation):
            scene.step()
    if controller.last_hold_reason:
        raise SystemExit(f"the controller held during the benchmark: {controller.last_hold_reason}")

    model = scene.embodiment.pinocchio_model()
    data = model.createData()
    fk_s = []
    for q in configs:
        t0 = time.perf_counter()
        pin.framesForwardKinematics(model, data, q)
        fk_s.append(time.perf_counter() - t0)

    step_us = np.array(step_s) * 1e6
    fk_us = np.array(fk_s) * 1e6
    med, p99 = np.median(step_us), np.percentile(step_us, 99)
    fk_med = np.median(fk_us)
    print(f"options: {args.options}")
    print(f"placo_wbc step: median {med:.1f} us, p99 {p99:.1f} us over {len(step_us)} steps (target <= 1000 us)")
    print(f"baseline pinocchio framesForwardKinematics: median {fk_med:.2f} us")
    print(f"ratio step / FK (medians): {med / fk_med:.0f}x")


if __name__ == "__main__":
    main()
