"""The routing service under hostile load, all of it on 127.0.0.1 and bounded in count and time:
slow clients (headers and bodies never finished, past the connection cap), an expensive request
beside a cheap one, work bounded by a request's size, and the protocol's own refusals in the
JSON error shape."""

from __future__ import annotations

import asyncio
import contextlib
import importlib.util
import json
import resource
import socket
import sys
import threading
import time
import urllib.error
import urllib.request
from typing import Iterator

import numpy as np
import pytest

pytest.importorskip("uvicorn")
import uvicorn  # noqa: E402
from fastapi.testclient import TestClient  # noqa: E402
from repo import ROOT  # noqa: E402
from servers import free_port, serving  # noqa: E402
from test_service_api import assert_error, assert_error_doc  # noqa: E402
from test_snapping_and_cache import grid_network  # noqa: E402

from vpcro.core import point  # noqa: E402
from vpcro.service import ServiceConfig, create_app  # noqa: E402
from vpcro.service.guards import BodyLimit, ComputeLanes  # noqa: E402
from vpcro.service.workers import ConnectionLimits, server_options  # noqa: E402

HOST = "127.0.0.1"


def _load_bench():
    # The benchmark's slow clients are the ones these tests hold (benchmarks are not a package).
    spec = importlib.util.spec_from_file_location("bench_service",
                                                  ROOT / "benchmarks" / "bench_service.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


bench = _load_bench()


@contextlib.contextmanager
def thread_server(app, limits: ConnectionLimits = ConnectionLimits()) -> Iterator[str]:
    """``app`` on uvicorn, with the options ``vpcro serve`` gives it, in a thread of this process
    on a free loopback port, until the block ends."""
    port = free_port()
    config = uvicorn.Config(app, **server_options(limits, host=HOST, port=port,
                                                  log_level="warning"))
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        assert thread.is_alive() and time.monotonic() < deadline, "uvicorn did not start"
        time.sleep(0.02)
    try:
        yield f"http://{HOST}:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout=15)


def _post(url: str, body, timeout: float = 60) -> tuple[int, dict, float]:
    """(status, JSON body, seconds) of one POST."""
    req = urllib.request.Request(url, data=json.dumps(body).encode(), method="POST",
                                 headers={"Content-Type": "application/json"})
    t0 = time.perf_counter()
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            status, data = r.status, r.read()
    except urllib.error.HTTPError as exc:
        status, data = exc.code, exc.read()
    return status, json.loads(data), time.perf_counter() - t0


def _get_seconds(url: str) -> float:
    t0 = time.perf_counter()
    with urllib.request.urlopen(url, timeout=30) as r:
        assert r.status == 200
        r.read()
    return time.perf_counter() - t0


# ---- slow clients --------------------------------------------------------------------------

def _until_closed(socks, within_s: float) -> dict[str, list]:
    """What each kind of slow client was answered before the server closed it, one entry a
    socket (``b""``: closed without a word; None: still open after ``within_s``)."""
    out: dict[str, list] = {}
    for (kind, _), answer in zip(socks, bench.read_until_closed(socks, within_s)):
        out.setdefault(kind, []).append(answer)
    return out


def _status_and_error(answer: bytes) -> tuple[int, dict]:
    head, _, body = answer.partition(b"\r\n\r\n")
    return int(head.split(b" ", 2)[1]), json.loads(body)


@pytest.fixture
def many_files():
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if hard != resource.RLIM_INFINITY and hard < 1200:
        pytest.skip(f"the open-files limit ({hard}) is too low for 1,000 sockets")
    resource.setrlimit(resource.RLIMIT_NOFILE, (hard if hard != resource.RLIM_INFINITY
                                                else max(soft, 4096), hard))
    yield
    resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))


def test_a_thousand_slow_clients_do_not_stop_normal_requests(many_files):
    with serving("--header-timeout", "3", "--body-timeout", "3") as server:
        port = int(server.url.rsplit(":", 1)[1])
        socks = bench.hold_slow_clients(port, 1000)
        try:
            t0 = time.monotonic()
            # Normal requests are answered promptly while the 1,000 are connected.
            seconds = [_get_seconds(server.url + "/healthz") for _ in range(10)]
            status, doc = server.call("POST", "/v1/route", {"origin": [24.94, 60.17],
                                                            "destination": [24.95, 60.165],
                                                            "vehicle": "CV"})
            assert status == 200, doc
            assert max(seconds) < 1.0, seconds
            assert time.monotonic() - t0 < 2.5, "the normal requests took the whole timeout"
            answers = _until_closed(socks, within_s=10)
        finally:
            for _, s in socks:
                s.close()
    # Every slow connection was closed by the server: the unfinished requests with a 408 and
    # the JSON error, the silent ones without a word (nothing was asked).
    for kind, got in answers.items():
        assert None not in got, f"{got.count(None)} {kind} connections still open"
    for answer in answers["headers"] + answers["body"]:
        status, doc = _status_and_error(answer)
        assert_error_doc(status, doc, 408, "request_timeout")
    assert set(answers["silent"]) == {b""}


def test_past_the_connection_cap_the_longest_waiting_make_room():
    with serving("--max-connections", "40", "--header-timeout", "30") as server:
        port = int(server.url.rsplit(":", 1)[1])
        socks = bench.hold_slow_clients(port, 120)
        try:
            # Each new connection past 40 closed the oldest one with no whole request...
            for _ in range(5):
                assert _get_seconds(server.url + "/healthz") < 1.0
            answers = _until_closed(socks, within_s=2)
        finally:
            for _, s in socks:
                s.close()
    still_open = sum(a is None for got in answers.values() for a in got)
    assert 20 <= still_open <= 40, still_open  # ...so no more than 40 were ever held
    for answer in (a for got in answers.values() for a in got if a):
        status, doc = _status_and_error(answer)
        assert_error_doc(status, doc, 503, "busy")


def test_timeouts_apply_with_several_workers():
    with serving("--workers", "2", "--header-timeout", "1", "--body-timeout", "1") as server:
        port = int(server.url.rsplit(":", 1)[1])
        socks = bench.hold_slow_clients(port, 60)
        try:
            t0 = time.monotonic()
            answers = _until_closed(socks, within_s=6)
            took = time.monotonic() - t0
        finally:
            for _, s in socks:
                s.close()
    assert all(a is not None for got in answers.values() for a in got)
    assert took < 5, took
    for answer in answers["headers"] + answers["body"]:
        assert _status_and_error(answer)[0] == 408


def _raw_exchange(port: int, data: bytes, within_s: float = 5) -> bytes:
    with socket.create_connection((HOST, port), timeout=within_s) as s:
        with contextlib.suppress(ConnectionError):
            s.sendall(data)
        out = b""
        with contextlib.suppress(ConnectionError):
            while chunk := s.recv(65536):
                out += chunk
    return out


def test_the_protocol_answers_its_refusals_in_json():
    app = create_app(ServiceConfig())
    limits = ConnectionLimits(max_header_bytes=8 << 10)
    with thread_server(app, limits) as url:
        port = int(url.rsplit(":", 1)[1])
        # Headers that go on and on, a read at a time.
        with socket.create_connection((HOST, port), timeout=5) as s:
            s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")
            for _ in range(3):
                time.sleep(0.1)
                with contextlib.suppress(ConnectionError):
                    s.sendall(b"X-Pad: " + b"a" * (4 << 10) + b"\r\n")
            answer = b""
            with contextlib.suppress(ConnectionError):
                while chunk := s.recv(65536):
                    answer += chunk
        status, doc = _status_and_error(answer)
        assert_error_doc(status, doc, 431, "headers_too_large")
        # Many whole requests in one read (pipelined) are not headers too large.
        many = _raw_exchange(port, b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n" * 499
                             + b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        assert many.count(b"HTTP/1.1 200 OK") == 500
        status, doc = _status_and_error(_raw_exchange(port, b"NOT HTTP AT ALL\r\n\r\n"))
        assert_error_doc(status, doc, 400, "bad_request")


def test_each_request_of_a_keep_alive_connection_has_its_header_time():
    with thread_server(create_app(ServiceConfig()), ConnectionLimits(header_timeout_s=0.5)) as url:
        with socket.create_connection((HOST, int(url.rsplit(":", 1)[1])), timeout=5) as s:
            for _ in range(3):  # 1.2 s in all: longer than one header time, each one within it
                time.sleep(0.4)
                s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
                assert s.recv(65536).startswith(b"HTTP/1.1 200")
            s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")  # and a fourth that stalls
            t0 = time.monotonic()
            status, doc = _status_and_error(s.recv(65536))
            assert 0.3 < time.monotonic() - t0 < 3
    assert_error_doc(status, doc, 408, "request_timeout")


def test_a_client_that_stops_reading_is_dropped():
    # The transport's buffer stays full (pause_writing) for longer than send_timeout_s.
    from uvicorn.server import ServerState

    from vpcro.service.workers import GuardedHttpTools

    class Transport(asyncio.Transport):
        aborted = closed = False

        def get_extra_info(self, name, default=None):
            return ("127.0.0.1", 1) if name in ("peername", "sockname") else default

        def is_closing(self):
            return self.aborted or self.closed

        def abort(self):
            self.aborted = True

        def close(self):
            self.closed = True

        def write(self, data):
            pass

        def pause_reading(self):
            pass

        def resume_reading(self):
            pass

    async def run():
        config = uvicorn.Config(create_app(ServiceConfig()))
        limits = ConnectionLimits(send_timeout_s=0.2, header_timeout_s=60)
        proto = GuardedHttpTools(limits, config=config, server_state=ServerState(),
                                 app_state={})
        transport = Transport()
        proto.connection_made(transport)
        proto.pause_writing()
        await asyncio.sleep(0.5)
        assert transport.aborted
        proto.connection_lost(None)

    asyncio.run(run())


def test_a_body_that_never_ends_is_answered_408():
    sent = []

    async def app(scope, receive, send):  # never reached
        raise AssertionError("the app was called")

    async def receive():
        await asyncio.sleep(3600)

    async def send(message):
        sent.append(message)

    async def run():
        t0 = time.monotonic()
        await BodyLimit(app, max_bytes=1024, timeout_s=0.3)(
            {"type": "http", "headers": [(b"content-length", b"100")]}, receive, send)
        return time.monotonic() - t0

    assert asyncio.run(run()) < 2
    assert sent[0]["status"] == 408
    assert json.loads(sent[1]["body"])["error"] == "request_timeout"


@pytest.mark.parametrize("expect", [b"", b"Expect: 100-continue\r\n"])
def test_a_body_announced_over_the_limit_is_answered_413_at_once(expect):
    """From its Content-Length, not after the body's 20 s (docs/limits.md): the client that
    announced 2 MiB and waits (or asked to be told first) has its answer within a second."""
    app = create_app(ServiceConfig(max_body_bytes=1 << 20, body_timeout_s=20.0))
    with thread_server(app) as url:
        with socket.create_connection((HOST, int(url.rsplit(":", 1)[1])), timeout=10) as s:
            s.sendall(b"POST /v1/route HTTP/1.1\r\nHost: x\r\nContent-Type: application/json"
                      b"\r\nContent-Length: " + str(2 << 20).encode() + b"\r\n" + expect
                      + b"\r\n" + (b"" if expect else b'{"origin": [' + b"0," * 1000))
            t0 = time.monotonic()
            answer = b""
            with contextlib.suppress(ConnectionError):
                while chunk := s.recv(65536):
                    answer += chunk
            took = time.monotonic() - t0
    assert not answer.startswith(b"HTTP/1.1 100"), answer  # the body was not invited
    status, doc = _status_and_error(answer)
    assert_error_doc(status, doc, 413, "payload_too_large")
    assert took < 2, took


def test_the_open_files_limit_is_raised_and_bounds_the_connection_cap(monkeypatch):
    import vpcro.service.workers as workers

    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if hard == resource.RLIM_INFINITY or hard <= 512:
        pytest.skip(f"hard open-files limit {hard}")
    resource.setrlimit(resource.RLIMIT_NOFILE, (512, hard))
    try:
        assert workers.open_files_limit() == hard  # raised to the hard limit at start
    finally:
        resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))
    monkeypatch.setattr(workers, "open_files_limit", lambda: 1024)
    options = server_options(ConnectionLimits(max_connections=100_000), host=HOST, port=1)
    limits = options["http"].args[0]
    assert limits.max_connections == (1024 - workers.RESERVED_FILES) // 2


# ---- an expensive request beside a cheap one ------------------------------------------------

@pytest.fixture(scope="module")
def big_grid():
    return grid_network(200)  # 40,000 nodes, 159,200 segments


def _batch(net, items: int, seed: int = 5) -> dict:
    rng = np.random.default_rng(seed)
    return {"items": [{"origin": int(rng.integers(net.n_nodes)),
                       "destination": int(rng.integers(net.n_nodes)),
                       "vehicle": "PHEV20", "soc": 0.4} for _ in range(items)]}


def _own_gasoline_batch(net, items: int) -> dict:
    """A batch whose every item is a plug-in hybrid with its own gasoline economy, a new
    vehicle each: no metric can answer it, so each item is a tree (the slowest there is)."""
    body = _batch(net, items)
    for k, item in enumerate(body["items"]):
        mpg = 50.0 + k / 10
        item["vehicle"] = {"base": "PHEV20",
                           "mi_per_gal": {"low": mpg, "average": mpg, "heavy": mpg}}
    return body


def test_a_slow_request_does_not_hold_up_a_fast_one(big_grid):
    app = create_app(ServiceConfig(max_work=10**9), net=big_grid)
    with thread_server(app) as url:
        warm = _post(url + "/v1/route", {"origin": 0, "destination": 1, "vehicle": "CV"})
        assert warm[0] == 200, warm[1]
        slow: dict = {}
        body = _own_gasoline_batch(big_grid, 100)
        thread = threading.Thread(target=lambda: slow.update(r=_post(url + "/v1/batch", body)))
        thread.start()
        time.sleep(0.2)  # the batch is running
        health = _get_seconds(url + "/healthz")
        small = _post(url + "/v1/route", {"origin": 5, "destination": 900, "vehicle": "CV",
                                          "objectives": ["distance"]})
        alongside = thread.is_alive()
        thread.join(timeout=60)
    status, doc, slow_s = slow["r"]
    assert status == 200 and all(r["ok"] for r in doc["results"])
    assert small[0] == 200, small[1]
    # Generous margins: the batch takes about a second here, the fast ones a few ms.
    assert alongside, "the batch ended before the fast requests were answered"
    assert health < max(0.25, slow_s / 4), (health, slow_s)
    assert small[2] < max(0.5, slow_s / 2), (small[2], slow_s)


def test_the_work_one_request_may_ask_for_is_bounded(big_grid):
    client = TestClient(create_app(ServiceConfig(), net=big_grid))
    t0 = time.monotonic()
    detail = assert_error(client.post("/v1/batch", json=_batch(big_grid, 100)), 413,
                          "too_much_work")
    assert time.monotonic() - t0 < 2, "refused before any search"
    assert "10,000,000" in detail and "--max-work" in detail and "at most 15 items" in detail
    # What fits is answered; fewer objectives let more items fit.
    assert client.post("/v1/batch", json=_batch(big_grid, 15)).status_code == 200
    few = _batch(big_grid, 30)
    for item in few["items"]:
        item["objectives"] = ["distance"]
    assert client.post("/v1/batch", json=few).status_code == 200
    # One query is always answered, whatever the network's size.
    tiny = TestClient(create_app(ServiceConfig(max_work=1), net=big_grid))
    assert tiny.post("/v1/route", json=_batch(big_grid, 1)["items"][0]).status_code == 200
    assert tiny.post("/v1/batch", json=_batch(big_grid, 1)).status_code == 200
    assert_error(tiny.post("/v1/batch", json=_batch(big_grid, 2)), 413, "too_much_work")


def test_a_full_lane_answers_503_at_once():
    lanes = ComputeLanes(max_waiting=(1, 1))
    gate = threading.Event()

    async def run():
        first = asyncio.ensure_future(lanes.run(True, gate.wait, 10))
        await asyncio.sleep(0.05)
        with pytest.raises(Exception) as refused:
            await lanes.run(True, lambda: None)
        assert await lanes.run(False, lambda: 7) == 7  # the other lane is free
        gate.set()
        await first
        return refused.value

    refused = asyncio.run(run())
    assert refused.status_code == 503 and refused.headers["Retry-After"] == "1"


def test_the_cache_stays_within_its_bytes_with_many_inline_vehicles():
    # Below point.MIN_NODES, so that trees (not a contraction hierarchy) answer and are cached.
    net = grid_network(44)
    assert net.n_nodes < point.MIN_NODES
    client = TestClient(create_app(ServiceConfig(cache_mb=1), net=net))
    cache = client.app.state.engine.cache
    for k in range(40):  # each a distinct vehicle, so a distinct cost tree
        factor = 3.0 + k / 10
        resp = client.post("/v1/route", json={
            "origin": 0, "destination": net.n_nodes - 1, "objectives": ["cost"], "soc": 0.4,
            "vehicle": {"base": "PHEV20", "mi_per_kwh": {"low": factor, "average": factor,
                                                         "heavy": factor}}})
        assert resp.status_code == 200, resp.text
        assert cache.nbytes <= 1 << 20
    assert 2 < len(cache) < 40


def test_serve_options_default_to_the_service_config():
    from vpcro.cli.serve import serve

    defaults = {p.name: p.default for p in serve.params}
    config = ServiceConfig()
    for option, field in [("header_timeout_s", "header_timeout_s"),
                          ("body_timeout_s", "body_timeout_s"),
                          ("max_connections", "max_connections"), ("max_work", "max_work"),
                          ("cache_mb", "cache_mb"), ("max_body_bytes", "max_body_bytes")]:
        assert defaults[option] == getattr(config, field), option
    assert ConnectionLimits().header_timeout_s == config.header_timeout_s
    assert ConnectionLimits().max_connections == config.max_connections
