"""The ``replay`` policy: plays a trajectory file."""

from pathlib import Path

from core.hookspecs import hookimpl
from policies.replay.config import ReplayOptions


@hookimpl
def register_policies(register):
    register(
        name="replay",
        factory="policies.replay.policy:ReplayPolicy",
        options=ReplayOptions,
        summary="plays a recorded task-frame trajectory file (.npz)",
        example_options={"path": str(Path(__file__).resolve().parents[2] / "tasks/reach/assets/reach_square.npz")},
    )
