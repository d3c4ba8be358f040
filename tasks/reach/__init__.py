"""The ``reach`` task: follow target poses from a file."""

from pathlib import Path

from core.hookspecs import hookimpl
from tasks.reach.config import ReachOptions


@hookimpl
def register_tasks(register):
    register(
        name="reach",
        factory="tasks.reach.task:ReachTask",
        options=ReachOptions,
        summary="follow the target poses of a trajectory file; success = the goal is reached",
        example_options={"targets": str(Path(__file__).resolve().parent / "assets" / "reach_square.npz")},
    )
