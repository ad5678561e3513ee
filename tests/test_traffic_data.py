"""Traffic data on networks (``vpcro.formats.traffic_data``, ``vpcro traffic apply``).

Small networks and data files are written in each test; expected classes come from the
documented thresholds (observed / free-flow speed >= 0.75 low, >= 0.5 average, else heavy), and
SUMO edge speeds are matched to segments here by reading the SUMO network's XML directly.
"""

from __future__ import annotations

import inspect
import json
import math
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from collections import defaultdict
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from osmxml import write_osm_xml

import vpcro
from vpcro import VpcroError
from vpcro.core.traffic import METRES_PER_MILE, SPEED_MPH
from vpcro.formats.geojson import load_network_document, network_from_geojson
from vpcro.formats.traffic_data import (
    apply_traffic,
    parse_period,
    read_sumo_edgedata,
    read_traffic_csv,
)

# --- small networks -----------------------------------------------------------------------------

def _point(node_id, lon, lat):
    return {"type": "Feature", "geometry": {"type": "Point", "coordinates": [lon, lat]},
            "properties": {"id": node_id}}


def _line(frm, to, coords, traffic="average", **props):
    return {"type": "Feature", "geometry": {"type": "LineString", "coordinates": coords},
            "properties": {"from": frm, "to": to, "traffic": traffic, "length_m": 100.0,
                           **props}}


def chain_network(free_flow: list[float], **props) -> dict:
    """Nodes 1..n+1 in a row, one one-way segment i -> i+1 per free-flow speed."""
    pos = {i: [24.94 + 0.001 * i, 60.17] for i in range(1, len(free_flow) + 2)}
    feats = [_point(i, *p) for i, p in pos.items()]
    for i, free in enumerate(free_flow, start=1):
        feats.append(_line(i, i + 1, [pos[i], pos[i + 1]], free_flow_kph=free, **props))
    return {"type": "FeatureCollection", "metadata": {"name": "chain"}, "features": feats}


P = {"A": [24.940, 60.170], "B": [24.942, 60.170], "C": [24.944, 60.170], "D": [24.944, 60.172],
     "E": [24.940, 60.172]}


def town() -> dict:
    """String node ids; A <-> B <-> C two-way (OSM way 500: two features), C -> D, D -> E,
    E -> A one-way (way 501 on C -> D, no way on the others)."""
    return {"type": "FeatureCollection", "metadata": {"name": "town", "attribution": "test"},
            "features": [
                *(_point(k, *p) for k, p in P.items()),
                _line("A", "B", [P["A"], [24.941, 60.1701], P["B"]], oneway=False,
                      free_flow_kph=40.0, osm_way_ids=[500], name="Main"),
                _line("B", "C", [P["B"], P["C"]], oneway=False, free_flow_kph=40.0,
                      osm_way_ids=[500]),
                _line("C", "D", [P["C"], P["D"]], free_flow_kph=50.0, osm_way_ids=[501]),
                _line("D", "E", [P["D"], P["E"]], traffic="heavy", free_flow_kph=30.0),
                _line("E", "A", [P["E"], P["A"]], traffic="low", free_flow_kph=30.0)]}


def put(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def put_network(folder: Path, doc: dict, name: str = "net.geojson") -> Path:
    return put(folder, name, json.dumps(doc))


def apply_csv(folder: Path, doc: dict, csv_text: str, **kwargs):
    net_path = put_network(folder, doc)
    data = put(folder, "data.csv", csv_text)
    doc, net = load_network_document(net_path)
    out, report = apply_traffic(doc, net, read_traffic_csv(data, net), **kwargs)
    return out, report, network_from_geojson(out, source="out")


def by_direction(doc: dict) -> dict[tuple, dict]:
    """Properties of each directed segment, keyed by (from, to): a two-way feature gives two."""
    out = {}
    for f in doc["features"]:
        p = f["properties"]
        if f["geometry"]["type"] != "LineString":
            continue
        assert (p["from"], p["to"]) not in out
        out[(p["from"], p["to"])] = p
        if p.get("oneway") is False:
            out[(p["to"], p["from"])] = p
    return out


def documented_class(speed: float, free: float, low=0.75, average=0.5) -> str:
    ratio = speed / free
    return "low" if ratio >= low else "average" if ratio >= average else "heavy"


# --- CSV by from,to with speed_kph ----------------------------------------------------------------

BOUNDARY = [  # (free-flow km/h, observed km/h, class by the documented thresholds)
    (40.0, 30.0, "low"), (40.0, 29.999, "average"), (40.0, 30.001, "low"),
    (40.0, 20.0, "average"), (40.0, 19.999, "heavy"), (40.0, 20.001, "average"),
    (50.0, 37.5, "low"), (50.0, 37.4999, "average"), (50.0, 25.0, "average"),
    (50.0, 24.9999, "heavy"), (30.0, 22.5, "low"), (30.0, 15.0, "average"),
    (30.0, 14.9999, "heavy"), (70.0, 52.5, "low"), (70.0, 35.0, "average"),
    (40.0, 60.0, "low"), (40.0, 0.5, "heavy"), (100.0, 75.0, "low"), (100.0, 50.0, "average")]


def test_speed_classes_at_and_around_the_thresholds(tmp_path):
    doc = chain_network([free for free, _, _ in BOUNDARY])
    rows = "".join(f"{i},{i + 1},{speed}\n" for i, (_, speed, _) in enumerate(BOUNDARY, 1))
    out, report, net = apply_csv(tmp_path, doc, "from,to,speed_kph\n" + rows)
    props = by_direction(out)
    for i, (free, speed, want) in enumerate(BOUNDARY, 1):
        p = props[(i, i + 1)]
        assert want == documented_class(speed, free)
        assert p["traffic"] == want, (free, speed, p)
        assert p["observed_speed_kph"] == pytest.approx(speed, abs=1e-3)
        assert p["speed_ratio"] == pytest.approx(speed / free, abs=1e-4)
        assert p["traffic_source"] == "observed"
        assert p["free_flow_kph"] == free  # kept
    assert report.observed == len(BOUNDARY) and report.defaulted == 0
    assert sum(report.by_class.values()) == len(BOUNDARY)
    for c in vpcro.CLASSES:
        assert report.by_class[c] == sum(w == c for _, _, w in BOUNDARY)
    # The network built from the output uses the new classes (time = length / class speed).
    for s in range(net.n_segments):
        cls = vpcro.CLASSES[int(net.traffic[s])]
        i = net.node_ids[int(net.tail[s])]
        assert cls == BOUNDARY[i - 1][2]
        miles = 100.0 / METRES_PER_MILE
        assert net.time_h[s] == pytest.approx(miles / SPEED_MPH[int(net.traffic[s])])
    assert out["metadata"]["traffic_data"]["source"] == "data.csv"
    assert out["metadata"]["traffic_data"]["thresholds"] == {"low_at_least": 0.75,
                                                             "average_at_least": 0.5}
    assert out["metadata"]["name"] == "chain"  # provenance kept


def test_thresholds_are_configurable(tmp_path):
    speeds = [36.0, 35.99, 24.0, 23.99, 30.0]  # on 40 km/h roads
    doc = chain_network([40.0] * len(speeds))
    rows = "from,to,speed_kph\n" + "".join(f"{i},{i + 1},{v}\n" for i, v in enumerate(speeds, 1))
    out, _, _ = apply_csv(tmp_path, doc, rows, thresholds=(0.9, 0.6))
    got = [by_direction(out)[(i, i + 1)]["traffic"] for i in range(1, len(speeds) + 1)]
    assert got == ["low", "average", "average", "heavy", "average"]
    assert got == [documented_class(v, 40.0, 0.9, 0.6) for v in speeds]
    assert out["metadata"]["traffic_data"]["thresholds"] == {"low_at_least": 0.9,
                                                             "average_at_least": 0.6}
    out, _, _ = apply_csv(tmp_path, doc, rows)  # the defaults for comparison
    assert [by_direction(out)[(i, i + 1)]["traffic"] for i in range(1, 6)] == [
        "low", "low", "average", "average", "low"]
    net_path = put_network(tmp_path, doc)
    d, net = load_network_document(net_path)
    obs = read_traffic_csv(put(tmp_path, "d.csv", rows), net)
    for bad in ((0.5, 0.75), (1.0, 0.5), (0.75, 0.0), (0.6, 0.6)):
        with pytest.raises(VpcroError, match="thresholds"):
            apply_traffic(d, net, obs, thresholds=bad)


def test_speed_needs_a_free_flow_speed(tmp_path):
    doc = chain_network([40.0, 40.0])
    del doc["features"][-1]["properties"]["free_flow_kph"]
    with pytest.raises(VpcroError, match=r"feature 4: properties.free_flow_kph.*--free-flow-kph"):
        apply_csv(tmp_path, doc, "from,to,speed_kph\n1,2,30\n2,3,30\n")
    out, _, _ = apply_csv(tmp_path, doc, "from,to,speed_kph\n1,2,30\n2,3,30\n",
                          free_flow_kph=60.0)
    props = by_direction(out)
    assert props[(1, 2)]["traffic"] == "low"  # 30 / 40 from its own free_flow_kph
    assert props[(2, 3)]["traffic"] == "average"  # 30 / 60 from the fallback


@pytest.mark.parametrize("free", [0, 0.05, 1e-320, 401.0, -40.0, "40", True])
def test_free_flow_speeds_have_a_range(tmp_path, free):
    """A free-flow speed of 1e-320 would make the speed ratio infinite (and the written network
    not JSON): property or argument, it is refused naming where it is."""
    doc = chain_network([40.0, free])
    with pytest.raises(VpcroError, match=r"feature 4: properties.free_flow_kph must be a number "
                                         r"in \[0.1, 400\] km/h") as info:
        apply_csv(tmp_path, doc, "from,to,speed_kph\n1,2,30\n2,3,30\n")
    assert "\n" not in str(info.value)
    doc = chain_network([40.0, 40.0])
    del doc["features"][-1]["properties"]["free_flow_kph"]
    with pytest.raises(VpcroError, match=r"^free_flow_kph must be a number in \[0.1, 400\] km/h"):
        apply_csv(tmp_path, doc, "from,to,speed_kph\n1,2,30\n2,3,30\n", free_flow_kph=free)


def test_a_standing_queue_is_heavy_traffic(sumo_town, tmp_path):
    """A SUMO mean speed of 0 (or of a crawl) with vehicles on the edge is a jam: heavy, where
    it used to be refused (below 0.1 km/h) or taken for no data (0); every figure stays
    finite."""
    sumo_net, net_path, _ = sumo_town
    doc, net = load_network_document(net_path)
    for speed in (0.0, 0.02):
        data = edgedata(tmp_path / "jam.xml", [(0, 3600, {"11": (speed, 600)})])
        out, _ = apply_traffic(doc, net, read_sumo_edgedata(data, sumo_net, net),
                               period=parse_period("00:00-01:00"))
        jam = [f["properties"] for f in out["features"]
               if f["geometry"]["type"] == "LineString"
               and tuple(f["properties"]["osm_node_ids"]) == (2, 3)]
        assert [p["traffic"] for p in jam] == ["heavy"], speed
        assert 0 <= jam[0]["observed_speed_kph"] < 0.1
        assert math.isfinite(jam[0]["speed_ratio"])


def test_speeds_at_the_ends_of_their_range(tmp_path):
    out, _, _ = apply_csv(tmp_path, chain_network([0.1, 400.0]),
                          "from,to,speed_kph\n1,2,400\n2,3,0.1\n")
    props = by_direction(out)
    assert (props[(1, 2)]["traffic"], props[(2, 3)]["traffic"]) == ("low", "heavy")
    json.dumps(out, allow_nan=False)


# --- CSV by from,to with classes; segments without data ------------------------------------------

def test_classes_by_node_pair_and_segments_without_data(tmp_path):
    out, report, _ = apply_csv(tmp_path, town(), "from,to,traffic\nC,D,heavy\nD,E,low\n")
    props = by_direction(out)
    assert props[("C", "D")]["traffic"] == "heavy" and props[("D", "E")]["traffic"] == "low"
    assert props[("C", "D")]["traffic_source"] == "observed"
    # Without data: the class stays, and they are counted (A-B, B-A, B-C, C-B, E-A).
    assert props[("A", "B")]["traffic"] == "average" and props[("E", "A")]["traffic"] == "low"
    assert props[("E", "A")]["traffic_source"] == "default"
    assert report.observed == 2 and report.defaulted == 5
    assert report.by_class == {"low": 2, "average": 4, "heavy": 1}
    assert "observed_speed_kph" not in props[("C", "D")]
    assert props[("A", "B")]["name"] == "Main"  # other properties pass through
    assert report.lines()[0].startswith("segments with data: 2; without data")

    out, report, _ = apply_csv(tmp_path, town(), "from,to,traffic\nC,D,heavy\n",
                               default_class="heavy")
    props = by_direction(out)
    assert all(p["traffic"] == "heavy" for p in props.values())
    assert report.defaulted == 6 and report.by_class["heavy"] == 7
    with pytest.raises(VpcroError, match="default class"):
        apply_csv(tmp_path, town(), "from,to,traffic\nC,D,heavy\n", default_class="jam")


def test_integer_node_ids_given_as_text_match(tmp_path):
    out, report, _ = apply_csv(tmp_path, chain_network([40.0, 40.0]),
                               "from,to,traffic\n 1 , 2 ,heavy\n")
    assert by_direction(out)[(1, 2)]["traffic"] == "heavy" and report.observed == 1


# --- two-way features ---------------------------------------------------------------------------

def test_two_way_feature_with_different_directions_is_split(tmp_path):
    out, report, net = apply_csv(tmp_path, town(),
                                 "from,to,traffic\nA,B,heavy\nB,A,low\nB,C,heavy\nC,B,heavy\n")
    lines = [f for f in out["features"] if f["geometry"]["type"] == "LineString"]
    ab = [f for f in lines if {f["properties"]["from"], f["properties"]["to"]} == {"A", "B"}]
    assert len(ab) == 2 and all(f["properties"]["oneway"] is True for f in ab)
    fwd = next(f for f in ab if f["properties"]["from"] == "A")
    back = next(f for f in ab if f["properties"]["from"] == "B")
    assert fwd["properties"]["traffic"] == "heavy" and back["properties"]["traffic"] == "low"
    assert back["properties"]["to"] == "A"
    assert fwd["geometry"]["coordinates"] == [P["A"], [24.941, 60.1701], P["B"]]
    assert back["geometry"]["coordinates"] == [P["B"], [24.941, 60.1701], P["A"]]
    assert fwd["properties"]["name"] == back["properties"]["name"] == "Main"
    # Same class both ways: still one two-way feature.
    bc = [f for f in lines if {f["properties"]["from"], f["properties"]["to"]} == {"B", "C"}]
    assert len(bc) == 1 and bc[0]["properties"]["oneway"] is False
    assert bc[0]["properties"]["traffic"] == "heavy"
    assert net.n_segments == 7 and report.observed == 4
    # Routes load and use the direction's own class.
    r_ab = vpcro.route(net, "A", "B", "CV", objective="time")
    r_ba = vpcro.route(net, "B", "A", "CV", objective="time")
    assert r_ab.nodes == ["A", "B"] and r_ba.nodes == ["B", "A"]
    assert r_ab.distance_by_traffic_mi["heavy"] == pytest.approx(100.0 / METRES_PER_MILE)
    assert r_ba.distance_by_traffic_mi["low"] == pytest.approx(100.0 / METRES_PER_MILE)
    assert r_ab.time_h > r_ba.time_h


def test_two_way_feature_split_by_speeds(tmp_path):
    out, _, net = apply_csv(tmp_path, town(), "from,to,speed_kph\nA,B,10\nB,A,39\n")
    props = by_direction(out)
    assert props[("A", "B")]["traffic"] == "heavy" and props[("B", "A")]["traffic"] == "low"
    assert props[("A", "B")]["observed_speed_kph"] == 10
    assert props[("B", "A")]["observed_speed_kph"] == 39
    assert vpcro.route(net, "A", "C", "BEV100").nodes == ["A", "B", "C"]


# --- by OSM way ---------------------------------------------------------------------------------

def test_by_osm_way_id_hand_written(tmp_path):
    out, report, _ = apply_csv(tmp_path, town(), "osm_way_id,traffic\n500,heavy\n501,low\n")
    props = by_direction(out)
    for pair in (("A", "B"), ("B", "A"), ("B", "C"), ("C", "B")):
        assert props[pair]["traffic"] == "heavy", pair
    assert props[("C", "D")]["traffic"] == "low"
    assert props[("D", "E")]["traffic_source"] == "default"
    assert report.observed == 5 and report.defaulted == 2


# A small town: 2 is a junction of 10, 11 and 14; 12 is one-way and changes class at 3 and 6;
# 15, 16, 10 and the end of 13 meet at 1, 9 and 4 with the same tags (vpcro merges 5-4-9-1-2
# into one segment, SUMO keeps junctions at 1, 9 and 4); 17 is a service road SUMO keeps and
# vpcro leaves out.
TOWN_NODES = {1: (24.9400, 60.1700), 2: (24.9420, 60.1700), 3: (24.9440, 60.1700),
              4: (24.9400, 60.1710), 5: (24.9420, 60.1710), 6: (24.9440, 60.1710),
              8: (24.9445, 60.1705), 9: (24.9395, 60.1705), 20: (24.9425, 60.1715)}
R30 = {"highway": "residential", "maxspeed": "30"}
TOWN_WAYS = [(10, [1, 2], R30), (11, [2, 3], R30),
             (12, [3, 8, 6], {"highway": "secondary", "oneway": "yes", "maxspeed": "50"}),
             (13, [6, 5, 4], R30), (14, [2, 5], R30), (15, [4, 9], R30), (16, [9, 1], R30),
             (17, [5, 20], {"highway": "service"})]


@pytest.fixture(scope="module")
def osm_town(tmp_path_factory):
    pytest.importorskip("osmium")
    from vpcro.formats.geojson import write_network_document
    from vpcro.formats.osm import import_osm

    folder = tmp_path_factory.mktemp("town")
    osm = write_osm_xml(folder / "town.osm", TOWN_NODES, TOWN_WAYS)
    doc, _ = import_osm(osm, all_components=True)
    net_path = folder / "town.geojson"
    write_network_document(doc, net_path)
    return osm, net_path


def test_by_osm_way_id_on_an_imported_network(tmp_path, osm_town):
    _, net_path = osm_town
    doc, net = load_network_document(net_path)
    data = put(tmp_path, "ways.csv", "osm_way_id,speed_kph\n12,20\n16,6\n")
    out, report = apply_traffic(doc, net, read_traffic_csv(data, net))
    segs = [f["properties"] for f in out["features"] if f["geometry"]["type"] == "LineString"]
    on_12 = [p for p in segs if 12 in p["osm_way_ids"]]
    on_16 = [p for p in segs if 16 in p["osm_way_ids"]]
    assert len(on_12) == 1 and on_12[0]["osm_node_ids"] == [3, 8, 6]
    assert on_12[0]["traffic"] == "heavy"  # 20 / 50 = 0.4
    # Way 16 is part of the merged segment 2-1-9-4-5 (both directions): 6 / 30 = 0.2.
    assert len(on_16) == 2 and all(p["traffic"] == "heavy" for p in on_16)
    assert {tuple(p["osm_node_ids"]) for p in on_16} == {(2, 1, 9, 4, 5), (5, 4, 9, 1, 2)}
    others = [p for p in segs if not {12, 16} & set(p["osm_way_ids"])]
    assert others and all(p["traffic_source"] == "default" for p in others)
    assert report.observed == 3 and report.defaulted == len(others)
    network_from_geojson(out)


# --- time bins ----------------------------------------------------------------------------------

BINS = ("from,to,speed_kph,begin,end\n"
        "1,2,36,07:00,08:00\n1,2,16,08:00,09:00\n1,2,30,17:00,18:00\n"
        "2,3,10,07:00,08:00\n2,3,38,08:00,09:00\n")


@pytest.fixture
def binned(tmp_path):
    net_path = put_network(tmp_path, chain_network([40.0, 40.0, 40.0]))
    doc, net = load_network_document(net_path)
    return doc, net, read_traffic_csv(put(tmp_path, "bins.csv", BINS), net)


def test_period_picks_one_bin(binned):
    doc, net, obs = binned
    out, report = apply_traffic(doc, net, obs, period=parse_period("08:00-09:00"))
    props = by_direction(out)
    assert props[(1, 2)]["observed_speed_kph"] == 16 and props[(1, 2)]["traffic"] == "heavy"
    assert props[(2, 3)]["observed_speed_kph"] == 38 and props[(2, 3)]["traffic"] == "low"
    assert props[(1, 2)]["observed_kph_by_bin"] == {"07:00-08:00": 36, "08:00-09:00": 16,
                                                    "17:00-18:00": 30}
    assert props[(3, 4)]["traffic_source"] == "default"
    assert report.observed == 2 and report.defaulted == 1
    assert out["metadata"]["traffic_data"]["period"] == "08:00-09:00"
    out, report = apply_traffic(doc, net, obs, period=parse_period("17:00-18:00"))
    props = by_direction(out)
    assert props[(1, 2)]["traffic"] == "low"  # 30 / 40
    assert props[(2, 3)]["traffic_source"] == "default"  # has data, none in this period
    assert props[(2, 3)]["observed_kph_by_bin"] == {"07:00-08:00": 10, "08:00-09:00": 38}
    assert report.observed == 1 and report.defaulted == 2


def test_period_averages_the_bins_inside_it(binned):
    doc, net, obs = binned
    out, _ = apply_traffic(doc, net, obs, period=parse_period("07:00-09:00"))
    props = by_direction(out)
    assert props[(1, 2)]["observed_speed_kph"] == pytest.approx(26.0)  # (36 + 16) / 2
    assert props[(1, 2)]["traffic"] == "average"  # 0.65
    assert props[(2, 3)]["observed_speed_kph"] == pytest.approx(24.0)
    assert props[(2, 3)]["traffic"] == "average"  # 0.6
    out, _ = apply_traffic(doc, net, obs, period=parse_period("06:00-20:00"))
    assert by_direction(out)[(1, 2)]["observed_speed_kph"] == pytest.approx(82 / 3, abs=1e-3)
    # A bin only partly inside the period does not count.
    out, _ = apply_traffic(doc, net, obs, period=parse_period("07:30-09:00"))
    assert by_direction(out)[(1, 2)]["observed_speed_kph"] == 16


def test_several_bins_need_a_period(binned):
    doc, net, obs = binned
    with pytest.raises(VpcroError) as err:
        apply_traffic(doc, net, obs)
    msg = str(err.value)
    assert "bins.csv" in msg and "3 time bins" in msg and "--period" in msg
    assert "07:00-08:00" in msg and "17:00-18:00" in msg and "\n" not in msg
    with pytest.raises(VpcroError) as err:
        apply_traffic(doc, net, obs, period=parse_period("12:00-13:00"))
    msg = str(err.value)
    assert "no time bin inside 12:00-13:00" in msg
    assert "07:00-08:00, 08:00-09:00, 17:00-18:00" in msg


def test_one_bin_needs_no_period_and_class_bins_vote(tmp_path):
    out, _, _ = apply_csv(tmp_path, chain_network([40.0]),
                          "from,to,speed_kph,begin,end\n1,2,12,07:00,08:00\n")
    assert by_direction(out)[(1, 2)]["traffic"] == "heavy"
    rows = ("from,to,traffic,begin,end\n"
            "1,2,low,07:00,07:15\n1,2,heavy,07:15,07:30\n1,2,low,07:30,07:45\n"
            "2,3,low,07:00,07:15\n2,3,heavy,07:15,07:30\n")
    doc = chain_network([40.0, 40.0])
    out, _, _ = apply_csv(tmp_path, doc, rows, period=parse_period("07:00-08:00"))
    props = by_direction(out)
    assert props[(1, 2)]["traffic"] == "low"  # most frequent
    assert props[(2, 3)]["traffic"] == "heavy"  # a tie goes to the heavier
    assert "observed_kph_by_bin" not in props[(1, 2)]


@pytest.mark.parametrize("text", ["7-8", "07:00", "08:00-07:00", "07:00-07:00", "7am-8am",
                                  "07:00-25:00", "07:00-08:60"])
def test_bad_periods(text):
    with pytest.raises(VpcroError, match="period"):
        parse_period(text)


# --- bad CSV input ------------------------------------------------------------------------------

SPEED = r"row 2: speed_kph must be a number in \[0, 400\] km/h"  # _checks.OBSERVED_SPEED_KPH
BAD_ROWS = [  # (CSV text, what the message must say besides the file name)
    ("osm_way_id,traffic\n500,low\n999,low\n", r"row 3: osm_way_id 999 is on no segment"),
    ("osm_way_id,traffic\nabc,low\n", r"row 2: osm_way_id must be an integer, got 'abc'"),
    ("from,to,traffic\nA,B,low\nA,Z,low\n", r"row 3: unknown node 'Z'"),
    ("from,to,traffic\nA,C,low\n", r"row 2: no segment from 'A' to 'C'"),
    ("from,to,traffic\nD,C,low\n", r"row 2: no segment from 'D' to 'C'"),  # against a one-way
    ("from,to,speed_kph\nA,B,-5\n", SPEED + r", got '-5'"),
    ("from,to,speed_kph\nA,B,-0.01\n", SPEED + r", got '-0.01'"),  # 0 is a standing queue
    ("from,to,speed_kph\nA,B,fast\n", SPEED + r", got 'fast'"),
    ("from,to,speed_kph\nA,B,\n", SPEED + r", got ''"),
    ("from,to,speed_kph\nA,B,nan\n", SPEED),
    ("from,to,speed_kph\nA,B,400.5\n", SPEED + r", got '400.5'"),
    ("from,to,speed_kph\nA,B," + "9" * 5000 + "\n", SPEED + r", got '9999.*\(5,000 characters\)$"),
    ("from,to,speed_kph\nA,B,inf\n", SPEED),
    ("from,to,traffic\nA,B,jammed\n",
     r"row 2: traffic must be one of low, average, heavy, got 'jammed'"),
    ("from,to,traffic\nA,B,Low\n", r"row 2: traffic must be one of"),
    ("from,to,traffic,begin,end\nA,B,low,7am,08:00\n", r"row 2: begin: time must be HH:MM"),
    ("from,to,traffic,begin,end\nA,B,low,07:00,25:00\n", r"row 2: end: time must be HH:MM"),
    ("from,to,traffic,begin,end\nA,B,low,07:00,24:30\n", r"row 2: end: time must be HH:MM"),
    ("from,to,traffic,begin,end\nA,B,low,07:61,08:00\n", r"row 2: begin: time must be HH:MM"),
    ("from,to,traffic,begin,end\nA,B,low,08:00,07:00\n", r"row 2: end must be after begin"),
    ("from,to,traffic,begin\nA,B,low,07:00\n", r"time bins need both columns 'begin' and 'end'"),
    ("a,b,traffic\nA,B,low\n", r"key the rows by columns 'from,to' or by 'osm_way_id'"),
    ("from,traffic\nA,low\n", r"key the rows by columns 'from,to' or by 'osm_way_id'"),
    ("from,to,osm_way_id,traffic\nA,B,500,low\n", r"key the rows .*\(one of them\)"),
    ("from,to,speed_kph,traffic\nA,B,30,low\n", r"give column 'speed_kph' or 'traffic'"),
    ("from,to\nA,B\n", r"give column 'speed_kph' or 'traffic'"),
    ("from,to,traffic\n", r"no data rows"),
    ("", r"key the rows"),
]


@pytest.mark.parametrize("text,message", BAD_ROWS)
def test_bad_csv_rows_name_the_file_and_the_row(tmp_path, text, message):
    net_path = put_network(tmp_path, town())
    data = put(tmp_path, "bad.csv", text)
    _, net = load_network_document(net_path)
    with pytest.raises(VpcroError, match=message) as err:
        read_traffic_csv(data, net)
    msg = str(err.value)
    assert msg.startswith(f"{data}: ") and "\n" not in msg


def test_unreadable_csv_files(tmp_path):
    _, net = load_network_document(put_network(tmp_path, town()))
    missing = tmp_path / "missing.csv"
    with pytest.raises(VpcroError, match=r"missing\.csv: cannot read traffic data: No such file"):
        read_traffic_csv(missing, net)
    with pytest.raises(VpcroError, match=r"cannot read traffic data"):
        read_traffic_csv(tmp_path, net)  # a folder
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"from,to,traffic\n\xff\xfe\x00A,B,low\n")
    with pytest.raises(VpcroError, match=r"binary\.csv: not a readable CSV") as err:
        read_traffic_csv(binary, net)
    assert "\n" not in str(err.value)


# --- SUMO edge data -----------------------------------------------------------------------------

def netconvert() -> tuple[str, dict]:
    sumo = pytest.importorskip("sumo")
    pytest.importorskip("sumolib")
    home = Path(sumo.SUMO_HOME)
    exe = shutil.which("netconvert", path=str(home / "bin")) or shutil.which("netconvert")
    if not exe:
        pytest.skip("SUMO's netconvert is not installed")
    return exe, {**os.environ, "SUMO_HOME": str(home)}


@pytest.fixture(scope="module")
def sumo_town(osm_town, tmp_path_factory):
    exe, env = netconvert()
    osm, net_path = osm_town
    sumo_net = tmp_path_factory.mktemp("sumo") / "town.net.xml"
    proc = subprocess.run([exe, "--osm-files", str(osm), "-o", str(sumo_net),
                           "--no-turnarounds", "true", "--no-internal-links", "true"],
                          capture_output=True, text=True, env=env, timeout=60, check=False)
    assert proc.returncode == 0, proc.stderr
    edges = {}  # edge id -> (from junction, to junction, length m)
    for e in ET.parse(sumo_net).getroot().iter("edge"):
        if e.get("function") == "internal":
            continue
        edges[e.get("id")] = (int(e.get("from")), int(e.get("to")),
                              float(e.find("lane").get("length")))
    return sumo_net, net_path, edges


# Which vpcro segment (its osm_node_ids) each SUMO edge runs along, worked out from TOWN_WAYS.
SUMO_TO_SEGMENT = {
    "13#1": (5, 4, 9, 1, 2), "15": (5, 4, 9, 1, 2), "16": (5, 4, 9, 1, 2),  # 5 -> 4 -> 9 -> 1
    "10": (5, 4, 9, 1, 2),                                                  # -> 2 ...
    "-10": (2, 1, 9, 4, 5), "-16": (2, 1, 9, 4, 5), "-15": (2, 1, 9, 4, 5),  # ... and back
    "-13#1": (2, 1, 9, 4, 5),
    "11": (2, 3), "-11": (3, 2), "12": (3, 8, 6), "14": (2, 5), "-14": (5, 2),
    "13#0": (6, 5), "-13#0": (5, 6)}


def edgedata(path: Path, intervals: list[tuple[float, float, dict]]) -> Path:
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', "<meandata>"]
    for begin, end, edges in intervals:
        lines.append(f'  <interval begin="{begin:.2f}" end="{end:.2f}" id="speeds">')
        for edge_id, (speed, sampled) in edges.items():
            speed_attr = "" if speed is None else f' speed="{speed}"'
            lines.append(f'    <edge id="{edge_id}" sampledSeconds="{sampled}"{speed_attr} '
                         f'density="1.0" occupancy="0.5" laneChangedFrom="0"/>')
        lines.append("  </interval>")
    lines.append("</meandata>")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def test_sumo_network_matches_the_import(sumo_town):
    _, net_path, edges = sumo_town
    doc, _ = load_network_document(net_path)
    segs = {tuple(f["properties"]["osm_node_ids"]) for f in doc["features"]
            if f["geometry"]["type"] == "LineString"}
    for edge_id, ids in SUMO_TO_SEGMENT.items():
        frm, to, _ = edges[edge_id]
        assert ids in segs and frm in ids and to in ids
        assert ids.index(frm) < ids.index(to)
    # The service road (17) is in SUMO but not in vpcro's network.
    assert set(edges) - set(SUMO_TO_SEGMENT) == {"17", "-17"}


def expected_speeds(edges, data: dict[str, tuple[float, float]]) -> dict[tuple, float]:
    """km/h per segment: matched length over summed travel time of its SUMO edges."""
    acc = defaultdict(lambda: [0.0, 0.0])
    for edge_id, (speed, sampled) in data.items():
        if edge_id not in SUMO_TO_SEGMENT or not speed or not sampled:
            continue
        length = edges[edge_id][2]
        acc[SUMO_TO_SEGMENT[edge_id]][0] += length
        acc[SUMO_TO_SEGMENT[edge_id]][1] += length / speed
    return {seg: 3.6 * length / seconds for seg, (length, seconds) in acc.items()}


def test_sumo_edge_speeds_land_on_the_right_segments(sumo_town, tmp_path):
    sumo_net, net_path, edges = sumo_town
    first = {"10": (2.0, 60), "16": (8.0, 60), "15": (5.0, 30),  # merged segment 5..2: mixed
             "-10": (8.0, 10), "-16": (8.0, 10), "-15": (8.0, 10),
             "12": (4.0, 100),  # 14.4 km/h on a 50 road: heavy
             "11": (7.0, 50), "-11": (3.0, 50),  # 25.2 vs 10.8 km/h on 30: low / heavy
             "14": (6.0, 40),
             "17": (1.0, 99), "nonexistent": (3.0, 5),  # not on the network: skipped
             "13#0": (None, 0), "13#1": (5.0, 0)}  # no vehicles: skipped
    second = {"10": (8.0, 60), "16": (8.0, 60), "15": (8.0, 60), "12": (13.0, 300),
              "11": (2.0, 150)}
    data = edgedata(tmp_path / "edgedata.xml", [(0, 3600, first), (3600, 7200, second)])
    doc, net = load_network_document(net_path)
    obs = read_sumo_edgedata(data, sumo_net, net)
    assert obs.kind == "speed" and obs.unmatched == 2  # SUMO edges 17 and -17
    assert [tuple(b) for b in obs.bins()] == [(0, 3600), (3600, 7200)]

    out, report = apply_traffic(doc, net, obs, period=parse_period("00:00-01:00"))
    props = {tuple(f["properties"]["osm_node_ids"]): f["properties"] for f in out["features"]
             if f["geometry"]["type"] == "LineString"}
    want = expected_speeds(edges, first)
    assert set(want) == {(5, 4, 9, 1, 2), (2, 1, 9, 4, 5), (3, 8, 6), (2, 3), (3, 2), (2, 5)}
    for seg, speed in want.items():
        p = props[seg]
        assert p["observed_speed_kph"] == pytest.approx(speed, abs=1e-3), seg
        assert p["traffic"] == documented_class(speed, p["free_flow_kph"]), seg
        assert p["traffic_source"] == "observed"
    # The merged segment's speed is its length over the summed time, not a plain mean.
    lengths = [edges[e][2] for e in ("15", "16", "10")]
    harmonic = 3.6 * sum(lengths) / (lengths[0] / 5.0 + lengths[1] / 8.0 + lengths[2] / 2.0)
    assert props[(5, 4, 9, 1, 2)]["observed_speed_kph"] == pytest.approx(harmonic, abs=1e-3)
    assert props[(3, 8, 6)]["traffic"] == "heavy"
    assert props[(2, 3)]["traffic"] == "low" and props[(3, 2)]["traffic"] == "heavy"
    assert props[(2, 1, 9, 4, 5)]["traffic"] == "low"  # 28.8 km/h on 30
    for seg in ((6, 5), (5, 6), (5, 2)):
        assert props[seg]["traffic_source"] == "default" and props[seg]["traffic"] == "average"
    assert report.observed == 6 and report.defaulted == net.n_segments - 6
    assert report.unmatched_records == 2
    assert any("matching no segment" in line for line in report.lines())

    # Both bins: each bin's speed weighted by the seconds sampled in it.
    out, _ = apply_traffic(doc, net, obs, period=parse_period("00:00-02:00"))
    props = {tuple(f["properties"]["osm_node_ids"]): f["properties"] for f in out["features"]
             if f["geometry"]["type"] == "LineString"}
    later = expected_speeds(edges, second)
    # (weights: the sampledSeconds summed over each segment's edges in each bin)
    for seg, s1, s2 in (((3, 8, 6), 100, 300), ((2, 3), 50, 150), ((5, 4, 9, 1, 2), 150, 180)):
        mixed = (want[seg] * s1 + later[seg] * s2) / (s1 + s2)
        assert props[seg]["observed_speed_kph"] == pytest.approx(mixed, abs=1e-3), seg
        assert props[seg]["observed_kph_by_bin"] == {
            "00:00-01:00": pytest.approx(want[seg], abs=1e-3),
            "01:00-02:00": pytest.approx(later[seg], abs=1e-3)}
    assert props[(3, 8, 6)]["traffic"] == documented_class(
        (14.4 * 100 + 46.8 * 300) / 400, 50.0)
    with pytest.raises(VpcroError, match=r"edgedata\.xml has 2 time bins"):
        apply_traffic(doc, net, obs)
    network_from_geojson(out)


def test_bad_sumo_inputs(sumo_town, tmp_path):
    sumo_net, net_path, _ = sumo_town
    _, net = load_network_document(net_path)
    text = put(tmp_path, "not-xml.xml", "speed,edge\n1,2\n")
    with pytest.raises(VpcroError, match=r"not-xml\.xml: not readable SUMO edge data") as err:
        read_sumo_edgedata(text, sumo_net, net)
    assert "\n" not in str(err.value)
    with pytest.raises(VpcroError, match=r"not-xml\.xml: not a readable SUMO network"):
        read_sumo_edgedata(edgedata(tmp_path / "e.xml", [(0, 60, {"11": (5.0, 1)})]), text, net)
    with pytest.raises(VpcroError, match=r"nope\.xml: no such file"):
        read_sumo_edgedata(tmp_path / "nope.xml", sumo_net, net)
    with pytest.raises(VpcroError, match=r"nope\.net\.xml: no such file"):
        read_sumo_edgedata(text, tmp_path / "nope.net.xml", net)
    other = edgedata(tmp_path / "other.xml", [(0, 60, {"17": (5.0, 10), "x": (5.0, 10)})])
    with pytest.raises(VpcroError, match=r"other\.xml: no edge speeds that match the network"):
        read_sumo_edgedata(other, sumo_net, net)
    hand = put_network(tmp_path, town())  # no osm_node_ids to match on
    _, hand_net = load_network_document(hand)
    with pytest.raises(VpcroError, match=r"net\.geojson: segments have no osm_node_ids"):
        read_sumo_edgedata(other, sumo_net, hand_net)


@pytest.mark.parametrize("speed, sampled, needle", [
    (200.0, 10, r"speed \(in km/h\) must be a number in \[0, 400\] km/h, got 720"),
    ("inf", 10, r"speed \(in km/h\) must be a number"),
    ("nan", 10, r"speed \(in km/h\) must be a number"),
    (-3.0, 10, r"speed \(in km/h\) must be a number"),
    (5.0, "inf", r"sampledSeconds must be a positive number"),
    (5.0, -1, r"sampledSeconds must be a positive number")])
def test_sumo_speeds_have_a_range(sumo_town, tmp_path, speed, sampled, needle):
    sumo_net, net_path, _ = sumo_town
    _, net = load_network_document(net_path)
    data = edgedata(tmp_path / "e.xml", [(0, 60, {"12": (5.0, 10), "11": (speed, sampled)})])
    with pytest.raises(VpcroError, match=r"e\.xml: interval 00:00-00:01: edge '11': " + needle):
        read_sumo_edgedata(data, sumo_net, net)


# --- the command --------------------------------------------------------------------------------

def _command() -> list[str]:
    exe = shutil.which("vpcro", path=str(Path(sys.executable).parent))
    return [exe] if exe else [sys.executable, "-m", "vpcro"]


def run(*args) -> subprocess.CompletedProcess:
    env = {**os.environ, "COLUMNS": "120", "NO_COLOR": "1"}
    return subprocess.run([*_command(), *map(str, args)], capture_output=True, text=True,
                          timeout=60, env=env, check=False)


def test_cli_traffic_apply(tmp_path):
    net_path = put_network(tmp_path, town())
    data = put(tmp_path, "speeds.csv", "from,to,speed_kph,begin,end\n"
                                       "A,B,12,07:00,08:00\nA,B,36,08:00,09:00\n"
                                       "C,D,45,07:00,08:00\nC,D,20,08:00,09:00\n")
    bad = put(tmp_path, "bad.csv", "from,to,speed_kph\nA,B,30\nA,B,fast\n")
    ok_dir, err_dir, period_dir = (tmp_path / d for d in ("ok", "err", "period"))
    for d in (ok_dir, err_dir, period_dir):
        d.mkdir()
    jobs = [("traffic", "apply", net_path, data, "-o", ok_dir / "out.geojson", "--period",
             "07:00-08:00", "--thresholds", "0.8,0.4", "--default-class", "heavy"),
            ("traffic", "apply", net_path, bad, "-o", err_dir / "out.geojson"),
            ("traffic", "apply", net_path, data, "-o", period_dir / "out.geojson")]
    with ThreadPoolExecutor(max_workers=3) as pool:
        ok, err, no_period = pool.map(lambda argv: run(*argv), jobs)

    assert ok.returncode == 0 and ok.stderr == "", ok.stderr
    assert "segments with data: 2; without data (kept their class or the default): 5" in ok.stdout
    assert "segments by class: low 1, average 0, heavy 6" in ok.stdout
    assert f"wrote {ok_dir / 'out.geojson'}" in ok.stdout
    out = json.loads((ok_dir / "out.geojson").read_text(encoding="utf-8"))
    props = by_direction(out)
    assert props[("A", "B")]["traffic"] == "heavy"  # 12 / 40 = 0.3 < 0.4
    assert props[("B", "A")]["traffic"] == "heavy"  # no data: --default-class
    assert props[("C", "D")]["traffic"] == "low"  # 45 / 50 = 0.9 >= 0.8
    assert props[("E", "A")]["traffic"] == "heavy" and props[("E", "A")]["traffic_source"] == \
        "default"
    assert out["metadata"]["traffic_data"]["period"] == "07:00-08:00"
    assert out["metadata"]["attribution"] == "test"
    assert vpcro.load_network(ok_dir / "out.geojson").n_segments == 7
    assert sorted(p.name for p in ok_dir.iterdir()) == ["out.geojson"]

    for proc, needle in ((err, f"{bad}: row 3: speed_kph must be a number in [0, 400] km/h, got 'fast'"),
                         (no_period, "has 2 time bins (07:00-08:00 to 08:00-09:00)")):
        assert proc.returncode == 2, (proc.stdout, proc.stderr)
        assert "Traceback" not in proc.stderr and proc.stdout == ""
        lines = proc.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith("vpcro:") and needle in lines[0], lines
    assert list(err_dir.iterdir()) == [] and list(period_dir.iterdir()) == []


# --- the SUMO build script ----------------------------------------------------------------------

def test_sumo_script_simulates_the_imported_roads_and_classes_by_the_same_rule():
    # scripts/sumo_peak.py needs SUMO to run but not to load; its road filter and thresholds must
    # be the importer's, or the simulated traffic lands on roads classed by another rule.
    from repo import load_script

    from vpcro.formats.osm import DRIVABLE
    from vpcro.formats.traffic_data import DEFAULT_THRESHOLDS

    script = load_script("sumo_peak")
    defaults = {name: {k: p.default for k, p in inspect.signature(f).parameters.items()}
                for name, f in (("simulate", script.simulate_peak),
                                ("extract", script.extract_osm_xml),
                                ("shares", script.class_shares))}
    assert defaults["simulate"]["road_types"] == DRIVABLE
    assert defaults["extract"]["road_types"] == DRIVABLE
    assert defaults["shares"]["thresholds"] == DEFAULT_THRESHOLDS
