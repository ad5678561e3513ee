"""The VPCRO study (the paper's Section 4) on any network: every origin-destination pair, every
vehicle and strategy, from one-to-all trees priced with vectorised code.

Definitions (also written into the summary and the report):

- A pair's least-cost route is *changed* against another strategy's route when it is strictly
  cheaper for the vehicle: ``cost_least < cost_other * (1 - TOLERANCE)`` (``cases.TOLERANCE``);
  ties never count.
- The *saving* is ``(cost_other - cost_least) / cost_other``; averages and maxima are over the
  changed pairs, as in the paper.
- Traffic shares are those of the mean route: the mean miles (hours) per class over the mean
  miles (hours), per strategy.
- SOC study: a pair's least-cost route *changes* at a lower SOC when the route that is least
  cost at the highest SOC costs strictly more at the lower SOC than that SOC's least-cost route.
"""

from __future__ import annotations

import functools
import uuid
from concurrent.futures import Executor, Future, as_completed
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, replace
from multiprocessing import get_context
from pathlib import Path
from typing import Callable, Hashable, Iterable, Iterator, Mapping, Sequence, TypeVar

import numpy as np

from .._errors import VpcroError
from .._io import private_folder
from .._processes import WorkerPool, usable_cpus
from ..core.network import Network
from ..core.vehicles import Prices
from ..formats.binary import write_search_copy
from .cases import BASELINES, Case
from .checkpoint import Checkpoint, Written, sink_seconds
from .chunks import PAIRS_PER_CHUNK, Chunk, chunk_origins, route_chunk_parts
from .metrics import battery_reach, summarize
from .results import SAVING_BINS, StudyResult
from .samples import pick_samples
from .stats import Tally
from .timevalue import DEFAULT_VALUES_OF_TIME, check_values_of_time


K = TypeVar("K", bound=Hashable)


def pick_origins(net: Network, count: int | None, seed: int | None) -> np.ndarray:
    """The study's origins: every node, or a seeded sample of them.

    Parameters
    ----------
    net : Network
        The study's network.
    count : int or None
        How many origins to draw without replacement; None for every node.
    seed : int or None
        The seed of the draw.

    Returns
    -------
    numpy.ndarray
        Node indices, ascending.

    Raises
    ------
    VpcroError
        When ``count`` is below 1 or above the number of nodes, or ``seed`` is negative.
    """
    if seed is not None and seed < 0:  # numpy's seeds are non-negative
        raise VpcroError(f"--seed must be a whole number of 0 or more, got {seed}")
    if count is None:
        return np.arange(net.n_nodes)
    if count < 1:
        raise VpcroError(f"--origins must be at least 1, got {count}")
    if count > net.n_nodes:
        raise VpcroError(f"--origins {count} is more than the network's {net.n_nodes} nodes")
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(net.n_nodes, size=count, replace=False))


#: Called as a study goes: ``(chunks done, chunks in all)``.
Progress = Callable[[int, int], None]
#: Given each chunk as it is computed: ``(chunk number, chunk)``; returns the seconds it spent
#: (or None), which the result adds up (``StudyResult.sink_seconds``), or a
#: ``checkpoint.Written`` with them and the files written, which a checkpoint records.
Sink = Callable[[int, Chunk], "Written | float | None"]


@dataclass(frozen=True)
class StudyJob:
    """One study of ``run_studies``: a network at one traffic period, its cases and origins.

    Attributes
    ----------
    net, cases, prices, origins, seed, sink, samples
        As for ``run_study`` (``origins`` None for every node).
    progress : callable, optional
        Called with (chunks done, chunks in all) before the job's first chunk and after each.
    values_of_time : tuple of float
        The value-of-time levels to study ($/h, checked; ``study.timevalue``), as
        ``run_study``'s; ``()`` for none.
    """

    net: Network
    cases: Sequence[Case]
    prices: Prices = Prices()
    origins: np.ndarray | None = None
    seed: int | None = None
    sink: Sink | None = None
    samples: bool = True
    progress: Progress | None = None
    values_of_time: tuple[float, ...] = DEFAULT_VALUES_OF_TIME


def run_study(net: Network, cases: Sequence[Case], *, prices: Prices = Prices(),
              origins: np.ndarray | None = None, seed: int | None = None,
              progress: Progress | None = None, sink: Sink | None = None,
              keep_pairs: bool = False, pairs_per_chunk: int = PAIRS_PER_CHUNK,
              workers: int = 1, samples: bool = True,
              values_of_time: Sequence[float] = DEFAULT_VALUES_OF_TIME) -> StudyResult:
    """Route every pair from ``origins`` for every case and strategy, and sum it all up.

    The origins are taken in chunks (``chunks.route_chunk``); each chunk is tallied
    (``stats.Tally``), handed to ``sink`` and dropped, so that memory is bounded by a chunk
    unless ``keep_pairs`` asks for every pair. Tallies merge exactly in any order, so the
    summary does not depend on the chunking or on which process computed what.

    Parameters
    ----------
    net : Network
        The network.
    cases : sequence of Case
        The vehicles and states of charge (``make_cases``).
    prices : Prices
        Energy prices.
    origins : numpy.ndarray, optional
        Node indices of the origins (``pick_origins``); every node by default.
    seed : int, optional
        The seed ``origins`` were drawn with, recorded in the summary when they are a sample.
    progress : callable, optional
        Called with (chunks done, chunks in all) before the first chunk and after each.
    sink : callable, optional
        Called with (chunk number, chunk) for each chunk, in order (the pairs dataset's writer).
    keep_pairs : bool
        Keep every chunk in the result (``StudyResult.chunks``, ``StudyResult.pairs``), so that
        ``write_study`` can write it later; for small networks.
    pairs_per_chunk : int
        About how many pairs a chunk has.
    workers : int
        Processes to compute chunks in (``default_workers()`` uses every CPU); with more than
        one, each process hands its chunks to its own copy of ``sink``, which must therefore be
        picklable and write chunk by chunk (as ``study.dataset.PairsWriter`` does). The result
        is the same for any number.
    samples : bool
        Pick the report's map trips (``study.samples``); a study that only gives numbers (a
        comparison at another traffic period) need not.

    Returns
    -------
    StudyResult
        The summary, each plug-in case's battery reach, the savings histograms and the report's
        map trips; and the pairs when ``keep_pairs``.
    values_of_time : sequence of float
        Value-of-time levels ($/h) whose share of routes changed against the fastest route
        the summary gives (``study.timevalue``), as ``StudyOptions`` has them by default;
        ``()`` for none.
    """
    job = StudyJob(net, cases, prices, origins, seed, sink, samples, progress,
                   check_values_of_time(values_of_time, where="values_of_time"))
    if keep_pairs:
        return run_studies([job], pairs_per_chunk=pairs_per_chunk, keep_pairs=True)[0]
    with worker_pool(workers, [job]) as pool:
        return run_studies([job], pairs_per_chunk=pairs_per_chunk, pool=pool)[0]


def run_studies(jobs: Sequence[StudyJob], *, pool: StudyPool | None = None,
                pairs_per_chunk: int = PAIRS_PER_CHUNK, keep_pairs: bool = False,
                checkpoint: Checkpoint | None = None) -> list[StudyResult]:
    """Several studies at once (a network's traffic periods), their chunks in one queue.

    With a ``pool``, every job's chunks are submitted at once, in job order, so that no worker
    waits between one study and the next.

    Parameters
    ----------
    jobs : sequence of StudyJob
        The studies.
    pool : StudyPool, optional
        ``worker_pool(workers, jobs)`` or ``cluster.cluster_pool(...)``, whose processes hold
        the jobs; None to run in this process.
    pairs_per_chunk : int
        As for ``run_study``.
    keep_pairs : bool
        As for ``run_study``; in this process only.
    checkpoint : Checkpoint, optional
        Where finished chunks are recorded as they come in, and taken from instead of being
        computed again (``study.checkpoint``); a recorded chunk is taken only if its record
        checks out and, for a job with a sink, the sink finds the parts it names
        (``Checkpoint.resume``); the others are computed again, counted by reason
        (``StudyResult.chunks_redone``).

    Returns
    -------
    list of StudyResult
        One per job, in order.
    """
    origins = [np.arange(j.net.n_nodes) if j.origins is None else np.asarray(j.origins)
               for j in jobs]
    parts = [chunk_origins(o, j.net.n_nodes, pairs_per_chunk) for j, o in zip(jobs, origins)]
    tallies = [Tally.empty(len(j.cases)) for j in jobs]
    done = [0] * len(jobs)
    resumed = [0] * len(jobs)
    redone: list[dict[str, int]] = [{} for _ in jobs]
    spent = [0.0] * len(jobs)
    kept: list[list[Chunk]] = [[] for _ in jobs]

    def tally(index: int, part_tally: Tally, seconds: Written | float | None) -> None:
        tallies[index] = tallies[index].merge(part_tally)  # tallies merge alike in any order
        spent[index] += sink_seconds(seconds)
        done[index] += 1
        if jobs[index].progress:
            jobs[index].progress(done[index], len(parts[index]))

    def computed(index: int, number: int, part_tally: Tally,
                 seconds: Written | float | None) -> None:
        if checkpoint is not None:
            checkpoint.record(index, number, part_tally, seconds)
        tally(index, part_tally, seconds)

    for job, job_parts in zip(jobs, parts):
        if job.progress:
            job.progress(0, len(job_parts))
    todo = []
    for index, job_parts in enumerate(parts):
        for number, part in enumerate(job_parts):
            found, why = (None, None) if checkpoint is None or keep_pairs else \
                checkpoint.resume(index, number, jobs[index].sink)
            if found is not None:
                resumed[index] += 1
                tally(index, found.tally, found.written)
            else:
                if why is not None:
                    redone[index][why] = redone[index].get(why, 0) + 1
                todo.append((index, number, part))
    if pool is not None and not keep_pairs:
        for (index, number), (part_tally, seconds) in pool.chunks(todo):
            computed(index, number, part_tally, seconds)
    else:
        for index, number, part in todo:
            chunk, part_tally, seconds = _compute(jobs[index], number, part, keep_pairs)
            if keep_pairs:
                kept[index].append(chunk)
            del chunk
            computed(index, number, part_tally, seconds)
    results = []
    for index, job in enumerate(jobs):
        result = finish_study(job.net, job.cases, tallies[index], prices=job.prices,
                              origins=origins[index], seed=job.seed,
                              kept=tuple(kept[index]) if keep_pairs else None,
                              samples=job.samples)
        result.sink_seconds = spent[index]
        result.chunks_redone = redone[index]
        result.chunks_resumed = resumed[index]
        result.chunks_computed = len(parts[index]) - resumed[index]
        results.append(result)
    return results


# The studies each worker process holds, by the token of their run: installed once per process
# (by the pool's initializer, or a Dask worker plugin), so that the networks and the cases
# cross to each worker once, not with every chunk.
_WORKERS: dict[str, Sequence[StudyJob]] = {}


def install_jobs(token: str, jobs: Sequence[StudyJob] | None) -> None:
    """Hold a run's studies in this process (None: drop them)."""
    if jobs is None:
        _WORKERS.pop(token, None)
    else:
        _WORKERS[token] = jobs


def _compute(job: StudyJob, number: int, origins: np.ndarray, keep: bool = False
             ) -> tuple[Chunk | None, Tally, float | None]:
    """One chunk: its pairs, handed to the job's sink, and its tally. Without a sink, and
    unless the chunk is to be kept (``keep``: then it is returned), it is tallied part by part
    (``chunks.route_chunk_parts``, at most ``PAIRS_PER_CHUNK`` pairs a part): an origin of a
    region has millions of pairs, and its columns alone would take gigabytes."""
    whole = job.sink is not None or keep
    parts = route_chunk_parts(job.net, job.cases, origins, prices=job.prices,
                              values_of_time=job.values_of_time,
                              pairs_per_part=None if whole else PAIRS_PER_CHUNK)
    if whole:
        (chunk,) = parts
        seconds = job.sink(number, chunk) if job.sink is not None else None
        return chunk, Tally.of(chunk, job.cases), seconds
    tally = None
    for part in parts:
        found = Tally.of(part, job.cases)
        tally = found if tally is None else tally.merge(found)
        del part
    return None, replace(tally, chunks=1), None


def _chunk_task(token: str, index: int, number: int, origins: np.ndarray
                ) -> tuple[Tally, float | None]:
    # The worker writes its own parts: pairs never cross back, only the tally.
    _, tally, seconds = _compute(_WORKERS[token][index], number, origins)
    return tally, seconds


class StudyPool(Executor):
    """Worker processes that hold a run's studies (``install_jobs``): a chunk is submitted by
    its job and number, anything else (a figure) as to any executor. ``chunks`` and
    ``completed`` give results as they come in; work a dead worker took with it is computed
    again (by Dask on a cluster, by ``_processes.WorkerPool`` here).

    Attributes
    ----------
    executor : Executor
        The processes' executor (a process pool's, or a Dask client's).
    token : str
        The run's token, under which the workers hold its studies.
    """

    def __init__(self, executor: Executor, token: str):
        self.executor = executor
        self.token = token

    def submit(self, fn, /, *args, **kwargs) -> Future:
        return self.executor.submit(fn, *args, **kwargs)

    def chunk(self, index: int, number: int, origins: np.ndarray) -> Future:
        """Compute chunk ``number`` of study ``index`` on a worker: (its tally, sink seconds)."""
        return self.executor.submit(_chunk_task, self.token, index, number, origins)

    def chunks(self, todo: Iterable[tuple[int, int, np.ndarray]]
               ) -> Iterator[tuple[tuple[int, int], tuple[Tally, float | None]]]:
        """Compute chunks ``(index, number, origins)`` on the workers: each one's
        ``((index, number), (tally, sink seconds))`` as it is done."""
        futures = {self.chunk(index, number, part): (index, number)
                   for index, number, part in todo}
        for future in as_completed(futures):
            yield futures[future], future.result()

    def completed(self, tasks: Mapping[K, tuple[Callable, tuple]]) -> Iterator[tuple[K, object]]:
        """Each task ``{key: (fn, args)}`` on the workers: ``(key, result)`` as it is done."""
        futures = {self.submit(fn, *args): key for key, (fn, args) in tasks.items()}
        for future in as_completed(futures):
            yield futures[future], future.result()

    def share(self, value):
        """``value`` as tasks submitted to this pool should be given it: itself here; on a
        cluster, a handle to one copy held by the cluster, so it is sent once, not per task."""
        return value

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        pass  # whoever made the executor shuts it down


def worker_jobs(jobs: Sequence[StudyJob]) -> list[StudyJob]:
    """The studies as the workers get them: without their progress callbacks, which stay in
    this process, and with their networks as searches need them (``Network.for_search``)."""
    return [replace(j, net=j.net.for_search(), progress=None) for j in jobs]


@contextmanager
def shared_jobs(jobs: Sequence[StudyJob], *, by_path: bool = True) -> Iterator[list[StudyJob]]:
    """The studies as the workers get them (``worker_jobs``), their networks sent as the path
    of files that every worker maps, not as copies of their arrays.

    A network mapped from a folder (``formats.binary``) pickles as its folder's path: each
    worker maps the same files, one copy in the page cache whatever the number of workers. A
    network read from GeoJSON is written once, as searches need it, to a private folder of
    this process's (``binary.write_search_copy``; under the system's temporary folder, removed
    when the block ends, and, where a process killed outright left it, by the next run:
    ``_io.private_folder``), and sent the same way: the copy costs a few hundredths of a second
    on Porto all-roads, where each worker unpickling its own copy of the arrays held them once
    per worker. (Forking the workers would share the parent's pages too, but the study's
    workers are spawned: a fork of a process with threads can deadlock.)

    Parameters
    ----------
    jobs : sequence of StudyJob
        The studies.
    by_path : bool
        False for workers that may be on other machines (a Dask scheduler's), which cannot map
        this machine's files: the arrays are sent, as they always were.

    Yields
    ------
    list of StudyJob
    """
    if not by_path:
        yield [replace(j, net=j.net.in_memory()) for j in worker_jobs(jobs)]
        return
    with ExitStack() as stack:
        folder: Path | None = None  # made only for a network that is not mapped already
        copies: dict[int, Network] = {}
        out = []
        for job in jobs:
            net = job.net
            if not net.is_mapped:
                if folder is None:
                    folder = stack.enter_context(private_folder("shared"))
                if id(net) not in copies:
                    copies[id(net)] = write_search_copy(
                        net, folder / f"network-{len(copies)}.vpcro")
                net = copies[id(net)]
            out.append(replace(job, net=net))
        yield worker_jobs(out)


@contextmanager
def worker_pool(workers: int, jobs: Sequence[StudyJob]) -> Iterator[StudyPool | None]:
    """The processes of this machine a study's chunks (and then its figures) are computed in.

    Parameters
    ----------
    workers : int
        How many; with 1, no pool (None): everything runs in this process.
    jobs : sequence of StudyJob
        The studies whose chunks the pool will compute (``run_studies``); each process gets
        them once, as it starts, with their sinks (picklable, as ``PairsWriter`` is).

    Yields
    ------
    StudyPool or None
    """
    if workers <= 1:
        yield None
        return
    token = uuid.uuid4().hex
    # Fresh interpreters (spawn): a forked copy of a process with threads (a progress bar's)
    # can deadlock. Each maps the networks' files (``shared_jobs``).
    with shared_jobs(jobs) as sent, WorkerPool(
            workers, context=get_context("spawn"), initializer=install_jobs,
            initargs=(token, sent), what="a study worker") as pool:
        yield _LocalPool(pool, token)


class _LocalPool(StudyPool):
    """A ``StudyPool`` on this machine's processes (``_processes.WorkerPool``): a worker that
    dies is replaced and the chunks (or figures) it took with it computed again, as a Dask
    cluster does; the workers end with this process."""

    def __init__(self, pool: WorkerPool, token: str):
        super().__init__(pool.executor, token)
        self.pool = pool

    def submit(self, fn, /, *args, **kwargs) -> Future:
        return self.pool.submit(functools.partial(fn, **kwargs) if kwargs else fn, *args)

    def chunk(self, index: int, number: int, origins: np.ndarray) -> Future:
        return self.pool.submit(_chunk_task, self.token, index, number, origins)

    def chunks(self, todo: Iterable[tuple[int, int, np.ndarray]]
               ) -> Iterator[tuple[tuple[int, int], tuple[Tally, float | None]]]:
        return self.pool.as_completed({(index, number): (_chunk_task, (self.token, index,
                                                                       number, part))
                                       for index, number, part in todo})

    def completed(self, tasks: Mapping[K, tuple[Callable, tuple]]) -> Iterator[tuple[K, object]]:
        return self.pool.as_completed(tasks)


def default_workers() -> int:
    """The study's worker processes by default: one per CPU this process may use."""
    return usable_cpus()


def finish_study(net: Network, cases: Sequence[Case], tally: Tally, *, prices: Prices,
                 origins: np.ndarray, seed: int | None,
                 kept: tuple[Chunk, ...] | None = None, samples: bool = True) -> StudyResult:
    """The study's result from its merged tally: the summary, battery reach and map trips.

    Parameters
    ----------
    net, cases, prices, origins, seed
        As for ``run_study``.
    tally : Tally
        Every chunk's tally, merged.
    kept : tuple of Chunk, optional
        Every chunk, when the result keeps its pairs.
    samples : bool
        Pick the report's map trips.

    Returns
    -------
    StudyResult
    """
    k, n = len(origins), net.n_nodes
    summary = summarize(tally, cases, net=net, prices=prices, origins=k, sampled=k < n,
                        seed=seed if k < n else None)
    counts = {other: (np.stack([t.savings[other] if t.savings else np.zeros(SAVING_BINS, int)
                                for t in tally.cases]) if cases
                      else np.zeros((0, SAVING_BINS), dtype=np.int64))
              for other in BASELINES}
    result = StudyResult(net=net, cases=list(cases), prices=prices, origins=origins,
                         summary=summary, reach=battery_reach(tally, cases),
                         saving_counts=counts, chunks=kept)
    if samples:
        result.samples.update(pick_samples(net, cases, tally.candidates, prices=prices))
    return result
