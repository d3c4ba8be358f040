"""Episodes side by side: ``--jobs N`` worker processes, and the one way they are run.

:func:`ordered_in_workers` calls a module-level function for each item in fresh worker
processes (spawned, not forked: no thread pool, GL context or open file is shared) and yields
the results in the items' order. Kept apart from :mod:`core.runtime.run` so that building the
command line imports nothing heavy.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import pickle
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

T = TypeVar("T")


def ordered_in_workers(function: Callable[..., T], calls: Sequence[tuple[Any, ...]], jobs: int) -> Iterator[T]:
    """``function(*args)`` for each ``args`` of ``calls``, yielded in that order; with ``jobs > 1``
    in that many worker processes (``function`` and its arguments must pickle), at most
    ``2 jobs`` calls from the one yielded next on, so the workers stay busy while a long one is
    awaited and few finished results wait in memory. An error in a call is raised here, the calls
    not yet started are cancelled; a worker that dies is a ``RuntimeError`` saying what may have
    killed it. A call that cannot be sent (a lambda in it) is refused before any worker starts."""
    if jobs < 1:
        raise ValueError(f"jobs must be at least 1, got {jobs}")
    if jobs == 1 or len(calls) <= 1:
        for args in calls:
            yield function(*args)
        return
    try:
        pickle.dumps((function, calls[0]))
    except (pickle.PicklingError, TypeError, AttributeError) as exc:
        raise ValueError(
            f"jobs = {jobs} sends each call to a worker process, but this one cannot be pickled ({exc}): give plugin "
            "factories as 'module:attr' names or module-level functions (not lambdas or local functions), or run "
            "with jobs = 1"
        ) from None
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(jobs, len(calls)), mp_context=context) as pool:
        pending: dict[int, Future] = {}
        submitted = 0
        try:
            for k in range(len(calls)):
                while submitted < len(calls) and submitted < k + 2 * jobs:
                    pending[submitted] = pool.submit(function, *calls[submitted])
                    submitted += 1
                try:
                    result = pending.pop(k).result()
                except BrokenProcessPool:
                    raise RuntimeError(
                        "a worker process stopped abruptly: it was killed (out of memory?) or could not start (a "
                        "script read from standard input cannot be imported again by its workers: save it to a "
                        "file); run with jobs = 1 to see the error in this process"
                    ) from None
                yield result
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise


def add_jobs_argument(parser: argparse.ArgumentParser) -> None:
    """``--jobs N``: episodes side by side in N worker processes (:func:`ordered_in_workers`)."""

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
