"""Run configs: structure, plugin names, options, capability pairing, all before anything runs."""

from __future__ import annotations

import pytest

from core.capabilities import Capability
from core.config import load_config, parse_config, resolve
from core.errors import CompatibilityError, ConfigError
from core.registry import default_registry

GOOD = """
[run]
episodes = 2
seed = 5

[embodiment]
name = "umi_gripper"

[policy]
name = "replay"
options = { path = "tasks/reach/assets/reach_square.npz" }

[task]
name = "reach"
options = { targets = "tasks/reach/assets/reach_square.npz" }
"""


def write(tmp_path, text: str):
    path = tmp_path / "run.toml"
    path.write_text(text)
    return path


def test_good_config_resolves_with_default_controller_and_odometry(tmp_path):
    cfg = load_config(write(tmp_path, GOOD))
    resolved = resolve(cfg, default_registry())
    assert cfg.run.episodes == 2 and cfg.run.seed == 5
    assert resolved.controller.entry.name == "pose_servo"  # the embodiment's default
    assert resolved.odometry.entry.name == "sim"


def test_shipped_configs_all_resolve():
    from pathlib import Path

    registry = default_registry()
    configs = sorted(Path("configs").glob("*.toml"))
    assert configs, "configs/ must ship example run configs"
    for path in configs:
        resolve(load_config(path), registry, source=str(path))


@pytest.mark.parametrize("task", ["cup", "push", "toss"])
def test_zero_shot_configs_change_only_the_body(task):
    """``configs/<task>_<body>.toml`` equals ``<task>_umi_gripper.toml`` but for the embodiment
    and controller sections (and where its logs go)."""
    import tomllib
    from pathlib import Path

    def sections(path: Path) -> dict:
        d = tomllib.loads(path.read_text())
        d.get("run", {}).pop("output_dir", None)
        return {k: v for k, v in d.items() if k not in ("embodiment", "controller")}

    reference = Path(f"configs/{task}_umi_gripper.toml")
    bodies = [e.name for e in default_registry().entries("embodiments") if e.name != "umi_gripper"]
    others = [p for p in (Path(f"configs/{task}_{b}.toml") for b in bodies) if p.exists()]
    assert others, f"no zero-shot configs for {task}"
    for path in others:
        assert sections(path) == sections(reference), path


def test_missing_file_names_it(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "nope.toml")


def test_malformed_toml_names_file_and_line(tmp_path):
    path = write(tmp_path, "[run\nepisodes = 1\n")
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert str(path) in str(err.value) and "line 1" in str(err.value)


def test_unknown_section_is_refused(tmp_path):
    with pytest.raises(ConfigError, match=r"\[robot\].*unknown field"):
        load_config(write(tmp_path, GOOD + '\n[robot]\nname = "x"\n'))


def test_missing_required_section(tmp_path):
    text = GOOD.replace('[task]\nname = "reach"\noptions = { targets = "tasks/reach/assets/reach_square.npz" }\n', "")
    with pytest.raises(ConfigError, match=r"\[task\].*required"):
        load_config(write(tmp_path, text))


def test_wrong_type_in_run_section(tmp_path):
    with pytest.raises(ConfigError, match=r"\[run.episodes\]"):
        load_config(write(tmp_path, GOOD.replace("episodes = 2", 'episodes = "two"')))


@pytest.mark.parametrize(
    "line, field",
    [("success_hold_s = -0.5", "run.success_hold_s"), ('end_on_success = "sometimes"', "run.end_on_success"),
     ('trajectory_interpolation = "cubic"', "run.trajectory_interpolation")],
)
def test_bad_run_options_name_the_field(tmp_path, line, field):
    with pytest.raises(ConfigError, match=rf"\[{field}\]"):
        load_config(write(tmp_path, GOOD.replace("seed = 5", f"seed = 5\n{line}")))


def test_run_options_default_to_the_time_limit_and_linear_interpolation(tmp_path):
    run = load_config(write(tmp_path, GOOD)).run
    assert not run.end_on_success and run.success_hold_s == 0.5 and run.trajectory_interpolation == "linear"
    run = load_config(write(tmp_path, GOOD.replace("seed = 5", "seed = 5\nend_on_success = true"))).run
    assert run.end_on_success


def test_with_run_replaces_run_fields_and_validates_them(tmp_path):
    config = load_config(write(tmp_path, GOOD))
    assert config.with_run(seed=1000).run.seed == 1000 and config.run.seed == 5
    assert config.with_run(seed=1000).run.episodes == 2
    expected = r"(?s)\[run\] override: invalid run config:.*\[episodes\] Input should be greater than or equal to 1"
    with pytest.raises(ConfigError, match=expected):
        config.with_run(episodes=0)


def test_tcp_response_of_takes_the_named_body_s_response_for_the_other_bodies(tmp_path):
    from embodiments.umi_gripper.embodiment import UmiGripper

    text = GOOD.replace("seed = 5", 'seed = 5\ntcp_response_of = "umi_gripper"')
    config = load_config(write(tmp_path, text))
    assert resolve(config, default_registry()).tcp_response is None  # the named body itself: unchanged
    ur5e = config.model_copy(update={"embodiment": config.embodiment.model_copy(update={"name": "ur5e"})})
    assert resolve(ur5e, default_registry()).tcp_response == UmiGripper().tcp_response()
    assert resolve(load_config(write(tmp_path, GOOD)), default_registry()).tcp_response is None  # off by default


def test_tcp_response_of_on_a_body_with_its_own_response_is_warned_about(tmp_path, caplog):
    """A compliant body other than the named one would trail its target twice."""
    import logging

    from core.config import ResolvedPlugin, _tcp_response
    from core.registry import PluginEntry
    from embodiments.umi_gripper.config import UmiGripperOptions
    from embodiments.umi_gripper.embodiment import UmiGripper

    soft = PluginEntry(kind="embodiments", name="soft_hand", factory=lambda o, c: UmiGripper(o, c),
                       options=UmiGripperOptions, origin="test", capabilities=UmiGripper.capabilities)  # fmt: skip
    config = load_config(write(tmp_path, GOOD.replace("seed = 5", 'seed = 5\ntcp_response_of = "umi_gripper"')))
    with caplog.at_level(logging.WARNING, logger="core.config"):
        response = _tcp_response(config, ResolvedPlugin(soft, UmiGripperOptions()), default_registry(), "run.toml")
    assert response == UmiGripper().tcp_response()
    assert "'soft_hand', which declares its own response" in caplog.text and "trails it twice" in caplog.text


def test_tcp_response_of_a_stiff_or_unknown_body_is_refused(tmp_path):
    text = GOOD.replace("seed = 5", 'seed = 5\ntcp_response_of = "ur5e"')
    with pytest.raises(ConfigError, match=r"(?s)tcp_response_of = 'ur5e'.*declares no TCP response.*umi_gripper"):
        resolve(load_config(write(tmp_path, text)), default_registry(), source="run.toml")
    text = GOOD.replace("seed = 5", 'seed = 5\ntcp_response_of = "umi_grippr"')
    with pytest.raises(ConfigError, match=r"(?s)run.toml \[run\] tcp_response_of.*umi_grippr.*umi_gripper"):
        resolve(load_config(write(tmp_path, text)), default_registry(), source="run.toml")


IK_TABLE = "\n[controller_options.ik]\nmax_tcp_error_m = 0.006\n"


def test_controller_options_go_to_the_controller_each_body_runs(tmp_path):
    """A zero-shot run replaces only the embodiment line: the UR5e's default ``ik`` then gets
    its table, the gripper's ``pose_servo`` (no table) its defaults."""
    from core.runtime.zero_shot import on_embodiment

    config = load_config(write(tmp_path, GOOD + IK_TABLE))
    gripper = resolve(config, default_registry())
    assert gripper.controller.entry.name == "pose_servo" and gripper.controller.options.lead_s == 0.0
    ur5e = resolve(on_embodiment(config, "ur5e"), default_registry())
    assert ur5e.controller.entry.name == "ik" and ur5e.controller.options.max_tcp_error_m == 0.006
    plain = resolve(on_embodiment(load_config(write(tmp_path, GOOD)), "ur5e"), default_registry())
    assert plain.controller.options.max_tcp_error_m is None


def test_controller_options_go_to_a_named_controller_and_may_not_be_given_twice(tmp_path):
    ur5e = GOOD.replace('name = "umi_gripper"', 'name = "ur5e"')
    named = ur5e + '\n[controller]\nname = "ik"\n' + IK_TABLE
    assert resolve(load_config(write(tmp_path, named)), default_registry()).controller.options.max_tcp_error_m == 0.006
    twice = ur5e + '\n[controller]\nname = "ik"\noptions = { rate_hz = 125.0 }\n' + IK_TABLE
    with pytest.raises(ConfigError, match=r"(?s)run.toml.*controller 'ik'.*given twice.*\[controller_options.ik\].*keep one"):
        resolve(load_config(write(tmp_path, twice)), default_registry(), source="run.toml")


def test_every_controller_options_table_is_checked_even_when_unused(tmp_path):
    """A typo in a table the gripper does not use is still an error, naming the table."""
    unknown = GOOD + "\n[controller_options.ikk]\nmax_tcp_error_m = 0.006\n"
    with pytest.raises(ConfigError, match=r"(?s)run.toml \[controller_options.ikk\].*ikk.*\bik\b"):
        resolve(load_config(write(tmp_path, unknown)), default_registry(), source="run.toml")
    bad = GOOD + "\n[controller_options.ik]\nmax_tcp_error_m = -1.0\n"
    with pytest.raises(ConfigError, match=r"(?s)\[controller_options.ik\].*max_tcp_error_m"):
        resolve(load_config(write(tmp_path, bad)), default_registry(), source="run.toml")
    misspelt = GOOD + "\n[controller_options.ik]\nmax_tcp_eror_m = 0.006\n"
    with pytest.raises(ConfigError, match="max_tcp_eror_m"):
        resolve(load_config(write(tmp_path, misspelt)), default_registry(), source="run.toml")


def test_unknown_plugin_lists_valid_names(tmp_path):
    cfg = load_config(write(tmp_path, GOOD.replace('name = "umi_gripper"', 'name = "umi_grippr"')))
    with pytest.raises(ConfigError) as err:
        resolve(cfg, default_registry(), source="run.toml")
    assert "umi_grippr" in str(err.value) and "umi_gripper" in str(err.value) and "run.toml" in str(err.value)


def test_option_of_wrong_type_names_plugin_and_field(tmp_path):
    text = GOOD.replace('name = "umi_gripper"', 'name = "umi_gripper"\noptions = { max_force = "strong" }')
    cfg = load_config(write(tmp_path, text))
    with pytest.raises(ConfigError) as err:
        resolve(cfg, default_registry())
    msg = str(err.value)
    assert "umi_gripper" in msg and "max_force" in msg and "valid options" in msg


def test_unknown_option_is_refused(tmp_path):
    text = GOOD.replace('name = "umi_gripper"', 'name = "umi_gripper"\noptions = { max_forse = 3.0 }')
    with pytest.raises(ConfigError, match="max_forse"):
        resolve(load_config(write(tmp_path, text)), default_registry())


def test_capability_mismatch_is_refused_before_running(tmp_path):
    """A task needing a capability the embodiment lacks is refused, naming the capability."""
    from core.registry import PluginEntry

    registry = default_registry()
    registry.load()
    reach = registry.get("tasks", "reach")
    registry._entries["tasks"]["reach"] = PluginEntry(
        kind="tasks", name="reach", factory=reach.factory, options=reach.options, origin=reach.origin,
        requires=frozenset({Capability.LEGGED}),
    )
    cfg = parse_config(
        {"embodiment": {"name": "umi_gripper"}, "policy": {"name": "replay", "options": {"path": "x"}},
         "task": {"name": "reach", "options": {"targets": "x"}}}
    )
    with pytest.raises(CompatibilityError) as err:
        resolve(cfg, registry)
    assert "legged" in str(err.value) and "umi_gripper" in str(err.value)
