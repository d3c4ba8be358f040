"""Reading TOML files (run configs, training configs, ``plugins.toml``) with one kind of error."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from core.errors import ConfigError


def read_toml(path: str | Path, what: str, hint: str = "") -> dict[str, Any]:
    """The parsed table of ``path``; a missing file or bad syntax is a :class:`ConfigError`
    naming ``what`` the file should be, ``hint`` (where to find examples) and the bad line."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{what} {path} does not exist" + (f"; {hint}" if hint else ""))
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: malformed TOML: {exc}; fix the syntax at that line") from None
