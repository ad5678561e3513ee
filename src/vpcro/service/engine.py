"""What the routing service does for a request, over the library API and free of HTTP.

One ``RoutingEngine`` per worker holds the network (read-only), the vehicle library and a cache
of trees; a request can name library vehicles and nodes but never a file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Mapping

from .._errors import VpcroError
from ..core.batch import run_queries
from ..core.endpoints import DEFAULT_MAX_SNAP_M
from ..core.network import Network
from ..core.queries import Answer, Query, answer
from ..core.routes import Route, resolve_vehicle
from ..core.search import TreeCache
from ..core.traffic import CLASSES
from ..core.vehicles import Prices, VehicleLibrary
from ..core.vocabulary import STRATEGY_LABELS, provenance
from ..obd.calibration import calibrate
from ..obd.log import read_log
from .schemas import BatchRequest, CalibrateRequest, RouteRequest, VehicleSpec

#: The HTTP status of each error code; every code not listed is a 422 (the request is well
#: formed, but cannot be answered as it stands).
ERROR_STATUS: Mapping[str, int] = {
    "invalid_request": 422, "unknown_node": 422, "too_far": 422, "no_route": 422,
    "unknown_vehicle": 422, "invalid_vehicle": 422, "invalid_log": 422,
}


class ServiceError(Exception):
    """A request the service cannot answer: an HTTP status, a short code and a one-line detail.

    Parameters
    ----------
    status
        The HTTP status.
    code
        The machine-readable code (the body's ``error``).
    detail
        The one-line explanation.
    """

    def __init__(self, status: int, code: str, detail: str):
        super().__init__(detail)
        self.status, self.code, self.detail = status, code, detail

    @classmethod
    def from_error(cls, exc: VpcroError, *, code: str | None = None) -> "ServiceError":
        """The answer to a request that failed with ``exc``.

        Parameters
        ----------
        exc
            The error.
        code
            The code to answer with instead of ``exc.code``.

        Returns
        -------
        ServiceError
            With the status ``ERROR_STATUS`` gives the code.
        """
        code = code or exc.code
        return cls(ERROR_STATUS.get(code, 422), code, str(exc))

    @property
    def body(self) -> dict[str, str]:
        """The JSON error body: ``{"error": code, "detail": detail}``."""
        return {"error": self.code, "detail": self.detail}


@dataclass(eq=False)
class RoutingEngine:
    """Answers route, batch, vehicle and network requests on one loaded network.

    Parameters
    ----------
    net
        The network (read-only).
    vehicles
        The vehicle library a request can name.
    max_snap_m
        A ``[lon, lat]`` farther than this from every node is refused rather than snapped.
    cache
        The trees shared by every request.
    """

    net: Network
    vehicles: VehicleLibrary
    max_snap_m: float = DEFAULT_MAX_SNAP_M
    cache: TreeCache = field(default_factory=lambda: TreeCache(4096))

    @property
    def name(self) -> str:
        """The network's name from its metadata, else its file's."""
        return str(self.net.metadata.get("name") or self.net.label)

    def route(self, req: RouteRequest) -> dict[str, Any]:
        """Answer one route request.

        Parameters
        ----------
        req
            The request.

        Returns
        -------
        dict
            ``schemas.RouteResponse``'s fields: every route asked for, feasible or not.

        Raises
        ------
        ServiceError
            When the query cannot be answered.
        """
        try:
            found = answer(self.net, _query(req), vehicles=self.vehicles,
                           max_snap_m=self.max_snap_m, tree_fn=self.cache)
        except VpcroError as exc:
            raise ServiceError.from_error(exc) from None
        return self._route_doc(found)

    def batch(self, req: BatchRequest) -> dict[str, Any]:
        """Answer every item of a batch in order; an item that fails gets its error.

        Parameters
        ----------
        req
            The request.

        Returns
        -------
        dict
            ``schemas.BatchResponse``'s fields.
        """
        results = []
        for outcome in run_queries(self.net, map(_query, req.items), vehicles=self.vehicles,
                                   max_snap_m=self.max_snap_m, tree_fn=self.cache):
            if outcome.ok:
                results.append({"ok": True, "result": self._route_doc(outcome.answer)})
            else:
                error = ServiceError.from_error(outcome.error)
                results.append({"ok": False, "status": error.status, "error": error.body})
        return {"results": results}

    def _route_doc(self, found: Answer) -> dict[str, Any]:
        prices = found.query.prices
        return {
            "origin": found.origin.to_dict(), "destination": found.destination.to_dict(),
            "vehicle": found.vehicle.to_dict(), "soc": found.query.soc,
            "prices": prices.to_dict(),
            "routes": {k: _feature(r) for k, r in found.comparison.routes.items()},
            "savings": found.comparison.savings(),
            "attribution": self.net.metadata.get("attribution"),
        }

    def calibrate(self, req: CalibrateRequest) -> dict[str, Any]:
        """A vehicle's own conversion factors from a driving log.

        Parameters
        ----------
        req
            The request.

        Returns
        -------
        dict
            ``schemas.CalibrateResponse``'s fields.

        Raises
        ------
        ServiceError
            For an unknown or invalid base vehicle, or a log that cannot be calibrated on
            (``invalid_log``).
        """
        try:
            base = resolve_vehicle(_vehicle(req.base), self.vehicles)
        except VpcroError as exc:
            raise ServiceError.from_error(exc) from None
        try:
            result = calibrate(read_log(text=req.log, name="log"), base, name=req.name)
        except VpcroError as exc:
            raise ServiceError.from_error(exc, code="invalid_log") from None
        return {"vehicle": result.vehicle.to_dict(), "calibration": result.to_dict(),
                "toml": result.to_toml()}

    def vehicle_list(self) -> list[dict[str, Any]]:
        """The vehicle library, each vehicle as ``Vehicle.to_dict``.

        Returns
        -------
        list of dict
        """
        return [v.to_dict() for v in self.vehicles.values()]

    def health(self) -> dict[str, Any]:
        """Liveness, and the network's size.

        Returns
        -------
        dict
            ``schemas.Health``'s fields.
        """
        return {"status": "ok", "network": self.name, "nodes": self.net.n_nodes,
                "segments": self.net.n_segments}

    @cached_property
    def network_geojson(self) -> bytes:
        """The network for the map, serialised once: one LineString per directed segment with its
        traffic class, and the network's provenance."""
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
        meta = provenance(net.metadata)
        meta.update(nodes=net.n_nodes, segments=net.n_segments, bbox=net.summary()["bbox"])
        doc = {"type": "FeatureCollection", "metadata": meta, "features": features}
        return json.dumps(doc, ensure_ascii=False, allow_nan=False,
                          separators=(",", ":")).encode()


def _vehicle(given: str | VehicleSpec) -> str | dict[str, Any]:
    """A request's vehicle as the core takes it: a library name, or the vehicle's fields."""
    return given if isinstance(given, str) else given.model_dump(exclude_none=True)


def _query(req: RouteRequest) -> Query:
    prices = Prices(**req.prices.model_dump()) if req.prices else Prices()
    return Query(origin=req.origin, destination=req.destination, vehicle=_vehicle(req.vehicle),
                 soc=req.soc, objectives=tuple(req.objectives), prices=prices)


def _feature(r: Route) -> dict[str, Any]:
    feature = r.to_feature()
    feature["properties"]["strategy"] = STRATEGY_LABELS[r.objective]
    return feature
