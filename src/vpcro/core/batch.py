"""Many queries on one loaded network: the one batch loop, and the query CSV's rows.

``run_queries`` serves ``vpcro batch`` and ``POST /v1/batch`` alike: the queries go through
``queries.answer_many`` (those of one vehicle, state of charge and objective routed and priced
together, each answered as ``queries.answer`` answers it alone) and come out as ``Outcome``
objects, each its answer or its error, in input order. The
CLI writes outcomes as the rows of ``run_batch``, as text (``batch_text``: JSON lines or CSV,
answered by several processes for a big batch); the service as its JSON items.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass
from itertools import islice
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping

import numpy as np

from .._checks import SNAP_DISTANCE_M, shown
from .._errors import VpcroError
from .._io import paused_gc, read_csv
from .._processes import ordered_map
from . import point
from .endpoints import DEFAULT_MAX_SNAP_M
from .network import Network
from .queries import Answer, Query, answer_many
from .search import Tree, TreeCache
from .vehicles import DEFAULT_SOC, Prices, Vehicle, VehicleLibrary
from .vocabulary import ALL, objectives_of

#: The query CSV's columns; the first three are required.
QUERY_COLUMNS = ("origin", "destination", "vehicle", "soc", "objective")
#: A batch result row's route figures, after the query's columns.
RESULT_KEYS = ("nodes", "distance_mi", "time_h", "cost_usd", "electricity_kwh", "gasoline_gal",
               "toll_usd", "feasible", "message", "switch_to_gasoline_mi")
#: A CSV result row's columns after the ``RESULT_KEYS``: the savings of ``all``, or the error.
CSV_EXTRA = ("saving_vs_distance_pct", "saving_vs_time_pct", "error")
#: A CSV result's columns.
CSV_COLUMNS = (*QUERY_COLUMNS, *RESULT_KEYS, *CSV_EXTRA)
_NODES_AT = CSV_COLUMNS.index("nodes")
#: What makes the csv module quote a field (its delimiter, quote character and line ends).
_QUOTED = (",", '"', "\r", "\n")
#: Queries answered together (``queries.answer_many``): enough that each group of one vehicle,
#: state of charge and objective is routed and priced in one pass, few enough that outcomes
#: come out as they are answered.
CHUNK = 500
#: Queries a worker process answers at a time, when several answer a batch: enough that
#: handing a block over costs little beside answering it, few enough that the workers finish
#: together.
BLOCK = 2_000


def read_queries(path: str | Path) -> list[dict[str, str]]:
    """Read a query CSV.

    Parameters
    ----------
    path
        A CSV with columns ``origin,destination,vehicle`` and optional ``soc`` (default 0.9) and
        ``objective`` (``cost``, ``distance``, ``time`` or ``all``; default cost). Ends are node
        ids or ``"lon,lat"``.

    Returns
    -------
    list of dict
        The rows, values as text.

    Raises
    ------
    VpcroError
        For a file that cannot be read, or lacks a required column.
    """
    header, rows = read_csv(path, "queries")
    missing = [c for c in QUERY_COLUMNS[:3] if c not in header]
    if missing:
        raise VpcroError(f"{path}: missing column {missing[0]!r} (header needs "
                         f"{','.join(QUERY_COLUMNS)})")
    return rows


def query_from_row(row: Mapping[str, Any], *, prices: Prices = Prices()) -> Query:
    """Read a query from a row with the ``QUERY_COLUMNS`` (values as text or as values).

    Parameters
    ----------
    row
        The row; ``soc`` and ``objective`` may be missing or empty.
    prices
        The prices the query is priced at.

    Returns
    -------
    Query
        For the row's objective, or every objective for ``all``.

    Raises
    ------
    VpcroError
        For a ``soc`` that is not a number or an unknown objective.
    """
    objectives = objectives_of(str(row.get("objective") or "cost"))
    soc = row.get("soc")
    return Query(origin=row.get("origin", ""), destination=row.get("destination", ""),
                 vehicle=str(row.get("vehicle", "")),
                 soc=_soc(soc) if isinstance(soc, str) or soc is None else soc,
                 objectives=objectives, prices=prices)


def _soc(text: str | None) -> float:
    if text is None or text == "":  # no soc column, or an empty cell
        return DEFAULT_SOC
    try:
        return float(text)
    except ValueError:
        raise VpcroError(f"soc must be a number, got {shown(text)}") from None


@dataclass(frozen=True, eq=False)
class Outcome:
    """What became of one query of a batch: its answer, or its error.

    Attributes
    ----------
    item
        The query as given (a ``Query``, or a row mapping).
    answer
        The answer, or None when the query failed.
    error
        Why it failed (its ``code`` says what kind of failure), or None.
    """

    item: Query | Mapping[str, Any]
    answer: Answer | None = None
    error: VpcroError | None = None

    @property
    def ok(self) -> bool:
        """Whether the query was answered."""
        return self.error is None


def run_queries(net: Network, items: Iterable[Query | Mapping[str, Any]], *,
                vehicles: VehicleLibrary | None = None, prices: Prices = Prices(),
                max_snap_m: float = DEFAULT_MAX_SNAP_M,
                tree_fn: Callable[..., Tree] | None = None) -> Iterator[Outcome]:
    """Answer each query in order; a query that fails gets its error and the others go on.

    Parameters
    ----------
    net
        The network.
    items
        ``Query`` objects, or rows read by ``query_from_row``.
    vehicles
        The library vehicle names are looked up in (the shipped one by default).
    prices
        The prices of rows (a ``Query`` carries its own).
    max_snap_m
        The farthest a position may be from its nearest node, in metres.
    tree_fn
        Called as ``search.tree`` is (default: a ``search.TreeCache`` for this batch), so
        queries that share an origin search once.

    Yields
    ------
    Outcome
        One per item, in order.

    Raises
    ------
    VpcroError
        Before the first outcome, for a ``max_snap_m`` outside its range: it is the batch's,
        not one query's.
    """
    SNAP_DISTANCE_M.check(max_snap_m, "max_snap_m")
    trees = tree_fn if tree_fn is not None else TreeCache()
    items = iter(items)
    while chunk := list(islice(items, CHUNK)):
        read: list[Query | VpcroError] = []
        for item in chunk:
            try:
                read.append(item if isinstance(item, Query)
                            else query_from_row(item, prices=prices))
            except VpcroError as exc:
                read.append(exc)
        queries = [q for q in read if isinstance(q, Query)]
        found = iter(answer_many(net, queries, vehicles=vehicles, max_snap_m=max_snap_m,
                                 tree_fn=trees))
        for item, query in zip(chunk, read):
            result = query if isinstance(query, VpcroError) else next(found)
            yield Outcome(item, error=result) if isinstance(result, VpcroError) \
                else Outcome(item, answer=result)


def run_batch(net: Network, rows: Iterable[Query | Mapping[str, Any]], *,
              vehicles: VehicleLibrary | None = None, prices: Prices = Prices(),
              max_snap_m: float = DEFAULT_MAX_SNAP_M, nodes_text: bool = False
              ) -> Iterator[dict[str, Any]]:
    """Route each query and yield one result row per query, in order.

    Parameters
    ----------
    net, rows, vehicles, prices, max_snap_m
        As for ``run_queries``.
    nodes_text
        As for ``result_row``.

    Yields
    ------
    dict
        ``result_row`` of each outcome.
    """
    for outcome in run_queries(net, rows, vehicles=vehicles, prices=prices,
                               max_snap_m=max_snap_m):
        yield result_row(outcome, nodes_text=nodes_text)


def result_row(outcome: Outcome, *, nodes_text: bool = False) -> dict[str, Any]:
    """A batch result row: the query's columns, then its route's figures or ``error``.

    Parameters
    ----------
    outcome
        The outcome of one query.
    nodes_text
        Whether ``nodes`` is the ids as one text, joined by spaces (a CSV's), not a list; the
        ``routes`` of ``all`` then hold no ids (``nodes`` None), as a CSV row does not show them.

    Returns
    -------
    dict
        The ``QUERY_COLUMNS`` as given, then the ``RESULT_KEYS`` of the route of the query's
        objective; for several objectives (``all``), the least-cost route's, plus ``routes``
        (each strategy's figures) and ``savings``. A failed query has ``error`` instead.
    """
    row = _columns(outcome.item)
    if outcome.error is not None:
        row["error"] = str(outcome.error)
        return row
    routes = outcome.answer.comparison.routes
    objective = next(iter(routes)) if len(routes) == 1 else ALL
    main = routes["cost"] if "cost" in routes else next(iter(routes.values()))
    figures = {k: r.to_dict(segments=False, nodes=not nodes_text) for k, r in routes.items()}
    row.update(soc=main.soc, objective=objective)
    row.update({k: figures[main.objective][k] for k in RESULT_KEYS})
    if nodes_text:
        row["nodes"] = main.nodes_text()
    if len(routes) > 1:
        row["routes"] = {k: {key: f[key] for key in RESULT_KEYS} for k, f in figures.items()}
        row["savings"] = outcome.answer.comparison.savings()
    return row


def _columns(item: Query | Mapping[str, Any]) -> dict[str, Any]:
    """The ``QUERY_COLUMNS`` of a query as it was given."""
    if not isinstance(item, Query):
        return {c: item.get(c, "") for c in QUERY_COLUMNS}
    vehicle = item.vehicle
    return {"origin": item.origin, "destination": item.destination,
            "vehicle": vehicle.name if isinstance(vehicle, Vehicle) else vehicle,
            "soc": item.soc,
            "objective": item.objectives[0] if len(item.objectives) == 1 else ALL}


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


#: The text formats of ``batch_text``.
FORMATS: dict[str, Callable[..., Iterator[str]]] = {"jsonl": jsonl_lines, "csv": csv_lines}


def batch_text(net: Network, rows: list[Query | Mapping[str, Any]], fmt: str, *,
               workers: int = 1, vehicles: VehicleLibrary | None = None,
               prices: Prices = Prices(), max_snap_m: float = DEFAULT_MAX_SNAP_M
               ) -> Iterator[str]:
    """A batch's result rows as text, in input order, answered by up to ``workers`` processes.

    The network's contraction hierarchy is built first when the batch is big enough to pay for it
    (``point.PointEngine.expect``). With more than one worker and more than one ``BLOCK`` of
    queries, each worker answers whole blocks and writes their text; where the platform allows
    (``_processes.start_method``) the workers are forked, sharing the loaded network and its
    prepared hierarchy instead of copying them.

    Parameters
    ----------
    net, vehicles, prices, max_snap_m
        As for ``run_queries``.
    rows
        The queries.
    fmt
        A key of ``FORMATS``.
    workers
        The most processes to answer in.

    Yields
    ------
    str
        Pieces of the text, to be written in order.

    Raises
    ------
    VpcroError
        As ``run_queries``, and when a worker process dies.
    """
    write = FORMATS[fmt]
    options = {"vehicles": vehicles, "prices": prices, "max_snap_m": max_snap_m}
    SNAP_DISTANCE_M.check(max_snap_m, "max_snap_m")  # the batch's, before any query
    engine = point.engine(net)
    engine.expect(len(rows))
    blocks = [rows[i:i + BLOCK] for i in range(0, len(rows), BLOCK)]
    yield from write((), header=True)
    if workers <= 1 or len(blocks) <= 1:
        for block in blocks:
            yield _block_text(net, block, fmt, options)
        return
    hierarchy = engine.hierarchy
    state = (net, None if hierarchy is None else hierarchy.order, fmt, options)
    yield from ordered_map(_answer_block, blocks, min(workers, len(blocks)),
                           initializer=_start_worker, initargs=(state,),
                           what="a batch worker")


def _block_text(net: Network, block: list, fmt: str, options: dict[str, Any]) -> str:
    """A block's result rows as text (no header), in the block's order.

    The block is answered in another order: the queries of one vehicle, state of charge and
    objective together, each group's by the contraction order of its origins, so that
    consecutive queries search overlapping parts of one metric (measured on Porto all-roads:
    about a quarter less time a query than in random order).
    """
    hierarchy = point.engine(net).hierarchy
    rank = None if hierarchy is None else hierarchy.rank
    order = sorted(range(len(block)), key=lambda k: _locality(net, block[k], rank))
    rows: list[dict[str, Any] | None] = [None] * len(block)
    # A block's queries make a few dozen short-lived containers each and hardly a cycle: the
    # collector's young collections would take a quarter of the time (measured on Porto
    # all-roads). It runs again after the block, bounded by the block's size.
    with paused_gc():
        for k, row in zip(order, run_batch(net, [block[k] for k in order],
                                           nodes_text=fmt == "csv", **options)):
            rows[k] = row
        return "".join(FORMATS[fmt](rows, header=False))


def _locality(net: Network, item: Query | Mapping[str, Any], rank: np.ndarray | None
              ) -> tuple[str, str, str, int]:
    if isinstance(item, Query):
        vehicle, soc, objective, origin = item.vehicle, item.soc, item.objectives, item.origin
    else:
        vehicle, soc, objective, origin = (item.get(c) for c in
                                           ("vehicle", "soc", "objective", "origin"))
    where = -1
    if rank is not None:
        try:
            where = int(rank[net.node_index(origin)])
        except VpcroError:  # a position, or no node: placed when answered
            pass
    return repr(vehicle), repr(soc), repr(objective), where


_WORKER: tuple | None = None


def _start_worker(state: tuple) -> None:
    global _WORKER
    _WORKER = state
    net, order = state[0], state[1]
    if order is not None:  # forked, the hierarchy came along and this is a no-op
        point.prepare(net, order)


def _answer_block(block: list) -> str:
    net, _, fmt, options = _WORKER
    return _block_text(net, block, fmt, options)
