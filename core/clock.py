"""The one clock of a run: integer physics ticks, and schedules for the slower streams.

Simulation and deployment share it: in simulation ``SimClock.advance`` moves time by one
physics step (facts: 5 ms); nothing reads wall time. Streams at other rates (the policy at
1-12 Hz, the controller at 50 Hz) use :class:`Schedule`, which fires on the first tick at or
after each due time, so rates that do not divide the physics rate (12 Hz) keep their mean
rate without drift.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from core.errors import ConfigError

_TOL = 1e-9


@dataclass
class SimClock:
    """Simulated time ``now = ticks * dt`` [s]; ``dt`` is the physics step [s] (facts: 0.005)."""

    dt: float = 0.005
    ticks: int = 0

    def __post_init__(self) -> None:
        if not self.dt > 0:
            raise ConfigError(f"a clock needs a positive step dt in s, got {self.dt}; set dt > 0")

    @property
    def now(self) -> float:
        return self.ticks * self.dt

    def advance(self) -> float:
        self.ticks += 1
        return self.now

    def reset(self) -> None:
        self.ticks = 0


@dataclass
class Schedule:
    """Fires at ``rate_hz`` on a clock: ``due(now)`` is True once per period."""

    rate_hz: float
    next_due: float = 0.0
    count: int = field(default=0)

    def __post_init__(self) -> None:
        if not self.rate_hz > 0:
            raise ConfigError(f"a schedule needs a positive rate in Hz, got {self.rate_hz}; set rate_hz > 0")
        self.period = 1.0 / self.rate_hz

    def reset(self, start: float = 0.0) -> None:
        self.next_due = start
        self.count = 0

    def due(self, now: float) -> bool:
        """True (and counted) when ``now`` [s] is at or past the next due time.

        Due times advance by exactly one period, so the mean rate is kept; when the caller fell
        behind by more than a period, the missed firings are skipped (one firing, then the
        next one a full period after ``now``), never replayed in a burst.
        """
        if now + _TOL >= self.next_due:
            self.count += 1
            self.next_due = self.next_due + self.period
            if self.next_due <= now:  # fell behind by more than a period: skip, never burst
                self.next_due = now + self.period
            return True
        return False
