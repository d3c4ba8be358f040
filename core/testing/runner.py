"""Run contract checks: one-call checkers and subclassable test bases."""

from __future__ import annotations

import traceback
from typing import Any, ClassVar

from core.errors import MobilizeError
from core.registry import PluginEntry, Registry, default_registry
from core.testing import controller as _controller  # noqa: F401  (registers the checks)
from core.testing import embodiment as _embodiment  # noqa: F401
from core.testing import odometry as _odometry  # noqa: F401
from core.testing import policy as _policy  # noqa: F401
from core.testing import task as _task  # noqa: F401
from core.testing.checks import ALL_CHECKS, Check
from core.testing.subject import Subject

#: kind -> the checks that apply to plugins of that kind
CHECKS: dict[str, list[Check]] = ALL_CHECKS


class ContractFailure(MobilizeError, AssertionError):
    """One or more contract checks failed (the message lists each with its reason)."""


def run_checks(
    entry: PluginEntry,
    registry: Registry,
    expected_failures: dict[str, str] | None = None,
    select: str | None = None,
) -> dict[str, str]:
    """Run every applicable check; returns ``{check name: "passed" | "skipped: ..." | "xfail: ..."}``.

    Raises :class:`ContractFailure` listing unexpected failures, and checks listed in
    ``expected_failures`` that passed (so the list is kept honest).
    """
    expected = dict(expected_failures or {})
    unknown = set(expected) - {c.name for c in CHECKS[entry.kind]}
    if unknown:
        raise ContractFailure(f"expected_failures names unknown checks {sorted(unknown)}")
    outcomes: dict[str, str] = {}
    failures: list[str] = []
    for chk in CHECKS[entry.kind]:
        if select and select not in chk.name:
            continue
        subject = Subject.build(entry, registry)
        if not chk.applies(subject):
            outcomes[chk.name] = "skipped: not applicable"
            continue
        try:
            chk(subject)
        except Exception as exc:  # a check's failure, or the plugin raising inside it
            if chk.name in expected:
                outcomes[chk.name] = f"xfail: {expected[chk.name]}"
            else:
                detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
                failures.append(f"{chk.name}: {detail}")
                outcomes[chk.name] = f"FAILED: {detail}"
        else:
            if chk.name in expected:
                failures.append(f"{chk.name}: passed but is listed in expected_failures ({expected[chk.name]})")
            outcomes[chk.name] = "passed"
    if failures:
        raise ContractFailure(
            f"{entry.kind[:-1] if entry.kind != 'odometry' else 'odometry'} plugin {entry.name!r} ({entry.origin}) "
            "failed its contract:\n  " + "\n  ".join(failures)
        )
    return outcomes


def _entry(kind: str, plugin: str | PluginEntry, registry: Registry | None) -> tuple[PluginEntry, Registry]:
    registry = registry or default_registry()
    entry = plugin if isinstance(plugin, PluginEntry) else registry.get(kind, plugin)
    return entry, registry


def check_plugin(kind: str, plugin: str | PluginEntry, expected_failures=None, registry=None) -> dict[str, str]:
    entry, registry = _entry(kind, plugin, registry)
    return run_checks(entry, registry, expected_failures)


def check_embodiment(plugin, expected_failures=None, registry=None) -> dict[str, str]:
    """Run the embodiment suite on a registered plugin (name or entry)."""
    return check_plugin("embodiments", plugin, expected_failures, registry)


def check_controller(plugin, expected_failures=None, registry=None) -> dict[str, str]:
    """Run the controller suite (with a compatible registered embodiment)."""
    return check_plugin("controllers", plugin, expected_failures, registry)


def check_odometry(plugin, expected_failures=None, registry=None) -> dict[str, str]:
    """Run the odometry suite."""
    return check_plugin("odometry", plugin, expected_failures, registry)


def check_policy(plugin, expected_failures=None, registry=None) -> dict[str, str]:
    """Run the policy suite."""
    return check_plugin("policies", plugin, expected_failures, registry)


def check_task(plugin, expected_failures=None, registry=None) -> dict[str, str]:
    """Run the task suite (with a compatible registered embodiment)."""
    return check_plugin("tasks", plugin, expected_failures, registry)


class _ContractBase:
    """Subclass with ``plugin_name`` (and optionally ``expected_failures``); pytest collects
    one ``test_<check>`` method per check of the kind."""

    kind: ClassVar[str]
    plugin_name: ClassVar[str]
    expected_failures: ClassVar[dict[str, str]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "kind" in cls.__dict__:
            return  # the per-kind bases below
        for chk in CHECKS[cls.kind]:
            setattr(cls, f"test_{chk.name}", _make_test(chk))

    @classmethod
    def registry(cls) -> Registry:
        return default_registry()


def _make_test(chk: Check):
    def test(self) -> None:
        import pytest

        registry = self.registry()
        entry = registry.get(self.kind, self.plugin_name)
        subject = Subject.build(entry, registry)
        if not chk.applies(subject):
            pytest.skip(f"{chk.name} does not apply to {entry.name}")
        if chk.name in self.expected_failures:
            pytest.xfail(self.expected_failures[chk.name])
        chk(subject)

    test.__name__ = f"test_{chk.name}"
    test.__doc__ = chk.function.__doc__
    return test


class EmbodimentContract(_ContractBase):
    kind = "embodiments"


class ControllerContract(_ContractBase):
    kind = "controllers"


class OdometryContract(_ContractBase):
    kind = "odometry"


class PolicyContract(_ContractBase):
    kind = "policies"


class TaskContract(_ContractBase):
    kind = "tasks"
