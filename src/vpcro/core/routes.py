"""Route results: pricing a route with the cost model, finding routes, comparing strategies."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Callable, Hashable, Iterable, Mapping

import numpy as np

from .._errors import VpcroError
from .costs import (
    OBJECTIVES,
    check_objective,
    electricity_kwh,
    gasoline_gal,
    split_segment,
)
from .network import Network
from .search import Tree, Trees, tree
from .traffic import CLASSES
from .vehicles import (
    BATTERY_ELECTRIC,
    PLUG_IN_HYBRID,
    Prices,
    Vehicle,
    VehicleLibrary,
    check_soc,
    load_vehicles,
)

STRATEGY_NAMES = {"distance": "shortest distance", "time": "shortest time", "cost": "least cost"}


@dataclass(frozen=True, eq=False)
class Route:
    """A route priced for a vehicle and its starting state of charge.

    ``segments`` are segment indices of ``net`` in driving order; the per-segment arrays
    (``segment_kwh``, ``segment_gal``, ``segment_cost_usd``) follow them.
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

    @property
    def nodes(self) -> list[Hashable]:
        """Node ids in driving order, origin first."""
        ids = self.net.node_ids
        if len(self.segments) == 0:
            return [self.origin]
        return [ids[int(self.net.tail[self.segments[0]])],
                *(ids[int(h)] for h in self.net.head[self.segments])]

    @property
    def message(self) -> str | None:
        """Why the route cannot be driven as planned, or None when it can."""
        if self.feasible:
            return None
        return (f"{self.vehicle.name} needs {self.electricity_kwh:.3f} kWh for this route but has "
                f"{self.usable_kwh:.3f} kWh usable at SOC {self.soc:g} (target "
                f"{self.vehicle.target_soc:g}): not feasible without charging")

    def to_dict(self, *, segments: bool = True) -> dict[str, Any]:
        """The route's figures as JSON-ready values (segment details with ``segments``)."""
        out: dict[str, Any] = {
            "objective": self.objective,
            "vehicle": self.vehicle.name,
            "soc": self.soc,
            "origin": self.origin,
            "destination": self.destination,
            "nodes": self.nodes,
            "distance_mi": self.distance_mi,
            "time_h": self.time_h,
            "cost_usd": self.cost_usd,
            "electricity_kwh": self.electricity_kwh,
            "gasoline_gal": self.gasoline_gal,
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
        """One row per segment: ends, length, traffic, time, energy, cost, pass-through fields."""
        net = self.net
        rows = []
        for k, s in enumerate(self.segments):
            s = int(s)
            row = {"from": net.node_ids[int(net.tail[s])], "to": net.node_ids[int(net.head[s])],
                   "distance_mi": float(net.length_mi[s]),
                   "traffic": CLASSES[int(net.traffic[s])], "time_h": float(net.time_h[s]),
                   "electricity_kwh": float(self.segment_kwh[k]),
                   "gasoline_gal": float(self.segment_gal[k]),
                   "cost_usd": float(self.segment_cost_usd[k])}
            row.update({k2: v for k2, v in net.segment_properties(s).items() if k2 not in row})
            rows.append(row)
        return rows

    def to_feature(self) -> dict[str, Any]:
        """The route as a GeoJSON Feature: its geometry, with its figures as properties."""
        props = self.to_dict(segments=False)
        return {"type": "Feature", "properties": props,
                "geometry": {"type": "LineString", "coordinates": self.geometry()}}

    def geometry(self) -> list[list[float]]:
        """The route's coordinates in driving order, as a GeoJSON LineString's positions."""
        coords: list[list[float]] = []
        for s in self.segments:
            part = self.net.segment_geometry(int(s))
            coords.extend(part if not coords else part[1:])
        if not coords:
            i = self.net.node_index(self.origin)
            coords = [[float(self.net.lon[i]), float(self.net.lat[i])]]
        return coords


def price_route(net: Network, segments: Iterable[int], vehicle: Vehicle, soc: float,
                prices: Prices = Prices(), *, objective: str = "cost",
                origin: Hashable | None = None) -> Route:
    """Price the route made of ``segments`` (indices, in driving order) with the cost model.

    Battery electric vehicles use electricity on every segment and the route is feasible when the
    total is within the usable energy; plug-in hybrids use the battery first, split the segment on
    which it runs out and drive the rest on gasoline.
    """
    segs = np.asarray(list(segments) if not isinstance(segments, np.ndarray) else segments,
                      dtype=np.int64)
    if len(segs) and np.any(net.head[segs[:-1]] != net.tail[segs[1:]]):
        raise VpcroError("segments do not form a connected route")
    check_soc(soc)
    usable = vehicle.usable_energy_kwh(soc)
    d = net.length_mi[segs]
    cls = net.traffic[segs]
    switch = None
    if vehicle.kind == PLUG_IN_HYBRID:
        need = electricity_kwh(net, vehicle)[segs]
        used_before = np.concatenate(([0.0], np.cumsum(need)[:-1]))
        kwh, gal = split_segment(d, need, vehicle.mi_per_kwh[cls], vehicle.mi_per_gal[cls],
                                 usable - used_before)
        short = np.flatnonzero(kwh < need)
        if len(short):
            k = int(short[0])
            switch = float(d[:k].sum() + vehicle.mi_per_kwh[cls[k]] * kwh[k])
    elif vehicle.kind == BATTERY_ELECTRIC:
        kwh, gal = electricity_kwh(net, vehicle)[segs], np.zeros(len(segs))
    else:
        kwh, gal = np.zeros(len(segs)), gasoline_gal(net, vehicle)[segs]
    cost = prices.electricity_usd_per_kwh * kwh + prices.gasoline_usd_per_gal * gal
    total_kwh = float(kwh.sum())
    t = net.time_h[segs]
    ids = net.node_ids
    if origin is None:
        if not len(segs):
            raise VpcroError("an empty route needs its origin")
        origin = ids[int(net.tail[segs[0]])]
    return Route(
        net=net, objective=objective, vehicle=vehicle, soc=float(soc), prices=prices,
        origin=origin, destination=ids[int(net.head[segs[-1]])] if len(segs) else origin,
        segments=segs, segment_kwh=kwh, segment_gal=gal, segment_cost_usd=cost,
        distance_mi=float(d.sum()), time_h=float(t.sum()), cost_usd=float(cost.sum()),
        electricity_kwh=total_kwh, gasoline_gal=float(gal.sum()), usable_kwh=usable,
        feasible=vehicle.kind != BATTERY_ELECTRIC or total_kwh <= usable,
        switch_to_gasoline_mi=switch,
        distance_by_traffic_mi=_by_class(cls, d), time_by_traffic_h=_by_class(cls, t))


def _by_class(cls: np.ndarray, values: np.ndarray) -> dict[str, float]:
    sums = np.bincount(cls, weights=values, minlength=len(CLASSES))
    return dict(zip(CLASSES, sums.tolist()))


@lru_cache(maxsize=1)
def default_vehicles() -> VehicleLibrary:
    """The shipped vehicle library (read once)."""
    return load_vehicles()


def resolve_vehicle(vehicle: Vehicle | str, vehicles: Mapping[str, Vehicle] | None = None) -> Vehicle:
    """A ``Vehicle`` as given, or looked up by name in ``vehicles`` (the shipped library by default)."""
    if isinstance(vehicle, Vehicle):
        return vehicle
    return (vehicles if vehicles is not None else default_vehicles())[vehicle]


def route(net: Network, origin: Hashable, destination: Hashable, vehicle: Vehicle | str,
          soc: float = 0.9, *, objective: str = "cost", prices: Prices = Prices(),
          vehicles: Mapping[str, Vehicle] | None = None) -> Route:
    """The route from node id ``origin`` to ``destination`` that minimises ``objective``,
    priced for ``vehicle`` (a ``Vehicle`` or a library name) starting at state of charge ``soc``.

    Raises ``NoRouteError`` when the destination cannot be reached.
    """
    return compare(net, origin, destination, vehicle, soc, objectives=(objective,),
                   prices=prices, vehicles=vehicles).routes[objective]


@dataclass(frozen=True, eq=False)
class Comparison:
    """The strategies' routes between one origin and destination, all priced for one vehicle."""

    routes: dict[str, Route]

    def savings(self) -> dict[str, dict[str, float]]:
        """The least-cost route's saving against each other strategy's route, in $ and as a
        fraction of that route's cost: ``(cost_other - cost_least) / cost_other``."""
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
        first = next(iter(self.routes.values()))
        return {"origin": first.origin, "destination": first.destination,
                "vehicle": first.vehicle.name, "soc": first.soc,
                "prices": {"electricity_usd_per_kwh": first.prices.electricity_usd_per_kwh,
                           "gasoline_usd_per_gal": first.prices.gasoline_usd_per_gal},
                "routes": {k: r.to_dict(segments=segments) for k, r in self.routes.items()},
                "savings": self.savings()}

    def to_feature_collection(self, metadata: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Every strategy's route as a GeoJSON FeatureCollection (with the network's provenance)."""
        out: dict[str, Any] = {"type": "FeatureCollection",
                               "features": [r.to_feature() for r in self.routes.values()]}
        if self.savings():
            out["savings"] = self.savings()
        if metadata:
            out["metadata"] = dict(metadata)
        return out


def compare(net: Network, origin: Hashable, destination: Hashable, vehicle: Vehicle | str,
            soc: float = 0.9, *, objectives: Iterable[str] = OBJECTIVES,
            prices: Prices = Prices(), vehicles: Mapping[str, Vehicle] | None = None,
            tree_fn: Callable[..., Tree] = tree) -> Comparison:
    """The routes of each of ``objectives`` between two node ids, priced alike for ``vehicle``.

    ``tree_fn`` (same signature as ``search.tree``) lets a caller reuse trees across queries.
    """
    v = resolve_vehicle(vehicle, vehicles)
    soc = check_soc(soc)
    o, d = net.node_index(origin), net.node_index(destination)
    routes = {}
    for objective in objectives:
        t = tree_fn(net, o, check_objective(objective), v, soc, prices)
        routes[objective] = price_route(net, t.path(d), v, soc, prices, objective=objective,
                                        origin=net.node_ids[o])
    return Comparison(routes)


def path_sums(trees: Trees, edge_values: np.ndarray) -> np.ndarray:
    """Sums along every tree path: ``out[q, r, v]`` adds ``edge_values[q, r, v]`` (the value of
    the segment by which node ``v`` is reached in row ``r``) over the path from row ``r``'s origin
    to ``v``. Pointer jumping: ``log2(depth)`` vectorised steps, no loop over nodes."""
    k, n = trees.pred.shape
    has, steps = trees.jumps
    sums = np.where(has, edge_values, 0.0).reshape(len(edge_values), -1)
    spare = np.empty_like(sums)
    # Roots (the origin, unreachable nodes) jump to themselves and hold 0, so adding them is
    # harmless once a path is complete.
    for jump in steps:
        np.take(sums, jump, axis=1, out=spare, mode="clip")  # every index is valid
        spare += sums
        sums, spare = spare, sums
    return sums.reshape(len(edge_values), k, n)


def tree_sums(trees: Trees) -> dict[str, np.ndarray]:
    """The vehicle-independent sums along every route of ``trees``: ``distance_mi``, ``time_h``
    and per class ``{class}_mi``, ``{class}_h`` (``(origins, nodes)`` arrays)."""
    net = trees.net
    seg = np.maximum(trees.pred, 0)
    d, t, cls = net.length_mi[seg], net.time_h[seg], net.traffic[seg]
    layers = [d, t]
    names = ["distance_mi", "time_h"]
    for c, name in enumerate(CLASSES):
        layers += [np.where(cls == c, d, 0.0), np.where(cls == c, t, 0.0)]
        names += [f"{name}_mi", f"{name}_h"]
    sums = path_sums(trees, np.stack(layers))
    sums[:, ~np.isfinite(trees.value)] = np.nan
    return dict(zip(names, sums))


def price_trees(trees: Trees, vehicle: Vehicle, soc: float, prices: Prices = Prices(), *,
                common: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Price every route of ``trees`` for ``vehicle`` at ``soc``, as ``price_route`` would one by
    one: the ``tree_sums`` (pass ``common`` to reuse them) plus ``cost_usd``,
    ``electricity_kwh``, ``gasoline_gal`` and ``feasible``, as ``(origins, nodes)`` arrays (NaN
    where a node is unreachable)."""
    net = trees.net
    seg = np.maximum(trees.pred, 0)
    usable = vehicle.usable_energy_kwh(soc)
    if vehicle.kind == PLUG_IN_HYBRID:
        d, cls = net.length_mi[seg], net.traffic[seg]
        need = electricity_kwh(net, vehicle)[seg]
        to_here = path_sums(trees, need[None])[0]
        kwh, gal = split_segment(d, need, vehicle.mi_per_kwh[cls], vehicle.mi_per_gal[cls],
                                 usable - (to_here - need))
        if np.array_equal(kwh, need):  # every route all-electric: the sums are those of need
            total_kwh, total_gal = to_here, np.zeros_like(to_here)
        else:
            total_kwh, total_gal = path_sums(trees, np.stack([kwh, gal]))
    elif vehicle.kind == BATTERY_ELECTRIC:  # one energy only: the other sums to zero
        total_kwh = path_sums(trees, electricity_kwh(net, vehicle)[seg][None])[0]
        total_gal = np.zeros_like(total_kwh)
    else:
        total_gal = path_sums(trees, gasoline_gal(net, vehicle)[seg][None])[0]
        total_kwh = np.zeros_like(total_gal)
    unreachable = ~np.isfinite(trees.value)
    total_kwh[unreachable] = np.nan
    total_gal[unreachable] = np.nan
    out = dict(common if common is not None else tree_sums(trees))
    out["electricity_kwh"], out["gasoline_gal"] = total_kwh, total_gal
    out["cost_usd"] = (prices.electricity_usd_per_kwh * total_kwh
                       + prices.gasoline_usd_per_gal * total_gal)
    out["feasible"] = ((total_kwh <= usable) if vehicle.kind == BATTERY_ELECTRIC
                       else ~unreachable)
    return out
