"""eval-controller and record-trajectories: metrics on short runs, termination, file round trip."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from embodiments.go2_arx5 import evaluation as ev
from embodiments.go2_arx5.record_trajectories import record
from embodiments.go2_arx5.rl_wbc.training.samplers import load_recorded


def test_static_hold_tracks_and_survives(tmp_path):
    """A recorded trajectory that stands still (anchored on the start TCP): tiny position error,
    survival, and the literal (paper) power above the mechanical one."""
    hold = tmp_path / "hold.npz"
    n = 400
    from core import geometry as geo
    from embodiments.go2_arx5.embodiment import Go2Arx5

    rotvec = geo.matrix_to_rotvec(ev.start_tcp_pose(Go2Arx5())[:3, :3])
    np.savez(hold, ee_pos=np.zeros((n, 3)), ee_axis_angle=np.tile(rotvec, (n, 1)),
             episode_ends=np.array([n]), frequency_hz=np.array(200.0))
    r = ev.evaluate("placo_wbc", {}, f"file:{hold}", 1, 1.5)
    assert r["survival_pct"] == 100.0
    assert r["pos_err_cm"] < 1.0 and r["orn_err_deg"] < 1.0
    assert r["power_kw"] > 0.1 and 0.0 < r["mech_power_kw"] < r["power_kw"]


def test_forbidden_contact_ends_the_episode():
    from core.sim.scene import compile_scene
    from embodiments.go2_arx5.embodiment import Go2Arx5
    from embodiments.go2_arx5.rl_wbc.training.config import TerminationConfig

    task = ev.FloorTrackTask(1.0, TerminationConfig())
    model, data = compile_scene(task, Go2Arx5())
    task.reset(model, data, np.random.default_rng(0))
    mujoco.mj_forward(model, data)
    assert task.failure(model, data) == ""
    data.qpos[2] = 0.05  # drop the base onto the floor
    mujoco.mj_forward(model, data)
    assert task.failure(model, data) in ("fall",) or task.failure(model, data).startswith("forbidden contact")


def test_record_then_load(tmp_path):
    config = tmp_path / "short.toml"
    config.write_text(open("configs/reach_umi_gripper.toml").read().replace("[run]", "[run]\nepisode_length_s = 1.0"))
    out = tmp_path / "traj.npz"
    assert record(config, out, 2, log=lambda *_: None) == 2
    trajectories = load_recorded(out)
    assert len(trajectories) == 2
    pos, quat = trajectories[0]
    assert pos.shape == (200, 3) and quat.shape == (200, 4)
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-9)


def test_unknown_set_is_refused():
    with pytest.raises(ValueError, match="random, pushing or file:PATH"):
        ev.trajectory_set("spiral", 1, 1.0, np.eye(4), 0)
