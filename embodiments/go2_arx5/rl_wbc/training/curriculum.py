"""Sigma curriculum of the pose reward (facts section 5).

An exponential moving average of the mean position error [m] and orientation error [rad] over
all robots, updated every policy step (``ema <- (1 - rate) ema + rate mean``), selects
``sigma = sigmas[i]`` for the largest ``i`` whose threshold is above the EMA: with the facts'
thresholds ``100, 1.0, 0.8, 0.5, 0.4, 0.2, 0.1`` m, an EMA of 0.3 m gives ``sigma_p = 0.05``
m^2. The EMAs start at configured errors (1 m, 1 rad), so training begins with the broad sigmas
and steps down as the error falls. The selection is a function of the EMA (it follows the
error back up if the policy gets worse); with ``enabled = False`` the first sigmas stay.
"""

from __future__ import annotations

import numpy as np

from embodiments.go2_arx5.rl_wbc.training.config import CurriculumConfig


def select_sigma(ema: float, sigmas: tuple[float, ...], thresholds: tuple[float, ...]) -> float:
    """``sigmas[i]`` for the largest ``i`` with ``ema < thresholds[i]`` (``sigmas[0]`` if none)."""
    below = [i for i, t in enumerate(thresholds) if ema < t]
    return float(sigmas[max(below)]) if below else float(sigmas[0])


class SigmaCurriculum:
    """See the module docstring."""

    def __init__(self, cfg: CurriculumConfig) -> None:
        self.cfg = cfg
        self.pos_ema: float = cfg.initial_pos_error_m
        self.orn_ema: float = cfg.initial_orn_error_rad

    def update(self, pos_err: np.ndarray, orn_err: np.ndarray) -> None:
        """Fold this step's errors (``(N,)`` m, rad) into the EMAs."""
        mp, mo = float(np.mean(pos_err)), float(np.mean(orn_err))
        a = self.cfg.ema_rate
        self.pos_ema = (1.0 - a) * self.pos_ema + a * mp
        self.orn_ema = (1.0 - a) * self.orn_ema + a * mo

    @property
    def sigma_p(self) -> float:
        c = self.cfg
        if not c.enabled:
            return float(c.pos_sigmas_m2[0])
        return select_sigma(self.pos_ema, c.pos_sigmas_m2, c.pos_thresholds_m)

    @property
    def sigma_o(self) -> float:
        c = self.cfg
        if not c.enabled:
            return float(c.orn_sigmas_rad[0])
        return select_sigma(self.orn_ema, c.orn_sigmas_rad, c.orn_thresholds_rad)

    def state_dict(self) -> dict[str, float]:
        """For checkpoints (plain floats)."""
        return {"pos_ema": self.pos_ema, "orn_ema": self.orn_ema}

    def load_state_dict(self, state: dict[str, float]) -> None:
        self.pos_ema, self.orn_ema = float(state["pos_ema"]), float(state["orn_ema"])
