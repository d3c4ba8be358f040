"""The ``go2_arx5`` embodiment plugin: Unitree Go2 + ARX5 arm + UMI gripper."""

from core.hookspecs import hookimpl


@hookimpl
def register_embodiments(register):
    from core.capabilities import Capability
    from embodiments.go2_arx5.config import Go2Arx5Options

    register(
        name="go2_arx5",
        factory="embodiments.go2_arx5.embodiment:Go2Arx5",
        options=Go2Arx5Options,
        summary="Unitree Go2 quadruped with an ARX5 arm and a UMI gripper (torque PD at 200 Hz, 20 ms motor delay)",
        capabilities=frozenset({Capability.MOBILE_BASE, Capability.LEGGED, Capability.GRIPPER, Capability.WRIST_CAMERA}),
        requires=frozenset(),
    )
