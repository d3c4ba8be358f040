"""Episode metrics of the whole-body controller (facts section 5, paper table 1).

Per episode: ``pos_err_cm`` mean of ``|p_tcp - p_target(t)|``; ``orn_err_deg`` mean geodesic
angle; ``survived`` whether it ended by the time limit (not a forbidden contact); power.

**Quirk** (kept literal to compare with the paper): ``power_kw`` is the mean over the episode of
``sum_j |tau_j| * k_j * 30 V`` with ``k`` 0.63895 for the legs, 1.4 for arm joints 1-3 and 0.424
for 4-6 -- a current-times-voltage estimate that multiplies by ``k``. ``mech_power_kw`` beside
it is the physically meaningful mean of ``sum_j |tau_j qd_j|``.
"""

from __future__ import annotations

import numpy as np

SUPPLY_V = 30.0
LEG_K, ARM_K_123, ARM_K_456 = 0.63895, 1.4, 0.424


def power_coefficients(joint_names: tuple[str, ...]) -> np.ndarray:
    """``k`` per joint (see the module docstring)."""
    k = []
    for name in joint_names:
        if name.startswith("joint"):
            k.append(ARM_K_123 if int(name[5:]) <= 3 else ARM_K_456)
        else:
            k.append(LEG_K)
    return np.array(k)


class EpisodeMetrics:
    """Running per-robot sums; :meth:`finish` closes episodes and keeps their records."""

    def __init__(self, num_envs: int, joint_names: tuple[str, ...]) -> None:
        self.k = power_coefficients(joint_names) * SUPPLY_V
        self.sums = np.zeros((num_envs, 4))  # pos err, orn err, literal power, mechanical power
        self.steps = np.zeros(num_envs, dtype=np.int64)
        self.records: list[dict[str, float]] = []  #: every finished episode, in order (``env``: robot index)

    def add(self, pos_err: np.ndarray, orn_err: np.ndarray, tau_abs: np.ndarray, mech_power: np.ndarray,
            mask: np.ndarray) -> None:  # fmt: skip
        """One policy step: errors (m, rad), mean |tau| (N, n) [N m] and mechanical power [W]."""
        values = np.stack([pos_err, orn_err, tau_abs @ self.k, mech_power], axis=1)
        self.sums += np.where(mask[:, None], values, 0.0)
        self.steps += mask

    def finish(self, ids: np.ndarray, survived: np.ndarray) -> dict[str, float]:
        """Close the episodes of ``ids``; returns the means over them."""
        steps = np.maximum(self.steps[ids], 1)[:, None]
        means = self.sums[ids] / steps
        recs = [
            {"env": float(i), "pos_err_cm": 100.0 * m[0], "orn_err_deg": float(np.degrees(m[1])), "power_kw": m[2] / 1e3,
             "mech_power_kw": m[3] / 1e3, "survived": float(s), "length_steps": float(n)}
            for i, m, s, n in zip(ids, means, survived, self.steps[ids])
        ]  # fmt: skip
        self.records.extend(recs)
        self.sums[ids] = 0.0
        self.steps[ids] = 0
        return {key: float(np.mean([r[key] for r in recs])) for key in recs[0] if key not in ("env", "length_steps")}
