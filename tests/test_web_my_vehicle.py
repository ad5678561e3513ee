"""The web map's "my vehicle", end to end in a real (headless) Chromium against ``vpcro serve``:
a driver uploads an OBD-II log, the page calibrates the chosen vehicle to it and routes with
the result, across reloads, until the driver forgets it.

Skipped when Playwright or /usr/bin/chromium is missing, unless ``VPCRO_REQUIRE_BROWSER=1``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import vpcro
from vpcro.core.traffic import CLASSES
from vpcro.formats.geojson import shipped_network_path
from vpcro.obd.modelled import Block, log_text
from vpcro.service.schemas import MAX_LOG_CHARS

from browser import require_browser

require_browser("fastapi", "uvicorn")

# The map's server (``vpcro serve`` on the shipped network, its default 1 MiB body limit), the
# browser and its desktop and phone pages, as the map's own tests have them.
from test_web_e2e import (  # noqa: E402,F401
    PHONE,
    _wait_for,
    _wait_routed,
    api,
    browser,
    page,
    phone,
    server,
)

FUEL = ("time_s", "speed_kph", "fuel_rate_lph")
#: The modelled car's mi/gal per traffic class: unlike the library CV's 52.8, 32.1 and 16.4.
TRUE_MPG = (55.0, 30.0, 12.0)
MY_VEHICLE = "vpcro:my-vehicle"  # its value in the vehicle menu
SCREENSHOT = Path("/tmp/vpcro-web-my-vehicle.png")
PHONE_SCREENSHOT = Path("/tmp/vpcro-web-my-vehicle-phone.png")


@pytest.fixture(scope="module")
def drive() -> bytes:
    """A modelled drive of 4 miles in each traffic class: enough to measure all three."""
    text, _ = log_text([Block(c, 4.0, "fuel", TRUE_MPG[c]) for c in range(3)], FUEL)
    return text.encode()


@pytest.fixture(scope="module")
def trip() -> tuple[dict, dict]:
    """Two nodes of the shipped network far apart, as ``{lat, lon}``."""
    net = vpcro.load_network(shipped_network_path("helsinki"))
    i, j = int(np.argmin(net.lon + net.lat)), int(np.argmax(net.lon + net.lat))
    return ({"lat": float(net.lat[i]), "lon": float(net.lon[i])},
            {"lat": float(net.lat[j]), "lon": float(net.lon[j])})


def upload(page, name: str, data: bytes) -> None:
    """Open the control and pick ``data`` as the log file ``name``."""
    if not page.evaluate("document.getElementById('my-vehicle').open"):
        page.click("#my-vehicle-title")
    page.set_input_files("#obd-log", files=[{"name": name, "mimeType": "text/csv",
                                             "buffer": data}])


def wait_calibrated(page, name: str) -> None:
    _wait_for(page, """(name) => {
        const v = window.vpcro.vehicleRequest();
        return typeof v === 'object' && v.name === name
            && !document.getElementById('my-vehicle-saved').hidden; }""", name)


def route(page, trip) -> None:
    """Set A and B as a click on the map would (each click waits to be told from a double)."""
    fire = "([lat, lon]) => { window.vpcro.map.fire('click', {latlng: L.latLng(lat, lon)}); }"
    for end in trip:
        page.evaluate(fire, [end["lat"], end["lon"]])
        page.wait_for_timeout(350)


def mpg(vehicle: dict) -> np.ndarray:
    return np.array([vehicle["mi_per_gal"][c] for c in CLASSES])


def test_my_vehicle_is_calibrated_routed_with_kept_and_forgotten(page, api, drive, trip,
                                                                 tmp_path):
    assert page.input_value("#vehicle") == "CV"
    upload(page, "drive.csv", drive)
    wait_calibrated(page, "CV-obd")

    # Listed first, chosen, named with its base; the summary says where each factor comes from.
    first = page.locator("#vehicle option").first
    assert first.get_attribute("value") == MY_VEHICLE
    assert first.inner_text() == "My vehicle: CV-obd (from CV)"
    assert page.input_value("#vehicle") == MY_VEHICLE
    assert page.inner_text("#my-vehicle-title") == "My vehicle: CV-obd (from CV)"
    assert "calibrated from OBD-II log drive.csv" in page.inner_text("#vehicle-description")
    # What the service calibrates from the same log, shown factor by factor.
    status, want = api.call("POST", "/v1/calibrate", {"log": drive.decode(), "base": "CV",
                                                      "log_name": "drive.csv"})
    assert status == 200, want
    mine = page.evaluate("window.vpcro.vehicleRequest()")
    assert mine == want["vehicle"]
    items = page.locator("#my-vehicle-factors li")
    assert items.count() == 3
    for k, c in enumerate(CLASSES):
        item, factor = items.nth(k), want["calibration"]["factors"][k]
        assert item.get_attribute("data-traffic") == c == factor["traffic"]
        assert item.get_attribute("data-kept") == "false"
        assert float(item.get_attribute("data-value")) == factor["value"] == mine["mi_per_gal"][c]
        assert f"measured from {factor['miles']:.2f} mi in {factor['windows']} windows" in (
            item.inner_text())
    # The modelled car's own figures, not the library CV's.
    np.testing.assert_allclose(mpg(mine), TRUE_MPG, rtol=0.1)
    summary = page.inner_text("#my-vehicle-saved")
    assert "3 of 3 factors measured" in summary
    assert "null" not in summary and "undefined" not in summary and "NaN" not in summary
    assert "vpcro route --vehicle-file CV-obd.toml --vehicle CV-obd" in summary
    assert page.locator("#error").is_hidden()

    # Every route from now on is for the calibrated vehicle, sent in full.
    route(page, trip)
    answer = _wait_routed(page, "CV-obd", 0.9)
    np.testing.assert_allclose(mpg(answer["vehicle"]), mpg(mine), rtol=1e-12)
    status, direct = api.call("POST", "/v1/route", {
        "origin": answer["origin"]["node"], "destination": answer["destination"]["node"],
        "vehicle": mine, "soc": 0.9})
    assert status == 200, direct
    assert answer["routes"]["cost"]["properties"]["cost_usd"] == (
        direct["routes"]["cost"]["properties"]["cost_usd"])
    cell = page.locator('#results tr[data-objective="cost"] td[data-field="cost_usd"]')
    assert float(cell.get_attribute("data-value")) == direct["routes"]["cost"]["properties"][
        "cost_usd"]
    page.screenshot(path=str(SCREENSHOT), full_page=True)

    # The vehicle file downloads, and the command line reads it as the same vehicle.
    with page.expect_download() as info:
        page.click("#my-vehicle-download")
    download = info.value
    assert download.suggested_filename == "CV-obd.toml"
    saved = tmp_path / download.suggested_filename
    download.save_as(saved)
    from_file = vpcro.load_vehicles(saved)["CV-obd"]
    np.testing.assert_allclose(from_file.mi_per_gal, mpg(mine), rtol=1e-3)

    # A reload keeps it, chosen, and routes with it.
    page.reload()
    _wait_for(page, "() => document.body.dataset.state === 'ready'")
    page.evaluate("window.vpcro.ready")
    _wait_for(page, f"() => document.getElementById('vehicle').value === '{MY_VEHICLE}'")
    assert page.inner_text("#my-vehicle-title") == "My vehicle: CV-obd (from CV)"
    route(page, trip)
    again = _wait_routed(page, "CV-obd", 0.9)
    assert again["vehicle"] == answer["vehicle"]

    # Forgotten: gone from the menu and the browser, and the routes are the base's again.
    page.click("#my-vehicle-title")  # closed after the reload
    page.click("#my-vehicle-forget")
    assert page.locator(f'#vehicle option[value="{MY_VEHICLE}"]').count() == 0
    assert page.input_value("#vehicle") == "CV"
    base = _wait_routed(page, "CV", 0.9)
    assert base["vehicle"]["mi_per_gal"]["heavy"] != answer["vehicle"]["mi_per_gal"]["heavy"]
    assert page.evaluate("localStorage.getItem('vpcro.myVehicle')") is None
    page.reload()
    _wait_for(page, "() => document.body.dataset.state === 'ready'")
    page.evaluate("window.vpcro.ready")
    assert page.locator(f'#vehicle option[value="{MY_VEHICLE}"]').count() == 0
    assert page.input_value("#vehicle") == "CV"
    page.record.check_clean(api.url)


def test_a_class_with_too_little_driving_keeps_the_base_and_says_why(page, api):
    text, _ = log_text([Block(0, 4.0, "fuel", 55.0), Block(2, 0.5, "fuel", 12.0)], FUEL)
    page.select_option("#vehicle", "HEV")
    page.click("#my-vehicle-title")
    page.fill("#my-vehicle-name", "MY HYBRID")
    upload(page, "errands.csv", text.encode())
    wait_calibrated(page, "MY HYBRID")
    assert page.inner_text("#vehicle option:checked") == "My vehicle: MY HYBRID (from HEV)"
    heavy = page.locator('#my-vehicle-factors li[data-traffic="heavy"]')
    assert heavy.get_attribute("data-kept") == "true"
    assert "kept from HEV:" in heavy.inner_text()
    hev = next(v for v in api.call("GET", "/v1/vehicles")[1]["vehicles"] if v["name"] == "HEV")
    assert float(heavy.get_attribute("data-value")) == hev["mi_per_gal"]["heavy"]
    assert page.locator('#my-vehicle-factors li[data-traffic="low"]').get_attribute(
        "data-kept") == "false"

    # Calibrating my vehicle again starts from it, and keeps its name and its library base.
    upload(page, "errands-2.csv", text.encode())
    _wait_for(page, "() => /Calibrated MY HYBRID/.test("
                    "document.getElementById('my-vehicle-status').textContent)")
    assert page.inner_text("#vehicle option:checked") == "My vehicle: MY HYBRID (from HEV)"
    assert "calibrated from MY HYBRID" in page.inner_text("#my-vehicle-saved")
    page.record.check_clean(api.url)


def test_a_broken_log_is_one_line_in_the_error_area_and_the_page_goes_on(page, api, drive,
                                                                         trip):
    upload(page, "broken.csv", b"time_s,speed_kph,fuel_rate_lph\n0,10,1\n1,x,1\n")
    _wait_for(page, "() => !document.getElementById('error').hidden")
    error = page.inner_text("#error")
    assert "\n" not in error.strip()
    assert error.startswith("Calibration from broken.csv failed: broken.csv: data row 2")
    assert "column speed_kph" in error
    assert page.locator(f'#vehicle option[value="{MY_VEHICLE}"]').count() == 0
    assert page.is_enabled("#obd-log")
    # The page still routes, and a good log still calibrates.
    route(page, trip)
    _wait_routed(page, "CV", 0.9)
    assert page.locator("#error").is_hidden()
    upload(page, "drive.csv", drive)
    wait_calibrated(page, "CV-obd")
    assert page.locator("#error").is_hidden()
    page.record.check_clean(api.url, allowed_statuses=(422,))


def test_a_log_over_the_servers_limit_is_refused_before_it_is_sent(page, api):
    limit = page.evaluate("window.vpcro.config()")
    assert limit["max_log_chars"] == MAX_LOG_CHARS and limit["max_body_bytes"] == 1 << 20
    header, row = b"time_s,speed_kph,fuel_rate_lph\n", b"1000.5,42,3.25\n"
    big = header + row * (limit["max_body_bytes"] // len(row) + 1)
    upload(page, "long-drive.csv", big)
    _wait_for(page, "() => !document.getElementById('error').hidden")
    assert page.inner_text("#error") == (
        f"long-drive.csv is {len(big):,} bytes (1 MiB): this server takes a request of at most "
        "1,048,576 bytes (1 MiB), the log included (vpcro serve --max-body-bytes sets it).")
    assert "At most 1 MiB." in page.inner_text("#obd-log-hint")
    # Under the limit itself, but not with the request around it (JSON escapes each line break).
    fits = header + row * ((limit["max_body_bytes"] - 200) // len(row))
    assert len(fits) <= limit["max_body_bytes"]
    upload(page, "nearly.csv", fits)
    _wait_for(page, "() => /nearly.csv makes a request of/.test("
                    "document.getElementById('error').textContent)")
    assert not [u for u in page.record.requests if u.endswith("/v1/calibrate")]
    # The server would have refused it too.
    status, body = api.call("POST", "/v1/calibrate", {"log": fits.decode(), "base": "CV",
                                                      "log_name": "nearly.csv"})
    assert status == 413 and body["error"] == "payload_too_large"
    page.record.check_clean(api.url)


def test_on_a_phone_the_control_is_in_reach_and_usable(phone, api, drive):
    title = phone.locator("#my-vehicle-title")
    title.scroll_into_view_if_needed()
    assert title.bounding_box()["height"] >= 32  # a finger's target
    phone.tap("#my-vehicle-title")
    for sel in ("#my-vehicle-name", "#obd-log"):
        field = phone.locator(sel)
        field.scroll_into_view_if_needed()
        box = field.bounding_box()
        assert box and box["x"] >= 0 and box["x"] + box["width"] <= PHONE["width"], sel
        assert box["y"] >= 0 and box["y"] + box["height"] <= PHONE["height"], sel
        assert phone.evaluate("([x, y, sel]) => document.elementFromPoint(x, y)"
                              ".closest(sel) !== null",
                              [box["x"] + box["width"] / 2, box["y"] + box["height"] / 2, sel]), sel
    phone.screenshot(path="/tmp/vpcro-web-my-vehicle-phone-open.png")
    upload(phone, "drive.csv", drive)
    wait_calibrated(phone, "CV-obd")
    assert phone.input_value("#vehicle") == MY_VEHICLE
    assert "your vehicle CV-obd" in phone.inner_text("#obd-log-hint")
    for sel in ("#my-vehicle-download", "#my-vehicle-forget"):
        target = phone.locator(sel)
        target.scroll_into_view_if_needed()
        b = target.bounding_box()
        assert b["height"] >= 40 and b["x"] >= 0 and b["x"] + b["width"] <= PHONE["width"], sel
        assert b["y"] >= 0 and b["y"] + b["height"] <= PHONE["height"], sel
    # No sideways scrolling: everything fits the phone's width.
    assert phone.evaluate("document.documentElement.scrollWidth") <= PHONE["width"]
    phone.screenshot(path=str(PHONE_SCREENSHOT))
    phone.tap("#my-vehicle-forget")
    assert phone.input_value("#vehicle") == "CV"
    phone.record.check_clean(api.url)
