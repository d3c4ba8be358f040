"""core.tcp_response: the second-order TCP response and its filter.

Checked against closed forms (a ramp's steady lag ``2 z / w * v``, a step's overshoot
``exp(-z pi / sqrt(1 - z^2))``), against a fine explicit integration of the same ODE, for the
rotation about a fixed axis against the scalar filter of its angle, and for a preview's course
kept. That the hand-held gripper moves as its declared response says (MuJoCo's free body on its
impedance against the filter) is the embodiment suite's ``check_declared_tcp_response_is_followed``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core import geometry as geo
from core.tcp_response import TcpResponse, TcpResponseFilter
from core.values import PreviewTargets

GRIPPER = TcpResponse(8.9, 0.75, 7.0, 0.73)


def preview(T: np.ndarray, now: float = 0.0) -> PreviewTargets:
    T = np.asarray(T, dtype=np.float64)
    T = T[None] if T.ndim == 2 else T
    return PreviewTargets(now=now, times=np.full(len(T), now), T_task_tcp=T, gripper_width=np.zeros(len(T)))


def at(p, R=None) -> np.ndarray:
    return geo.make_transform(np.eye(3) if R is None else R, np.asarray(p, dtype=np.float64))


def run_positions(response: TcpResponse, targets: np.ndarray, dt: float) -> np.ndarray:
    """``(n, 3)``: the filter's positions for the targets ``(n, 3)``, one per period, from rest at 0."""
    f = TcpResponseFilter(response, dt)
    f.start(np.eye(4))
    return np.array([f.step(preview(at(u))).T_task_tcp[0][:3, 3] for u in targets])


def test_a_ramp_is_followed_with_the_closed_form_lag():
    dt, v = 0.001, 0.2
    t = np.arange(1, 3001) * dt
    targets = np.stack([v * t, 0 * t, 0 * t], axis=1)
    x = run_positions(GRIPPER, targets, dt)
    w = 2 * np.pi * GRIPPER.frequency_hz
    # target k is held over the period that ends at t_k: on average the ramp half a period ahead
    lag = v * (t[-1] + dt / 2) - x[-1, 0]
    assert lag == pytest.approx(2 * GRIPPER.damping_ratio / w * v, rel=2e-3)  # 0.53 cm
    np.testing.assert_allclose(x[-1, 1:], 0.0, atol=1e-12)


def test_a_step_overshoots_by_the_closed_form():
    dt = 0.001
    x = run_positions(GRIPPER, np.tile([0.01, 0.0, 0.0], (2000, 1)), dt)
    z = GRIPPER.damping_ratio
    assert x[:, 0].max() / 0.01 - 1 == pytest.approx(np.exp(-z * np.pi / np.sqrt(1 - z * z)), rel=1e-3)
    assert x[-1] == pytest.approx([0.01, 0, 0], abs=1e-9)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_held_targets_match_a_fine_integration_of_the_ode(seed):
    rng = np.random.default_rng(seed)
    response = TcpResponse(rng.uniform(1, 15), rng.uniform(0.2, 1.5), 5.0, 0.7)
    dt, n = 0.02, 40
    targets = rng.uniform(-0.05, 0.05, (n, 3))
    x = run_positions(response, targets, dt)
    w, z = 2 * np.pi * response.frequency_hz, response.damping_ratio
    sub = 200
    h = dt / sub
    y = np.zeros(6)  # (position, velocity)

    def rate(y: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.concatenate([y[3:], w * w * (u - y[:3]) - 2 * z * w * y[3:]])

    expected = []
    for u in targets:
        for _ in range(sub):  # RK4, the target held over the period, as the filter assumes
            k1 = rate(y, u)
            k2 = rate(y + h / 2 * k1, u)
            k3 = rate(y + h / 2 * k2, u)
            k4 = rate(y + h * k3, u)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        expected.append(y[:3].copy())
    np.testing.assert_allclose(x, np.array(expected), atol=1e-9)


def test_a_turn_about_a_fixed_axis_is_the_scalar_filter_of_its_angle():
    dt, n = 0.02, 60
    axis = geo.unit_vector(np.array([0.3, -0.5, 0.8]))
    angles = np.minimum(np.arange(1, n + 1) * 0.05, 1.2)
    f = TcpResponseFilter(GRIPPER, dt)
    f.start(np.eye(4))
    scalar = TcpResponseFilter(TcpResponse(GRIPPER.rotation_frequency_hz, GRIPPER.rotation_damping_ratio, 1, 1), dt)
    scalar.start(np.eye(4))
    for a in angles:
        R = f.step(preview(at([0, 0, 0], geo.rotvec_to_matrix(a * axis)))).T_task_tcp[0][:3, :3]
        expected = scalar.step(preview(at([a, 0, 0]))).T_task_tcp[0][0, 3]
        np.testing.assert_allclose(geo.matrix_to_rotvec(R), expected * axis, atol=1e-9)


def test_every_preview_sample_gets_the_same_correction():
    f = TcpResponseFilter(GRIPPER, 0.02)
    f.start(at([0.0, 0.0, 0.0]))
    R = geo.rotvec_to_matrix(np.array([0.0, 0.0, 0.4]))
    samples = np.stack([at([0.05, 0.0, 0.0], R), at([0.06, 0.01, 0.0], R @ geo.rotvec_to_matrix(np.array([0.1, 0, 0])))])
    out = f.step(preview(samples)).T_task_tcp
    np.testing.assert_allclose(geo.relative_transform(out[0], out[1]), geo.relative_transform(samples[0], samples[1]),
                               atol=1e-12)  # fmt: skip
    assert np.linalg.norm(out[0][:3, 3] - samples[0][:3, 3]) > 0.01  # the first sample was filtered


def test_the_filter_needs_a_start_and_valid_numbers():
    f = TcpResponseFilter(GRIPPER, 0.02)
    with pytest.raises(RuntimeError, match="start"):
        f.step(preview(np.eye(4)))
    with pytest.raises(ValueError, match="frequency_hz"):
        TcpResponse(0.0, 0.7, 7.0, 0.7)
    with pytest.raises(ValueError, match="damping_ratio"):
        TcpResponse(8.0, -0.1, 7.0, 0.7)
    with pytest.raises(ValueError, match="period"):
        TcpResponseFilter(GRIPPER, 0.0)
