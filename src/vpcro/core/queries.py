"""One query, from any front end: place its ends, find its vehicle, route and price it.

``vpcro route``, each row of ``vpcro batch``, ``POST /v1/route`` and each item of
``POST /v1/batch`` are all answered by ``answer``; what fails raises a ``VpcroError`` whose
``code`` says what kind of failure it is.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping

from .._errors import VpcroError
from .endpoints import DEFAULT_MAX_SNAP_M, Endpoint, resolve_endpoint
from .network import Network
from .routes import Comparison, compare, resolve_vehicle
from .search import Tree
from .vehicles import DEFAULT_SOC, Prices, Vehicle, VehicleLibrary, check_soc
from .vocabulary import OBJECTIVES, check_objective


@dataclass(frozen=True)
class Query:
    """A trip to route, as a front end received it.

    Attributes
    ----------
    origin, destination
        Node ids, ``"lon,lat"`` strings or ``(lon, lat)`` pairs (``endpoints.resolve_endpoint``).
    vehicle
        A ``Vehicle``, a library name, or a vehicle's fields (``routes.resolve_vehicle``).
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
        As for ``routes.compare``.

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
    origin = resolve_endpoint(net, query.origin, max_snap_m=max_snap_m, name="origin")
    destination = resolve_endpoint(net, query.destination, max_snap_m=max_snap_m,
                                   name="destination")
    vehicle = resolve_vehicle(query.vehicle, vehicles)
    soc = check_soc(query.soc)
    objectives = tuple(dict.fromkeys(check_objective(o) for o in query.objectives))
    if not objectives:
        raise VpcroError("a query needs at least one objective")
    comparison = compare(net, origin.node, destination.node, vehicle, soc=soc,
                         objectives=objectives, prices=query.prices, tree_fn=tree_fn)
    return Answer(query, origin, destination, vehicle, comparison)
