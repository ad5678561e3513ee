"""Pricing a route with the cost model: each segment's energy for the charge left as the vehicle
enters it, and the route's totals."""

from __future__ import annotations

from itertools import accumulate
from typing import Hashable, Iterable, Sequence

import numpy as np

from .._errors import VpcroError
from .costs import charge_depleting_kwh, segment_energy, segment_toll_usd, within_charge
from .network import Network
from .results import Route
from .traffic import CLASSES
from .vehicles import DEFAULT_SOC, Prices, Vehicle, check_soc


def price_route(net: Network, segments: Iterable[int], vehicle: Vehicle, *,
                soc: float = DEFAULT_SOC, prices: Prices = Prices(), objective: str = "cost",
                origin: Hashable | None = None) -> Route:
    """Price a route with the cost model.

    Each segment takes what ``costs.segment_energy`` says for the energy left as the vehicle
    enters it: a plug-in hybrid uses the battery first and splits the segment on which it runs
    out; a battery electric route is feasible when its total is within the usable energy.

    Parameters
    ----------
    net
        The network.
    segments
        Segment indices in driving order.
    vehicle
        The vehicle.
    soc
        The state of charge at the start.
    prices
        Energy prices and the toll rate (``costs.segment_toll_usd``).
    objective
        The objective the route was found for (recorded on the route).
    origin
        The origin's node id (needed for an empty route).

    Returns
    -------
    Route

    Raises
    ------
    VpcroError
        For segments that do not join up, an invalid ``soc``, or an empty route without origin.
    """
    return price_routes(net, [segments], vehicle, soc=soc, prices=prices, objective=objective,
                        origins=[origin])[0]


def price_routes(net: Network, paths: Sequence[Iterable[int]], vehicle: Vehicle, *,
                 soc: float = DEFAULT_SOC, prices: Prices = Prices(),
                 objective: str | Sequence[str] = "cost",
                 origins: Sequence[Hashable | None] | None = None) -> list[Route]:
    """Price many routes of one vehicle, state of charge and prices, as ``price_route`` prices
    each, in one pass over all their segments.

    A route's figures do not depend on the others priced with it: each total is summed over
    the route's own segments in driving order (``numpy.bincount``), and a plug-in hybrid's
    charge is used up along each route separately.

    Parameters
    ----------
    net, vehicle, soc, prices
        As for ``price_route``.
    paths
        Each route's segment indices in driving order.
    objective
        The objective the routes were found for, or each route's.
    origins
        Each route's origin node id, or None (needed for an empty route).

    Returns
    -------
    list of Route
        In the order of ``paths``.

    Raises
    ------
    VpcroError
        As ``price_route``, for the first route that fails.
    """
    paths = [np.asarray(p if isinstance(p, np.ndarray) else list(p), dtype=np.int64)
             for p in paths]
    n = len(paths)
    objectives = [objective] * n if isinstance(objective, str) else list(objective)
    origins = [None] * n if origins is None else list(origins)
    starts = np.array([0, *accumulate(map(len, paths))], dtype=np.int64)
    segs = np.concatenate(paths) if n > 1 else paths[0] if n else np.empty(0, dtype=np.int64)
    route_of = np.repeat(np.arange(n), np.diff(starts)) if n > 1 else None
    # Consecutive segments of one route must join; a route's last and the next one's first need
    # not.
    broken = net.head[segs[:-1]] != net.tail[segs[1:]]
    if n > 1:
        broken &= route_of[:-1] == route_of[1:]
    if broken.any():
        raise VpcroError("segments do not form a connected route")
    check_soc(soc)
    usable = vehicle.usable_energy_kwh(soc)
    d = net.length_mi[segs]
    cls = net.traffic[segs]
    switch: list[float | None] = [None] * n
    if vehicle.switches_to_gasoline:
        need = charge_depleting_kwh(vehicle, d, cls)
        used_before = np.zeros(len(segs))
        for a, b in zip(starts[:-1].tolist(), starts[1:].tolist()):
            if b - a > 1:
                np.cumsum(need[a:b - 1], out=used_before[a + 1:b])
        kwh, gal = segment_energy(vehicle, d, cls, energy_left=usable - used_before,
                                  kwh_needed=need)
        short = np.flatnonzero(kwh < need)  # where a battery ran out, if it did
        if n > 1:  # each route's first, in order
            on = route_of[short]
            first = np.ones(len(short), dtype=bool)
            np.not_equal(on[1:], on[:-1], out=first[1:])
            ran_out = zip(on[first].tolist(), short[first].tolist())
        else:
            ran_out = zip([0], short[:1].tolist())
        for r, k in ran_out:
            switch[r] = float(d[starts[r]:k].sum() + vehicle.mi_per_kwh[cls[k]] * kwh[k])
    else:  # a segment takes the same whatever charge is left (computed for these segments
        # alone: as quick as reading kept arrays, and a vehicle priced once keeps nothing)
        kwh, gal = segment_energy(vehicle, d, cls)
    # The energy's cost (``Prices.cost``) and the segment's toll beside it, the same for every
    # vehicle (0 where the network has no tolls, so that the sums are the paper's).
    toll = segment_toll_usd(net, prices, segs)
    cost = prices.cost(kwh, gal) + toll
    t = net.time_h[segs]
    distance, time_h, cost_usd, gasoline, total_kwh, tolls, mi, hours = _route_sums(
        starts, route_of, cls, (d, t, cost, gal, kwh, toll), (d, t))
    feasible = np.asarray(within_charge(vehicle, np.asarray(total_kwh), usable)).tolist()
    ids = net.node_ids
    out = []
    for r, (a, b) in enumerate(zip(starts[:-1].tolist(), starts[1:].tolist())):
        origin = origins[r]
        if origin is None:
            if b == a:
                raise VpcroError("an empty route needs its origin")
            origin = ids[int(net.tail[segs[a]])]
        out.append(Route(
            net=net, objective=objectives[r], vehicle=vehicle, soc=float(soc), prices=prices,
            origin=origin, destination=ids[int(net.head[segs[b - 1]])] if b > a else origin,
            segments=segs[a:b], segment_kwh=kwh[a:b], segment_gal=gal[a:b],
            segment_cost_usd=cost[a:b], distance_mi=distance[r], time_h=time_h[r],
            cost_usd=cost_usd[r], electricity_kwh=total_kwh[r], gasoline_gal=gasoline[r],
            usable_kwh=usable, feasible=bool(feasible[r]), switch_to_gasoline_mi=switch[r],
            distance_by_traffic_mi=dict(zip(CLASSES, mi[r])),
            time_by_traffic_h=dict(zip(CLASSES, hours[r])), toll_usd=tolls[r],
            segment_toll_usd=toll[a:b]))
    return out


def _route_sums(starts: np.ndarray, route_of: np.ndarray | None, cls: np.ndarray,
                totals: tuple[np.ndarray, ...], by_class: tuple[np.ndarray, ...]
                ) -> tuple[list, ...]:
    """Per route (its segments ``starts[r]:starts[r + 1]``; ``route_of``: each segment's route,
    None for one route), the sum of each of ``totals``, then of each of ``by_class`` per
    traffic class (lists of one value a route, or of one list of class sums a route).

    Every sum adds the route's values in driving order from zero, so that a route's sums do not
    depend on the routes summed with it: ``numpy.bincount`` adds each slot's values in the order
    given, as a running sum (``cumsum``) does.
    """
    c = len(CLASSES)
    n = len(starts) - 1
    m = int(starts[-1])
    if route_of is None:
        stacked = np.empty((len(totals), m))
        for k, v in enumerate(totals):
            stacked[k] = v
        ends = stacked.cumsum(axis=1)[:, -1].tolist() if m else [0.0] * len(totals)
        return (*([x] for x in ends),
                *([np.bincount(cls, weights=v, minlength=c).tolist()] for v in by_class))
    slots = np.concatenate([route_of + k * n for k in range(len(totals))]
                           + [route_of * c + cls + (len(totals) + k * c) * n
                              for k in range(len(by_class))])
    sums = np.bincount(slots, weights=np.concatenate(totals + by_class),
                       minlength=(len(totals) + c * len(by_class)) * n)
    head = sums[:len(totals) * n].reshape(len(totals), n).tolist()
    return (*head, *sums[len(totals) * n:].reshape(len(by_class), n, c).tolist())
