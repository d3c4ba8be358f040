"""The ``ik`` controller plugin: damped least-squares IK for any fixed-base pinocchio arm."""

from core.capabilities import Capability
from core.hookspecs import hookimpl
from embodiments.ur5e.ik.config import IKOptions


@hookimpl
def register_controllers(register):
    register(
        name="ik",
        factory="embodiments.ur5e.ik.controller:build_ik_controller",
        options=IKOptions,
        summary="damped least-squares differential IK on the embodiment's pinocchio model (fixed-base arms)",
        capabilities=frozenset(),
        requires=frozenset({Capability.FIXED_BASE}),
    )
