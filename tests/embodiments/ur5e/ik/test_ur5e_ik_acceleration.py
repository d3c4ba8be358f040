"""The joint acceleration limit: bounded, and stops on its goal without overshooting."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from embodiments.ur5e.ik.acceleration import AccelerationLimiter

DT = 0.02
LOWER, UPPER = np.full(2, -3.0), np.full(2, 3.0)


@settings(max_examples=60, deadline=None)
@given(goals=st.lists(st.tuples(st.floats(-4, 4), st.floats(-4, 4)), min_size=1, max_size=40),
       limit=st.floats(0.5, 20.0))  # fmt: skip
def test_the_velocity_changes_at_most_limit_dt_per_step_and_stays_in_range(goals, limit):
    """Any goal sequence, reachable or not: every step's change of velocity is within
    ``limit * dt`` and every command within the joint range."""
    lim = AccelerationLimiter(limit, DT, LOWER, UPPER)
    lim.reset(np.zeros(2))
    velocity = np.zeros(2)
    for goal in goals:
        q = lim.step(np.array(goal))
        assert np.all(np.abs(lim.velocity - velocity) <= limit * DT + 1e-9)
        assert np.all(q >= LOWER) and np.all(q <= UPPER)
        velocity = lim.velocity.copy()


@settings(max_examples=40, deadline=None)
@given(goal=st.floats(-2.5, 2.5).filter(lambda g: abs(g) > 1e-3), limit=st.floats(1.0, 20.0))
def test_a_fixed_goal_is_reached_without_overshoot_near_the_time_optimal_time(goal, limit):
    """From rest, a fixed goal: the command moves monotonically, never passes it, settles on it,
    and takes at most one period more than bang-bang would (2 sqrt(|goal| / limit)) plus 3."""
    lim = AccelerationLimiter(limit, DT, LOWER, UPPER)
    lim.reset(np.zeros(2))
    target = np.array([goal, 0.0])
    prev, steps = 0.0, 0
    while abs(lim.q[0] - goal) > 1e-9 and steps < 10_000:
        q = lim.step(target)
        assert (q[0] - prev) * np.sign(goal) >= -1e-12  # monotone
        assert (goal - q[0]) * np.sign(goal) >= -1e-9  # never past the goal
        prev, steps = q[0], steps + 1
    assert steps * DT <= 2.0 * np.sqrt(abs(goal) / limit) + 4 * DT
    assert lim.q[1] == 0.0


def test_bad_limits_are_refused():
    with pytest.raises(ValueError, match="must be > 0"):
        AccelerationLimiter(0.0, DT, LOWER, UPPER)
