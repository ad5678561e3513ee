"""The HTTP shell: FastAPI routes over ``RoutingEngine``, the web map's files, uniform errors.

Route work runs on ``guards.ComputeLanes``' threads, never on the event loop, so one expensive
request does not hold up the others; what one request may ask for is bounded by
``RoutingEngine.check_work``.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import orjson
from fastapi import APIRouter, Depends, FastAPI, Path as PathParam, Query, Request, Security
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import HTMLResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException

from .._io import keep_loaded
from .._version import __version__
from ..core import cch, pareto, point, turns
from ..core.endpoints import DEFAULT_MAX_SNAP_M
from ..core.network import Network
from ..core.search import TreeCache
from ..core.vehicles import Prices, load_vehicles
from ..formats.cch_index import prepare
from ..formats.metric_files import MetricFiles
from ..formats.network_files import load_network
from .engine import (
    DEFAULT_MAX_WORK,
    INLINE_WORK,
    LIGHT_WORK,
    RoutingEngine,
    ServiceError,
)
from .guards import (
    API_KEY_ENV,
    API_KEY_HEADER,
    ApiKeyCheck,
    BodyLimit,
    ComputeLanes,
    JsonCORS,
    api_key_header,
    require_json,
)
from .schemas import (
    MAX_BATCH_ITEMS,
    MAX_LOG_CHARS,
    BatchRequest,
    BatchResponse,
    CalibrateRequest,
    CalibrateResponse,
    ErrorBody,
    Health,
    NetworkMeta,
    RouteRequest,
    RouteResponse,
    Snap,
    VehiclesResponse,
    validation_detail,
)

#: How ``vpcro serve`` hands its settings to each worker process.
CONFIG_ENV = "VPCRO_SERVE_CONFIG"
WEB_DIR = Path(str(resources.files("vpcro").joinpath("service/web")))

_CODES = {400: "bad_request", 401: "unauthorized", 403: "forbidden", 404: "not_found",
          405: "method_not_allowed", 408: "request_timeout", 413: "payload_too_large",
          415: "unsupported_media_type", 422: "invalid_request", 503: "busy"}
_ERRORS = {status: {"model": ErrorBody} for status in (400, 401, 408, 413, 415, 422, 503)}


@dataclass(frozen=True)
class ServiceConfig:
    """What a server is started with; nothing here can be changed by a request.

    Parameters
    ----------
    network, vehicles_file
        The network and vehicle files, or a shipped network's name (None: the shipped ones).
    period
        The network's traffic period (None: its default one).
    api_key
        The key every /v1 call must send (None: ``$VPCRO_API_KEY``, if set).
    max_body_bytes
        The largest request body accepted (413 above).
    header_timeout_s, body_timeout_s
        How long a request's headers, and then its body, may take to arrive (408 after).
    max_connections
        The most connections each worker holds open (``workers.ConnectionLimits``; the worker
        also keeps it under its open-files limit). This and ``header_timeout_s`` are the HTTP
        protocol's, applied by ``workers.server_options`` (``vpcro serve``), not by the app.
    max_work
        The most segment scans one request may ask for (``RoutingEngine.check_work``; 413
        above).
    max_snap_m
        A ``[lon, lat]`` farther than this from every node is refused.
    cors_origins
        The browser origins allowed to call the API.
    tiles_url, tiles_attribution
        An XYZ tile URL template for the map's background, and its attribution.
    cache_mb
        The MiB of trees each worker's cache keeps.
    metric_cache_mb
        The MiB of customized metrics the point-query engine keeps mapped (None:
        ``point.metric_budget``, at least twelve metrics of the network's size).
    metric_folder
        A folder where customized metrics are written once and mapped by every worker
        (``formats.metric_files``; ``vpcro serve`` makes a private one); None: each process
        keeps its own in memory.
    toll_rate
        The toll rate ($/mi) of requests that give none (None: the network's own rate).
    """

    network: str | None = None
    #: The network's traffic period to serve (None: its default one).
    period: str | None = None
    vehicles_file: str | None = None
    api_key: str | None = None
    max_body_bytes: int = 1 << 20
    header_timeout_s: float = 10.0
    body_timeout_s: float = 20.0
    max_connections: int = 4096
    max_work: int = DEFAULT_MAX_WORK
    max_snap_m: float = DEFAULT_MAX_SNAP_M
    cors_origins: tuple[str, ...] = ()
    #: An XYZ tile URL template for the map's background; none by default (the map draws the
    #: network itself, so it works offline).
    tiles_url: str | None = None
    tiles_attribution: str | None = None
    cache_mb: int = 256
    metric_cache_mb: int | None = None
    metric_folder: str | None = None
    toll_rate: float | None = None

    def to_env(self) -> str:
        """The configuration as text for ``$VPCRO_SERVE_CONFIG``.

        Returns
        -------
        str
            JSON.
        """
        return json.dumps(asdict(self))

    @classmethod
    def from_env(cls) -> "ServiceConfig":
        """The configuration a ``vpcro serve`` worker is started with.

        Returns
        -------
        ServiceConfig
            What ``$VPCRO_SERVE_CONFIG`` holds (the defaults where it is unset).
        """
        raw = json.loads(os.environ.get(CONFIG_ENV, "{}"))
        raw["cors_origins"] = tuple(raw.get("cors_origins", ()))
        return cls(**raw)


def create_app(config: ServiceConfig = ServiceConfig(), *, net: Network | None = None
               ) -> FastAPI:
    """The routing service: loads the network and vehicles once, then answers from memory.

    Parameters
    ----------
    config
        What to serve, and how.
    net
        A network already loaded, served instead of ``config.network``'s.

    Returns
    -------
    FastAPI
        The app (its ``state.engine`` is the ``RoutingEngine``).

    Raises
    ------
    VpcroError
        For a network or vehicle file that cannot be loaded.
    """
    api_key = config.api_key if config.api_key is not None else os.environ.get(API_KEY_ENV)
    engine = RoutingEngine(net if net is not None
                           else load_network(config.network, period=config.period),
                           load_vehicles(config.vehicles_file), max_snap_m=config.max_snap_m,
                           cache=TreeCache(None, max_bytes=config.cache_mb << 20),
                           max_work=config.max_work,
                           toll_rate=None if config.toll_rate is None
                           else (config.toll_rate, "--toll-rate"))
    points = point.engine(engine.net)
    if config.metric_cache_mb is not None:
        points.max_metric_bytes = config.metric_cache_mb << 20
    if config.metric_folder is not None:
        points.store = MetricFiles(config.metric_folder, max_bytes=points.max_metric_bytes)
    if engine.net.n_nodes >= point.MIN_NODES and cch.available():
        # Point queries on the contraction hierarchy from the first request: distinct origins
        # leave a tree cache little to reuse. From the order saved beside the network when
        # there is one (``vpcro network index``).
        # The library's metrics too: inline vehicles are answered with trees until they
        # would have paid for their own.
        prepare(engine.net, vehicles=engine.vehicles.values(),
                prices=Prices(toll_rate_usd_per_mi=engine.toll_rate[0]))
    engine.net.warm()
    turns.prepare(engine.net)  # the streets and bearings every answer's turn list reads
    engine.tiles.warm()  # the map's lines and their index, before the first page asks
    pareto.warm_up()  # the money-against-time searches compiled (or loaded from disk) now
    engine.network_meta()
    # No shutdown hook stops the lanes' threads: an app may be started more than once (tests
    # do), and an idle pool's threads end when the app, and so the pool, is collected.
    lanes = ComputeLanes()
    app = FastAPI(title="vpcro routing service", version=__version__,
                  description="Least-cost routes for a vehicle's powertrain, traffic and state "
                              "of charge, next to the shortest and fastest routes.",
                  docs_url=None, redoc_url=None)
    app.state.engine = engine
    app.state.lanes = lanes
    app.state.api_key = api_key
    _add_error_handlers(app)
    guards = [Depends(ApiKeyCheck(api_key)), Depends(require_json)]
    if api_key:  # OpenAPI documents the key only where it is asked for
        guards.append(Security(api_key_header))
    v1 = APIRouter(prefix="/v1", dependencies=guards, responses=_ERRORS)

    # The work (and the answer's serialisation) runs on a lane's thread: on the event loop, a
    # large batch on a large network held every other request (even /healthz) for seconds.
    # Only a route too small to be worth the hand-off stays on the loop: on a small network, or
    # answered by point queries on prepared metrics (the hand-off and the GIL it then shares
    # with the loop cost a fifth of such a request's time, measured on Porto all-roads), a
    # plug-in hybrid's search of its battery's reach included where the network is not large.
    # Handlers stay async so that the hand-off is explicit and goes to the lanes, not to
    # FastAPI's shared pool of 40 threads.
    @v1.post("/route", response_model=RouteResponse)
    async def route(req: RouteRequest) -> Response:
        """The shortest-distance, shortest-time and least-cost routes for one vehicle.

        A battery electric trip that no route makes on the usable charge is still answered
        (200): each route has `feasible: false` and a `message` saying what it needs and has.

        Money against time, from one Pareto search (counted as its label cap of searches):
        `"pareto"` among the objectives adds `pareto`, the set with each route against the
        fastest and the route each value of time picks; `value_of_time` adds
        `routes.value_of_time`, `max_extra_time_min` or `max_extra_time_pct` `routes.within`."""
        work = engine.work(req)
        if work <= INLINE_WORK or engine.answers_quickly(req):
            return _json(engine.route(req))
        return await lanes.run(work > LIGHT_WORK, lambda: _json(engine.route(req)))

    @v1.post("/batch", response_model=BatchResponse,
             description=f"Up to {MAX_BATCH_ITEMS} route queries, answered in order: each with "
                         "its result, or its status and error. A batch whose route searches "
                         "would scan more than the server's limit of segments (its items, "
                         "times their objectives, times the network's size) is refused 413 "
                         "`too_much_work`, with how many items fit.")
    async def batch(req: BatchRequest) -> Response:
        work = engine.check_work(req)  # refused before it queues for a thread
        return await lanes.run(work > LIGHT_WORK, lambda: _json(engine.batch(req)))

    @v1.post("/calibrate", response_model=CalibrateResponse)
    async def calibrate(req: CalibrateRequest) -> dict[str, Any]:
        """A vehicle's own conversion factors per traffic class from an OBD-II driving log."""
        # A log's work is bounded by the body limit, but can take a while: the heavy lane.
        return await lanes.run(True, engine.calibrate, req)

    @v1.get("/vehicles", response_model=VehiclesResponse)
    async def vehicles() -> dict[str, Any]:
        """The vehicle library a request can name."""
        return {"vehicles": engine.vehicle_list()}

    @v1.get("/network", response_class=Response,
            responses={200: {"content": {"application/geo+json": {}}}})
    async def network() -> Response:
        """The network as GeoJSON (one LineString per directed segment with its traffic class),
        with its provenance and attribution."""
        # Built once, on first call (seconds for a large network): then kept on the engine.
        doc = (engine.__dict__.get("network_geojson")
               or await lanes.run(True, lambda: engine.network_geojson))
        return Response(doc, media_type="application/geo+json",
                        headers={"Cache-Control": "max-age=300"})

    @v1.get("/network/meta", response_model=NetworkMeta)
    async def network_meta() -> dict[str, Any]:
        """The network's name, provenance, attribution, size, extent (`bbox`: W, S, E, N) and
        toll rate: `GET /v1/network`'s metadata without its features, for a map that draws
        the network from its tiles."""
        return engine.network_meta()

    @v1.get("/network/nearest", response_model=Snap)
    async def network_nearest(
            lon: float = Query(ge=-180, le=180, description="WGS84 longitude, degrees"),
            lat: float = Query(ge=-90, le=90, description="WGS84 latitude, degrees")
    ) -> dict[str, Any]:
        """The node nearest a position, however far from it (a route's ends are refused
        `too_far` beyond the server's snapping distance)."""
        return engine.nearest(lon, lat)

    @v1.get("/network/tiles/{z}/{x}/{y}", response_class=Response,
            responses={200: {"content": {"application/json": {}}}, 404: {"model": ErrorBody}})
    async def network_tile(z: int = PathParam(description="zoom, 0 to 16"),
                           x: int = PathParam(description="column from the west, 0 to 2^z - 1"),
                           y: int = PathParam(description="row from the north, 0 to 2^z - 1")
                           ) -> Response:
        """One web-mercator tile of the network for the map: its lines (a two-way road's
        two directions as one line with both traffic classes), only the major roads at a low
        zoom, simplified for the zoom, as columns of JSON (`tiles.NetworkTiles.tile`)."""
        body = await lanes.run(False, engine.tile, z, x, y)
        return Response(body, media_type="application/json",
                        headers={"Cache-Control": "max-age=300"})

    app.include_router(v1)

    @app.get("/healthz", response_model=Health)
    async def healthz() -> dict[str, Any]:
        return engine.health()

    @app.get("/config.json", include_in_schema=False)
    async def page_config() -> dict[str, Any]:
        # The page checks a driving log against both limits before it sends one.
        return {"api_key_required": bool(api_key), "tiles_url": config.tiles_url,
                "tiles_attribution": config.tiles_attribution, "max_batch": MAX_BATCH_ITEMS,
                "max_log_chars": MAX_LOG_CHARS, "max_body_bytes": config.max_body_bytes}

    page = (WEB_DIR / "index.html").read_text(encoding="utf-8")
    page_headers = _page_headers(config)

    @app.get("/", include_in_schema=False)
    async def index() -> HTMLResponse:
        return HTMLResponse(page, headers=page_headers)

    @app.get("/docs", include_in_schema=False)
    async def docs() -> HTMLResponse:
        return get_swagger_ui_html(openapi_url="/openapi.json", title="vpcro API",
                                   swagger_js_url="/static/vendor/swagger-ui/swagger-ui-bundle.js",
                                   swagger_css_url="/static/vendor/swagger-ui/swagger-ui.css",
                                   swagger_favicon_url="/static/favicon.svg")

    app.mount("/static", StaticFiles(directory=WEB_DIR), name="static")
    # Always there, so that a preflight the server does not allow (none, by default) is
    # refused with the JSON error rather than falling through to a 405.
    app.add_middleware(JsonCORS, allow_origins=config.cors_origins)
    app.add_middleware(BodyLimit, max_bytes=config.max_body_bytes,
                       timeout_s=config.body_timeout_s)
    return app


def app_from_env() -> FastAPI:
    """The app a ``vpcro serve`` worker runs.

    Returns
    -------
    FastAPI
        ``create_app`` of the configuration in ``$VPCRO_SERVE_CONFIG``.
    """
    app = create_app(ServiceConfig.from_env())
    keep_loaded()  # the network stays for the worker's life: no collection scans it again
    return app


def rehearse(app: FastAPI, *, routes: int = 8) -> int:
    """Answer a few requests in this process before worker processes are forked from it.

    What a worker's first answers import, compile and cache (the geodesy library that measures
    a snapped end, FastAPI's and pydantic's per-route state, the middleware stack, each library
    vehicle's point-query state for this thread) is then made once, in pages every forked
    worker shares, instead of by each worker in pages of its own. Only requests answered on
    the calling thread are sent: a lane's thread started here would make forking unsafe.

    Parameters
    ----------
    app
        ``create_app``'s app.
    routes
        Route requests to send: between fixed nodes, each named library vehicle in turn, every
        second one from a position (snapped) rather than a node.

    Returns
    -------
    int
        The requests answered 200.
    """
    import asyncio

    engine = app.state.engine
    net = engine.net
    names = list(engine.vehicles)
    bodies = []
    for k in range(routes if net.n_nodes >= 2 and names else 0):
        o, d = (k * 7919) % net.n_nodes, (net.n_nodes // 2 + k * 104729) % net.n_nodes
        origin = ([float(net.lon[o]), float(net.lat[o])] if k % 2 else net.node_ids[o])
        doc = {"origin": origin, "destination": net.node_ids[d], "vehicle": names[k % len(names)]}
        req = RouteRequest.model_validate(doc)
        if engine.work(req) <= INLINE_WORK or engine.answers_quickly(req):
            bodies.append(orjson.dumps(doc))

    headers = [(b"host", b"localhost"), (b"content-type", b"application/json")]
    if app.state.api_key:
        headers.append((API_KEY_HEADER.lower().encode(), app.state.api_key.encode()))

    async def call(method: str, path: str, body: bytes = b"") -> int:
        sent: list[dict[str, Any]] = []
        given = [{"type": "http.request", "body": body, "more_body": False}]

        async def receive() -> dict[str, Any]:
            return given.pop() if given else {"type": "http.disconnect"}

        async def send(message: dict[str, Any]) -> None:
            sent.append(message)

        scope = {"type": "http", "asgi": {"version": "3.0", "spec_version": "2.3"},
                 "http_version": "1.1", "method": method, "scheme": "http", "path": path,
                 "raw_path": path.encode(), "query_string": b"", "root_path": "",
                 "headers": headers + [(b"content-length", str(len(body)).encode())],
                 "client": ("127.0.0.1", 0), "server": ("127.0.0.1", 0), "state": {}}
        await app(scope, receive, send)
        return next((m["status"] for m in sent if m["type"] == "http.response.start"), 0)

    async def run() -> int:
        statuses = [await call("GET", "/healthz")]
        statuses += [await call("POST", "/v1/route", body) for body in bodies]
        return statuses.count(200)

    return asyncio.run(run())


def _page_headers(config: ServiceConfig) -> dict[str, str]:
    img = "'self' data:"
    if config.tiles_url:
        img += " " + _origin_of(config.tiles_url)
    return {"Content-Security-Policy": f"default-src 'self'; img-src {img}; "
                                       "style-src 'self' 'unsafe-inline'; frame-ancestors 'none'",
            "X-Content-Type-Options": "nosniff", "Referrer-Policy": "no-referrer"}


def _origin_of(url: str) -> str:
    """The CSP source for a tile URL template: its scheme and host, ``{s}`` subdomains as ``*``."""
    scheme, _, rest = url.partition("://")
    if not rest:
        return "'none'"
    return f"{scheme}://{rest.split('/', 1)[0].replace('{s}', '*')}"


def _json(content: Any) -> Response:
    # The engine builds these answers to the response models, which document them (and tests
    # hold them to it); serialising the dicts directly skips a second validation per request,
    # and orjson embeds each route's geometry as the JSON text it was joined from
    # (``Network.path_coordinates_json``).
    return Response(orjson.dumps(content, option=orjson.OPT_SERIALIZE_NUMPY),
                    media_type="application/json")


def _unreadable_json(cause: BaseException | None) -> str | None:
    """What is wrong with a body that FastAPI could not parse for another reason than a syntax
    error (which it reports as ``json_invalid``): None when ``cause`` is not such a reason.

    FastAPI answers these with a generic 400; they are malformed JSON all the same.
    """
    if isinstance(cause, RecursionError):
        return "nested too deeply"
    if isinstance(cause, UnicodeDecodeError):
        return (f"not UTF-8 (byte 0x{cause.object[cause.start]:02x} at position "
                f"{cause.start})")
    if isinstance(cause, ValueError) and "digits" in str(cause):
        limit = sys.get_int_max_str_digits()
        return f"a number of more than {limit} digits"
    return None


def _error(status: int, code: str, detail: str, headers: dict[str, str] | None = None
           ) -> JSONResponse:
    return JSONResponse({"error": code, "detail": detail}, status_code=status, headers=headers)


def _add_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(ServiceError)
    async def service_error(_: Request, exc: ServiceError) -> JSONResponse:
        return JSONResponse(exc.body, status_code=exc.status)

    @app.exception_handler(RequestValidationError)
    async def invalid(_: Request, exc: RequestValidationError) -> JSONResponse:
        errors = exc.errors()
        if any(e.get("type") == "json_invalid" for e in errors):
            first = next(e for e in errors if e.get("type") == "json_invalid")
            return _error(400, "invalid_json", f"request body is not valid JSON: "
                                               f"{first.get('ctx', {}).get('error', 'parse error')}")
        return _error(422, "invalid_request", validation_detail(errors))

    @app.exception_handler(Exception)
    async def failed(_: Request, exc: Exception) -> JSONResponse:
        # A bug, never a bad request; Starlette logs the traceback, the client gets the shape.
        return _error(500, "internal_error", "the server failed to answer this request")

    @app.exception_handler(StarletteHTTPException)
    async def http_error(_: Request, exc: StarletteHTTPException) -> JSONResponse:
        why = _unreadable_json(exc.__cause__) if exc.status_code == 400 else None
        if why is not None:
            return _error(400, "invalid_json", f"request body is not valid JSON: {why}")
        return _error(exc.status_code, _CODES.get(exc.status_code, "error"), str(exc.detail),
                      headers=getattr(exc, "headers", None))
