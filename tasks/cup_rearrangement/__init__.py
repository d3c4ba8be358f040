"""The ``cup_rearrangement`` task: an espresso cup onto its saucer, handle to the left."""

from core.capabilities import Capability
from core.hookspecs import hookimpl
from tasks.cup_rearrangement.config import CupRearrangementOptions


@hookimpl
def register_tasks(register):
    register(
        name="cup_rearrangement",
        factory="tasks.cup_rearrangement.task:CupRearrangementTask",
        options=CupRearrangementOptions,
        summary="put an espresso cup upright on its saucer with the handle to the robot's left",
        requires=frozenset({Capability.GRIPPER}),
        example_options={},
    )
