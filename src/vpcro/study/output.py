"""Writing a study's folder whole or not at all: the pairs, the summary, figures and report."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from .._errors import VpcroError
from .._io import give_normal_mode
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
    """Write ``pairs.parquet`` (or ``.csv``), ``summary.json``, the figures and
    ``report.html``/``report.md`` into ``out``, all or nothing: everything is written into a
    temporary folder beside ``out`` and renamed at the end, so an interrupted study leaves no
    partial outputs (an older ``out`` is replaced only once the new one is complete)."""
    out = Path(out)
    parent = out.parent if str(out.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=parent))
        give_normal_mode(tmp, folder=True)
    except OSError as exc:
        raise VpcroError(f"{out}: cannot write the study: {exc.strerror or exc}") from None
    try:
        written = {"pairs": _write_pairs(result.pairs, tmp)}
        summary_path = tmp / "summary.json"
        summary_path.write_text(json.dumps(result.summary, indent=2, ensure_ascii=False,
                                           allow_nan=False) + "\n", encoding="utf-8")
        written["summary"] = summary_path
        if fail_after == "summary":
            raise RuntimeError("injected failure after summary.json")
        if figures:
            figs = report.write_figures(result, tmp)
            (tmp / "report.md").write_text(report.render_markdown(result, figs), encoding="utf-8")
            (tmp / "report.html").write_text(report.render_html(result, figs), encoding="utf-8")
            written.update(figs)
            written["report_md"], written["report_html"] = tmp / "report.md", tmp / "report.html"
        old = None
        try:
            if out.exists():
                old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=parent))
                os.replace(out, old / out.name)
            os.replace(tmp, out)
        except BaseException:
            if old is not None and not out.exists() and (old / out.name).exists():
                os.replace(old / out.name, out)  # the older study goes back in place
            raise
        finally:
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {k: out / p.relative_to(tmp) for k, p in written.items()}
