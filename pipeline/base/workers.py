"""A stage's seeds, each in its own forked worker (or one after another in this process): the
workers die with the stage, and every seed's files land together once all seeds succeeded, or
none does (pipeline.base.atomic's staging).

A worker writes its artifacts as temporary files and hands their names back; the stage renames
them into place only when no seed failed, so one seed's broken input leaves every seed's
artifacts (and the stage's metrics) as they were. A worker outlives nothing: on Linux it is
killed when its stage's process dies (PR_SET_PDEATHSIG), so a kill -9 of the stage renames
nothing into place; the temporary files such a kill leaves are removed by the next run that
writes beside them (pipeline.base.atomic.remove_stale).
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
from collections.abc import Callable
from concurrent.futures import CancelledError, ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any

from pipeline.base import atomic

PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent(parent: int) -> None:
    """A worker's initializer: SIGKILL when the process that started it dies."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # no libc to ask: the parent check below still holds
            pass
    if os.getppid() != parent:  # the stage died before the request took hold
        os._exit(1)


def staged_call(task: Callable[[int], Any], seed: int) -> tuple[Any, list[tuple[str, str]]]:
    """task(seed) with its writes held back: (its result, its staged files)."""
    with atomic.staged() as pairs:
        result = task(seed)
    return result, list(pairs)


def run_all(task: Callable[[int], Any], seeds: list[int], jobs: int,
            done: Callable[[], None] | None = None) -> dict[int, Any]:
    """{seed: task(seed)} in seed order (task picklable: a module-level function or a partial of one);
    every seed's writes are committed together after all succeeded; where one raises, the first
    error (in seed order) propagates and no seed's write lands. done() after each seed ends."""
    held: list[tuple[str, str]] = []
    results: dict[int, Any] = {}
    try:
        if jobs == 1:
            for seed in seeds:
                results[seed], pairs = staged_call(task, seed)
                held += pairs
                if done is not None:
                    done()
        else:
            error: BaseException | None = None
            # forked workers share the parent's imports
            with ProcessPoolExecutor(jobs, mp_context=get_context("fork"), initializer=die_with_parent,
                                     initargs=(os.getpid(),)) as pool:
                futures = {seed: pool.submit(staged_call, task, seed) for seed in seeds}
                for future in futures.values() if done is not None else ():
                    future.add_done_callback(lambda f: f.cancelled() or done())
                for seed, future in futures.items():
                    try:
                        results[seed], pairs = future.result()
                        held += pairs
                    except CancelledError:
                        continue
                    except BaseException as exc:  # noqa: BLE001 - re-raised below, once every worker is done
                        if error is None:
                            error = exc
                            for other in futures.values():  # seeds not yet started never start
                                other.cancel()
            if error is not None:
                raise error
    except BaseException:
        atomic.discard(held)
        raise
    atomic.commit(held)
    return results
