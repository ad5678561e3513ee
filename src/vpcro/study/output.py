"""Writing a study's folder whole or not at all: the pairs dataset, the summary, figures and
report."""

from __future__ import annotations

import json
import math
from contextlib import nullcontext
from pathlib import Path
from typing import Any, Callable, ContextManager, Iterable, Mapping, Sequence

import numpy as np

from .._errors import VpcroError
from .._io import work_folder, write_folder
from ..core.network import Network
from ..core.vehicles import Prices
from . import report
from .cases import Case
from .checkpoint import Checkpoint, run_key
from .chunks import PAIRS_PER_CHUNK
from .dataset import CASES, ROUTES, PairsWriter
from .results import StudyResult
from .run import Progress, Sink, StudyJob, StudyPool, run_studies, worker_pool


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


def summary_json(result: StudyResult) -> str:
    """The text of ``summary.json``: the summary as indented JSON, every number finite.

    Parameters
    ----------
    result : StudyResult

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
    if result.periods:
        # The same study at other periods: its figures, without what the main one says already.
        doc["other_periods"] = {name: {k: v for k, v in s.to_dict().items()
                                       if k not in ("definitions", "paper", "prices")}
                                for name, s in result.periods.items()}
    try:
        return json.dumps(doc, indent=2, ensure_ascii=False, allow_nan=False) + "\n"
    except ValueError as exc:
        found = _first_non_finite(doc)
        what = f"{found[0]} is {found[1]}, not a finite number" if found else str(exc)
        raise VpcroError(f"summary.json cannot be written: {what} (are the prices within "
                         f"range?); nothing was written") from None


def write_study(result: StudyResult, out: str | Path, *, figures: bool = True,
                inputs: Iterable[str | Path | None] = (),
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
        When the study did not keep its pairs, the folder is refused or cannot be written, or
        the summary holds a NaN or an infinity (``summary_json``); ``out`` is then as it was.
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

    return _write(out, replay, result.net, result.cases, figures=figures, inputs=inputs,
                  fail_after=fail_after)[1]


#: ``run_and_write_study``'s ``resume`` values.
RESUME = ("auto", "require", "never")


def run_and_write_study(net: Network, cases: Sequence[Case], out: str | Path, *,
                        prices: Prices = Prices(), origins: np.ndarray | None = None,
                        seed: int | None = None, figures: bool = True,
                        periods: Mapping[str, tuple[Network, np.ndarray | None]] | None = None,
                        period_progress: Mapping[str, Progress] | None = None,
                        inputs: Iterable[str | Path | None] = (),
                        progress: Progress | None = None, workers: int = 1,
                        cluster: str | None = None, resume: str = "auto",
                        pairs_per_chunk: int = PAIRS_PER_CHUNK,
                        stage: Callable[[str, int, int], None] | None = None
                        ) -> tuple[StudyResult, dict[str, Path], PairsWriter]:
    """Run a study and write its folder as it goes, all or nothing (``write_study``'s folder).

    Each chunk's pairs go to the dataset as soon as they are computed, so memory stays that of
    one chunk whatever the network. The same worker processes compute the study, then the
    studies at other ``periods``, then draw the figures.

    The folder is written in its work folder (``_io.work_folder``) with a checkpoint
    (``study.checkpoint``): after a run was killed or failed, the same call computes only the
    chunks that run did not finish, and writes the same folder an uninterrupted run writes.

    Parameters
    ----------
    net, cases, prices, origins, seed, progress, workers, pairs_per_chunk
        As for ``run_study``.
    out, figures, inputs
        As for ``write_study``.
    periods : mapping, optional
        Other traffic periods to study too, for the report's comparison: period name ->
        (the network at that period, its origins or None for every node); their summaries are
        ``StudyResult.periods`` and their pairs are not written.
    period_progress : mapping of str to callable, optional
        Period name -> its progress callback (as ``progress``).
    cluster : str, optional
        Compute the chunks on a Dask cluster instead (``cluster.cluster_pool``: ``local``,
        ``local:N`` or a scheduler's address); ``workers`` is then unused.
    resume : str
        ``"auto"``: take the finished chunks of an earlier run of the same study, if any;
        ``"require"``: the same, and fail if there is none; ``"never"``: start over.
    stage : callable, optional
        Called as the steps after the routing go, with (step, done, total): ("figures", figures
        drawn, figures to draw), then ("report", 0, 1).

    Returns
    -------
    (StudyResult, dict of str to Path, PairsWriter)
        The result, what was written (as ``write_study``) and the dataset's writer (its size and
        write time).

    Raises
    ------
    VpcroError
        As ``write_study``; for ``resume="require"`` without an earlier run of this study; for a
        cluster that cannot be reached.
    """
    if resume not in RESUME:
        raise VpcroError(f"resume must be one of {', '.join(RESUME)}, got {resume!r}")
    if cluster is not None:
        from .cluster import check_cluster
        check_cluster(cluster)  # before the work folder is made
    periods = dict(periods or {})
    period_progress = dict(period_progress or {})

    def jobs(sink: Sink | None) -> list[StudyJob]:
        # The map trips are re-searched for the figures only (1.4 s on Porto's all roads).
        return [StudyJob(net, cases, prices, origins, seed, sink, samples=figures,
                         progress=progress),
                *(StudyJob(other, cases, prices, at, seed, samples=False,
                           progress=period_progress.get(name))
                  for name, (other, at) in periods.items())]

    def run(sink: Sink, pool: StudyPool | None, checkpoint: Checkpoint | None) -> StudyResult:
        result, *others = run_studies(jobs(sink), pool=pool, pairs_per_chunk=pairs_per_chunk,
                                      checkpoint=checkpoint)
        result.periods.update({name: other.summary for name, other in zip(periods, others)})
        return result

    def pool(sink: Sink, folder: Path) -> ContextManager[StudyPool | None]:
        if cluster is not None:
            from .cluster import cluster_pool
            return cluster_pool(cluster, jobs(sink), folder=folder)
        return worker_pool(workers, jobs(sink))

    # The key leaves out the sink's folder (the work folder, the same on every run).
    key = run_key(jobs(PairsWriter(Path(out), net, cases)), pairs_per_chunk)
    if resume == "require" and not Checkpoint.matches(work_folder(out), key):
        raise VpcroError(f"{out}: no unfinished run of this study to resume (none, or one with "
                         f"other inputs, in {work_folder(out)}); run it without --resume")
    return _write(out, run, net, cases, figures=figures, inputs=inputs, stage=stage,
                  pool=pool, checkpoint=(key, resume == "never"))


def _write(out: str | Path,
           produce: Callable[[Sink, StudyPool | None, Checkpoint | None], StudyResult],
           net: Network, cases: Sequence[Case], *, figures: bool,
           inputs: Iterable[str | Path | None], fail_after: str | None = None,
           stage: Callable[[str, int, int], None] | None = None,
           pool: Callable[[Sink, Path], ContextManager[StudyPool | None]] = (
               lambda sink, folder: nullcontext()),
           checkpoint: tuple[str, bool] | None = None
           ) -> tuple[StudyResult, dict[str, Path], PairsWriter]:
    written: dict[str, Path] = {}
    done: list[StudyResult] = []
    writer_box: list[PairsWriter] = []

    def fill(folder: Path) -> None:
        # checkpoint: (the run's key, whether to start over)
        marks = Checkpoint.open(folder, checkpoint[0], fresh=checkpoint[1]) if checkpoint \
            else None
        writer = PairsWriter(folder, net, cases)
        writer_box.append(writer)
        with pool(writer, folder) as workers:
            result = produce(writer, workers, marks)
            done.append(result)
            summary = summary_json(result)
            for name in (ROUTES, CASES):
                (folder / name).mkdir(exist_ok=True)  # a study without pairs has empty datasets
                written[name] = folder / name
            writer.tidy()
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
                 inputs=[*([source] if source and Path(source).exists() else []), *inputs])
    return done[0], {k: Path(out) / p.name for k, p in written.items()}, writer_box[0]
