"""The ``ball_toss`` task: grasp a ball and toss it into a bin 0.9 m away."""

from core.capabilities import Capability
from core.hookspecs import hookimpl
from tasks.ball_toss.config import BallTossOptions


@hookimpl
def register_tasks(register):
    register(
        name="ball_toss",
        factory="tasks.ball_toss.task:BallTossTask",
        options=BallTossOptions,
        summary="grasp a tennis ball and toss it into a bin 0.9 m away; success = it lands within 40 cm of the bin",
        requires=frozenset({Capability.GRIPPER}),
        example_options={},
    )
