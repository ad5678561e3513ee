"""Many queries on one loaded network: the one batch loop, and the query CSV's rows.

``run_queries`` serves ``vpcro batch`` and ``POST /v1/batch`` alike: the queries go through
``queries.answer_many`` (those of one vehicle, state of charge and objective routed and priced
together, each answered as ``queries.answer`` answers it alone) and come out as ``Outcome``
objects, each its answer or its error, in input order. The
CLI writes outcomes as the rows of ``run_batch``, as text (``formats.batch_output``: JSON lines
or CSV, answered by several processes for a big batch); the service as its JSON items.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import islice
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping

from .._checks import SNAP_DISTANCE_M, VALUE_OF_TIME, is_finite_number, parse_soc, shown
from .._errors import VpcroError
from .._io import read_csv
from .endpoints import DEFAULT_MAX_SNAP_M
from .network import Network
from .queries import Answer, Query, answer_many
from .search import Tree, TreeCache
from .tradeoffs import tradeoffs
from .vehicles import DEFAULT_SOC, Prices, Vehicle, VehicleLibrary
from .vocabulary import ALL, DEFAULT_OBJECTIVE, objectives_of

#: The query CSV's columns; the first three are required.
QUERY_COLUMNS = ("origin", "destination", "vehicle", "soc", "objective")
#: A batch result row's route figures, after the query's columns.
RESULT_KEYS = ("nodes", "distance_mi", "time_h", "cost_usd", "electricity_kwh", "gasoline_gal",
               "toll_usd", "feasible", "message", "switch_to_gasoline_mi")
#: The query CSV's optional column of each row's value of time ($/h; the batch's when empty).
VALUE_OF_TIME_COLUMN = "value_of_time"
#: Queries answered together (``queries.answer_many``): enough that each group of one vehicle,
#: state of charge and objective is routed and priced in one pass, few enough that outcomes
#: come out as they are answered.
CHUNK = 500


def read_queries(path: str | Path) -> list[dict[str, str]]:
    """Read a query CSV.

    Parameters
    ----------
    path
        A CSV with columns ``origin,destination,vehicle`` and optional ``soc`` (``0.9`` or
        ``90%``; default 90%) and ``objective`` (``cost``, ``distance``, ``time`` or ``all``;
        default all, as in ``vpcro route``). Ends are node ids or ``"lon,lat"``.

    Returns
    -------
    list of dict
        The rows, values as text; a field of any length is read, so that a long one is its
        row's error (an unknown node, vehicle or objective, a SOC that is not a number), not
        the file's.

    Raises
    ------
    VpcroError
        For a file that cannot be read, or lacks a required column.
    """
    header, rows = read_csv(path, "queries", any_field_size=True)
    missing = [c for c in QUERY_COLUMNS[:3] if c not in header]
    if missing:
        raise VpcroError(f"{path}: missing column {missing[0]!r} (header needs "
                         f"{','.join(QUERY_COLUMNS)})")
    return rows


def read_values_of_time(rows: list[dict[str, Any]], where: str) -> bool:
    """Check the rows' ``value_of_time`` column before any query, each value as a float in
    place (an empty cell stays empty: the batch's value).

    Parameters
    ----------
    rows
        The rows of ``read_queries``.
    where
        The file, for the message.

    Returns
    -------
    bool
        Whether the rows have the column.

    Raises
    ------
    VpcroError
        Naming the file, the row (its line: the header is line 1) and the range.
    """
    if not rows or VALUE_OF_TIME_COLUMN not in rows[0]:
        return False
    for line, row in enumerate(rows, start=2):
        row[VALUE_OF_TIME_COLUMN] = _value_of_time(row.get(VALUE_OF_TIME_COLUMN),
                                                   f"{where}: row {line}: ")
    return True


def _value_of_time(raw: object, where: str = "") -> float | str:
    """A row's value of time as a float, or ``""`` for an empty cell (the batch's)."""
    if raw is None or (isinstance(raw, str) and raw.strip() == ""):
        return ""
    try:
        number = float(raw) if isinstance(raw, str) else raw
    except ValueError:
        number = raw
    if not is_finite_number(number) or not VALUE_OF_TIME.contains(number):
        raise VpcroError(f"{where}{VALUE_OF_TIME_COLUMN} must be {VALUE_OF_TIME.describe()}, "
                         f"got {shown(raw)}")
    return float(number)


def query_from_row(row: Mapping[str, Any], *, prices: Prices = Prices()) -> Query:
    """Read a query from a row with the ``QUERY_COLUMNS`` (values as text or as values).

    Parameters
    ----------
    row
        The row; ``soc`` and ``objective`` may be missing or empty (``DEFAULT_SOC``; all
        objectives, ``vocabulary.DEFAULT_OBJECTIVE``).
    prices
        The prices the query is priced at.

    Returns
    -------
    Query
        For the row's objective, or every objective for ``all``.

    Raises
    ------
    VpcroError
        For a ``soc`` that is not a state of charge (``0.9`` or ``90%``) or an unknown
        objective.
    """
    objectives = objectives_of(str(row.get("objective") or DEFAULT_OBJECTIVE))
    soc = row.get("soc")
    return Query(origin=row.get("origin", ""), destination=row.get("destination", ""),
                 vehicle=str(row.get("vehicle", "")),
                 soc=_soc(soc) if isinstance(soc, str) or soc is None else soc,
                 objectives=objectives, prices=prices)


def _soc(text: str | None) -> float:
    if text is None or text.strip() == "":  # no soc column, or an empty cell
        return DEFAULT_SOC
    return parse_soc(text, "soc")  # 0.9 or 90%, as on the command line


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
              max_snap_m: float = DEFAULT_MAX_SNAP_M, nodes_text: bool = False,
              value_of_time: float = 0.0, max_extra_minutes: float | None = None
              ) -> Iterator[dict[str, Any]]:
    """Route each query and yield one result row per query, in order.

    Parameters
    ----------
    net, rows, vehicles, prices, max_snap_m
        As for ``run_queries``.
    nodes_text
        As for ``result_row``.
    value_of_time
        US dollars per hour (a row's ``value_of_time``, checked by ``read_values_of_time``,
        overrides it): above 0, each row also gives the route of least money + value of
        time x hours (``add_tradeoffs``).
    max_extra_minutes
        Each row also gives the cheapest route at most this many minutes slower than the
        fastest. With neither, no Pareto search is made.

    Yields
    ------
    dict
        ``result_row`` of each outcome.
    """
    for outcome in run_queries(net, rows, vehicles=vehicles, prices=prices,
                               max_snap_m=max_snap_m):
        row = result_row(outcome, nodes_text=nodes_text)
        try:
            given = "" if isinstance(outcome.item, Query) else _value_of_time(
                outcome.item.get(VALUE_OF_TIME_COLUMN))
        except VpcroError as exc:  # checked already where the rows came from a file
            row["error"] = str(exc)
            continue
        v = value_of_time if given == "" else given
        if v or max_extra_minutes is not None:
            add_tradeoffs(row, net, outcome, value_of_time=v,
                          max_extra_minutes=max_extra_minutes, nodes_text=nodes_text)
        yield row


def add_tradeoffs(row: dict[str, Any], net: Network, outcome: Outcome, *, value_of_time: float,
                  max_extra_minutes: float | None, nodes_text: bool = False) -> None:
    """Add to a result row its trip's money-against-time routes (``tradeoffs.tradeoffs``):
    ``value_of_time`` and ``max_extra_minutes`` as asked, and in ``routes`` (beside the
    strategies') the ``RESULT_KEYS`` of ``tradeoffs.VALUE_OF_TIME_KEY``'s route and of
    ``tradeoffs.WITHIN_KEY``'s. A failed query is left as it is; a search that fails gives the
    row its ``error``, its strategies' figures kept."""
    row["value_of_time"] = value_of_time
    if max_extra_minutes is not None:
        row["max_extra_minutes"] = max_extra_minutes
    if outcome.answer is None:
        return
    found = outcome.answer
    main = next(iter(found.comparison.routes.values()))
    try:
        more = tradeoffs(net, found.origin.node, found.destination.node, found.vehicle,
                         soc=main.soc, prices=main.prices, value_of_time=value_of_time,
                         extra_minutes=max_extra_minutes)
    except VpcroError as exc:
        row["error"] = f"money against time: {exc}"
        return
    routes = row.setdefault("routes", {})
    for key, r in more.routes().items():
        figures = r.to_dict(segments=False, nodes=not nodes_text)
        routes[key] = {k: figures[k] for k in RESULT_KEYS}
        if nodes_text:
            routes[key]["nodes"] = r.nodes_text()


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
