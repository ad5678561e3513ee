"""Route results: pricing a route with the cost model, finding routes, comparing strategies."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import lru_cache
from itertools import accumulate
from typing import Any, Callable, Hashable, Iterable, Mapping, Sequence

import numpy as np

from .._errors import InvalidVehicleError, VpcroError, raised
from .costs import (
    charge_depleting_kwh,
    network_energy,
    segment_energy,
    segment_toll_usd,
    tolls_apply,
    within_charge,
)
from .levels import Levels
from .network import Network
from .point import engine
from .search import Tree, Trees
from .traffic import CLASSES
from .vehicles import (
    DEFAULT_SOC,
    Prices,
    Vehicle,
    VehicleLibrary,
    check_soc,
    load_vehicles,
)
from .vocabulary import OBJECTIVES, check_objective

#: The name of a vehicle given by its fields without one.
INLINE_VEHICLE_NAME = "custom"


@dataclass(frozen=True, eq=False)
class Route:
    """A route priced for a vehicle and its starting state of charge (made by ``price_route``).

    Attributes
    ----------
    net, objective, vehicle, soc, prices
        What the route was found and priced on.
    origin, destination
        Node ids.
    segments
        Segment indices of ``net`` in driving order; ``segment_kwh``, ``segment_gal`` and
        ``segment_cost_usd`` follow them.
    distance_mi, time_h, cost_usd, electricity_kwh, gasoline_gal
        The route's totals.
    usable_kwh
        The usable battery energy at the start.
    feasible
        False for a battery electric route that needs more than ``usable_kwh``.
    switch_to_gasoline_mi
        Where a plug-in hybrid's battery runs out, in miles from the origin, or None.
    distance_by_traffic_mi, time_by_traffic_h
        Miles and hours by traffic class name.
    toll_usd, segment_toll_usd
        The tolls the route pays (part of ``cost_usd``), in total and per segment.
    """

    net: Network = field(repr=False)
    objective: str
    vehicle: Vehicle = field(repr=False)
    soc: float
    prices: Prices
    origin: Hashable
    destination: Hashable
    segments: np.ndarray
    segment_kwh: np.ndarray = field(repr=False)
    segment_gal: np.ndarray = field(repr=False)
    segment_cost_usd: np.ndarray = field(repr=False)
    distance_mi: float
    time_h: float
    cost_usd: float
    electricity_kwh: float
    gasoline_gal: float
    usable_kwh: float
    feasible: bool
    switch_to_gasoline_mi: float | None
    distance_by_traffic_mi: dict[str, float]
    time_by_traffic_h: dict[str, float]
    toll_usd: float = 0.0
    segment_toll_usd: np.ndarray | None = field(default=None, repr=False)

    @property
    def nodes(self) -> list[Hashable]:
        """Node ids in driving order, origin first."""
        if len(self.segments) == 0:
            return [self.origin]
        net = self.net
        return net.node_id_array[self._node_indices()].tolist()

    def nodes_text(self, sep: str = " ") -> str:
        """``nodes`` as text, the ids joined by ``sep`` (a CSV's column)."""
        if len(self.segments) == 0:
            return str(self.origin)
        return sep.join(self.net.node_id_texts[self._node_indices()].tolist())

    def _node_indices(self) -> np.ndarray:
        net = self.net
        return np.concatenate((net.tail[self.segments[:1]], net.head[self.segments]))

    @property
    def message(self) -> str | None:
        """Why the route cannot be driven as planned (one line), or None when it can."""
        if self.feasible:
            return None
        return (f"{self.vehicle.name} needs {self.electricity_kwh:.3f} kWh for this route but has "
                f"{self.usable_kwh:.3f} kWh usable at SOC {self.soc:g} (target "
                f"{self.vehicle.target_soc:g}): not feasible without charging")

    def to_dict(self, *, segments: bool = True, nodes: bool = True) -> dict[str, Any]:
        """The route's figures as JSON-ready values.

        Parameters
        ----------
        segments
            Whether to add ``segments``, one row per segment (``segment_rows``).
        nodes
            Whether ``nodes`` holds the node ids (else None: for a caller that writes them
            otherwise, as ``nodes_text``).

        Returns
        -------
        dict
        """
        out: dict[str, Any] = {
            "objective": self.objective,
            "vehicle": self.vehicle.name,
            "soc": self.soc,
            "origin": self.origin,
            "destination": self.destination,
            "nodes": self.nodes if nodes else None,
            "distance_mi": self.distance_mi,
            "time_h": self.time_h,
            "cost_usd": self.cost_usd,
            "electricity_kwh": self.electricity_kwh,
            "gasoline_gal": self.gasoline_gal,
            "toll_usd": self.toll_usd,
            "feasible": self.feasible,
            "usable_kwh": self.usable_kwh,
            "message": self.message,
            "switch_to_gasoline_mi": self.switch_to_gasoline_mi,
            "distance_by_traffic_mi": self.distance_by_traffic_mi,
            "time_by_traffic_h": self.time_by_traffic_h,
        }
        if segments:
            out["segments"] = self.segment_rows()
        return out

    def segment_rows(self) -> list[dict[str, Any]]:
        """The route's segments as JSON-ready rows.

        Returns
        -------
        list of dict
            Per segment: its ends, length, traffic, time, energy, cost and pass-through fields.
        """
        net = self.net
        rows = []
        for k, s in enumerate(self.segments):
            s = int(s)
            row = {"from": net.node_ids[int(net.tail[s])], "to": net.node_ids[int(net.head[s])],
                   "distance_mi": float(net.length_mi[s]),
                   "traffic": CLASSES[int(net.traffic[s])], "time_h": float(net.time_h[s]),
                   "electricity_kwh": float(self.segment_kwh[k]),
                   "gasoline_gal": float(self.segment_gal[k]),
                   "cost_usd": float(self.segment_cost_usd[k]),
                   "toll_usd": (0.0 if self.segment_toll_usd is None
                                else float(self.segment_toll_usd[k]))}
            row.update({k2: v for k2, v in net.segment_properties(s).items() if k2 not in row})
            rows.append(row)
        return rows

    def to_feature(self, *, coordinates_text: bool = False) -> dict[str, Any]:
        """The route as a GeoJSON Feature.

        Parameters
        ----------
        coordinates_text
            Whether the coordinates are their JSON text (``coordinates_json``), for a
            serializer that embeds text (the service's), rather than lists.

        Returns
        -------
        dict
            A LineString Feature with ``to_dict(segments=False)`` as its properties.
        """
        props = self.to_dict(segments=False)
        coords = self.coordinates_json() if coordinates_text else self.geometry()
        return {"type": "Feature", "properties": props,
                "geometry": {"type": "LineString", "coordinates": coords}}

    def coordinates_json(self) -> str:
        """``geometry`` as JSON text."""
        if len(self.segments):
            return self.net.path_coordinates_json(self.segments)
        return json.dumps(self.geometry())

    def geometry(self) -> list[list[float]]:
        """The route's coordinates in driving order.

        Returns
        -------
        list
            ``[lon, lat]`` positions, as a GeoJSON LineString's (one for an empty route).
        """
        if len(self.segments):
            return self.net.path_geometry(self.segments)
        i = self.net.node_index(self.origin)
        return [[float(self.net.lon[i]), float(self.net.lat[i])]]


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
        Energy prices.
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
    toll = segment_toll_usd(net, prices, segs)
    cost = prices.electricity_usd_per_kwh * kwh + prices.gasoline_usd_per_gal * gal + toll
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


@lru_cache(maxsize=1)
def default_vehicles() -> VehicleLibrary:
    """The shipped vehicle library, read once.

    Returns
    -------
    VehicleLibrary
    """
    return load_vehicles()


def resolve_vehicle(vehicle: Vehicle | str | Mapping[str, Any],
                    vehicles: VehicleLibrary | None = None) -> Vehicle:
    """The vehicle a query names.

    Parameters
    ----------
    vehicle
        A ``Vehicle``; a library name; or a vehicle's fields in the vehicle file's schema, with
        its ``name`` (default ``INLINE_VEHICLE_NAME``) and optionally a library ``base``.
    vehicles
        The library (the shipped one by default).

    Returns
    -------
    Vehicle

    Raises
    ------
    UnknownVehicleError
        For a name the library does not have.
    InvalidVehicleError
        For fields that do not make a valid vehicle.
    """
    if isinstance(vehicle, Vehicle):
        return vehicle
    library = vehicles if vehicles is not None else default_vehicles()
    if not isinstance(vehicle, Mapping):
        return library[vehicle]
    fields = dict(vehicle)
    name = str(fields.pop("name", INLINE_VEHICLE_NAME))
    try:
        return library.merged({name: fields}, where="vehicle")[name]
    except VpcroError as exc:
        raise InvalidVehicleError(str(exc)) from None


def route(net: Network, origin: Hashable, destination: Hashable, vehicle: Vehicle | str, *,
          soc: float = DEFAULT_SOC, objective: str = "cost", prices: Prices = Prices(),
          vehicles: Mapping[str, Vehicle] | None = None) -> Route:
    """The route between two nodes that minimises an objective, priced for a vehicle.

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


@dataclass(frozen=True, eq=False)
class Comparison:
    """The strategies' routes between one origin and destination, all priced for one vehicle.

    Attributes
    ----------
    routes
        Route by objective, in the order asked for.
    """

    routes: dict[str, Route]

    def savings(self) -> dict[str, dict[str, float]]:
        """The least-cost route's saving against each other strategy's route.

        Returns
        -------
        dict
            By objective: ``saving_usd`` and ``saving_pct``, ``100 * (cost_other - cost_least)
            / cost_other``; empty without a least-cost route.
        """
        if "cost" not in self.routes:
            return {}
        best = self.routes["cost"].cost_usd
        out = {}
        for name, other in self.routes.items():
            if name == "cost":
                continue
            saved = other.cost_usd - best
            out[name] = {"saving_usd": saved,
                         "saving_pct": 100.0 * saved / other.cost_usd if other.cost_usd else 0.0}
        return out

    def to_dict(self, *, segments: bool = True) -> dict[str, Any]:
        """The comparison as JSON-ready values.

        Parameters
        ----------
        segments
            Whether each route carries its segment rows.

        Returns
        -------
        dict
            The query (ends, vehicle, soc, prices), ``routes`` by objective and ``savings``.
        """
        first = next(iter(self.routes.values()))
        return {"origin": first.origin, "destination": first.destination,
                "vehicle": first.vehicle.name, "soc": first.soc,
                "prices": first.prices.to_dict(),
                "routes": {k: r.to_dict(segments=segments) for k, r in self.routes.items()},
                "savings": self.savings()}

    def to_feature_collection(self, metadata: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Every strategy's route as a GeoJSON FeatureCollection.

        Parameters
        ----------
        metadata
            The network's provenance, to carry along.

        Returns
        -------
        dict
            One Feature per route (``Route.to_feature``), the ``savings`` and the metadata.
        """
        out: dict[str, Any] = {"type": "FeatureCollection",
                               "features": [r.to_feature() for r in self.routes.values()]}
        if self.savings():
            out["savings"] = self.savings()
        if metadata:
            out["metadata"] = dict(metadata)
        return out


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
        within ``cch.GAP`` of the tree's objective), else a tree.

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


#: The vehicle-independent sums along a route, in ``segment_layers`` order.
SUM_NAMES: tuple[str, ...] = ("distance_mi", "time_h", *(f"{c}_mi" for c in CLASSES),
                              *(f"{c}_h" for c in CLASSES))


def segment_layers(net: Network) -> np.ndarray:
    """Each segment's vehicle-independent values, the addends of ``SUM_NAMES``.

    Parameters
    ----------
    net
        The network.

    Returns
    -------
    numpy.ndarray
        ``(segments, len(SUM_NAMES))``: miles, hours, then miles and hours in each traffic
        class (0 outside it).
    """
    d, t = net.length_mi, net.time_h
    in_class = [net.traffic == c for c in range(len(CLASSES))]
    return np.ascontiguousarray(np.column_stack(
        [d, t, *(np.where(m, d, 0.0) for m in in_class),
         *(np.where(m, t, 0.0) for m in in_class)]))


def tree_sums(trees: Trees) -> dict[str, np.ndarray]:
    """The vehicle-independent sums along every route of some trees.

    Parameters
    ----------
    trees
        The trees.

    Returns
    -------
    dict
        ``distance_mi``, ``time_h`` and per class ``{class}_mi``, ``{class}_h``: ``(origins,
        nodes)`` arrays, 0 at the origin and NaN where a node is unreachable.
    """
    lv = trees.levels
    grid = lv.to_grid(lv.segment_sums(segment_layers(trees.net)))
    return dict(zip(SUM_NAMES, grid))


def level_energy(levels: Levels, net: Network, vehicle: Vehicle,
                 usable_kwh: float) -> tuple[np.ndarray, np.ndarray]:
    """The electricity and gasoline along every path of some trees, as ``price_route`` prices
    them one by one.

    Parameters
    ----------
    levels
        The trees' ``Levels``.
    net
        The network.
    vehicle
        The vehicle.
    usable_kwh
        The battery energy usable at the start.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        kWh and US gallons by position of ``levels``.
    """
    if vehicle.switches_to_gasoline:
        seg = levels.seg
        need_seg = charge_depleting_kwh(vehicle, net.length_mi, net.traffic)
        need = need_seg[seg]
        to_here = levels.sums(need)
        kwh, gal = segment_energy(vehicle, net.length_mi[seg], net.traffic[seg],
                                  energy_left=usable_kwh - (to_here - need), kwh_needed=need)
        if np.array_equal(kwh, need):  # every route all-electric: the sums are those of need
            return to_here, np.zeros_like(to_here)
        both = levels.sums(np.column_stack([kwh, gal]))
        return both[:, 0], both[:, 1]
    # A segment takes the same whatever charge is left: price the network's segments once, and
    # sum along the paths only the energy the powertrain uses.
    per_kwh, per_gal = network_energy(net, vehicle)
    zero = np.zeros(len(levels))
    return (levels.segment_sums(per_kwh) if per_kwh.any() else zero,
            levels.segment_sums(per_gal) if per_gal.any() else zero)


def price_trees(trees: Trees, vehicle: Vehicle, *, soc: float = DEFAULT_SOC,
                prices: Prices = Prices(),
                common: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Price every route of some trees for a vehicle, as ``price_route`` would one by one.

    Parameters
    ----------
    trees
        The trees (of any objective).
    vehicle, soc, prices
        As for ``price_route``.
    common
        The trees' ``tree_sums``, when the caller has them already.

    Returns
    -------
    dict
        The ``tree_sums`` plus ``cost_usd`` (tolls included), ``toll_usd``,
        ``electricity_kwh``, ``gasoline_gal`` and ``feasible``: ``(origins, nodes)`` arrays
        (NaN, and not feasible, where a node is unreachable).

    Raises
    ------
    VpcroError
        For an invalid ``soc``.
    """
    usable = vehicle.usable_energy_kwh(soc)
    lv = trees.levels
    kwh, gal = level_energy(lv, trees.net, vehicle, usable)
    total_kwh, total_gal = lv.to_grid(kwh), lv.to_grid(gal)
    unreachable = ~np.isfinite(trees.value)
    out = dict(common if common is not None else tree_sums(trees))
    out["electricity_kwh"], out["gasoline_gal"] = total_kwh, total_gal
    out["toll_usd"] = (lv.to_grid(lv.segment_sums(segment_toll_usd(trees.net, prices)))
                       if tolls_apply(trees.net, prices) else np.where(unreachable, np.nan, 0.0))
    out["cost_usd"] = (prices.electricity_usd_per_kwh * total_kwh
                       + prices.gasoline_usd_per_gal * total_gal + out["toll_usd"])
    out["feasible"] = ~unreachable & within_charge(vehicle, total_kwh, usable)
    return out
