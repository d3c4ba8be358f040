"""The one rich console factory: tables stay readable when output goes to a file or a CI log."""

from __future__ import annotations

from rich.console import Console

#: width used when stdout is not a terminal (rich would otherwise assume 80 columns)
NON_TERMINAL_WIDTH = 140


def make_console() -> Console:
    console = Console()
    if not console.is_terminal:
        console = Console(width=NON_TERMINAL_WIDTH)
    return console
