"""eval-controller and record-trajectories: metrics on short runs, termination, file round trip."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from core import geometry as geo
from core.errors import ConfigError
from embodiments.go2_arx5 import evaluation as ev
from embodiments.go2_arx5.record_trajectories import record
from embodiments.go2_arx5.rl_wbc.training.samplers import load_recorded, recorded_stance


def test_static_hold_tracks_and_survives(tmp_path):
    """A recorded trajectory that stands still (anchored on the start TCP): tiny position error,
    survival, and the literal (paper) power above the mechanical one."""
    hold = tmp_path / "hold.npz"
    n = 400
    from embodiments.go2_arx5.embodiment import Go2Arx5

    rotvec = geo.matrix_to_rotvec(ev.start_tcp_pose(Go2Arx5())[:3, :3])
    np.savez(hold, ee_pos=np.zeros((n, 3)), ee_axis_angle=np.tile(rotvec, (n, 1)),
             episode_ends=np.array([n]), frequency_hz=np.array(200.0))
    r = ev.evaluate("placo_wbc", {}, f"file:{hold}", 1, 1.5)
    assert r["survival_pct"] == 100.0
    assert r["pos_err_cm"] < 1.0 and r["orn_err_deg"] < 1.0
    assert r["power_kw"] > 0.1 and 0.0 < r["mech_power_kw"] < r["power_kw"]


def test_tracking_episodes_in_workers_give_the_same_metrics():
    """``--jobs``: random trajectories (one falls, so survival and errors differ per episode)
    tracked in two worker processes give the metrics of one process, to the last bit."""
    alone = ev.evaluate("placo_wbc", {}, "random", 3, 4.0, seed=5)
    side_by_side = ev.evaluate("placo_wbc", {}, "random", 3, 4.0, seed=5, jobs=2)
    assert side_by_side == alone
    assert 0.0 < alone["survival_pct"] < 100.0  # the episodes differ: a real comparison


def test_a_forbidden_contact_or_a_fall_ends_the_episode():
    """As the episode checks it: the task's forbidden contacts, then the embodiment's fall."""
    from core.sim.scene import compile_scene
    from embodiments.go2_arx5.embodiment import Go2Arx5
    from embodiments.go2_arx5.rl_wbc.training.config import TerminationConfig

    task, robot = ev.FloorTrackTask(1.0, TerminationConfig()), Go2Arx5()
    model, data = compile_scene(task, robot)
    task.reset(model, data, np.random.default_rng(0))
    base = model.body("base").id

    def reason() -> str:
        mujoco.mj_forward(model, data)
        T_world_base = np.eye(4)
        T_world_base[:3, :3], T_world_base[:3, 3] = data.xmat[base].reshape(3, 3), data.xpos[base]
        return task.failure(model, data) or robot.fall_reason(T_world_base)

    assert reason() == ""
    data.qpos[2] = 0.05  # drop the base onto the floor
    assert reason().startswith(("forbidden contact", "fell: base 0.05 m above the floor"))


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
    # the floor under the Go2 + ARX5 where the reach task stands it
    from core.config import load_config, resolve
    from core.registry import default_registry
    from embodiments.go2_arx5.embodiment import Go2Arx5

    T_task_stance = recorded_stance(out)
    task = resolve(load_config(config), default_registry()).task.build(None)
    T_task_base = task.robot_placement(Go2Arx5())
    np.testing.assert_allclose(T_task_stance[:3, :3], T_task_base[:3, :3], atol=1e-12)
    np.testing.assert_allclose(T_task_stance[:3, 3], T_task_base[:3, 3] - [0, 0, Go2Arx5().nominal_base_height()])
    plain = tmp_path / "plain.npz"
    record(config, plain, 1, log=lambda *_: None, stance_for=None)
    assert recorded_stance(plain) is None
    with pytest.raises(ConfigError, match="not a mobile-base embodiment"):
        record(config, plain, 1, log=lambda *_: None, stance_for="ur5e")


def test_a_placed_recording_is_tracked_where_the_task_has_it(tmp_path):
    """A target recorded 0.45 m ahead of the stance and 0.7 m above the floor comes out there in
    the evaluation world (the floor under the robot at the origin), whatever the recording's frame."""
    from embodiments.go2_arx5.embodiment import Go2Arx5
    from embodiments.go2_arx5.rl_wbc.training.samplers import save_recorded

    emb = Go2Arx5()
    T_task_stance = geo.make_transform(geo.yaw_rotation(1.0), np.array([2.0, -1.0, -0.2]))
    ahead = geo.transform_points(T_task_stance, np.array([0.45, 0.0, 0.7]))
    path = save_recorded(tmp_path / "placed.npz", [(np.tile(ahead, (40, 1)), np.zeros((40, 3)))], T_task_stance)
    np.testing.assert_allclose(ev.world_stance(emb), np.eye(4), atol=1e-12)
    (traj,) = ev.trajectory_set(f"file:{path}", 1, 1.0, ev.start_tcp_pose(emb), 0, ev.world_stance(emb))
    np.testing.assert_allclose(traj.positions[-1], [0.45, 0.0, 0.7], atol=1e-9)


def test_unknown_set_is_refused():
    with pytest.raises(ValueError, match="random, pushing or file:PATH"):
        ev.trajectory_set("spiral", 1, 1.0, np.eye(4), 0)


def test_controller_options_reach_the_plugin_and_bad_ones_are_refused(tmp_path, capsys):
    import argparse

    parser = argparse.ArgumentParser()
    ev.add_arguments(parser)
    hold = tmp_path / "hold.npz"
    np.savez(hold, ee_pos=np.zeros((300, 3)), ee_axis_angle=np.zeros((300, 3)), frequency_hz=np.array(200.0))
    base = ["--sets", f"file:{hold}", "--episodes", "1", "--duration", "0.2"]
    assert ev.run(parser.parse_args([*base, "--controller-options", '{"tcp_max_speed_m_s": 3.0}'])) == 0
    assert '{"tcp_max_speed_m_s": 3.0}' in capsys.readouterr().out
    with pytest.raises(ConfigError, match="JSON object"):
        ev.run(parser.parse_args([*base, "--controller-options", "[3.0]"]))
    with pytest.raises(ConfigError, match="tcp_max_speed_typo"):
        ev.run(parser.parse_args([*base, "--controller-options", '{"tcp_max_speed_typo": 3.0}']))
