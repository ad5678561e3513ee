"""Writing a study's folder whole or not at all: the pairs, the summary, figures and report."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .._io import write_folder
from . import report
from .results import StudyResult


def _write_pairs(pairs: dict[str, np.ndarray], folder: Path) -> Path:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        import csv

        path = folder / "pairs.csv"
        with open(path, "w", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            writer.writerow(pairs)
            writer.writerows(zip(*(col.tolist() for col in pairs.values())))
        return path
    path = folder / "pairs.parquet"
    try:
        table = pa.table({k: (v.tolist() if v.dtype == object else v) for k, v in pairs.items()})
    except (pa.ArrowTypeError, pa.ArrowInvalid):  # node ids mixing strings and integers
        table = pa.table({k: ([str(x) for x in v.tolist()] if v.dtype == object else v)
                          for k, v in pairs.items()})
    pq.write_table(table, path, compression="zstd")
    return path


def write_study(result: StudyResult, out: str | Path, *, figures: bool = True,
                fail_after: str | None = None) -> dict[str, Path]:
    """Write a study's folder, all or nothing.

    ``pairs.parquet`` (``pairs.csv`` without pyarrow), ``summary.json``, the figures and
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
        When the folder is refused or cannot be written; ``out`` is then as it was.
    """
    written: dict[str, Path] = {}

    def fill(folder: Path) -> None:
        written["pairs"] = _write_pairs(result.pairs, folder)
        summary_path = folder / "summary.json"
        summary_path.write_text(json.dumps(result.summary.to_dict(), indent=2,
                                           ensure_ascii=False, allow_nan=False) + "\n",
                                encoding="utf-8")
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
                         inputs=[source] if source and Path(source).exists() else [])
    return {k: Path(out) / p.name for k, p in written.items()}
