"""The demonstration pipeline end to end: collect -> train-policy -> run the checkpoint."""

from __future__ import annotations

import re

import numpy as np
import zarr

from core.cli import main


def test_collect_train_and_run(tmp_path, capsys):
    config = tmp_path / "demo.toml"
    config.write_text(open("configs/reach_umi_gripper.toml").read().replace("[run]", "[run]\nepisode_length_s = 1.0"))
    data = tmp_path / "demos.zarr"
    # 1 s of the 8 s square: the reach goal is not due, so the episodes fail and are kept on request
    assert main(["collect", str(config), str(data), "--episodes", "2", "--fps", "20", "--image-size", "32",
                 "--keep-failures"]) == 0  # fmt: skip
    root = zarr.open(str(data), mode="r")
    assert list(root["meta/episode_ends"][:]) == [21, 42]  # frames at 0, 0.05, ..., 1.0 s
    assert root["data/camera0_rgb"].shape == (42, 32, 32, 3)
    assert root["data/camera0_rgb"][:].std() > 1.0  # real renders
    np.testing.assert_allclose(root["data/robot0_gripper_width"][0], [0.08], atol=0.01)
    assert root["data/commanded_eef_pos"].shape == (42, 3)  # the expert's commands, by default

    ckpt = tmp_path / "policy.ckpt"
    assert main(["train-policy", str(data), str(ckpt), "--steps", "2", "--batch-size", "4"]) == 0
    assert ckpt.stat().st_size > 10_000

    run = tmp_path / "run.toml"
    run.write_text(
        "[run]\nepisode_length_s = 0.5\n"
        '[embodiment]\nname = "umi_gripper"\n'
        f'[policy]\nname = "umi_diffusion"\noptions = {{ checkpoint = "{ckpt}", num_inference_steps = 2 }}\n'
        '[task]\nname = "reach"\noptions = { targets = "tasks/reach/assets/reach_square.npz" }\n'
        "[safety]\nstart_gate = false\n"
    )
    assert main(["run", str(run), "--output", str(tmp_path / "out")]) == 0
    assert (tmp_path / "out" / "episode_000.mcap").is_file()

    # DAgger: the trained policy drives, the expert's commands are recorded beside its states
    dagger = tmp_path / "dagger.zarr"
    capsys.readouterr()
    assert main(["collect", str(config), str(dagger), "--episodes", "2", "--fps", "20", "--image-size", "32",
                 "--learner", str(run)]) == 0  # fmt: skip
    lines = capsys.readouterr().out.splitlines()
    root = zarr.open(str(dagger), mode="r")
    assert root["data/commanded_eef_pos"].shape == (42, 3)
    # the round's summary adds up its episodes: 2 x 5 predictions (5 Hz for 1 s), and the shares
    # and successes of the episode lines (the takeover itself: test_umi_expert_commands.py)
    shares = [int(re.search(r"expert drove (\d+)%", line).group(1)) for line in lines[:2]]
    summary = re.fullmatch(r"DAgger round: the expert drove ([\d.]+)% of 10 predictions; (\d) of 2 episodes "
                           r"succeeded with its help", lines[-1])  # fmt: skip
    assert summary is not None, lines[-1]
    assert abs(float(summary.group(1)) - sum(shares) / 2) <= 0.5
    assert int(summary.group(2)) == sum(": success," in line for line in lines[:2])


def test_collect_records_the_tasks_object_poses(tmp_path):
    """The task's privileged poses are stored beside UMI's arrays, in the task frame, and read back."""
    from policies.umi_diffusion.dataset import open_dataset

    config = tmp_path / "cup.toml"
    config.write_text(open("configs/cup_umi_gripper.toml").read().replace("[run]", "[run]\nepisode_length_s = 0.2"))
    data = tmp_path / "cup.zarr"
    assert main(["collect", str(config), str(data), "--episodes", "1", "--fps", "20", "--image-size", "32",
                 "--keep-failures"]) == 0  # fmt: skip
    root = zarr.open(str(data), mode="r")
    assert root["data/object_cup_pose_pos"].shape == (5, 3)
    assert root["data/object_saucer_pose_rot_axis_angle"].shape == (5, 3)
    ds = open_dataset(data)
    assert sorted(ds.object_poses) == ["cup_pose", "saucer_pose"]
    cup = ds.object_poses["cup_pose"]
    # at rest on the table top (task frame z = 0), upright, inside the placement disc, not moving yet
    np.testing.assert_allclose(cup[:, 2, 3], 0.0, atol=2e-3)
    np.testing.assert_allclose(cup[:, 2, 2], 1.0, atol=1e-3)
    assert np.all(np.linalg.norm(cup[:, :2, 3], axis=-1) <= 0.2 + 1e-6)
    np.testing.assert_allclose(cup[-1], cup[0], atol=1e-3)


def test_collect_with_jobs_writes_the_dataset_of_one_process(tmp_path, capsys):
    """Workers record the episodes side by side; they are written in seed order, array for array
    the same as one by one (renders, poses, the expert's commands, object poses)."""
    config = tmp_path / "cup.toml"
    config.write_text(open("configs/cup_umi_gripper.toml").read().replace("[run]", "[run]\nepisode_length_s = 1.0"))
    datasets = {}
    for jobs in ("1", "2"):
        datasets[jobs] = tmp_path / f"jobs{jobs}.zarr"
        assert main(["collect", str(config), str(datasets[jobs]), "--episodes", "3", "--fps", "10", "--image-size", "24",
                     "--keep-failures", "--seed", "11", "--jobs", jobs]) == 0  # fmt: skip
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("episode ")]
    assert [line.split(":")[0] for line in lines[3:]] == [f"episode {k}/3 seed {10 + k}" for k in (1, 2, 3)]
    one, two = (zarr.open(str(datasets[j]), mode="r") for j in ("1", "2"))
    assert list(one["meta/episode_ends"][:]) == list(two["meta/episode_ends"][:]) == [11, 22, 33]
    names = sorted(one["data"].keys())
    assert names == sorted(two["data"].keys()) and "commanded_eef_pos" in names
    for name in names:
        np.testing.assert_array_equal(one["data"][name][:], two["data"][name][:], err_msg=name)
    assert one["data/camera0_rgb"][:].std() > 1.0  # real renders, so the comparison means something
