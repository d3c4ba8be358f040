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
            embodiment = compatible_embodiment(registry, entry.requires)
        if entry.kind == "policies":
            task_name = "reach"
        context = BuildContext(embodiment=embodiment, task_name=task_name, seed=0)
        instance = entry.build(entry.example_options, context)
        if entry.kind == "embodiments":
            embodiment = instance
        return cls(entry, registry, instance, embodiment)


def compatible_embodiment(registry: Registry, requires: frozenset[Capability]) -> Any:
    """An embodiment instance from the registry that provides ``requires``."""
    entries = registry.entries("embodiments")
    ranked = sorted(entries, key=lambda e: PREFERRED_EMBODIMENTS.index(e.name) if e.name in PREFERRED_EMBODIMENTS else 99)
    for entry in ranked:
        if requires <= entry.capabilities:
            return entry.build(entry.example_options, BuildContext())
    names = ", ".join(sorted(c.value for c in requires))
    raise PluginError(f"no loaded embodiment provides {names}; install one to check this plugin")
