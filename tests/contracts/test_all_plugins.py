"""Every contract suite over every plugin entry of plugins.toml (and installed entry points).

Test ids read ``<kind>/<plugin>/<check>``, so ``pytest -k "ur5e and camera"`` selects one.
"""

from __future__ import annotations

import pytest

from core.registry import default_registry
from core.testing.checks import ALL_CHECKS
from core.testing.runner import CHECKS  # noqa: F401  (imports every check module)
from core.testing.subject import Subject

REGISTRY = default_registry()


def _cases():
    for kind in REGISTRY.kinds():
        for entry in REGISTRY.entries(kind):
            for chk in ALL_CHECKS[kind]:
                yield pytest.param(entry, chk, id=f"{kind}/{entry.name}/{chk.name}")


@pytest.mark.parametrize(("entry", "chk"), list(_cases()))
def test_contract(entry, chk):
    subject = Subject.build(entry, REGISTRY)
    if not chk.applies(subject):
        pytest.skip(f"{chk.name} does not apply to {entry.name}")
    chk(subject)
