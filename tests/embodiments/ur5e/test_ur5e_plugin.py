"""Registration of ``ur5e`` and ``ik``, and the project's contract suites run over both."""

import numpy as np
import pytest

from core.capabilities import Capability
from core.registry import BuildContext, Registry
from core.testing import check_controller, check_embodiment
from embodiments.ur5e.embodiment import UR5e
from embodiments.ur5e.ik.controller import IKController


@pytest.fixture(scope="module")
def registry(tmp_path_factory):
    toml = tmp_path_factory.mktemp("plugins") / "plugins.toml"
    toml.write_text('[embodiments]\nur5e = "embodiments.ur5e"\n\n[controllers]\nik = "embodiments.ur5e.ik"\n')
    return Registry(plugins_toml=toml, entry_points=False)


def test_entries(registry):
    emb = registry.get("embodiments", "ur5e")
    assert emb.capabilities == {Capability.FIXED_BASE, Capability.GRIPPER, Capability.WRIST_CAMERA}
    ik = registry.get("controllers", "ik")
    assert ik.requires == {Capability.FIXED_BASE}
    robot = emb.build({"motor_delay_s": 0.0})
    assert isinstance(robot, UR5e) and robot.default_controller == "ik"
    controller = ik.build({"rate_hz": 125.0}, BuildContext(embodiment=robot))
    assert isinstance(controller, IKController) and controller.rate_hz == 125.0


def test_options_are_validated(registry):
    from core.errors import ConfigError

    with pytest.raises(ConfigError, match="motor_delay"):
        registry.get("embodiments", "ur5e").build({"motor_delay": 0.1})
    with pytest.raises(ConfigError, match="home"):
        registry.get("embodiments", "ur5e").build({"home": [0.0, 0.0, 0.0, 0.0, 0.0, 7.0]})


def test_embodiment_contract(registry):
    outcomes = check_embodiment("ur5e", registry=registry)  # raises ContractFailure on a failed check
    # every check passes but the one for floating bodies that declare a response (a fixed arm is stiff)
    not_passed = {name: outcome for name, outcome in outcomes.items() if outcome != "passed"}
    assert not_passed == {"check_declared_tcp_response_is_followed": "skipped: not applicable"}, outcomes


def test_controller_contract(registry):
    outcomes = check_controller("ik", registry=registry)
    assert outcomes and set(outcomes.values()) == {"passed"}, outcomes


def test_home_option_sets_the_start_pose(registry):
    robot = registry.get("embodiments", "ur5e").build({"home": [3.0, -1.5, 1.5, -1.5, -1.5, 0.1]})
    np.testing.assert_allclose(robot.default_joint_positions(), [3.0, -1.5, 1.5, -1.5, -1.5, 0.1])
