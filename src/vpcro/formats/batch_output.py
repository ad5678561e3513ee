"""A batch's result rows (``core.batch.run_batch``) as text: JSON lines, or CSV."""

from __future__ import annotations

import csv
import io
import json
from typing import Any, Callable, Iterable, Iterator

from ..core.batch import QUERY_COLUMNS, RESULT_KEYS

#: A CSV result row's columns after the ``RESULT_KEYS``: the savings of ``all``, or the error.
CSV_EXTRA = ("saving_vs_distance_pct", "saving_vs_time_pct", "error")
#: A CSV result's columns.
CSV_COLUMNS = (*QUERY_COLUMNS, *RESULT_KEYS, *CSV_EXTRA)
_NODES_AT = CSV_COLUMNS.index("nodes")
#: What makes the csv module quote a field (its delimiter, quote character and line ends).
_QUOTED = (",", '"', "\r", "\n")


def jsonl_lines(results: Iterable[dict[str, Any]], *, header: bool = True) -> Iterator[str]:
    """Result rows as JSON lines (``header`` is for symmetry with ``csv_lines``: there is none).
    """
    for r in results:
        yield json.dumps(r, ensure_ascii=False, allow_nan=False) + "\n"


def csv_lines(results: Iterable[dict[str, Any]], *, header: bool = True) -> Iterator[str]:
    """Result rows as CSV text: the header (unless ``header`` is false), then one line a row,
    ``nodes`` joined by spaces (a list, or already text) and the savings of ``all`` as
    ``CSV_EXTRA`` columns."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")

    def line(values: list) -> str:
        writer.writerow(values)
        text = buf.getvalue()
        buf.seek(0)
        buf.truncate()
        return text

    if header:
        yield line(list(CSV_COLUMNS))
    for r in results:
        row = dict(r)
        nodes = row.get("nodes", "")
        if not isinstance(nodes, str):
            nodes = " ".join(map(str, nodes))
        for other, saving in row.pop("savings", {}).items():
            row[f"saving_vs_{other}_pct"] = saving["saving_pct"]
        values = [row.get(k, "") for k in CSV_COLUMNS]
        if any(c in nodes for c in _QUOTED):
            values[_NODES_AT] = nodes
            yield line(values)
        else:  # the csv module takes 45 us to scan a route's 1.5 KB of ids that need no quotes
            yield (line(values[:_NODES_AT])[:-1] + "," + nodes + ","
                   + line(values[_NODES_AT + 1:]))


#: The text formats of a batch (``batch_workers.batch_text``).
FORMATS: dict[str, Callable[..., Iterator[str]]] = {"jsonl": jsonl_lines, "csv": csv_lines}
