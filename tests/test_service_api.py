"""The routing service's API, in process: answers equal the library's, and every bad request
is a 4xx with a one-line JSON error."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

pytest.importorskip("fastapi")
orjson = pytest.importorskip("orjson")
from fastapi.testclient import TestClient  # noqa: E402

import vpcro  # noqa: E402
from vpcro._geo import geod  # noqa: E402
from vpcro.service import ServiceConfig, create_app  # noqa: E402
from vpcro.service.engine import RoutingEngine  # noqa: E402
from vpcro.service.schemas import (  # noqa: E402
    MAX_BATCH_ITEMS,
    BatchResponse,
    RouteRequest,
    RouteResponse,
)

CITY = vpcro.load_network("helsinki")


@pytest.fixture(scope="module")
def client() -> TestClient:
    return TestClient(create_app(ServiceConfig()))


def far_pair(net: vpcro.Network) -> tuple:
    """Two nodes far apart, so the strategies have room to differ."""
    i, j = int(np.argmin(net.lon + net.lat)), int(np.argmax(net.lon + net.lat))
    return net.node_ids[i], net.node_ids[j]


def body(**fields) -> dict:
    o, d = far_pair(CITY)
    return {"origin": o, "destination": d, "vehicle": "PHEV20", "soc": 0.4, **fields}


def assert_error(resp, status: int, code: str | None = None) -> str:
    return assert_error_doc(resp.status_code, resp.json(), status, code)


def assert_error_doc(got: int, doc, status: int, code: str | None = None) -> str:
    """The answer is ``status`` with the one-line JSON error (of ``code``, when given)."""
    assert got == status, doc
    assert set(doc) == {"error", "detail"}, doc
    assert isinstance(doc["detail"], str) and doc["detail"] and "\n" not in doc["detail"]
    if code is not None:
        assert doc["error"] == code, doc
    return doc["detail"]


# --- answers ------------------------------------------------------------------------------------

@pytest.mark.parametrize("vehicle,soc", [("CV", 0.9), ("HEV", 0.9), ("PHEV20", 0.4),
                                         ("PHEV60", 0.9), ("BEV100", 0.9)])
def test_route_equals_the_library(client, vehicle, soc):
    resp = client.post("/v1/route", json=body(vehicle=vehicle, soc=soc))
    assert resp.status_code == 200, resp.text
    doc = RouteResponse.model_validate(resp.json()).model_dump()
    o, d = far_pair(CITY)
    expected = vpcro.compare(CITY, o, d, vehicle, soc=soc)
    assert list(doc["routes"]) == ["distance", "time", "cost"]
    for name, route in expected.routes.items():
        got = doc["routes"][name]["properties"]
        for key in ("distance_mi", "time_h", "cost_usd", "electricity_kwh", "gasoline_gal",
                    "feasible", "switch_to_gasoline_mi", "nodes"):
            assert got[key] == getattr(route, key), (name, key)
        assert got["distance_by_traffic_mi"] == route.distance_by_traffic_mi
        assert doc["routes"][name]["geometry"]["coordinates"] == route.geometry()
    for name, saving in expected.savings().items():
        assert doc["savings"][name]["saving_usd"] == pytest.approx(saving["saving_usd"])
    assert doc["origin"] == {"node": o, "lon": CITY.lon[CITY.node_index(o)],
                             "lat": CITY.lat[CITY.node_index(o)], "snapped_m": None}
    assert "OpenStreetMap" in doc["attribution"]


def test_requests_answered_by_prepared_point_queries_are_known_to_be_quick(library):
    net = vpcro.load_network("porto")
    engine = RoutingEngine(net, library)
    o, d = far_pair(net)
    cv = RouteRequest(origin=o, destination=d, vehicle="CV")
    assert not engine.answers_quickly(cv)  # no hierarchy: trees answer
    tolls = vpcro.Prices(toll_rate_usd_per_mi=net.toll_rate[0])  # Porto's own, the service's
    vpcro.prepare(net, vehicles=[library["CV"], library["PHEV20"]], prices=tolls)
    assert engine.answers_quickly(cv)
    assert engine.answers_quickly(RouteRequest(origin=o, destination=d, vehicle="PHEV20",
                                               objectives=["distance", "time"]))
    # A plug-in hybrid's least cost with tolls is searched by labels; without, it is quick.
    assert not engine.answers_quickly(RouteRequest(origin=o, destination=d, vehicle="PHEV20"))
    assert engine.answers_quickly(RouteRequest(origin=o, destination=d, vehicle="PHEV20",
                                               prices={"toll_rate_usd_per_mi": 0}))
    for slow in ("BEV100", {"base": "CV", "name": "mine"}):
        assert not engine.answers_quickly(RouteRequest(origin=o, destination=d, vehicle=slow))
    doc = json.loads(orjson.dumps(engine.route(cv)))
    for name, route in vpcro.compare(net, o, d, "CV", prices=tolls).routes.items():
        assert doc["routes"][name]["properties"]["cost_usd"] == route.cost_usd
        assert doc["routes"][name]["geometry"]["coordinates"] == route.geometry()


def test_a_position_snaps_to_the_nearest_node(client):
    rng = np.random.default_rng(7)
    for _ in range(20):
        lon = float(rng.uniform(CITY.lon.min(), CITY.lon.max()))
        lat = float(rng.uniform(CITY.lat.min(), CITY.lat.max()))
        resp = client.post("/v1/route", json=body(origin=[lon, lat], objectives=["distance"]))
        assert resp.status_code == 200, resp.text
        snap = resp.json()["origin"]
        _, _, every = geod().inv(np.full(CITY.n_nodes, lon), np.full(CITY.n_nodes, lat),
                                 CITY.lon, CITY.lat)
        assert snap["snapped_m"] == pytest.approx(every.min(), rel=1e-6)
        assert snap["snapped_m"] == pytest.approx(every[CITY.node_index(snap["node"])], rel=1e-9)


def test_inline_vehicle_with_measured_factors(client, library):
    measured = {"low": 6.5, "average": 7.0, "heavy": 5.0}
    resp = client.post("/v1/route", json=body(
        vehicle={"name": "mine", "base": "PHEV20", "mi_per_kwh": measured}))
    assert resp.status_code == 200, resp.text
    doc = resp.json()
    assert doc["vehicle"]["name"] == "mine" and doc["vehicle"]["mi_per_kwh"] == measured
    mine = library.merged({"mine": {"base": "PHEV20", "mi_per_kwh": measured}}, where="t")["mine"]
    o, d = far_pair(CITY)
    expected = vpcro.compare(CITY, o, d, mine, soc=0.4)
    assert doc["routes"]["cost"]["properties"]["cost_usd"] == expected.routes["cost"].cost_usd


def test_a_full_inline_vehicle_needs_no_base(client):
    spec = {"kind": "conventional", "mi_per_gal": {"low": 40, "average": 25, "heavy": 12}}
    resp = client.post("/v1/route", json=body(vehicle=spec, objectives=["cost"]))
    assert resp.status_code == 200, resp.text
    props = resp.json()["routes"]["cost"]["properties"]
    assert props["vehicle"] == "custom" and props["electricity_kwh"] == 0


def test_objectives_and_prices(client):
    one = client.post("/v1/route", json=body(vehicle="CV", objectives=["cost"])).json()
    assert list(one["routes"]) == ["cost"] and one["savings"] == {}
    dear = client.post("/v1/route", json=body(
        vehicle="CV", objectives=["cost"],
        prices={"electricity_usd_per_kwh": 0.3, "gasoline_usd_per_gal": 5.5})).json()
    assert dear["routes"]["cost"]["properties"]["cost_usd"] == pytest.approx(
        2 * one["routes"]["cost"]["properties"]["cost_usd"])
    assert dear["prices"] == {"electricity_usd_per_kwh": 0.3, "gasoline_usd_per_gal": 5.5,
                              "toll_rate_usd_per_mi": 0.0}


def test_batch_answers_each_item_in_order(client):
    items = [body(vehicle="CV"), body(vehicle="nope"), body(origin=-1), body(vehicle="BEV100")]
    resp = client.post("/v1/batch", json={"items": items})
    assert resp.status_code == 200, resp.text
    results = BatchResponse.model_validate(resp.json()).results
    assert [r.ok for r in results] == [True, False, False, True]
    assert results[1].error.error == "unknown_vehicle" and results[1].status == 422
    assert results[2].error.error == "unknown_node"
    single = client.post("/v1/route", json=items[3]).json()
    assert results[3].result.model_dump(mode="json")["routes"] == single["routes"]


def test_a_battery_electric_trip_beyond_its_charge_is_answered_with_its_routes(client):
    # Every route is answered, each marked not feasible and saying why, as the CLI does.
    resp = client.post("/v1/route", json=body(vehicle={"base": "BEV100", "battery_kwh": 0.01}))
    assert resp.status_code == 200, resp.text
    doc = RouteResponse.model_validate(resp.json()).model_dump()
    assert list(doc["routes"]) == ["distance", "time", "cost"]
    for feature in doc["routes"].values():
        props = feature["properties"]
        assert props["feasible"] is False
        assert "not feasible without charging" in props["message"]
        assert props["electricity_kwh"] > props["usable_kwh"]
    one = client.post("/v1/route", json=body(vehicle={"base": "BEV100", "battery_kwh": 0.01},
                                             objectives=["distance"])).json()
    assert list(one["routes"]) == ["distance"]
    assert one["routes"]["distance"]["properties"]["feasible"] is False


def test_batch_items_fail_as_single_requests_do(client):
    # One batch loop, one error shape: each failed item carries what POST /v1/route answers.
    items = [body(origin=[0.0, 0.0]), body(vehicle={"kind": "battery electric"}),
             body(destination="somewhere"), body(vehicle={"base": "BEV100", "battery_kwh": 0.01})]
    results = client.post("/v1/batch", json={"items": items}).json()["results"]
    for item, result in zip(items[:3], results):
        single = client.post("/v1/route", json=item)
        assert result == {"ok": False, "status": single.status_code, "error": single.json()}
    assert [r["error"]["error"] for r in results[:3]] == ["too_far", "invalid_vehicle",
                                                          "unknown_node"]
    assert results[3]["ok"] and not results[3]["result"]["routes"]["cost"]["properties"][
        "feasible"]


@pytest.mark.parametrize("bad", [{"origin": "9" * 200_000}, {"vehicle": "x" * 200_000},
                                 {"soc": "high"}, {"color": "red"}, "not an object"])
def test_an_item_the_schema_refuses_is_its_own_422_and_the_others_are_answered(client, bad):
    """One 200 kB field in item 50 refused the whole batch; now that item has the 422 that
    POST /v1/route answers for it, and the other items their results."""
    wrong = {**body(), **bad} if isinstance(bad, dict) else bad
    items = [body()] * 50 + [wrong] + [body()] * 49
    resp = client.post("/v1/batch", json={"items": items})
    assert resp.status_code == 200, resp.text
    results = resp.json()["results"]
    assert len(results) == 100 and all(r["ok"] for k, r in enumerate(results) if k != 50)
    single = client.post("/v1/route", json=wrong)
    assert single.status_code == 422
    if isinstance(bad, dict):
        assert results[50] == {"ok": False, "status": 422, "error": single.json()}
    detail = assert_error_doc(422, results[50]["error"], 422, "invalid_request")
    assert detail.split(":")[0] == single.json()["detail"].split(":")[0]


def test_a_position_with_its_numbers_swapped_is_refused_with_a_hint(client):
    o, _ = far_pair(CITY)
    i = CITY.node_index(o)
    lon, lat = float(CITY.lon[i]), float(CITY.lat[i])
    detail = assert_error(client.post("/v1/route", json=body(origin=[lat, lon])), 422, "too_far")
    assert detail.startswith("origin:") and f"did you mean [{lon!r}, {lat!r}]" in detail
    assert "swapped" in detail
    assert "swapped" not in assert_error(
        client.post("/v1/route", json=body(origin=[0.0, 0.0])), 422, "too_far")


def test_vehicles_network_and_health(client, library):
    vehicles = client.get("/v1/vehicles").json()["vehicles"]
    assert [v["name"] for v in vehicles] == list(library)
    net = client.get("/v1/network")
    assert net.headers["content-type"].startswith("application/geo+json")
    doc = net.json()
    assert len(doc["features"]) == CITY.n_segments
    assert {f["properties"]["traffic"] for f in doc["features"]} <= set(vpcro.CLASSES)
    assert "OpenStreetMap" in doc["metadata"]["attribution"]
    assert "SIMULATED" in doc["metadata"]["traffic"] and doc["metadata"]["licence"]
    health = client.get("/healthz").json()
    assert health["status"] == "ok" and health["segments"] == CITY.n_segments


def test_openapi_and_docs_are_served_offline(client):
    spec = client.get("/openapi.json").json()
    assert {"/v1/route", "/v1/batch", "/v1/vehicles", "/v1/network", "/healthz"} <= set(
        spec["paths"])
    page = client.get("/docs").text
    assert "/static/vendor/swagger-ui/swagger-ui-bundle.js" in page
    linked = re.findall(r'(?:src|href)=["\']([^"\']+)', page) + re.findall(r"url: ?'([^']+)'", page)
    assert linked and all(u.startswith("/") for u in linked), linked
    assert client.get("/static/vendor/swagger-ui/swagger-ui-bundle.js").status_code == 200
    assert client.get("/static/vendor/leaflet/leaflet.js").status_code == 200


def test_the_page_forbids_other_origins(client):
    resp = client.get("/")
    assert resp.status_code == 200 and "text/html" in resp.headers["content-type"]
    assert "default-src 'self'" in resp.headers["content-security-policy"]


# --- bad requests -------------------------------------------------------------------------------

def too_many_items() -> dict:
    return {"items": [body()] * (MAX_BATCH_ITEMS + 1)}


BAD = {
    "bad JSON": (dict(content=b'{"origin": 1,', headers={"content-type": "application/json"}),
                 400, "invalid_json"),
    "nested too deeply": (dict(content=b'{"origin": ' + b"[" * 100000 + b"]" * 100000 + b"}",
                               headers={"content-type": "application/json"}),
                          400, "invalid_json"),
    "a number of 5000 digits": (dict(content=b'{"origin": ' + b"1" * 5000 + b"}",
                                     headers={"content-type": "application/json"}),
                                400, "invalid_json"),
    "not UTF-8": (dict(content=b'{"origin": "\xff\xfe", "destination": 1, "vehicle": "CV"}',
                       headers={"content-type": "application/json"}), 400, "invalid_json"),
    "not an object": (dict(json=[1, 2]), 422, "invalid_request"),
    "not declared JSON": (dict(content=json.dumps(body()).encode(),
                               headers={"content-type": "application/x-www-form-urlencoded"}),
                          415, "unsupported_media_type"),
    "no content type": (dict(content=json.dumps(body()).encode()), 415,
                        "unsupported_media_type"),
    "empty body": (dict(content=b"", headers={"content-type": "application/json"}), 422, None),
    "soc is text": (dict(json=body(soc="high")), 422, "invalid_request"),
    "soc above 1": (dict(json=body(soc=1.5)), 422, "invalid_request"),
    "soc below 0": (dict(json=body(soc=-0.1)), 422, "invalid_request"),
    "soc NaN": (dict(content=json.dumps(body(soc=math.nan)).encode(),
                     headers={"content-type": "application/json"}), 422, "invalid_request"),
    "missing vehicle": (dict(json={k: v for k, v in body().items() if k != "vehicle"}), 422,
                        "invalid_request"),
    "unknown field": (dict(json=body(network="/etc/passwd")), 422, "invalid_request"),
    "unknown vehicle": (dict(json=body(vehicle="PHEV2")), 422, "unknown_vehicle"),
    "a path as vehicle": (dict(json=body(vehicle="/etc/passwd")), 422, "unknown_vehicle"),
    "inline vehicle, bad kind": (dict(json=body(vehicle={"kind": "steam"})), 422,
                                 "invalid_request"),
    "inline vehicle, negative factor": (
        dict(json=body(vehicle={"base": "CV", "mi_per_gal": {"low": 1, "average": 2,
                                                             "heavy": -3}})),
        422, "invalid_request"),
    "inline vehicle, missing battery": (dict(json=body(vehicle={"kind": "battery electric"})),
                                        422, "invalid_vehicle"),
    "inline vehicle, unknown base": (dict(json=body(vehicle={"base": "XX"})), 422,
                                     "invalid_vehicle"),
    "unknown node": (dict(json=body(origin=123)), 422, "unknown_node"),
    "unknown node as text": (dict(json=body(destination="somewhere")), 422, "unknown_node"),
    "lon out of range": (dict(json=body(origin=[200.0, 60.0])), 422, "invalid_request"),
    "point far away": (dict(json=body(origin=[0.0, 0.0])), 422, "too_far"),
    "unknown objective": (dict(json=body(objectives=["scenic"])), 422, "invalid_request"),
    "no objectives": (dict(json=body(objectives=[])), 422, "invalid_request"),
    "zero price": (dict(json=body(prices={"gasoline_usd_per_gal": 0})), 422, "invalid_request"),
    "oversized body": (dict(content=b"[" + b"0," * (1 << 20) + b"0]",
                            headers={"content-type": "application/json"}), 413,
                       "payload_too_large"),
}


@pytest.mark.parametrize("case", BAD)
def test_bad_route_requests(client, case):
    kwargs, status, code = BAD[case]
    assert_error(client.post("/v1/route", **kwargs), status, code)


@pytest.mark.parametrize("raw, says", [
    (b"[" * 100000 + b"]" * 100000, "nested too deeply"),
    (b'{"items": [' + b"7" * 4301 + b"]}", "a number of more than 4300 digits"),
    (b'{"log": "\xc3\x28"}', "not UTF-8 (byte 0xc3 at position 9)"),
])
@pytest.mark.parametrize("path", ["/v1/route", "/v1/batch", "/v1/calibrate"])
def test_json_that_python_cannot_read_is_invalid_json_on_every_endpoint(client, path, raw,
                                                                        says):
    """Malformed beyond a syntax error: FastAPI's generic 400 ``bad_request`` before."""
    detail = assert_error(client.post(path, content=raw,
                                      headers={"content-type": "application/json"}),
                          400, "invalid_json")
    assert detail == f"request body is not valid JSON: {says}"


def test_too_many_batch_items(client):
    detail = assert_error(client.post("/v1/batch", json=too_many_items()), 422,
                          "invalid_request")
    assert str(MAX_BATCH_ITEMS) in detail


def test_error_details_name_the_field(client):
    assert client.post("/v1/route", json=body(soc=2)).json()["detail"].startswith("soc:")
    assert client.post("/v1/route", json=body(
        vehicle={"kind": "steam"})).json()["detail"].startswith("vehicle.kind:")
    assert client.post("/v1/route", json=body(
        origin=[200.0, 1.0])).json()["detail"].startswith("origin.0:")
    detail = client.post("/v1/route", json=body(vehicle="phev2")).json()["detail"]
    assert "did you mean 'PHEV20'" in detail


def test_unreachable_pair(tmp_path):
    doc = {"type": "FeatureCollection", "features": [
        *({"type": "Feature", "geometry": {"type": "Point", "coordinates": [24.9 + i / 100, 60.1]},
           "properties": {"id": i}} for i in range(4)),
        {"type": "Feature", "geometry": {"type": "LineString",
                                         "coordinates": [[24.9, 60.1], [24.91, 60.1]]},
         "properties": {"from": 0, "to": 1, "traffic": "low"}},
        {"type": "Feature", "geometry": {"type": "LineString",
                                         "coordinates": [[24.92, 60.1], [24.93, 60.1]]},
         "properties": {"from": 2, "to": 3, "traffic": "low"}}]}
    path = tmp_path / "two-parts.geojson"
    path.write_text(json.dumps(doc))
    client = TestClient(create_app(ServiceConfig(network=str(path))))
    resp = client.post("/v1/route", json={"origin": 0, "destination": 3, "vehicle": "CV"})
    assert "3" in assert_error(resp, 422, "no_route")
    assert client.post("/v1/route", json={"origin": 0, "destination": 1,
                                          "vehicle": "CV"}).status_code == 200


def test_chunked_body_over_the_limit_is_refused():
    client = TestClient(create_app(ServiceConfig(max_body_bytes=2048)))

    def chunks():
        for _ in range(10):
            yield b" " * 1024

    assert_error(client.post("/v1/route", content=chunks(),
                             headers={"content-type": "application/json"}), 413,
                 "payload_too_large")
    assert client.post("/v1/route", json=body()).status_code == 200


def test_unknown_paths_and_methods(client):
    assert_error(client.get("/v1/nothing"), 404, "not_found")
    assert_error(client.get("/v1/route"), 405, "method_not_allowed")
    assert_error(client.get("/static/../pyproject.toml"), 404)


# --- security -----------------------------------------------------------------------------------

def test_api_key_guards_every_v1_call(monkeypatch):
    import vpcro.service.guards as guards

    compared = []
    real = guards.hmac.compare_digest
    monkeypatch.setattr(guards.hmac, "compare_digest",
                        lambda a, b: compared.append((a, b)) or real(a, b))
    client = TestClient(create_app(ServiceConfig(api_key="s3cret")))
    for method, path, kwargs in [("post", "/v1/route", {"json": body()}),
                                 ("post", "/v1/batch", {"json": {"items": [body()]}}),
                                 ("get", "/v1/vehicles", {}), ("get", "/v1/network", {})]:
        call = getattr(client, method)
        assert_error(call(path, **kwargs), 401, "unauthorized")
        assert_error(call(path, headers={"X-API-Key": "s3cre"}, **kwargs), 401, "unauthorized")
        assert call(path, headers={"X-API-Key": "s3cret"}, **kwargs).status_code == 200
        assert call(path, headers={"Authorization": "Bearer s3cret"},
                    **kwargs).status_code == 200
    assert (b"s3cre", b"s3cret") in compared  # the comparison that takes constant time
    assert client.get("/healthz").status_code == 200
    assert client.get("/").status_code == 200
    assert client.get("/config.json").json()["api_key_required"] is True


def test_api_key_from_the_environment(monkeypatch):
    monkeypatch.setenv("VPCRO_API_KEY", "from-env")
    client = TestClient(create_app(ServiceConfig()))
    assert client.get("/v1/vehicles").status_code == 401
    assert client.get("/v1/vehicles", headers={"X-API-Key": "from-env"}).status_code == 200


def test_cors_is_off_unless_configured(client):
    origin = {"Origin": "http://elsewhere.example"}
    assert "access-control-allow-origin" not in client.get("/v1/vehicles",
                                                           headers=origin).headers
    pre = client.options("/v1/route", headers={**origin, "Access-Control-Request-Method": "POST"})
    assert "access-control-allow-origin" not in pre.headers
    open_to = TestClient(create_app(ServiceConfig(cors_origins=("http://map.example",))))
    allowed = open_to.get("/v1/vehicles", headers={"Origin": "http://map.example"})
    assert allowed.headers["access-control-allow-origin"] == "http://map.example"
    assert "access-control-allow-origin" not in open_to.get("/v1/vehicles",
                                                            headers=origin).headers


def test_cors_preflight_allows_the_documented_headers_and_refuses_in_json():
    client = TestClient(create_app(ServiceConfig(cors_origins=("http://map.example",),
                                                 api_key="k")))
    ours = {"Origin": "http://map.example", "Access-Control-Request-Method": "POST"}
    # Both ways of sending the key, and the JSON body's type, may cross origins.
    for headers in ("authorization", "x-api-key", "content-type",
                    "Authorization, Content-Type, X-API-Key"):
        pre = client.options("/v1/route",
                             headers={**ours, "Access-Control-Request-Headers": headers})
        assert pre.status_code == 200, pre.text
        assert pre.headers["access-control-allow-origin"] == "http://map.example"
        allowed = pre.headers["access-control-allow-headers"].lower().split(", ")
        assert {h.strip().lower() for h in headers.split(",")} <= set(allowed)
    call = client.get("/v1/vehicles", headers={"Origin": "http://map.example",
                                               "Authorization": "Bearer k"})
    assert call.status_code == 200
    assert call.headers["access-control-allow-origin"] == "http://map.example"
    refused = [
        ({**ours, "Origin": "http://elsewhere.example"}, "origin 'http://elsewhere.example'"),
        ({**ours, "Access-Control-Request-Method": "DELETE"}, "method 'DELETE'"),
        ({**ours, "Access-Control-Request-Headers": "content-type, x-other"},
         "header 'x-other'")]
    for headers, named in refused:
        pre = client.options("/v1/route", headers=headers)
        assert named in assert_error(pre, 403, "cors_refused")
        assert "access-control-allow-origin" not in pre.headers
    # With no --cors-origin, every preflight is refused the same way, saying how to allow one.
    closed = TestClient(create_app(ServiceConfig())).options("/v1/route", headers=ours)
    assert "--cors-origin" in assert_error(closed, 403, "cors_refused")


def test_tiles_are_allowed_only_from_the_configured_server():
    app = create_app(ServiceConfig(tiles_url="https://{s}.tiles.example/{z}/{x}/{y}.png",
                                   tiles_attribution="tiles: example"))
    client = TestClient(app)
    csp = client.get("/").headers["content-security-policy"]
    assert "img-src 'self' data: https://*.tiles.example;" in csp
    config = client.get("/config.json").json()
    assert config["tiles_url"].startswith("https://{s}.tiles.example")
    assert "img-src 'self' data:;" in TestClient(create_app(ServiceConfig())).get(
        "/").headers["content-security-policy"]


@pytest.mark.parametrize("key", [None, "k-123"])
def test_a_rehearsal_answers_routes_on_this_thread_before_workers_are_forked(key):
    import threading

    from vpcro.service.app import rehearse

    app = create_app(ServiceConfig(api_key=key))
    threads = threading.active_count()
    # /healthz and every route: answered, the API key sent where one is asked for.
    assert rehearse(app, routes=6) == 7
    # No lane's thread was started: forking the app stays safe.
    assert threading.active_count() == threads
