"""The results of routing: a priced ``Route`` and a ``Comparison`` of strategies' routes, with
their JSON and GeoJSON forms."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any, Hashable, Mapping

import numpy as np

from .._checks import soc_percent
from .network import Network
from .traffic import CLASSES
from .turns import Turn, turn_dicts, turn_list
from .vehicles import Prices, Vehicle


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
                f"{self.usable_kwh:.3f} kWh usable at SOC {soc_percent(self.soc)} (target "
                f"{soc_percent(self.vehicle.target_soc)}): not feasible without charging")

    def turns(self) -> list[Turn]:
        """The route's turn list (``core.turns.turn_list``): manoeuvre, street and distance of
        each instruction, "depart" first and "arrive" last."""
        return turn_list(self.net, self.segments)

    def to_dict(self, *, segments: bool = True, nodes: bool = True,
                units: str | None = None) -> dict[str, Any]:
        """The route's figures as JSON-ready values.

        Parameters
        ----------
        segments
            Whether to add ``segments``, one row per segment (``segment_rows``).
        nodes
            Whether ``nodes`` holds the node ids (else None: for a caller that writes them
            otherwise, as ``nodes_text``).
        units
            With one of ``core.turns.UNITS``, add ``units`` and ``turns``, the turn list
            (``core.turns.turn_dicts``) in those units.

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
            "toll_stretches": self.toll_stretches(),
            "feasible": self.feasible,
            "usable_kwh": self.usable_kwh,
            "message": self.message,
            "switch_to_gasoline_mi": self.switch_to_gasoline_mi,
            "distance_by_traffic_mi": self.distance_by_traffic_mi,
            "time_by_traffic_h": self.time_by_traffic_h,
        }
        if units is not None:
            out["units"] = units
            out["turns"] = turn_dicts(self.turns(), units)
        if segments:
            out["segments"] = self.segment_rows()
        return out

    def toll_stretches(self) -> list[dict[str, list[int]]]:
        """The route's tolled stretches: its runs of consecutive tolled segments, in driving
        order.

        Returns
        -------
        list of dict
            Per run, ``segments``: its first and last segment's positions in the route, and
            ``coordinates``: its first and last point's positions in ``geometry()`` (both
            inclusive; joints are shared, so a stretch ends where the next untolled segment
            begins). Empty for a route without tolls.
        """
        segs = np.asarray(self.segments, dtype=np.int64)
        tolled = self.net.toll[segs] if len(segs) else np.zeros(0, dtype=bool)
        if not tolled.any():
            return []
        edge = np.diff(np.r_[0, tolled.astype(np.int8), 0])
        first, last = np.flatnonzero(edge == 1), np.flatnonzero(edge == -1) - 1
        # Where each segment's points begin in geometry(): every segment after the first adds
        # its points but the first (the previous one's last).
        _, at, to = self.net.points_of(segs)
        points = to - at
        begin = np.r_[0, np.cumsum(points - 1)[:-1]]
        end = begin + points - 1
        return [{"segments": [int(a), int(b)], "coordinates": [int(begin[a]), int(end[b])]}
                for a, b in zip(first.tolist(), last.tolist())]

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

    def to_feature(self, *, coordinates_text: bool = False,
                   units: str | None = None) -> dict[str, Any]:
        """The route as a GeoJSON Feature.

        Parameters
        ----------
        coordinates_text
            Whether the coordinates are their JSON text (``coordinates_json``), for a
            serializer that embeds text (the service's), rather than lists.
        units
            As for ``to_dict``: with units, the properties carry the turn list.

        Returns
        -------
        dict
            A LineString Feature with ``to_dict(segments=False, units=units)`` as its
            properties.
        """
        props = self.to_dict(segments=False, units=units)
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

    def to_dict(self, *, segments: bool = True, units: str | None = None) -> dict[str, Any]:
        """The comparison as JSON-ready values.

        Parameters
        ----------
        segments
            Whether each route carries its segment rows.
        units
            With one of ``core.turns.UNITS``, each route carries its turn list in them.

        Returns
        -------
        dict
            The query (ends, vehicle, soc, prices), ``routes`` by objective and ``savings``.
        """
        first = next(iter(self.routes.values()))
        return {"origin": first.origin, "destination": first.destination,
                "vehicle": first.vehicle.name, "soc": first.soc,
                "prices": first.prices.to_dict(),
                "routes": {k: r.to_dict(segments=segments, units=units)
                           for k, r in self.routes.items()},
                "savings": self.savings()}

    def to_feature_collection(self, metadata: Mapping[str, Any] | None = None, *,
                              units: str | None = None) -> dict[str, Any]:
        """Every strategy's route as a GeoJSON FeatureCollection.

        Parameters
        ----------
        metadata
            The network's provenance, to carry along.
        units
            As for ``Route.to_dict``: with units, each route carries its turn list.

        Returns
        -------
        dict
            One Feature per route (``Route.to_feature``), the ``savings`` and the metadata.
        """
        out: dict[str, Any] = {"type": "FeatureCollection",
                               "features": [r.to_feature(units=units) for r in self.routes.values()]}
        if self.savings():
            out["savings"] = self.savings()
        if metadata:
            out["metadata"] = dict(metadata)
        return out
