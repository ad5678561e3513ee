"""Running the service on uvicorn: its worker processes (one SO_REUSEPORT socket each, replaced
if one dies), and what each connection may hold: time limits on a request's headers and on a
stalled answer, a cap on header bytes and on connections, under the process's open-files limit.
"""

from __future__ import annotations

import asyncio
import dataclasses
import errno
import functools
import multiprocessing
import multiprocessing.connection
import os
import resource
import signal
import socket
import sys
import time
import weakref
from dataclasses import dataclass
from typing import Any

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from .._errors import VpcroError
from .._lru import LRU
from .._io import keep_loaded, release_free_heap, release_mapped_pages
from .._processes import die_with_parent, start_method
from .guards import error_body

#: File descriptors kept free of connections for everything else a worker opens (its listening
#: socket, the event loop's, the files StaticFiles is sending, log files).
RESERVED_FILES = 64


@dataclass(frozen=True)
class ConnectionLimits:
    """What one connection may hold of a worker.

    Parameters
    ----------
    header_timeout_s
        How long a request's headers may take to arrive, from the connection's start or the
        request's first byte (408 after, or a plain close if nothing came).
    max_connections
        The most connections open at once, so that they cannot use up the open-files limit.
        One more closes the connection that has waited longest with no whole request (idle, or
        its headers or body unfinished), or, when every one is being answered, is itself
        answered 503: slow clients past the cap make room for new ones rather than lock them
        out.
    max_header_bytes
        The most bytes of request line and headers (431 above), counted after the read they
        began in (one read is at most 256 KiB).
    send_timeout_s
        How long an answer may stay stalled on a client that does not read it (then the
        connection is dropped).
    """

    header_timeout_s: float = 10.0
    max_connections: int = 4096
    max_header_bytes: int = 64 << 10
    send_timeout_s: float = 30.0


#: Per server, its connections with no whole request to answer, oldest first (the ones a new
#: connection past the cap may close).
_WAITING: weakref.WeakKeyDictionary[Any, LRU] = weakref.WeakKeyDictionary()


def _raw_response(status: int, reason: str, code: str, detail: str) -> bytes:
    body = error_body(code, detail)
    return (f"HTTP/1.1 {status} {reason}\r\ncontent-type: application/json\r\n"
            f"content-length: {len(body)}\r\nconnection: close\r\n\r\n").encode() + body


class GuardedHttpTools(HttpToolsProtocol):
    """uvicorn's httptools protocol with the limits uvicorn lacks (``ConnectionLimits``): it
    times out headers that never finish and answers stalled by a client that does not read,
    caps header bytes and connections, and gives its own refusals the JSON error shape.

    uvicorn has a keep-alive timeout (idle between requests) but none on a request in
    progress, so a client that sends half a request line held its connection, and a file
    descriptor, for ever. The body's time limit is ``guards.BodyLimit``'s (ASGI sees the body).

    Parameters
    ----------
    limits
        The limits.
    **kwargs
        As for ``HttpToolsProtocol``.
    """

    def __init__(self, limits: ConnectionLimits, **kwargs: Any):
        super().__init__(**kwargs)
        self.limits = limits
        self._header_timer: asyncio.TimerHandle | None = None
        self._send_timer: asyncio.TimerHandle | None = None
        self._in_headers = False  # between a request's first byte and its headers' end
        self._in_body = False  # between the headers' end and the body's
        self._header_bytes = 0  # of the unfinished headers, after the chunk they began in
        self._began_here = False  # whether a request began in the chunk being read
        self._waiting: LRU = _WAITING.setdefault(self.server_state, LRU())

    # -- connections -----------------------------------------------------------------------

    def connection_made(self, transport) -> None:  # type: ignore[override]
        """Take a connection; past the cap, close the longest-waiting one to make room, or
        answer this one 503 when none is waiting.

        Parameters
        ----------
        transport
            The connection.
        """
        super().connection_made(transport)
        if len(self.connections) > self.limits.max_connections:
            if self._waiting:
                self._waiting.pop_oldest()[0]._evict()
            else:
                self._refuse(503, "Service Unavailable", "busy",
                             f"the server holds its most connections "
                             f"({self.limits.max_connections}), all answering: retry shortly")
                return
        self._waiting.put(self, None)
        self._arm_header_timer()  # a connection that never sends a byte is closed too

    def connection_lost(self, exc: Exception | None) -> None:
        """Forget a closed connection, and its timers.

        Parameters
        ----------
        exc
            Why, if not a clean close.
        """
        self._cancel_timers()
        self._waiting.pop(self, None)
        super().connection_lost(exc)

    def data_received(self, data: bytes) -> None:
        """Feed the parser, counting the bytes of headers still unfinished.

        Parameters
        ----------
        data
            What arrived.
        """
        if self.transport.is_closing():
            return
        self._began_here = False
        super().data_received(data)
        # Only what arrives after the chunk a request began in is counted: that chunk may hold
        # whole requests before it (pipelined), and is at most one read long.
        if self._in_headers and not self._began_here and not self.transport.is_closing():
            self._header_bytes += len(data)
            if self._header_bytes > self.limits.max_header_bytes:
                self._refuse(431, "Request Header Fields Too Large", "headers_too_large",
                             f"request line and headers over {self.limits.max_header_bytes} "
                             "bytes")

    # -- parser callbacks ------------------------------------------------------------------

    def on_message_begin(self) -> None:
        """A request's first byte: its headers' time starts, if it has not already."""
        super().on_message_begin()
        self._in_headers, self._header_bytes, self._began_here = True, 0, True
        if self._header_timer is None:
            self._arm_header_timer()

    def on_headers_complete(self) -> None:
        """The headers are in: the body's time limit is the app's (``BodyLimit``)."""
        self._in_headers, self._in_body = False, True
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None
        super().on_headers_complete()

    def on_message_complete(self) -> None:
        """The request is whole: it is being answered, and its connection is not closed for
        another."""
        self._in_body = False
        self._waiting.pop(self, None)
        super().on_message_complete()

    def on_response_complete(self) -> None:
        """An answer is sent: the connection waits (keep-alive) for its next request."""
        super().on_response_complete()
        if (not self.transport.is_closing() and self.cycle.response_complete
                and self not in self._waiting):  # waiting since it was first put there
            self._waiting.put(self, None)

    def send_400_response(self, msg: str) -> None:
        """Answer a request that is not HTTP with the JSON error.

        Parameters
        ----------
        msg
            uvicorn's reason.
        """
        self._refuse(400, "Bad Request", "bad_request", msg)

    # -- a client that does not read -------------------------------------------------------

    def pause_writing(self) -> None:
        """The client is not reading: give it ``send_timeout_s`` to start again."""
        super().pause_writing()
        if self._send_timer is None:
            self._send_timer = self.loop.call_later(self.limits.send_timeout_s, self._abort)

    def resume_writing(self) -> None:
        """The client reads again."""
        if self._send_timer is not None:
            self._send_timer.cancel()
            self._send_timer = None
        super().resume_writing()

    # -- helpers ---------------------------------------------------------------------------

    def _arm_header_timer(self) -> None:
        self._header_timer = self.loop.call_later(self.limits.header_timeout_s,
                                                  self._headers_timed_out)

    def _headers_timed_out(self) -> None:
        self._header_timer = None
        if self.transport.is_closing():
            return
        if self._in_headers:
            self._refuse(408, "Request Timeout", "request_timeout",
                         f"the request's headers did not arrive within "
                         f"{self.limits.header_timeout_s:g} s")
        elif self.cycle is None or self.cycle.response_complete:
            self.transport.close()  # nothing was asked: no answer is owed

    def _refuse(self, status: int, reason: str, code: str, detail: str) -> None:
        reading_body = self._in_body  # the app is only waiting for it: it will answer nothing
        self._in_headers = self._in_body = False
        self._cancel_timers()
        self._waiting.pop(self, None)
        if self.pipeline or (self.cycle is not None and not self.cycle.response_complete
                             and not reading_body):
            # An earlier (pipelined) request is being answered: an answer written now would
            # land before or inside its. A client that pipelines a request it cannot finish
            # gets the connection cut instead.
            self.transport.abort()
            return
        self.transport.write(_raw_response(status, reason, code, detail))
        self.transport.close()

    def _evict(self) -> None:
        if self._in_headers or self._in_body:
            self._refuse(503, "Service Unavailable", "busy",
                         "the server needed this connection for another: its request was "
                         "unfinished while the server held its most connections")
        else:  # idle: a client retries a request on a closed keep-alive connection
            self._cancel_timers()
            self.transport.close()

    def _abort(self) -> None:
        self._send_timer = None
        self.transport.abort()  # close() would wait for the unread answer to be sent

    def _cancel_timers(self) -> None:
        for timer in (self._header_timer, self._send_timer):
            if timer is not None:
                timer.cancel()
        self._header_timer = self._send_timer = None


def open_files_limit() -> int:
    """Raise this process's soft limit of open files to its hard limit (as far as the system
    lets), so that connections, not the limit, are what is capped.

    Returns
    -------
    int
        The soft limit now.
    """
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft == resource.RLIM_INFINITY or soft == hard:
        return soft
    # An unlimited hard limit is not a value setrlimit takes for files on every system.
    for target in (hard, 1 << 20, 1 << 16, 10240):
        if target == resource.RLIM_INFINITY or target <= soft:
            continue
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
            break
        except (ValueError, OSError):
            continue
    return resource.getrlimit(resource.RLIMIT_NOFILE)[0]


def server_options(limits: ConnectionLimits, **options: Any) -> dict[str, Any]:
    """The ``uvicorn.Config`` options every worker runs with, ``vpcro serve --workers 1`` or N.

    Raises the open-files limit first, and lowers ``limits.max_connections`` to what it
    leaves room for: each connection may need a second descriptor (a static file it is being
    sent), and ``RESERVED_FILES`` stay free.

    Parameters
    ----------
    limits
        The connection limits.
    **options
        Other ``uvicorn.Config`` options (``host``, ``port``, logging).

    Returns
    -------
    dict
        With ``http`` the guarded protocol, no ``ws``, and ``timeout_keep_alive`` as uvicorn's
        default (5 s idle between requests).
    """
    soft = open_files_limit()
    room = max(16, (soft - RESERVED_FILES) // 2) if soft != resource.RLIM_INFINITY else None
    if room is not None and room < limits.max_connections:
        limits = dataclasses.replace(limits, max_connections=room)
    # No WebSocket protocol: the service has no WebSocket routes, and an upgraded connection
    # would leave the guarded protocol (and its limits) behind.
    return {"http": functools.partial(GuardedHttpTools, limits), "ws": "none",
            "timeout_keep_alive": 5, **options}


#: A worker that dies sooner than this after its start died starting: it is started again after
#: a pause that doubles with each such death in a row, and the service gives up after
#: ``MAX_START_RETRIES`` in a row (a worker that cannot start would only die again).
_MIN_WORKER_LIFE_S = 10.0
#: Starts again, in a row, of a worker slot whose worker keeps dying as it starts.
MAX_START_RETRIES = 5
#: The pause before the first start again, in seconds; it doubles each time.
START_BACKOFF_S = 0.5


def run_workers(workers: int, options: dict, app: Any = None) -> None:
    """Run ``workers`` processes, each listening on its own SO_REUSEPORT socket.

    uvicorn's own workers share one listening socket, and the first to wake takes every
    connection that is waiting, so a few keep-alive clients can all land on one process. With
    a socket each, the kernel spreads connections over the workers. Given this process's
    ``app`` (its network loaded, its hierarchy and metrics prepared, warmed), the workers are
    forked from it where that is safe (``_processes.start_method``: no other thread), and share
    every page of it with this process instead of each building its own (on Porto all-roads,
    150 MB a worker). The event loop's module is imported and ``keep_loaded`` called first, so
    that no import or collection in a worker writes to those pages (``app.rehearse``, before,
    makes what the first answers make). Otherwise each worker is a fresh interpreter that loads its own app (its network mapped,
    for a folder in the binary format, but its hierarchy and metrics its own). Each ends with
    this process (``_processes.die_with_parent``). A worker that dies is replaced: at once if
    it had been running, after a growing pause if it died starting (the others serve
    meanwhile); SIGINT and SIGTERM stop them all gracefully.

    Parameters
    ----------
    workers
        How many processes.
    options
        ``uvicorn.Config`` options, with ``host`` and ``port``.
    app
        The app already loaded in this process, for forked workers to serve.

    Raises
    ------
    VpcroError
        When one worker slot's worker dies as it starts ``MAX_START_RETRIES`` + 1 times in a
        row (then all are stopped).
    """
    forked = app is not None and start_method() == "fork"
    context = multiprocessing.get_context("fork" if forked else "spawn")
    config = None
    if forked:
        import uvicorn

        # Loaded here, its protocol and middleware made once: what every worker would make
        # again at its start is shared too.
        config = uvicorn.Config(app, **options)
        config.load()
        if hasattr(config, "get_loop_factory"):
            config.get_loop_factory()  # imports the event loop's module (uvloop): shared too
        keep_loaded()
        # What the warm-ups read of mapped files is in the page cache: a worker reads there
        # what it needs, and counts no page the supervisor read only while warming.
        release_mapped_pages()
        release_free_heap()
    parent = os.getpid()
    procs: list[multiprocessing.process.BaseProcess | None] = [None] * workers
    started = [0.0] * workers
    young_deaths = [0] * workers  # in a row, per slot
    due: dict[int, float] = {}  # slot -> when its worker is started again

    def start(k: int) -> None:
        proc = context.Process(target=_worker, args=(options, parent, config), daemon=True)
        proc.start()
        procs[k], started[k] = proc, time.monotonic()

    for k in range(workers):
        start(k)
    stopping = False

    def stop(*_: object) -> None:
        nonlocal stopping
        stopping = True
        for proc in procs:
            if proc is not None and proc.is_alive():
                proc.terminate()  # SIGTERM: uvicorn shuts down gracefully

    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    failed = None
    try:
        while not stopping:
            now = time.monotonic()
            for k in [k for k, when in due.items() if when <= now]:
                del due[k]
                start(k)
            live = [p for p in procs if p is not None]
            timeout = max(0.0, min(due.values()) - now) if due else None
            ready = multiprocessing.connection.wait([p.sentinel for p in live], timeout)
            for k, proc in enumerate(procs):
                if proc is None or proc.sentinel not in ready or stopping:
                    continue
                proc.join()
                procs[k] = None
                if time.monotonic() - started[k] >= _MIN_WORKER_LIFE_S:
                    young_deaths[k] = 0
                    print(f"vpcro: a worker exited with code {proc.exitcode}; starting another",
                          file=sys.stderr, flush=True)
                    start(k)
                    continue
                young_deaths[k] += 1
                if young_deaths[k] > MAX_START_RETRIES:
                    failed = proc.exitcode
                    stop()
                    break
                pause = START_BACKOFF_S * 2 ** (young_deaths[k] - 1)
                print(f"vpcro: a worker exited with code {proc.exitcode} as it started; "
                      f"starting another in {pause:g} s", file=sys.stderr, flush=True)
                due[k] = time.monotonic() + pause
        for proc in procs:
            if proc is not None:
                proc.join(timeout=10)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if failed is not None:
        raise VpcroError(f"a worker exited with code {failed} as it started, "
                         f"{MAX_START_RETRIES + 1} times in a row")


def _worker(options: dict, parent: int, config: Any = None) -> None:
    # A forked worker has its parent's handlers (which stop the parent's workers) until
    # uvicorn installs its own.
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_DFL)
    die_with_parent(parent)
    import uvicorn

    try:
        sock = _bound_socket(options["host"], options["port"], reuse_port=True)
    except VpcroError as exc:  # one line, and the parent starts it again
        print(f"vpcro: error: {exc}", file=sys.stderr, flush=True)
        sys.exit(1)
    sock.listen(2048)
    if config is None:  # spawned: the app is loaded here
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
