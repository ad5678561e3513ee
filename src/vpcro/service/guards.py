"""What stands in front of the routes: the request body limit and the optional API key."""

from __future__ import annotations

import hmac
import json

from fastapi import HTTPException, Request
from fastapi.security import APIKeyHeader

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


class BodyLimit:
    """ASGI middleware: a request body over ``max_bytes`` is answered 413 before any route reads
    it, whether its size is announced (Content-Length) or not (chunked).

    Parameters
    ----------
    app
        The ASGI app it stands in front of.
    max_bytes
        The largest body passed on.
    """

    def __init__(self, app, max_bytes: int):
        self.app, self.max_bytes = app, max_bytes

    async def __call__(self, scope, receive, send):
        """Pass an HTTP request on with its body read, unless the body is too large.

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
            return await self._refuse(receive, send, int(length) if length.isdigit() else None)
        chunks, size = [], 0
        while True:
            message = await receive()
            if message["type"] != "http.request":
                chunks.append(message)  # a disconnect: pass it on
                break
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

    async def _refuse(self, receive, send, length: int | None, *, more: bool = True) -> None:
        # Read what the client is still sending (up to a bound) before answering: a client
        # that is cut off mid-upload sees a broken pipe, not the 413.
        if length is None or length <= DRAIN_BYTES:
            drained = 0
            while more and drained <= DRAIN_BYTES:
                message = await receive()
                if message["type"] != "http.request":
                    break
                drained += len(message.get("body", b""))
                more = message.get("more_body", False)
        body = json.dumps({"error": "payload_too_large",
                           "detail": f"request body over {self.max_bytes} bytes"}).encode()
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", b"application/json"),
                                (b"content-length", str(len(body)).encode()),
                                (b"connection", b"close")]})
        await send({"type": "http.response.body", "body": body})
