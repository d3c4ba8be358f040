"""The ``rl_wbc`` controller plugin: the learned whole-body controller of the Go2 + ARX5."""

from core.hookspecs import hookimpl


@hookimpl
def register_controllers(register):
    from core.capabilities import Capability
    from embodiments.go2_arx5.rl_wbc.config import RlWbcOptions

    register(
        name="rl_wbc",
        factory="embodiments.go2_arx5.rl_wbc.controller:RlWbc",
        options=RlWbcOptions,
        summary="learned whole-body controller (UMI on Legs): MLP policy on task-frame TCP targets with preview, 50 Hz",
        requires=frozenset({Capability.LEGGED}),
    )
