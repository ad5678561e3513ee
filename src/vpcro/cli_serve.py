"""``vpcro serve``: the routing service and its web map on uvicorn."""

from __future__ import annotations

import errno
import multiprocessing
import multiprocessing.connection
import os
import signal
import socket
import time

import click

from ._cli_common import CONTEXT, vehicles_option
from ._errors import VpcroError


@click.command(context_settings=CONTEXT)
@click.argument("network", required=False, type=click.Path(dir_okay=False))
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to listen on (the default takes no connection from other machines).")
@click.option("--port", type=click.IntRange(0, 65535), default=8000, show_default=True)
@click.option("--workers", type=click.IntRange(1, 64), default=1, show_default=True,
              help="Worker processes, each with its own copy of the network.")
@click.option("--max-body-bytes", type=click.IntRange(1024, 64 << 20), default=1 << 20,
              show_default=True, help="Largest request body accepted (413 above).")
@click.option("--max-snap-m", type=click.FloatRange(0, min_open=True), default=1000.0,
              show_default=True,
              help="A [lon, lat] farther than this from every node is refused (422).")
@click.option("--cors-origin", "cors_origins", multiple=True,
              help="Allow browser pages from this origin to call the API (repeatable); none by "
                   "default.")
@click.option("--tiles", "tiles_url", default=None,
              help="XYZ tile URL template for the map's background, e.g. a local tile server's "
                   "http://127.0.0.1:8080/{z}/{x}/{y}.png; none by default (the map draws the "
                   "network itself).")
@click.option("--tiles-attribution", default=None, help="Attribution text for --tiles.")
@click.option("--access-log/--no-access-log", default=False, show_default=True)
@vehicles_option
def serve(network, host, port, workers, max_body_bytes, max_snap_m, cors_origins, tiles_url,
          tiles_attribution, access_log, vehicles_file) -> None:
    """Serve the routing API (/v1, docs at /docs) and the web map (/) for NETWORK.

    Set $VPCRO_API_KEY to require that key (X-API-Key header) on every /v1 call.
    """
    try:
        import uvicorn

        from .service.app import CONFIG_ENV, ServiceConfig, create_app
        from .service.guards import API_KEY_ENV
    except ImportError as exc:
        raise VpcroError(f"vpcro serve needs FastAPI and uvicorn ({exc.name} is missing): "
                         "pip install 'vpcro[serve]'") from None
    config = ServiceConfig(
        network=network,
        vehicles_file=vehicles_file,
        max_body_bytes=max_body_bytes, max_snap_m=max_snap_m, cors_origins=tuple(cors_origins),
        tiles_url=tiles_url, tiles_attribution=tiles_attribution)
    if workers > 1 and port == 0:
        raise VpcroError("--port 0 (any free port) works with one worker only: name a port")
    app = create_app(config)  # a bad network or vehicle file fails here, in one line
    _check_port(host, port)
    engine = app.state.engine
    keyed = "; API key required" if os.environ.get(API_KEY_ENV) else ""
    click.echo(f"vpcro: serving {engine.name} ({engine.net.n_nodes} nodes) at "
               f"http://{host}:{port}/ with {workers} worker{'s' * (workers > 1)}{keyed}",
               err=True)
    os.environ[CONFIG_ENV] = config.to_env()
    options = dict(host=host, port=port, access_log=access_log,
                   log_level="info" if access_log else "warning", server_header=False,
                   timeout_graceful_shutdown=5)
    if workers == 1:
        uvicorn.run(app, **options)  # the app already loaded
    elif hasattr(socket, "SO_REUSEPORT"):
        _run_workers(workers, options)
    else:  # no per-worker sockets here: uvicorn's workers share one
        uvicorn.run("vpcro.service.app:app_from_env", factory=True, workers=workers, **options)


#: A worker that dies sooner than this after its start is not replaced: it would only die again.
_MIN_WORKER_LIFE_S = 10.0


def _run_workers(workers: int, options: dict) -> None:
    """Run ``workers`` processes, each listening on its own SO_REUSEPORT socket.

    uvicorn's own workers share one listening socket, and the first to wake takes every
    connection that is waiting, so a few keep-alive clients can all land on one process. With
    a socket each, the kernel spreads connections over the workers. Each worker loads its own
    app. A worker that dies is replaced, unless it died young (then all stop); SIGINT and
    SIGTERM stop them all gracefully.
    """
    context = multiprocessing.get_context("spawn")
    started: dict[object, float] = {}

    def start() -> multiprocessing.process.BaseProcess:
        proc = context.Process(target=_worker, args=(options,), daemon=True)
        proc.start()
        started[proc] = time.monotonic()
        return proc

    procs = [start() for _ in range(workers)]
    stopping = False

    def stop(*_: object) -> None:
        nonlocal stopping
        stopping = True
        for proc in procs:
            if proc.is_alive():
                proc.terminate()  # SIGTERM: uvicorn shuts down gracefully

    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    failed = None
    try:
        while not stopping:
            ready = multiprocessing.connection.wait([p.sentinel for p in procs])
            for k, proc in enumerate(procs):
                if proc.sentinel not in ready or stopping:
                    continue
                proc.join()
                if time.monotonic() - started.pop(proc) < _MIN_WORKER_LIFE_S:
                    failed = proc.exitcode
                    stop()
                    break
                click.echo(f"vpcro: a worker exited with code {proc.exitcode}; starting another",
                           err=True)
                procs[k] = start()
        for proc in procs:
            proc.join(timeout=10)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if failed is not None:
        raise VpcroError(f"a worker exited with code {failed} as it started")


def _worker(options: dict) -> None:
    import uvicorn

    sock = _bound_socket(options["host"], options["port"], reuse_port=True)
    sock.listen(2048)
    config = uvicorn.Config("vpcro.service.app:app_from_env", factory=True, **options)
    uvicorn.Server(config).run(sockets=[sock])


def _check_port(host: str, port: int) -> None:
    """Fail in one line, before any worker starts, when the address cannot be listened on."""
    _bound_socket(host, port).close()


def _bound_socket(host: str, port: int, *, reuse_port: bool = False) -> socket.socket:
    """A TCP socket bound to ``host``:``port`` the way uvicorn binds one (IPv6 when the host has a
    colon), or a one-line error."""
    sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    if reuse_port:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
    try:
        sock.bind((host, port))
    except socket.gaierror as exc:
        sock.close()
        raise VpcroError(f"--host {host!r}: cannot resolve: {exc.strerror}") from None
    except OSError as exc:
        sock.close()
        reason = "address already in use" if exc.errno == errno.EADDRINUSE else exc.strerror
        raise VpcroError(f"cannot listen on {host}:{port}: {reason}") from None
    return sock
