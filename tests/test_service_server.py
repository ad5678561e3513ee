"""The routing service as a user runs it: ``vpcro serve`` in its own process, over real HTTP."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("uvicorn")
from servers import free_port, serving, wait_ready  # noqa: E402
from test_service_api import BAD, assert_error_doc, body, far_pair  # noqa: E402

import vpcro  # noqa: E402

CITY = vpcro.load_network("helsinki")


@pytest.fixture(scope="module")
def server():
    with serving("--workers", "2") as s:
        yield s


def test_route_over_http_equals_the_library(server):
    status, doc = server.call("POST", "/v1/route", body())
    assert status == 200, doc
    o, d = far_pair(CITY)
    expected = vpcro.compare(CITY, o, d, "PHEV20", soc=0.4)
    for name, route in expected.routes.items():
        assert doc["routes"][name]["properties"]["cost_usd"] == route.cost_usd
        assert doc["routes"][name]["properties"]["nodes"] == route.nodes


def _http_args(kwargs: dict) -> dict:
    if "json" in kwargs:
        return {"raw": json.dumps(kwargs["json"]).encode()}
    return {"raw": kwargs["content"], "headers": kwargs.get("headers", {"Content-Type": None})}


@pytest.mark.parametrize("case", BAD)
def test_every_bad_request_class_over_http(server, case):
    kwargs, status, code = BAD[case]
    got, doc = server.call("POST", "/v1/route", **_http_args(kwargs))
    assert_error_doc(got, doc, status, code)


def test_batch_limits_over_http(server):
    got, doc = server.call("POST", "/v1/batch", {"items": [body()] * 101})
    assert_error_doc(got, doc, 422, "invalid_request")
    got, doc = server.call("POST", "/v1/batch", {"items": [body(), body(vehicle="x")]})
    assert got == 200 and [r["ok"] for r in doc["results"]] == [True, False]


def test_the_default_address_is_loopback_only(server):
    port = int(server.url.rsplit(":", 1)[1])
    table = Path("/proc/net/tcp")
    if not table.exists():
        pytest.skip("no /proc/net/tcp on this system")
    listening = [line.split()[1] for line in table.read_text().splitlines()[1:]
                 if line.split()[3] == "0A"]  # state LISTEN
    mine = [addr for addr in listening if int(addr.split(":")[1], 16) == port]
    assert mine and set(mine) == {"0100007F:%04X" % port}  # 127.0.0.1 (one socket a worker)


def test_api_key_over_http():
    with serving(env={"VPCRO_API_KEY": "k-123"}) as s:
        got, doc = s.call("GET", "/v1/vehicles")
        assert_error_doc(got, doc, 401, "unauthorized")
        assert s.call("GET", "/v1/vehicles", headers={"X-API-Key": "k-124"})[0] == 401
        assert s.call("GET", "/v1/vehicles", headers={"X-API-Key": "k-123"})[0] == 200
        assert s.call("GET", "/healthz")[0] == 200


def _serve(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "vpcro", "serve", *args], capture_output=True,
                          text=True, timeout=60)


def test_serve_refuses_a_bad_network_in_one_line(tmp_path):
    bad = tmp_path / "bad.geojson"
    bad.write_text("{ not json")
    proc = _serve(str(bad), "--port", str(free_port()))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "bad.geojson" in proc.stderr and "not valid JSON" in proc.stderr


def test_serve_refuses_a_port_in_use():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        proc = _serve("--port", str(taken.getsockname()[1]))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "address already in use" in proc.stderr


def test_serve_typo_in_an_option():
    proc = _serve("--wrokers", "2")
    assert proc.returncode == 2 and "--wrokers" in proc.stderr and "Traceback" not in proc.stderr


def test_fuzzed_over_http(server):
    """The same fuzzing as test_service_fuzz, fewer examples, through uvicorn's HTTP parser."""
    schemathesis = pytest.importorskip("schemathesis")
    from hypothesis import HealthCheck, given, settings
    from schemathesis import GenerationMode
    from schemathesis.specs.openapi.checks import positive_data_acceptance

    schema = schemathesis.openapi.from_url(server.url + "/openapi.json")
    calls = 0
    for result in schema.get_all_operations():
        operation = result.ok()
        # A GET with no parameters has no invalid form to send.
        modes = ([GenerationMode.POSITIVE, GenerationMode.NEGATIVE]
                 if operation.method.upper() == "POST" else [GenerationMode.POSITIVE])
        for mode in modes:
            @settings(max_examples=8, deadline=None, derandomize=True, database=None,
                      suppress_health_check=list(HealthCheck))
            @given(case=operation.as_strategy(generation_mode=mode))
            def check(case):
                nonlocal calls
                response = case.call(base_url=server.url)
                calls += 1
                case.validate_response(response, excluded_checks=[positive_data_acceptance])
                assert response.status_code < 500

            check()
    assert calls >= 30


def _workers_of(pid: int) -> list[int]:
    children = Path(f"/proc/{pid}/task/{pid}/children")
    if not children.exists():
        pytest.skip("no /proc children list on this system")
    # Forked from the server (its command line), or spawned: not multiprocessing's helper.
    workers = []
    for c in children.read_text().split():
        try:
            if "resource_tracker" not in Path(f"/proc/{c}/cmdline").read_text():
                workers.append(int(c))
        except OSError:  # it ended meanwhile
            continue
    return workers


def _until(what: str, check, proc: subprocess.Popen, timeout_s: float = 120.0):
    """Poll ``check()`` until it returns something true (returned), the server exits, or
    ``timeout_s`` pass (generous: the machine may be loaded)."""
    import time

    deadline = time.monotonic() + timeout_s
    while True:
        got = check()
        if got:
            return got
        assert proc.poll() is None, f"the server exited waiting for {what}"
        assert time.monotonic() < deadline, f"no {what} within {timeout_s:g} s"
        time.sleep(0.01)


def test_a_worker_that_dies_young_is_started_again_and_the_server_serves_on():
    import os
    import signal

    with serving("--workers", "2", ready=False) as s:
        # The app is loaded when it says so; its workers are forked right after.
        line = s.process.stderr.readline()
        assert line.startswith("vpcro: serving"), line
        first = _until("worker", lambda: _workers_of(s.process.pid), s.process)[0]
        os.kill(first, signal.SIGKILL)  # as it starts, whatever the machine's load

        def replaced() -> bool:
            now = _workers_of(s.process.pid)
            return len(now) == 2 and first not in now

        _until("worker in its place", replaced, s.process)
        wait_ready(s)
        for _ in range(20):  # every answer comes from a live worker
            assert s.call("GET", "/healthz")[0] == 200
        assert s.process.poll() is None
        s.process.terminate()
        assert s.process.wait(timeout=60) == 0
        err = s.process.stderr.read()
    assert "vpcro: a worker exited with code -9 as it started; starting another in 0.5 s" in err
    assert "Traceback" not in err and "error" not in err


def test_a_worker_that_cannot_start_stops_the_server_after_its_retries(monkeypatch, capfd):
    from vpcro.service import workers as service_workers

    monkeypatch.setattr(service_workers, "START_BACKOFF_S", 0.01)
    monkeypatch.setattr(service_workers, "MAX_START_RETRIES", 2)
    # However slowly a loaded machine starts an interpreter, each death counts as at the start.
    monkeypatch.setattr(service_workers, "_MIN_WORKER_LIFE_S", 600.0)
    with socket.socket() as taken:  # no SO_REUSEPORT: every worker's bind fails
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        options = service_workers.server_options(service_workers.ConnectionLimits(),
                                                 host="127.0.0.1",
                                                 port=taken.getsockname()[1])
        tries = service_workers.MAX_START_RETRIES + 1
        with pytest.raises(vpcro.VpcroError,
                           match=f"a worker exited with code 1 as it started, {tries} times"):
            service_workers.run_workers(1, options)
    err = capfd.readouterr().err
    assert err.count("as it started; starting another") == tries - 1, err
    assert "Traceback" not in err, err


def _smaps(pid: int, fields: tuple[str, ...]) -> int:
    with open(f"/proc/{pid}/smaps_rollup") as fh:
        return sum(int(line.split()[1]) * 1024 for line in fh if line.startswith(fields))


def test_forked_workers_share_the_app_and_hold_little_of_their_own(server):
    pid = server.process.pid
    if not Path(f"/proc/{pid}/smaps_rollup").exists():
        pytest.skip("reads /proc/PID/smaps_rollup (Linux)")
    for k in range(40):  # both workers answer some (the kernel spreads new connections)
        assert server.call("POST", "/v1/route", body(soc=0.2 + k / 100))[0] == 200
    app = _smaps(pid, ("Rss:",))
    own = [_smaps(w, ("Private_Clean:", "Private_Dirty:")) for w in _workers_of(pid)]
    assert len(own) == 2
    # A worker that loaded its own app would hold about as much as the server's process.
    assert max(own) < 0.25 * app, (own, app)


def _metric_mappings(pid: int) -> dict[str, int]:
    """The customized metric files a process maps, each with the bytes of its own copies of
    their pages (anonymous: written, or copied on write)."""
    found: dict[str, int] = {}
    name = None
    with open(f"/proc/{pid}/smaps") as fh:
        for line in fh:
            fields = line.split()
            if "-" in fields[0] and not fields[0].endswith(":"):
                name = fields[-1] if fields[-1].endswith(".metric") else None
                if name:
                    found.setdefault(name, 0)
            elif name and fields[0] == "Anonymous:":
                found[name] += int(fields[1]) * 1024
    return found


def test_forked_workers_map_the_same_customized_metric_files():
    if not Path("/proc/self/smaps").exists():
        pytest.skip("reads /proc/PID/smaps (Linux)")
    porto = vpcro.load_network("porto")
    with serving("porto", "--workers", "2") as s:
        ids = porto.node_ids
        for k in range(20):  # both workers answer some
            doc = {"origin": ids[k * 97], "destination": ids[-1 - k * 89], "vehicle": "PHEV20"}
            assert s.call("POST", "/v1/route", doc)[0] == 200
        workers = _workers_of(s.process.pid)
        mapped = [_metric_mappings(w) for w in workers]
        assert len(mapped) == 2 and mapped[0] and set(mapped[0]) == set(mapped[1])
        folder = {Path(p).parent for p in mapped[0]}
        assert len(folder) == 1
        folder = folder.pop()
        assert folder.name.startswith(f"vpcro-metrics-{s.process.pid}-")
        # Every metric of the library: distance, time, and the vehicles' gallons and kWh.
        assert len(mapped[0]) == 2 + len({k for v in vpcro.load_vehicles().values()
                                          for k in _cost_keys(v)})
        # Their pages are the files' (the page cache's), none a copy of the worker's own.
        assert all(own == 0 for m in mapped for own in m.values())
    assert not folder.exists()  # removed with the server


def _cost_keys(vehicle) -> tuple:
    from vpcro.core import point

    return point._metric_keys("cost", vehicle)
