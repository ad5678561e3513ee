"""Many routes from one loaded network: a CSV of queries in, one result per query out."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

from .._errors import VpcroError
from .._io import read_csv
from .costs import OBJECTIVES
from .network import Network
from .routes import compare, resolve_vehicle
from .search import TreeCache
from .vehicles import Prices, Vehicle

QUERY_COLUMNS = ("origin", "destination", "vehicle", "soc", "objective")
DEFAULT_SOC = 0.9
RESULT_KEYS = ("nodes", "distance_mi", "time_h", "cost_usd", "electricity_kwh", "gasoline_gal",
               "feasible", "message", "switch_to_gasoline_mi")


def read_queries(path: str | Path) -> list[dict[str, str]]:
    """Read a query CSV with columns ``origin,destination,vehicle`` and optional ``soc``
    (default 0.9) and ``objective`` (``cost``, ``distance``, ``time`` or ``all``; default cost)."""
    header, rows = read_csv(path, "queries")
    missing = [c for c in QUERY_COLUMNS[:3] if c not in header]
    if missing:
        raise VpcroError(f"{path}: missing column {missing[0]!r} (header needs "
                         f"{','.join(QUERY_COLUMNS)})")
    return rows


def _soc(text: str | None) -> float:
    if text is None or text == "":  # no soc column, or an empty cell
        return DEFAULT_SOC
    try:
        return float(text)
    except ValueError:
        raise VpcroError(f"soc must be a number, got {text!r}") from None


def run_batch(net: Network, queries: Iterable[Mapping[str, Any]], *,
              vehicles: Mapping[str, Vehicle] | None = None,
              prices: Prices = Prices()) -> Iterator[dict[str, Any]]:
    """Route each query (a mapping with the ``QUERY_COLUMNS``) and yield one result per query, in
    order: the query's fields plus the route's figures, or ``error`` for a query that fails.

    An ``objective`` of ``all`` yields the least-cost route's figures plus ``routes`` (each
    strategy's figures) and ``savings``.
    """
    cache = TreeCache()
    for row in queries:
        result: dict[str, Any] = {c: row.get(c, "") for c in QUERY_COLUMNS}
        try:
            objective = str(row.get("objective") or "cost")
            if objective != "all" and objective not in OBJECTIVES:
                raise VpcroError(f"unknown objective {objective!r} (expected one of "
                                 f"{', '.join(OBJECTIVES)}, all)")
            soc = row.get("soc")
            soc = _soc(soc) if isinstance(soc, str) or soc is None else soc
            vehicle = resolve_vehicle(str(row.get("vehicle", "")), vehicles)
            comparison = compare(net, row.get("origin", ""), row.get("destination", ""), vehicle,
                                 soc,
                                 objectives=OBJECTIVES if objective == "all" else (objective,),
                                 prices=prices, tree_fn=cache)
        except VpcroError as exc:
            result["error"] = str(exc)
            yield result
            continue
        main = comparison.routes["cost" if objective == "all" else objective]
        figures = main.to_dict(segments=False)
        result.update(soc=main.soc, objective=objective)
        result.update({k: figures[k] for k in RESULT_KEYS})
        if objective == "all":
            result["routes"] = {k: {key: r.to_dict(segments=False)[key] for key in RESULT_KEYS}
                                for k, r in comparison.routes.items()}
            result["savings"] = comparison.savings()
        yield result
