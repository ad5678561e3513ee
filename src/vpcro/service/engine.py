"""What the routing service does for a request, over the library API and free of HTTP.

One ``RoutingEngine`` per worker holds the network (read-only), the vehicle library and a cache
of trees bounded in bytes; a request can name library vehicles and nodes but never a file, and
the work it may ask for is bounded by its size (items and objectives) and the network's, never
by the values in it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Mapping

import orjson
from pydantic import ValidationError

from .._errors import VpcroError
from ..core import point
from ..core.batch import run_queries
from ..core.endpoints import DEFAULT_MAX_SNAP_M
from ..core.network import Network
from ..core.pareto import DEFAULT_MAX_LABELS_PER_NODE, PARETO_OBJECTIVE
from ..core.queries import Answer, Query, answer
from ..core.results import Route
from ..core.vehicles import resolve_vehicle
from ..core.search import DEFAULT_CACHE_BYTES, TreeCache
from ..core.traffic import CLASSES
from ..core.tradeoffs import STRATEGY_LABELS as TRADEOFF_LABELS
from ..core.tradeoffs import Tradeoffs, tradeoffs, versus_fastest
from ..core.turns import network_units
from ..core.vehicles import Prices, VehicleLibrary
from ..core.vocabulary import OBJECTIVES, STRATEGY_LABELS, provenance
from ..obd.calibration import calibrate
from ..obd.log import read_log
from .tiles import MAX_ZOOM, NetworkTiles, TileError
from .schemas import (
    BatchRequest,
    CalibrateRequest,
    InvalidItem,
    RouteRequest,
    VehicleSpec,
    validation_detail,
)

#: The HTTP status of each error code; every code not listed is a 422 (the request is well
#: formed, but cannot be answered as it stands).
ERROR_STATUS: Mapping[str, int] = {
    "invalid_request": 422, "unknown_node": 422, "too_far": 422, "no_route": 422,
    "unknown_vehicle": 422, "invalid_vehicle": 422, "invalid_log": 422, "too_much_work": 413,
}

#: The route searches an objective may need per query: one Dijkstra, two for a plug-in hybrid's
#: least cost (counted for every vehicle, so that the bound does not depend on which is named).
SEARCHES: Mapping[str, int] = {"distance": 1, "time": 1, "cost": 2,
                               # A Pareto search settles at most its label cap times the
                               # network's nodes (``core.pareto``), whatever the values.
                               PARETO_OBJECTIVE: DEFAULT_MAX_LABELS_PER_NODE}
#: The most segment scans one request may ask for (a search scans each of the network's
#: segments once): about 0.4 s of one core at the ~35 ns a scan measured on a 40,000-node grid.
DEFAULT_MAX_WORK = 10_000_000
#: A route request estimated at most this many segment scans (about 2 ms, on a network of up
#: to ~12,000 segments) is answered on the event loop: the hand-off to a thread would cost more
#: than it saves, and under load the GIL's hand-backs add milliseconds to its answer.
INLINE_WORK = 50_000
#: Requests estimated above this many segment scans (about 35 ms) go to the heavy lane.
LIGHT_WORK = 1_000_000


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
        The trees shared by every request (bounded in bytes, not count: a tree's size grows
        with the network).
    max_work
        The most segment scans one request may ask for (``work``); a request of one query is
        always answered.
    toll_rate
        The toll rate of requests that give none, and its source: by default the network's
        own (``Network.toll_rate``), else none.
    """

    net: Network
    vehicles: VehicleLibrary
    max_snap_m: float = DEFAULT_MAX_SNAP_M
    cache: TreeCache = field(
        default_factory=lambda: TreeCache(None, max_bytes=DEFAULT_CACHE_BYTES))
    max_work: int = DEFAULT_MAX_WORK
    toll_rate: tuple[float, str] | None = None

    def __post_init__(self) -> None:
        if self.toll_rate is None:
            self.toll_rate = self.net.toll_rate or (0.0, "")

    @property
    def name(self) -> str:
        """The network's name from its metadata, else its file's."""
        return str(self.net.metadata.get("name") or self.net.label)

    def work(self, req: RouteRequest | BatchRequest) -> int:
        """The segment scans a request may cost: its route searches (``SEARCHES`` for each
        distinct objective of each query, and for each Pareto search its money-against-time
        fields ask for: ``_pareto_searches``) times the network's segments. Known from the
        request's size alone, before any search, whatever its values; cached trees make the
        real cost lower, never higher.

        Parameters
        ----------
        req
            A route or batch request.

        Returns
        -------
        int
        """
        searches = sum(SEARCHES[o] for item in _items(req) for o in set(_objectives(item)))
        searches += sum(SEARCHES[PARETO_OBJECTIVE] * _pareto_searches(item)
                        for item in _items(req))
        return searches * max(self.net.n_segments, 1)

    def answers_quickly(self, req: RouteRequest) -> bool:
        """Whether every route the request asks for comes from a point query on the network's
        prepared hierarchy and metrics (``point.PointEngine.answers_quickly``): about a
        millisecond in all, too little to be worth handing to a thread (a plug-in hybrid's
        search of its battery's reach only on a network of ``point.QUICK_REACH_SEGMENTS``). A
        user's own vehicle (its metric may be pending) is not known to be, nor is a Pareto
        search (a label search, bounded by its label cap)."""
        if req.asks_for_tradeoffs or not isinstance(req.vehicle, str):
            return False
        try:
            vehicle = self.vehicles[req.vehicle]
        except VpcroError:  # an unknown vehicle: answered (422) where it is looked up
            return False
        points = point.engine(self.net)
        prices = self._query(req).prices
        return all(points.answers_quickly(o, vehicle, prices) for o in set(req.objectives))

    def check_work(self, req: RouteRequest | BatchRequest) -> int:
        """The request's ``work`` when one request may ask for it (at most ``max_work``, or a
        single query whatever its work), else the error.

        Parameters
        ----------
        req
            As for ``work``.

        Returns
        -------
        int

        Raises
        ------
        ServiceError
            413 ``too_much_work``, saying how many queries fit.
        """
        work = self.work(req)
        if work <= self.max_work or len(_items(req)) == 1:
            return work
        segments = max(self.net.n_segments, 1)
        full = sum(SEARCHES[o] for o in OBJECTIVES) * segments
        raise ServiceError(413, "too_much_work",
                           f"this batch asks for {work // segments} route searches on a network "
                           f"of {segments:,} segments ({work:,} segment scans), more than the "
                           f"{self.max_work:,} one request may ask for: send at most "
                           f"{max(1, self.max_work // full)} items of all three objectives a "
                           f"request (vpcro serve --max-work)")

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
            found = answer(self.net, self._query(req), vehicles=self.vehicles,
                           max_snap_m=self.max_snap_m, tree_fn=self.cache)
            more = self._tradeoffs(found, req)
        except VpcroError as exc:
            raise ServiceError.from_error(exc) from None
        return self._route_doc(found, req, more)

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

        Raises
        ------
        ServiceError
            For a batch that asks for more work than one request may (``check_work``).
        """
        self.check_work(req)
        results: list[dict[str, Any] | None] = [None] * len(req.items)
        # Each item becomes its query first, so that one the core refuses as it is built (a
        # price out of range, say) is that item's error, as in POST /v1/route, not a failure.
        queries = []
        for k, item in enumerate(req.items):
            if isinstance(item, InvalidItem):
                results[k] = {"ok": False, "status": 422,
                              "error": {"error": "invalid_request", "detail": item.detail}}
                continue
            try:
                queries.append((k, self._query(item)))
            except VpcroError as exc:
                results[k] = _failed(exc)
        outcomes = run_queries(self.net, (q for _, q in queries), vehicles=self.vehicles,
                               max_snap_m=self.max_snap_m, tree_fn=self.cache)
        for (k, _), outcome in zip(queries, outcomes):
            if not outcome.ok:
                results[k] = _failed(outcome.error)
                continue
            try:
                more = self._tradeoffs(outcome.answer, req.items[k])
            except VpcroError as exc:
                results[k] = _failed(exc)
                continue
            results[k] = {"ok": True,
                          "result": self._route_doc(outcome.answer, req.items[k], more)}
        return {"results": results}

    def _query(self, req: RouteRequest) -> Query:
        """A request's query, priced at the service's toll rate where it gives none."""
        given = req.prices.model_dump() if req.prices else {}
        if given.get("toll_rate_usd_per_mi") is None:
            given["toll_rate_usd_per_mi"] = self.toll_rate[0]
        return _query(req, Prices(**given))

    def _tradeoffs(self, found: Answer, req: RouteRequest) -> Tradeoffs | None:
        """The money-against-time answers a request asks for, on its placed trip."""
        if not req.asks_for_tradeoffs:
            return None
        return tradeoffs(self.net, found.origin.node, found.destination.node, found.vehicle,
                         soc=found.query.soc, prices=found.query.prices,
                         value_of_time=req.value_of_time,
                         extra_minutes=req.max_extra_time_min,
                         extra_percent=req.max_extra_time_pct)

    def _route_doc(self, found: Answer, req: RouteRequest,
                   more: Tradeoffs | None = None) -> dict[str, Any]:
        prices = found.query.prices
        units = req.units or network_units(self.net.metadata)
        asked = set(req.objectives)
        # Only what was asked for: a request for the Pareto set alone was answered with the
        # least-cost route, for its ends and vehicle.
        routes = {k: _feature(r, units) for k, r in found.comparison.routes.items()
                  if k in asked}
        savings = {k: v for k, v in found.comparison.savings().items() if k in asked}
        pareto = None
        if more is not None:
            routes.update({k: _feature(r, units, k) for k, r in more.routes().items()})
            if PARETO_OBJECTIVE in asked:
                pareto = _pareto_doc(more, units)
        return {
            "origin": found.origin.to_dict(), "destination": found.destination.to_dict(),
            "vehicle": found.vehicle.to_dict(), "soc": found.query.soc,
            "prices": prices.to_dict(),
            "toll_rate_source": (self.toll_rate[1] if prices.toll_rate_usd_per_mi
                                 == self.toll_rate[0] else "the request"),
            "routes": routes,
            "savings": savings,
            "value_of_time": req.value_of_time,
            "pareto": pareto,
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
            log = read_log(text=req.log, name=req.log_name or "log")
            result = calibrate(log, base, name=req.name)
        except VpcroError as exc:
            raise ServiceError.from_error(exc, code="invalid_log") from None
        vehicle = result.vehicle.to_dict()
        try:
            # The answer's vehicle is sent back as POST /v1/route's `vehicle`: make sure it is
            # one (a base whose name is near the limit would make `<base>-obd` too long).
            VehicleSpec.model_validate(vehicle)
        except ValidationError as exc:
            raise ServiceError(422, "invalid_vehicle",
                               "the calibrated vehicle would not route: "
                               f"{validation_detail(exc.errors())} (give a shorter name)"
                               ) from None
        return {"vehicle": vehicle, "calibration": result.to_dict(), "toml": result.to_toml()}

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
    def tiles(self) -> NetworkTiles:
        """The network's map tiles (``tiles.NetworkTiles``), built on first use."""
        return NetworkTiles(self.net)

    def tile(self, z: int, x: int, y: int) -> bytes:
        """One map tile of the network (``NetworkTiles.tile``).

        Parameters
        ----------
        z, x, y
            The tile's zoom, column and row.

        Returns
        -------
        bytes
            The tile's JSON.

        Raises
        ------
        ServiceError
            404 ``not_found`` for a tile that does not exist.
        """
        try:
            return self.tiles.tile(z, x, y)
        except TileError as exc:
            raise ServiceError(404, "not_found", str(exc)) from None

    def network_meta(self) -> dict[str, Any]:
        """The network's provenance, size, extent and toll rate: the metadata of
        ``network_geojson`` without its features, and where its tiles are.

        Returns
        -------
        dict
            The caller's copy.
        """
        return dict(self._network_meta)

    @cached_property
    def _network_meta(self) -> dict[str, Any]:
        # Made once: every page view asks for it first, and the extent reads every node.
        net = self.net
        meta = provenance(net.metadata)
        meta.update(nodes=net.n_nodes, segments=net.n_segments, bbox=net.bbox,
                    tolled_segments=int(net.toll.sum()),
                    toll_rate={"usd_per_mi": self.toll_rate[0], "source": self.toll_rate[1]},
                    tiles={"url": "/v1/network/tiles/{z}/{x}/{y}", "max_zoom": MAX_ZOOM})
        return meta

    def nearest(self, lon: float, lat: float) -> dict[str, Any]:
        """The node nearest a position, however far (the page decides whether a click that
        the service would not snap was on a road on the screen).

        Parameters
        ----------
        lon, lat
            WGS84 degrees (in range: the request's schema checks them).

        Returns
        -------
        dict
            ``node``, ``lon``, ``lat`` and ``snapped_m``, as a route's ``origin``.

        Raises
        ------
        ServiceError
            On a network without nodes.
        """
        try:
            idx, metres = self.net.nearest_node(lon, lat)
        except VpcroError as exc:
            raise ServiceError.from_error(exc) from None
        return {"node": self.net.node_ids[idx], "lon": float(self.net.lon[idx]),
                "lat": float(self.net.lat[idx]), "snapped_m": float(metres)}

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
            if net.toll[s]:  # for the map to show the tolled roads
                props["toll"] = True
            features.append({"type": "Feature", "properties": props,
                             "geometry": {"type": "LineString",
                                          "coordinates": net.segment_geometry(s)}})
        doc = {"type": "FeatureCollection", "metadata": self.network_meta(),
               "features": features}
        return json.dumps(doc, ensure_ascii=False, allow_nan=False,
                          separators=(",", ":")).encode()


def _items(req: RouteRequest | BatchRequest) -> list[RouteRequest]:
    """The route requests of a request (a batch's invalid items ask for no work)."""
    if not isinstance(req, BatchRequest):
        return [req]
    return [item for item in req.items if isinstance(item, RouteRequest)]


def _failed(exc: VpcroError) -> dict[str, Any]:
    """A batch item's answer when it fails: what ``POST /v1/route`` would answer for it."""
    error = ServiceError.from_error(exc)
    return {"ok": False, "status": error.status, "error": error.body}


def _vehicle(given: str | VehicleSpec) -> str | dict[str, Any]:
    """A request's vehicle as the core takes it: a library name, or the vehicle's fields."""
    return given if isinstance(given, str) else given.model_dump(exclude_none=True)


def _objectives(req: RouteRequest) -> tuple[str, ...]:
    """The strategies a request's query is routed for: those asked, else (the Pareto set
    alone) the least-cost route, which places the trip and names its vehicle."""
    return tuple(o for o in req.objectives if o in OBJECTIVES) or ("cost",)


def _pareto_searches(req: RouteRequest) -> int:
    """The Pareto searches a request may cost: one for the set, and one more for each route
    picked from it (searched again, exactly, when a label cap cut the set)."""
    if not req.asks_for_tradeoffs:
        return 0
    return 1 + (req.value_of_time > 0) + (req.max_extra_time_min is not None
                                          or req.max_extra_time_pct is not None)


def _query(req: RouteRequest, prices: Prices) -> Query:
    return Query(origin=req.origin, destination=req.destination, vehicle=_vehicle(req.vehicle),
                 soc=req.soc, objectives=_objectives(req), prices=prices)


def _feature(r: Route, units: str, objective: str | None = None) -> dict[str, Any]:
    """A route as the answer's Feature; ``objective`` names a money-against-time route."""
    feature = r.to_feature(coordinates_text=True, units=units)
    geometry = feature["geometry"]
    geometry["coordinates"] = orjson.Fragment(geometry["coordinates"])  # embedded by app._json
    props = feature["properties"]
    if objective is None:
        props["strategy"] = STRATEGY_LABELS[r.objective]
    else:
        props["objective"], props["strategy"] = objective, TRADEOFF_LABELS[objective]
    return feature


def _pareto_doc(more: Tradeoffs, units: str) -> dict[str, Any]:
    """``schemas.ParetoOut``'s fields: the set's flags, each route's Feature with its figures
    against the fastest, and which route each value of time picks."""
    s = more.pareto
    features = []
    for r, extra in zip(s.routes, versus_fastest(s)):
        feature = _feature(r, units, PARETO_OBJECTIVE)
        feature["properties"].update(extra)
        features.append(feature)
    return {"size": s.size, "thinned": s.thinned, "truncated": s.truncated,
            "feasible": s.feasible, "routes": features,
            "value_of_time_ranges": [{"from_usd_per_h": a, "to_usd_per_h": b, "route": k}
                                     for a, b, k in s.value_of_time_ranges()]}
