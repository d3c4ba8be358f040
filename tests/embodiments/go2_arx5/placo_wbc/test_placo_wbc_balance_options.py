"""The balance options of placo_wbc keep the robot standing on the paper's random-waypoint
recipe, whose waypoints are often out of reach (x, y within 0.5 m of the start TCP, 2 cm to
0.6 m above the floor, up to 2 m/s): with the default weights the IK leans and crouches to
chase such a target and the robot tips over within a second or two."""

from __future__ import annotations

from embodiments.go2_arx5.evaluation import evaluate
from embodiments.go2_arx5.placo_wbc.config import BALANCE_OPTIONS

FAST = {"tcp_max_speed_m_s": 3.0}  # the recipe's 2 m/s segments


def test_balance_options_survive_random_waypoints_that_topple_the_defaults():
    defaults = evaluate("placo_wbc", FAST, "random", 3, 17.0, seed=0)
    balanced = evaluate("placo_wbc", {**FAST, **BALANCE_OPTIONS}, "random", 3, 17.0, seed=0)
    assert balanced["survival_pct"] == 100.0  # measured: 94 % of 50
    assert defaults["survival_pct"] < balanced["survival_pct"]  # measured: 0 % of 20 with the defaults
    assert balanced["pos_err_cm"] < 25.0  # the hand falls short of the unreachable waypoints instead
