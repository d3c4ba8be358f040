"""Tracking metrics with the paper's definitions (facts §5).

* position error: mean over the episode of ``|p_tcp - p_target(t)|`` [m];
* orientation error: mean geodesic angle ``arccos((tr(R_tcp R_target^T) - 1) / 2)`` [rad];
* survival: the episode ended by its time limit, not by a forbidden contact or a fall.

Samples are taken at every controller step once a target exists.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from core import geometry as geo


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval ``(low, high)`` of a success rate: ``successes`` of ``n`` trials,
    ``z`` standard normal quantile (1.96: 95 %). Unlike ``p +- z sqrt(p (1 - p) / n)`` it stays
    inside [0, 1] and is not empty at 0 or ``n`` successes; ``(nan, nan)`` for ``n = 0``."""
    if n < 0 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n, got {successes} of {n}")
    if n == 0:
        return float("nan"), float("nan")
    p = successes / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * np.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    low = 0.0 if successes == 0 else max(0.0, centre - half)  # exact at the ends, not round-off away
    high = 1.0 if successes == n else min(1.0, centre + half)
    return float(low), float(high)


def _nanmean(values: list[float]) -> float:
    """Mean ignoring NaN; NaN (without a warning) when nothing is left."""
    a = np.asarray(values, dtype=np.float64)
    a = a[~np.isnan(a)]
    return float(a.mean()) if a.size else float("nan")


@dataclass
class TrackingMetrics:
    """Accumulates per-step tracking errors: position [m], orientation [rad].

    Running sums only (constant memory over arbitrarily long runs); ``count`` steps so far,
    ``max_position_error`` [m] the worst step.
    """

    count: int = 0
    sum_position_error: float = 0.0
    sum_orientation_error: float = 0.0
    max_position_error: float = 0.0

    def add(self, T_task_tcp: np.ndarray, T_task_target: np.ndarray) -> tuple[float, float]:
        """Record one step; ``(4, 4)`` task-frame poses of the TCP and its target.

        Returns ``(|p_tcp - p_target| [m], arccos((tr(R_tcp R_target^T) - 1) / 2) [rad])``.
        """
        dp = float(np.linalg.norm(T_task_tcp[:3, 3] - T_task_target[:3, 3]))
        da = float(geo.geodesic_angle(T_task_tcp[:3, :3], T_task_target[:3, :3]))
        self.count += 1
        self.sum_position_error += dp
        self.sum_orientation_error += da
        self.max_position_error = max(self.max_position_error, dp)
        return dp, da

    @property
    def mean_position_error(self) -> float:
        return self.sum_position_error / self.count if self.count else float("nan")

    @property
    def mean_orientation_error(self) -> float:
        return self.sum_orientation_error / self.count if self.count else float("nan")


@dataclass
class EpisodeResult:
    """What one episode produced. Errors in m and rad; ``events`` are (t, kind, reason)."""

    seed: int
    success: bool
    survived: bool
    duration_s: float
    position_error: float
    orientation_error: float
    wall_time_s: float
    log_path: str | None = None
    events: list[tuple[float, str, str]] = field(default_factory=list)
    #: why it ended: "time_limit", "success" (``end_on_success``), or an early failure's reason
    termination: str = "time_limit"
    #: the task's unmet success conditions at the end of an episode that ran its time (empty:
    #: success, or the episode ended early: ``termination`` says why)
    unmet: list[str] = field(default_factory=list)
    #: when the task's success had first held ``success_hold_s`` [s], or the end of an episode
    #: that ends in success before it held that long (None: neither); a success reached and
    #: then undone (the cup picked up again) is not a ``success``
    success_reached_s: float | None = None

    def outcome_fields(self) -> dict[str, object]:
        """Every field but the host's (``wall_time_s``) and where the log went (``log_path``):
        what two runs of the same seed must agree on, wherever and however they ran."""
        fields = asdict(self)
        del fields["wall_time_s"], fields["log_path"]
        return fields


@dataclass
class RunSummary:
    """Aggregate over episodes; the error means skip episodes without a value (NaN)."""

    results: list[EpisodeResult]

    @property
    def success_rate(self) -> float:
        return float(np.mean([r.success for r in self.results])) if self.results else float("nan")

    @property
    def reached_rate(self) -> float:
        """Share of episodes whose success was reached at some time (what stopping each episode
        there, ``end_on_success``, would have scored); never below :attr:`success_rate`."""
        return float(np.mean([r.success_reached_s is not None for r in self.results])) if self.results else float("nan")

    @property
    def success_interval(self) -> tuple[float, float]:
        """95 % Wilson interval of the success rate (:func:`wilson_interval`)."""
        return wilson_interval(sum(r.success for r in self.results), len(self.results))

    @property
    def survival_rate(self) -> float:
        return float(np.mean([r.survived for r in self.results])) if self.results else float("nan")

    @property
    def position_error(self) -> float:
        return _nanmean([r.position_error for r in self.results])

    def failure_reasons(self) -> dict[str, int]:
        """How many failed episodes each reason applies to, most frequent first: the early
        termination, or each success condition still unmet at the end (an episode can count
        under several)."""
        counts: dict[str, int] = {}
        for r in self.results:
            if not r.success:
                for reason in r.unmet if r.survived else [r.termination]:
                    counts[reason] = counts.get(reason, 0) + 1
        return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))

    def policy_faults(self) -> dict[str, int]:
        """How many episodes each ``policy_fault`` reason (a policy that raised or returned a
        malformed trajectory, see :class:`~core.runtime.episode.Episode`) occurred in, most
        frequent first. The episode held instead of crashing, so without this count a broken
        policy only shows as failed episodes."""
        counts: dict[str, int] = {}
        for r in self.results:
            for reason in dict.fromkeys(reason for _, kind, reason in r.events if kind == "policy_fault"):
                counts[reason] = counts.get(reason, 0) + 1
        return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))

    @property
    def policy_fault_episodes(self) -> int:
        """Episodes with at least one ``policy_fault`` event."""
        return sum(any(kind == "policy_fault" for _, kind, _ in r.events) for r in self.results)

    @property
    def orientation_error(self) -> float:
        return _nanmean([r.orientation_error for r in self.results])
