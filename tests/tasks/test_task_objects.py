"""Shared task geometry (tasks.objects) and capability placement (tasks.placement)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from core import geometry as geo
from tasks.objects import add_round_wall, add_star_plate, free_pose, set_free_pose


def _compiled(builder):
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name="thing", mass=1.0, inertia=[0.01] * 3, explicitinertial=True)
    body.add_freejoint(name="thing_free")
    builder(body)
    model = spec.compile()
    return model, mujoco.MjData(model)


def test_round_wall_faces_lie_on_the_apothem():
    apothem, thickness = 0.05, 0.004
    model, data = _compiled(lambda b: add_round_wall(b, "w", apothem, thickness, (0.0, 0.1)))
    mujoco.mj_forward(model, data)
    assert model.ngeom == 16
    for i in range(model.ngeom):
        R = data.geom_xmat[i].reshape(3, 3)
        outer = data.geom_xpos[i] + R[:, 0] * model.geom_size[i, 0]  # centre of the outer face
        assert np.hypot(outer[0], outer[1]) == pytest.approx(apothem, abs=1e-9)
        radial = np.array([outer[0], outer[1], 0.0]) / apothem
        np.testing.assert_allclose(R[:, 0], radial, atol=1e-9)  # the plank faces outwards
        # neighbouring planks meet: half side >= apothem tan(pi/16)
        assert model.geom_size[i, 1] >= apothem * np.tan(np.pi / 16)


def test_star_plate_corners_reach_the_radius():
    model, data = _compiled(lambda b: add_star_plate(b, "p", 0.06, (0.0, 0.01)))
    mujoco.mj_forward(model, data)
    for i in range(model.ngeom):
        half = model.geom_size[i, :2]
        assert np.hypot(*half) == pytest.approx(0.06)


def test_free_pose_round_trip():
    model, data = _compiled(lambda b: b.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.05, 0, 0]))
    T = geo.make_transform(geo.rotvec_to_matrix(np.array([0.1, -0.2, 0.3])), np.array([0.4, -0.5, 0.6]))
    set_free_pose(model, data, "thing_free", T)
    np.testing.assert_allclose(free_pose(model, data, "thing_free"), T, atol=1e-12)



@given(st.floats(0.0, np.pi), st.floats(-np.pi, np.pi))
def test_tilt_angle_ignores_yaw(tilt, yaw):
    R = geo.yaw_rotation(yaw) @ geo.rotvec_to_matrix(np.array([tilt, 0.0, 0.0])) @ geo.yaw_rotation(-yaw)
    assert geo.tilt_angle(R) == pytest.approx(tilt, abs=1e-6)


