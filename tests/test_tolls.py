"""Tolls: the OpenStreetMap tags, the network property, its pricing and the options."""

from __future__ import annotations

import csv
import io
import json
import math

import numpy as np
import pytest
from clirun import run_cli

import vpcro
from vpcro import VpcroError
from vpcro.formats.geojson import network_from_geojson, write_network_document

#: o -> t: a 1.2 km tolled motorway, or o -> a -> t, 1.5 km of untolled road.
NODES = {"o": [-8.60, 41.15], "a": [-8.595, 41.155], "t": [-8.59, 41.15]}


def toll_doc(motorway: dict | None = None, metadata: dict | None = None) -> dict:
    """A network document of NODES, its motorway's properties updated by ``motorway``."""
    def seg(a, b, length, **props):
        return {"type": "Feature", "geometry": {"type": "LineString",
                                                "coordinates": [NODES[a], NODES[b]]},
                "properties": {"from": a, "to": b, "length_m": length, "traffic": "low",
                               **props}}
    features = [{"type": "Feature", "geometry": {"type": "Point", "coordinates": c},
                 "properties": {"id": k}} for k, c in NODES.items()]
    features += [seg("o", "t", 1200.0, **{"toll": True, **(motorway or {})}),
                 seg("o", "a", 750.0), seg("a", "t", 750.0),
                 seg("t", "o", 1500.0)]
    return {"type": "FeatureCollection", "metadata": metadata or {}, "features": features}


def test_the_network_holds_tolls_as_read_only_arrays():
    net = network_from_geojson(toll_doc({"toll_usd": 0.4}))
    s = next(s for s in range(net.n_segments)
             if net.node_ids[net.tail[s]] == "o" and net.node_ids[net.head[s]] == "t")
    assert net.toll.tolist().count(True) == 1 and net.toll[s]
    assert net.toll_usd[s] == 0.4 and math.isnan(net.toll_usd[(s + 1) % net.n_segments])
    assert net.has_tolls
    with pytest.raises(ValueError):
        net.toll[0] = False
    assert not network_from_geojson(toll_doc({"toll": False})).has_tolls


@pytest.mark.parametrize("props, message", [
    ({"toll": "yes"}, "feature 3: properties.toll must be true or false, got 'yes'"),
    ({"toll_usd": -1}, "feature 3: properties.toll_usd must be a number in [0, 1000] $, got -1"),
    ({"toll_usd": float("nan")}, "properties.toll_usd must be a number in [0, 1000] $, got nan"),
    ({"toll_usd": True}, "properties.toll_usd must be a number in [0, 1000] $, got True"),
    ({"toll": False, "toll_usd": 1.0}, "feature 3: properties.toll_usd is given but "
                                       "properties.toll is false"),
])
def test_bad_tolls_are_refused_naming_the_feature(props, message):
    with pytest.raises(VpcroError) as exc:
        network_from_geojson(toll_doc(props), source="n.geojson")
    assert message in str(exc.value) and "\n" not in str(exc.value)


@pytest.mark.parametrize("rate, message", [
    ({"usd_per_mi": 6}, "metadata.toll_rate.usd_per_mi must be a number in [0, 5] $/mi, got 6"),
    ({"usd_per_mi": "0.1"}, "usd_per_mi must be a number in [0, 5] $/mi, got '0.1'"),
    (0.1, "metadata.toll_rate must be an object with usd_per_mi and source"),
    ({"usd_per_mi": 0.1, "source": 3}, "metadata.toll_rate.source must be text, got 3"),
])
def test_a_bad_network_toll_rate_is_refused(rate, message):
    with pytest.raises(VpcroError, match=None) as exc:
        network_from_geojson(toll_doc(metadata={"toll_rate": rate}), source="n.geojson")
    assert message in str(exc.value)


def test_a_route_over_a_tolled_segment_is_priced_with_its_toll(library):
    net = network_from_geojson(toll_doc())
    prices = vpcro.Prices(toll_rate_usd_per_mi=0.17)
    fast = vpcro.route(net, "o", "t", "CV", objective="distance", prices=prices)
    free = vpcro.route(net, "o", "t", "CV", objective="distance")
    miles = 1200.0 / 1609.344
    assert fast.nodes == ["o", "t"] and fast.toll_usd == pytest.approx(0.17 * miles)
    assert fast.cost_usd == pytest.approx(free.cost_usd + 0.17 * miles)
    assert free.toll_usd == 0.0
    # A segment's own toll wins over the rate, whatever the rate.
    own = network_from_geojson(toll_doc({"toll_usd": 0.5}))
    for p in (vpcro.Prices(), prices):
        assert vpcro.route(own, "o", "t", "CV", objective="distance",
                           prices=p).toll_usd == pytest.approx(0.5)


@pytest.mark.parametrize("name", ["CV", "HEV", "PHEV20", "BEV100"])
def test_the_least_cost_route_avoids_the_toll_when_it_pays(library, name):
    net = network_from_geojson(toll_doc())
    cheap = vpcro.compare(net, "o", "t", name, soc=0.5,
                          prices=vpcro.Prices(toll_rate_usd_per_mi=0.17))
    assert cheap.routes["cost"].nodes == ["o", "a", "t"]
    assert cheap.routes["distance"].nodes == ["o", "t"]
    assert cheap.savings()["distance"]["saving_usd"] > 0
    assert vpcro.route(net, "o", "t", name, soc=0.5).nodes == ["o", "t"]


def test_prices_refuse_a_toll_rate_out_of_range():
    for bad in (-0.1, 5.01, math.inf, math.nan):
        with pytest.raises(VpcroError, match="toll_rate_usd_per_mi must be a number in"):
            vpcro.Prices(toll_rate_usd_per_mi=bad)
    assert vpcro.Prices().toll_rate_usd_per_mi == 0.0
    assert vpcro.Prices().to_dict()["toll_rate_usd_per_mi"] == 0.0


@pytest.fixture
def toll_file(tmp_path):
    path = tmp_path / "tolls.geojson"
    write_network_document(toll_doc(metadata={"toll_rate": {
        "usd_per_mi": 0.25, "source": "a test rate"}}), path)
    return path


def test_route_states_the_toll_rate_and_shows_the_toll_column(capsys, toll_file):
    code, out, err = run_cli(capsys, "route", toll_file, "--from", "o", "--to", "t",
                             "--vehicle", "CV")
    assert code == 0, err
    header = out.splitlines()[0]
    assert "tolls $0.25/mi (source: a test rate)" in header
    assert "toll $" in out.splitlines()[1]
    code, out, err = run_cli(capsys, "route", toll_file, "--from", "o", "--to", "t",
                             "--vehicle", "CV", "--toll-rate", "0", "--objective", "distance",
                             "--format", "json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["toll_usd"] == 0.0 and doc["prices"]["toll_rate_usd_per_mi"] == 0.0
    assert doc["toll_rate_source"] == "--toll-rate"
    code, out, err = run_cli(capsys, "route", toll_file, "--from", "o", "--to", "t",
                             "--vehicle", "CV", "--toll-rate", "1", "--objective", "distance",
                             "--format", "json")
    assert json.loads(out)["toll_usd"] == pytest.approx(1200 / 1609.344)


@pytest.mark.parametrize("command", ["route", "batch", "serve", "study"])
@pytest.mark.parametrize("value, says", [
    ("5.5", "must be a number in [0, 5] $/mi, got 5.5"),
    ("-1", "must be a number in [0, 5] $/mi, got -1.0"),
    ("nan", "must be a number in [0, 5] $/mi, got nan"),
    ("inf", "must be a number in [0, 5] $/mi, got inf"),
    ("cheap", "'cheap' is not a number")])
def test_a_bad_toll_rate_option_is_one_line_error(capsys, toll_file, command, value, says):
    args = {"route": ["--from", "o", "--to", "t", "--vehicle", "CV"], "batch": ["q.csv"],
            "serve": [], "study": []}[command]
    code, out, err = run_cli(capsys, command, toll_file, *args, "--toll-rate", value)
    assert code == 2 and not out and "Traceback" not in err
    said = [line for line in err.splitlines() if says in line]
    assert said and "--toll-rate" in said[0]


def test_batch_has_a_toll_column(capsys, toll_file, tmp_path):
    queries = tmp_path / "q.csv"
    queries.write_text("origin,destination,vehicle,objective\no,t,CV,distance\n",
                       encoding="utf-8")
    code, out, err = run_cli(capsys, "batch", toll_file, queries, "--format", "csv")
    assert code == 0, err
    rows = list(csv.DictReader(io.StringIO(out)))
    assert float(rows[0]["toll_usd"]) == pytest.approx(0.25 * 1200 / 1609.344)
    assert "tolls $0.25/mi (source: a test rate)" in err
    code, out, err = run_cli(capsys, "batch", toll_file, queries, "--toll-rate", "0")
    assert code == 0, err
    assert json.loads(out.splitlines()[0])["toll_usd"] == 0.0


def test_osm_toll_tags_make_tolled_segments_and_split_chains(tmp_path):
    pytest.importorskip("osmium")
    import osmxml

    from vpcro.formats.osm import import_osm

    nodes = {i: (-8.6 + 0.002 * i, 41.15) for i in range(1, 8)}
    motorway = {"highway": "motorway", "oneway": "no"}
    ways = [(1, [1, 2], {**motorway, "toll": "yes"}),
            (2, [2, 3], {**motorway}),                                       # untolled
            (3, [3, 4], {**motorway, "toll": "yes", "toll:motorcar": "no"}),  # not for a car
            (4, [4, 5], {**motorway, "toll:motorcar": "yes"}),
            (5, [5, 6], {**motorway, "toll": "yes"}),
            (6, [6, 7], {**motorway, "toll": "no"})]
    path = osmxml.write_osm_xml(tmp_path / "tolls.osm", nodes, ways)
    doc, _ = import_osm(path, all_components=True)
    segs = [f["properties"] for f in doc["features"] if "from" in f["properties"]]
    by_ways = {tuple(s["osm_way_ids"]): s.get("toll", False) for s in segs}
    # A chain never joins tolled and untolled ways; alike ones still merge.
    assert by_ways == {(1,): True, (2, 3): False, (4, 5): True, (6,): False}
    assert "toll=yes" in doc["metadata"]["tolls"]
    net = network_from_geojson(doc)
    assert int(net.toll.sum()) == 4  # two tolled chains, both directions


def test_the_service_prices_tolls_at_the_network_rate_or_the_requests(toll_file):
    pytest.importorskip("fastapi")
    from fastapi.testclient import TestClient

    from vpcro.service import ServiceConfig, create_app

    client = TestClient(create_app(ServiceConfig(network=str(toll_file))))
    ask = {"origin": "o", "destination": "t", "vehicle": "CV", "objectives": ["distance"]}
    doc = client.post("/v1/route", json=ask).json()
    assert doc["prices"]["toll_rate_usd_per_mi"] == 0.25
    assert doc["toll_rate_source"] == "a test rate"
    props = doc["routes"]["distance"]["properties"]
    assert props["toll_usd"] == pytest.approx(0.25 * 1200 / 1609.344)
    doc = client.post("/v1/route", json={**ask, "prices": {"toll_rate_usd_per_mi": 0}}).json()
    assert doc["routes"]["distance"]["properties"]["toll_usd"] == 0.0
    assert doc["toll_rate_source"] == "the request"
    bad = client.post("/v1/route", json={**ask, "prices": {"toll_rate_usd_per_mi": 7}})
    assert bad.status_code == 422 and "toll_rate_usd_per_mi" in bad.text
    network = client.get("/v1/network").json()
    assert network["metadata"]["toll_rate"]["usd_per_mi"] == 0.25
    assert sum(1 for f in network["features"] if f["properties"].get("toll")) == 1


def test_point_queries_with_tolls_on_the_hierarchy_are_the_trees(library):
    """On Porto's hierarchy, a least-cost query with tolls is the tree's route to within
    ``cch.GAP``: on its money metric for a car and an electric car, by labels for a plug-in
    hybrid."""
    from vpcro.core import cch, point
    from vpcro.core.pricing import price_route
    from vpcro.core.search import tree

    if not cch.available():
        pytest.skip("no contraction hierarchy here")
    net = vpcro.load_network("porto")
    prices = vpcro.Prices(toll_rate_usd_per_mi=net.toll_rate[0])
    engine = point.PointEngine(net)
    vehicles = [library[n] for n in ("CV", "BEV100", "PHEV20")]
    engine.prepare(vehicles=vehicles, prices=prices)
    assert engine.answers_quickly("cost", library["CV"], prices)
    assert not engine.answers_quickly("cost", library["PHEV20"], prices)
    rng = np.random.default_rng(5)
    starts = np.unique(net.tail[net.toll])  # trips that may pay a toll, or avoid one
    for o, d in zip(rng.choice(starts, 12).tolist(), rng.integers(0, net.n_nodes, 12).tolist()):
        for v in vehicles:
            segs = engine.path(o, d, "cost", vehicle=v, soc=0.4, prices=prices)
            best = tree(net, o, "cost", vehicle=v, soc=0.4, prices=prices).value[d]
            got = price_route(net, segs, v, soc=0.4, prices=prices, origin=net.node_ids[o])
            assert got.cost_usd <= best * (1 + cch.GAP) + 1e-12
    assert engine.counts["hierarchy"] > 0


def test_network_info_counts_the_tolled_segments(capsys, toll_file):
    code, out, err = run_cli(capsys, "network", "info", toll_file)
    assert code == 0, err
    assert f"tolls: 1 segments, {1200 / 1609.344:.2f} mi; the network's own rate $0.25/mi" in out
    code, out, err = run_cli(capsys, "network", "info", toll_file, "--format", "json")
    assert json.loads(out)["tolled_segments"] == 1


def _chain(rng: np.random.Generator, n: int):
    """A chain of ``n`` nodes, one segment each way between neighbours, each pair's feature
    bent through up to three random points, each segment tolled at random: the network, and
    the route from the first node to the last."""
    lon, lat = np.cumsum(rng.uniform(1e-3, 2e-3, n)), rng.uniform(0, 1e-3, n)
    tail, head, feature, reversed_, toll, geoms = [], [], [], [], [], []
    for i in range(n - 1):
        bends = [[float(x), float(y)] for x, y in zip(
            rng.uniform(lon[i], lon[i + 1], rng.integers(0, 4)), rng.uniform(0, 1e-3, 3))]
        geoms.append([[lon[i], lat[i]], *sorted(bends), [lon[i + 1], lat[i + 1]]])
        for a, b, back in ((i, i + 1, False), (i + 1, i, True)):
            tail.append(a), head.append(b), feature.append(i), reversed_.append(back)
            toll.append(bool(rng.random() < 0.4))
    net = vpcro.build_network([f"n{i}" for i in range(n)], lon.tolist(), lat.tolist(),
                              tail=tail, head=head, length_mi=[0.1] * len(tail),
                              traffic=[0] * len(tail), feature=feature, reversed_=reversed_,
                              toll=toll, geometries=geoms)
    return net, list(range(0, 2 * (n - 1), 2))


@pytest.mark.parametrize("seed", range(20))
def test_a_routes_tolled_stretches_are_its_runs_of_tolled_segments(library, seed):
    rng = np.random.default_rng(seed)
    net, path = _chain(rng, int(rng.integers(2, 12)))
    route = vpcro.price_route(net, path, library["CV"])
    stretches = route.toll_stretches()
    # Brute force: the tolled positions, and each maximal run of them.
    tolled = [bool(net.toll[s]) for s in path]
    runs, k = [], 0
    while k < len(path):
        if tolled[k]:
            end = k
            while end + 1 < len(path) and tolled[end + 1]:
                end += 1
            runs.append([k, end])
            k = end
        k += 1
    assert [r["segments"] for r in stretches] == runs
    line = route.geometry()
    for r in stretches:
        a, b = r["segments"]
        want = net.segment_geometry(path[a])
        for s in path[a + 1:b + 1]:
            want += net.segment_geometry(s)[1:]
        first, last = r["coordinates"]
        assert line[first:last + 1] == want
    assert route.to_dict(segments=False)["toll_stretches"] == stretches
    assert route.to_feature()["properties"]["toll_stretches"] == stretches


def test_route_geojson_gives_the_tolled_stretches(capsys, toll_file):
    code, out, err = run_cli(capsys, "route", toll_file, "--from", "o", "--to", "t",
                             "--vehicle", "CV", "--objective", "time", "--format", "geojson")
    assert code == 0, err
    (feature,) = json.loads(out)["features"]
    assert feature["properties"]["toll_stretches"] == [{"segments": [0, 0],
                                                        "coordinates": [0, 1]}]
