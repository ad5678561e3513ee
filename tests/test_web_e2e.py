"""End to end: the web map in a real (headless) Chromium against a real ``vpcro serve`` process.

Skipped when Playwright or /usr/bin/chromium is missing, unless ``VPCRO_REQUIRE_BROWSER=1``
(as in CI), which turns the skip into a failure.
"""

from __future__ import annotations

import colorsys
import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

import vpcro
from vpcro.core.search import TreeCache
from vpcro.formats.geojson import shipped_network_path

from browser import CHROMIUM, CHROMIUM_ARGS, require_browser

SCREENSHOT = Path("/tmp/vpcro-web.png")
PHONE_SCREENSHOT = Path("/tmp/vpcro-web-phone.png")
VEHICLE, SOC = "PHEV20", 0.4
PHONE = {"width": 390, "height": 844}
# Metres per degree of latitude, near enough for placing a test click at a given distance.
M_PER_DEG_LAT = 111_195


require_browser("fastapi", "uvicorn")

from playwright.sync_api import sync_playwright  # noqa: E402
from servers import serving  # noqa: E402

# ---- the server --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def api():
    """A ``vpcro serve`` on the shipped network (its ``Server``)."""
    with serving() as s:
        yield s


@pytest.fixture(scope="module")
def server(api) -> str:
    """The server's origin, ``http://127.0.0.1:PORT``."""
    return api.url


# ---- the route to click --------------------------------------------------------------------

@pytest.fixture(scope="module")
def net():
    """The shipped network the server routes on."""
    return vpcro.load_network(shipped_network_path("helsinki"))


@pytest.fixture(scope="module")
def candidates() -> list[dict]:
    """Node pairs of the shipped network, farthest apart first, whose three routes all differ
    for PHEV20 at SOC 0.4; each node at least 25 m from any other, so a click on its pixel
    snaps to it."""
    net = vpcro.load_network(shipped_network_path("helsinki"))
    ids = net.node_ids
    kx = math.cos(math.radians(float(net.lat.mean())))
    xs, ys = [float(x) * kx * 111_320 for x in net.lon], [float(y) * 111_320 for y in net.lat]
    n = net.n_nodes
    lonely = [i for i in range(n)
              if min(math.hypot(xs[i] - xs[j], ys[i] - ys[j]) for j in range(n) if j != i) > 25]
    pairs = sorted(((math.hypot(xs[i] - xs[j], ys[i] - ys[j]), i, j)
                    for i in lonely for j in lonely if i != j), reverse=True)
    cache, found = TreeCache(1024), []
    for _, i, j in pairs[:600]:
        routes = vpcro.compare(net, ids[i], ids[j], VEHICLE, soc=SOC, tree_fn=cache).routes
        if len({tuple(r.nodes) for r in routes.values()}) == 3:
            found.append({"origin": {"node": ids[i], "lat": float(net.lat[i]),
                                     "lon": float(net.lon[i])},
                          "destination": {"node": ids[j], "lat": float(net.lat[j]),
                                          "lon": float(net.lon[j])}})
            if len(found) >= 20:
                break
    assert found, "no node pair of the shipped network has three different routes"
    return found


# ---- the browser ---------------------------------------------------------------------------

@dataclass
class Record:
    """What a page did that a test checks afterwards."""

    requests: list[str] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)
    console_errors: list[str] = field(default_factory=list)
    page_errors: list[str] = field(default_factory=list)

    def check_clean(self, origin: str, allowed_statuses: tuple[int, ...] = ()) -> None:
        """No request left the server, none failed, and nothing went wrong on the console
        (beyond Chromium's "Failed to load resource" line for an expected 4xx answer)."""
        foreign = [u for u in self.requests if not u.startswith(origin + "/")]
        assert not foreign, f"requests outside {origin}: {foreign}"
        assert not self.failed, f"failed requests: {self.failed}"
        assert not self.page_errors, f"uncaught errors: {self.page_errors}"
        expected = tuple(f"status of {s} " for s in allowed_statuses)
        unexpected = [m for m in self.console_errors
                      if not (expected and "Failed to load resource" in m
                              and any(e in m for e in expected))]
        assert not unexpected, f"console errors: {unexpected}"


@pytest.fixture(scope="module")
def browser():
    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


def _open(browser, server, viewport: dict, **options):
    """A new page on the map, ready to click, recording what it does (``page.record``)."""
    context = browser.new_context(viewport=viewport, **options)
    p = context.new_page()
    p.set_default_timeout(10_000)
    record = Record()
    p.on("request", lambda r: record.requests.append(r.url))
    p.on("requestfailed", lambda r: record.failed.append(f"{r.url}: {r.failure}"))
    p.on("console", lambda m: record.console_errors.append(m.text) if m.type == "error" else None)
    p.on("pageerror", lambda e: record.page_errors.append(str(e)))
    p.record = record
    p.goto(server + "/")
    _wait_for(p, "() => document.body.dataset.state === 'ready'")
    p.evaluate("window.vpcro.ready")
    return p


@pytest.fixture
def page(browser, server):
    p = _open(browser, server, {"width": 1280, "height": 800})
    try:
        yield p
    finally:
        p.context.close()


@pytest.fixture
def phone(browser, server):
    """The map on a phone-sized touch screen."""
    p = _open(browser, server, PHONE, is_mobile=True, has_touch=True, device_scale_factor=2)
    try:
        yield p
    finally:
        p.context.close()


def _wait_for(page, predicate: str, arg=None, timeout: float = 10.0) -> None:
    """Wait until the JS function ``predicate(arg)`` is truthy. (``page.wait_for_function``
    re-evaluates its predicate with eval(), which the page's CSP rightly forbids.)"""
    deadline = time.monotonic() + timeout
    while not page.evaluate(predicate, arg):
        if time.monotonic() > deadline:
            state = page.evaluate("document.body.dataset.state")
            error = page.evaluate("document.getElementById('error').textContent")
            pytest.fail(f"timed out waiting for {predicate} (state {state!r}, error {error!r})")
        page.wait_for_timeout(25)


def _screen_points(page, pair: dict) -> list[float] | None:
    """Page pixels of the pair's nodes, or None when a map control covers either one."""
    return page.evaluate(
        """([a, b]) => {
            const map = window.vpcro.map, box = map.getContainer().getBoundingClientRect();
            const out = [];
            for (const p of [a, b]) {
                const c = map.latLngToContainerPoint([p.lat, p.lon]);
                const x = box.left + c.x, y = box.top + c.y;
                const hit = document.elementFromPoint(x, y);
                if (!hit || hit.closest('.leaflet-control') || !map.getContainer().contains(hit)
                    || c.x < 5 || c.y < 5 || c.x > box.width - 5 || c.y > box.height - 5) return null;
                out.push(x, y);
            }
            return out;
        }""", [pair["origin"], pair["destination"]])


def _wait_routed(page, vehicle: str, soc: float) -> dict:
    _wait_for(page, """([vehicle, soc]) => document.body.dataset.state === 'routed'
        && window.vpcro.lastResponse && window.vpcro.lastResponse.vehicle.name === vehicle
        && Math.abs(window.vpcro.lastResponse.soc - soc) < 1e-12
        && document.body.dataset.view !== 'moving'""", [vehicle, soc])
    return page.evaluate("window.vpcro.lastResponse")


# ---- the tests -----------------------------------------------------------------------------

def test_click_two_points_compares_the_three_routes(page, api, server, candidates):
    pair, points = next(((c, pts) for c in candidates
                         if (pts := _screen_points(page, c)) is not None), (None, None))
    assert pair, "every candidate node is covered by a map control"
    assert page.is_disabled("#soc"), "SOC is greyed out for the default conventional vehicle"
    assert page.input_value("#vehicle") == "CV"

    page.mouse.click(points[0], points[1])
    page.mouse.click(points[2], points[3])
    _wait_routed(page, "CV", 0.9)
    # Changing the vehicle, then the SOC, routes again without another click.
    page.select_option("#vehicle", VEHICLE)
    assert page.is_enabled("#soc")
    _wait_routed(page, VEHICLE, 0.9)
    page.fill("#soc", str(round(SOC * 100)))
    answer = _wait_routed(page, VEHICLE, SOC)

    assert answer["origin"]["node"] == pair["origin"]["node"]
    assert answer["destination"]["node"] == pair["destination"]["node"]
    assert answer["origin"]["snapped_m"] < 10 and answer["destination"]["snapped_m"] < 10
    for objective in ("distance", "time", "cost"):
        assert page.locator(f"path.vpcro-route.vpcro-route-{objective}").count() == 1
    assert page.locator("path.vpcro-route").count() == 3
    rows = page.locator("#results tbody tr")
    assert rows.count() == 3
    assert sorted(rows.evaluate_all("rs => rs.map(r => r.dataset.objective)")) == [
        "cost", "distance", "time"]
    assert page.locator("#error").is_hidden()
    assert "snapped" in page.inner_text("#snaps")

    # The page shows what the API answers for the same query.
    status, direct = api.call("POST", "/v1/route", {"origin": answer["origin"]["node"],
                                                    "destination": answer["destination"]["node"],
                                                    "vehicle": VEHICLE, "soc": SOC})
    assert status == 200, direct
    for objective, feature in direct["routes"].items():
        cell = page.locator(f'#results tr[data-objective="{objective}"] td[data-field="cost_usd"]')
        want = feature["properties"]["cost_usd"]
        assert float(cell.get_attribute("data-value")) == pytest.approx(want, rel=1e-9, abs=0)
        assert cell.inner_text().strip() == f"{want:.4f}"
    best = direct["routes"]["cost"]["properties"]["cost_usd"]
    assert best <= min(f["properties"]["cost_usd"] for f in direct["routes"].values())
    saving = page.locator('#results tr[data-objective="time"] td[data-field="saving_usd"]')
    assert float(saving.get_attribute("data-value")) == pytest.approx(
        direct["savings"]["time"]["saving_usd"], rel=1e-9, abs=1e-15)
    # The network's metadata counts no tolled segment: the page says so, and draws none.
    status, meta = api.call("GET", "/v1/network/meta")
    assert status == 200 and meta["tolled_segments"] == 0
    assert page.inner_text("#tolls") == "No tolled roads on this network."
    assert page.locator("path.vpcro-toll").count() == 0

    attribution = page.inner_text(".leaflet-control-attribution")
    assert "OpenStreetMap" in attribution and "traffic: simulated" in attribution
    assert page.title() == "vpcro — least-cost routes"
    page.screenshot(path=str(SCREENSHOT))
    page.record.check_clean(server)


def test_errors_show_the_api_detail_and_clear(page, server, candidates):
    near = candidates[0]["origin"]
    # As Leaflet reports a click; returns nothing, as serialising the map back would be slow.
    fire = "([lat, lon]) => { window.vpcro.map.fire('click', {latlng: L.latLng(lat, lon)}); }"
    # A destination far off the network: 422 too_far.
    page.evaluate(fire, [near["lat"], near["lon"]])
    page.evaluate(fire, [0.0, 0.0])
    _wait_for(page, "() => document.body.dataset.state === 'error'")
    error = page.locator("#error")
    assert error.is_visible()
    assert "m from the nearest node" in error.inner_text()
    assert page.locator("path.vpcro-route").count() == 0

    # A battery electric vehicle at its target SOC cannot drive anywhere: the routes are still
    # drawn, each marked infeasible with the API's message.
    page.select_option("#vehicle", "BEV100")
    page.fill("#soc", "30")
    far = candidates[0]["destination"]
    page.evaluate(fire, [near["lat"], near["lon"]])  # a third click starts over
    page.evaluate(fire, [far["lat"], far["lon"]])
    _wait_routed(page, "BEV100", 0.3)
    assert error.is_hidden()
    assert page.locator("#results tbody tr.is-infeasible").count() == 3
    assert page.locator("#choice tr.is-infeasible").count() == 1, "and the route picked"
    assert "not feasible without charging" in page.inner_text("#route-notes")

    page.click("#clear")
    assert page.evaluate("document.body.dataset.state") == "ready"
    assert error.is_hidden()
    assert page.locator(".vpcro-pin").count() == 0
    page.record.check_clean(server, allowed_statuses=(422,))


def test_api_error_body_is_what_the_page_shows(api):
    # The page shows `detail` verbatim: make sure the server still answers with one.
    status, body = api.call("POST", "/v1/route", {"origin": [0, 0], "destination": [0, 0],
                                                  "vehicle": "CV"})
    assert status == 422 and body["error"] == "too_far"
    assert "m from the nearest node" in body["detail"]


def _hue(css_rgb: str) -> float:
    """The hue, in degrees, of a computed ``rgb(r, g, b)`` colour."""
    r, g, b = (int(x) / 255 for x in re.findall(r"\d+", css_rgb)[:3])
    return 360 * colorsys.rgb_to_hls(r, g, b)[0]


_TWO_WAY_GAPS = """() => {
    // For each two-way road, how far apart (px) the middles of its two directions are drawn.
    const byPair = new Map(), gaps = [];
    window.vpcro.network.eachLayer((l) => {
        byPair.set(`${l.feature.properties.from}>${l.feature.properties.to}`, l);
    });
    for (const [key, layer] of byPair) {
        const [a, b] = key.split(">");
        const back = byPair.get(`${b}>${a}`);
        if (!back || a > b) continue;
        const [e, f] = [layer.getElement(), back.getElement()];
        // Lines out of view are clipped away (an empty path) at a high zoom.
        if (e.getTotalLength() < 10 || f.getTotalLength() < 10) continue;
        const p = e.getPointAtLength(e.getTotalLength() / 2);
        const q = f.getPointAtLength(f.getTotalLength() / 2);
        gaps.push(Math.hypot(p.x - q.x, p.y - q.y));
    }
    return gaps;
}"""


def test_two_way_roads_are_drawn_side_by_side_at_every_zoom(page):
    gaps = page.evaluate(_TWO_WAY_GAPS)
    assert len(gaps) > 10, "the shipped network has two-way roads"
    # Each direction sits 2 px to its own right: 4 px apart on a straight road, never on top.
    assert min(gaps) > 1.5 and sorted(gaps)[len(gaps) // 2] == pytest.approx(4, abs=0.5)
    page.evaluate("window.vpcro.map.setZoom(window.vpcro.map.getZoom() + 2, {animate: false})")
    page.wait_for_timeout(300)
    zoomed = page.evaluate(_TWO_WAY_GAPS)
    assert len(zoomed) > 3
    assert sorted(zoomed)[len(zoomed) // 2] == pytest.approx(4, abs=0.5)  # pixels, not metres


def test_the_least_cost_route_is_the_boldest_line_in_its_own_hue(page, candidates):
    pair = candidates[0]
    page.evaluate("""([a, b]) => { const m = window.vpcro.map;
        m.fire('click', {latlng: L.latLng(a.lat, a.lon)});
        m.fire('click', {latlng: L.latLng(b.lat, b.lon)}); }""",
                  [pair["origin"], pair["destination"]])
    _wait_routed(page, "CV", 0.9)
    styles = page.evaluate("""() => {
        const s = (sel) => { const el = document.querySelector(sel), c = getComputedStyle(el);
            return {stroke: c.stroke, width: parseFloat(c.strokeWidth), opacity: parseFloat(c.strokeOpacity),
                    dash: c.strokeDasharray}; };
        const traffic = [...new Set([...document.querySelectorAll('path.vpcro-network')]
            .map((el) => getComputedStyle(el).stroke))];
        const order = [...document.querySelectorAll('path.vpcro-route, path.vpcro-route-casing')]
            .map((el) => el.getAttribute('class').match(/vpcro-route-(\\w+)/)[1]);
        return {cost: s('path.vpcro-route-cost'), time: s('path.vpcro-route-time'),
                distance: s('path.vpcro-route-distance'), casing: s('path.vpcro-route-casing'),
                traffic, order};
    }""")
    cost = styles["cost"]
    # Not in a traffic class's hue (the old dark-green band was in the low-traffic roads' hue).
    for colour in styles["traffic"]:
        apart = abs(_hue(cost["stroke"]) - _hue(colour)) % 360
        assert min(apart, 360 - apart) > 45, (cost["stroke"], colour)
    assert cost["stroke"] not in (styles["time"]["stroke"], styles["distance"]["stroke"])
    assert cost["opacity"] == 1 and cost["dash"] == "none"
    assert cost["width"] >= max(styles["time"]["width"], styles["distance"]["width"]) + 3
    assert styles["casing"]["stroke"] == "rgb(255, 255, 255)"
    assert styles["casing"]["width"] > cost["width"]
    assert styles["order"][-2:] == ["casing", "cost"], "drawn last, on its casing"
    assert styles["distance"]["dash"] != "none"


# ---- clicks, snapping and the view ---------------------------------------------------------

_FIRE = "([lat, lon]) => { window.vpcro.map.fire('click', {latlng: L.latLng(lat, lon)}); }"


def _click_at(page, lat: float, lon: float) -> None:
    """One click at a position, as Leaflet reports it, then the pause a person leaves before the
    next one (longer than the page waits to tell a click from a double click)."""
    page.evaluate(_FIRE, [lat, lon])
    page.wait_for_timeout(450)


def _node(net, index: int) -> dict:
    return {"node": net.node_ids[index], "lat": float(net.lat[index]), "lon": float(net.lon[index])}


def _route_requests(page) -> list[str]:
    return [u for u in page.record.requests if u.endswith("/v1/route")]


def _tooltips_open(page) -> int:
    """Road tooltips on screen (not the labels of the snapping lines)."""
    return page.locator(".leaflet-tooltip:not(.vpcro-snap-label)").count()


def test_a_double_click_zooms_and_sets_no_point(page, server, candidates):
    points = next(pts for c in candidates if (pts := _screen_points(page, c)) is not None)
    zoom = page.evaluate("window.vpcro.map.getZoom()")
    page.mouse.dblclick(points[0], points[1])
    page.wait_for_timeout(900)
    assert page.evaluate("window.vpcro.map.getZoom()") == pytest.approx(zoom + 1)
    assert page.locator(".vpcro-pin").count() == 0, "a double click set a route's end"
    assert page.evaluate("document.body.dataset.state") == "ready"
    assert _route_requests(page) == []
    # The map zoomed about the double click, so the same pixel is still on the node: a single
    # click there sets A (after the wait that tells it from a double click), and only A.
    page.mouse.click(points[0], points[1])
    _wait_for(page, "() => document.querySelectorAll('.vpcro-pin-a').length === 1")
    page.wait_for_timeout(300)
    assert page.locator(".vpcro-pin-b").count() == 0
    page.record.check_clean(server)


def test_a_and_b_on_one_node_say_so_instead_of_a_table_of_zeros(page, server, candidates):
    a, b = candidates[0]["origin"], candidates[0]["destination"]
    _click_at(page, a["lat"], a["lon"])
    _wait_for(page, "() => document.querySelectorAll('.vpcro-pin-a').length === 1")
    _click_at(page, a["lat"] + 1e-6, a["lon"])  # a second single click on the same node
    _wait_for(page, "() => document.body.dataset.state === 'error'")
    message = page.inner_text("#error")
    assert f"both on node {a['node']}" in message and "no route to compare" in message
    assert page.locator("#result").is_hidden(), "no table of zero costs"
    assert page.locator("path.vpcro-route").count() == 0
    assert page.locator(".vpcro-pin-a").count() == 1 and page.locator(".vpcro-pin-b").count() == 0
    # A stays; the next click is the destination.
    assert "destination" in page.inner_text("#instructions")
    _click_at(page, b["lat"], b["lon"])
    answer = _wait_routed(page, "CV", 0.9)
    assert answer["origin"]["node"] == a["node"] and answer["destination"]["node"] == b["node"]
    assert page.locator("#error").is_hidden()
    page.record.check_clean(server)


_SEGMENT_MIDDLES = """() => {
    // Page pixels of the middles of long road lines, where the pointer is over that line.
    const out = [];
    window.vpcro.network.eachLayer((l) => {
        const e = l.getElement(), len = e.getTotalLength();
        if (len < 60) return;
        const p = e.getPointAtLength(len / 2);
        const q = new DOMPoint(p.x, p.y).matrixTransform(e.getScreenCTM());
        if (document.elementFromPoint(q.x, q.y) === e) out.push([q.x, q.y]);
    });
    return out;
}"""


def test_a_road_tooltip_closes_when_a_point_is_set_on_it(page, server):
    middles = page.evaluate(_SEGMENT_MIDDLES)
    assert len(middles) > 2
    first = middles[0]
    last = max(middles, key=lambda m: math.hypot(m[0] - first[0], m[1] - first[1]))
    for x, y in (first, last):
        page.mouse.move(x, y)
        _wait_for(page, "() => document.querySelectorAll('.leaflet-tooltip').length > 0")
        page.mouse.click(x, y)
        page.wait_for_timeout(450)
        assert _tooltips_open(page) == 0, "the road's tooltip stays open over the new pin"
    _wait_for(page, "() => document.body.dataset.state === 'routed'")
    assert _tooltips_open(page) == 0
    page.record.check_clean(server)


_ROUTES_IN_VIEW = """() => {
    // Whether every route line lies in the map, clear of the legend, and fills it well.
    const map = window.vpcro.map.getContainer().getBoundingClientRect();
    const legend = document.querySelector('.vpcro-legend').getBoundingClientRect();
    const paths = [...document.querySelectorAll('path.vpcro-route')].map((p) => p.getBoundingClientRect());
    if (!paths.length) return false;
    const box = {left: Math.min(...paths.map((r) => r.left)), right: Math.max(...paths.map((r) => r.right)),
                 top: Math.min(...paths.map((r) => r.top)), bottom: Math.max(...paths.map((r) => r.bottom))};
    const inside = box.left >= map.left && box.right <= map.right && box.top >= map.top
        && box.bottom <= map.bottom;
    const clearOfLegend = box.bottom <= legend.top || box.left >= legend.right;
    const fills = (box.right - box.left) > 0.4 * map.width || (box.bottom - box.top) > 0.4 * map.height;
    return inside && clearOfLegend && fills;
}"""


def test_the_map_zooms_to_the_route(page, candidates):
    a, b = candidates[0]["origin"], candidates[0]["destination"]
    # Zoomed in on A, B far off the screen (as after zooming in to place A precisely).
    page.evaluate("([lat, lon]) => window.vpcro.map.setView([lat, lon], 18, {animate: false})",
                  [a["lat"], a["lon"]])
    _click_at(page, a["lat"], a["lon"])
    _click_at(page, b["lat"], b["lon"])
    _wait_routed(page, "CV", 0.9)
    _wait_for(page, _ROUTES_IN_VIEW)
    page.screenshot(path="/tmp/vpcro-web-fit.png")


def _north_of(net, metres: float) -> tuple[dict, float, float]:
    """The northernmost node, and a position ``metres`` due north of it: no node is nearer to it
    (every other node is at least as far south)."""
    top = _node(net, int(net.lat.argmax()))
    return top, top["lat"] + metres / M_PER_DEG_LAT, top["lon"]


def test_a_click_far_from_a_road_shows_the_jump_and_how_long_it_is(page, server, net, candidates):
    top, lat, lon = _north_of(net, 876)
    far = next(c["destination"] for c in candidates if c["destination"]["node"] != top["node"])
    _click_at(page, lat, lon)
    _click_at(page, far["lat"], far["lon"])
    answer = _wait_routed(page, "CV", 0.9)
    assert answer["origin"]["node"] == top["node"]
    metres = answer["origin"]["snapped_m"]
    assert metres == pytest.approx(876, abs=10)
    # A dashed line from the click to the node, labelled with its length, on the map...
    line = page.locator("path.vpcro-snap-origin")
    assert line.count() == 1
    assert page.evaluate("getComputedStyle(document.querySelector('path.vpcro-snap-origin'))"
                         ".strokeDasharray") != "none"
    assert page.inner_text(".vpcro-snap-label-origin").strip() == f"{round(metres)} m to the road"
    assert page.locator(".vpcro-snap-label-origin").is_visible()
    drawn, wanted = page.evaluate("""([lat, lon, nlat, nlon]) => {
        const m = window.vpcro.map, e = document.querySelector('path.vpcro-snap-origin');
        return [e.getTotalLength(), m.latLngToLayerPoint([lat, lon]).distanceTo(
            m.latLngToLayerPoint([nlat, nlon]))]; }""", [lat, lon, top["lat"], top["lon"]])
    assert drawn == pytest.approx(wanted, abs=2)
    # ...and in the panel, flagged as a long way.
    snaps = page.locator("#snaps span.is-far")
    assert snaps.count() == 1 and f"snapped {round(metres)} m from the click" in snaps.inner_text()
    page.record.check_clean(server)


def test_a_tap_beside_a_road_at_city_zoom_is_placed_on_it(page, server, net):
    top, lat, lon = _north_of(net, 2600)
    south = _node(net, int(net.lat.argmin()))
    # A city-wide zoom, where 2.6 km is a few pixels on the screen.
    page.evaluate("([lat, lon]) => window.vpcro.map.setView([lat, lon], 9, {animate: false})",
                  [top["lat"], top["lon"]])
    px = page.evaluate("""([lat, lon, nlat, nlon]) => { const m = window.vpcro.map;
        return m.latLngToContainerPoint([lat, lon]).distanceTo(m.latLngToContainerPoint([nlat, nlon])); }""",
                       [lat, lon, top["lat"], top["lon"]])
    assert px < 20, "the tap is beside the road on the screen"
    _click_at(page, lat, lon)
    _click_at(page, south["lat"], south["lon"])
    answer = _wait_routed(page, "CV", 0.9)
    assert answer["origin"]["node"] == top["node"]
    a_text, b_text = page.locator("#snaps > span").all_inner_texts()
    assert a_text.strip() == (f"A node {top['node']}, snapped 2.6 km from the click, to the "
                              "nearest road on the screen")
    assert "on the screen" not in b_text, "only the end the service refused is placed by the page"
    assert page.inner_text(".vpcro-snap-label-origin").strip() == "2.6 km to the road"

    # Far from every road on the screen too: refused, with what to do about it.
    page.evaluate("([lat, lon]) => window.vpcro.map.setView([lat, lon], 9, {animate: false})",
                  [top["lat"], top["lon"]])
    _click_at(page, top["lat"] + 30_000 / M_PER_DEG_LAT, top["lon"])
    _click_at(page, south["lat"], south["lon"])
    _wait_for(page, "() => document.body.dataset.state === 'error'")
    message = page.inner_text("#error")
    assert "from the nearest node" in message and "Click on or next to a road" in message
    label = page.locator(".vpcro-snap-label-origin")
    assert "km to the nearest road" in label.inner_text()
    # The distance is written beside the click, in view.
    inside = page.evaluate("""() => { const m = window.vpcro.map.getContainer().getBoundingClientRect(),
        r = document.querySelector('.vpcro-snap-label-origin').getBoundingClientRect();
        return r.left >= m.left && r.right <= m.right && r.top >= m.top && r.bottom <= m.bottom; }""")
    assert inside, "the distance to the nearest road is out of view"
    page.record.check_clean(server, allowed_statuses=(422,))


# ---- a phone-sized screen ------------------------------------------------------------------

_PHONE_LAYOUT = """() => {
    const wrap = document.querySelector('.table-wrap'), table = document.getElementById('results');
    const t = table.getBoundingClientRect();
    const cell = document.querySelector('#results tbody tr:last-child td:last-child').getBoundingClientRect();
    const hit = document.elementFromPoint(cell.left + cell.width / 2, cell.top + cell.height / 2);
    const select = document.getElementById('vehicle'), cs = getComputedStyle(select);
    const ctx = document.createElement('canvas').getContext('2d');
    ctx.font = cs.font;
    const room = select.clientWidth - parseFloat(cs.paddingLeft) - parseFloat(cs.paddingRight) - 20;
    const widest = Math.max(...[...select.options].map((o) => ctx.measureText(o.text).width));
    const map = window.vpcro.map.getContainer().getBoundingClientRect();
    const panel = document.getElementById('panel').getBoundingClientRect();
    const routes = [...document.querySelectorAll('path.vpcro-route')].map((p) => p.getBoundingClientRect());
    return {
        wrapScroll: wrap.scrollWidth, wrapClient: wrap.clientWidth,
        pageHeight: document.scrollingElement.scrollHeight, pageWidth: document.scrollingElement.scrollWidth,
        tableTop: t.top, tableBottom: t.bottom, savingVisible: !!hit && hit.closest('td') !== null
            && table.contains(hit),
        optionRoom: room, widestOption: widest,
        mapTop: map.top, mapBottom: map.bottom, panelTop: panel.top,
        routesInMap: routes.every((r) => r.top >= map.top && r.bottom <= map.bottom
            && r.left >= map.left && r.right <= map.right),
    };
}"""


def test_on_a_phone_the_results_fit_the_screen_without_scrolling(phone, server, candidates):
    pair = candidates[0]
    phone.select_option("#vehicle", VEHICLE)
    phone.fill("#soc", str(round(SOC * 100)))
    phone.evaluate(_FIRE, [pair["origin"]["lat"], pair["origin"]["lon"]])
    phone.wait_for_timeout(450)
    phone.evaluate(_FIRE, [pair["destination"]["lat"], pair["destination"]["lon"]])
    _wait_routed(phone, VEHICLE, SOC)
    phone.wait_for_timeout(600)  # the zoom to the route
    phone.screenshot(path=str(PHONE_SCREENSHOT))
    got = phone.evaluate(_PHONE_LAYOUT)
    inner_h, inner_w = PHONE["height"], PHONE["width"]
    assert got["wrapScroll"] <= got["wrapClient"], f"the results table overflows: {got}"
    assert got["pageHeight"] <= inner_h and got["pageWidth"] <= inner_w, f"the page scrolls: {got}"
    assert 0 <= got["tableTop"] and got["tableBottom"] <= inner_h, f"results off screen: {got}"
    assert got["savingVisible"], "the Saving column is covered or cut off"
    assert got["widestOption"] <= got["optionRoom"], f"a vehicle's name is cut off: {got}"
    assert got["mapBottom"] <= got["panelTop"] + 1 and got["mapBottom"] - got["mapTop"] > 250
    assert got["routesInMap"], "the routes are not all in the map's part of the screen"

    # The sheet folds down to its header for more map, and opens again.
    phone.click("#sheet-toggle")
    assert phone.locator("#results").is_hidden()
    folded = phone.evaluate("""() => ({panelTop: document.getElementById('panel').getBoundingClientRect().top,
        pageHeight: document.scrollingElement.scrollHeight})""")
    assert folded["panelTop"] > inner_h - 120 and folded["pageHeight"] <= inner_h
    assert phone.get_attribute("#sheet-toggle", "aria-expanded") == "false"
    phone.click("#sheet-toggle")
    assert phone.locator("#results").is_visible()
    phone.record.check_clean(server)


def test_the_state_of_charge_reads_as_a_percentage_everywhere(page, candidates):
    page.select_option("#vehicle", VEHICLE)
    assert "(%)" in page.inner_text('label[for="soc"]')
    assert "%" in page.inner_text("#soc-hint")
    page.fill("#soc", "140")
    assert page.get_attribute("#soc", "aria-invalid") == "true"
    assert "%" in page.inner_text("#soc-hint")
    page.fill("#soc", "40")
    pair = candidates[0]
    _click_at(page, pair["origin"]["lat"], pair["origin"]["lon"])
    _click_at(page, pair["destination"]["lat"], pair["destination"]["lon"])
    _wait_routed(page, VEHICLE, 0.4)
    assert "40% charge" in page.inner_text("#results-caption")
