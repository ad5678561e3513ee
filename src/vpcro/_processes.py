"""Worker processes on this machine: how many to use, a pool that outlives a dead worker, work
mapped over it in order, and workers that end with the process that started them."""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections import deque
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable, Hashable, Iterable, Iterator, Mapping, TypeVar

from ._errors import VpcroError

T = TypeVar("T")
R = TypeVar("R")
K = TypeVar("K", bound=Hashable)

#: How many times in a row a pool is started again after a worker died, with no work finished
#: in between, before the run gives up (a worker that dies every time is out of memory, or
#: being killed by something that will go on killing it).
MAX_RESTARTS = 3
#: The most seconds a broken pool is given to stop its processes before a new one starts.
RESTART_WAIT_S = 10.0
#: Seconds between two looks at the parent, where the system cannot signal its end.
PARENT_WATCH_S = 1.0
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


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


def _signal_on_parent_death() -> bool:
    """Ask Linux to SIGKILL this process when its parent ends; False where it cannot."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return False
    return prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0


def die_with_parent(parent: int) -> None:
    """End this process within moments of ``parent`` (its parent's pid, as the parent saw it).

    A worker that outlives its command holds its memory (a study's are ~650 MB each) and its
    files for nothing: on Linux the kernel kills it when the parent ends (``PR_SET_PDEATHSIG``;
    the parent must start it from a thread that lives as long as the worker, as the main thread
    does); elsewhere a thread looks every ``PARENT_WATCH_S``. A parent that ended before this is
    called has already handed this process to another (``getppid`` differs): it ends at once.
    """
    if not _signal_on_parent_death():
        def watch() -> None:
            while os.getppid() == parent:
                time.sleep(PARENT_WATCH_S)
            os._exit(1)

        threading.Thread(target=watch, name="vpcro-parent-watch", daemon=True).start()
    if os.getppid() != parent:
        os._exit(1)


def _start_worker(parent: int, initializer: Callable[..., Any] | None, initargs: tuple) -> None:
    die_with_parent(parent)
    if initializer is not None:
        initializer(*initargs)


class WorkerPool:
    """Processes that work is submitted to, started again (a new pool) when one dies.

    A process that dies (killed, out of memory) breaks a ``ProcessPoolExecutor`` for good:
    every unfinished future fails with ``BrokenProcessPool``. Whoever waits on the futures calls
    ``restart`` then, and submits the unfinished work again; ``as_completed`` does it all. Each
    worker ends with this process (``die_with_parent``). Submit from the thread that made the
    pool (workers are started as work is submitted, and on Linux end with the thread that
    started them).

    Parameters
    ----------
    workers
        How many processes.
    context
        The multiprocessing context (default: ``start_method()``'s).
    initializer, initargs
        ``initializer(*initargs)`` runs once in each process (with ``fork``, inherited, not
        copied).
    what
        What a worker is, for messages ("a batch worker").
    """

    def __init__(self, workers: int, *, context: Any = None,
                 initializer: Callable[..., Any] | None = None, initargs: tuple = (),
                 what: str = "a worker"):
        self.workers = workers
        self.given_context = context
        self.context = context or multiprocessing.get_context(start_method())
        self.initargs = (os.getpid(), initializer, initargs)
        self.what = what
        self.restarts = 0  # in a row, with nothing finished since
        self.executor = self._new()

    def _new(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(self.workers, mp_context=self.context,
                                   initializer=_start_worker, initargs=self.initargs)

    def submit(self, fn: Callable[..., R], /, *args: Any) -> Future:
        """``fn(*args)`` on a worker (a future that fails with ``BrokenProcessPool`` when the
        pool is already broken, so that it is waited on and computed again like the others)."""
        try:
            return self.executor.submit(fn, *args)
        except BrokenProcessPool as exc:
            future: Future = Future()
            future.set_exception(exc)
            return future

    def finished(self) -> None:
        """Some work came back whole: the restarts before it no longer count against the run."""
        self.restarts = 0

    def restart(self) -> None:
        """A new pool in place of one a dead worker broke (say so on stderr, in one line).

        Raises
        ------
        VpcroError
            After ``MAX_RESTARTS`` in a row with no work finished between them.
        """
        manager = getattr(self.executor, "_executor_manager_thread", None)
        self.executor.shutdown(wait=False, cancel_futures=True)
        if manager is not None:
            # It ends once it has stopped the broken pool's processes; a fork while it runs
            # could copy a lock it holds.
            manager.join(timeout=RESTART_WAIT_S)
        if self.given_context is None:
            self.context = multiprocessing.get_context(start_method())
        self.restarts += 1
        if self.restarts > MAX_RESTARTS:
            raise VpcroError(f"{self.what} process died {self.restarts} times in a row (killed, "
                             f"or out of memory); giving up")
        print(f"vpcro: {self.what} process died (killed, or out of memory); computing its work "
              f"again in new processes", file=sys.stderr, flush=True)
        self.executor = self._new()

    def as_completed(self, tasks: Mapping[K, tuple[Callable[..., R], tuple]]
                     ) -> Iterator[tuple[K, R]]:
        """Each task's ``(key, result)`` as it finishes; the tasks a dead worker took with it
        are computed again.

        Parameters
        ----------
        tasks
            ``{key: (fn, args)}``.

        Raises
        ------
        VpcroError
            As ``restart``. A task's own exception is raised as it is.
        """
        futures = {self.submit(fn, *args): key for key, (fn, args) in tasks.items()}
        while futures:
            broken = False
            for future in as_completed(list(futures)):
                if isinstance(future.exception(), BrokenProcessPool):
                    broken = True
                    break
                key = futures.pop(future)
                self.finished()
                yield key, future.result()
            if broken:
                # What finished before the break is kept; the rest is computed again.
                for future, key in list(futures.items()):
                    if future.done() and not future.cancelled() and future.exception() is None:
                        del futures[future]
                        self.finished()
                        yield key, future.result()
                self.restart()
                futures = {self.submit(tasks[key][0], *tasks[key][1]): key
                           for key in futures.values()}

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Stop the processes (``ProcessPoolExecutor.shutdown``)."""
        self.executor.shutdown(wait=wait, cancel_futures=cancel_futures)

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown(wait=True, cancel_futures=True)


def ordered_map(fn: Callable[[T], R], items: Iterable[T], workers: int, *,
                initializer: Callable[..., Any] | None = None, initargs: tuple = (),
                what: str = "a worker") -> Iterator[R]:
    """``fn`` of each item on ``workers`` processes, yielded in the items' order.

    At most four times as many items as there are workers are in flight: memory stays bounded
    by the workers, not by the items, and one slow item does not leave the others idle.
    ``initializer(*initargs)`` runs once per worker (with ``fork`` its arguments are inherited,
    not copied). A worker that dies is replaced and the items in flight computed again
    (``WorkerPool``); the workers end with this process.

    Raises
    ------
    VpcroError
        When workers die ``MAX_RESTARTS`` times in a row, naming ``what`` they were doing.
    """
    with WorkerPool(workers, initializer=initializer, initargs=initargs, what=what) as pool:
        pending: deque[tuple[T, Future]] = deque()

        def first() -> R:
            while True:
                future = pending[0][1]
                if not isinstance(future.exception(), BrokenProcessPool):
                    pending.popleft()
                    pool.finished()
                    return future.result()
                pool.restart()
                for k, (item, other) in enumerate(pending):
                    if not (other.done() and not other.cancelled()
                            and other.exception() is None):
                        pending[k] = (item, pool.submit(fn, item))

        try:
            for item in items:
                pending.append((item, pool.submit(fn, item)))
                if len(pending) >= 4 * workers:
                    yield first()
            while pending:
                yield first()
        finally:
            for _, future in pending:
                future.cancel()
