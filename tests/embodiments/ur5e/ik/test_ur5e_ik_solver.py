"""The damped least-squares IK on the UR5e model: convergence, reach, limits."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from core import geometry as geo
from embodiments.ur5e import description as ur
from embodiments.ur5e.ik.config import IKOptions
from embodiments.ur5e.ik.kinematics import ArmKinematics
from embodiments.ur5e.ik.solver import DLSSolver
from embodiments.ur5e.pinocchio_model import build_model

MM = 1e-3
TENTH_DEG = np.deg2rad(0.1)


@pytest.fixture(scope="module")
def solver():
    return DLSSolver(ArmKinematics(build_model(), "tcp", ur.JOINT_NAMES), IKOptions())


def errors(solver, q, T):
    T_q = solver.forward(q)
    return np.linalg.norm(T_q[:3, 3] - T[:3, 3]), geo.geodesic_angle(T_q[:3, :3], T[:3, :3])


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, 6, elements=st.floats(-0.5, 0.5)))
def test_converges_from_home_to_targets_around_it(solver, offset):
    """Targets = FK of home + up to 0.5 rad per joint (a tabletop workspace), seeded at home."""
    T = solver.forward(ur.HOME_Q + offset)
    result = solver.solve(ur.HOME_Q, T, iterations=100)
    pos, rot = errors(solver, result.q, T)
    assert pos < MM and rot < TENTH_DEG, f"{pos * 1e3:.3f} mm, {np.rad2deg(rot):.4f} deg"
    assert result.converged and pos == pytest.approx(result.position_error, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    arrays(np.float64, 6, elements=st.floats(-np.pi, np.pi)),
    arrays(np.float64, 6, elements=st.floats(-0.2, 0.2)),
)
def test_converges_anywhere_in_the_joint_space(solver, q_true, seed_offset):
    """Targets anywhere (near-singular ones included), seeded within 0.2 rad per joint of a solution."""
    T = solver.forward(q_true)
    result = solver.solve(q_true + seed_offset, T, iterations=100)
    pos, rot = errors(solver, result.q, T)
    assert pos < MM and rot < TENTH_DEG, f"{pos * 1e3:.3f} mm, {np.rad2deg(rot):.4f} deg"


def test_first_order_model_of_a_step(solver):
    """A small step along the Jacobian moves the TCP by J dq (the model the DLS relies on)."""
    q = ur.HOME_Q + 0.1
    dq = np.array([1.0, -2.0, 0.5, 1.5, -1.0, 2.0]) * 1e-4
    twist = solver.jacobian(q) @ dq
    T_pred = solver.forward(q) @ geo.make_transform(geo.rotvec_to_matrix(twist[3:]), twist[:3])
    np.testing.assert_allclose(solver.forward(q + dq), T_pred, atol=1e-7)


@pytest.mark.parametrize("offset", [(2.0, 0.0, 0.0), (0.0, 0.0, 2.0), (-2.0, 0.5, 0.0), (0.0, 0.0, -2.0)])
def test_unreachable_target_stretches_towards_it(solver, offset):
    """2 m away: finite targets inside the limits every step; the arm settles stretched out."""
    T = solver.forward(ur.HOME_Q)
    T[:3, 3] += np.array(offset)
    q = ur.HOME_Q.copy()
    max_delta = ur.VELOCITY_LIMIT / 50.0
    for _ in range(300):  # 6 s at 50 Hz
        result = solver.solve(q, T, max_delta=max_delta)
        assert np.all(np.isfinite(result.q))
        assert np.all(result.q >= ur.Q_LOWER) and np.all(result.q <= ur.Q_UPPER)
        assert np.all(np.abs(result.q - q) <= max_delta + 1e-12)
        q = result.q
    still = solver.solve(q, T, max_delta=max_delta).q
    assert np.abs(still - q).max() < 1e-4, "the arm must settle on its best compromise, not cycle"
    assert abs(q[2]) < 0.05, f"elbow at {q[2]:.3f} rad: the arm should be stretched out (elbow straight)"
    assert np.linalg.norm(solver.forward(q)[:3, 3] - T[:3, 3]) < 0.85 * np.linalg.norm(np.array(offset))


def test_joint_limits_hold_on_a_narrowed_arm():
    """The solver is generic: a model with narrowed limits is never driven past them."""
    model = build_model()
    lower, upper = ur.HOME_Q - 0.2, ur.HOME_Q + 0.2
    model.lowerPositionLimit = lower
    model.upperPositionLimit = upper
    narrow = DLSSolver(ArmKinematics(model, "tcp", ur.JOINT_NAMES), IKOptions())
    rng = np.random.default_rng(7)
    for _ in range(20):
        T = narrow.forward(ur.HOME_Q + rng.uniform(-1.0, 1.0, 6))
        q = ur.HOME_Q.copy()
        for _ in range(20):
            q = narrow.solve(q, T).q
            assert np.all(q >= lower) and np.all(q <= upper) and np.all(np.isfinite(q))
    # a target inside the narrowed range is still reached exactly
    T = narrow.forward(ur.HOME_Q + 0.1)
    assert narrow.solve(ur.HOME_Q, T, iterations=100).converged


def test_limit_avoidance_slows_a_joint_near_its_limit():
    model = build_model()
    model.upperPositionLimit = ur.HOME_Q + np.array([0.05, 2, 2, 2, 2, 2])
    kin = ArmKinematics(model, "tcp", ur.JOINT_NAMES)
    free = DLSSolver(ArmKinematics(build_model(), "tcp", ur.JOINT_NAMES), IKOptions())
    guarded = DLSSolver(kin, IKOptions())
    T = free.forward(ur.HOME_Q + np.array([0.3, 0, 0, 0, 0, 0]))
    step_free = free.solve(ur.HOME_Q, T, iterations=1).q - ur.HOME_Q
    step_guarded = guarded.solve(ur.HOME_Q, T, iterations=1).q - ur.HOME_Q
    assert step_guarded[0] < 0.5 * step_free[0], "the pan joint 0.05 rad from its limit must be down-weighted"


def test_non_finite_target_is_refused(solver):
    from core.errors import GeometryError

    T = solver.forward(ur.HOME_Q)
    T[0, 3] = np.nan
    with pytest.raises(GeometryError, match="finite"):
        solver.solve(ur.HOME_Q, T)


def test_kinematics_must_match_the_joint_order():
    from core.errors import ConfigError

    with pytest.raises(ConfigError, match="joint order"):
        ArmKinematics(build_model(), "tcp", tuple(reversed(ur.JOINT_NAMES)))
    with pytest.raises(ConfigError, match="no frame"):
        ArmKinematics(build_model(), "tool", ur.JOINT_NAMES)
