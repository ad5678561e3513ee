"""The turn list of a route: manoeuvres on hand-made junctions, streets, merging, units, and a
real route of the shipped Porto network."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from clirun import run_cli

import vpcro
from vpcro.core import turns as T
from vpcro.core.traffic import METRES_PER_MILE
from vpcro.formats.geojson import load_network, network_from_geojson

# Near Porto: 0.001 degrees of longitude is about 84 m, of latitude about 111 m.
LON0, LAT0 = -8.60, 41.15


def _net(nodes: dict, segments: list, metadata: dict | None = None):
    """A network of ``nodes`` ({id: (dx, dy)} in thousandths of a degree) and ``segments``
    ([(from, to, properties, via)], ``via`` extra points, one-way)."""
    return network_from_geojson(_doc(nodes, segments, metadata))


def _doc(nodes: dict, segments: list, metadata: dict | None = None) -> dict:
    """``_net``'s GeoJSON document."""
    feats = [{"type": "Feature", "properties": {"id": i},
              "geometry": {"type": "Point",
                           "coordinates": [LON0 + x / 1000, LAT0 + y / 1000]}}
             for i, (x, y) in nodes.items()]
    for a, b, props, *via in segments:
        pts = [nodes[a], *(via[0] if via else []), nodes[b]]
        feats.append({"type": "Feature",
                      "properties": {"from": a, "to": b, "traffic": "low", **props},
                      "geometry": {"type": "LineString",
                                   "coordinates": [[LON0 + x / 1000, LAT0 + y / 1000]
                                                   for x, y in pts]}})
    return {"type": "FeatureCollection", "metadata": metadata or {}, "features": feats}


def _segments(net, *node_ids):
    """The segments joining consecutive nodes."""
    out = []
    for u, v in zip(node_ids, node_ids[1:]):
        ui, vi = net.node_index(u), net.node_index(v)
        out.append(next(s for s in net.segments_from(ui) if net.head[s] == vi))
    return out


def _kinds(turns):
    return [(t.maneuver, t.street) for t in turns]


# A T junction at B: Main St comes from the west; North Rd goes north, South Rd south; High
# St goes on east (Main St changes its name at B).
T_NODES = {"A": (0, 0), "B": (2, 0), "C": (2, 2), "D": (2, -2), "E": (4, 0), "F": (6, 0)}
T_SEGS = [("A", "B", {"name": "Main St", "oneway": False}),
          ("B", "C", {"name": "North Rd", "oneway": False}),
          ("B", "D", {"name": "South Rd", "oneway": False}),
          ("B", "E", {"name": "High St", "oneway": False}),
          ("E", "F", {"name": "High St", "oneway": False})]


def test_t_junction_left_and_right():
    net = _net(T_NODES, T_SEGS)
    left = T.turn_list(net, _segments(net, "A", "B", "C"))
    assert _kinds(left) == [("depart", "Main St"), ("left", "North Rd"), ("arrive", "North Rd")]
    assert left[1].angle_deg == pytest.approx(-90, abs=2)
    right = T.turn_list(net, _segments(net, "A", "B", "D"))
    assert _kinds(right) == [("depart", "Main St"), ("right", "South Rd"),
                             ("arrive", "South Rd")]
    assert T.instruction(right[0]) == "Head east on Main St"
    assert T.instruction(right[1]) == "Turn right onto South Rd"
    # Coming down North Rd, High St is to the left.
    down = T.turn_list(net, _segments(net, "C", "B", "E"))
    assert _kinds(down)[1] == ("left", "High St")


def test_straight_on_where_the_name_changes_and_one_street_is_one_instruction():
    net = _net(T_NODES, T_SEGS)
    segs = _segments(net, "A", "B", "E", "F")
    turns = T.turn_list(net, segs)
    # Main St to High St is straight on; High St's two segments are one instruction.
    assert _kinds(turns) == [("depart", "Main St"), ("continue", "High St"),
                             ("arrive", "High St")]
    assert T.instruction(turns[1]) == "Continue onto High St"
    metres = net.length_mi[segs] * METRES_PER_MILE
    assert turns[0].distance_m == pytest.approx(metres[0])
    assert turns[1].distance_m == pytest.approx(metres[1] + metres[2])
    assert [t.first for t in turns] == [0, 1, 3]


def test_a_bend_of_one_street_is_no_instruction_but_a_turn_at_a_junction_is():
    nodes = {"A": (0, 0), "B": (2, 0), "C": (2, 2), "D": (4, 0)}
    bend = _net(nodes, [("A", "B", {"name": "Rua X"}), ("B", "C", {"name": "Rua X"})])
    assert _kinds(T.turn_list(bend, _segments(bend, "A", "B", "C"))) == [
        ("depart", "Rua X"), ("arrive", "Rua X")]
    fork = _net(nodes, [("A", "B", {"name": "Rua X"}), ("B", "C", {"name": "Rua X"}),
                        ("B", "D", {"name": "Rua Y"})])
    turns = T.turn_list(fork, _segments(fork, "A", "B", "C"))
    assert _kinds(turns) == [("depart", "Rua X"), ("left", "Rua X"), ("arrive", "Rua X")]
    assert T.instruction(turns[1]) == "Turn left to stay on Rua X"


def _towards(angle_deg: float, metres: float = 200.0, at=(2.0, 0.0)) -> tuple[float, float]:
    """The point ``metres`` from ``at`` (thousandths of a degree) heading ``angle_deg`` right of
    east."""
    a = math.radians(angle_deg)
    scale = math.cos(math.radians(LAT0))
    return (at[0] + metres * math.cos(a) / (84.0 * scale / math.cos(math.radians(41.15))),
            at[1] - metres * math.sin(a) / 111.2)


def _junction(*ways):
    """A road "EN 105" from A east to B, and from B ``ways`` of (node, angle, properties)."""
    nodes = {"A": (0, 0), "B": (2, 0), **{n: _towards(a) for n, a, _ in ways}}
    return _net(nodes, [("A", "B", {"ref": "EN 105", "highway": "primary"}),
                        *(("B", n, props) for n, _, props in ways)])


EN105 = {"ref": "EN 105", "highway": "primary"}


def test_a_fork_that_stays_on_the_road_is_keep_left_or_right():
    net = _junction(("C", 25, EN105), ("D", -20, {"name": "Rua Y", "highway": "primary"}))
    right = T.turn_list(net, _segments(net, "A", "B", "C"))
    assert _kinds(right) == [("depart", "EN 105"), ("keep-right", "EN 105"),
                             ("arrive", "EN 105")]
    assert T.instruction(right[1]) == "Keep right to stay on EN 105"
    left = T.turn_list(net, _segments(net, "A", "B", "D"))
    assert _kinds(left)[1] == ("keep-left", "Rua Y")
    assert T.instruction(left[1]) == "Keep left onto Rua Y"
    assert sum(t.distance_m for t in right) == pytest.approx(
        float(net.length_mi[_segments(net, "A", "B", "C")].sum()) * METRES_PER_MILE)


def test_a_slight_bend_of_the_road_past_turns_off_it_is_no_instruction():
    # The road bends 25 degrees right; the other ways are a sharp left and a right turn.
    net = _junction(("C", 25, EN105), ("D", -140, EN105),
                    ("E", 90, {"name": "Rua Z", "highway": "residential"}))
    assert _kinds(T.turn_list(net, _segments(net, "A", "B", "C"))) == [
        ("depart", "EN 105"), ("arrive", "EN 105")]
    # Off the road, the same bend is a slight turn onto the next street.
    net = _junction(("C", 25, {"name": "Rua Y"}), ("D", -140, EN105))
    assert _kinds(T.turn_list(net, _segments(net, "A", "B", "C")))[1] == (
        "slight-right", "Rua Y")


def test_a_slight_turn_off_a_road_that_goes_on_ahead_is_no_fork():
    net = _junction(("C", 30, {"name": "Rua Y"}), ("D", 5, EN105))
    assert _kinds(T.turn_list(net, _segments(net, "A", "B", "C")))[1] == (
        "slight-right", "Rua Y")
    # Straight on along the road past it is no instruction.
    assert len(T.turn_list(net, _segments(net, "A", "B", "D"))) == 2


def test_a_ramp_leaving_a_motorway_is_keep_right_and_staying_on_is_nothing():
    a28 = {"ref": "A 28", "highway": "motorway"}
    nodes = {"A": (0, 0), "B": (2, 0), "C": _towards(-1), "D": _towards(8)}
    net = _net(nodes, [("A", "B", a28), ("B", "C", a28),
                       ("B", "D", {"highway": "motorway_link"})])
    ramp = T.turn_list(net, _segments(net, "A", "B", "D"))
    assert _kinds(ramp)[1] == ("keep-right", "the motorway link")
    assert T.instruction(ramp[1]) == "Keep right onto the motorway link"
    assert _kinds(T.turn_list(net, _segments(net, "A", "B", "C"))) == [
        ("depart", "A 28"), ("arrive", "A 28")]
    # Between two other ways of a fork: keep straight.
    nodes["E"] = _towards(20)
    net = _net(nodes, [("A", "B", a28), ("B", "C", a28), ("B", "E", a28),
                       ("B", "D", {"highway": "motorway_link"})])
    middle = T.turn_list(net, _segments(net, "A", "B", "D"))
    assert _kinds(middle)[1] == ("keep-straight", "the motorway link")


def test_slight_and_sharp_turns_by_the_stated_thresholds():
    # Out of B at 30 degrees right of straight on (slight), and 150 degrees left (sharp).
    d30 = (2 + 2 * math.cos(math.radians(30)), -2 * math.sin(math.radians(30)))
    d150 = (2 - 2 * math.cos(math.radians(30)), 2 * math.sin(math.radians(30)))
    nodes = {"A": (0, 0), "B": (2, 0), "S": d30, "H": d150, "E": (4, 0)}
    # Degrees of longitude are shorter than of latitude here: place by metres instead.
    scale = math.cos(math.radians(LAT0))
    nodes = {k: (x / scale if k != "A" else x, y) for k, (x, y) in nodes.items()}
    nodes["A"] = (0, 0)
    net = _net(nodes, [("A", "B", {"name": "P"}), ("B", "S", {"name": "Q"}),
                       ("B", "H", {"name": "R"}), ("B", "E", {"name": "P"})])
    assert T.turn_list(net, _segments(net, "A", "B", "S"))[1].maneuver == "slight-right"
    assert T.turn_list(net, _segments(net, "A", "B", "H"))[1].maneuver == "sharp-left"
    assert [T.manoeuvre(a) for a in (0, 19.9, 20, -44.9, 45, 119.9, -120, 164.9, 165, -180)] \
        == ["continue", "continue", "slight-right", "slight-left", "right", "right",
            "sharp-left", "sharp-right", "uturn", "uturn"]


def test_u_turn_at_a_dead_end():
    net = _net({"A": (0, 0), "B": (2, 0), "C": (4, 0)},
               [("A", "B", {"name": "Rua X", "oneway": False}),
                ("B", "C", {"name": "Beco", "oneway": False})])
    turns = T.turn_list(net, _segments(net, "A", "B", "C", "B", "A"))
    assert _kinds(turns) == [("depart", "Rua X"), ("continue", "Beco"), ("uturn", "Beco"),
                             ("continue", "Rua X"), ("arrive", "Rua X")]
    assert T.instruction(turns[2]) == "Make a U-turn on Beco"  # the street it is on


def _roundabout():
    # A one-way ring, anticlockwise as where traffic drives on the right: W, S, E, N; a
    # two-way approach at each of W, S and E, none at N.
    ring = {"rW": (-1, 0), "rS": (0, -1), "rE": (1, 0), "rN": (0, 1)}
    nodes = {**ring, "W": (-4, 0), "S": (0, -4), "E": (4, 0)}
    rb = {"name": "Rotunda", "junction": "roundabout"}
    segs = [("rW", "rS", rb, [(-0.7, -0.7)]), ("rS", "rE", rb, [(0.7, -0.7)]),
            ("rE", "rN", rb, [(0.7, 0.7)]), ("rN", "rW", rb, [(-0.7, 0.7)]),
            ("W", "rW", {"name": "Rua Oeste", "oneway": False}),
            ("S", "rS", {"name": "Rua Sul", "oneway": False}),
            ("E", "rE", {"ref": "N13", "oneway": False})]
    return _net(nodes, segs)


def test_roundabout_exit_numbers():
    net = _roundabout()
    east = T.turn_list(net, _segments(net, "W", "rW", "rS", "rE", "E"))
    # The street of a way without a name is its ref.
    assert _kinds(east) == [("depart", "Rua Oeste"), ("roundabout", "N13"), ("arrive", "N13")]
    assert east[1].exit == 2 and east[1].ref == "N13" and east[1].name == ""
    assert T.instruction(east[1]) == "At the roundabout, take exit 2 onto N13"
    south = T.turn_list(net, _segments(net, "W", "rW", "rS", "S"))
    assert south[1].exit == 1
    # Round to the start (past the north node, which has no way out): exit 3.
    back = T.turn_list(net, _segments(net, "S", "rS", "rE", "rN", "rW", "W"))
    assert (back[1].maneuver, back[1].exit, back[1].street) == ("roundabout", 2, "Rua Oeste")
    segs = _segments(net, "W", "rW", "rS", "rE", "E")
    assert sum(t.distance_m for t in east) == pytest.approx(
        float(net.length_mi[segs].sum()) * METRES_PER_MILE)


def test_a_route_that_sets_out_on_a_roundabout_goes_round_it_then_exits():
    net = _roundabout()
    turns = T.turn_list(net, _segments(net, "rW", "rS", "rE", "E"))
    assert _kinds(turns) == [("depart", "Rotunda"), ("exit-roundabout", "N13"),
                             ("arrive", "N13")]
    assert T.instruction(turns[1]) == "Exit the roundabout onto N13"
    assert [t.first for t in turns] == [0, 2, 3]


def test_street_falls_back_to_the_road_class_and_names_are_held_as_indices():
    net = _net({"A": (0, 0), "B": (2, 0), "C": (4, 0)},
               [("A", "B", {"highway": "motorway_link"}),
                ("B", "C", {"name": "Via Norte", "ref": "N14", "highway": "trunk"})])
    st = T.streets(net)
    assert st.label.dtype.kind == "i" and st.name.dtype.kind == "i"
    assert [st.texts[i] for i in st.label] == ["the motorway link", "Via Norte (N14)"]
    assert [st.texts[i] for i in st.ref] == ["", "N14"]
    turns = T.turn_list(net, _segments(net, "A", "B", "C"))
    assert _kinds(turns) == [("depart", "the motorway link"), ("continue", "Via Norte (N14)"),
                             ("arrive", "Via Norte (N14)")]
    assert T.instruction(turns[0]) == "Head east on the motorway link"
    assert (turns[1].name, turns[1].ref) == ("Via Norte", "N14")


@pytest.mark.parametrize("names, refs, highway, text", [
    (("Via Norte",), ("N 13",), "trunk", "Via Norte (N 13)"),
    (("Autoestrada do Norte",), ("A 1",), "motorway", "A 1"),  # a motorway by its number
    (("Via de Cintura Interna",), ("VCI",), "motorway", "Via de Cintura Interna (VCI)"),
    ((), ("A 28",), "motorway", "A 28"), ((), ("IC 1", "IC 23"), "trunk", "IC 1"),
    (("Rua A", "Rua B"), (), "primary", "Rua A / Rua B"), (("N 13",), ("N 13",), "trunk", "N 13"),
    ((), (), "motorway_link", "the motorway link"), ((), (), "trunk", "the trunk road"),
    ((), (), "busway", "the busway"), ((), (), "", "an unnamed road"),
])
def test_street_texts_as_osrm_gives_them(names, refs, highway, text):
    assert T.street(names, refs, highway) == text


# A straight road west to east, A-B-C-D-E, whose segments are given their tags.
LINE = {"A": (0, 0), "B": (2, 0), "C": (4, 0), "D": (6, 0), "E": (8, 0)}


def _line(*tags):
    net = _net(LINE, [(a, b, t) for a, b, t in zip("ABCD", "BCDE", tags)])
    return T.turn_list(net, _segments(net, *"ABCDE"[:len(tags) + 1]))


def test_a_segment_of_two_streets_and_the_next_of_one_are_one_instruction():
    # The names of the ways a segment was merged from, and OSM's own multiple values.
    turns = _line({"name": "Rua A; Rua B"}, {"name": "Rua B"}, {"name": "Rua B;Rua C"},
                  {"name": "Rua D"})
    assert _kinds(turns) == [("depart", "Rua A / Rua B"), ("continue", "Rua D"),
                             ("arrive", "Rua D")]
    assert turns[0].name == "Rua A / Rua B" and ";" not in T.instruction(turns[0])
    # Where the street the instruction is on ends, the next one is said, once.
    turns = _line({"name": "Rua A"}, {"name": "Rua A; Rua B"}, {"name": "Rua B"},
                  {"name": "Rua B"})
    assert _kinds(turns) == [("depart", "Rua A"), ("continue", "Rua B"), ("arrive", "Rua B")]
    assert [t.first for t in turns] == [0, 2, 4]


def test_a_ref_carries_a_street_where_its_name_is_missing():
    turns = _line({"name": "Via Norte", "ref": "N 14", "highway": "trunk"},
                  {"ref": "N 14", "highway": "trunk"},
                  {"ref": "N 14;N 13", "highway": "trunk"},
                  {"ref": "N 13", "highway": "trunk"})
    assert _kinds(turns) == [("depart", "Via Norte (N 14)"), ("continue", "N 13"),
                             ("arrive", "N 13")]
    assert turns[1].ref == "N 13" and turns[0].ref == "N 14"
    turns = _line({"ref": "IC 1;IC 23", "highway": "trunk"}, {"ref": "IC 23", "highway": "trunk"})
    # Arriving is on the last segment's street.
    assert _kinds(turns) == [("depart", "IC 1"), ("arrive", "IC 23")]
    assert turns[0].ref == "IC 1 / IC 23"
    # A motorway is said by its number: a tunnel's name on it is no new instruction.
    turns = _line({"ref": "A 41", "highway": "motorway"},
                  {"name": "Túnel de Covelo", "ref": "A 41", "highway": "motorway"},
                  {"name": "Rua X", "highway": "primary"})
    assert _kinds(turns) == [("depart", "A 41"), ("continue", "Rua X"), ("arrive", "Rua X")]


def test_unnamed_roads_are_their_road_class_and_one_class_is_one_instruction():
    turns = _line({"highway": "motorway_link"}, {"highway": "motorway_link"},
                  {"highway": "motorway"}, {"name": "Rua X", "highway": "primary"})
    assert _kinds(turns) == [("depart", "the motorway link"), ("continue", "the motorway"),
                             ("continue", "Rua X"), ("arrive", "Rua X")]
    assert T.instruction(turns[1]) == "Continue onto the motorway"
    assert _kinds(_line({}, {}))[0] == ("depart", "an unnamed road")


def test_no_shipped_porto_route_says_continue_onto_the_street_it_is_on():
    net = load_network("porto")
    rng = np.random.default_rng(7)
    pairs = rng.choice(net.n_nodes, size=(25, 2))
    said = 0
    for a, b in pairs:
        r = vpcro.route(net, net.node_ids[a], net.node_ids[b], "CV", objective="time")
        if not r.feasible:
            continue
        turns = r.turns()
        for before, turn in zip(turns, turns[1:-1]):
            assert not (turn.maneuver == "continue" and turn.street == before.street), (
                a, b, turn)
            # Onto the street it is on is only said off a roundabout, else "to stay on".
            if turn.street == before.street and " onto " in T.instruction(turn):
                assert "roundabout" in turn.maneuver, (a, b, turn)
            assert ";" not in turn.street and turn.street
        said += len(turns)
    assert said > 100


@pytest.mark.parametrize("metres, units, text", [
    (4.4, "metric", "4 m"), (354.9, "metric", "350 m"), (995.0, "metric", "1.0 km"),
    (1449.0, "metric", "1.4 km"), (12_345.0, "metric", "12.3 km"),
    (2.0, "imperial", "7 ft"), (100.0, "imperial", "330 ft"), (160.0, "imperial", "520 ft"), (162.0, "imperial", "0.1 mi"),
    (1609.344 * 2.46, "imperial", "2.5 mi"),
])
def test_units_and_rounding(metres, units, text):
    assert T.distance_text(metres, units) == text


def test_turn_rows_carry_exact_and_rounded_distances():
    net = _net(T_NODES, T_SEGS)
    turns = T.turn_list(net, _segments(net, "A", "B", "C"))
    metric = T.turn_dicts(turns, "metric")
    imperial = T.turn_dicts(turns, "imperial")
    assert [r["distance_m"] for r in metric] == [r["distance_m"] for r in imperial]
    first = metric[0]
    assert first["distance_unit"] == "m" and first["distance"] == round(
        first["distance_m"], -1)
    assert (imperial[0]["distance_unit"], imperial[0]["distance"]) == (
        "mi", round(first["distance_m"] / METRES_PER_MILE, 1))  # 168 m: 550 ft is over 0.1 mi
    assert imperial[0]["distance_mi"] == pytest.approx(first["distance_m"] / METRES_PER_MILE)
    with pytest.raises(vpcro.VpcroError, match="units must be one of metric, imperial"):
        T.turn_dicts(turns, "furlongs")


def test_network_units_default():
    assert T.network_units({"units": "metric"}) == "metric"
    assert T.network_units({}) == "imperial"


@pytest.mark.parametrize("name, units", [
    ("porto", "metric"), ("helsinki", "metric"), ("example-grid", "imperial")])
def test_every_shipped_network_says_its_units(name, units):
    meta = load_network(name).metadata
    assert meta["units"] == units and meta["units_source"]
    assert T.network_units(meta) == units


def test_a_real_porto_route_names_its_streets_and_adds_up():
    net = load_network("porto")
    a, _ = net.nearest_node(-8.6110, 41.1496)  # Avenida dos Aliados
    b, _ = net.nearest_node(-8.5800, 41.1780)  # towards the Circunvalação
    r = vpcro.route(net, net.node_ids[a], net.node_ids[b], "CV", objective="distance")
    turns = r.turns()
    assert turns[0].maneuver == "depart" and turns[-1].maneuver == "arrive"
    assert sum(t.distance_m for t in turns) == pytest.approx(r.distance_mi * METRES_PER_MILE)
    names = {n for t in turns for n in t.name.split(" / ") if n}
    route_names = {n.strip() for s in r.segments
                   for n in net.segment_properties(int(s)).get("name", "").split(";")}
    assert names and names <= route_names
    # Every instruction but the first and last is a change of street or a real turn.
    assert len(turns) < len(r.segments) + 2
    assert all(t.maneuver in T.MANOEUVRES for t in turns)
    firsts = [t.first for t in turns]
    assert firsts == sorted(firsts) and firsts[-1] == len(r.segments)


# --- names, refs and units from OpenStreetMap -------------------------------------------------

def _osm_doc(tmp_path, ways, **kwargs):
    pytest.importorskip("osmium")
    import osmxml

    from vpcro.formats.osm import import_osm

    nodes = {i: (LON0 + 0.001 * i, LAT0) for i in range(1, 6)}
    nodes[6] = (LON0 + 0.003, LAT0 + 0.001)
    path = osmxml.write_osm_xml(tmp_path / "x.osm", nodes, ways)
    return import_osm(path, all_components=True, **kwargs)[0]


def _by_way(doc):
    return {w: f["properties"] for f in doc["features"] if "osm_way_ids" in f["properties"]
            for w in f["properties"]["osm_way_ids"]}


def test_import_keeps_names_and_refs_and_splits_where_they_change(tmp_path):
    doc = _osm_doc(tmp_path, [
        (1, [1, 2], {"highway": "primary", "name": "Rua A", "ref": "N12", "maxspeed": "50"}),
        (2, [2, 3], {"highway": "primary", "name": "Rua B", "ref": "N12", "maxspeed": "50"}),
        (3, [3, 4], {"highway": "primary", "name": "Rua B", "ref": "N13", "maxspeed": "50"}),
        (4, [4, 5], {"highway": "primary", "name": "Rua B", "ref": "N13", "maxspeed": "50"}),
        (5, [5, 6], {"highway": "primary", "junction": "roundabout", "oneway": "yes"})])
    props = _by_way(doc)
    assert (props[1]["name"], props[1]["ref"]) == ("Rua A", "N12")
    assert (props[3]["name"], props[3]["ref"]) == ("Rua B", "N13")
    # Of the degree-two nodes, 2 (the name changes) and 3 (the ref does) stay; 4 (nothing
    # changes) is merged away.
    ids = {f["properties"]["id"] for f in doc["features"] if "id" in f["properties"]}
    assert {1, 2, 3, 5} <= ids and 4 not in ids
    assert props[3]["osm_way_ids"] == [3, 4] and props[3]["name"] == "Rua B"
    assert props[5]["junction"] == "roundabout" and "junction" not in props[1]
    # Every name is one street's: none joined with another's.
    assert not any(";" in p["name"] for p in props.values())
    net = network_from_geojson(doc)
    turns = T.turn_list(net, _segments(net, 1, 2, 3, 5))
    # A named street is its name: the change of ref on Rua B is no new instruction.
    assert _kinds(turns) == [("depart", "Rua A (N12)"), ("continue", "Rua B (N12)"),
                             ("arrive", "Rua B (N13)")]
    assert (turns[0].ref, turns[1].ref, turns[1].name) == ("N12", "N12", "Rua B")


@pytest.mark.parametrize("speeds, given, units", [
    (["50", "90"], None, "metric"), (["30 mph", "50", "40 mph"], None, "imperial"),
    (["GB:nsl_single"], None, "imperial"), (["PT:urban"], None, "metric"),
    (["30 mph"], "metric", "metric"), ([None], None, None), ([None], "imperial", "imperial")])
def test_import_units_from_the_option_or_the_speed_limits(tmp_path, speeds, given, units):
    ways = [(k + 1, [k + 1, k + 2], {"highway": "primary", "name": f"R{k}",
                                     **({"maxspeed": v} if v else {})})
            for k, v in enumerate(speeds)]
    meta = _osm_doc(tmp_path, ways, units=given)["metadata"]
    assert meta.get("units") == units
    if units:
        assert meta["units_source"]
        assert T.network_units(meta) == units
    else:
        assert T.network_units(meta) == "imperial"


def test_import_refuses_unknown_units(tmp_path):
    with pytest.raises(vpcro.VpcroError, match="units must be one of metric, imperial"):
        _osm_doc(tmp_path, [(1, [1, 2], {"highway": "primary"})], units="cubits")


# --- the CLI ------------------------------------------------------------------------------------

HELSINKI_TRIP = ("route", "helsinki", "--from", "25291550", "--to", "25469824", "--vehicle", "CV")


def test_cli_text_has_the_least_cost_routes_turn_list(capsys):
    code, out, err = run_cli(capsys, *HELSINKI_TRIP)
    assert code == 0, err
    net = load_network("helsinki")
    turns = vpcro.route(net, 25291550, 25469824, "CV").turns()
    lines = out.splitlines()
    # Helsinki's own units: Finland's.
    at = lines.index("least cost, turn by turn (metric):")
    shown = lines[at + 1:at + 1 + len(turns)]
    for k, (line, turn) in enumerate(zip(shown, turns), 1):
        assert line.lstrip().startswith(f"{k}. {T.instruction(turn)}")
        if turn.maneuver != "arrive":
            assert line.endswith(T.distance_text(turn.distance_m, "metric"))
    assert any("Fabianinkatu" in line for line in shown)
    code, out, _ = run_cli(capsys, *HELSINKI_TRIP, "--units", "imperial", "--objective", "time")
    assert "shortest time, turn by turn (imperial):" in out
    assert " ft" in out and " km" not in out


def test_cli_json_and_geojson_carry_every_routes_turn_list(capsys):
    code, out, err = run_cli(capsys, *HELSINKI_TRIP, "--format", "json", "--units", "imperial")
    assert code == 0, err
    doc = json.loads(out)
    for r in doc["routes"].values():
        assert r["units"] == "imperial"
        assert r["turns"][0]["maneuver"] == "depart" and r["turns"][-1]["maneuver"] == "arrive"
        assert math.fsum(t["distance_mi"] for t in r["turns"]) == pytest.approx(r["distance_mi"])
        assert {t["distance_unit"] for t in r["turns"]} <= {"ft", "mi"}
        # Additive: every figure of before is still there.
        assert {"nodes", "distance_mi", "cost_usd", "segments"} <= set(r)
    code, out, _ = run_cli(capsys, *HELSINKI_TRIP, "--format", "json", "--objective", "cost")
    one = json.loads(out)
    assert one["units"] == "metric" and one["turns"] == json.loads(json.dumps(
        T.turn_dicts(vpcro.route(load_network("helsinki"), 25291550, 25469824, "CV").turns(),
                     "metric")))
    code, out, _ = run_cli(capsys, *HELSINKI_TRIP, "--format", "geojson")
    for feature in json.loads(out)["features"]:
        assert feature["properties"]["turns"][-1]["maneuver"] == "arrive"


def test_cli_units_default_to_the_networks_and_bad_units_are_refused(capsys, tmp_path):
    path = tmp_path / "t.geojson"
    path.write_text(json.dumps(_doc(T_NODES, T_SEGS, {"units": "metric"})), encoding="utf-8")
    code, out, err = run_cli(capsys, "route", path, "--from", "A", "--to", "C", "--vehicle", "CV",
                             "--objective", "distance")
    assert code == 0, err
    assert "shortest distance, turn by turn (metric):" in out
    assert "Turn left onto North Rd" in out
    code, out, err = run_cli(capsys, "route", path, "--from", "A", "--to", "C", "--vehicle", "CV",
                             "--units", "imperial", "--format", "json", "--objective", "distance")
    assert json.loads(out)["units"] == "imperial"
    code, out, err = run_cli(capsys, "route", path, "--from", "A", "--to", "C", "--vehicle", "CV",
                             "--units", "parsecs")
    assert code == 2 and out == "" and "--units" in err


# --- the service --------------------------------------------------------------------------------

def test_service_route_response_carries_the_turn_list():
    pytest.importorskip("fastapi")
    from fastapi.testclient import TestClient

    from vpcro.service import ServiceConfig, create_app
    from vpcro.service.schemas import RouteResponse

    client = TestClient(create_app(ServiceConfig(network="helsinki")))
    base = {"origin": 25291550, "destination": 25469824, "vehicle": "CV"}
    doc = client.post("/v1/route", json=base).json()
    RouteResponse.model_validate(doc)
    net = load_network("helsinki")
    for name, r in vpcro.compare(net, 25291550, 25469824, "CV").routes.items():
        props = doc["routes"][name]["properties"]
        assert props["units"] == "metric"  # the shipped Helsinki network's own
        assert props["turns"] == json.loads(json.dumps(T.turn_dicts(r.turns(), "metric")))
        assert math.fsum(t["distance_mi"] for t in props["turns"]) == pytest.approx(
            props["distance_mi"])
    imperial = client.post("/v1/route", json={**base, "units": "imperial",
                                              "objectives": ["cost"]}).json()
    turns = imperial["routes"]["cost"]["properties"]["turns"]
    assert {t["distance_unit"] for t in turns} <= {"ft", "mi"}
    assert any(t["street"] == "Fabianinkatu" for t in turns)
    batch = client.post("/v1/batch", json={"items": [{**base, "units": "imperial",
                                                       "objectives": ["cost"]}]}).json()
    assert batch["results"][0]["result"]["routes"]["cost"]["properties"]["turns"] == turns
    bad = client.post("/v1/route", json={**base, "units": "leagues"})
    assert bad.status_code == 422 and set(bad.json()) == {"error", "detail"}
    assert "units" in bad.json()["detail"] and "\n" not in bad.json()["detail"]
    schema = client.get("/openapi.json").json()["components"]["schemas"]
    assert "TurnOut" in schema and "units" in schema["RouteRequest"]["properties"]
