"""The ``scripted`` policy: privileged-state experts for the manipulation tasks."""

from core.hookspecs import hookimpl
from policies.scripted.config import ScriptedOptions


@hookimpl
def register_policies(register):
    register(
        name="scripted",
        factory="policies.scripted.policy:ScriptedPolicy",
        options=ScriptedOptions,
        summary="scripted experts (cup rearrangement, kettlebell push, ball toss) planning from privileged object state",
        example_options={"behaviour": "cup_rearrangement"},
    )
