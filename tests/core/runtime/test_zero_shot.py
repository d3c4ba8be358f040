"""``mobilize zero-shot``: one config on several bodies, one table row each, and why episodes failed."""

from __future__ import annotations

import csv
from pathlib import Path

from rich.console import Console

from core.cli import main
from core.runtime.zero_shot import failure_lines, table


def test_failure_lines_name_each_bodys_reasons():
    rows = [
        {"embodiment": "ur5e", "status": "ran", "failure_reasons": {"handle not to the left": 3, "cup moving": 1}},
        {"embodiment": "umi_gripper", "status": "ran", "failure_reasons": {}},
        {"embodiment": "go2_arx5", "status": "refused", "reason": "no arm"},
    ]
    assert failure_lines(rows) == ["ur5e failures: handle not to the left 3, cup moving 1"]


def test_policy_faults_are_a_column_and_a_line():
    """A policy that raises makes the robot hold; the table and the lines say how often."""
    rows = [
        {"embodiment": "ur5e", "status": "ran", "controller": "ik", "episodes": 4, "success_rate": 0.0,
         "survival_rate": 1.0, "position_error_cm": 0.5, "orientation_error_deg": 1.0, "failure_reasons": {},
         "policy_fault_episodes": 3, "policy_faults": {"policy raised RuntimeError: shape": 3}},
        {"embodiment": "go2_arx5", "status": "refused", "reason": "no arm"},
    ]  # fmt: skip
    assert failure_lines(rows) == ["ur5e policy faults in 3 of 4 episodes: policy raised RuntimeError: shape x3"]
    console = Console(width=200, record=True)
    console.print(table(rows, "t"))
    text = console.export_text()
    assert "policy faults" in text
    (ur5e_line,) = [line for line in text.splitlines() if "ur5e" in line]
    assert ur5e_line.rstrip(" │|").split()[-1] == "3"
    assert "reached %" in text and ur5e_line.replace("│", " ").split()[4] == "-"  # a row without the rate


def test_the_reached_rate_is_a_column_after_the_interval():
    row = {"embodiment": "ur5e", "status": "ran", "controller": "ik", "episodes": 4, "success_rate": 0.25,
           "success_ci_low": 0.05, "success_ci_high": 0.7, "reached_rate": 0.5, "survival_rate": 1.0,
           "position_error_cm": 0.5, "orientation_error_deg": 1.0}  # fmt: skip
    console = Console(width=200, record=True)
    console.print(table([row], "t"))
    (line,) = [line for line in console.export_text().splitlines() if "ur5e" in line]
    assert line.replace("│", " ").split()[3:7] == ["25.0", "5-70", "50.0", "100.0"]


def test_zero_shot_prints_the_reasons_and_writes_them_to_the_csv(tmp_path, capsys):
    config = tmp_path / "cup_short.toml"
    text = Path("configs/cup_umi_gripper.toml").read_text().replace("seed = 0", "seed = 0\nepisode_length_s = 0.5")
    config.write_text(text)
    out_csv = tmp_path / "table.csv"
    argv = ["zero-shot", str(config), "--embodiments", "umi_gripper", "--episodes", "1", "--output", str(tmp_path),
            "--csv", str(out_csv), "--seed", "3"]  # fmt: skip
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "umi_gripper 1/1 seed 3: " in printed  # --seed replaced the config's seed 0
    assert "umi_gripper failures: " in printed and "cup not centred on the saucer 1" in printed
    (row,) = csv.DictReader(out_csv.open())
    assert row["embodiment"] == "umi_gripper" and float(row["success_rate"]) == 0.0
    # 0 of 1: the 95 % Wilson interval is 0-79 %
    assert float(row["success_ci_low"]) == 0.0 and round(float(row["success_ci_high"]), 3) == 0.793
    assert float(row["reached_rate"]) == 0.0
    assert "0-79" in printed
    assert row["policy_fault_episodes"] == "0" and row["policy_faults"] == ""
    assert "policy faults in" not in printed
    assert "cup not centred on the saucer: 1" in row["failure_reasons"]


def test_the_bodies_that_run_through_a_tcp_response_say_so(tmp_path, capsys):
    config = tmp_path / "cup_response.toml"
    text = Path("configs/cup_umi_gripper.toml").read_text().replace(
        "seed = 0", 'seed = 0\nepisode_length_s = 0.5\ntcp_response_of = "umi_gripper"')
    config.write_text(text)
    out_csv = tmp_path / "table.csv"
    argv = ["zero-shot", str(config), "--embodiments", "umi_gripper,ur5e", "--episodes", "1", "--output",
            str(tmp_path), "--csv", str(out_csv)]  # fmt: skip
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "umi_gripper (pose_servo): 1 episodes" in printed  # the named body itself runs unchanged
    assert "ur5e (ik, the TCP response of umi_gripper): 1 episodes" in printed
    rows = {row["embodiment"]: row for row in csv.DictReader(out_csv.open())}
    assert rows["umi_gripper"]["tcp_response_of"] == "" and rows["ur5e"]["tcp_response_of"] == "umi_gripper"
