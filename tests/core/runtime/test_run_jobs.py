"""``run_episodes(jobs=N)`` / ``--jobs N``: episodes in worker processes, the same results as one by one."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from core.cli import main
from core.config import load_config, resolve
from core.registry import default_registry
from core.runtime.run import run_episodes


@pytest.fixture(scope="module")
def cup_short():
    """Three 1.5 s scripted cup episodes on the gripper: physics, contacts and the expert's plan."""
    config = load_config("configs/cup_umi_gripper.toml").with_run(seed=7, episode_length_s=1.5)
    return resolve(config, default_registry())


def test_workers_give_the_results_of_one_process_episode_for_episode(cup_short, tmp_path):
    alone = run_episodes(cup_short, 3, output_dir=tmp_path / "one")
    seen: list[int] = []
    side_by_side = run_episodes(cup_short, 3, lambda k, r: seen.append(k), tmp_path / "two", jobs=2)
    assert seen == [0, 1, 2]  # each reported once, in seed order
    assert [r.seed for r in side_by_side.results] == [7, 8, 9]  # the summary keeps the seed order
    for a, b in zip(alone.results, side_by_side.results, strict=True):
        assert a.outcome_fields() == b.outcome_fields()
        assert "wall_time_s" not in a.outcome_fields() and a.outcome_fields()["seed"] == a.seed
    assert alone.results[0].position_error > 0.0  # the episodes did move (a real comparison)
    assert sorted(p.name for p in (tmp_path / "two").glob("*.mcap")) == [f"episode_00{k}.mcap" for k in range(3)]


def test_a_worker_s_error_reaches_the_caller(tmp_path):
    config = load_config("configs/reach_umi_gripper.toml")
    broken = config.model_copy(update={"policy": config.policy.model_copy(update={"options": {"path": "none.npz"}})})
    resolved = resolve(broken, default_registry())
    with pytest.raises(Exception) as alone:
        run_episodes(resolved, 2, output_dir=tmp_path)
    with pytest.raises(type(alone.value), match="none.npz"):
        run_episodes(resolved, 2, output_dir=tmp_path, jobs=2)


def test_jobs_refuse_what_needs_the_episode_here_or_cannot_be_sent(cup_short, tmp_path):
    with pytest.raises(ValueError, match="jobs must be at least 1"):
        run_episodes(cup_short, 2, jobs=0)
    with pytest.raises(ValueError, match="video or an on_start hook.*jobs = 1"):
        run_episodes(cup_short, 2, on_start=lambda k, e: None, jobs=2)
    task = dataclasses.replace(cup_short.task, entry=dataclasses.replace(cup_short.task.entry, factory=lambda o, c: None))
    local = dataclasses.replace(cup_short, task=task)
    with pytest.raises(ValueError, match="cannot be pickled.*'module:attr'.*lambdas.*jobs = 1"):
        run_episodes(local, 2, output_dir=tmp_path, jobs=2)


def test_the_jobs_option_takes_a_positive_count_and_no_video(capsys, tmp_path):
    with pytest.raises(SystemExit):
        main(["run", "configs/reach_umi_gripper.toml", "--jobs", "0"])
    assert "--jobs takes a whole number of processes, 1 or more; got '0'" in capsys.readouterr().err
    assert main(["run", "configs/reach_umi_gripper.toml", "--jobs", "2", "--video", str(tmp_path / "v.mp4")]) == 2
    assert "error: --video records episode 0 in this process" in capsys.readouterr().err
    assert not (tmp_path / "v.mp4").exists()


def test_zero_shot_with_jobs_prints_every_episode(tmp_path, capsys):
    config = tmp_path / "cup_short.toml"
    config.write_text(Path("configs/cup_umi_gripper.toml").read_text().replace("seed = 0", "seed = 0\nepisode_length_s = 0.5"))
    argv = ["zero-shot", str(config), "--embodiments", "umi_gripper", "--episodes", "2", "--output", str(tmp_path),
            "--jobs", "2"]  # fmt: skip
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "umi_gripper 1/2 seed 0: " in printed and "umi_gripper 2/2 seed 1: " in printed


def test_the_demo_s_jobs_are_the_cores_this_process_may_use():
    import os

    from core.runtime.jobs import available_cores

    assert 1 <= available_cores() <= (os.cpu_count() or 1)
    if hasattr(os, "sched_getaffinity"):
        assert available_cores() == len(os.sched_getaffinity(0))


def test_calls_in_workers_come_back_in_order_and_their_errors_reach_the_caller():
    import operator

    from core.runtime.jobs import ordered_in_workers

    calls = [(k, 8) for k in range(7)]
    assert list(ordered_in_workers(operator.truediv, calls, 3)) == [k / 8 for k in range(7)]
    assert list(ordered_in_workers(operator.truediv, calls, 1)) == [k / 8 for k in range(7)]
    with pytest.raises(ZeroDivisionError):
        list(ordered_in_workers(operator.truediv, [(1, 2), (1, 0), (3, 4)], 2))


def test_a_worker_that_dies_is_a_clear_error():
    import os

    from core.runtime.jobs import ordered_in_workers

    with pytest.raises(RuntimeError, match="worker process stopped abruptly.*jobs = 1"):
        list(ordered_in_workers(os._exit, [(3,), (3,)], 2))
