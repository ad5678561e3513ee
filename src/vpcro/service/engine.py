"""What the routing service does for a request, over the library API and free of HTTP.

One ``RoutingEngine`` per worker holds the network (read-only), the vehicle library and a cache
of trees; a request can name library vehicles and nodes but never a file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Hashable

from .._errors import NoRouteError, VpcroError
from ..core.network import Network
from ..core.routes import STRATEGY_NAMES, Route, compare
from ..core.search import TreeCache
from ..core.traffic import CLASSES
from ..core.vehicles import BATTERY_ELECTRIC, Prices, Vehicle, VehicleLibrary
from ..obd.calibration import calibrate
from ..obd.log import read_log
from .schemas import BatchRequest, CalibrateRequest, Endpoint, RouteRequest, VehicleSpec

#: Network metadata the map and every answer carry: where the data came from, under what licence.
PROVENANCE_KEYS = ("name", "description", "source", "attribution", "licence", "traffic")


class ServiceError(Exception):
    """A request the service cannot answer: an HTTP status, a short code and a one-line detail."""

    def __init__(self, status: int, code: str, detail: str):
        super().__init__(detail)
        self.status, self.code, self.detail = status, code, detail


@dataclass(eq=False)
class RoutingEngine:
    """Answers route, batch, vehicle and network requests on one loaded network."""

    net: Network
    vehicles: VehicleLibrary
    #: A ``[lon, lat]`` farther than this from every node is refused rather than snapped.
    max_snap_m: float = 1000.0
    cache: TreeCache = field(default_factory=lambda: TreeCache(4096))

    @property
    def name(self) -> str:
        """The network's name from its metadata, else its file's."""
        return str(self.net.metadata.get("name") or self.label)

    @property
    def label(self) -> str:
        """The network's file name, to name it in a one-line message."""
        return Path(self.net.source).name if self.net.source else "the network"

    def route(self, req: RouteRequest) -> dict[str, Any]:
        """The routes of ``req.objectives`` for one query, as ``schemas.RouteResponse`` fields."""
        origin = self._end("origin", req.origin)
        destination = self._end("destination", req.destination)
        vehicle = self._vehicle(req.vehicle)
        prices = Prices(**req.prices.model_dump()) if req.prices else Prices()
        try:
            comparison = compare(self.net, origin["node"], destination["node"], vehicle, req.soc,
                                 objectives=dict.fromkeys(req.objectives), prices=prices,
                                 tree_fn=self.cache)
        except NoRouteError as exc:
            raise ServiceError(422, "no_route", str(exc)) from None
        except VpcroError as exc:
            raise ServiceError(422, "invalid_request", str(exc)) from None
        if vehicle.kind == BATTERY_ELECTRIC:
            self._check_reachable(comparison.routes, origin["node"], destination["node"],
                                  vehicle, req.soc, prices)
        return {
            "origin": origin, "destination": destination, "vehicle": vehicle.to_dict(),
            "soc": req.soc,
            "prices": {"electricity_usd_per_kwh": prices.electricity_usd_per_kwh,
                       "gasoline_usd_per_gal": prices.gasoline_usd_per_gal},
            "routes": {k: _feature(r) for k, r in comparison.routes.items()},
            "savings": comparison.savings(),
            "attribution": self.net.metadata.get("attribution"),
        }

    def batch(self, req: BatchRequest) -> dict[str, Any]:
        """Every item routed in order; an item that fails gets its error, the others go on."""
        results = []
        for item in req.items:
            try:
                results.append({"ok": True, "result": self.route(item)})
            except ServiceError as exc:
                results.append({"ok": False, "status": exc.status,
                                "error": {"error": exc.code, "detail": exc.detail}})
        return {"results": results}

    def calibrate(self, req: CalibrateRequest) -> dict[str, Any]:
        """A vehicle's own conversion factors from a driving log (``schemas.CalibrateResponse``)."""
        base = self._vehicle(req.base)
        try:
            result = calibrate(read_log(text=req.log, name="log"), base, name=req.name)
        except VpcroError as exc:
            raise ServiceError(422, "invalid_log", str(exc)) from None
        return {"vehicle": result.vehicle.to_dict(), "calibration": result.to_dict(),
                "toml": result.to_toml()}

    def vehicle_list(self) -> list[dict[str, Any]]:
        return [v.to_dict() for v in self.vehicles.values()]

    def health(self) -> dict[str, Any]:
        return {"status": "ok", "network": self.name, "nodes": self.net.n_nodes,
                "segments": self.net.n_segments}

    @cached_property
    def network_geojson(self) -> bytes:
        """The network for the map: one LineString per directed segment with its traffic class,
        and the network's provenance, serialised once."""
        net = self.net
        features = []
        ids = net.node_ids
        for s in range(net.n_segments):
            props = {"from": ids[int(net.tail[s])], "to": ids[int(net.head[s])],
                     "traffic": CLASSES[int(net.traffic[s])],
                     "length_mi": round(float(net.length_mi[s]), 6),
                     "time_h": round(float(net.time_h[s]), 8)}
            name = net.segment_properties(s).get("name")
            if name:
                props["name"] = name
            features.append({"type": "Feature", "properties": props,
                             "geometry": {"type": "LineString",
                                          "coordinates": net.segment_geometry(s)}})
        meta = {k: net.metadata[k] for k in PROVENANCE_KEYS if k in net.metadata}
        meta.update(nodes=net.n_nodes, segments=net.n_segments, bbox=net.summary()["bbox"])
        doc = {"type": "FeatureCollection", "metadata": meta, "features": features}
        return json.dumps(doc, ensure_ascii=False, allow_nan=False,
                          separators=(",", ":")).encode()

    def _end(self, name: str, value: Endpoint) -> dict[str, Any]:
        net = self.net
        if isinstance(value, (tuple, list)):
            lon, lat = float(value[0]), float(value[1])
            idx, metres = net.nearest_node(lon, lat)
            if metres > self.max_snap_m:
                raise ServiceError(422, "too_far",
                                   f"{name}: [{lon:g}, {lat:g}] is {metres:.0f} m from the "
                                   f"nearest node of {self.label} (at most {self.max_snap_m:g} m)")
        else:
            try:
                idx = net.node_index(value)
            except VpcroError:
                raise ServiceError(422, "unknown_node",
                                   f"{name}: unknown node {value!r} in {self.label} (give a node "
                                   f"id, or [lon, lat])") from None
            metres = None
        return {"node": net.node_ids[idx], "lon": float(net.lon[idx]),
                "lat": float(net.lat[idx]), "snapped_m": metres}

    def _vehicle(self, given: str | VehicleSpec) -> Vehicle:
        try:
            if isinstance(given, str):
                return self.vehicles[given]
            raw = given.model_dump(exclude_none=True, exclude={"name"})
            return self.vehicles.merged({given.name: raw}, where="vehicle")[given.name]
        except VpcroError as exc:
            code = "unknown_vehicle" if str(exc).startswith("unknown vehicle") else "invalid_vehicle"
            detail = str(exc) if str(exc).startswith("vehicle") else f"vehicle: {exc}"
            raise ServiceError(422, code, detail) from None

    def _check_reachable(self, routes: dict[str, Route], origin: Hashable, destination: Hashable,
                         vehicle: Vehicle, soc: float, prices: Prices) -> None:
        # The least-cost route of a battery electric vehicle is its least-energy route: when even
        # that one needs more than the battery holds, no route reaches the destination.
        least = routes.get("cost") or compare(
            self.net, origin, destination, vehicle, soc, objectives=("cost",), prices=prices,
            tree_fn=self.cache).routes["cost"]
        if not least.feasible:
            raise ServiceError(422, "infeasible", str(least.message))


def _feature(r: Route) -> dict[str, Any]:
    feature = r.to_feature()
    feature["properties"]["strategy"] = STRATEGY_NAMES[r.objective]
    return feature
