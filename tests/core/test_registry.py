"""The plugin registry: loading, strictness, duplicates, restriction, lazy factories."""

from __future__ import annotations

import textwrap

import pytest

from core.errors import PluginError, UnknownPluginError
from core.registry import ENV_RESTRICT, BuildContext, Registry, default_registry

PLUGIN_SOURCE = """
from pydantic import BaseModel, ConfigDict
from core.hookspecs import hookimpl

class Opts(BaseModel):
    model_config = ConfigDict(extra="forbid")
    gain: float = 1.0

class Thing:
    def __init__(self, options, context):
        self.options, self.context = options, context

@hookimpl
def register_tasks(register):
    register(name="{name}", factory="{module}:Thing", options=Opts, summary="a test task")
"""


def write_plugin(tmp_path, module: str, body: str) -> None:
    (tmp_path / f"{module}.py").write_text(textwrap.dedent(body))


def make_registry(tmp_path, monkeypatch, plugins: dict[str, str], toml_extra: str = "") -> Registry:
    monkeypatch.syspath_prepend(str(tmp_path))
    lines = ["[tasks]"] + [f'{name} = "{module}"' for name, module in plugins.items()]
    toml = tmp_path / "plugins.toml"
    toml.write_text("\n".join(lines) + "\n" + toml_extra)
    return Registry(plugins_toml=toml, entry_points=False)


def test_builtin_plugins_load_and_are_typed():
    registry = default_registry()
    names = {kind: registry.names(kind) for kind in registry.kinds()}
    assert "umi_gripper" in names["embodiments"]
    assert "pose_servo" in names["controllers"]
    assert "sim" in names["odometry"]
    assert "replay" in names["policies"]
    assert "reach" in names["tasks"]
    entry = registry.get("embodiments", "umi_gripper")
    assert entry.kind == "embodiments" and entry.origin.startswith("plugins.toml")
    assert entry.options.model_config["extra"] == "forbid"


def test_lazy_factory_builds_with_options(tmp_path, monkeypatch):
    write_plugin(tmp_path, "plug_a", PLUGIN_SOURCE.format(name="alpha", module="plug_a"))
    registry = make_registry(tmp_path, monkeypatch, {"alpha": "plug_a"})
    thing = registry.get("tasks", "alpha").build({"gain": 2.5}, BuildContext(seed=3))
    assert thing.options.gain == 2.5 and thing.context.seed == 3


def test_loading_happens_once(tmp_path, monkeypatch):
    write_plugin(tmp_path, "plug_once", PLUGIN_SOURCE.format(name="once", module="plug_once"))
    registry = make_registry(tmp_path, monkeypatch, {"once": "plug_once"})
    registry.load()
    registry.load()  # idempotent: a second load must not register duplicates
    assert registry.names("tasks") == ["once"]


def test_duplicate_names_are_refused_naming_both_origins(tmp_path, monkeypatch):
    write_plugin(tmp_path, "plug_d1", PLUGIN_SOURCE.format(name="same", module="plug_d1"))
    write_plugin(tmp_path, "plug_d2", PLUGIN_SOURCE.format(name="same", module="plug_d2"))
    registry = make_registry(tmp_path, monkeypatch, {"one": "plug_d1", "two": "plug_d2"})
    with pytest.raises(PluginError) as err:
        registry.load()
    msg = str(err.value)
    assert "duplicate" in msg and "[tasks] one" in msg and "[tasks] two" in msg


def test_unknown_hook_implementation_is_rejected(tmp_path, monkeypatch):
    write_plugin(tmp_path, "plug_bad_hook", """
        from core.hookspecs import hookimpl

        @hookimpl
        def register_robots(register):
            pass
    """)
    registry = make_registry(tmp_path, monkeypatch, {"bad": "plug_bad_hook"})
    with pytest.raises(PluginError, match="register_robots"):
        registry.load()


def test_options_must_forbid_extra_fields(tmp_path, monkeypatch):
    write_plugin(tmp_path, "plug_loose", """
        from pydantic import BaseModel
        from core.hookspecs import hookimpl

        class Loose(BaseModel):
            x: int = 0

        @hookimpl
        def register_tasks(register):
            register(name="loose", factory=dict, options=Loose)
    """)
    registry = make_registry(tmp_path, monkeypatch, {"loose": "plug_loose"})
    with pytest.raises(PluginError, match='extra="forbid"'):
        registry.load()


def test_a_hook_that_raises_is_reported_with_its_origin(tmp_path, monkeypatch):
    write_plugin(tmp_path, "plug_raise", """
        from core.hookspecs import hookimpl

        @hookimpl
        def register_tasks(register):
            raise RuntimeError("boom")
    """)
    registry = make_registry(tmp_path, monkeypatch, {"raiser": "plug_raise"})
    with pytest.raises(PluginError, match=r"\[tasks\] raiser.*boom"):
        registry.load()


def test_import_failure_names_the_plugin(tmp_path, monkeypatch):
    registry = make_registry(tmp_path, monkeypatch, {"ghost": "no_such_module_xyz"})
    with pytest.raises(PluginError, match="ghost.*failed to import"):
        registry.load()


def test_unknown_name_lists_valid_names():
    with pytest.raises(UnknownPluginError) as err:
        default_registry().get("embodiments", "ur6")
    assert "umi_gripper" in str(err.value) and "'ur6'" in str(err.value)


def test_env_var_restricts_the_loaded_set(monkeypatch):
    monkeypatch.setenv(ENV_RESTRICT, "umi_gripper,reach")
    registry = default_registry()
    assert registry.names("embodiments") == ["umi_gripper"]
    assert registry.names("tasks") == ["reach"]
    assert registry.names("policies") == []


def test_registries_do_not_share_state(tmp_path, monkeypatch):
    write_plugin(tmp_path, "plug_iso", PLUGIN_SOURCE.format(name="iso", module="plug_iso"))
    isolated = make_registry(tmp_path, monkeypatch, {"iso": "plug_iso"})
    assert isolated.names("tasks") == ["iso"]
    assert "iso" not in default_registry().names("tasks")


def test_malformed_plugins_toml(tmp_path):
    bad = tmp_path / "plugins.toml"
    bad.write_text("[tasks\nx = 1\n")
    with pytest.raises(Exception, match="malformed TOML"):
        Registry(plugins_toml=bad, entry_points=False).load()


def test_unknown_kind_in_plugins_toml(tmp_path):
    bad = tmp_path / "plugins.toml"
    bad.write_text('[robots]\nx = "os"\n')
    with pytest.raises(PluginError, match="unknown plugin kind"):
        Registry(plugins_toml=bad, entry_points=False).load()
