"""Sorting failed cup episodes by their final state, cross-checked against the task's own
success conditions on the same states in MuJoCo."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from core import geometry as geo
from core.registry import BuildContext
from core.testing.scenes import task_scene
from embodiments.umi_gripper.embodiment import UmiGripper
from tasks.cup_rearrangement import scene as sc
from tasks.cup_rearrangement.config import CupRearrangementOptions
from tasks.cup_rearrangement.outcome import FAILURE_KINDS, failure_kind, handle_error_deg
from tasks.cup_rearrangement.task import CupRearrangementTask

SAUCER_XY = np.array([0.05, -0.04])


def cup(dx: float, dy: float, handle_deg: float, tilt_deg: float = 0.0) -> np.ndarray:
    """``T_task_cup`` resting on the saucer's top face, offset ``(dx, dy)`` [m] from its centre."""
    T = sc.cup_transform(*(SAUCER_XY + [dx, dy]), np.radians(handle_deg), sc.SAUCER_THICKNESS + 1e-4)
    T[:3, :3] = geo.rotvec_to_matrix(np.array([0.0, np.radians(tilt_deg), 0.0])) @ T[:3, :3]
    return T


SAUCER = geo.make_transform(geo.yaw_rotation(0.7), np.array([*SAUCER_XY, 1e-4]))


@pytest.mark.parametrize(
    ("T_cup", "kind"),
    [
        (cup(0.0, 0.0, 90.0, tilt_deg=40.0), "tipped"),
        (cup(0.04, 0.0, 90.0), "off centre"),
        (cup(0.0, 0.01, -90.0), "handle wrong way"),
        (cup(0.0, 0.0, 180.0 + 89.0), "handle wrong way"),  # -91 deg from +y
        (cup(0.0, 0.0, 120.0), "handle off"),
        (cup(0.0, 0.0, 90.0 - 89.0), "handle off"),
        (cup(0.01, 0.01, 100.0), "not let go"),
    ],
)
def test_each_kind_on_hand_made_states(T_cup, kind):
    assert failure_kind({"cup_pose": T_cup, "saucer_pose": SAUCER}) == kind


def test_handle_error_is_signed_from_the_left():
    assert handle_error_deg(cup(0, 0, 90.0)) == pytest.approx(0.0, abs=1e-9)
    assert handle_error_deg(cup(0, 0, 110.0)) == pytest.approx(20.0)
    assert handle_error_deg(cup(0, 0, 60.0)) == pytest.approx(-30.0)
    assert abs(handle_error_deg(cup(0, 0, -90.0))) == pytest.approx(180.0)


def test_the_task_options_set_the_tolerances():
    state = {"cup_pose": cup(0.0, 0.0, 110.0), "saucer_pose": SAUCER}  # 20 deg off
    assert failure_kind(state) == "handle off"
    assert failure_kind(state, CupRearrangementOptions(handle_tolerance_deg=25.0)) == "not let go"


def test_a_state_without_the_poses_is_refused_by_name():
    with pytest.raises(ValueError, match="needs 'cup_pose' and 'saucer_pose'.*missing 'saucer_pose'"):
        failure_kind({"cup_pose": cup(0, 0, 90.0)})
    with pytest.raises(ValueError, match=r"\(4, 4\) transforms, got \(3, 3\)"):
        failure_kind({"cup_pose": np.eye(3), "saucer_pose": SAUCER})


@pytest.fixture(scope="module")
def cup_scene():
    task = CupRearrangementTask(CupRearrangementOptions(), BuildContext(embodiment=UmiGripper()))
    model, data, _ = task_scene(task, UmiGripper())
    task.set_object_pose(model, data, "saucer_pose", SAUCER)
    return task, model, data


@settings(max_examples=60, deadline=None)
@given(
    dx=st.floats(-0.05, 0.05), dy=st.floats(-0.05, 0.05), handle_deg=st.floats(-180.0, 180.0),
    tilt_deg=st.floats(0.0, 25.0),
)
def test_the_kinds_agree_with_the_task_success_conditions(cup_scene, dx, dy, handle_deg, tilt_deg):
    """On the same state in MuJoCo: ``tipped`` exactly when the task finds the cup not
    upright, ``off centre`` when upright but not centred, a handle kind when only the handle
    of those three fails, ``not let go`` when none of them does."""
    task, model, data = cup_scene
    error = abs(geo.wrap_angle(np.radians(handle_deg) - np.pi / 2))
    # a tilt turns the handle's projection on the table a little (under 0.5 deg within the
    # 10 deg tilt tolerance): keep clear of the 90 deg line between the two handle kinds
    assume(abs(error - np.pi / 2) > np.radians(1.0))
    task.set_object_pose(model, data, "cup_pose", cup(dx, dy, handle_deg, tilt_deg))
    mujoco.mj_forward(model, data)
    unmet = set(task.unmet_conditions(model, data))
    kind = failure_kind(task.privileged_state(model, data))
    assert kind in FAILURE_KINDS
    if "cup not upright" in unmet:
        assert kind == "tipped"
    elif "cup not centred on the saucer" in unmet:
        assert kind == "off centre"
    elif "handle not to the left" in unmet:
        assert kind == ("handle wrong way" if error > np.pi / 2 else "handle off")
    else:
        assert kind == "not let go"
