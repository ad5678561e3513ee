"""Writing a study's folder whole or not at all: the pairs, the summary, figures and report."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from .._errors import VpcroError
from .._io import write_folder
from . import report
from .results import StudyResult


def parquet_unavailable() -> str | None:
    """Why the pairs cannot be written as Parquet here, or None when they can.

    pyarrow is a dependency, but an environment may lack it or hold a broken build; the study
    then writes ``pairs.csv`` and says so with this reason.

    Returns
    -------
    str or None
        pyarrow's import error, or None when pyarrow and its Parquet module import.
    """
    try:
        import pyarrow  # noqa: F401
        import pyarrow.parquet  # noqa: F401
    except ImportError as exc:
        return str(exc) or "pyarrow cannot be imported"
    return None


def _write_pairs(pairs: dict[str, np.ndarray], folder: Path) -> Path:
    if parquet_unavailable() is not None:
        import csv

        path = folder / "pairs.csv"
        with open(path, "w", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            writer.writerow(pairs)
            writer.writerows(zip(*(col.tolist() for col in pairs.values())))
        return path
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = folder / "pairs.parquet"
    try:
        table = pa.table({k: (v.tolist() if v.dtype == object else v) for k, v in pairs.items()})
    except (pa.ArrowTypeError, pa.ArrowInvalid):  # node ids mixing strings and integers
        table = pa.table({k: ([str(x) for x in v.tolist()] if v.dtype == object else v)
                          for k, v in pairs.items()})
    pq.write_table(table, path, compression="zstd")
    return path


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
    """Write a study's folder, all or nothing.

    ``pairs.parquet`` (``pairs.csv`` where pyarrow cannot be imported: see
    ``parquet_unavailable``), ``summary.json``, the figures and
    ``report.html``/``report.md`` are written into a temporary folder beside ``out`` that then
    takes its place in one step (``_io.write_folder``): at every instant ``out`` is the old study
    or the new one. Only a folder vpcro wrote is replaced; any other non-empty folder, the
    current folder, its parents and the home folder are refused.

    Parameters
    ----------
    result : StudyResult
        What ``run_study`` returned.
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
        What was written, by kind (``"pairs"``, ``"summary"``, each figure's name,
        ``"report_md"``, ``"report_html"``).

    Raises
    ------
    VpcroError
        When the folder is refused or cannot be written, or the summary holds a NaN or an
        infinity (``summary_json``); ``out`` is then as it was.
    """
    written: dict[str, Path] = {}
    summary = summary_json(result)  # first, so that a summary JSON cannot hold writes nothing

    def fill(folder: Path) -> None:
        written["pairs"] = _write_pairs(result.pairs, folder)
        summary_path = folder / "summary.json"
        summary_path.write_text(summary, encoding="utf-8")
        written["summary"] = summary_path
        if fail_after == "summary":
            raise RuntimeError("injected failure after summary.json")
        if figures:
            figs = report.write_figures(result, folder)
            (folder / "report.md").write_text(report.render_markdown(result, figs),
                                              encoding="utf-8")
            (folder / "report.html").write_text(report.render_html(result, figs),
                                                encoding="utf-8")
            written.update(figs)
            written["report_md"] = folder / "report.md"
            written["report_html"] = folder / "report.html"

    source = result.net.source
    write_folder(out, fill, kind="study",
                 inputs=[*([source] if source and Path(source).exists() else []), *inputs])
    return {k: Path(out) / p.name for k, p in written.items()}
