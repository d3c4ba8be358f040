"""The demonstration pipeline end to end: collect -> train-policy -> run the checkpoint."""

from __future__ import annotations

import numpy as np
import zarr

from core.cli import main


def test_collect_train_and_run(tmp_path):
    config = tmp_path / "demo.toml"
    config.write_text(open("configs/reach_umi_gripper.toml").read().replace("[run]", "[run]\nepisode_length_s = 1.0"))
    data = tmp_path / "demos.zarr"
    assert main(["collect", str(config), str(data), "--episodes", "2", "--fps", "20", "--image-size", "32"]) == 0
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
    assert main(["collect", str(config), str(dagger), "--episodes", "1", "--fps", "20", "--image-size", "32",
                 "--learner", str(run)]) == 0  # fmt: skip
    root = zarr.open(str(dagger), mode="r")
    assert root["data/commanded_eef_pos"].shape == (21, 3)
