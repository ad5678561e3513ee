"""Running the service's worker processes: one SO_REUSEPORT socket each, replaced if one dies."""

from __future__ import annotations

import errno
import multiprocessing
import multiprocessing.connection
import signal
import socket
import sys
import time

from .._errors import VpcroError

#: A worker that dies sooner than this after its start is not replaced: it would only die again.
_MIN_WORKER_LIFE_S = 10.0


def run_workers(workers: int, options: dict) -> None:
    """Run ``workers`` processes, each listening on its own SO_REUSEPORT socket.

    uvicorn's own workers share one listening socket, and the first to wake takes every
    connection that is waiting, so a few keep-alive clients can all land on one process. With
    a socket each, the kernel spreads connections over the workers. Each worker loads its own
    app. A worker that dies is replaced, unless it died young (then all stop); SIGINT and
    SIGTERM stop them all gracefully.

    Parameters
    ----------
    workers
        How many processes.
    options
        ``uvicorn.Config`` options, with ``host`` and ``port``.

    Raises
    ------
    VpcroError
        When a worker dies as it starts (then all are stopped).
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
                print(f"vpcro: a worker exited with code {proc.exitcode}; starting another",
                      file=sys.stderr, flush=True)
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


def check_port(host: str, port: int) -> None:
    """Fail in one line, before any worker starts, when the address cannot be listened on.

    Parameters
    ----------
    host, port
        The address.

    Raises
    ------
    VpcroError
        When it cannot be bound.
    """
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
