"""The ``placo_wbc`` controller plugin: model-based whole-body control of the Go2 + ARX5."""

from core.hookspecs import hookimpl


@hookimpl
def register_controllers(register):
    from core.capabilities import Capability
    from embodiments.go2_arx5.placo_wbc.config import PlacoWbcOptions

    register(
        name="placo_wbc",
        factory="embodiments.go2_arx5.placo_wbc.controller:PlacoWbc",
        options=PlacoWbcOptions,
        summary="Whole-body IK (placo) for the Go2 + ARX5 at 50 Hz: feet fixed, CoM balanced, TCP tracked",
        capabilities=frozenset(),
        requires=frozenset({Capability.LEGGED}),
    )
