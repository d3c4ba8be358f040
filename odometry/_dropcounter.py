"""Counting and rate-limited logging of dropped packets, shared by the network odometry sources.

A hardware source must never crash or block on bad input from the network: it drops the
packet, counts it by reason and logs it, at most once per ``interval_s`` per reason (with
the number suppressed since the last line), so a flood of garbage cannot flood the log.
The rate limit uses the host's monotonic clock: logging is about people, not the run.
"""

from __future__ import annotations

import logging
import threading
import time


class DropCounter:
    """Thread-safe counters by reason, with rate-limited warnings for drops."""

    def __init__(self, logger: logging.Logger, interval_s: float = 1.0) -> None:
        self._logger = logger
        self._interval_s = interval_s
        self._lock = threading.Lock()
        self._counts: dict[str, int] = {}
        self._last_log: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def count(self, reason: str, n: int = 1) -> None:
        """Count an event that is not a drop (accepted packets, connections)."""
        with self._lock:
            self._counts[reason] = self._counts.get(reason, 0) + n

    def drop(self, reason: str, detail: str) -> None:
        """Count a dropped packet and log it unless one was logged for ``reason`` recently."""
        now = time.monotonic()
        with self._lock:
            self._counts[reason] = self._counts.get(reason, 0) + 1
            last = self._last_log.get(reason)
            if last is not None and now - last < self._interval_s:
                self._suppressed[reason] = self._suppressed.get(reason, 0) + 1
                return
            suppressed = self._suppressed.pop(reason, 0)
            self._last_log[reason] = now
        more = f" ({suppressed} more since the last message)" if suppressed else ""
        self._logger.warning("dropped packet [%s]: %s%s", reason, detail, more)

    def snapshot(self) -> dict[str, int]:
        """A copy of the counters."""
        with self._lock:
            return dict(self._counts)

    def clear(self) -> None:
        with self._lock:
            self._counts.clear()
            self._last_log.clear()
            self._suppressed.clear()
