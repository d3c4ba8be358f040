"""The ``@check`` decorator and the per-kind check lists.

A check is a function ``check_<what>(subject) -> None`` that raises ``AssertionError`` with a
message saying what was expected. ``@check("embodiments", when=Capability.GRIPPER)`` files it
under a kind, optionally only for plugins whose embodiment has a capability.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from core.capabilities import Capability

ALL_CHECKS: dict[str, list[Check]] = {
    "embodiments": [],
    "controllers": [],
    "odometry": [],
    "policies": [],
    "tasks": [],
}


@dataclass(frozen=True)
class Check:
    name: str
    kind: str
    function: Callable
    when: Capability | None = None
    only_if: Callable | None = None

    def applies(self, subject) -> bool:
        if self.only_if is not None and not self.only_if(subject):
            return False
        if self.when is None:
            return True
        emb = subject.embodiment
        return emb is not None and self.when in emb.capabilities

    def __call__(self, subject) -> None:
        self.function(subject)


def check(
    kind: str, when: Capability | None = None, only_if: Callable | None = None
) -> Callable[[Callable], Callable]:
    """File a check under ``kind``; ``when``/``only_if`` restrict the plugins it applies to."""

    def decorate(fn: Callable) -> Callable:
        if not fn.__name__.startswith("check_"):
            raise ValueError(f"check functions are named check_<what>, got {fn.__name__}")
        ALL_CHECKS[kind].append(Check(fn.__name__, kind, fn, when, only_if))
        return fn

    return decorate
