"""POST /v1/calibrate: a phone sends its driving log, gets the vehicle's own factors, and routes
with them."""

from __future__ import annotations

import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip("fastapi")
from fastapi.testclient import TestClient  # noqa: E402
from test_obd_hostile import logs  # noqa: E402
from test_service_api import assert_error, body, far_pair  # noqa: E402

import vpcro  # noqa: E402
from vpcro.core.traffic import CLASSES  # noqa: E402
from vpcro.obd.modelled import Block, log_text  # noqa: E402
from vpcro.service import ServiceConfig, create_app  # noqa: E402
from vpcro.service.schemas import MAX_LOG_CHARS  # noqa: E402

CITY = vpcro.load_network("helsinki")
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


# --- hostile logs: 422s, quickly, never a 500 -----------------------------------------------

HEADER = "time_s,speed_kph,fuel_rate_lph\n"


@pytest.mark.parametrize("log, where", [
    # A 90-byte log with a speed of 1e11 km/h once made the server allocate 2.3 GB for 8.5 s.
    (HEADER + "0,1e11,1\n1,1e11,1\n2,1e11,1\n3,1e11,1\n4,0,1\n", "column speed_kph"),
    (HEADER + "0,1e12,1\n1,1e12,1\n", "column speed_kph"),
    (HEADER + "0,1e300,1\n1,1e300,1\n", "column speed_kph"),
    (HEADER + "0,1.8e308,1\n1,10,1\n", "column speed_kph"),
    (HEADER + "0,10,1e308\n1,10,1\n", "column fuel_rate_lph"),
    (HEADER + "1e300,10,1\n2e300,10,1\n", "column time_s"),
    (HEADER + "0,10,-inf\n1,10,1\n", "column fuel_rate_lph"),
    ("time_s,speed_kph,maf_gps\n0,10,1e9\n1,10,1\n", "column maf_gps"),
    ("time_s,speed_kph,battery_power_kw\n0,10,-1e9\n1,10,1\n", "column battery_power_kw"),
    ("time_s,speed_kph,battery_voltage_v,battery_current_a\n0,10,1e300,1e300\n1,10,1,1\n",
     "column battery_voltage_v"),
    ("time_s,speed_kph,battery_voltage_v,battery_current_a\n0,10,2000,-10000\n1,10,1,1\n",
     "battery_voltage_v * battery_current_a"),
    (HEADER + "0," + "9" * 5000 + ",1\n1,1,1\n", "column speed_kph"),
    (HEADER + "0,1," + "0," * 40_000 + "\n", "cells, but the header has 3 columns"),
])
def test_hostile_logs_are_quick_422s_naming_the_row_and_column(client, log, where):
    start = time.perf_counter()
    resp = client.post("/v1/calibrate", json={"log": log, "base": "CV"})
    took = time.perf_counter() - start
    detail = assert_error(resp, 422, "invalid_log")
    assert detail.startswith("log: data row 1 (line 2)") and where in detail, detail
    # The values once cost seconds and gigabytes; a bound loose enough for a loaded machine.
    assert took < 2.0, f"{took:.2f} s"


def test_a_log_with_no_line_breaks_is_a_422():
    # Within the server's body limit; the reader refuses its one line without holding it twice.
    small = TestClient(create_app(ServiceConfig(max_body_bytes=1 << 20)))
    detail = assert_error(small.post("/v1/calibrate", json={"log": HEADER + "0" * 500_000,
                                                             "base": "CV"}),
                          422, "invalid_log")
    assert "longer than" in detail


def test_an_implausible_class_keeps_the_base_and_the_answer_routes(client, library):
    # The highway part on almost no fuel would measure 1.4e11 mi/gal; it keeps the CV's figure,
    # so the answer routes (the /v1/route limit on a factor is far below such figures).
    text, _ = log_text([Block(1, 25.0, "fuel", 30.0), Block(2, 25.0, "fuel", 12.0)], FUEL)
    lines = text.splitlines()
    t_end = float(lines[-1].split(",")[0])
    highway = "".join(f"{t_end + 1 + t},90,1e-9\n" for t in range(600))
    doc = client.post("/v1/calibrate", json={"log": text + highway, "base": "CV"}).json()
    low = doc["calibration"]["factors"][0]
    assert low["kept_from_base"] and "the measured" in low["reason"], low
    assert doc["vehicle"]["mi_per_gal"]["low"] == library["CV"].mi_per_gal[0]
    routed = client.post("/v1/route", json=body(vehicle=doc["vehicle"]))
    assert routed.status_code == 200, routed.text


#: Logs from anything: hostile cells and steps, and in-range runs long enough to measure.
SERVICE_LOGS = logs(hostile=True)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(SERVICE_LOGS, st.sampled_from(["CV", "HEV", "PHEV40", "BEV100"]))
def test_any_log_is_an_answer_that_routes_or_a_422_never_a_500(client, log, base):
    header, text = log
    resp = client.post("/v1/calibrate", json={"log": text, "base": base})
    assert resp.status_code in (200, 422), resp.text
    if resp.status_code == 422:
        assert_error(resp, 422)
        return
    vehicle = resp.json()["vehicle"]
    routed = client.post("/v1/route", json=body(vehicle=vehicle, soc=0.9))
    assert routed.status_code == 200, (vehicle, routed.text)


# --- what the web map's "my vehicle" relies on ------------------------------------------------

def test_the_log_name_is_in_the_errors_and_the_vehicle(client, drive):
    detail = assert_error(client.post("/v1/calibrate", json={
        "log": "time_s,speed_kph,fuel_rate_lph\n0,10,1\n1,x,1\n", "base": "CV",
        "log_name": "Monday drive.csv"}), 422, "invalid_log")
    assert detail.startswith("Monday drive.csv: data row 2") and "column speed_kph" in detail
    doc = client.post("/v1/calibrate", json={"log": drive, "base": "CV",
                                             "log_name": "Monday drive.csv"}).json()
    assert doc["vehicle"]["description"] == "CV calibrated from OBD-II log Monday drive.csv"
    assert "Monday drive.csv" in doc["toml"]
    # A name that would break the vehicle file's comments (a line break) is refused.
    assert_error(client.post("/v1/calibrate", json={"log": drive, "base": "CV",
                                                    "log_name": "a\nb.csv"}), 422,
                 "invalid_request")


def test_a_calibrated_vehicle_is_always_one_that_routes(client, drive):
    # A base whose name leaves no room for the default "-obd": refused with a way out, never a
    # vehicle that POST /v1/route would then refuse.
    long_base = {"name": "B" * 100, "base": "CV"}
    detail = assert_error(client.post("/v1/calibrate", json={"log": drive, "base": long_base}),
                          422, "invalid_vehicle")
    assert "name" in detail and "shorter name" in detail
    doc = client.post("/v1/calibrate", json={"log": drive, "base": long_base,
                                             "name": "MINE"}).json()
    routed = client.post("/v1/route", json=body(vehicle=doc["vehicle"]))
    assert routed.status_code == 200, routed.text
    # Calibrating an already calibrated vehicle (sent inline, as the page does) routes too.
    again = client.post("/v1/calibrate", json={"log": drive, "base": doc["vehicle"],
                                               "name": "MINE"}).json()
    assert again["calibration"]["base"] == "MINE"
    assert client.post("/v1/route", json=body(vehicle=again["vehicle"])).status_code == 200


def test_the_page_is_told_the_log_limits():
    small = TestClient(create_app(ServiceConfig(max_body_bytes=64 << 10)))
    doc = small.get("/config.json").json()
    assert doc["max_body_bytes"] == 64 << 10 and doc["max_log_chars"] == MAX_LOG_CHARS
