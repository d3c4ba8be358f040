"""The ``kettlebell_push`` task: push a kettlebell upright into a goal region on the floor."""

from core.capabilities import Capability
from core.hookspecs import hookimpl
from tasks.kettlebell_push.config import KettlebellPushOptions


@hookimpl
def register_tasks(register):
    register(
        name="kettlebell_push",
        factory="tasks.kettlebell_push.task:KettlebellPushTask",
        options=KettlebellPushOptions,
        summary="push a 10 lb (or 20 lb) kettlebell over the floor, upright, into a goal region 0.8-1.2 m away",
        requires=frozenset({Capability.MOBILE_BASE}),
        example_options={},
    )
