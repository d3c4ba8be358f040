"""The ``ur5e`` embodiment plugin (its IK controller is the sub-plugin ``embodiments.ur5e.ik``)."""

from core.capabilities import Capability
from core.hookspecs import hookimpl
from embodiments.ur5e.config import UR5eOptions


@hookimpl
def register_embodiments(register):
    register(
        name="ur5e",
        factory="embodiments.ur5e.embodiment:UR5e",
        options=UR5eOptions,
        summary="table-mounted UR5e (standard-DH model) with the UMI gripper and wrist camera",
        capabilities=frozenset({Capability.FIXED_BASE, Capability.GRIPPER, Capability.WRIST_CAMERA}),
        requires=frozenset(),
    )
