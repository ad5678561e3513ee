"""A batch's result rows (``core.batch.run_batch``) as text: JSON lines, or CSV."""

from __future__ import annotations

import csv
import io
import json
from typing import Any, Callable, Iterable, Iterator

from ..core.batch import QUERY_COLUMNS, RESULT_KEYS
from ..core.tradeoffs import VALUE_OF_TIME_KEY, WITHIN_KEY

#: A CSV result row's columns after the ``RESULT_KEYS``: the savings of ``all``, or the error.
CSV_EXTRA = ("saving_vs_distance_pct", "saving_vs_time_pct", "error")
#: A CSV result's columns.
CSV_COLUMNS = (*QUERY_COLUMNS, *RESULT_KEYS, *CSV_EXTRA)
_NODES_AT = CSV_COLUMNS.index("nodes")


def tradeoff_columns(value_of_time: bool, within: bool) -> tuple[str, ...]:
    """The CSV columns after ``CSV_COLUMNS`` of a batch asked for money against time: the
    value of time (and the allowance), then the ``RESULT_KEYS`` of each route asked for,
    prefixed by its key (``value_of_time_cost_usd``, ``within_time_h``); none when neither
    is asked for."""
    if not (value_of_time or within):
        return ()
    keys = (VALUE_OF_TIME_KEY,) * value_of_time + (WITHIN_KEY,) * within
    return (("value_of_time",) + ("max_extra_minutes",) * within
            + tuple(f"{key}_{k}" for key in keys for k in RESULT_KEYS))
#: What makes the csv module quote a field (its delimiter, quote character and line ends).
_QUOTED = (",", '"', "\r", "\n")


def jsonl_lines(results: Iterable[dict[str, Any]], *, header: bool = True,
                extra: tuple[str, ...] = ()) -> Iterator[str]:
    """Result rows as JSON lines (``header`` and ``extra`` are for symmetry with ``csv_lines``:
    there is no header, and a row has the keys it has)."""
    for r in results:
        yield json.dumps(r, ensure_ascii=False, allow_nan=False) + "\n"


def csv_lines(results: Iterable[dict[str, Any]], *, header: bool = True,
              extra: tuple[str, ...] = ()) -> Iterator[str]:
    """Result rows as CSV text: the header (unless ``header`` is false), then one line a row,
    ``nodes`` joined by spaces (a list, or already text) and the savings of ``all`` as
    ``CSV_EXTRA`` columns; then the ``extra`` columns (``tradeoff_columns``), from the row's
    keys and its money-against-time ``routes``."""
    columns = (*CSV_COLUMNS, *extra)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")

    def line(values: list) -> str:
        writer.writerow(values)
        text = buf.getvalue()
        buf.seek(0)
        buf.truncate()
        return text

    if header:
        yield line(list(columns))
    for r in results:
        row = dict(r)
        nodes = row.get("nodes", "")
        if not isinstance(nodes, str):
            nodes = " ".join(map(str, nodes))
        for other, saving in row.pop("savings", {}).items():
            row[f"saving_vs_{other}_pct"] = saving["saving_pct"]
        if extra:
            for key in (VALUE_OF_TIME_KEY, WITHIN_KEY):
                for k, value in (row.get("routes") or {}).get(key, {}).items():
                    row[f"{key}_{k}"] = (" ".join(map(str, value)) if isinstance(value, list)
                                         else value)
        values = [row.get(k, "") for k in columns]
        if any(c in nodes for c in _QUOTED):
            values[_NODES_AT] = nodes
            yield line(values)
        else:  # the csv module takes 45 us to scan a route's 1.5 KB of ids that need no quotes
            yield (line(values[:_NODES_AT])[:-1] + "," + nodes + ","
                   + line(values[_NODES_AT + 1:]))


#: The text formats of a batch (``batch_workers.batch_text``).
FORMATS: dict[str, Callable[..., Iterator[str]]] = {"jsonl": jsonl_lines, "csv": csv_lines}
