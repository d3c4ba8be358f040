"""Contract suites: what every plugin of a kind must do, for built-in and third-party plugins.

Two front doors per kind (scikit-learn / gymnasium style and fsspec / pandas style):

* a one-call checker, e.g. ``check_embodiment(entry_or_instance, expected_failures={...})``,
  which runs every applicable check and raises :class:`ContractFailure` listing the failures
  not marked as expected;
* a base class to subclass in your own test module, e.g.::

      from core.testing import EmbodimentContract

      class TestMyRobot(EmbodimentContract):
          plugin_name = "my_robot"          # looked up in the registry
          expected_failures = {"check_gripper_reaches_width": "no gripper yet"}

  which turns every check into a test method (``pytest -k check_tcp_site`` selects one).

Checks are small named functions ``check_<what>(subject)``; ``subject`` bundles the plugin
instance, its registry entry and the fixtures the check needs (see :mod:`core.testing.subject`).
"""

from core.testing.runner import (
    CHECKS,
    ContractFailure,
    ControllerContract,
    EmbodimentContract,
    OdometryContract,
    PolicyContract,
    TaskContract,
    check_controller,
    check_embodiment,
    check_odometry,
    check_plugin,
    check_policy,
    check_task,
)

__all__ = [
    "CHECKS",
    "ContractFailure",
    "ControllerContract",
    "EmbodimentContract",
    "OdometryContract",
    "PolicyContract",
    "TaskContract",
    "check_controller",
    "check_embodiment",
    "check_odometry",
    "check_plugin",
    "check_policy",
    "check_task",
]
