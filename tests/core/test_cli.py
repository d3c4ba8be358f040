"""The mobilize CLI: help everywhere, listing, checks, runs, and clean errors."""

from __future__ import annotations

import pytest

from core.cli import main


@pytest.mark.parametrize("argv", [["--help"], ["plugins", "--help"], ["plugins", "list", "--help"],
                                  ["plugins", "check", "--help"], ["run", "--help"]])
def test_help_on_every_command(argv, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 0
    assert "usage: mobilize" in capsys.readouterr().out


def test_plugins_list_shows_every_kind(capsys):
    assert main(["plugins", "list"]) == 0
    out = capsys.readouterr().out
    for name in ("umi_gripper", "pose_servo", "sim", "replay", "reach"):
        assert name in out


def test_plugins_check_selects_checks(capsys):
    assert main(["plugins", "check", "umi_gripper", "-k", "camera"]) == 0
    out = capsys.readouterr().out
    assert "check_camera_to_tcp_transform" in out and "check_holds_default_pose" not in out


def test_unknown_plugin_is_a_clean_error(capsys):
    assert main(["plugins", "check", "nonexistent"]) == 2
    err = capsys.readouterr().err
    assert "no plugin named 'nonexistent'" in err and "umi_gripper" in err


def test_run_prints_a_summary_and_writes_logs(tmp_path, capsys):
    assert main(["run", "configs/reach_umi_gripper.toml", "--episodes", "1", "--output", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "reach on umi_gripper" in out and "100.0" in out
    assert "  umi_gripper 1/1 seed 0: success, " in out  # a line per episode when the output is not a terminal
    assert (tmp_path / "episode_000.mcap").stat().st_size > 10_000


def test_run_seed_overrides_the_configs_first_seed(tmp_path, capsys):
    assert main(["run", "configs/reach_umi_gripper.toml", "--episodes", "1", "--seed", "7", "--output", str(tmp_path)]) == 0
    assert "  umi_gripper 1/1 seed 7: success, " in capsys.readouterr().out


def test_the_run_summary_counts_episodes_with_policy_faults():
    from rich.console import Console

    from core.cli import summary_table
    from core.runtime.metrics import EpisodeResult, RunSummary

    def episode(events):
        return EpisodeResult(0, False, True, 1.0, 0.01, 0.01, 0.5, events=events)

    faulted = [(0.2, "policy_fault", "policy raised ValueError: x"), (0.4, "policy_fault", "policy raised ValueError: x")]
    summary = RunSummary([episode(faulted), episode([]), episode(faulted)])
    console = Console(width=200, record=True)
    console.print(summary_table(summary, "ur5e", "cup"))
    text = console.export_text()
    assert "policy faults" in text
    (row,) = [line for line in text.splitlines() if line.lstrip("│| ").startswith("3 ")]
    assert row.rstrip(" │|").split()[-1] == "2"


def test_run_with_a_bad_config_is_a_clean_error(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[embodiment]\nname = "umi_gripper"\n[policy]\nname = "replay"\n[task]\nname = "reach"\n')
    assert main(["run", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "replay" in err and "path" in err and "Field required" in err


def test_run_records_a_video(tmp_path):
    import cv2

    config = tmp_path / "short.toml"
    config.write_text(open("configs/reach_umi_gripper.toml").read().replace("[run]", "[run]\nepisode_length_s = 2.0"))
    video = tmp_path / "ep.mp4"
    assert main(["run", str(config), "--episodes", "1", "--output", str(tmp_path), "--video", str(video)]) == 0
    cap = cv2.VideoCapture(str(video))
    frames = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    assert frames == pytest.approx(2.0 * 30, abs=2)
    ok, frame = cap.read()
    assert ok and frame.std() > 5.0  # a rendered scene, not a blank frame


def test_output_to_a_file_or_pipe_is_flushed_at_every_line():
    """Progress lines of long commands (training, collection) reach a redirected log as printed."""
    import io

    from core.cli import line_buffer

    raw = io.BytesIO()
    stream = io.TextIOWrapper(raw, encoding="utf-8", line_buffering=False)
    stream.write("before\n")
    assert raw.getvalue() == b"", "block-buffered: nothing reaches the file yet"
    line_buffer(stream)
    stream.write("step 1\n")
    assert raw.getvalue() == b"before\nstep 1\n"
    captured = io.StringIO()  # a stream that cannot be reconfigured is left as it is
    line_buffer(captured)
    captured.write("x\n")
    assert captured.getvalue() == "x\n"


@pytest.mark.parametrize("argv", [["plugins", "list"], ["policy", "info", "policies/umi_diffusion/assets/tiny_random.ckpt"]])
def test_a_reader_that_stops_early_is_not_a_traceback(argv):
    """``mobilize ... | head -1``: the pipe closes before the output is written (rich's console
    prints the first, plain ``print`` the second)."""
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "core.cli", *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader is gone before the first line
    _, err = proc.communicate(timeout=120)
    assert b"Traceback" not in err and b"Exception ignored" not in err, err.decode()
    assert proc.returncode == 1
