"""The plugin registry: loads built-in and third-party plugins, validates their entries.

Loading is lazy (on first use), happens once per :class:`Registry` instance, and is strict:

* built-ins come from ``plugins.toml`` (``[kind] name = "module"`` or ``"module:object"``);
  third-party plugins from the ``mobilize.plugins`` entry-point group; both take the same path;
* a plugin whose hook implementation is not one of :mod:`core.hookspecs` is rejected
  (``pluggy``'s ``check_pending``), as is an entry whose options model does not forbid extra
  fields, and a duplicate name (the message names both origins);
* the environment variable ``MOBILIZE_PLUGINS`` (comma-separated plugin names, as in
  ``plugins.toml`` keys or entry-point names) restricts the loaded set.

There is no global registry: :func:`default_registry` builds a fresh one per call unless the
caller keeps it, so tests never leak plugins into each other.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pluggy
from pydantic import BaseModel, ConfigDict, ValidationError

from core import hookspecs
from core.capabilities import Capability
from core.errors import ConfigError, PluginError, UnknownPluginError
from core.toml_file import read_toml

ENTRY_POINT_GROUP = "mobilize.plugins"
ENV_RESTRICT = "MOBILIZE_PLUGINS"
#: plugins.toml shipped at the project root (next to the packages)
BUILTIN_PLUGINS_TOML = Path(__file__).resolve().parent.parent / "plugins.toml"


class NoOptions(BaseModel):
    """Options model of a plugin that takes none."""

    model_config = ConfigDict(extra="forbid")


@dataclass(frozen=True)
class BuildContext:
    """What a factory may need besides its options.

    ``embodiment``: the run's embodiment (controllers use its model); ``task_name``: the
    task the plugin will serve; ``seed``: the episode seed; ``run_dir``: where outputs go.
    """

    embodiment: Any = None
    task_name: str | None = None
    seed: int = 0
    run_dir: Path | None = None


@dataclass(frozen=True)
class PluginEntry:
    """One registered plugin: a typed record, all data, nothing instantiated."""

    kind: str
    name: str
    factory: str | Callable[..., Any]
    options: type[BaseModel]
    origin: str
    #: the plugin (plugins.toml key or entry-point name) that registered the entry
    plugin: str = ""
    summary: str = ""
    capabilities: frozenset[Capability] = frozenset()
    requires: frozenset[Capability] = frozenset()
    #: options the contract suite builds the plugin with (required options, loopback ports)
    example_options: dict[str, Any] = field(default_factory=dict)

    def resolve_factory(self) -> Callable[..., Any]:
        """Import the factory (``"module:attr"``) or return the callable."""
        if callable(self.factory):
            return self.factory
        module_name, _, attr = self.factory.partition(":")
        try:
            obj: Any = importlib.import_module(module_name)
            for part in attr.split(".") if attr else []:
                obj = getattr(obj, part)
        except (ImportError, AttributeError) as exc:
            raise PluginError(
                f"{self.kind} plugin {self.name!r} (from {self.origin}) names factory {self.factory!r}, "
                f"which cannot be imported: {exc}"
            ) from exc
        return obj

    def parse_options(self, raw: dict[str, Any] | None, where: str = "") -> BaseModel:
        """Validate raw options; errors name the plugin, the field and the problem."""
        try:
            return self.options.model_validate(raw or {})
        except ValidationError as exc:
            lines = []
            for err in exc.errors():
                loc = ".".join(str(p) for p in err["loc"]) or "(options)"
                lines.append(f"  {loc}: {err['msg']}")
            fields = ", ".join(self.options.model_fields) or "none"
            raise ConfigError(
                f"{where}invalid options for {self.kind} plugin {self.name!r}:\n"
                + "\n".join(lines)
                + f"\n  valid options: {fields}"
            ) from None

    def build(self, raw_options: dict[str, Any] | None = None, context: BuildContext | None = None) -> Any:
        """Validate the options and call the factory."""
        options = self.parse_options(raw_options)
        return self.resolve_factory()(options, context or BuildContext())


@dataclass
class Registry:
    """All loaded plugins, by kind and name. Build with :func:`default_registry`."""

    plugins_toml: Path | None = BUILTIN_PLUGINS_TOML
    entry_points: bool = True
    restrict: frozenset[str] | None = None
    _entries: dict[str, dict[str, PluginEntry]] = field(default_factory=dict)
    _loaded: bool = False
    _plugins: dict[str, str] = field(default_factory=dict)  # origin -> plugin name

    # --- loading ------------------------------------------------------------------------

    def _sources(self) -> list[tuple[str, str, Callable[[], Any]]]:
        """``(plugin name, origin, loader)`` for every plugin to load."""
        sources: list[tuple[str, str, Callable[[], Any]]] = []
        if self.plugins_toml is not None:
            path = Path(self.plugins_toml)
            table = read_toml(path, "plugin list")
            for kind, names in table.items():
                if kind not in hookspecs.KINDS:
                    raise PluginError(f"{path}: unknown plugin kind [{kind}]; valid kinds: {', '.join(hookspecs.KINDS)}")
                for name, target in names.items():
                    sources.append((name, f"{path.name} [{kind}] {name}", _importer(str(target))))
        if self.entry_points:
            for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
                dist = ep.dist.name if ep.dist else "?"
                sources.append((ep.name, f"entry point {ep.name!r} of {dist}", ep.load))
        return sources

    def load(self) -> None:
        """Load every plugin once (idempotent)."""
        if self._loaded:
            return
        restrict = self.restrict
        if restrict is None and os.environ.get(ENV_RESTRICT):
            restrict = frozenset(n.strip() for n in os.environ[ENV_RESTRICT].split(",") if n.strip())
        pm = pluggy.PluginManager(hookspecs.PROJECT)
        pm.add_hookspecs(hookspecs)
        for name, origin, loader in self._sources():
            if restrict is not None and name not in restrict:
                continue
            try:
                obj = loader()
            except Exception as exc:
                raise PluginError(f"plugin {name!r} ({origin}) failed to import: {exc!r}") from exc
            if pm.is_registered(obj):
                continue  # one module listed under several kinds registers once
            try:
                pm.register(obj, name=origin)
            except ValueError as exc:
                raise PluginError(f"plugin {name!r} ({origin}) could not be registered: {exc}") from exc
            self._plugins[origin] = name
        try:
            pm.check_pending()
        except pluggy.PluginValidationError as exc:
            raise PluginError(f"{exc}; valid hooks: {', '.join(hookspecs.KINDS.values())}") from None
        for kind, hook_name in hookspecs.KINDS.items():
            self._entries.setdefault(kind, {})
            for impl in getattr(pm.hook, hook_name).get_hookimpls():
                origin = impl.plugin_name
                try:
                    impl.function(register=self._register_callback(kind, origin, self._plugins[origin]))
                except PluginError:
                    raise
                except Exception as exc:
                    raise PluginError(f"plugin {origin} raised in {hook_name}: {exc!r}") from exc
        self._loaded = True

    def _register_callback(self, kind: str, origin: str, plugin: str) -> Callable[..., None]:
        def register(
            name: str,
            factory: str | Callable[..., Any],
            options: type[BaseModel] = NoOptions,
            summary: str = "",
            capabilities: frozenset[Capability] = frozenset(),
            requires: frozenset[Capability] = frozenset(),
            example_options: dict[str, Any] | None = None,
        ) -> None:
            if not isinstance(name, str) or not name.isidentifier():
                raise PluginError(f"{origin}: {kind} name {name!r} must be a Python identifier")
            if not (isinstance(options, type) and issubclass(options, BaseModel)):
                raise PluginError(f"{origin}: options of {kind} {name!r} must be a pydantic model class")
            if options.model_config.get("extra") != "forbid":
                raise PluginError(
                    f"{origin}: options model {options.__name__} of {kind} {name!r} must set "
                    'model_config = ConfigDict(extra="forbid") so typos in configs are caught'
                )
            existing = self._entries[kind].get(name)
            if existing is not None:
                raise PluginError(
                    f"duplicate {kind} plugin name {name!r}: registered by {existing.origin} and by {origin}; "
                    f"rename one, or restrict the loaded set with {ENV_RESTRICT}"
                )
            self._entries[kind][name] = PluginEntry(
                kind=kind, name=name, factory=factory, options=options, origin=origin, plugin=plugin, summary=summary,
                capabilities=frozenset(Capability(c) for c in capabilities),
                requires=frozenset(Capability(c) for c in requires),
                example_options=dict(example_options or {}),
            )

        return register

    # --- queries ------------------------------------------------------------------------

    def kinds(self) -> tuple[str, ...]:
        return tuple(hookspecs.KINDS)

    def names(self, kind: str) -> list[str]:
        self.load()
        self._check_kind(kind)
        return sorted(self._entries[kind])

    def entries(self, kind: str | None = None) -> list[PluginEntry]:
        self.load()
        kinds = [kind] if kind else list(hookspecs.KINDS)
        for k in kinds:
            self._check_kind(k)
        return [self._entries[k][n] for k in kinds for n in sorted(self._entries[k])]

    def get(self, kind: str, name: str) -> PluginEntry:
        self.load()
        self._check_kind(kind)
        try:
            return self._entries[kind][name]
        except KeyError:
            valid = ", ".join(sorted(self._entries[kind])) or "none are loaded"
            raise UnknownPluginError(
                f"unknown {kind[:-1] if kind.endswith('s') else kind} plugin {name!r}; valid names: {valid}. "
                f"Install the plugin or check {ENV_RESTRICT}."
            ) from None

    def find(self, name: str) -> list[PluginEntry]:
        """Entries named ``name``, or registered by the plugin ``name`` (``plugins check NAME``)."""
        self.load()
        return [e for k in hookspecs.KINDS for e in self._entries[k].values() if name in (e.name, e.plugin)]

    def _check_kind(self, kind: str) -> None:
        if kind not in hookspecs.KINDS:
            raise PluginError(f"unknown plugin kind {kind!r}; valid kinds: {', '.join(hookspecs.KINDS)}")


def _importer(target: str) -> Callable[[], Any]:
    module_name, _, attr = target.partition(":")

    def load() -> Any:
        obj: Any = importlib.import_module(module_name)
        return getattr(obj, attr) if attr else obj

    return load


def default_registry(**kwargs: Any) -> Registry:
    """A fresh registry over ``plugins.toml`` and the installed entry points."""
    return Registry(**kwargs)
