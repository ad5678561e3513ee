"""``vpcro serve``: the routing service and its web map on uvicorn."""

from __future__ import annotations

import os
import socket

import click

from .._errors import VpcroError
from .._io import private_folder
from .options import (
    CONTEXT,
    driver_toll_option,
    max_snap_option,
    period_option,
    toll_text,
    vehicles_option,
)


@click.command(context_settings=CONTEXT)
@click.argument("network", required=False, type=click.Path())
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to listen on (the default takes no connection from other machines).")
@click.option("--port", type=click.IntRange(0, 65535), default=8000, show_default=True,
              help="TCP port to listen on (0: any free port, with one worker).")
@click.option("--workers", type=click.IntRange(1, 64), default=1, show_default=True,
              help="Worker processes, forked from one loaded app where the system allows (they "
                   "share its network, hierarchy and metrics).")
@click.option("--max-body-bytes", type=click.IntRange(1024, 64 << 20), default=1 << 20,
              show_default=True, help="Largest request body accepted (413 above).")
@click.option("--header-timeout", "header_timeout_s", type=click.FloatRange(0.1, 600),
              default=10.0, show_default=True,
              help="Seconds a request's headers may take to arrive (408 after).")
@click.option("--body-timeout", "body_timeout_s", type=click.FloatRange(0.1, 3600),
              default=20.0, show_default=True,
              help="Seconds a request's body may take to arrive after its headers (408 after).")
@click.option("--max-connections", type=click.IntRange(16, 1 << 20), default=4096,
              show_default=True,
              help="Connections each worker holds open at most; past it, the one waiting "
                   "longest without a whole request is closed (503 when every one is being "
                   "answered). Lowered to fit the open-files limit.")
@click.option("--max-work", type=click.IntRange(1, None), default=10_000_000,
              show_default=True,
              help="Segment scans one request may ask for: its route searches (per item, 1 "
                   "each for distance and time, 2 for cost) times the network's segments "
                   "(413 above; a single route is always answered).")
@click.option("--cache-mb", type=click.IntRange(0, 1 << 20), default=256, show_default=True,
              help="MiB of search trees each worker keeps for requests that share an origin.")
@click.option("--metric-cache-mb", type=click.IntRange(16, 1 << 24), default=None,
              help="MiB of customized point-query metrics kept, the least recently used "
                   "dropped first (default: 1 GiB, or twelve metrics of the network's size "
                   "where that is more: 9.6 GB on 12.5 million segments). They are written "
                   "once to a private temporary folder and mapped by every worker.")
@max_snap_option
@click.option("--cors-origin", "cors_origins", multiple=True,
              help="Allow browser pages from this origin to call the API (repeatable); none by "
                   "default.")
@click.option("--tiles", "tiles_url", default=None,
              help="XYZ tile URL template for the map's background, e.g. a local tile server's "
                   "http://127.0.0.1:8080/{z}/{x}/{y}.png; none by default (the map draws the "
                   "network itself).")
@click.option("--tiles-attribution", default=None, help="Attribution text for --tiles.")
@click.option("--access-log/--no-access-log", default=False, show_default=True)
@period_option
@vehicles_option
@driver_toll_option
def serve(network, host, port, workers, max_body_bytes, header_timeout_s, body_timeout_s,
          max_connections, max_work, cache_mb, metric_cache_mb, max_snap_m, cors_origins,
          tiles_url, tiles_attribution, access_log, period, vehicles_file, toll_rate) -> None:
    """Serve the routing API (/v1, docs at /docs) and the web map (/) for NETWORK.

    Set $VPCRO_API_KEY to require that key (X-API-Key header) on every /v1 call.
    """
    try:
        import uvicorn

        from ..service.app import CONFIG_ENV, ServiceConfig, create_app, rehearse
        from ..service.guards import API_KEY_ENV
        from ..service.workers import (
            ConnectionLimits,
            check_port,
            run_workers,
            server_options,
        )
    except ImportError as exc:
        raise VpcroError(f"vpcro serve needs FastAPI and uvicorn ({exc.name} is missing): "
                         "pip install 'vpcro[serve]'") from None
    # The customized metrics' files, mapped by every worker; removed when the server stops.
    with private_folder("metrics") as metric_folder:
        config = ServiceConfig(
            network=network,
            period=period,
            vehicles_file=vehicles_file,
            max_body_bytes=max_body_bytes, header_timeout_s=header_timeout_s,
            body_timeout_s=body_timeout_s, max_connections=max_connections, max_work=max_work,
            cache_mb=cache_mb, metric_cache_mb=metric_cache_mb,
            metric_folder=str(metric_folder), max_snap_m=max_snap_m,
            cors_origins=tuple(cors_origins), tiles_url=tiles_url,
            tiles_attribution=tiles_attribution, toll_rate=toll_rate)
        if workers > 1 and port == 0:
            raise VpcroError("--port 0 (any free port) works with one worker only: name a port")
        app = create_app(config)  # a bad network or vehicle file fails here, in one line
        check_port(host, port)
        engine = app.state.engine
        keyed = "; API key required" if os.environ.get(API_KEY_ENV) else ""
        click.echo(f"vpcro: serving {engine.name} ({engine.net.n_nodes} nodes) at "
                   f"http://{host}:{port}/ with {workers} worker{'s' * (workers > 1)}{keyed}"
                   + (f"; {toll_text(*engine.toll_rate)}" if engine.net.has_tolls
                      or engine.toll_rate[0] else ""), err=True)
        os.environ[CONFIG_ENV] = config.to_env()
        # The same guarded protocol and limits for one worker or N (each worker has them).
        limits = ConnectionLimits(header_timeout_s=config.header_timeout_s,
                                  max_connections=config.max_connections)
        options = server_options(limits, host=host, port=port, access_log=access_log,
                                 log_level="info" if access_log else "warning",
                                 server_header=False, timeout_graceful_shutdown=5)
        if workers == 1:
            uvicorn.run(app, **options)  # the app already loaded
        elif hasattr(socket, "SO_REUSEPORT"):
            rehearse(app)  # what first answers make, made once for every forked worker
            run_workers(workers, options, app)
        else:  # no per-worker sockets here: uvicorn's workers share one
            uvicorn.run("vpcro.service.app:app_from_env", factory=True, workers=workers,
                        **options)
