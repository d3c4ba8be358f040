"""The hand-held UMI gripper (embodiment ``umi_gripper``) and its controller ``pose_servo``."""

from core.capabilities import Capability
from core.hookspecs import hookimpl
from embodiments.umi_gripper.config import PoseServoOptions, UmiGripperOptions


@hookimpl
def register_embodiments(register):
    register(
        name="umi_gripper",
        factory="embodiments.umi_gripper.embodiment:UmiGripper",
        options=UmiGripperOptions,
        summary="the hand-held UMI gripper, a free body moved by a hand-like impedance",
        capabilities=frozenset({Capability.FLOATING, Capability.MOBILE_BASE, Capability.GRIPPER, Capability.WRIST_CAMERA}),
    )


@hookimpl
def register_controllers(register):
    register(
        name="pose_servo",
        factory="embodiments.umi_gripper.controller:PoseServo",
        options=PoseServoOptions,
        summary="sends the task-frame target pose straight to a floating gripper",
        requires=frozenset({Capability.FLOATING}),
    )
