"""POST /v1/calibrate: a phone sends its driving log, gets the vehicle's own factors, and routes
with them."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("fastapi")
from fastapi.testclient import TestClient  # noqa: E402
from test_service_api import assert_error, body, far_pair  # noqa: E402

import vpcro  # noqa: E402
from vpcro.core.traffic import CLASSES  # noqa: E402
from vpcro.obd.modelled import Block, log_text  # noqa: E402
from vpcro.service import ServiceConfig, create_app  # noqa: E402

CITY = vpcro.load_network()
FUEL = ("time_s", "speed_kph", "fuel_rate_lph")
#: A car that does worse than the library CV in stop-and-go traffic and better on the highway.
TRUE_MPG = np.array([55.0, 30.0, 12.0])


@pytest.fixture(scope="module")
def client() -> TestClient:
    return TestClient(create_app(ServiceConfig()))


@pytest.fixture(scope="module")
def drive() -> str:
    text, _ = log_text([Block(c, 25.0, "fuel", float(TRUE_MPG[c])) for c in range(3)], FUEL)
    return text


def test_calibrate_then_route_with_the_result(client, drive):
    resp = client.post("/v1/calibrate", json={"log": drive, "base": "CV", "name": "MYCAR"})
    assert resp.status_code == 200, resp.text
    doc = resp.json()
    vehicle = doc["vehicle"]
    assert vehicle["name"] == "MYCAR" and vehicle["kind"] == "conventional"
    got = np.array([vehicle["mi_per_gal"][c] for c in CLASSES])
    np.testing.assert_allclose(got, TRUE_MPG, rtol=0.03)
    assert all(not f["kept_from_base"] for f in doc["calibration"]["factors"])
    assert "[vehicles.MYCAR]" in doc["toml"]

    # The answer's vehicle goes back as it is, inline, and routes as the library would.
    routed = client.post("/v1/route", json=body(vehicle=vehicle))
    assert routed.status_code == 200, routed.text
    mine = vpcro.VehicleLibrary({}).merged({"MYCAR": {k: v for k, v in vehicle.items()
                                                      if k != "name"}}, where="t")["MYCAR"]
    o, d = far_pair(CITY)
    want = vpcro.compare(CITY, o, d, mine, soc=0.4).routes["cost"].cost_usd
    assert routed.json()["routes"]["cost"]["properties"]["cost_usd"] == want


def test_every_library_vehicle_round_trips_inline(client):
    for vehicle in client.get("/v1/vehicles").json()["vehicles"]:
        by_name = client.post("/v1/route", json=body(vehicle=vehicle["name"], soc=0.9)).json()
        inline = client.post("/v1/route", json=body(vehicle=vehicle, soc=0.9)).json()
        assert inline["routes"] == by_name["routes"], vehicle["name"]


def test_a_short_class_keeps_the_base_factor(client, library):
    text, _ = log_text([Block(0, 25.0, "fuel", 55.0), Block(2, 0.5, "fuel", 12.0)], FUEL)
    doc = client.post("/v1/calibrate", json={"log": text, "base": "CV"}).json()
    kept = {f["traffic"]: f for f in doc["calibration"]["factors"]}
    assert kept["heavy"]["kept_from_base"] and kept["heavy"]["reason"]
    assert doc["vehicle"]["mi_per_gal"]["heavy"] == library["CV"].mi_per_gal[2]


@pytest.mark.parametrize("log,where", [
    ("time_s,speed_kph,fuel_rate_lph\n0,10,1\n1,x,1\n", "column speed_kph"),
    ("time_s,speed_kph,fuel_rate_lph\n5,10,1\n4,10,1\n", "time_s"),
    ("time_s,speed_kph\n0,10\n1,10\n", "fuel"),
    ("time_s,speed_kph,fuel_rate_lph\n0,-3,1\n1,10,1\n", "speed_kph"),
])
def test_bad_logs_are_422_naming_the_row_and_column(client, log, where):
    detail = assert_error(client.post("/v1/calibrate", json={"log": log, "base": "CV"}), 422,
                          "invalid_log")
    assert detail.startswith("log") and where in detail


def test_bad_calibrate_requests(client, drive):
    assert_error(client.post("/v1/calibrate", json={"log": drive, "base": "CX"}), 422,
                 "unknown_vehicle")
    assert_error(client.post("/v1/calibrate", json={"log": "", "base": "CV"}), 422,
                 "invalid_request")
    assert_error(client.post("/v1/calibrate", json={"log": drive, "base": "CV",
                                                    "name": "bad\nname"}), 422,
                 "invalid_request")
    small = TestClient(create_app(ServiceConfig(max_body_bytes=64 << 10)))
    assert_error(small.post("/v1/calibrate", json={"log": drive, "base": "CV"}), 413,
                 "payload_too_large")
