"""Run configuration: one TOML file names every plugin of a run and its options.

Example (``configs/reach_umi_gripper.toml``)::

    [run]
    episodes = 3
    seed = 0
    output_dir = "runs/reach_umi_gripper"

    [embodiment]
    name = "umi_gripper"

    [odometry]
    name = "sim"

    [policy]
    name = "replay"
    options = { path = "tasks/reach/assets/reach_square.npz" }

    [task]
    name = "reach"
    options = { targets = "tasks/reach/assets/reach_square.npz" }

``[controller]`` may be left out: the embodiment's default controller is used. A
``[controller_options.NAME]`` table gives controller ``NAME``'s options whenever the run's body
runs it, its default or named: a config run zero-shot on several bodies (which replaces only the
embodiment line) so carries each body's controller settings, e.g. ``[controller_options.ik]
max_tcp_error_m = 0.006`` for a fixed arm and none for the legged robot's. Validation
happens in two stages, both before anything runs: the file's structure (:func:`load_config`),
then the plugin names, their options and the pairing of capabilities (:func:`resolve`).
Relative paths in options are relative to the current directory.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from core.errors import CompatibilityError, ConfigError, UnknownPluginError
from core.registry import BuildContext, PluginEntry, Registry
from core.runtime.safety import SafetyConfig
from core.tcp_response import TcpResponse
from core.toml_file import read_toml
from core.trajectory import Interpolation

logger = logging.getLogger(__name__)


class PluginChoice(BaseModel):
    """A plugin by name, with its options (validated by the plugin's own model)."""

    model_config = ConfigDict(extra="forbid")
    name: str
    options: dict[str, Any] = Field(default_factory=dict)


class RunSection(BaseModel):
    """How many episodes, which seeds, where outputs go."""

    model_config = ConfigDict(extra="forbid")
    episodes: int = Field(1, ge=1, description="number of episodes")
    seed: int = Field(0, description="seed of episode 0; episode k uses seed + k")
    output_dir: Path = Field(Path("runs/latest"), description="episode logs (MCAP) and summaries go here")
    log_mcap: bool = Field(True, description="write one MCAP log per episode")
    log_images: bool = Field(True, description="put camera frames into the MCAP log")
    episode_length_s: float | None = Field(None, gt=0, description="override the task's episode length [s]")
    smoothing_window_s: float = Field(0.1, ge=0, description="trajectory merge cross-fade [s] (push: 0.3)")
    trajectory_interpolation: Interpolation = Field(
        "linear", description="how the tracked trajectory runs between waypoints: 'linear' (UMI's interpolator) or "
        "'pchip' (positions and widths on a monotone cubic spline: no velocity steps at the waypoints)"
    )
    policy_latency_s: float = Field(0.0, ge=0, description="simulated policy inference time [s]")
    success_hold_s: float = Field(
        0.5, ge=0, description="the task's success counts as reached once its conditions have held this long [s]"
    )
    end_on_success: bool = Field(
        False, description="end an episode when its success is reached (an operator stopping the robot when the task "
        "is done); otherwise it runs to the time limit, where success is judged"
    )
    start_at_ready_pose: bool = Field(
        False, description="move the TCP to the task's ready pose before the policy starts (a policy trained on "
        "hand-held demonstrations, run on a robot that starts elsewhere; see core.runtime.ready_pose)"
    )
    hold_after_release_m: float | None = Field(
        None, gt=0, description="once the policy has closed the fingers on an object, opened them and withdrawn this far "
        "above where it let go [m], hold the TCP there for the rest of the episode (a pick-and-place is done; "
        "core.runtime.hold_after_release); unset: the policy runs to the time limit"
    )
    tcp_response_of: str | None = Field(
        None, description="an embodiment plugin (e.g. 'umi_gripper', the body the policy was trained on): every other "
        "embodiment's tracked target first runs through that body's TCP response (with its default options), so it "
        "follows the policy's trajectories as that body would (core.tcp_response); no effect on that embodiment itself"
    )


class RunConfig(BaseModel):
    """A whole run. ``controller`` defaults to the embodiment's default controller."""

    model_config = ConfigDict(extra="forbid")
    run: RunSection = Field(default_factory=RunSection)
    embodiment: PluginChoice
    controller: PluginChoice | None = None
    #: options by controller plugin name, used whenever the run's body runs that controller (its
    #: default or the one ``[controller]`` names); every name must be a registered controller
    controller_options: dict[str, dict[str, Any]] = Field(default_factory=dict)
    odometry: PluginChoice = Field(default_factory=lambda: PluginChoice(name="sim"))
    policy: PluginChoice
    task: PluginChoice
    #: safety-layer thresholds; unset fields take the embodiment's overrides, then the defaults
    safety: dict[str, Any] = Field(default_factory=dict)

    def with_run(self, **fields: Any) -> RunConfig:
        """This config with the given ``[run]`` fields replaced, validated as in a file."""
        try:
            run = RunSection.model_validate({**self.run.model_dump(), **fields})
        except ValidationError as exc:
            raise ConfigError(_format_validation(exc, "[run] override")) from None
        return self.model_copy(update={"run": run})


def _format_validation(exc: ValidationError, source: str) -> str:
    lines = [f"{source}: invalid run config:"]
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"])
        hint = ""
        if err["type"] == "extra_forbidden":
            hint = (
                " (unknown field: check its spelling; valid sections are run, embodiment, controller, "
                "controller_options, odometry, policy, task, safety)"
            )
        elif err["type"] == "missing":
            hint = " (required: add it to the file)"
        lines.append(f"  [{loc}] {err['msg']}{hint}")
    return "\n".join(lines)


def parse_config(data: dict[str, Any], source: str = "<config>") -> RunConfig:
    """Validate a parsed TOML table."""
    try:
        return RunConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_format_validation(exc, source)) from None


def load_config(path: str | Path) -> RunConfig:
    """Read and validate a run config file."""
    data = read_toml(path, "config file", "pass the path of a .toml run config (see configs/)")
    return parse_config(data, str(path))


@dataclass(frozen=True)
class ResolvedPlugin:
    entry: PluginEntry
    options: BaseModel

    def build(self, context: BuildContext) -> Any:
        return self.entry.resolve_factory()(self.options, context)


@dataclass(frozen=True)
class ResolvedRun:
    """Every plugin of a run found, its options validated and the pairing checked."""

    config: RunConfig
    embodiment: ResolvedPlugin
    controller: ResolvedPlugin
    odometry: ResolvedPlugin
    policy: ResolvedPlugin
    task: ResolvedPlugin
    #: the response the tracked target runs through (``[run] tcp_response_of``), None: none
    tcp_response: TcpResponse | None = None

    @property
    def tcp_response_of(self) -> str | None:
        """The embodiment whose response this run's body tracks through, None when it does not."""
        return self.config.run.tcp_response_of if self.tcp_response is not None else None


def _lookup(registry: Registry, kind: str, choice: PluginChoice, source: str) -> ResolvedPlugin:
    try:
        entry = registry.get(kind, choice.name)
    except UnknownPluginError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    return ResolvedPlugin(entry, entry.parse_options(choice.options, where=f"{source}: "))


def resolve(config: RunConfig, registry: Registry, source: str = "<config>") -> ResolvedRun:
    """Find every plugin, validate options, check capabilities. Nothing is simulated yet."""
    embodiment = _lookup(registry, "embodiments", config.embodiment, source)
    for name, options in config.controller_options.items():  # every table checked, not only the one used
        _lookup(registry, "controllers", PluginChoice(name=name, options=options), f"{source} [controller_options.{name}]")
    controller = _lookup(registry, "controllers", _controller_choice(config, embodiment, source), source)
    odometry = _lookup(registry, "odometry", config.odometry, source)
    policy = _lookup(registry, "policies", config.policy, source)
    task = _lookup(registry, "tasks", config.task, source)
    try:
        SafetyConfig.model_validate(config.safety)
    except ValidationError as exc:
        message = _format_validation(exc, source).replace("invalid run config", "invalid [safety] section")
        raise ConfigError(message) from None
    provided = embodiment.entry.capabilities
    for needer in (task, controller):
        missing = needer.entry.requires - provided
        if missing:
            names = ", ".join(sorted(c.value for c in missing))
            raise CompatibilityError(
                f"{source}: {needer.entry.kind[:-1]} {needer.entry.name!r} requires {names}, which embodiment "
                f"{embodiment.entry.name!r} does not provide (it provides: "
                f"{', '.join(sorted(c.value for c in provided)) or 'nothing'}); "
                "choose an embodiment that has it, e.g. one listed by `mobilize plugins list`"
            )
    response = _tcp_response(config, embodiment, registry, source)
    return ResolvedRun(config, embodiment, controller, odometry, policy, task, response)


def _controller_choice(config: RunConfig, embodiment: ResolvedPlugin, source: str) -> PluginChoice:
    """The controller the run's body runs: ``[controller]`` or the embodiment's default, with its
    ``[controller_options.NAME]`` table when there is one."""
    if config.controller is None:
        name = embodiment.build(BuildContext()).default_controller
        return PluginChoice(name=name, options=config.controller_options.get(name, {}))
    choice = config.controller
    table = config.controller_options.get(choice.name)
    if table is None:
        return choice
    if choice.options:
        raise ConfigError(
            f"{source}: the options of controller {choice.name!r} are given twice, in [controller] options and in "
            f"[controller_options.{choice.name}]; keep one of them"
        )
    return PluginChoice(name=choice.name, options=table)


def _tcp_response(config: RunConfig, embodiment: ResolvedPlugin, registry: Registry, source: str) -> TcpResponse | None:
    """The response ``[run] tcp_response_of`` names, or None (unset, or the run's own embodiment)."""
    name = config.run.tcp_response_of
    if name is None or name == embodiment.entry.name:
        return None
    reference = _lookup(registry, "embodiments", PluginChoice(name=name), f"{source} [run] tcp_response_of")
    response = reference.build(BuildContext()).tcp_response()
    if response is None:
        raise ConfigError(
            f"{source}: [run] tcp_response_of = {name!r}: that embodiment declares no TCP response (it tracks its "
            "targets stiffly, so there is nothing to reproduce); name a compliant body such as 'umi_gripper', or "
            "remove the option"
        )
    own = embodiment.build(BuildContext()).tcp_response()
    if own is not None:
        logger.warning(
            "%s: [run] tcp_response_of = %r on embodiment %r, which declares its own response (%s): the target runs "
            "through both, so this body trails it twice", source, name, embodiment.entry.name, own,
        )  # fmt: skip
    return response
