"""Mapping phone timestamps onto the host clock.

``offset = median over the last N of (receive time - phone time)`` (N = 15 in the reference
app's server). The median ignores single late packets; it includes the typical transport
delay, which the caller subtracts as a known latency. A sample far from the median is a
clock jump (phone or host clock stepped) and is refused; a packet whose phone time does not
increase is out of order and is refused. After ``resync_after`` consecutive refusals the filter
forgets its history and re-learns from the next packet (a clock that really stepped).
"""

from __future__ import annotations

import statistics
from collections import deque


class ClockOffset:
    """The median offset filter. Not thread-safe; one owner (the receiving thread)."""

    def __init__(self, window: int = 15, jump_s: float = 0.5, resync_after: int = 10) -> None:
        self._offsets: deque[float] = deque(maxlen=window)
        self._jump_s = jump_s
        self._resync_after = resync_after
        self._last_phone_time: float | None = None
        self._refused_in_a_row = 0
        self.resyncs = 0  #: how many times the filter re-learnt the clock

    @property
    def offset(self) -> float | None:
        """The current median offset [s] (host minus phone), None before the first packet."""
        return statistics.median(self._offsets) if self._offsets else None

    def update(self, phone_time: float, receive_time: float) -> tuple[float | None, str]:
        """Feed one packet; returns ``(host-clock time of phone_time, "")`` or ``(None, reason)``.

        ``reason`` is ``out_of_order`` or ``clock_jump``.
        """
        reason = ""
        sample = receive_time - phone_time
        if self._last_phone_time is not None and phone_time <= self._last_phone_time:
            reason = "out_of_order"
        elif self._offsets and abs(sample - statistics.median(self._offsets)) > self._jump_s:
            reason = "clock_jump"
        if reason:
            self._refused_in_a_row += 1
            if self._refused_in_a_row < self._resync_after:
                return None, reason
            self.reset()  # the clock really stepped: start over with this packet
            self.resyncs += 1
        self._refused_in_a_row = 0
        self._last_phone_time = phone_time
        self._offsets.append(sample)
        return phone_time + statistics.median(self._offsets), ""

    def reset(self) -> None:
        """Forget every sample (keeps the resync count)."""
        self._offsets.clear()
        self._last_phone_time = None
        self._refused_in_a_row = 0
