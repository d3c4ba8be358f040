"""placo_wbc safe holds: target jumps, NaN, no trajectory, invalid odometry, falls; registration."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from core.capabilities import Capability
from core.errors import CompatibilityError
from core.registry import BuildContext, Registry
from core.testing.runner import check_controller, check_embodiment
from core.values import OdometryReading
from embodiments.go2_arx5.floor import floor_scene
from embodiments.go2_arx5.placo_wbc.config import PlacoWbcOptions
from embodiments.go2_arx5.placo_wbc.controller import PlacoWbc
from embodiments.go2_arx5.placo_wbc.floor_run import ground_truth_odometry, run

JUMP_START, JUMP_END = 1.0, 1.5  # s
NAN_START, NAN_END = 2.0, 2.5  # s


def _scripted_run(duration_s=3.5, odometry=ground_truth_odometry):
    scene = floor_scene()
    controller = PlacoWbc(embodiment=scene.embodiment)
    T0 = scene.actuator.T_world_tcp()
    reasons = {}

    def target(t):
        T = T0.copy()
        T[0, 3] += 0.05 * min(t, 1.0)
        if JUMP_START <= t < JUMP_END:
            T[1, 3] += 0.6  # 0.6 m sideways in one step
        if NAN_START <= t < NAN_END:
            T[0, 3] = np.nan
        return T

    original = controller.step

    def step(state, odo, preview):
        cmd = original(state, odo, preview)
        reasons[round(state.t, 3)] = (cmd.hold, controller.last_hold_reason)
        return cmd

    controller.step = step
    log = run(scene, controller, target, duration_s, odometry=odometry)
    return scene, controller, log, reasons


def _window(reasons, start, end):
    return [v for t, v in reasons.items() if start + 0.03 <= t < end - 0.03]


def test_holds_on_a_target_jump_and_on_nan_then_resumes():
    scene, controller, log, reasons = _scripted_run()
    before = _window(reasons, 0.1, JUMP_START)
    assert before and not any(h for h, _ in before)
    jump = _window(reasons, JUMP_START, JUMP_END)
    assert jump and all(h and "jumped" in r for h, r in jump)
    assert "0.6" in jump[0][1]  # the reason names the jump size
    nan = _window(reasons, NAN_START, NAN_END)
    assert nan and all(h and "not finite" in r for h, r in nan)
    after = _window(reasons, NAN_END + 0.1, 3.5)
    assert after and not any(h for h, _ in after)
    assert controller.last_hold_reason == ""
    # the robot kept standing and got back to its target
    assert min(log.base_height) > 0.27
    assert log.position_errors()[-1] < 0.01
    for c in log.commands:
        assert np.all(np.isfinite(c.position))


def test_holds_without_trajectory_and_with_invalid_odometry():
    scene = floor_scene()
    controller = PlacoWbc(embodiment=scene.embodiment)
    log = run(scene, controller, None, 0.5)
    assert all(c.hold for c in log.commands) and controller.last_hold_reason == "no trajectory yet"
    assert min(log.base_height) > 0.3

    def lost(scene, t):
        return OdometryReading(stamp=t, T_task_base=np.eye(4), valid=False, reason="tracking lost")

    T0 = scene.actuator.T_world_tcp()
    log = run(scene, controller, lambda t: T0, 0.5, odometry=lost)
    assert all(c.hold for c in log.commands)
    assert controller.last_hold_reason == "odometry invalid: tracking lost"


def test_a_fall_latches_a_damped_hold_until_reset():
    scene = floor_scene()
    controller = PlacoWbc(embodiment=scene.embodiment)
    state = scene.actuator.read_state(0.0)
    controller.reset(state)
    odo = ground_truth_odometry(scene, 0.0)
    fallen = dataclasses.replace(state, t=0.02, base_height=0.10)
    cmd = controller.step(fallen, odo, None)
    assert cmd.hold and controller.last_hold_reason.startswith("fallen: base height")
    np.testing.assert_allclose(cmd.position, state.q)  # damped where it lies
    assert np.all(cmd.torque == 0.0) and np.all(cmd.velocity == 0.0)
    tilted = dataclasses.replace(state, t=0.04, gravity_base=np.array([0.0, -0.9, -0.1]))
    assert controller.step(tilted, odo, None).hold  # still latched, even on a good state
    assert controller.step(dataclasses.replace(state, t=0.06), odo, None).hold
    assert controller.last_hold_reason.startswith("fallen")
    controller.reset(state)
    assert controller.last_hold_reason == ""
    fresh = PlacoWbc(embodiment=scene.embodiment)
    fresh.reset(state)
    fresh.step(tilted, odo, None)
    assert fresh.last_hold_reason.startswith("fallen: base tilt")


@pytest.mark.parametrize(
    ("field", "value", "reason"),
    [("q", np.nan, "q is not finite"), ("gravity_base", np.inf, "gravity_base is not finite"),
     ("gravity_base", 0.0, "gravity_base is zero")],
)  # fmt: skip
def test_non_finite_or_missing_state_repeats_the_last_command(field, value, reason):
    scene = floor_scene()
    controller = PlacoWbc(embodiment=scene.embodiment)
    state = scene.actuator.read_state(0.0)
    controller.reset(state)
    odo = ground_truth_odometry(scene, 0.0)
    first = controller.step(state, odo, None)
    bad = dataclasses.replace(state, t=0.02, **{field: np.full_like(getattr(state, field), value)})
    cmd = controller.step(bad, odo, None)
    assert cmd.hold and reason in controller.last_hold_reason
    np.testing.assert_allclose(cmd.position, first.position)


def test_refuses_an_embodiment_it_cannot_control():
    with pytest.raises(CompatibilityError, match="go2_arx5"):
        PlacoWbc(PlacoWbcOptions(), BuildContext(embodiment=object()))


def test_registration_and_contract_suites(tmp_path: Path):
    toml = tmp_path / "plugins.toml"
    toml.write_text(
        '[embodiments]\ngo2_arx5 = "embodiments.go2_arx5"\n[controllers]\nplaco_wbc = "embodiments.go2_arx5.placo_wbc"\n'
    )
    registry = Registry(plugins_toml=toml, entry_points=False)
    entry = registry.get("controllers", "placo_wbc")
    assert entry.requires == frozenset({Capability.LEGGED})
    outcomes = check_embodiment("go2_arx5", registry=registry)
    not_passed = {name: outcome for name, outcome in outcomes.items() if outcome != "passed"}
    assert not_passed == {"check_declared_tcp_response_is_followed": "skipped: not applicable"}, outcomes
    assert set(check_controller("placo_wbc", registry=registry).values()) <= {"passed"}
