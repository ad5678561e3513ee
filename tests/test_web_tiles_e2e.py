"""End to end: the web map draws the network from its tiles and routes between two clicks on the
map, which the service snaps, in a real (headless) Chromium against ``vpcro serve`` on the
shipped Porto network.

Skipped when Playwright or /usr/bin/chromium is missing, unless ``VPCRO_REQUIRE_BROWSER=1``.
"""

from __future__ import annotations

import re
import time

import pytest

import vpcro
from vpcro.formats.geojson import shipped_network_path

from browser import CHROMIUM, CHROMIUM_ARGS, require_browser

require_browser("fastapi", "uvicorn")

from playwright.sync_api import sync_playwright  # noqa: E402
from servers import serving  # noqa: E402

TILE = re.compile(r"/v1/network/tiles/(\d+)/(\d+)/(\d+)$")


@pytest.fixture(scope="module")
def server():
    with serving("porto") as s:
        yield s


@pytest.fixture(scope="module")
def net() -> vpcro.Network:
    return vpcro.load_network(shipped_network_path("porto"))


@pytest.fixture
def page(server):
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            p = browser.new_page(viewport={"width": 1280, "height": 800})
            p.set_default_timeout(15_000)
            p.requests = []
            p.errors = []
            p.on("request", lambda r: p.requests.append(r.url))
            p.on("pageerror", lambda e: p.errors.append(str(e)))
            p.goto(server.url + "/")
            _wait_for(p, "() => document.body.dataset.state === 'ready'")
            yield p
        finally:
            browser.close()


def _wait_for(page, predicate: str, arg=None, timeout: float = 20.0) -> None:
    """Wait until the JS function ``predicate(arg)`` is truthy (the page's CSP forbids the
    eval() of ``page.wait_for_function``)."""
    deadline = time.monotonic() + timeout
    while not page.evaluate(predicate, arg):
        if time.monotonic() > deadline:
            error = page.evaluate("document.getElementById('error').textContent")
            pytest.fail(f"timed out waiting for {predicate} (error {error!r})")
        page.wait_for_timeout(25)


def _tiles(page) -> list[tuple[int, int, int]]:
    return [tuple(int(g) for g in m.groups()) for u in page.requests if (m := TILE.search(u))]


def test_the_map_draws_the_network_from_the_tiles_of_its_view(page, server, net):
    assert page.evaluate("document.body.dataset.network") == "drawn"
    paths = [u for u in page.requests if "/v1/network" in u]
    assert not any(u.endswith("/v1/network") for u in paths), "the whole network was fetched"
    tiles = _tiles(page)
    zoom = page.evaluate("window.vpcro.map.getZoom()")
    assert tiles and {z for z, _, _ in tiles} == {round(zoom)}
    assert len(tiles) == len(set(tiles)), "a tile was fetched twice"
    count = "() => window.vpcro.networkTiles.roads()"
    roads = page.evaluate(count)
    assert roads > 100
    # Zoomed out to a region: its motorways and trunk roads only, fewer roads.
    page.evaluate("window.vpcro.map.setZoom(8, {animate: false})")
    _wait_for(page, "() => document.body.dataset.network === 'drawn'")
    assert 0 < page.evaluate(count) < roads

    # Zoomed in, the deeper zoom's tiles replace the city's.
    page.evaluate("""() => { const m = window.vpcro.map;
        m.setView(m.getCenter(), Math.min(m.getZoom() + 3, 16), {animate: false}); }""")
    _wait_for(page, "() => document.body.dataset.network === 'drawn'")
    deeper = page.evaluate("Math.round(window.vpcro.map.getZoom())")
    assert any(z == deeper for z, _, _ in _tiles(page))
    # A street's zoom: each direction of each road its own SVG path, once.
    page.evaluate("window.vpcro.map.setZoom(16, {animate: false})")
    _wait_for(page, "() => document.body.dataset.network === 'drawn'")
    lines, paths = page.evaluate("""() => [Object.keys(window.vpcro.network._layers).length,
        document.querySelectorAll('path.vpcro-network').length]""")
    assert lines == paths > 0
    assert not page.errors


def test_two_clicks_on_the_map_route_between_the_nodes_the_service_snaps_them_to(page, net):
    # Two nodes far apart in the view, clicked by pixel: the service snaps each click.
    picked = page.evaluate("""(nodes) => {
        const m = window.vpcro.map, box = m.getContainer().getBoundingClientRect(), out = [];
        for (const [lat, lon] of nodes) {
            const c = m.latLngToContainerPoint([lat, lon]);
            if (c.x < 40 || c.y < 40 || c.x > box.width - 40 || c.y > box.height - 40) continue;
            const hit = document.elementFromPoint(box.left + c.x, box.top + c.y);
            if (!hit || hit.closest('.leaflet-control')) continue;
            out.push([box.left + c.x, box.top + c.y]);
        }
        return out; }""", [[float(net.lat[i]), float(net.lon[i])] for i in range(0, net.n_nodes, 7)])
    assert len(picked) > 2
    a = picked[0]
    b = max(picked, key=lambda p: (p[0] - a[0]) ** 2 + (p[1] - a[1]) ** 2)
    # Where Leaflet puts the clicks (before the map zooms to the routes).
    clicked = page.evaluate("""(pts) => pts.map(([x, y]) => {
        const m = window.vpcro.map, box = m.getContainer().getBoundingClientRect();
        const ll = m.containerPointToLatLng([x - box.left, y - box.top]);
        return [ll.lng, ll.lat]; })""", [a, b])
    page.mouse.click(*a)
    page.wait_for_timeout(450)
    page.mouse.click(*b)
    _wait_for(page, "() => document.body.dataset.state === 'routed'")
    answer = page.evaluate("window.vpcro.lastResponse")
    for end, (lon, lat) in zip(("origin", "destination"), clicked):
        idx, metres = net.nearest_node(lon, lat)
        assert answer[end]["node"] == net.node_ids[idx]
        assert answer[end]["snapped_m"] == pytest.approx(metres, abs=0.5)
    assert page.locator("path.vpcro-route").count() == 3
    assert not page.errors
