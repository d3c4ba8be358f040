"""``--jobs N``: how many worker processes run a command's episodes side by side.

Kept apart from :mod:`core.runtime.run` so that building the command line imports nothing heavy.
"""

from __future__ import annotations

import argparse
import os


def add_jobs_argument(parser: argparse.ArgumentParser) -> None:
    """``--jobs N``: episodes side by side in N worker processes (:func:`core.runtime.run.run_episodes`)."""

    def positive(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = 0
        if value < 1:
            raise argparse.ArgumentTypeError(f"--jobs takes a whole number of processes, 1 or more; got {text!r}")
        return value

    parser.add_argument(
        "--jobs", type=positive, default=1, metavar="N",
        help="run the episodes in N worker processes side by side (about one per free CPU core; the results "
        "are the same as with 1, episode for episode)",
    )


def available_cores() -> int:
    """CPU cores this process may run on (its affinity where the system has one): the ``jobs``
    that keeps every core busy without two episodes sharing one."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)
