"""One query, from any front end: place its ends, find its vehicle, route and price it.

``vpcro route``, each row of ``vpcro batch``, ``POST /v1/route`` and each item of
``POST /v1/batch`` are all answered by ``answer``, or by ``answer_many`` for many at once (the
same answers, each query's routes found and priced with those of the same vehicle); what fails
raises a ``VpcroError`` whose ``code`` says what kind of failure it is.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

from .._errors import VpcroError, raised
from .endpoints import DEFAULT_MAX_SNAP_M, Endpoint, resolve_endpoint
from .network import Network
from .compare import compare_many
from .results import Comparison
from .search import Tree
from .vehicles import DEFAULT_SOC, Prices, Vehicle, VehicleLibrary, check_soc, resolve_vehicle
from .vocabulary import OBJECTIVES, check_objective


@dataclass(frozen=True)
class Query:
    """A trip to route, as a front end received it.

    Attributes
    ----------
    origin, destination
        Node ids, ``"lon,lat"`` strings or ``(lon, lat)`` pairs (``endpoints.resolve_endpoint``).
    vehicle
        A ``Vehicle``, a library name, or a vehicle's fields (``vehicles.resolve_vehicle``).
    soc
        The state of charge at the start.
    objectives
        Which strategies' routes, in the order wanted.
    prices
        Energy prices.
    """

    origin: Any
    destination: Any
    vehicle: Vehicle | str | Mapping[str, Any]
    soc: float = DEFAULT_SOC
    objectives: tuple[str, ...] = OBJECTIVES
    prices: Prices = Prices()


@dataclass(frozen=True, eq=False)
class Answer:
    """A query's routes, and where its ends were placed.

    Attributes
    ----------
    query
        The query answered.
    origin, destination
        Where its ends are on the network.
    vehicle
        The vehicle it was priced for.
    comparison
        The route of each objective asked for.
    """

    query: Query
    origin: Endpoint
    destination: Endpoint
    vehicle: Vehicle
    comparison: Comparison


def answer(net: Network, query: Query, *, vehicles: VehicleLibrary | None = None,
           max_snap_m: float = DEFAULT_MAX_SNAP_M,
           tree_fn: Callable[..., Tree] | None = None) -> Answer:
    """Answer one query.

    Parameters
    ----------
    net
        The network.
    query
        The query.
    vehicles
        The library vehicle names are looked up in (the shipped one by default).
    max_snap_m
        The farthest a position may be from its nearest node, in metres.
    tree_fn
        As for ``compare.compare``.

    Returns
    -------
    Answer

    Raises
    ------
    VpcroError
        With its ``code``: ``unknown_node`` or ``too_far`` for an end, ``unknown_vehicle`` or
        ``invalid_vehicle``, ``no_route``, ``invalid_request`` for anything else (an invalid
        ``soc`` or objective, a position out of range).
    """
    (found,) = answer_many(net, [query], vehicles=vehicles, max_snap_m=max_snap_m,
                           tree_fn=tree_fn)
    return raised(found)


def answer_many(net: Network, queries: Sequence[Query], *,
                vehicles: VehicleLibrary | None = None,
                max_snap_m: float = DEFAULT_MAX_SNAP_M,
                tree_fn: Callable[..., Tree] | None = None) -> list[Answer | VpcroError]:
    """``answer`` of each query, or the error it raised, in order.

    The queries of one vehicle, state of charge, objectives and prices are routed and priced
    together (``compare.compare_many``), each answered as ``answer`` answers it alone.
    """
    out: list[Answer | VpcroError | None] = [None] * len(queries)
    groups: dict[tuple, list[int]] = {}
    for k, q in enumerate(queries):
        # Equal by identity where a value may be unhashable (a vehicle's fields) or costly to
        # compare: at worst equal queries are answered in two groups.
        vehicle = q.vehicle if isinstance(q.vehicle, str) else id(q.vehicle)
        groups.setdefault((vehicle, repr(q.soc), repr(q.objectives), id(q.prices)),
                          []).append(k)
    for members in groups.values():
        ends: dict[int, tuple[Endpoint, Endpoint]] = {}
        for k in members:
            q = queries[k]
            try:
                ends[k] = (resolve_endpoint(net, q.origin, max_snap_m=max_snap_m, name="origin"),
                           resolve_endpoint(net, q.destination, max_snap_m=max_snap_m,
                                            name="destination"))
            except VpcroError as exc:
                out[k] = exc
        if not ends:
            continue
        first = queries[members[0]]
        try:
            vehicle = resolve_vehicle(first.vehicle, vehicles)
            soc = check_soc(first.soc)
            objectives = tuple(dict.fromkeys(check_objective(o) for o in first.objectives))
            if not objectives:
                raise VpcroError("a query needs at least one objective")
            found = compare_many(net, [(o.node, d.node) for o, d in ends.values()], vehicle,
                                 soc=soc, objectives=objectives, prices=first.prices,
                                 tree_fn=tree_fn)
        except VpcroError as exc:
            found = [exc] * len(ends)
        for (k, (o, d)), comparison in zip(ends.items(), found):
            out[k] = comparison if isinstance(comparison, VpcroError) else Answer(
                queries[k], o, d, vehicle, comparison)
    return out
