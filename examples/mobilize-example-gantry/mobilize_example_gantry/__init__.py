"""A third-party mobilize plugin: the ``toy_gantry`` embodiment and its ``gantry_servo`` controller."""

from core.capabilities import Capability
from core.hookspecs import hookimpl
from mobilize_example_gantry.config import GantryOptions, GantryServoOptions

CAPABILITIES = frozenset({Capability.FIXED_BASE, Capability.GRIPPER, Capability.WRIST_CAMERA})


@hookimpl
def register_embodiments(register):
    register(
        name="toy_gantry",
        factory="mobilize_example_gantry.embodiment:ToyGantry",
        options=GantryOptions,
        summary="example plugin: an x-y-z gantry with a downward UMI gripper",
        capabilities=CAPABILITIES,
    )


@hookimpl
def register_controllers(register):
    register(
        name="gantry_servo",
        factory="mobilize_example_gantry.controller:GantryServo",
        options=GantryServoOptions,
        summary="example plugin: puts the target TCP position on the gantry's axes",
        requires=frozenset({Capability.FIXED_BASE}),
    )
