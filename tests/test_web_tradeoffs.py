"""End to end: the map's money-against-time choice, in a real (headless) Chromium against a
real ``vpcro serve`` of the shipped Porto network (which has tolled motorways).

The routes no other beats in both money and time are drawn as labelled alternatives; the value
of time picks among them in the page, with no new request; the route picked shows its tolls
and its turn list, in the units the driver chose. Skipped when Playwright or /usr/bin/chromium
is missing, unless ``VPCRO_REQUIRE_BROWSER=1``.
"""

from __future__ import annotations

import json
import random
import re
from pathlib import Path

import pytest

from browser import require_browser

require_browser("fastapi", "uvicorn")

from servers import serving  # noqa: E402
from test_web_e2e import PHONE, _wait_for, _wait_routed, browser, page, phone  # noqa: E402,F401
from test_web_my_vehicle import drive, upload, wait_calibrated  # noqa: E402,F401

VEHICLE = "CV"
SCREENSHOT = Path("/tmp/vpcro-web-tradeoffs.png")
PHONE_SCREENSHOT = Path("/tmp/vpcro-web-tradeoffs-phone.png")
OBJECTIVES = ["distance", "time", "cost", "pareto"]


@pytest.fixture(scope="module")
def porto():
    """A ``vpcro serve`` on the shipped Porto network (its ``Server``)."""
    with serving(env={"VPCRO_NETWORK": "porto"}) as s:
        yield s


@pytest.fixture(scope="module")
def network(porto) -> dict:
    status, doc = porto.call("GET", "/v1/network")
    assert status == 200
    return doc


@pytest.fixture(scope="module")
def trip(porto, network) -> dict:
    """A trip whose Pareto set has three to eight routes, the cheapest toll-free and a faster
    one tolled: ``{origin, destination}`` as ``{node, lat, lon}``."""
    nodes = {}
    for f in network["features"]:
        (lon0, lat0), (lon1, lat1) = f["geometry"]["coordinates"][0], f["geometry"]["coordinates"][-1]
        nodes.setdefault(f["properties"]["from"], (lat0, lon0))
        nodes.setdefault(f["properties"]["to"], (lat1, lon1))
    ids = sorted(nodes)
    rng = random.Random(7)
    for _ in range(300):
        a, b = rng.choice(ids), rng.choice(ids)
        status, answer = porto.call("POST", "/v1/route", {"origin": a, "destination": b,
                                                          "vehicle": VEHICLE, "objectives": OBJECTIVES})
        if status != 200 or answer["origin"]["node"] == answer["destination"]["node"]:
            continue
        tolls = [f["properties"]["toll_usd"] for f in answer["pareto"]["routes"]]
        if 3 <= len(tolls) <= 8 and tolls[0] == 0 and max(tolls) > 0:
            return {"origin": {"node": a, "lat": nodes[a][0], "lon": nodes[a][1]},
                    "destination": {"node": b, "lat": nodes[b][0], "lon": nodes[b][1]}}
    pytest.fail("no trip of the Porto network has a toll-free cheapest route and a tolled faster one")


@pytest.fixture(scope="module")
def server(porto) -> str:
    """The origin the map's ``page`` and ``phone`` (from test_web_e2e) open: Porto's server."""
    return porto.url


_FIRE = "([lat, lon]) => { window.vpcro.map.fire('click', {latlng: L.latLng(lat, lon)}); }"


def _route(page, trip: dict) -> dict:
    """Click the trip's two ends; the answer once the page has drawn it."""
    for end in ("origin", "destination"):
        page.evaluate(_FIRE, [trip[end]["lat"], trip[end]["lon"]])
        page.wait_for_timeout(450)  # longer than the page waits to tell a click from a double
    return _wait_routed(page, VEHICLE, 0.9)


def _route_posts(page) -> int:
    return sum(u.endswith("/v1/route") for u in page.record.requests)


def _set_value_of_time(page, v: int) -> dict:
    """The slider moved to ``v`` $/h, as dragging it does; what the page then chose."""
    return page.evaluate("""(v) => { const s = document.getElementById('value-of-time');
        s.value = String(v); s.dispatchEvent(new Event('input', {bubbles: true}));
        return window.vpcro.choice; }""", v)


def _choice_row(page) -> dict:
    return page.evaluate("""() => { const row = document.querySelector('#choice tr');
        const cell = (f) => row.querySelector(`[data-field="${f}"]`);
        return {cost: Number(cell('cost_usd').dataset.value), time: Number(cell('time_h').dataset.value),
                distance: Number(cell('distance_mi').dataset.value),
                toll: cell('toll_usd') ? Number(cell('toll_usd').dataset.value) : 0,
                note: row.querySelector('.choice-note').textContent}; }""")


def _turns_shown(page) -> list[list[str]]:
    return page.evaluate("""() => [...document.querySelectorAll('#turn-list li')].map((li) => [
        li.querySelector('.turn-text').textContent,
        (li.querySelector('.turn-distance') || {textContent: ''}).textContent])""")


def _want_turns(feature: dict) -> list[list[str]]:
    return [[t["instruction"], "" if t["maneuver"] == "arrive" else t["distance_text"]]
            for t in feature["properties"]["turns"]]


_LABELS_APART = """() => {
    const shown = [...document.querySelectorAll('.vpcro-alt-label')].filter((el) => el.offsetParent)
        .map((el) => [el, el.getBoundingClientRect()]);
    const apart = shown.every(([, a], i) => shown.slice(i + 1).every(([, b]) =>
        a.right <= b.left || b.right <= a.left || a.bottom <= b.top || b.bottom <= a.top));
    return apart && shown.some(([el]) => el.classList.contains('is-chosen'));
}"""


def test_the_page_labels_alternatives_apart_as_the_service_does(page):
    from vpcro.core.tradeoffs import minutes_and_money_labels

    # Both "+9 min, -$0.03", and one apart; then the fastest.
    figures = [(8.64, 0.0312), (9.21, 0.0284), (3.0, 0.5), (0.051, 0.00412), (0.049, 0.00408)]
    routes = [{"properties": {"extra_minutes": m, "saving_usd": usd, "fastest": False}}
              for m, usd in figures] + [{"properties": {"extra_minutes": 0, "saving_usd": 0,
                                                        "fastest": True}}]
    made = page.evaluate("(routes) => window.vpcro.alternativeLabels(routes)", routes)
    assert made == [*minutes_and_money_labels(figures), "fastest"]
    # The service's labels are kept; any alike are told apart by their order.
    for r, label in zip(routes, ["+9 min, -$0.03", "+9 min, -$0.03", "x", "y", "z", "fastest"]):
        r["properties"]["label"] = label
    assert page.evaluate("(routes) => window.vpcro.alternativeLabels(routes)", routes)[:2] == [
        "+9 min, -$0.03", "+9 min, -$0.03 (2)"]


def test_the_alternatives_are_drawn_labelled_and_the_value_of_time_picks_among_them(page, porto, trip):
    answer = _route(page, trip)
    routes = answer["pareto"]["routes"]
    n = len(routes)
    assert page.locator("path.vpcro-alt").count() == n
    labels = page.locator(".vpcro-alt-label").all_inner_texts()
    assert labels == [f["properties"]["label"] for f in routes]
    assert labels[-1] == "fastest" and all(re.fullmatch(r"\+[0-9.]+ (min|s), -\$[0-9.]+", t) for t in labels[:-1])
    assert page.locator("#alternatives button.alt").count() == n
    # The labels on the map never cover one another; the chosen route's is always shown.
    _wait_for(page, _LABELS_APART)
    # The three strategies are still drawn and compared as before.
    assert page.locator("path.vpcro-route").count() == 3
    assert page.locator("#results tbody tr").count() == 3

    # At $0/h the pick is the cheapest; every whole value of time up to $60/h picks the route of
    # least money + v x hours, with no new request.
    posts = _route_posts(page)
    assert page.evaluate("window.vpcro.choice.index") == 0
    picked = set()
    for v in range(0, 61):
        choice = _set_value_of_time(page, v)
        cost = [f["properties"]["cost_usd"] + v * f["properties"]["time_h"] for f in routes]
        k = choice["index"]
        assert cost[k] <= min(cost) + 1e-9, (v, k, cost)
        picked.add(k)
        if v % 10 == 0:
            row, p = _choice_row(page), routes[k]["properties"]
            assert row["cost"] == pytest.approx(p["cost_usd"], rel=1e-12)
            assert row["time"] == pytest.approx(p["time_h"], rel=1e-12)
            assert row["note"] == p["label"]
            assert _turns_shown(page) == _want_turns(routes[k])
            assert page.inner_text("#value-of-time-text") == f"${v}/h"
            assert page.get_attribute(f'#alternatives button[data-index="{k}"]', "aria-pressed") == "true"
    assert len(picked) >= 2, "the slider never changed the pick"
    _wait_for(page, _LABELS_APART)
    assert _route_posts(page) == posts, "the slider sent a request"

    # The keyboard moves the slider a dollar at a time.
    _set_value_of_time(page, 0)
    page.focus("#value-of-time")
    page.keyboard.press("ArrowRight")
    assert page.input_value("#value-of-time") == "1"

    # A click on a route's label picks that route, without a new request or a new point.
    target = n - 2
    page.evaluate("(k) => document.querySelector(`.vpcro-alt-label[data-index=\"${k}\"]`).click()", target)
    assert page.evaluate("window.vpcro.choice.index") == target
    assert page.get_attribute(f'.vpcro-alt-label[data-index="{target}"]', "class").endswith("is-chosen")
    assert _choice_row(page)["cost"] == pytest.approx(routes[target]["properties"]["cost_usd"])
    # The slider moved to a value of time at which that route is the pick.
    v = int(page.input_value("#value-of-time"))
    cost = [f["properties"]["cost_usd"] + v * f["properties"]["time_h"] for f in routes]
    assert cost[target] <= min(cost) + 1e-9 or v == 60
    page.wait_for_timeout(400)
    assert page.evaluate("document.body.dataset.state") == "routed"
    assert page.locator(".vpcro-pin").count() == 2
    assert _route_posts(page) == posts

    # The answer is the service's for the same trip.
    status, direct = porto.call("POST", "/v1/route", {
        "origin": answer["origin"]["node"], "destination": answer["destination"]["node"],
        "vehicle": VEHICLE, "objectives": OBJECTIVES})
    assert status == 200
    assert [f["properties"]["cost_usd"] for f in direct["pareto"]["routes"]] == [
        f["properties"]["cost_usd"] for f in routes]
    page.screenshot(path=str(SCREENSHOT))
    page.record.check_clean(porto.url)


def _toll_runs(network: dict, nodes: list) -> int:
    """How many stretches of consecutive tolled segments a route drives, by the network."""
    tolled = {(f["properties"]["from"], f["properties"]["to"]) for f in network["features"]
              if f["properties"].get("toll")}
    runs, inside = 0, False
    for a, b in zip(nodes, nodes[1:]):
        now = (a, b) in tolled
        runs += now and not inside
        inside = now
    return runs


def test_tolls_are_in_the_cost_on_the_map_and_sourced(page, porto, network, trip):
    answer = _route(page, trip)
    for name, feature in answer["routes"].items():
        toll = feature["properties"]["toll_usd"]
        cell = page.locator(f'#results tr[data-objective="{name}"] [data-field="toll_usd"]')
        if toll > 0:
            assert float(cell.get_attribute("data-value")) == pytest.approx(toll, rel=1e-12)
            assert cell.inner_text() == f"toll {toll:.2f}"
        else:
            assert cell.count() == 0
    routes = answer["pareto"]["routes"]
    # The cheapest route is toll-free: nothing is drawn as tolled; a tolled one is drawn so.
    assert routes[0]["properties"]["toll_usd"] == 0
    assert page.locator("path.vpcro-toll").count() == 0
    k = next(k for k, f in enumerate(routes) if f["properties"]["toll_usd"] > 0)
    page.click(f'#alternatives button[data-index="{k}"]')
    # The service's stretches are the route's runs of the network's tolled segments, and the
    # page draws each one, over the route's own points.
    stretches = routes[k]["properties"]["toll_stretches"]
    want = _toll_runs(network, routes[k]["properties"]["nodes"])
    assert want > 0 and len(stretches) == want
    assert page.locator("path.vpcro-toll").count() == want
    assert page.locator("path.vpcro-toll-casing").count() == want
    drawn = page.evaluate("window.vpcro.tollLines()")
    line = [[lat, lon] for lon, lat, *_ in routes[k]["geometry"]["coordinates"]]
    assert drawn == [line[a:b + 1] for a, b in (r["coordinates"] for r in stretches)]
    assert _choice_row(page)["toll"] == pytest.approx(routes[k]["properties"]["toll_usd"])
    dash = page.evaluate("getComputedStyle(document.querySelector('path.vpcro-toll')).strokeDasharray")
    assert dash != "none"
    # The network's metadata counts its tolled segments, as its features mark them.
    assert network["metadata"]["tolled_segments"] == sum(
        bool(f["properties"].get("toll")) for f in network["features"]) > 0
    # The rate and where it comes from, as the network and the answer say.
    rate = network["metadata"]["toll_rate"]
    text = page.inner_text("#tolls")
    assert f"${rate['usd_per_mi']}/mi" in text
    assert rate["source"] in text and answer["toll_rate_source"] in text
    page.record.check_clean(porto.url)


def test_the_turn_list_follows_the_units_switch_and_remembers_it(page, porto, trip):
    posts = []
    page.on("request", lambda r: posts.append(json.loads(r.post_data))
            if r.url.endswith("/v1/route") else None)
    answer = _route(page, trip)
    cheapest = answer["pareto"]["routes"][0]
    # The network's own units (Porto's: metric) until the driver picks others.
    assert cheapest["properties"]["units"] == "metric"
    assert page.is_checked('input[name="units"][value="metric"]')
    assert "units" not in posts[-1]
    assert _turns_shown(page) == _want_turns(cheapest)
    assert page.inner_text("#distance-unit") == "km"
    km = page.inner_text('#results tr[data-objective="cost"] td[data-field="distance_mi"]')
    assert km == f"{answer['routes']['cost']['properties']['distance_mi'] * 1.609344:.2f}"
    by_class = answer["routes"]["cost"]["properties"]["distance_by_traffic_mi"]

    def note(unit: str, factor: float) -> str:
        return (" · ".join(f"{k} {by_class.get(k, 0) * factor:.2f}"
                           for k in ("low", "average", "heavy")) + f" {unit}")

    assert note("km", 1.609344) in page.inner_text("#route-notes .note-cost")

    count = len(posts)
    page.check('input[name="units"][value="imperial"]')
    assert len(posts) == count, "the units switch sent a request: the page reformats"
    status, imperial = page.evaluate("""(body) => fetch('/v1/route', {method: 'POST',
        headers: {'Content-Type': 'application/json'}, body: JSON.stringify(body)})
        .then(async (r) => [r.status, await r.json()])""", {
        "origin": answer["origin"]["node"], "destination": answer["destination"]["node"],
        "vehicle": VEHICLE, "objectives": OBJECTIVES, "units": "imperial"})
    assert status == 200
    assert _turns_shown(page) == _want_turns(imperial["pareto"]["routes"][0])
    assert any(d.endswith(" mi") for _, d in _turns_shown(page))
    assert page.inner_text("#distance-unit") == "mi"
    miles = page.inner_text('#results tr[data-objective="cost"] td[data-field="distance_mi"]')
    assert miles == f"{answer['routes']['cost']['properties']['distance_mi']:.2f}"
    assert note("mi", 1.0) in page.inner_text("#route-notes .note-cost")

    # Remembered: a new visit shows imperial and asks the service for it.
    page.reload()
    _wait_for(page, "() => document.body.dataset.state === 'ready'")
    posts.clear()
    _route(page, trip)
    assert posts[-1]["units"] == "imperial"
    assert page.is_checked('input[name="units"][value="imperial"]')
    chosen = page.evaluate("window.vpcro.choice.index")
    shown = page.evaluate("window.vpcro.lastResponse")["pareto"]["routes"][chosen]
    assert shown["properties"]["units"] == "imperial"
    assert _turns_shown(page) == _want_turns(shown)


_REACHABLE = """() => {
    // Each new control, once scrolled to in the bottom sheet: inside the screen and the sheet,
    // and the element a tap on its middle lands on.
    const panel = document.getElementById('panel'), out = {};
    for (const sel of ['#value-of-time', '#alternatives button.alt', 'input[name="units"][value="metric"]',
                       '#turn-list li:last-child', '#choice tr']) {
        const el = document.querySelector(sel);
        el.scrollIntoView({block: 'nearest'});
        const r = el.getBoundingClientRect(), p = panel.getBoundingClientRect();
        const hit = document.elementFromPoint(r.left + r.width / 2, r.top + r.height / 2);
        out[sel] = {inSheet: r.top >= p.top - 1 && r.bottom <= p.bottom + 1 && r.left >= 0
                    && r.right <= window.innerWidth, hit: !!hit && (hit === el || el.contains(hit)
                    || hit.contains(el) || (hit.closest('label') && hit.closest('label').contains(el)))};
    }
    const se = document.scrollingElement;
    out.page = {scrollW: se.scrollWidth, scrollH: se.scrollHeight, panelW: panel.scrollWidth,
                panelClientW: panel.clientWidth};
    return out;
}"""


def test_on_a_phone_the_choice_fits_and_every_part_is_reachable(phone, porto, trip):
    answer = _route(phone, trip)
    n = len(answer["pareto"]["routes"])
    phone.wait_for_timeout(600)
    phone.screenshot(path=str(PHONE_SCREENSHOT))
    assert phone.locator("#results").is_visible()
    got = phone.evaluate(_REACHABLE)
    page_box = got.pop("page")
    assert page_box["panelW"] <= page_box["panelClientW"], f"the sheet scrolls sideways: {page_box}"
    for sel, where in got.items():
        assert where["inSheet"] and where["hit"], (sel, where)
    # A tap on the slider's track moves it; a tap on an alternative picks it.
    box = phone.locator("#value-of-time").bounding_box()
    phone.touchscreen.tap(box["x"] + box["width"] * 0.95, box["y"] + box["height"] / 2)
    assert int(phone.input_value("#value-of-time")) > 40
    phone.locator('#alternatives button.alt[data-index="0"]').tap()
    assert phone.evaluate("window.vpcro.choice.index") == 0
    assert phone.inner_text("#distance-unit") == "km"  # Porto's own units
    phone.locator('input[name="units"][value="imperial"]').tap()
    assert phone.inner_text("#distance-unit") == "mi"
    assert phone.locator("#alternatives button.alt").count() == n
    se = phone.evaluate("[document.scrollingElement.scrollWidth, document.scrollingElement.scrollHeight]")
    assert se[0] <= PHONE["width"] and se[1] <= PHONE["height"], "the page itself scrolls"
    phone.record.check_clean(porto.url)


#: The page's panels, one above the other in the sidebar (or the phone's sheet).
PANELS = ("#controls", "#my-vehicle", "#results", "#tradeoff", "#turns", "#tolls")


def _boxes(page) -> dict:
    """Each shown panel's box in the panel's scrolled content (its position as laid out)."""
    return page.evaluate("""(sels) => { const panel = document.getElementById('panel');
        const top = panel.getBoundingClientRect().top - panel.scrollTop;
        return Object.fromEntries(sels.map((s) => [s, document.querySelector(s)])
          .filter(([, el]) => el && el.offsetParent !== null)
          .map(([s, el]) => { const r = el.getBoundingClientRect();
            return [s, {left: r.left, right: r.right, top: r.top - top, bottom: r.bottom - top}]; })); }""",
        list(PANELS))


@pytest.mark.parametrize("screen", ["page", "phone"])
def test_my_vehicle_the_choice_and_the_tiles_share_the_page(screen, request, porto, trip):
    tab = request.getfixturevalue(screen)
    upload(tab, "drive.csv", request.getfixturevalue("drive"))
    wait_calibrated(tab, "CV-obd")
    for end in ("origin", "destination"):
        tab.evaluate(_FIRE, [trip[end]["lat"], trip[end]["lon"]])
        tab.wait_for_timeout(450)
    answer = _wait_routed(tab, "CV-obd", 0.9)
    assert not any(u.endswith("/v1/network") for u in tab.record.requests)
    routes = answer["pareto"]["routes"]
    tolled = [k for k, f in enumerate(routes) if f["properties"]["toll_stretches"]]
    assert tolled and len(routes) > 1  # the calibrated car's choice has a tolled route too
    tab.click(f'#alternatives button[data-index="{tolled[0]}"]')
    assert tab.locator("path.vpcro-toll").count() == len(
        routes[tolled[0]]["properties"]["toll_stretches"])
    assert "Tolls:" in tab.inner_text("#tolls")
    # The panels follow one another without covering each other, within the screen's width.
    boxes = sorted(_boxes(tab).values(), key=lambda b: b["top"])
    assert len(boxes) >= 5
    for upper, lower in zip(boxes, boxes[1:]):
        assert upper["bottom"] <= lower["top"] + 0.5
    width = tab.evaluate("document.documentElement.clientWidth")
    assert all(b["left"] >= 0 and b["right"] <= width + 0.5 for b in boxes)
    tab.screenshot(path=f"/tmp/vpcro-web-together-{screen}.png")
    tab.evaluate("document.getElementById('my-vehicle').scrollIntoView()")
    tab.screenshot(path=f"/tmp/vpcro-web-together-{screen}-vehicle.png")
    tab.record.check_clean(porto.url)
