"""Meta-tests: every hook is documented and exercised; every plugins.toml entry imports."""

from __future__ import annotations

import importlib
import inspect
import tomllib

from core import hookspecs
from core.registry import BUILTIN_PLUGINS_TOML, default_registry
from core.testing.checks import ALL_CHECKS


def test_every_hook_is_documented():
    for hook_name in hookspecs.KINDS.values():
        fn = getattr(hookspecs, hook_name)
        doc = inspect.getdoc(fn) or ""
        assert "factory(options, context)" in doc, f"{hook_name} must document its factory signature"
        assert list(inspect.signature(fn).parameters) == ["register"], f"{hook_name} takes only `register`"


def test_every_hook_has_a_builtin_plugin_and_a_contract_suite():
    registry = default_registry()
    for kind in hookspecs.KINDS:
        assert registry.names(kind), f"no built-in plugin implements the {kind} hook"
        assert ALL_CHECKS[kind], f"no contract checks for {kind}"


def test_every_plugins_toml_entry_imports_and_registers_its_name():
    table = tomllib.loads(BUILTIN_PLUGINS_TOML.read_text())
    registry = default_registry()
    for kind, names in table.items():
        for name, target in names.items():
            module, _, attr = target.partition(":")
            obj = importlib.import_module(module)
            if attr:
                getattr(obj, attr)
            assert name in registry.names(kind), f"plugins.toml lists {kind}.{name} but it registers no such name"


def test_plugin_init_files_hold_only_hookimpls():
    """A plugin folder's __init__.py is the hookimpl and nothing else (no implementation code)."""
    table = tomllib.loads(BUILTIN_PLUGINS_TOML.read_text())
    for names in table.values():
        for target in names.values():
            module = importlib.import_module(target.partition(":")[0])
            functions = [n for n, v in vars(module).items() if inspect.isfunction(v) and v.__module__ == module.__name__]
            classes = [n for n, v in vars(module).items() if inspect.isclass(v) and v.__module__ == module.__name__]
            assert not classes, f"{module.__name__} defines classes {classes}; move them to their own module"
            for fn in functions:
                assert fn.startswith("register_"), f"{module.__name__}.{fn} is not a hookimpl"


def test_every_check_can_fail_on_a_broken_plugin():
    """The suites must be able to fail: a broken embodiment is caught by named checks."""
    import numpy as np
    import pytest

    from core import geometry as geo
    from core.registry import PluginEntry
    from core.testing.runner import ContractFailure, run_checks
    from embodiments.umi_gripper.config import UmiGripperOptions
    from embodiments.umi_gripper.embodiment import UmiGripper

    class WrongCamera(UmiGripper):
        T_camera_tcp = geo.make_transform(np.eye(3), np.array([0.0, 0.05, 0.2]))

        def default_joint_positions(self):
            return np.array([9.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])  # outside the workspace limits

    registry = default_registry()
    entry = PluginEntry(
        kind="embodiments", name="wrong_camera", factory=lambda o, c: WrongCamera(o, c),
        options=UmiGripperOptions, origin="test", capabilities=UmiGripper.capabilities,
    )
    with pytest.raises(ContractFailure) as err:
        run_checks(entry, registry)
    msg = str(err.value)
    assert "check_camera_to_tcp_transform" in msg
    assert "check_default_pose_within_limits" in msg
    # and an expected failure that passes is reported too
    with pytest.raises(ContractFailure, match="passed but is listed"):
        run_checks(entry, registry, expected_failures={
            "check_camera_to_tcp_transform": "x", "check_default_pose_within_limits": "y",
            "check_joint_names_unique": "z",
        })


def test_a_policy_with_a_negative_start_fails_its_check():
    """The policy suite catches a ``started_at`` before the clock's zero."""
    import numpy as np
    import pytest
    from pydantic import BaseModel

    from core.interfaces.policy import TrajectoryPolicy
    from core.registry import PluginEntry
    from core.runtime.ready_pose import ReadyPoseFirst
    from core.testing.runner import ContractFailure, run_checks
    from core.trajectory import Trajectory

    class Hold(TrajectoryPolicy):
        def predict(self, obs):
            return Trajectory.hold(obs.t, obs.T_task_tcp, obs.gripper_width)

    class StartsBeforeTheClock(ReadyPoseFirst):
        @property
        def started_at(self):
            return -1.0

    class NoOptions(BaseModel):
        pass

    entry = PluginEntry(kind="policies", name="starts_before_the_clock", options=NoOptions, origin="test",
                        factory=lambda o, c: StartsBeforeTheClock(Hold(), np.eye(4)))  # fmt: skip
    with pytest.raises(ContractFailure, match="check_started_at_is_a_time_or_none"):
        run_checks(entry, default_registry())


def test_a_policy_finished_before_it_starts_fails_its_check():
    """The policy suite catches a ``finished_at`` set in a new episode."""
    import pytest
    from pydantic import BaseModel

    from core.interfaces.policy import TrajectoryPolicy
    from core.registry import PluginEntry
    from core.testing.runner import ContractFailure, run_checks
    from core.trajectory import Trajectory

    class FinishedFromTheStart(TrajectoryPolicy):
        @property
        def finished_at(self):
            return 0.0

        def predict(self, obs):
            return Trajectory.hold(obs.t, obs.T_task_tcp, obs.gripper_width)

    class NoOptions(BaseModel):
        pass

    entry = PluginEntry(kind="policies", name="finished_from_the_start", options=NoOptions, origin="test",
                        factory=lambda o, c: FinishedFromTheStart())  # fmt: skip
    with pytest.raises(ContractFailure, match="check_a_new_episode_is_not_finished"):
        run_checks(entry, default_registry())


def test_a_body_that_declares_the_wrong_tcp_response_fails_its_check():
    """The embodiment suite measures a floating body against the response it declares."""
    from dataclasses import replace

    import pytest

    from core.registry import PluginEntry
    from core.testing.runner import ContractFailure, run_checks
    from embodiments.umi_gripper.config import UmiGripperOptions
    from embodiments.umi_gripper.embodiment import UmiGripper

    class ClaimsTwiceAsFast(UmiGripper):
        def tcp_response(self):
            response = super().tcp_response()
            return replace(response, frequency_hz=2 * response.frequency_hz)

    entry = PluginEntry(
        kind="embodiments", name="claims_twice_as_fast", factory=lambda o, c: ClaimsTwiceAsFast(o, c),
        options=UmiGripperOptions, origin="test", capabilities=UmiGripper.capabilities,
    )
    with pytest.raises(ContractFailure, match="check_declared_tcp_response_is_followed") as err:
        run_checks(entry, default_registry())
    assert "declare the response it has" in str(err.value)
