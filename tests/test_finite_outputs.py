"""Numbers from outside are checked against their documented ranges (``vpcro._checks``,
docs/limits.md), so that every figure computed from them is finite and positive:

* on random networks, vehicles, prices and states of charge anywhere inside the ranges (their
  ends included), every route, tree price and batch row is finite, every non-empty route costs
  something, a connected network always has a route, and every ``to_dict`` is strict JSON;
* a value just outside a range is refused with one ``VpcroError`` naming the field;
* the service's request schemas accept exactly what the library accepts;
* docs/limits.md lists every range, with its interval.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from clirun import run_cli
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError
from repo import ROOT

import vpcro
from vpcro import _checks
from vpcro._checks import Range
from vpcro.core.batch import run_batch
from vpcro.core.endpoints import resolve_endpoint
from vpcro.core.network import SEGMENT_LENGTH_MI, build_network
from vpcro.core.queries import Query
from vpcro.core.compare import compare
from vpcro.core.vehicles import resolve_vehicle
from vpcro.study.pricing import price_trees
from vpcro.core.search import trees
from vpcro.core.traffic import CLASSES, METRES_PER_MILE
from vpcro.core.vehicles import KINDS, Vehicle, check_soc, vehicle_from_dict
from vpcro.core.vocabulary import OBJECTIVES
from vpcro.formats.geojson import network_from_geojson, shipped_network_path
from vpcro.formats.traffic_data import Observations, apply_traffic
from vpcro.service.schemas import PricesIn, RouteRequest, VehicleSpec

GRID = vpcro.load_network(shipped_network_path("example-grid"))
RANGES = {name: value for name, value in vars(_checks).items() if isinstance(value, Range)}


def strict_json(value) -> str:
    return json.dumps(value, allow_nan=False)


def ends(r: Range) -> tuple[float, float]:
    """The smallest and largest values inside a range."""
    low = float(np.nextafter(r.low, math.inf)) if r.low_open else r.low
    high = float(np.nextafter(r.high, -math.inf)) if r.high_open else r.high
    return low, high


def just_outside(r: Range) -> tuple[float, float]:
    """The nearest values outside a range, one at each end."""
    return (r.low if r.low_open else float(np.nextafter(r.low, -math.inf)),
            r.high if r.high_open else float(np.nextafter(r.high, math.inf)))


def inside(r: Range) -> st.SearchStrategy[float]:
    """Values across a range: its ends, and every order of magnitude in it for a range of
    positive numbers (plain uniform values would hardly ever be near the low end)."""
    low, high = ends(r)
    picks = [st.sampled_from([low, high]),
             st.floats(low, high, allow_nan=False, allow_infinity=False)]
    if low > 0:
        picks.append(st.floats(math.log10(low), math.log10(high)).map(
            lambda e: min(max(10.0 ** e, low), high)))
    return st.one_of(picks)


@st.composite
def networks(draw):
    """A strongly connected network (a ring, and some chords) with lengths across the range."""
    n = draw(st.integers(2, 6))
    tail = list(range(n))
    head = [(i + 1) % n for i in range(n)]
    for _ in range(draw(st.integers(0, 6))):
        tail.append(draw(st.integers(0, n - 1)))
        head.append(draw(st.integers(0, n - 1)))
    m = len(tail)
    lengths = draw(st.lists(inside(SEGMENT_LENGTH_MI), min_size=m, max_size=m))
    traffic = draw(st.lists(st.integers(0, len(CLASSES) - 1), min_size=m, max_size=m))
    return build_network([f"n{i}" for i in range(n)], [0.001 * i for i in range(n)], [0.0] * n,
                         tail=tail, head=head, length_mi=lengths, traffic=traffic)


@st.composite
def vehicles(draw):
    kind = draw(st.sampled_from(KINDS))
    raw: dict = {"kind": kind}

    def factors(r):
        return {c: draw(inside(r)) for c in CLASSES}

    if kind != "battery electric":
        raw["mi_per_gal"] = factors(_checks.MI_PER_GAL)
    if kind in ("plug-in hybrid", "battery electric"):
        raw["mi_per_kwh"] = factors(_checks.MI_PER_KWH)
        raw["battery_kwh"] = draw(inside(_checks.BATTERY_KWH))
        raw["target_soc"] = draw(inside(_checks.TARGET_SOC))
    return vehicle_from_dict("V", raw)


prices = st.builds(vpcro.Prices, inside(_checks.ELECTRICITY_USD_PER_KWH),
                   inside(_checks.GASOLINE_USD_PER_GAL))
socs = inside(_checks.SOC)

ROUTE_FIGURES = ("distance_mi", "time_h", "cost_usd", "electricity_kwh", "gasoline_gal",
                 "usable_kwh")


@settings(max_examples=300, deadline=None)
@given(net=networks(), vehicle=vehicles(), prices=prices, soc=socs, data=st.data())
def test_every_route_is_finite_and_costs_something(net, vehicle, prices, soc, data):
    o = data.draw(st.integers(0, net.n_nodes - 1))
    d = data.draw(st.integers(0, net.n_nodes - 1))
    # Connected, so never NoRouteError: no weight overflowed to inf or underflowed to 0.
    comparison = compare(net, net.node_ids[o], net.node_ids[d], vehicle, soc=soc,
                         prices=prices)
    for r in comparison.routes.values():
        for key in ROUTE_FIGURES:
            value = getattr(r, key)
            assert math.isfinite(value) and value >= 0, (key, value)
        if len(r.segments):
            assert r.cost_usd > 0 and r.distance_mi > 0 and r.time_h > 0
            assert r.electricity_kwh + r.gasoline_gal > 0
        assert np.all(np.isfinite(r.segment_cost_usd)) and np.all(r.segment_cost_usd > 0)
    for saving in comparison.savings().values():
        assert all(math.isfinite(v) for v in saving.values())
    strict_json(comparison.to_dict())
    strict_json(comparison.to_feature_collection())


@settings(max_examples=100, deadline=None)
@given(net=networks(), vehicle=vehicles(), prices=prices, soc=socs,
       objective=st.sampled_from(OBJECTIVES))
def test_every_tree_price_is_finite_and_positive(net, vehicle, prices, soc, objective):
    batch = trees(net, range(net.n_nodes), objective, vehicle=vehicle, soc=soc, prices=prices)
    assert np.all(np.isfinite(batch.value))  # connected: every node reached from every origin
    priced = price_trees(batch, vehicle, soc=soc, prices=prices)
    off_diagonal = ~np.eye(net.n_nodes, dtype=bool)
    for key, values in priced.items():
        assert np.all(np.isfinite(values)), key
        if key in ("cost_usd", "distance_mi", "time_h"):
            assert np.all(values[off_diagonal] > 0), key


@settings(max_examples=60, deadline=None)
@given(net=networks(), vehicle=vehicles(), prices=prices, data=st.data())
def test_every_batch_row_is_strict_json(net, vehicle, prices, data):
    n = net.n_nodes
    queries = [Query(net.node_ids[data.draw(st.integers(0, n - 1))],
                     net.node_ids[data.draw(st.integers(0, n - 1))], vehicle,
                     soc=data.draw(socs), objectives=OBJECTIVES, prices=prices)
               for _ in range(3)]
    for row in run_batch(net, queries):
        assert "error" not in row, row["error"]
        strict_json(row)


# --- just outside a range: refused, naming the field --------------------------------------------

CV = {"kind": "conventional", "mi_per_gal": {"low": 50.0, "average": 30.0, "heavy": 20.0}}
BEV = {"kind": "battery electric", "battery_kwh": 50.0,
       "mi_per_kwh": {"low": 4.0, "average": 5.0, "heavy": 3.0}}


def with_field(base: dict, path: str, value) -> dict:
    raw = json.loads(json.dumps(base))
    *outer, last = path.split(".")
    spot = raw
    for key in outer:
        spot = spot[key]
    spot[last] = value
    return raw


def a_segment(**props) -> dict:
    return {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"id": "a"},
         "geometry": {"type": "Point", "coordinates": props.pop("at", [24.9, 60.1])}},
        {"type": "Feature", "properties": {"id": "b"},
         "geometry": {"type": "Point", "coordinates": [24.91, 60.1]}},
        {"type": "Feature", "properties": {"from": "a", "to": "b", "traffic": "low", **props},
         "geometry": {"type": "LineString", "coordinates": [[24.9, 60.1], [24.91, 60.1]]}}]}


def bare_network(**arrays) -> vpcro.Network:
    return build_network(["a", "b"], arrays.get("lon", [0.0, 0.001]), arrays.get("lat", [0.0, 0.0]),
                         tail=[0], head=[1], length_mi=arrays.get("length_mi", [1.0]),
                         traffic=[0])


def traffic_with(argument=None, **props):
    """Apply a speed of 30 km/h to a one-segment network."""
    doc = a_segment(**props)
    net = network_from_geojson(doc)
    obs = Observations(source="data.csv", kind="speed")
    obs.by_segment[0].append((None, 30.0, 1.0))
    return apply_traffic(doc, net, obs, free_flow_kph=argument)


# (the range, what is given the value, the field the message must name)
CHECKED = [
    *[(_checks.MI_PER_GAL, lambda x, c=c: vehicle_from_dict("X", with_field(CV, f"mi_per_gal.{c}",
                                                                            x)),
       f"mi_per_gal.{c}") for c in CLASSES],
    *[(_checks.MI_PER_KWH, lambda x, c=c: vehicle_from_dict("X", with_field(BEV, f"mi_per_kwh.{c}",
                                                                            x)),
       f"mi_per_kwh.{c}") for c in CLASSES],
    (_checks.BATTERY_KWH, lambda x: vehicle_from_dict("X", with_field(BEV, "battery_kwh", x)),
     "battery_kwh"),
    (_checks.TARGET_SOC, lambda x: vehicle_from_dict("X", with_field(BEV, "target_soc", x)),
     "target_soc"),
    *[(_checks.POWER_KW, lambda x, k=k: vehicle_from_dict("X", with_field(CV, k, x)), k)
      for k in ("engine_kw", "motor_kw")],
    (_checks.MASS_KG, lambda x: vehicle_from_dict("X", with_field(CV, "mass_kg", x)), "mass_kg"),
    (_checks.ELECTRICITY_USD_PER_KWH, lambda x: vpcro.Prices(electricity_usd_per_kwh=x),
     "electricity_usd_per_kwh"),
    (_checks.GASOLINE_USD_PER_GAL, lambda x: vpcro.Prices(gasoline_usd_per_gal=x),
     "gasoline_usd_per_gal"),
    (_checks.SOC, lambda x: compare(GRID, "A1", "H8", "PHEV20", soc=x), "soc"),
    (_checks.SOC, lambda x: vpcro.answer(GRID, Query("A1", "H8", "CV", soc=x)), "soc"),
    (_checks.SEGMENT_LENGTH_M, lambda x: network_from_geojson(a_segment(length_m=x)),
     "feature 2: properties.length_m"),
    (SEGMENT_LENGTH_MI, lambda x: bare_network(length_mi=[x]), "length_mi"),
    (_checks.LONGITUDE_DEG, lambda x: network_from_geojson(a_segment(at=[x, 60.1])),
     "feature 0: geometry"),
    (_checks.LATITUDE_DEG, lambda x: network_from_geojson(a_segment(at=[24.9, x])),
     "feature 0: geometry"),
    (_checks.LONGITUDE_DEG, lambda x: bare_network(lon=[x, 0.0]), "lon"),
    (_checks.LATITUDE_DEG, lambda x: bare_network(lat=[x, 0.0]), "lat"),
    (_checks.LONGITUDE_DEG, lambda x: resolve_endpoint(GRID, (x, 0.0)), "lon"),
    (_checks.LATITUDE_DEG, lambda x: resolve_endpoint(GRID, (0.0, x)), "lat"),
    (_checks.ROAD_SPEED_KPH, lambda x: traffic_with(argument=x), "free_flow_kph"),
    (_checks.ROAD_SPEED_KPH, lambda x: traffic_with(free_flow_kph=x),
     "feature 2: properties.free_flow_kph"),
    (_checks.SNAP_DISTANCE_M, lambda x: resolve_endpoint(GRID, "A1", max_snap_m=x), "max_snap_m"),
    (_checks.SNAP_DISTANCE_M, lambda x: next(vpcro.run_queries(GRID, [], max_snap_m=x), None),
     "max_snap_m"),
]


@pytest.mark.parametrize("valid, given_to, field", CHECKED,
                         ids=[f"{c[0].name}-{c[2]}" for c in CHECKED])
def test_values_just_outside_a_range_are_refused_naming_the_field(valid, given_to, field):
    # Arrays (build_network) are numpy's numbers: a boolean among floats is one of them.
    arrays = given_to.__code__.co_names[:1] == ("bare_network",)
    low, high = ends(valid)
    for value in (low, high):
        try:
            given_to(value)
        except vpcro.NoRouteError:
            pass
        except vpcro.TooFarError:
            pass  # in range; only too far from this network
    for value in (*just_outside(valid), math.nan, math.inf, -math.inf, 10 ** 400, "1", None,
                  [1.0], *(() if arrays else (True,))):
        with pytest.raises(vpcro.VpcroError) as info:
            given_to(value)
        message = str(info.value)
        assert field in message and "\n" not in message and len(message) < 300, message


def test_a_vehicle_made_directly_is_checked_too():
    mpg = np.array([50.0, 5e-324, 20.0])
    with pytest.raises(vpcro.VpcroError, match=r"^vehicle 'X': mi_per_gal.average must be"):
        Vehicle("X", "conventional", mpg, None)
    with pytest.raises(vpcro.VpcroError, match=r"^vehicle 'X': target_soc must be a fraction"):
        Vehicle("X", "battery electric", None, np.array([4.0, 5.0, 3.0]), battery_kwh=50.0,
                target_soc=1.0)
    with pytest.raises(vpcro.VpcroError, match=r"battery_kwh"):
        Vehicle("X", "battery electric", None, np.array([4.0, 5.0, 3.0]))
    with pytest.raises(vpcro.VpcroError, match=r"specs"):
        Vehicle("X", "conventional", np.array([50.0, 30.0, 20.0]), None,
                specs={"top_speed": math.inf})
    v = Vehicle("X", "conventional", [50, 30, 20], None)
    assert v.mi_per_gal.dtype == np.float64 and not v.mi_per_gal.flags.writeable


# --- the service accepts what the library accepts -----------------------------------------------

def probes(r: Range) -> list[float]:
    low, high = ends(r)
    return [low, high, *just_outside(r), (low + high) / 2, 0.0, -1.0, 5e-324, 1e308]


def service_accepts(make) -> bool:
    try:
        make()
    except ValidationError:
        return False
    return True


def library_accepts(make) -> bool:
    try:
        make()
    except (vpcro.TooFarError, vpcro.NoRouteError):
        return True  # in range, only not routable here
    except vpcro.VpcroError:
        return False
    return True


def vehicle_pair(base: dict, path: str):
    return (lambda x: VehicleSpec.model_validate(with_field(base, path, x)),
            lambda x: resolve_vehicle(with_field(base, path, x)))


AGREEING = [
    *[(_checks.MI_PER_GAL, *vehicle_pair(CV, f"mi_per_gal.{c}")) for c in CLASSES],
    *[(_checks.MI_PER_KWH, *vehicle_pair(BEV, f"mi_per_kwh.{c}")) for c in CLASSES],
    (_checks.BATTERY_KWH, *vehicle_pair(BEV, "battery_kwh")),
    (_checks.TARGET_SOC, *vehicle_pair(BEV, "target_soc")),
    (_checks.POWER_KW, *vehicle_pair(CV, "engine_kw")),
    (_checks.POWER_KW, *vehicle_pair(CV, "motor_kw")),
    (_checks.MASS_KG, *vehicle_pair(CV, "mass_kg")),
    (_checks.ELECTRICITY_USD_PER_KWH,
     lambda x: PricesIn(electricity_usd_per_kwh=x), lambda x: vpcro.Prices(x, 2.75)),
    (_checks.GASOLINE_USD_PER_GAL,
     lambda x: PricesIn(gasoline_usd_per_gal=x), lambda x: vpcro.Prices(0.114, x)),
    (_checks.SOC, lambda x: RouteRequest(origin="A1", destination="H8", vehicle="CV", soc=x),
     check_soc),
    (_checks.LONGITUDE_DEG,
     lambda x: RouteRequest(origin=[x, 0.0], destination="H8", vehicle="CV"),
     lambda x: resolve_endpoint(GRID, (x, 0.0))),
    (_checks.LATITUDE_DEG,
     lambda x: RouteRequest(origin=[0.0, x], destination="H8", vehicle="CV"),
     lambda x: resolve_endpoint(GRID, (0.0, x))),
]


@pytest.mark.parametrize("valid, service, library", AGREEING,
                         ids=[f"{a[0].name}-{i}" for i, a in enumerate(AGREEING)])
def test_the_service_accepts_exactly_what_the_library_accepts(valid, service, library):
    for value in probes(valid):
        assert service_accepts(lambda: service(value)) == library_accepts(lambda: library(value)) \
            == valid.contains(value), value


# --- docs/limits.md ---------------------------------------------------------------------------

def test_limits_doc_lists_every_range_with_its_interval():
    doc = (ROOT / "docs" / "limits.md").read_text(encoding="utf-8")
    rows = {m.group(1): m.group(0) for m in re.finditer(r"^\|\s*`(\w+)`.*$", doc, re.M)}
    for name, r in RANGES.items():
        assert name in rows, f"docs/limits.md has no row for _checks.{name}"
        assert f"`{r.name}`" in rows[name] and r.interval() in rows[name], (
            f"docs/limits.md's row for {name} must give `{r.name}` and {r.interval()}")


def test_the_doc_gives_the_size_limits_as_the_code_has_them():
    from vpcro._io import MAX_TEXT_BYTES
    from vpcro.core.network import MAX_NODE_ID_CHARS
    from vpcro.core.vehicles import MAX_VEHICLE_FILE_BYTES
    from vpcro.formats.geojson import MAX_NETWORK_BYTES
    from vpcro.service.app import ServiceConfig
    from vpcro.service.schemas import MAX_BATCH_ITEMS, MAX_LOG_CHARS

    doc = (ROOT / "docs" / "limits.md").read_text(encoding="utf-8")
    for name, value in (("MAX_NETWORK_BYTES", f"{MAX_NETWORK_BYTES >> 20:,} MiB"),
                        ("MAX_VEHICLE_FILE_BYTES", f"{MAX_VEHICLE_FILE_BYTES >> 20:,} MiB"),
                        ("MAX_TEXT_BYTES", f"{MAX_TEXT_BYTES >> 20:,} MiB"),
                        ("MAX_NODE_ID_CHARS", f"{MAX_NODE_ID_CHARS}"),
                        ("MAX_BATCH_ITEMS", f"{MAX_BATCH_ITEMS}"),
                        ("MAX_LOG_CHARS", f"{MAX_LOG_CHARS >> 20:,} Mi"),
                        ("max_body_bytes", f"{ServiceConfig().max_body_bytes >> 20:,} MiB")):
        row = next((line for line in doc.splitlines()
                    if line.startswith("|") and f"`{name}`" in line), "")
        assert value in row, f"docs/limits.md must give {name} as {value}"


def test_segment_lengths_in_miles_are_the_metre_range_converted():
    # A length in metres passes the loader exactly when its conversion passes build_network.
    for metres in (*ends(_checks.SEGMENT_LENGTH_M), *just_outside(_checks.SEGMENT_LENGTH_M)):
        assert _checks.SEGMENT_LENGTH_M.contains(metres) == SEGMENT_LENGTH_MI.contains(
            metres / METRES_PER_MILE)


# --- the cases, through the command -----------------------------------------------------

def one_error_line(code: int, err: str, *needles: str) -> None:
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("vpcro: error: "), err
    assert all(n in lines[0] for n in needles), lines[0]
    assert len(lines[0]) < 400


def strictly_parsed(text: str):
    def refuse(name):
        raise AssertionError(f"{name} in an output")
    return json.loads(text, parse_constant=refuse)


def test_extreme_but_valid_vehicles_give_strict_json(tmp_path, capsys):
    lo, hi = ends(_checks.MI_PER_GAL), ends(_checks.MI_PER_KWH)
    path = tmp_path / "extreme.toml"
    path.write_text("".join(
        f'[vehicles.{name}]\nkind = "plug-in hybrid"\nbattery_kwh = {battery}\n'
        f'target_soc = {target}\nmi_per_gal = {{ low = {g}, average = {g}, heavy = {g} }}\n'
        f'mi_per_kwh = {{ low = {e}, average = {e}, heavy = {e} }}\n'
        for name, g, e, battery, target in (("LO", lo[0], hi[0], 0.01, 0.0),
                                            ("HI", lo[1], hi[1], 2000, 0.999))),
        encoding="utf-8")
    net = shipped_network_path("example-grid")
    for name in ("LO", "HI"):
        for e, g in ((1e-4, 1000), (100, 1e-3)):
            code, out, err = run_cli(capsys, "route", net, "--from", "A1", "--to", "H8",
                                     "--vehicle", name, "--vehicle-file", path, "--format",
                                     "json", "--electricity-price", e, "--gasoline-price", g)
            assert code == 0, err
            doc = strictly_parsed(out)
            assert all(r["cost_usd"] > 0 for r in doc["routes"].values())


def test_hostile_command_lines_are_one_line_each(tmp_path, capsys):
    net = shipped_network_path("example-grid")
    route = ["route", net, "--to", "H8", "--vehicle", "CV"]
    code, _, err = run_cli(capsys, *route, "--from", "9" * 5000)
    one_error_line(code, err, "unknown node", "(5,000 characters)")
    code, _, err = run_cli(capsys, *route, "--from", "A1", "--vehicle-file", "/dev/zero")
    one_error_line(code, err, "/dev/zero", "not a regular file")
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 3000 + "]" * 3000 + "\n", encoding="utf-8")
    code, _, err = run_cli(capsys, *route, "--from", "A1", "--vehicle-file", deep)
    one_error_line(code, err, "deep.toml", "not valid TOML")
    for option, value in (("--gasoline-price", "1e308"), ("--electricity-price", "5e-324"),
                          ("--gasoline-price", "nan")):
        code, _, err = run_cli(capsys, *route, "--from", "A1", option, value)
        one_error_line(code, err, option[2:].replace("-price", ""))
    empty = tmp_path / "empty.geojson"
    empty.write_text('{"type": "FeatureCollection", "features": []}', encoding="utf-8")
    code, _, err = run_cli(capsys, "route", empty, "--from", "a", "--to", "b", "--vehicle", "CV")
    one_error_line(code, err, "empty.geojson", "no segments")
    code, _, err = run_cli(capsys, "route", "/dev/zero", "--from", "a", "--to", "b", "--vehicle",
                           "CV")
    one_error_line(code, err, "/dev/zero", "not a regular file")
    data = tmp_path / "speeds.csv"
    data.write_text("from,to,speed_kph\nA1,A2,30\n", encoding="utf-8")
    code, _, err = run_cli(capsys, "traffic", "apply", net, data, "-o", tmp_path / "o.geojson",
                           "--free-flow-kph", "1e-320")
    one_error_line(code, err, "free-flow-kph", "1e-320")


def test_a_hostile_batch_row_gets_an_error_and_the_batch_goes_on(tmp_path, capsys):
    queries = tmp_path / "q.csv"
    queries.write_text("origin,destination,vehicle,soc\n" + "9" * 5000 + ",H8,CV,\n"
                       "A1,H8,CV,1e400\nA1,H8,PHEV20,0.5\n", encoding="utf-8")
    code, out, err = run_cli(capsys, "batch", shipped_network_path("example-grid"), queries)
    assert code == 0, err
    rows = [strictly_parsed(line) for line in out.splitlines()]
    assert [("error" in r) for r in rows] == [True, True, False]
    assert "unknown node" in rows[0]["error"] and len(rows[0]["error"]) < 300
    assert rows[2]["cost_usd"] > 0
