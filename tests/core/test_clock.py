"""core.clock: integer physics ticks and the schedules of the slower streams (facts §2)."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from core.clock import Schedule, SimClock
from core.errors import ConfigError

PHYSICS_HZ = 200  # facts §2: physics at 200 Hz, dt 0.005 s


def fire_ticks(rate_hz: float, seconds: float, clock: SimClock | None = None) -> list[int]:
    """Ticks at which a ``rate_hz`` schedule fires while a 200 Hz clock runs ``seconds``."""
    clock = clock or SimClock(dt=1.0 / PHYSICS_HZ)
    schedule = Schedule(rate_hz)
    ticks = []
    for _ in range(int(round(seconds * PHYSICS_HZ))):
        if schedule.due(clock.now):
            ticks.append(clock.ticks)
        clock.advance()
    assert schedule.count == len(ticks)
    return ticks


def test_sim_clock_counts_ticks():
    clock = SimClock()
    assert clock.dt == 0.005 and clock.now == 0.0
    assert clock.advance() == 0.005
    for _ in range(199):
        clock.advance()
    assert clock.ticks == 200 and clock.now == 1.0  # ticks * dt, no accumulated sum
    clock.reset()
    assert clock.ticks == 0 and clock.now == 0.0


def test_sim_clock_time_is_exact_after_an_hour():
    clock = SimClock(ticks=720_000)
    assert clock.now == 3600.0


@pytest.mark.parametrize("dt", [0.0, -0.005])
def test_sim_clock_refuses_non_positive_steps(dt):
    with pytest.raises(ConfigError, match="positive step"):
        SimClock(dt=dt)


@pytest.mark.parametrize("rate", [0.0, -12.0, float("nan")])
def test_schedule_refuses_non_positive_rates(rate):
    with pytest.raises(ConfigError, match="positive rate"):
        Schedule(rate)
    with pytest.raises(ValueError):  # ConfigError is a ValueError
        Schedule(rate)


def test_12_hz_on_200_hz_keeps_its_mean_rate_without_drift():
    ticks = fire_ticks(12.0, 10.0)
    assert len(ticks) == 120  # due at k / 12 s for k = 0..119 within [0, 10) s
    # firing k lands on the first tick at or after its due time k / 12 s: no drift at all
    expected = [math.ceil(Fraction(PHYSICS_HZ * k, 12)) for k in range(120)]
    assert ticks == expected
    per_second = np.bincount(np.array(ticks) // PHYSICS_HZ, minlength=10)
    np.testing.assert_array_equal(per_second, np.full(10, 12))
    assert set(np.diff(ticks).tolist()) == {16, 17}  # 200 / 12 = 16.67 ticks
    assert abs(len(ticks) / 10.0 - 12.0) < 1e-12


def test_12_hz_stays_on_schedule_over_an_hour():
    ticks = fire_ticks(12.0, 3600.0)
    assert len(ticks) == 43_200
    assert ticks[-1] == math.ceil(Fraction(PHYSICS_HZ * 43_199, 12))


def test_50_hz_fires_exactly_every_4_ticks():
    ticks = fire_ticks(50.0, 10.0)
    assert ticks == list(range(0, 2000, 4))
    ticks = fire_ticks(50.0, 600.0)  # ten minutes: round-off of the due times never slips a tick
    assert ticks == list(range(0, 120_000, 4))


@pytest.mark.parametrize(("rate", "every"), [(200.0, 1), (100.0, 2), (40.0, 5), (1.0, 200)])
def test_divisor_rates_fire_on_a_fixed_tick_pattern(rate, every):
    assert fire_ticks(rate, 5.0) == list(range(0, 1000, every))


def test_rate_above_the_clock_fires_once_per_tick_at_most():
    ticks = fire_ticks(1000.0, 1.0)
    assert ticks == list(range(200))


def test_never_bursts_after_falling_behind():
    """The caller stalls for 1 s (12 periods at 12 Hz): one firing on return, then the normal rate."""
    clock = SimClock()
    schedule = Schedule(12.0)
    fired = []
    for _ in range(2000):
        stalled = 200 <= clock.ticks < 400  # ticks 200..399 are never offered to the schedule
        if not stalled and schedule.due(clock.now):
            fired.append(clock.ticks)
        clock.advance()
    after = [t for t in fired if t >= 400]
    assert after[0] == 400  # caught up once
    gaps = np.diff(after)
    assert gaps.min() >= 16  # never two firings closer than a period (16.67 ticks) rounds to
    assert abs(gaps.mean() - PHYSICS_HZ / 12.0) < 0.1
    assert len([t for t in fired if 400 <= t < 600]) == 12  # the missed 12 are not replayed


def test_stall_shorter_than_a_period_keeps_the_grid():
    """Late by less than one period: fire late once, then back on the k / 12 s grid."""
    schedule = Schedule(12.0)
    assert schedule.due(0.0)
    assert schedule.due(0.1)  # due at 0.0833 s, offered only at 0.1 s
    assert not schedule.due(0.165)
    assert schedule.due(2 / 12)  # the next grid point, 0.1667 s
    assert schedule.count == 3


def test_reset_restarts_the_schedule():
    schedule = Schedule(10.0)
    assert schedule.due(0.0) and not schedule.due(0.05)
    schedule.reset(start=1.0)
    assert schedule.count == 0
    assert not schedule.due(0.999)
    assert schedule.due(1.0) and not schedule.due(1.05) and schedule.due(1.1)
