"""Contract checks for odometry sources (see :mod:`core.interfaces.odometry`)."""

from __future__ import annotations

import time

import numpy as np

from core import geometry as geo
from core.testing.checks import check

READ_BUDGET_S = 0.05  # read() must return well within one controller period


def _pose(t: float) -> np.ndarray:
    return geo.make_transform(geo.rotvec_to_matrix(np.array([0.0, 0.0, 0.2 * t])), np.array([0.1 * t, 0.0, 0.3]))


@check("odometry")
def check_read_before_data_does_not_raise(subject) -> None:
    src = subject.instance
    try:
        reading = src.read(0.0)
    finally:
        src.close()
    assert reading.stamp <= 0.0 + 1e-9, f"stamp {reading.stamp} lies in the future"
    if reading.valid:
        assert geo.is_rigid(reading.T_task_base), "a valid pose must be rigid"


@check("odometry")
def check_stream_is_causal_and_rigid(subject) -> None:
    """Feed 2 s of ground truth at 200 Hz; every reading is rigid, stamped <= now, age consistent."""
    src = subject.instance
    rng = np.random.default_rng(0)
    try:
        src.reset(0.0, _pose(0.0), rng)
        dt = 0.005
        for k in range(400):
            t = k * dt
            src.observe(t, _pose(t))
            start = time.perf_counter()
            r = src.read(t)
            elapsed = time.perf_counter() - start
            assert elapsed < READ_BUDGET_S, f"read() took {elapsed * 1e3:.1f} ms; it must never block"
            assert r.stamp <= t + 1e-9, f"stamp {r.stamp} > now {t}"
            assert abs(r.age - (t - r.stamp)) < 1e-6, f"age {r.age} != now - stamp {t - r.stamp}"
            if r.valid:
                assert geo.is_rigid(r.T_task_base), f"non-rigid pose at t={t}"
    finally:
        src.close()


@check("odometry")
def check_rate_and_latency_declared(subject) -> None:
    src = subject.instance
    try:
        assert src.rate_hz > 0, f"rate_hz must be positive, got {src.rate_hz}"
        assert src.latency_s >= 0, f"latency_s must be >= 0, got {src.latency_s}"
    finally:
        src.close()
