"""Loading GeoJSON networks: every validation rule of ``load_network``, and what a valid file keeps.

Every problem must come back as one ``VpcroError`` whose single-line message names the file, the
feature (``feature 3``) and the field at fault.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from pyproj import Geod

import vpcro
from vpcro import VpcroError, load_network
from vpcro.core import network as network_module
from vpcro.core.traffic import CLASSES, METRES_PER_MILE, SPEED_MPH


def point(node_id, lon=121.40, lat=31.20):
    return {"type": "Feature", "geometry": {"type": "Point", "coordinates": [lon, lat]},
            "properties": {"id": node_id}}


def line(frm, to, coords, traffic="low", **props):
    return {"type": "Feature", "geometry": {"type": "LineString", "coordinates": coords},
            "properties": {"from": frm, "to": to, "traffic": traffic, **props}}


A, B, C = [121.40, 31.20], [121.41, 31.20], [121.41, 31.21]


def base_doc() -> dict:
    """Nodes a, b, c (features 0-2), segments a->b (feature 3) and b->c (feature 4)."""
    return {"type": "FeatureCollection",
            "features": [point("a", *A), point("b", *B), point("c", *C),
                         line("a", "b", [A, B], length_m=1000.0),
                         line("b", "c", [B, C], traffic="heavy", length_m=1200.0)]}


def write(tmp_path: Path, doc, name: str = "net.geojson") -> Path:
    path = tmp_path / name
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc), encoding="utf-8")
    return path


def rejected(path: Path, *parts: str) -> str:
    """Load ``path``, expecting a one-line VpcroError naming the file, then ``parts`` in order."""
    pattern = ".*".join([re.escape(str(path)), *parts])
    with pytest.raises(VpcroError, match=pattern) as info:
        load_network(path)
    message = str(info.value)
    assert "\n" not in message
    return message


def feature(i: int) -> str:
    return rf"\bfeature {i}\b"


def field(name: str) -> str:
    return re.escape(name)


def test_base_document_is_valid(tmp_path):
    net = load_network(write(tmp_path, base_doc()))
    assert net.n_nodes == 3 and net.n_segments == 2


# --- the file and the collection ---------------------------------------------------------------

def test_missing_file(tmp_path):
    message = rejected(tmp_path / "nowhere.geojson", "cannot read")
    assert "Traceback" not in message


def test_directory_instead_of_file(tmp_path):
    # A folder is read as a binary network (formats.binary): one without its metadata is not.
    rejected(tmp_path, "not a vpcro network folder")


@pytest.mark.parametrize("text", ["", "{not json", '{"type": "FeatureCollection", "features": [',
                                  "\x00\x01", pytest.param("[" * 100_000, id="deep-nesting")])
def test_not_json(tmp_path, text):
    rejected(write(tmp_path, text), "not valid JSON")


def test_not_utf8(tmp_path):
    path = tmp_path / "net.geojson"
    path.write_bytes(b'{"type": "FeatureCollection", "features": [], "x": "\xff\xfe\xfa"}')
    rejected(path, "not valid JSON")


def test_integer_too_long_to_parse(tmp_path):
    # Python's json refuses integers of more than 4300 digits with a plain ValueError.
    doc = json.dumps(base_doc()).replace("1000.0", "1" * 5000)
    rejected(write(tmp_path, doc), "not valid JSON")


@pytest.mark.parametrize("doc", [[], {"type": "Feature"}, {"features": []}, "FeatureCollection",
                                 None])
def test_not_a_feature_collection(tmp_path, doc):
    rejected(write(tmp_path, json.dumps(doc)), "FeatureCollection")


@pytest.mark.parametrize("features", [None, {}, "a", 3])
def test_features_not_a_list(tmp_path, features):
    doc = base_doc()
    doc["features"] = features
    rejected(write(tmp_path, doc), field("'features' must be a list"))


def test_metadata_not_an_object(tmp_path):
    doc = base_doc()
    doc["metadata"] = ["name"]
    rejected(write(tmp_path, doc), field("'metadata'"))


@pytest.mark.parametrize("bad", [[], "Feature", 3, {"type": "Point"}, {"geometry": None}])
def test_feature_that_is_not_a_feature(tmp_path, bad):
    doc = base_doc()
    doc["features"][3] = bad
    rejected(write(tmp_path, doc), feature(3), "not a GeoJSON Feature")


@pytest.mark.parametrize("props", [None, [], "id"])
def test_properties_not_an_object(tmp_path, props):
    doc = base_doc()
    doc["features"][3]["properties"] = props
    rejected(write(tmp_path, doc), feature(3), field("properties"))


# --- nodes -------------------------------------------------------------------------------------

def test_duplicate_node_id(tmp_path):
    doc = base_doc()
    doc["features"][2]["properties"]["id"] = "a"
    message = rejected(write(tmp_path, doc), feature(2), field("properties.id"))
    assert "duplicates feature 0" in message


def test_node_without_id(tmp_path):
    doc = base_doc()
    del doc["features"][1]["properties"]["id"]
    rejected(write(tmp_path, doc), feature(1), field("properties.id"))


@pytest.mark.parametrize("bad_id", [1.0, 1.5, True, False, None, ["a"], {"a": 1}])
def test_node_id_not_string_or_integer(tmp_path, bad_id):
    doc = base_doc()
    doc["features"][1]["properties"]["id"] = bad_id
    rejected(write(tmp_path, doc), feature(1), field("properties.id"))


@pytest.mark.parametrize("coords", [[121.4], [121.4, 31.2, 0.0, 1.0], ["121.4", 31.2],
                                    [True, 31.2], [None, 31.2], 121.4, None, [[121.4, 31.2]]])
def test_point_with_bad_coordinates(tmp_path, coords):
    doc = base_doc()
    doc["features"][1]["geometry"]["coordinates"] = coords
    rejected(write(tmp_path, doc), feature(1), field("geometry"))


@pytest.mark.parametrize("coords", [[180.5, 31.2], [-181.0, 31.2], [121.4, 90.01], [121.4, -91],
                                    pytest.param([10 ** 400, 31.2], id="huge-int")])
def test_point_out_of_range(tmp_path, coords):
    doc = base_doc()
    doc["features"][1]["geometry"]["coordinates"] = coords
    rejected(write(tmp_path, doc), feature(1), field("geometry"))


def test_point_with_nan_coordinate(tmp_path):
    doc = base_doc()
    doc["features"][1]["geometry"]["coordinates"] = [float("nan"), 31.2]
    rejected(write(tmp_path, doc), feature(1), field("geometry"))


@pytest.mark.parametrize("geometry", [
    {"type": "Polygon", "coordinates": [[A, B, C, A]]},
    {"type": "MultiLineString", "coordinates": [[A, B]]},
    {"coordinates": [A, B]},
    None,
    "LineString",
])
def test_geometry_neither_point_nor_linestring(tmp_path, geometry):
    doc = base_doc()
    doc["features"][3]["geometry"] = geometry
    rejected(write(tmp_path, doc), feature(3), field("geometry"))


# --- segments ----------------------------------------------------------------------------------

@pytest.mark.parametrize("coords", [[A], [], None, A, [A, [121.41]], [A, ["x", "y"]],
                                    [A, [True, 31.2]], [A, [200.0, 31.2]], [A, [121.41, 95.0]]])
def test_linestring_with_bad_positions(tmp_path, coords):
    doc = base_doc()
    doc["features"][3]["geometry"]["coordinates"] = coords
    rejected(write(tmp_path, doc), feature(3), field("geometry"))


@pytest.mark.parametrize("key", ["from", "to"])
def test_segment_names_unknown_node(tmp_path, key):
    doc = base_doc()
    doc["features"][3]["properties"][key] = "zz"
    message = rejected(write(tmp_path, doc), feature(3), field(f"properties.{key}"))
    assert "'zz'" in message


@pytest.mark.parametrize("key", ["from", "to"])
@pytest.mark.parametrize("ref", [["a"], {"id": "a"}, True, None, 1.0])
def test_segment_names_a_node_with_a_non_id_value(tmp_path, key, ref):
    doc = base_doc()
    doc["features"][3]["properties"][key] = ref
    rejected(write(tmp_path, doc), feature(3), field(f"properties.{key}"))


@pytest.mark.parametrize("key", ["from", "to"])
def test_segment_missing_end(tmp_path, key):
    doc = base_doc()
    del doc["features"][3]["properties"][key]
    rejected(write(tmp_path, doc), feature(3), field(f"properties.{key}"))


def test_string_end_does_not_name_integer_node(tmp_path):
    doc = base_doc()
    doc["features"][0]["properties"]["id"] = 1
    doc["features"][3]["properties"]["from"] = "1"
    rejected(write(tmp_path, doc), feature(3), field("properties.from"))


@pytest.mark.parametrize("value", [None, -1.0, 0, 0.0, -0.0, True, False, "1000", [1000],
                                   {"m": 1}, pytest.param(10 ** 400, id="huge-int")])
def test_bad_length_m(tmp_path, value):
    doc = base_doc()
    doc["features"][3]["properties"]["length_m"] = value
    rejected(write(tmp_path, doc), feature(3), field("properties.length_m"))


@pytest.mark.parametrize("value", [float("nan"), float("inf"), float("-inf")])
def test_non_finite_length_m(tmp_path, value):
    doc = base_doc()
    doc["features"][3]["properties"]["length_m"] = value
    text = json.dumps(doc)  # writes NaN / Infinity, which Python's json reads back
    rejected(write(tmp_path, text), feature(3), field("properties.length_m"))


@pytest.mark.parametrize("value", ["medium", "Low", "", None, 0, ["low"]])
def test_unknown_traffic_class(tmp_path, value):
    doc = base_doc()
    doc["features"][3]["properties"]["traffic"] = value
    message = rejected(write(tmp_path, doc), feature(3), field("properties.traffic"))
    assert all(c in message for c in CLASSES)


def test_missing_traffic_class(tmp_path):
    doc = base_doc()
    del doc["features"][3]["properties"]["traffic"]
    message = rejected(write(tmp_path, doc), feature(3), field("properties.traffic"))
    assert "missing" in message


@pytest.mark.parametrize("value", ["yes", "false", 0, 1, None, []])
def test_oneway_not_a_bool(tmp_path, value):
    doc = base_doc()
    doc["features"][4]["properties"]["oneway"] = value
    rejected(write(tmp_path, doc), feature(4), field("properties.oneway"))


def test_zero_length_geometry_without_length_m(tmp_path):
    doc = base_doc()
    del doc["features"][3]["properties"]["length_m"]
    doc["features"][3]["geometry"]["coordinates"] = [A, list(A)]
    rejected(write(tmp_path, doc), feature(3), field("geometry"), field("properties.length_m"))


def test_zero_length_geometry_with_length_m_is_accepted(tmp_path):
    doc = base_doc()
    doc["features"][3]["geometry"]["coordinates"] = [A, list(A)]
    net = load_network(write(tmp_path, doc))
    assert net.length_mi[0] == pytest.approx(1000.0 / METRES_PER_MILE)


def test_error_names_the_first_bad_feature(tmp_path):
    doc = base_doc()
    doc["features"][3]["properties"]["traffic"] = "bad"
    doc["features"][4]["properties"]["traffic"] = "worse"
    message = rejected(write(tmp_path, doc), feature(3), field("properties.traffic"))
    assert "feature 4" not in message


# --- what a valid file keeps --------------------------------------------------------------------

def test_integer_and_string_ids_are_distinct_nodes(tmp_path):
    doc = {"type": "FeatureCollection", "features": [
        point(1, *A), point("1", *B), point("x", *C),
        line(1, "1", [A, B], length_m=100.0),
        line("1", "x", [B, C], length_m=200.0),
    ]}
    net = load_network(write(tmp_path, doc))
    assert net.node_ids == (1, "1", "x")
    assert [type(i) for i in net.node_ids] == [int, str, str]
    assert net.node_index(1) == 0
    assert net.node_index("1") == 1  # the string id wins over the integer id it spells
    s = int(np.flatnonzero(net.length_mi == 100.0 / METRES_PER_MILE)[0])
    assert (net.tail[s], net.head[s]) == (0, 1)
    s = int(np.flatnonzero(net.length_mi == 200.0 / METRES_PER_MILE)[0])
    assert (net.tail[s], net.head[s]) == (1, 2)


def test_string_spelling_an_integer_id_finds_it(tmp_path):
    doc = {"type": "FeatureCollection", "features": [
        point(1, *A), point(-2, *B), line(1, -2, [A, B], length_m=100.0)]}
    net = load_network(write(tmp_path, doc))
    assert net.node_ids == (1, -2)
    assert net.node_index("1") == net.node_index(1) == 0
    assert net.node_index(" -2 ") == net.node_index(-2) == 1


@pytest.mark.parametrize("query", [True, 1.0, "2", "x", "", "--1", "1-", "²", "1.0", "0x1"])
def test_node_index_rejects_what_is_not_an_id(tmp_path, query):
    doc = {"type": "FeatureCollection", "features": [
        point(1, *A), point(-2, *B), line(1, -2, [A, B], length_m=100.0)]}
    path = write(tmp_path, doc)
    net = load_network(path)
    with pytest.raises(VpcroError, match=re.escape(str(path))) as info:
        net.node_index(query)
    assert "unknown node" in str(info.value) and "\n" not in str(info.value)


def test_oneway_defaults_to_true(tmp_path):
    net = load_network(write(tmp_path, base_doc()))
    a, b, c = (net.node_index(x) for x in "abc")
    pairs = {(int(net.tail[s]), int(net.head[s])) for s in range(net.n_segments)}
    assert pairs == {(a, b), (b, c)}
    assert not net.reversed.any()


def test_explicit_oneway_true(tmp_path):
    doc = base_doc()
    doc["features"][3]["properties"]["oneway"] = True
    assert load_network(write(tmp_path, doc)).n_segments == 2


def test_two_way_segment_adds_the_reverse_with_reversed_geometry(tmp_path):
    mid = [121.405, 31.201]
    doc = base_doc()
    doc["features"][3] = line("a", "b", [A, mid, B], traffic="average", oneway=False,
                              length_m=1000.0, name="Main St")
    net = load_network(write(tmp_path, doc))
    a, b = net.node_index("a"), net.node_index("b")
    assert net.n_segments == 3
    fwd = [s for s in range(net.n_segments) if (net.tail[s], net.head[s]) == (a, b)]
    back = [s for s in range(net.n_segments) if (net.tail[s], net.head[s]) == (b, a)]
    assert len(fwd) == len(back) == 1
    fwd, back = fwd[0], back[0]
    assert not net.reversed[fwd] and net.reversed[back]
    assert net.feature[fwd] == net.feature[back] == 3
    assert net.segment_geometry(fwd) == [A, mid, B]
    assert net.segment_geometry(back) == [B, mid, A]
    assert net.length_mi[fwd] == net.length_mi[back] == 1000.0 / METRES_PER_MILE
    assert net.traffic[fwd] == net.traffic[back] == CLASSES.index("average")
    assert net.segment_properties(back) == net.segment_properties(fwd) == {"name": "Main St"}


@pytest.mark.parametrize("name", ["porto", "helsinki"])
@pytest.mark.parametrize("per_route", [False, True])
def test_route_coordinates_as_json_text_read_back_as_its_geometry(name, per_route, monkeypatch):
    net = vpcro.load_network(name)
    if per_route:  # a region's: the route's points written when it is asked for
        monkeypatch.setattr(network_module, "MAX_TEXT_POINTS", 0)
    rng = np.random.default_rng(4)
    for o in rng.integers(net.n_nodes, size=5).tolist():
        tree = vpcro.tree(net, o, "distance")
        for d in rng.integers(net.n_nodes, size=20).tolist():
            if d != o:
                segs = tree.path(d)
                assert json.loads(net.path_coordinates_json(segs)) == net.path_geometry(segs)


def test_route_coordinates_as_json_text_keep_altitudes(tmp_path):
    doc = base_doc()
    for f, z in zip(doc["features"][:3], (10.0, 11.0, 9.25)):  # every position has an altitude
        f["geometry"]["coordinates"].append(z)
    doc["features"][3] = line("a", "b", [[*A, 10.0], [121.405, 31.2, 12.5], [*B, 11.0]],
                              length_m=1000.0)
    doc["features"][4] = line("b", "c", [[*B, 11.0], [*C, 9.25]], length_m=1200.0)
    net = load_network(write(tmp_path, doc))
    segs = vpcro.tree(net, net.node_index("a"), "distance").path(net.node_index("c"))
    got = json.loads(net.path_coordinates_json(segs))
    assert got == net.path_geometry(segs) and [p[2] for p in got] == [10.0, 12.5, 11.0, 9.25]


def test_length_from_geodesic_when_length_m_absent(tmp_path):
    coords = [A, [121.405, 31.203], B]
    doc = base_doc()
    doc["features"][3] = line("a", "b", coords, oneway=False)
    net = load_network(write(tmp_path, doc))
    metres = Geod(ellps="WGS84").line_length([c[0] for c in coords], [c[1] for c in coords])
    a, b = net.node_index("a"), net.node_index("b")
    for s in range(net.n_segments):
        if {int(net.tail[s]), int(net.head[s])} == {a, b}:
            assert net.length_mi[s] * METRES_PER_MILE == pytest.approx(metres, rel=1e-9)
    # the other segment keeps its given length
    c = net.node_index("c")
    s = next(s for s in range(net.n_segments) if net.head[s] == c)
    assert net.length_mi[s] == 1200.0 / METRES_PER_MILE


def test_length_m_wins_over_geometry(tmp_path):
    net = load_network(write(tmp_path, base_doc()))
    assert sorted(net.length_mi) == [1000.0 / METRES_PER_MILE, 1200.0 / METRES_PER_MILE]


def test_integer_length_m(tmp_path):
    doc = base_doc()
    doc["features"][3]["properties"]["length_m"] = 1609
    net = load_network(write(tmp_path, doc))
    assert 1609 / METRES_PER_MILE in net.length_mi


def test_time_follows_traffic_class_speed(tmp_path):
    net = load_network(write(tmp_path, base_doc()))
    for s in range(net.n_segments):
        assert net.time_h[s] == pytest.approx(net.length_mi[s] / SPEED_MPH[net.traffic[s]],
                                              rel=1e-15)
    assert sorted(CLASSES[c] for c in net.traffic) == ["heavy", "low"]


def test_extra_properties_are_passed_through(tmp_path):
    doc = base_doc()
    doc["features"][3]["properties"].update(name="Ring Rd", lanes=2, osm={"way": 42}, oneway=True)
    net = load_network(write(tmp_path, doc))
    a = net.node_index("a")
    s = net.segments_from(a)[0]
    assert net.segment_properties(s) == {"name": "Ring Rd", "lanes": 2, "osm": {"way": 42}}
    other = net.segments_from(net.node_index("b"))[0]
    assert net.segment_properties(other) == {}


def test_metadata_and_source_are_kept(tmp_path):
    doc = base_doc()
    doc["metadata"] = {"name": "tiny", "licence": "CC0-1.0", "sources": ["hand-made"]}
    path = write(tmp_path, doc)
    net = load_network(path)
    assert net.metadata == doc["metadata"]
    assert net.source == str(path)


def test_metadata_defaults_to_empty(tmp_path):
    assert load_network(write(tmp_path, base_doc())).metadata == {}


def test_nodes_keep_coordinates_and_file_order(tmp_path):
    doc = base_doc()
    doc["features"].insert(0, point("z", 121.5, 31.3))
    net = load_network(write(tmp_path, doc))
    assert net.node_ids == ("z", "a", "b", "c")
    assert list(net.lon) == [121.5, A[0], B[0], C[0]]
    assert list(net.lat) == [31.3, A[1], B[1], C[1]]


def test_segment_may_precede_its_nodes(tmp_path):
    doc = base_doc()
    doc["features"] = doc["features"][3:] + doc["features"][:3]
    net = load_network(write(tmp_path, doc))
    assert net.n_nodes == 3 and net.n_segments == 2


def test_arrays_are_read_only(tmp_path):
    doc = base_doc()
    doc["features"][3]["properties"]["oneway"] = False
    net = load_network(write(tmp_path, doc))
    for name in ("lon", "lat", "indptr", "tail", "head", "length_mi", "traffic", "time_h",
                 "feature", "reversed"):
        arr = getattr(net, name)
        with pytest.raises(ValueError):
            arr[0] = arr[0]
    with pytest.raises(dataclasses.FrozenInstanceError):
        net.lon = np.zeros(3)


def test_loading_does_not_change_the_document():
    # network_from_geojson must not mutate the caller's parsed document
    from vpcro.formats.geojson import network_from_geojson

    doc = base_doc()
    doc["features"][3]["properties"].update(oneway=False, name="x")
    del doc["features"][3]["properties"]["length_m"]
    before = copy.deepcopy(doc)
    network_from_geojson(doc)
    assert doc == before


def _check_csr(net):
    n = net.n_nodes
    assert len(net.indptr) == n + 1
    assert net.indptr[0] == 0 and net.indptr[-1] == net.n_segments
    assert np.all(np.diff(net.indptr) >= 0)
    assert np.all(np.diff(net.tail) >= 0)
    for u in range(n):
        assert np.all(net.tail[net.segments_from(u)] == u)
    assert len(net.head) == len(net.length_mi) == len(net.traffic) == len(net.time_h) == \
        len(net.feature) == len(net.reversed) == net.n_segments


def test_csr_invariants_on_unsorted_file(tmp_path):
    # segments listed with tails out of order, a two-way one among them, and a node with none
    D = [121.42, 31.21]
    doc = {"type": "FeatureCollection", "features": [
        point("a", *A), point("b", *B), point("c", *C), point("d", *D),
        point("lonely", 121.3, 31.1),
        line("c", "a", [C, A], length_m=10.0),
        line("a", "b", [A, B], length_m=20.0, oneway=False),
        line("c", "d", [C, D], length_m=30.0),
        line("b", "c", [B, C], length_m=40.0),
        line("a", "c", [A, C], length_m=50.0),
    ]}
    net = load_network(write(tmp_path, doc))
    _check_csr(net)
    assert net.n_segments == 6
    # each segment still carries its own feature's length and ends
    got = {(int(net.feature[s]) - 5, int(net.reversed[s])): net.length_mi[s] * METRES_PER_MILE
           for s in range(net.n_segments)}
    assert got == pytest.approx({(0, 0): 10.0, (1, 0): 20.0, (1, 1): 20.0, (2, 0): 30.0,
                                 (3, 0): 40.0, (4, 0): 50.0})
    ends = {(net.node_ids[net.tail[s]], net.node_ids[net.head[s]]) for s in range(net.n_segments)}
    assert ends == {("c", "a"), ("a", "b"), ("b", "a"), ("c", "d"), ("b", "c"), ("a", "c")}
    assert len(net.segments_from(net.node_index("lonely"))) == 0


@pytest.mark.parametrize("name", ["example-grid", "default"])
def test_shipped_network_is_valid(name):
    net = load_network(None if name == "default" else vpcro.formats.geojson.shipped_network_path(name))
    _check_csr(net)
    assert net.n_nodes > 0 and net.n_segments > 0
    assert net.metadata.get("name")
    assert np.all(net.length_mi > 0) and np.all(np.isfinite(net.length_mi))
    assert set(np.unique(net.traffic)) <= set(range(len(CLASSES)))
    assert all(math.isfinite(x) for x in net.summary()["bbox"])


# --- ranges, empty networks, sizes: what would make a figure infinite or a load unbounded -------

def test_lengths_at_the_ends_of_their_range_load(tmp_path):
    low, high = vpcro._checks.SEGMENT_LENGTH_M.low, vpcro._checks.SEGMENT_LENGTH_M.high
    doc = base_doc()
    doc["features"][3]["properties"]["length_m"] = low
    doc["features"][4]["properties"]["length_m"] = high
    net = load_network(write(tmp_path, doc))
    assert sorted(net.length_mi * METRES_PER_MILE) == pytest.approx([low, high])


@pytest.mark.parametrize("value", [np.nextafter(0.001, 0), 5e-324, 1e-300,
                                   np.nextafter(1e6, 2e6), 1e300])
def test_length_m_outside_its_range(tmp_path, value):
    doc = base_doc()
    doc["features"][3]["properties"]["length_m"] = float(value)
    message = rejected(write(tmp_path, doc), feature(3), field("properties.length_m"),
                       re.escape("[0.001, 1000000] m"))
    assert len(message) < 300


def test_a_geometry_longer_than_any_segment_needs_a_length(tmp_path):
    doc = base_doc()
    del doc["features"][3]["properties"]["length_m"]
    doc["features"][3]["geometry"]["coordinates"] = [A, [-58.0, -34.0], B]  # via Buenos Aires
    rejected(write(tmp_path, doc), feature(3), field("geometry"), "1000000",
             field("properties.length_m"))


@pytest.mark.parametrize("features", [[], [point("a"), point("b")]],
                         ids=["no features", "nodes only"])
def test_a_network_without_segments_is_refused(tmp_path, features):
    path = write(tmp_path, {"type": "FeatureCollection", "features": features})
    rejected(path, "no segments")


@pytest.mark.parametrize("nodes", [0, 2])
def test_build_network_refuses_empty_segment_arrays(nodes):
    with pytest.raises(VpcroError, match="no segments"):
        vpcro.build_network([f"n{i}" for i in range(nodes)], [0.0] * nodes, [0.0] * nodes,
                            tail=[], head=[], length_mi=[], traffic=[])


@pytest.mark.parametrize("bad, needle", [
    (dict(length_mi=[math.nan]), "segment 0: length_mi"),
    (dict(length_mi=[1e-300]), "segment 0: length_mi"),
    (dict(length_mi=[1e9]), "segment 0: length_mi"),
    (dict(length_mi=["1.0"]), "length_mi must be a list of numbers"),
    (dict(lon=[math.inf, 0.0]), "node 0: lon"),
    (dict(lat=[0.0, 91.0]), "node 1: lat"),
    (dict(lon=[0.0]), "one entry per node"),
    (dict(node_ids=["a", "x" * 201]), "node 1: id"),
    (dict(node_ids=["a", ""]), "node 1: id"),
    (dict(node_ids=["a", 2 ** 63]), "node 1: id must be a 64-bit integer"),
    (dict(tail=[0.5]), "tail must be a list of integers"),
])
def test_build_network_checks_what_the_loader_checks(bad, needle):
    arrays = dict(node_ids=["a", "b"], lon=[0.0, 0.001], lat=[0.0, 0.0], tail=[0], head=[1],
                  length_mi=[1.0], traffic=[0], **{})
    arrays.update(bad)
    node_ids, lon, lat = arrays.pop("node_ids"), arrays.pop("lon"), arrays.pop("lat")
    with pytest.raises(VpcroError, match=re.escape(needle)) as info:
        vpcro.build_network(node_ids, lon, lat, **arrays)
    assert len(str(info.value)) < 300


@pytest.mark.parametrize("node_id, needle", [
    ("", "string of 1 to 200 characters"), ("x" * 201, "string of 1 to 200 characters"),
    (2 ** 63, "64-bit integer"), (-(2 ** 63) - 1, "64-bit integer")])
def test_node_ids_have_a_bounded_length(tmp_path, node_id, needle):
    doc = base_doc()
    doc["features"][0]["properties"]["id"] = node_id
    message = rejected(write(tmp_path, doc), feature(0), field("properties.id"), needle)
    assert len(message) < 300


def test_the_longest_node_ids_load_and_route(tmp_path):
    doc = base_doc()
    doc["features"][0]["properties"]["id"] = "a" * 200
    doc["features"][3]["properties"]["from"] = "a" * 200
    doc["features"][1]["properties"]["id"] = 2 ** 63 - 1
    doc["features"][3]["properties"]["to"] = 2 ** 63 - 1
    doc["features"][4]["properties"]["from"] = 2 ** 63 - 1
    net = load_network(write(tmp_path, doc))
    assert vpcro.route(net, "a" * 200, "c", "CV").nodes == ["a" * 200, 2 ** 63 - 1, "c"]
    assert net.node_index(str(2 ** 63 - 1)) == 1


@pytest.mark.parametrize("text", ["NaN", '[1, {"y": Infinity}]', "-Infinity", "1e400",
                                  "123456789012345678901234567890"])
def test_passed_through_numbers_must_be_writable_again(tmp_path, text):
    """Segment properties go into every route and network written: NaN, Infinity, 1e400 (read
    as inf) and integers beyond 64 bits would break strict JSON or the service's writer."""
    doc = base_doc()
    doc["features"][3]["properties"]["x"] = "PLACEHOLDER"
    raw = json.dumps(doc).replace('"PLACEHOLDER"', text)
    rejected(write(tmp_path, raw), feature(3), re.escape("properties.x holds the number"))


def test_metadata_numbers_must_be_writable_again(tmp_path):
    text = json.dumps(base_doc())[:-1] + ', "metadata": {"name": "x", "scale": NaN}}'
    rejected(write(tmp_path, text), re.escape("metadata.scale"))


def test_a_third_coordinate_must_be_a_plain_number(tmp_path):
    doc = base_doc()
    doc["features"][3]["geometry"]["coordinates"] = [[*A, 10 ** 30], B]
    rejected(write(tmp_path, doc), feature(3), field("geometry"))


def test_a_device_is_not_read(tmp_path):
    with pytest.raises(VpcroError, match=r"^/dev/zero: cannot read network file: not a regular"):
        load_network("/dev/zero")


def test_a_file_over_the_size_limit_is_refused_unread(tmp_path, monkeypatch):
    monkeypatch.setattr(vpcro.formats.geojson, "MAX_NETWORK_BYTES", 1 << 20)
    path = write(tmp_path, json.dumps(base_doc()) + " " * (1 << 20))
    rejected(path, "larger than 1 MiB")


def test_a_failing_write_names_the_file_and_the_reason(tmp_path):
    """A write that the file system refuses (here: beyond the process's file size limit, EFBIG)
    is one line naming the file, and no partial file is left."""
    import subprocess
    import sys

    out = tmp_path / "big.geojson"
    code = ("import resource, sys, vpcro\n"
            "from vpcro.formats.geojson import write_network_document\n"
            "resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))\n"
            "doc = {'type': 'FeatureCollection', 'features': [], 'metadata': {'x': 'y' * 10000}}\n"
            "try:\n"
            "    write_network_document(doc, sys.argv[1])\n"
            "except vpcro.VpcroError as exc:\n"
            "    print(exc)\n")
    proc = subprocess.run([sys.executable, "-c", code, str(out)], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0 and not proc.stderr, proc.stderr
    assert proc.stdout.strip() == f"{out}: cannot write: File too large"
    assert not out.exists() and list(tmp_path.iterdir()) == []
