"""Finding routes: the route of one objective between two nodes, or several objectives' routes
side by side (``compare``), found by the network's point engine and priced alike."""

from __future__ import annotations

from typing import Any, Callable, Hashable, Iterable, Mapping

import numpy as np

from .._errors import VpcroError, raised
from .network import Network
from .point import engine
from .pricing import price_routes
from .results import Comparison, Route
from .search import Tree
from .vehicles import DEFAULT_SOC, Prices, Vehicle, check_soc, resolve_vehicle
from .vocabulary import OBJECTIVES, check_objective


def route(net: Network, origin: Hashable, destination: Hashable, vehicle: Vehicle | str, *,
          soc: float = DEFAULT_SOC, objective: str = "cost", prices: Prices = Prices(),
          vehicles: Mapping[str, Vehicle] | None = None) -> Route:
    """The route between two nodes that minimises an objective, priced for a vehicle.

    Of several routes with the least value, which one is returned may depend on the queries
    asked before in the process (``compare``'s ``tree_fn``); that value does not.

    Parameters
    ----------
    net, origin, destination, vehicle, soc, prices, vehicles
        As for ``compare``.
    objective
        ``distance``, ``time`` or ``cost``.

    Returns
    -------
    Route

    Raises
    ------
    NoRouteError, VpcroError
        As ``compare``.
    """
    return compare(net, origin, destination, vehicle, soc=soc, objectives=(objective,),
                   prices=prices, vehicles=vehicles).routes[objective]


def compare(net: Network, origin: Hashable, destination: Hashable, vehicle: Vehicle | str, *,
            soc: float = DEFAULT_SOC, objectives: Iterable[str] = OBJECTIVES,
            prices: Prices = Prices(), vehicles: Mapping[str, Vehicle] | None = None,
            tree_fn: Callable[..., Tree] | None = None) -> Comparison:
    """The routes of several objectives between two nodes, priced alike for one vehicle.

    Parameters
    ----------
    net
        The network.
    origin, destination
        Node ids.
    vehicle
        A ``Vehicle`` or a library name.
    soc
        The state of charge at the start.
    objectives
        Which strategies' routes, in the order wanted.
    prices
        Energy prices.
    vehicles
        The library names are looked up in (the shipped one by default).
    tree_fn
        The tree search, called as ``search.tree`` is, wherever a tree answers (a
        ``search.TreeCache`` reuses trees across queries). The network's ``point.engine``
        chooses: a tree the cache holds, else its contraction hierarchy once that pays (to
        within ``cch.GAP`` of the tree's objective), else a tree. So among routes of equal
        cost, which one is returned may depend on the queries asked before; the cost does not.

    Returns
    -------
    Comparison

    Raises
    ------
    NoRouteError
        When the destination cannot be reached.
    VpcroError
        For an unknown node, vehicle or objective, or an invalid ``soc``.
    """
    (found,) = compare_many(net, [(origin, destination)], vehicle, soc=soc,
                            objectives=objectives, prices=prices, vehicles=vehicles,
                            tree_fn=tree_fn)
    return raised(found)


def compare_many(net: Network, pairs: Iterable[tuple[Hashable, Hashable]],
                 vehicle: Vehicle | str, *, soc: float = DEFAULT_SOC,
                 objectives: Iterable[str] = OBJECTIVES, prices: Prices = Prices(),
                 vehicles: Mapping[str, Vehicle] | None = None,
                 tree_fn: Callable[..., Tree] | None = None
                 ) -> list[Comparison | VpcroError]:
    """``compare`` of each ``(origin, destination)`` pair of node ids, or the error it raised
    (an unknown node, no route), for one vehicle, state of charge and prices: each objective's
    routes found together (``point.PointEngine.paths``) and priced together
    (``price_routes``).

    Raises
    ------
    VpcroError
        For an unknown vehicle or objective, or an invalid ``soc``: every pair's.
    """
    v = resolve_vehicle(vehicle, vehicles)
    soc = check_soc(soc)
    objectives = [check_objective(o) for o in objectives]
    out: list[Any] = []
    for origin, destination in pairs:
        try:
            out.append((net.node_index(origin), net.node_index(destination)))
        except VpcroError as exc:
            out.append(exc)
    pending = [k for k, pair in enumerate(out) if not isinstance(pair, VpcroError)]
    pairs_of = {k: out[k] for k in pending}
    found: dict[int, list[tuple[str, np.ndarray]]] = {k: [] for k in pending}
    for objective in objectives:
        paths = engine(net).paths([pairs_of[k] for k in pending], objective, vehicle=v,
                                  soc=soc, prices=prices, trees=tree_fn)
        for k, segs in zip(pending, paths):
            if isinstance(segs, VpcroError):
                out[k] = segs
            else:
                found[k].append((objective, segs))
        pending = [k for k in pending if not isinstance(out[k], VpcroError)]
    # Every route of every objective priced in one pass.
    each = [(k, objective, segs) for k in pending for objective, segs in found[k]]
    priced = iter(price_routes(net, [segs for _, _, segs in each], v, soc=soc, prices=prices,
                               objective=[objective for _, objective, _ in each],
                               origins=[net.node_ids[pairs_of[k][0]] for k, _, _ in each]))
    for k in pending:
        out[k] = Comparison({objective: next(priced) for objective, _ in found[k]})
    return out
