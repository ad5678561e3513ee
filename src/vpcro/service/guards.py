"""What stands in front of the routes: the request body's size and time limits, the optional API
key, CORS with JSON refusals, and the lanes of threads that keep route work off the event loop."""

from __future__ import annotations

import asyncio
import hmac
import json
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Callable

from fastapi import HTTPException, Request
from fastapi.security import APIKeyHeader
from starlette.datastructures import Headers
from starlette.middleware.cors import CORSMiddleware
from starlette.responses import JSONResponse, Response

API_KEY_ENV = "VPCRO_API_KEY"
API_KEY_HEADER = "X-API-Key"

#: Documents the key in OpenAPI; the check itself is ``ApiKeyCheck``.
api_key_header = APIKeyHeader(name=API_KEY_HEADER, auto_error=False,
                              description=f"Needed on /v1 when the server sets ${API_KEY_ENV}")


class ApiKeyCheck:
    """A dependency that refuses a /v1 request without the configured key (none configured: all
    pass). The comparison takes the same time wherever the given key first differs.

    Parameters
    ----------
    key
        The key to ask for, or None.
    """

    def __init__(self, key: str | None):
        self._key = key.encode() if key else None

    async def __call__(self, request: Request) -> None:  # async: no thread hand-off per call
        """Check one request's key.

        Parameters
        ----------
        request
            The request (its ``X-API-Key`` or ``Authorization: Bearer`` header).

        Raises
        ------
        HTTPException
            401, when the key is missing or wrong.
        """
        if self._key is None:
            return
        given = request.headers.get(API_KEY_HEADER, "")
        auth = request.headers.get("authorization", "")
        if not given and auth[:7].lower() == "bearer ":
            given = auth[7:].strip()
        if not given or not hmac.compare_digest(given.encode(), self._key):
            raise HTTPException(401, f"missing or wrong API key: send it in the {API_KEY_HEADER} "
                                     "header")


#: How much of an oversized body is read and dropped so that the client gets its 413.
DRAIN_BYTES = 64 << 20
#: How long a pause in an oversized body ends that reading (and the 413 is sent).
DRAIN_IDLE_S = 0.25


async def require_json(request: Request) -> None:
    """Refuse a POST whose body is not declared JSON, rather than failing to read it.

    Parameters
    ----------
    request
        The request.

    Raises
    ------
    HTTPException
        415, for a POST without a JSON Content-Type.
    """
    if request.method != "POST":
        return
    mime = request.headers.get("content-type", "").split(";", 1)[0].strip().lower()
    if mime != "application/json" and not mime.endswith("+json"):
        raise HTTPException(415, f"send the body as JSON with Content-Type: application/json "
                                 f"(got {mime or 'no Content-Type'})")


def error_body(code: str, detail: str) -> bytes:
    """The JSON error every refusal answers with, as bytes.

    Parameters
    ----------
    code, detail
        The body's ``error`` and ``detail``.

    Returns
    -------
    bytes
    """
    return json.dumps({"error": code, "detail": detail}).encode()


async def _send_error(send, status: int, code: str, detail: str) -> None:
    """Answer an ASGI request with the JSON error and close the connection after it."""
    body = error_body(code, detail)
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"),
                            (b"content-length", str(len(body)).encode()),
                            (b"connection", b"close")]})
    await send({"type": "http.response.body", "body": body})


class BodyLimit:
    """ASGI middleware: a request body over ``max_bytes`` is answered 413 before any route reads
    it, whether its size is announced (Content-Length) or not (chunked); a body that has not
    arrived whole ``timeout_s`` after its headers is answered 408.

    The time limit is on the whole body, not between its pieces, so a client that trickles a
    byte at a time cannot hold its connection open for longer either.

    Parameters
    ----------
    app
        The ASGI app it stands in front of.
    max_bytes
        The largest body passed on.
    timeout_s
        How long a body may take to arrive.
    """

    def __init__(self, app, max_bytes: int, timeout_s: float = 20.0):
        self.app, self.max_bytes, self.timeout_s = app, max_bytes, timeout_s

    async def __call__(self, scope, receive, send):
        """Pass an HTTP request on with its body read, unless the body is too large or slow.

        Parameters
        ----------
        scope, receive, send
            The ASGI call.
        """
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        headers = dict(scope.get("headers") or ())
        length = headers.get(b"content-length")
        if length is not None and (not length.isdigit() or int(length) > self.max_bytes):
            # Refused from the announced size alone, before any of the body is waited for.
            expects = headers.get(b"expect", b"").strip().lower() == b"100-continue"
            return await self._refuse(receive, send, int(length) if length.isdigit() else None,
                                      expects_continue=expects)
        chunks, size = [], 0
        deadline = asyncio.get_running_loop().time() + self.timeout_s
        while True:
            try:
                # A deadline on the task, not a task per read (as wait_for would start).
                async with asyncio.timeout_at(deadline):
                    message = await receive()
            except TimeoutError:
                return await _send_error(send, 408, "request_timeout",
                                         f"the request body did not arrive within "
                                         f"{self.timeout_s:g} s")
            if message["type"] != "http.request":
                return  # the client left (or was closed for another) before its body ended
            size += len(message.get("body", b""))
            if size > self.max_bytes:
                return await self._refuse(receive, send, None,
                                          more=message.get("more_body", False))
            chunks.append(message)
            if not message.get("more_body"):
                break

        async def replay():
            return chunks.pop(0) if chunks else await receive()

        return await self.app(scope, replay, send)

    async def _refuse(self, receive, send, length: int | None, *, more: bool = True,
                      expects_continue: bool = False) -> None:
        # Read what the client is still sending (up to a bound in bytes) before answering: a
        # client that is cut off mid-upload sees a broken pipe, not the 413. Only while it
        # keeps coming, though: a client that announced its size and waits (or trickles) is
        # answered within DRAIN_IDLE_S, not after the body's whole time. One that asked to be
        # told before it sends (Expect: 100-continue) is answered at once: reading would
        # invite the body.
        if not expects_continue and (length is None or length <= DRAIN_BYTES):
            drained = 0
            deadline = asyncio.get_running_loop().time() + self.timeout_s
            while more and drained <= DRAIN_BYTES:
                idle = asyncio.get_running_loop().time() + DRAIN_IDLE_S
                try:
                    async with asyncio.timeout_at(min(deadline, idle)):
                        message = await receive()
                except TimeoutError:
                    break
                if message["type"] != "http.request":
                    break
                drained += len(message.get("body", b""))
                more = message.get("more_body", False)
        await _send_error(send, 413, "payload_too_large",
                          f"request body over {self.max_bytes} bytes")


class JsonCORS(CORSMiddleware):
    """Starlette's CORS middleware, with every refused preflight answered 403 with the JSON error
    (which origin, method or header was refused) instead of a plain-text 400.

    Parameters
    ----------
    app
        The ASGI app it stands in front of.
    allow_origins
        The browser origins allowed (none: every preflight is refused).
    """

    #: The request headers a cross-origin call may send: the key (either way the API takes it)
    #: and the JSON body's type.
    HEADERS = ("Authorization", API_KEY_HEADER, "Content-Type")
    METHODS = ("GET", "POST")

    def __init__(self, app, allow_origins: tuple[str, ...] | list[str] = ()):
        super().__init__(app, allow_origins=list(allow_origins), allow_methods=self.METHODS,
                         allow_headers=self.HEADERS)

    async def __call__(self, scope, receive, send) -> None:
        """Answer a preflight, or pass the call on (with CORS headers where they are due).

        Parameters
        ----------
        scope, receive, send
            The ASGI call.
        """
        if not self.allow_origins and scope["type"] == "http" and scope["method"] != "OPTIONS":
            # No origin is allowed: only preflights need an answer; other calls pass untouched.
            return await self.app(scope, receive, send)
        await super().__call__(scope, receive, send)

    def preflight_response(self, request_headers: Headers) -> Response:
        """The answer to a preflight: Starlette's when it allows the call, else the JSON 403.

        Parameters
        ----------
        request_headers
            The preflight's headers.

        Returns
        -------
        Response
        """
        allowed = super().preflight_response(request_headers=request_headers)
        if allowed.status_code < 400:
            return allowed
        origin = request_headers["origin"]
        method = request_headers["access-control-request-method"]
        asked = [h.strip() for h in request_headers.get("access-control-request-headers",
                                                        "").split(",") if h.strip()]
        if not self.is_allowed_origin(origin=origin):
            why = (f"origin {origin!r} is not allowed" if self.allow_origins else
                   "this server allows no cross-origin calls (vpcro serve --cors-origin "
                   "ORIGIN allows one)")
        elif method not in self.allow_methods:
            why = f"method {method!r} is not allowed (only {', '.join(self.METHODS)})"
        elif refused := [h for h in asked if h.lower() not in self.allow_headers]:
            why = (f"request header {refused[0]!r} is not allowed (only "
                   f"{', '.join(self.HEADERS)} and the CORS-safelisted ones)")
        else:
            why = "the request is not allowed"
        return JSONResponse({"error": "cors_refused", "detail": f"CORS preflight refused: {why}"},
                            status_code=403,
                            headers={"Vary": allowed.headers.get("vary", "Origin")})


class ComputeLanes:
    """Runs the CPU work of requests off the event loop, in two small lanes of threads.

    scipy's Dijkstra holds the GIL for a whole search (measured: a 75 ms search on another
    thread stops the event loop's thread for all of it), so threads do not add cores; what they
    give is that the event loop only waits for the GIL between searches (a few ms on a
    40,000-node network) rather than for a whole request, and so keeps answering /healthz,
    static files and new connections. Light requests (a route, a small batch) have a lane of
    their own, so that they are not queued behind heavy ones. Each lane's queue is bounded: a
    request past it is answered 503 at once rather than held.

    Parameters
    ----------
    light_threads, heavy_threads
        Threads per lane. Few on purpose: more threads only share the GIL more ways.
    max_waiting
        How many requests each lane may hold (running and queued) before it answers 503.
    """

    def __init__(self, *, light_threads: int = 1, heavy_threads: int = 1,
                 max_waiting: tuple[int, int] = (256, 8)):
        self._pools = (ThreadPoolExecutor(light_threads, thread_name_prefix="vpcro-light"),
                       ThreadPoolExecutor(heavy_threads, thread_name_prefix="vpcro-heavy"))
        self._max_waiting = max_waiting
        self._waiting = [0, 0]
        # Counted on the event loop and released by the threads: a lock keeps the counts whole
        # (and lanes are not tied to one event loop, as asyncio primitives are).
        self._lock = threading.Lock()

    async def run(self, heavy: bool, fn: Callable[..., Any], *args: Any) -> Any:
        """``fn(*args)`` on a lane's thread, awaited.

        Parameters
        ----------
        heavy
            Which lane.
        fn, args
            The work.

        Returns
        -------
        object
            What ``fn`` returns (or raises).

        Raises
        ------
        HTTPException
            503, when the lane already holds as many requests as it may.
        """
        lane = int(heavy)
        with self._lock:
            if self._waiting[lane] >= self._max_waiting[lane]:
                raise HTTPException(503, f"the server is busy with {self._waiting[lane]} "
                                         f"{'large ' if heavy else ''}requests: retry shortly",
                                    headers={"Retry-After": "1"})
            self._waiting[lane] += 1
        try:
            return await asyncio.get_running_loop().run_in_executor(self._pools[lane], fn, *args)
        finally:
            with self._lock:
                self._waiting[lane] -= 1
