"""Reading TOML files (run configs, training configs, ``plugins.toml``) with one kind of error,
and writing the plain tables the project resolves from them (a training config with its
``extends`` applied, kept beside the checkpoints)."""

from __future__ import annotations

import math
import re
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


def _string(text: str) -> str:
    """A TOML basic string: quote, backslash and control characters escaped."""
    escaped = ("\\" + c if c in '"\\' else f"\\u{ord(c):04x}" if ord(c) < 0x20 or ord(c) == 0x7F else c for c in text)
    return '"' + "".join(escaped) + '"'


def _bare_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else _string(key)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")) if not math.isfinite(v) else repr(v)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_bare_key(str(k))} = {_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def toml_text(table: dict[str, Any], header: str = "") -> str:
    """TOML text of ``table`` (scalars, strings, lists, nested tables); ``header`` becomes
    comment lines at the top. ``tomllib.loads`` of the text gives ``table`` back."""
    out = [f"# {line}".rstrip() for line in header.splitlines()]

    def emit(t: dict[str, Any], prefix: tuple[str, ...]) -> None:
        scalars = {k: v for k, v in t.items() if not isinstance(v, dict) or not v}
        tables = {k: v for k, v in t.items() if isinstance(v, dict) and v}
        if prefix and (scalars or not tables):
            out.append(f"\n[{'.'.join(_bare_key(k) for k in prefix)}]")
        out.extend(f"{_bare_key(str(k))} = {_value(v)}" for k, v in scalars.items())
        for k, v in tables.items():
            emit(v, (*prefix, str(k)))

    emit(table, ())
    return "\n".join(out).lstrip("\n") + "\n"
