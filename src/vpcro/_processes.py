"""Worker processes on this machine: how many to use, and work mapped over them in order."""

from __future__ import annotations

import multiprocessing
import os
import threading
from collections import deque
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable, Iterable, Iterator, TypeVar

from ._errors import VpcroError

T = TypeVar("T")
R = TypeVar("R")


def usable_cpus() -> int:
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def start_method() -> str:
    """``fork`` where it is safe (a POSIX process with no other thread: the workers then share
    what the parent has loaded, without copying it), else ``spawn``."""
    forkable = "fork" in multiprocessing.get_all_start_methods()
    return "fork" if forkable and threading.active_count() == 1 else "spawn"


def ordered_map(fn: Callable[[T], R], items: Iterable[T], workers: int, *,
                initializer: Callable[..., Any] | None = None, initargs: tuple = (),
                what: str = "a worker") -> Iterator[R]:
    """``fn`` of each item on ``workers`` processes, yielded in the items' order.

    At most four times as many items as there are workers are in flight: memory stays bounded
    by the workers, not by the items, and one slow item does not leave the others idle.
    ``initializer(*initargs)`` runs once per worker (with ``fork`` its arguments are inherited,
    not copied).

    Raises
    ------
    VpcroError
        When a worker process dies (killed, out of memory), naming ``what`` it was doing.
    """
    context = multiprocessing.get_context(start_method())
    with ProcessPoolExecutor(workers, mp_context=context, initializer=initializer,
                             initargs=initargs) as pool:
        pending: deque = deque()
        todo = iter(items)
        try:
            for item in todo:
                pending.append(pool.submit(fn, item))
                if len(pending) >= 4 * workers:
                    yield pending.popleft().result()
            while pending:
                yield pending.popleft().result()
        except BrokenProcessPool:
            raise VpcroError(f"{what} process died (killed, or out of memory)") from None
        finally:
            for future in pending:
                future.cancel()
