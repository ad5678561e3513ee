"""Money against time in the routing service: ``POST /v1/route`` and ``POST /v1/batch`` give the
library's Pareto set, value-of-time route and cheapest route within a time allowance, to the
last bit; which route each value of time picks; the fields' ranges and their 422s; the work a
Pareto search is counted as; the OpenAPI document."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("fastapi")
from fastapi.testclient import TestClient  # noqa: E402

import vpcro  # noqa: E402
from vpcro import _checks  # noqa: E402
from vpcro.core import pareto  # noqa: E402
from vpcro.service import ServiceConfig, create_app  # noqa: E402
from vpcro.service.engine import SEARCHES, RoutingEngine  # noqa: E402
from vpcro.core.tradeoffs import (  # noqa: E402
    distinct_texts, minutes_and_money_labels, minutes_and_money_text)
from vpcro.service.schemas import RouteRequest, RouteResponse  # noqa: E402

from test_service_api import CITY, client, far_pair  # noqa: E402,F401 (the fixture)

FIGURES = ("cost_usd", "time_h", "distance_mi", "electricity_kwh", "gasoline_gal", "toll_usd",
           "feasible", "nodes")


def body(**fields) -> dict:
    o, d = far_pair(CITY)
    return {"origin": o, "destination": d, "vehicle": "PHEV20", "soc": 0.3, **fields}


def same_route(props: dict, route: vpcro.Route) -> None:
    for key in FIGURES:
        assert props[key] == getattr(route, key), key


def one_line_422(resp) -> str:
    assert resp.status_code == 422, resp.text
    doc = resp.json()
    assert set(doc) == {"error", "detail"} and "\n" not in doc["detail"], doc
    return doc["detail"]


@pytest.mark.parametrize("vehicle,soc", [("CV", 0.9), ("PHEV20", 0.3), ("BEV100", 0.9)])
def test_the_pareto_set_and_the_picked_routes_are_the_librarys(client, vehicle, soc):
    resp = client.post("/v1/route", json=body(
        vehicle=vehicle, soc=soc, objectives=["cost", "pareto"], value_of_time=15.0,
        max_extra_time_min=4.0, units="metric"))
    assert resp.status_code == 200, resp.text
    doc = resp.json()
    RouteResponse.model_validate(doc)
    o, d = far_pair(CITY)
    s = pareto.pareto_routes(CITY, o, d, vehicle, soc=soc)
    assert list(doc["routes"]) == ["cost", "value_of_time", "within"]
    assert doc["value_of_time"] == 15.0
    vot, within = doc["routes"]["value_of_time"], doc["routes"]["within"]
    assert vot["properties"]["objective"] == "value_of_time"
    assert within["properties"]["objective"] == "within"
    same_route(vot["properties"], s.for_value_of_time(15.0))
    same_route(within["properties"], s.within(extra_minutes=4.0))
    same_route(within["properties"],
               pareto.cheapest_within(CITY, o, d, vehicle, soc=soc, extra_minutes=4.0))
    got = doc["pareto"]
    assert (got["size"], got["thinned"], got["truncated"], got["feasible"]) == (
        s.size, s.thinned, s.truncated, s.feasible)
    assert len(got["routes"]) == len(s.routes)
    fastest = s.fastest
    labels = minutes_and_money_labels([(60.0 * (r.time_h - fastest.time_h),
                                        fastest.cost_usd - r.cost_usd) for r in s.routes[:-1]])
    for k, (feature, route) in enumerate(zip(got["routes"], s.routes)):
        props = feature["properties"]
        same_route(props, route)
        assert props["objective"] == "pareto" and props["turns"]  # the usual properties
        assert props["extra_minutes"] == 60.0 * (route.time_h - fastest.time_h)
        assert props["saving_usd"] == fastest.cost_usd - route.cost_usd
        assert (props["cheapest"], props["fastest"]) == (k == 0, k == len(s.routes) - 1)
        assert props["label"] == ("fastest" if props["fastest"] else labels[k])
        assert feature["geometry"]["coordinates"] == route.geometry()
    assert [[r["from_usd_per_h"], r["to_usd_per_h"], r["route"]]
            for r in got["value_of_time_ranges"]] == [list(r) for r in
                                                       s.value_of_time_ranges()]


def test_a_slider_over_the_ranges_picks_what_the_library_picks(client):
    doc = client.post("/v1/route", json=body(objectives=["pareto"])).json()
    o, d = far_pair(CITY)
    s = pareto.pareto_routes(CITY, o, d, "PHEV20", soc=0.3)
    ranges = doc["pareto"]["value_of_time_ranges"]
    assert ranges[0]["from_usd_per_h"] == 0.0 and ranges[-1]["to_usd_per_h"] is None
    for v in np.linspace(0.0, _checks.VALUE_OF_TIME.high, 401):
        k = next(r["route"] for r in ranges if r["from_usd_per_h"] <= v
                 and (r["to_usd_per_h"] is None or v < r["to_usd_per_h"]))
        picked = s.for_value_of_time(float(v))
        same_route(doc["pareto"]["routes"][k]["properties"], picked)


def test_the_pareto_set_alone_gives_no_strategy_route(client):
    doc = client.post("/v1/route", json=body(objectives=["pareto"])).json()
    assert doc["routes"] == {} and doc["savings"] == {} and doc["pareto"]["routes"]
    assert doc["value_of_time"] == 0.0


def test_without_the_fields_the_answer_is_as_before(client):
    doc = client.post("/v1/route", json=body()).json()
    assert list(doc["routes"]) == ["distance", "time", "cost"]
    assert doc["pareto"] is None and doc["value_of_time"] == 0.0


def test_an_allowance_in_percent(client):
    doc = client.post("/v1/route", json=body(max_extra_time_pct=10.0)).json()
    o, d = far_pair(CITY)
    same_route(doc["routes"]["within"]["properties"],
               pareto.cheapest_within(CITY, o, d, "PHEV20", soc=0.3, extra_percent=10.0))
    assert "value_of_time" not in doc["routes"] and doc["pareto"] is None


def test_batch_items_take_the_same_fields(client):
    items = [body(vehicle="CV", soc=0.9, value_of_time=30.0),
             body(objectives=["pareto"], max_extra_time_min=2.0),
             body(value_of_time=500.0)]
    resp = client.post("/v1/batch", json={"items": items})
    assert resp.status_code == 200, resp.text
    first, second, third = resp.json()["results"]
    alone = [client.post("/v1/route", json=item).json() for item in items[:2]]
    for got, expected in zip((first, second), alone):
        assert got["ok"]
        assert {k: f["properties"]["cost_usd"] for k, f in got["result"]["routes"].items()} \
            == {k: f["properties"]["cost_usd"] for k, f in expected["routes"].items()}
    assert second["result"]["pareto"]["size"] == alone[1]["pareto"]["size"]
    assert not third["ok"] and third["status"] == 422
    assert third["error"]["detail"].startswith("value_of_time:")


@pytest.mark.parametrize("fields, named", [
    ({"value_of_time": 200.5}, "value_of_time"),
    ({"value_of_time": -1}, "value_of_time"),
    ({"value_of_time": "15"}, "value_of_time"),
    ({"max_extra_time_min": 601}, "max_extra_time_min"),
    ({"max_extra_time_min": -0.5}, "max_extra_time_min"),
    ({"max_extra_time_pct": 1000.5}, "max_extra_time_pct"),
    ({"objectives": ["pareto", "money"]}, "objectives"),
])
def test_a_bad_value_is_a_one_line_422_naming_its_field(client, fields, named):
    detail = one_line_422(client.post("/v1/route", json=body(**fields)))
    assert detail.startswith(f"{named}") and named in detail, detail


def test_both_allowances_are_a_422_naming_both(client):
    detail = one_line_422(client.post("/v1/route", json=body(max_extra_time_min=3.0,
                                                             max_extra_time_pct=5.0)))
    assert "max_extra_time_min" in detail and "max_extra_time_pct" in detail


def test_the_ranges_are_the_cli_s():
    from vpcro.cli.tradeoffs import EXTRA_MINUTES, VALUE_OF_TIME
    from vpcro.study.timevalue import MAX_STUDY_VALUE_OF_TIME

    assert VALUE_OF_TIME is _checks.VALUE_OF_TIME and EXTRA_MINUTES is _checks.EXTRA_MINUTES
    assert VALUE_OF_TIME.high == MAX_STUDY_VALUE_OF_TIME
    for value in (0.0, 200.0, 600.0):
        for field, valid in (("value_of_time", _checks.VALUE_OF_TIME),
                             ("max_extra_time_min", _checks.EXTRA_MINUTES),
                             ("max_extra_time_pct", _checks.EXTRA_PERCENT)):
            try:
                RouteRequest(**body(**{field: value}))
                accepted = True
            except ValueError:
                accepted = False
            assert accepted == valid.contains(value), (field, value)


def test_a_pareto_search_counts_as_its_label_cap(library):
    engine = RoutingEngine(CITY, library)
    plain = RouteRequest(**body(objectives=["cost"]))
    assert engine.work(plain) == SEARCHES["cost"] * CITY.n_segments
    cap = pareto.DEFAULT_MAX_LABELS_PER_NODE
    assert SEARCHES["pareto"] == cap
    for fields, searches in (({"objectives": ["cost", "pareto"]}, 1),
                             ({"objectives": ["cost"], "value_of_time": 5.0}, 2),
                             ({"objectives": ["cost", "pareto"], "value_of_time": 5.0,
                               "max_extra_time_pct": 5.0}, 3)):
        req = RouteRequest(**body(**fields))
        assert engine.work(req) == (SEARCHES["cost"] + searches * cap) * CITY.n_segments
        assert not engine.answers_quickly(req)


def test_a_batch_of_pareto_searches_beyond_the_work_limit_is_a_413(library):
    app = create_app(ServiceConfig(max_work=2 * SEARCHES["pareto"] * CITY.n_segments))
    with TestClient(app) as c:
        resp = c.post("/v1/batch", json={"items": [body(objectives=["pareto"])] * 3})
        assert resp.status_code == 413 and resp.json()["error"] == "too_much_work"
        assert "\n" not in resp.json()["detail"]
        ok = c.post("/v1/batch", json={"items": [body(objectives=["cost"])] * 3})
        assert ok.status_code == 200


def test_the_openapi_document_describes_the_fields(client):
    spec = client.get("/openapi.json").json()
    schemas = spec["components"]["schemas"]
    req = schemas["RouteRequest"]["properties"]
    for field, valid in (("value_of_time", _checks.VALUE_OF_TIME),
                         ("max_extra_time_min", _checks.EXTRA_MINUTES),
                         ("max_extra_time_pct", _checks.EXTRA_PERCENT)):
        number = next(o for o in [req[field], *req[field].get("anyOf", ())]
                      if o.get("type") == "number")
        assert (number["minimum"], number["maximum"]) == (valid.low, valid.high), field
        assert req[field].get("description") or number.get("description"), field
    assert "pareto" in str(req["objectives"])
    out = schemas["RouteResponse"]["properties"]
    assert {"pareto", "value_of_time"} <= set(out)
    assert {"size", "thinned", "truncated", "feasible", "routes", "value_of_time_ranges"} <= set(
        schemas["ParetoOut"]["properties"])
    assert {"extra_minutes", "saving_usd", "cheapest", "fastest", "label"} <= set(
        schemas["ParetoRouteProperties"]["properties"])


@pytest.fixture(scope="module")
def porto_client() -> TestClient:
    return TestClient(create_app(ServiceConfig(network="porto")))


@pytest.mark.parametrize("soc", [0.9, 0.36, 0.33])  # within, fastest beyond, none within
def test_a_battery_electric_pareto_set_on_porto_with_its_tolls_is_the_librarys(porto_client,
                                                                               soc):
    """Porto's tolls are priced by default: a battery electric vehicle's Pareto set and picked
    routes are answered, the library's at the network's toll rate."""
    o, d = 1218949616, 26122781
    resp = porto_client.post("/v1/route", json={
        "origin": o, "destination": d, "vehicle": "BEV100", "soc": soc,
        "objectives": ["cost", "pareto"], "value_of_time": 15.0, "max_extra_time_min": 4.0})
    assert resp.status_code == 200, resp.text
    doc = resp.json()
    RouteResponse.model_validate(doc)
    net = vpcro.load_network("porto")
    prices = vpcro.Prices(toll_rate_usd_per_mi=net.toll_rate[0])
    assert prices.toll_rate_usd_per_mi > 0
    s = pareto.pareto_routes(net, o, d, "BEV100", soc=soc, prices=prices)
    got = doc["pareto"]
    assert (got["size"], got["feasible"]) == (s.size, s.feasible)
    for feature, route in zip(got["routes"], s.routes, strict=True):
        same_route(feature["properties"], route)
    same_route(doc["routes"]["value_of_time"]["properties"],
               pareto.value_of_time_route(net, o, d, "BEV100", soc=soc, prices=prices,
                                          value_of_time=15.0))
    same_route(doc["routes"]["within"]["properties"],
               pareto.cheapest_within(net, o, d, "BEV100", soc=soc, prices=prices,
                                      extra_minutes=4.0))


@pytest.mark.parametrize("minutes,usd,label", [
    (4.2, 0.314, "+4 min, -$0.31"), (0.96, 1.0, "+1 min, -$1.00"), (0.5, 0.02, "+0.5 min, -$0.02"),
    (0.05, 0.004, "+3 s, -$0.0040"), (0.001, 0.00003, "+1 s, -$0.0000")])
def test_a_pareto_label_never_reads_as_no_difference_in_time(minutes, usd, label):
    assert minutes_and_money_text(minutes, usd) == label


def test_pareto_labels_that_would_read_alike_are_given_more_digits():
    # Both "+9 min, -$0.03" at their own precision.
    alike = [(8.64, 0.0312), (9.21, 0.0284)]
    assert [minutes_and_money_text(*f) for f in alike] == ["+9 min, -$0.03"] * 2
    assert minutes_and_money_labels(alike) == ["+8.6 min, -$0.031", "+9.2 min, -$0.028"]
    # Only the labels alike are given more; a third, apart, keeps its own.
    assert minutes_and_money_labels([*alike, (3.0, 0.5)])[2] == "+3 min, -$0.50"
    # Alike to a tenth of a minute and a tenth of a cent: a digit more again.
    assert minutes_and_money_labels([(8.612, 0.03112), (8.634, 0.03141)]) == [
        "+8.61 min, -$0.0311", "+8.63 min, -$0.0314"]
    # Seconds and hundredths of a cent too.
    assert minutes_and_money_labels([(0.051, 0.00412), (0.049, 0.00408)]) == [
        "+3.1 s, -$0.00412", "+2.9 s, -$0.00408"]


@pytest.mark.parametrize("figures", [
    [(5.0, 0.1)] * 3, [(8.6, 0.03), (8.6, 0.03), (1.0, 1.0)], [(0.0004, 0.0), (0.0004, 0.0)]])
def test_pareto_labels_are_never_alike_even_for_equal_figures(figures):
    labels = minutes_and_money_labels(figures)
    assert len(set(labels)) == len(labels)
    assert labels[1].endswith(" (2)") and not labels[0].endswith(")")
    assert distinct_texts(lambda k, more: "same", 3) == ["same", "same (2)", "same (3)"]
