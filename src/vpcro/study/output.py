"""Writing a study's folder whole or not at all: the pairs dataset, the summary, figures and
report."""

from __future__ import annotations

import hashlib
import json
import math
from contextlib import nullcontext
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, ContextManager, Iterable, Mapping, Sequence

import numpy as np

from .._errors import VpcroError
from .._io import work_folder, write_folder
from ..core.network import Network
from ..core.vehicles import Prices
from . import report
from .cases import Case
from .checkpoint import CHECKPOINT, Checkpoint, network_digest, run_key
from .chunks import PAIRS_PER_CHUNK, Chunk, chunk_origins
from .dataset import CASES, ROUTES, PairsWriter, dataset_bytes
from .results import StudyResult, TollStudy
from .run import Progress, Sink, StudyJob, StudyPool, run_studies, worker_pool
from .timevalue import DEFAULT_VALUES_OF_TIME, check_values_of_time
from .tolls import CompareTolls


def _first_non_finite(value: Any, where: str = "") -> tuple[str, float] | None:
    """Where in a JSON-like value the first NaN or infinity is (a ``/``-joined key path)."""
    if isinstance(value, float) and not math.isfinite(value):
        return where, value
    items = (value.items() if isinstance(value, dict)
             else enumerate(value) if isinstance(value, (list, tuple)) else ())
    for key, item in items:
        found = _first_non_finite(item, f"{where}/{key}" if where else str(key))
        if found is not None:
            return found
    return None


def summary_json(result: StudyResult, dataset: Mapping[str, Any] | None = None) -> str:
    """The text of ``summary.json``: the summary as indented JSON, every number finite.

    Parameters
    ----------
    result : StudyResult
    dataset : mapping, optional
        What the folder's pairs dataset holds (``dataset`` in the document).

    Returns
    -------
    str

    Raises
    ------
    VpcroError
        When a number of the summary is NaN or infinite (JSON has neither; prices so large that
        costs overflow would give one), naming the first.
    """
    doc = result.summary.to_dict()
    if dataset is not None:
        doc["dataset"] = dict(dataset)
    if result.periods:
        # The same study at other periods: its figures, without what the main one says already.
        doc["other_periods"] = {name: {k: v for k, v in s.to_dict().items()
                                       if k not in ("definitions", "paper", "prices")}
                                for name, s in result.periods.items()}
    if result.tolls is not None:
        doc["compared_tolls"] = result.tolls.to_dict()
    try:
        return json.dumps(doc, indent=2, ensure_ascii=False, allow_nan=False) + "\n"
    except ValueError as exc:
        found = _first_non_finite(doc)
        what = f"{found[0]} is {found[1]}, not a finite number" if found else str(exc)
        raise VpcroError(f"summary.json cannot be written: {what} (are the prices within "
                         f"range?); nothing was written") from None


def write_study(result: StudyResult, out: str | Path, *, figures: bool = True,
                inputs: Iterable[str | Path | None] = (), force: bool = False,
                fail_after: str | None = None) -> dict[str, Path]:
    """Write the folder of a study that kept its pairs, all or nothing.

    The pairs dataset (``study.dataset``: ``routes/`` and ``cases/``), ``summary.json``, the
    figures and ``report.html``/``report.md`` are written into a temporary folder beside
    ``out`` that then takes its place in one step (``_io.write_folder``): at every instant
    ``out`` is the old study or the new one. Only a folder vpcro wrote is replaced; any other
    non-empty folder, the current folder, its parents and the home folder are refused.

    Parameters
    ----------
    result : StudyResult
        What ``run_study(..., keep_pairs=True)`` returned.
    out : str or Path
        The folder; replaced whole if vpcro wrote it.
    figures : bool
        Whether to draw the figures and write the report.
    inputs : iterable of str or Path, optional
        Files the study read besides its network (a vehicle file): ``out`` must not hold one.
    force : bool
        As ``StudyOptions.force``.
    fail_after : str, optional
        ``"summary"`` raises once ``summary.json`` is written (to test the clean-up).

    Returns
    -------
    dict of str to Path
        What was written, by kind (``"routes"``, ``"cases"``, ``"summary"``, each figure's
        name, ``"report_md"``, ``"report_html"``).

    Raises
    ------
    VpcroError
        When the study did not keep its pairs, the folder is refused (also a study of other
        inputs, or one holding a file vpcro did not write, unless ``force``) or cannot be
        written, or the summary holds a NaN or an infinity (``summary_json``); ``out`` is then
        as it was.
    """
    if result.chunks is None:
        raise VpcroError("write_study needs the study's pairs: run it with keep_pairs=True, "
                         "or use run_and_write_study")
    chunks = result.chunks

    def replay(sink: Sink, pool: StudyPool | None, checkpoint: Checkpoint | None
               ) -> StudyResult:
        for number, chunk in enumerate(chunks):
            sink(number, chunk)
        return result

    identity = study_identity([StudyJob(result.net, result.cases, result.prices,
                                        result.origins,
                                        values_of_time=result.summary.values_of_time)])
    return _write(out, replay, result.net, result.cases, figures=figures, inputs=inputs,
                  fail_after=fail_after, identity=identity, force=force)[1]


#: ``StudyOptions.resume``'s values.
RESUME = ("auto", "require", "never")
#: ``StudyOptions.dataset``'s values: every pair, the pairs of a sample of origins, none.
DATASETS = ("all", "sample", "none")
#: The origins of ``dataset="sample"``: a seeded sample of this many of the study's origins
#: (all of them when it has no more), each to every destination.
DATASET_SAMPLE_ORIGINS = 100


# eq=False: options and results hold arrays, which have no single truth value to compare by.
@dataclass(frozen=True, eq=False)
class StudyOptions:
    """What a study is, and how its folder is written (``run_and_write_study``).

    Attributes
    ----------
    prices, origins, seed, workers, pairs_per_chunk
        As for ``run_study`` (``origins`` None for every node; ``seed`` the one they were
        drawn with).
    figures : bool
        Draw the figures and write the report.
    dataset : str
        Which pairs the folder's Parquet dataset holds (``DATASETS``): ``"all"``;
        ``"sample"``, the pairs of a seeded sample of ``DATASET_SAMPLE_ORIGINS`` of the origins
        (drawn with ``seed``, 0 when None; ``summary.json``'s ``dataset`` names them);
        ``"none"``, no dataset. The summary, figures and report are of every pair whatever it
        is.
    periods : mapping, optional
        Other traffic periods to study too, for the report's comparison: period name ->
        (the network at that period, its origins or None for every node), as
        ``study.periods.compared_periods`` gives them; their summaries are
        ``StudyResult.periods`` and their pairs are not written.
    inputs : tuple of str or Path
        Files the study read besides its network (a vehicle file): ``out`` must not hold one.
    cluster : str, optional
        Compute the chunks on a Dask cluster instead (``cluster.cluster_pool``: ``local``,
        ``local:N`` or a scheduler's address); ``workers`` is then unused.
    resume : str
        ``"auto"``: take the finished chunks of an earlier run of the same study, if any;
        ``"require"``: the same, and fail if there is none; ``"never"``: start over.
    force : bool
        Replace the folder even when it holds a study of other inputs, or files vpcro did not
        write in it (never a folder vpcro did not write).
    values_of_time : tuple of float
        Value-of-time levels ($/h, each 0 to 200) whose share of routes changed against the
        fastest route the summary and the report give (``study.timevalue``), for the study's
        own period and its other toll rate; ``timevalue.DEFAULT_VALUES_OF_TIME`` by default
        (they cost the default study on the default network about half its time again),
        ``()`` for none.
    tolls : CompareTolls, optional
        The same study at another toll rate too, on its own origins, for the report's side by
        side (``study.tolls.compared_tolls`` gives the default); its summary is
        ``StudyResult.tolls`` and its pairs are not written.
    adoption : mapping, optional
        An adoption study's summary of the same network (``study.adoption``), which the
        report shows beside the paper (``StudyResult.adoption``).
    """

    prices: Prices = Prices()
    origins: np.ndarray | None = None
    seed: int | None = None
    figures: bool = True
    dataset: str = "all"
    periods: Mapping[str, tuple[Network, np.ndarray | None]] = field(default_factory=dict)
    inputs: tuple[str | Path | None, ...] = ()
    workers: int = 1
    cluster: str | None = None
    resume: str = "auto"
    force: bool = False
    pairs_per_chunk: int = PAIRS_PER_CHUNK
    values_of_time: tuple[float, ...] = DEFAULT_VALUES_OF_TIME
    tolls: CompareTolls | None = None
    adoption: Mapping[str, Any] | None = None


@dataclass(frozen=True)
class StudyCallbacks:
    """What a running study tells its caller (``run_and_write_study``).

    Attributes
    ----------
    routing : callable, optional
        Called with (chunks done, chunks in all) as the study's chunks go.
    periods : mapping of str to callable
        Period name -> its progress callback (as ``routing``).
    tolls : callable, optional
        The progress callback of the study at the other toll rate (as ``routing``).
    stage : callable, optional
        Called as the steps after the routing go, with (step, done, total): ("figures", figures
        drawn, figures to draw), then ("report", 0, 1).
    note : callable, optional
        Called with a line to show the user (an unfinished run of other inputs discarded).
    """

    routing: Progress | None = None
    periods: Mapping[str, Progress] = field(default_factory=dict)
    tolls: Progress | None = None
    stage: Callable[[str, int, int], None] | None = None
    note: Callable[[str], None] | None = None


@dataclass(frozen=True, eq=False)
class WrittenStudy:
    """What ``run_and_write_study`` wrote.

    Attributes
    ----------
    result : StudyResult
        The study (without its pairs).
    files : dict of str to Path
        What was written, by kind (as ``write_study``).
    folder : Path
        The study's folder.
    dataset : str
        Which pairs the dataset holds (``StudyOptions.dataset``).
    dataset_origins : numpy.ndarray, optional
        The origins (node indices) whose pairs a ``"sample"`` dataset holds.
    dataset_bytes : int
        The size of the pairs dataset on disk.
    """

    result: StudyResult
    files: dict[str, Path]
    folder: Path
    dataset: str
    dataset_origins: np.ndarray | None
    dataset_bytes: int


def dataset_sample(net: Network, origins: np.ndarray | None, seed: int | None) -> np.ndarray:
    """The origins of a ``"sample"`` dataset: ``DATASET_SAMPLE_ORIGINS`` of the study's
    ``origins`` (every node when None), drawn with ``seed`` (0 when None), ascending."""
    chosen = np.arange(net.n_nodes) if origins is None else np.asarray(origins)
    if len(chosen) <= DATASET_SAMPLE_ORIGINS:
        return np.sort(chosen)
    rng = np.random.default_rng(0 if seed is None else seed)
    return np.sort(rng.choice(chosen, size=DATASET_SAMPLE_ORIGINS, replace=False))


def study_identity(jobs: Sequence[StudyJob]) -> dict[str, str]:
    """What a study folder is the study of, for ``_io.check_output_folder``: a key of the
    inputs that decide its numbers (networks, cases, prices, origins; not the version of vpcro,
    the chunking or which pairs the dataset keeps) and a short description."""
    doc = [{"network": network_digest(j.net),
            "cases": [{"vehicle": c.vehicle.to_dict(), "soc": c.soc} for c in j.cases],
            "prices": j.prices.to_dict(),
            "origins": hashlib.sha256(np.asarray(
                np.arange(j.net.n_nodes) if j.origins is None else j.origins,
                dtype=np.int64).tobytes()).hexdigest(),
            **({"values_of_time": list(j.values_of_time)} if j.values_of_time else {})}
           for j in jobs]
    main = jobs[0]
    name = Path(main.net.source).name if main.net.source else "a network"
    n = main.net.n_nodes if main.origins is None else len(main.origins)
    about = f"{name}, {n} origins, {len(main.cases)} cases"
    return {"key": hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest(),
            "about": about}


def run_and_write_study(net: Network, cases: Sequence[Case], out: str | Path,
                        options: StudyOptions = StudyOptions(), *,
                        callbacks: StudyCallbacks = StudyCallbacks()) -> WrittenStudy:
    """Run a study and write its folder as it goes, all or nothing (``write_study``'s folder).

    Each chunk's pairs go to the dataset as soon as they are computed, so memory stays that of
    one chunk whatever the network. The same worker processes compute the study, then the
    studies at other ``options.periods``, then draw the figures.

    The folder is written in its work folder (``_io.work_folder``) with a checkpoint
    (``study.checkpoint``): after a run was killed or failed, the same call computes only the
    chunks that run did not finish, and writes the same folder an uninterrupted run writes.
    The unfinished run of other inputs a work folder may hold is discarded (it is no one's
    result yet, and ``callbacks.note`` says so); a finished study of other inputs at ``out`` is
    refused unless ``options.force``.

    Parameters
    ----------
    net, cases
        As for ``run_study``.
    out
        The folder; replaced whole if vpcro wrote it (as for ``write_study``).
    options : StudyOptions
        The study's origins, prices, periods, dataset, workers, ...
    callbacks : StudyCallbacks
        Progress and notes.

    Returns
    -------
    WrittenStudy

    Raises
    ------
    VpcroError
        As ``write_study``; for ``resume="require"`` without an earlier run of this study; for
        a folder of another study or with someone else's files (without ``force``); for a
        cluster that cannot be reached.
    """
    o = options
    if o.resume not in RESUME:
        raise VpcroError(f"resume must be one of {', '.join(RESUME)}, got {o.resume!r}")
    if o.dataset not in DATASETS:
        raise VpcroError(f"dataset must be one of {', '.join(DATASETS)}, got {o.dataset!r}")
    if o.cluster is not None:
        from .cluster import check_cluster
        check_cluster(o.cluster)  # before the work folder is made
    periods = dict(o.periods)
    kept = dataset_sample(net, o.origins, o.seed) if o.dataset == "sample" else None
    levels = check_values_of_time(o.values_of_time, where="values_of_time")

    def writer(folder: Path) -> PairsWriter | None:
        if o.dataset == "none":
            return None
        if kept is None:
            return PairsWriter(folder, net, cases)
        return SampledPairsWriter(folder, net, cases, kept, chunk_origins(
            np.arange(net.n_nodes) if o.origins is None else np.asarray(o.origins),
            net.n_nodes, o.pairs_per_chunk))

    def jobs(sink: Sink | None) -> list[StudyJob]:
        # The map trips are re-searched for the figures only (1.4 s on Porto's all roads).
        return [StudyJob(net, cases, o.prices, o.origins, o.seed, sink, samples=o.figures,
                         progress=callbacks.routing, values_of_time=levels),
                *(StudyJob(other, cases, o.prices, at, o.seed, samples=False,
                           progress=callbacks.periods.get(name), values_of_time=())
                  for name, (other, at) in periods.items()),
                # Last, so that a checkpoint's records of the others keep their job numbers.
                *([StudyJob(net, cases, o.tolls.prices(o.prices), o.tolls.origins, o.seed,
                            samples=False, progress=callbacks.tolls, values_of_time=levels)]
                  if o.tolls is not None else [])]

    def run(sink: Sink | None, pool: StudyPool | None, checkpoint: Checkpoint | None
            ) -> StudyResult:
        result, *others = run_studies(jobs(sink), pool=pool, pairs_per_chunk=o.pairs_per_chunk,
                                      checkpoint=checkpoint)
        result.periods.update({name: other.summary for name, other in zip(periods, others)})
        if o.tolls is not None:
            result.tolls = TollStudy(o.tolls.rate, o.tolls.source, int(net.toll.sum()),
                                     others[-1].summary)
        result.adoption = o.adoption
        return result

    def pool(sink: Sink | None, folder: Path) -> ContextManager[StudyPool | None]:
        if o.cluster is not None:
            from .cluster import cluster_pool
            return cluster_pool(o.cluster, jobs(sink), folder=folder)
        return worker_pool(o.workers, jobs(sink))

    # The key leaves out the sink's folder (the work folder, the same on every run), not which
    # pairs it keeps: a part of another dataset choice is not this run's.
    key = run_key(jobs(writer(Path(out))), o.pairs_per_chunk)
    if kept is not None:
        key = hashlib.sha256(f"{key} sample {kept.tolist()}".encode()).hexdigest()
    work = work_folder(out)
    if o.resume == "require" and not Checkpoint.matches(work, key):
        raise VpcroError(f"{out}: no unfinished run of this study to resume (none, or one with "
                         f"other inputs, in {work}); run it without --resume")
    if (o.resume == "auto" and callbacks.note is not None and (work / CHECKPOINT).is_dir()
            and not Checkpoint.matches(work, key)):
        callbacks.note(f"{work}: holds an unfinished run of other inputs (or another "
                       f"dataset choice); starting over")
    identity = study_identity(jobs(None))
    result, files, size = _write(out, run, net, cases, figures=o.figures, inputs=o.inputs,
                                 stage=callbacks.stage, pool=pool, sink=writer,
                                 checkpoint=(key, o.resume == "never"), identity=identity,
                                 force=o.force, dataset=(o.dataset, kept))
    return WrittenStudy(result=result, files=files, folder=Path(out), dataset=o.dataset,
                        dataset_origins=kept, dataset_bytes=size)


class SampledPairsWriter(PairsWriter):
    """A ``PairsWriter`` that writes the pairs of some origins only (``dataset="sample"``).

    A chunk without any of them writes no part.
    """

    def __init__(self, folder: str | Path, net: Network, cases: Sequence[Case],
                 kept: np.ndarray, chunks: Sequence[np.ndarray]):
        super().__init__(folder, net, cases)
        self.kept = np.asarray(kept)
        # The chunks (by number) that hold a kept origin, so that a resumed run knows which
        # chunks have parts to check.
        self.with_parts = frozenset(i for i, c in enumerate(chunks)
                                    if np.isin(c, self.kept).any())

    def __call__(self, number: int, chunk: Chunk) -> float:
        keep = np.isin(chunk.origin, self.kept)
        if not keep.any():
            return 0.0
        return super().__call__(number, replace(
            chunk, origins=chunk.origins[np.isin(chunk.origins, self.kept)],
            origin=chunk.origin[keep], destination=chunk.destination[keep],
            routes={k: v[keep] for k, v in chunk.routes.items()},
            cases=[{k: v[keep] for k, v in cols.items()} for cols in chunk.cases]))

    def check(self, number: int, parts: dict[str, tuple[int, str]]) -> str | None:
        """As ``PairsWriter.check``; a chunk without a kept origin has no part to name."""
        if number not in self.with_parts:
            return None if not parts else "its record names other parts than the chunk's"
        return super().check(number, parts)

    def complete(self, number: int, pairs: int) -> bool:
        """Whether chunk ``number``'s parts are in place: none for a chunk without a kept
        origin, else all of them, whole and of as many rows each."""
        import pyarrow as pa
        import pyarrow.parquet as pq
        if number not in self.with_parts:
            return True
        try:
            rows = {pq.read_metadata(p).num_rows for p in self.parts(number)}
        except (OSError, pa.ArrowException):
            return False
        return len(rows) == 1 and 0 < rows.pop() <= pairs


def _write(out: str | Path,
           produce: Callable[[Sink | None, StudyPool | None, Checkpoint | None], StudyResult],
           net: Network, cases: Sequence[Case], *, figures: bool,
           inputs: Iterable[str | Path | None], fail_after: str | None = None,
           stage: Callable[[str, int, int], None] | None = None,
           pool: Callable[[Sink | None, Path], ContextManager[StudyPool | None]] = (
               lambda sink, folder: nullcontext()),
           sink: Callable[[Path], PairsWriter | None] | None = None,
           checkpoint: tuple[str, bool] | None = None,
           identity: dict[str, str] | None = None, force: bool = False,
           dataset: tuple[str, np.ndarray | None] = ("all", None)
           ) -> tuple[StudyResult, dict[str, Path], int]:
    written: dict[str, Path] = {}
    done: list[StudyResult] = []
    size: list[int] = [0]
    if sink is None:
        def sink(folder: Path) -> PairsWriter:
            return PairsWriter(folder, net, cases)

    def fill(folder: Path) -> None:
        # checkpoint: (the run's key, whether to start over)
        marks = Checkpoint.open(folder, checkpoint[0], fresh=checkpoint[1]) if checkpoint \
            else None
        writer = sink(folder)
        with pool(writer, folder) as workers:
            result = produce(writer, workers, marks)
            done.append(result)
            summary = summary_json(result, dataset=_dataset_doc(net, *dataset))
            if writer is not None:
                for name in (ROUTES, CASES):
                    (folder / name).mkdir(exist_ok=True)  # a study without pairs: empty ones
                    written[name] = folder / name
                writer.tidy()
                size[0] = dataset_bytes(folder)
            summary_path = folder / "summary.json"
            summary_path.write_text(summary, encoding="utf-8")
            written["summary"] = summary_path
            if fail_after == "summary":
                raise RuntimeError("injected failure after summary.json")
            if figures:
                figs = report.write_figures(result, folder, pool=workers,
                                            progress=(lambda d, t: stage("figures", d, t))
                                            if stage else None)
        if figures:
            if stage:
                stage("report", 0, 1)
            (folder / "report.md").write_text(report.render_markdown(result, figs),
                                              encoding="utf-8")
            (folder / "report.html").write_text(report.render_html(result, figs),
                                                encoding="utf-8")
            written.update(figs)
            written["report_md"] = folder / "report.md"
            written["report_html"] = folder / "report.html"
        if marks is not None:
            marks.remove()  # the study is whole: nothing left to resume

    source = net.source
    write_folder(out, fill, kind="study", resumable=checkpoint is not None,
                 inputs=[*([source] if source and Path(source).exists() else []), *inputs],
                 identity=identity, force=force)
    return done[0], {k: Path(out) / p.name for k, p in written.items()}, size[0]


def _dataset_doc(net: Network, which: str, kept: np.ndarray | None) -> dict[str, Any]:
    """``summary.json``'s ``dataset``: which pairs the folder's Parquet dataset holds."""
    doc: dict[str, Any] = {"pairs": which}
    if kept is not None:
        doc["origins"] = [int(x) if isinstance(x, (int, np.integer)) else str(x)
                          for x in (net.node_ids[i] for i in kept.tolist())]
        doc["about"] = (f"the pairs of a seeded sample of {len(kept)} of the study's origins, "
                        f"each to every destination")
    elif which == "none":
        doc["about"] = "no pairs dataset was written (--dataset none)"
    else:
        doc["about"] = "every pair of the study"
    return doc
