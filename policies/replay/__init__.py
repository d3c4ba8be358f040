"""The ``replay`` policy: plays a trajectory file."""

from core.hookspecs import hookimpl
from policies.replay.config import ReplayOptions


@hookimpl
def register_policies(register):
    register(
        name="replay",
        factory="policies.replay.policy:ReplayPolicy",
        options=ReplayOptions,
        summary="plays a recorded task-frame trajectory file (.npz)",
    )
