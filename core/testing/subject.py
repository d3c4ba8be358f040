"""What a contract check receives: the plugin under test and the fixtures around it.

A :class:`Subject` is built from a registry entry (``Subject.build(entry, registry)``): the
plugin is instantiated with its ``example_options``; controllers and tasks get a compatible
embodiment from the same registry, policies a task, so a third-party plugin is checked
against the built-ins.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from core.capabilities import Capability
from core.errors import PluginError
from core.registry import BuildContext, PluginEntry, Registry

#: the embodiment used to check controllers/tasks when several fit (first that fits wins)
PREFERRED_EMBODIMENTS = ("umi_gripper", "ur5e", "go2_arx5")


@dataclass
class Subject:
    entry: PluginEntry
    registry: Registry
    instance: Any
    embodiment: Any = None

    @classmethod
    def build(cls, entry: PluginEntry, registry: Registry) -> Subject:
        embodiment = None
        task_name = None
        if entry.kind in ("controllers", "tasks"):
            controller = entry.name if entry.kind == "controllers" else None
            embodiment = compatible_embodiment(registry, entry.requires, controller, entry.plugin)
        if entry.kind == "policies":
            task_name = "reach"
        context = BuildContext(embodiment=embodiment, task_name=task_name, seed=0)
        instance = entry.build(entry.example_options, context)
        if entry.kind == "embodiments":
            embodiment = instance
        return cls(entry, registry, instance, embodiment)


def compatible_embodiment(
    registry: Registry, requires: frozenset[Capability], controller: str | None = None, plugin: str = ""
) -> Any:
    """An embodiment from the registry that provides ``requires``.

    Preference: one whose default controller is ``controller``, then one from the same
    ``plugin``, then the built-ins in :data:`PREFERRED_EMBODIMENTS` order.
    """
    candidates = [e for e in registry.entries("embodiments") if requires <= e.capabilities]
    built = {e.name: e.build(e.example_options, BuildContext()) for e in candidates}

    def rank(e) -> tuple[int, int, int]:
        order = PREFERRED_EMBODIMENTS.index(e.name) if e.name in PREFERRED_EMBODIMENTS else 99
        return (built[e.name].default_controller != controller, e.plugin != plugin, order)

    for entry in sorted(candidates, key=rank):
        return built[entry.name]
    names = ", ".join(sorted(c.value for c in requires))
    raise PluginError(f"no loaded embodiment provides {names}; install one to check this plugin")
