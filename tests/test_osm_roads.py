"""Road-class selection in the OpenStreetMap import: ``roads`` and ``highways``, library and CLI."""

from __future__ import annotations

import json

import osmxml
import pytest
from clirun import run_cli as run

from vpcro import VpcroError
from vpcro.formats.osm import DRIVABLE, ROADS, import_osm, parse_highways

# Four nodes in a line; each way joins two of them, so every class gives its own segments.
NODES = {1: (24.900, 60.170), 2: (24.902, 60.170), 3: (24.904, 60.170), 4: (24.906, 60.170),
         5: (24.908, 60.170)}
WAYS = [(10, [1, 2], {"highway": "primary", "oneway": "no"}),
        (11, [2, 3], {"highway": "residential"}),
        (12, [3, 4], {"highway": "motorway_link", "oneway": "no"}),
        (13, [4, 5], {"highway": "secondary"}),
        (14, [1, 5], {"highway": "footway"})]


@pytest.fixture
def osm(tmp_path):
    return osmxml.write_osm_xml(tmp_path / "roads.osm", NODES, WAYS)


def classes(doc) -> set[str]:
    return {f["properties"]["highway"] for f in doc["features"]
            if f["geometry"]["type"] == "LineString"}


def test_main_roads_keep_motorway_trunk_primary_and_links_only(osm):
    doc, report = import_osm(osm, roads="main", all_components=True)
    assert classes(doc) == {"primary", "motorway_link"}
    assert report.ways_read == 2
    assert doc["metadata"]["roads"] == "main"
    assert doc["metadata"]["highway_filter"] == ", ".join(ROADS["main"])
    assert set(ROADS["main"]) == {"motorway", "motorway_link", "trunk", "trunk_link", "primary",
                                  "primary_link"}


def test_all_roads_is_the_default_and_every_drivable_class(osm):
    default, _ = import_osm(osm, all_components=True)
    every, _ = import_osm(osm, roads="all", all_components=True)
    assert default == every
    assert classes(every) == {"primary", "residential", "motorway_link", "secondary"}
    assert every["metadata"]["roads"] == "all"
    assert every["metadata"]["highway_filter"] == ", ".join(DRIVABLE)


def test_an_explicit_highway_list_keeps_those_classes(osm):
    doc, _ = import_osm(osm, highways=["secondary", "residential"], all_components=True)
    assert classes(doc) == {"residential", "secondary"}
    assert doc["metadata"]["roads"] == "custom"
    # In DRIVABLE's order, whatever order they were given in.
    assert doc["metadata"]["highway_filter"] == "secondary, residential"


@pytest.mark.parametrize("kwargs, message", [
    ({"highways": ["footway"]}, "highway 'footway' is not a drivable class"),
    ({"highways": []}, "at least one"),
    ({"roads": "main", "highways": ["primary"]}, "not both"),
    ({"roads": "minor"}, "roads must be one of main, all"),
])
def test_bad_selections_are_one_line_errors(osm, kwargs, message):
    with pytest.raises(VpcroError, match=message) as info:
        import_osm(osm, **kwargs)
    assert "\n" not in str(info.value)


def test_a_selection_with_no_roads_says_which_classes(osm):
    with pytest.raises(VpcroError, match="no drivable roads found of the classes trunk"):
        import_osm(osm, highways=["trunk"])


def test_parse_highways():
    assert parse_highways(" primary, trunk ") == ("primary", "trunk")
    for bad in ("primary,,trunk", "", "primary,cycleway"):
        with pytest.raises(VpcroError):
            parse_highways(bad)



def test_cli_roads_and_highway(osm, tmp_path, capsys):
    out = tmp_path / "main.geojson"
    code, _, err = run(capsys, "network", "import-osm", osm, "-o", out, "--roads", "main",
                       "--all-components")
    assert code == 0, err
    doc = json.loads(out.read_text())
    assert classes(doc) == {"primary", "motorway_link"}
    assert doc["metadata"]["roads"] == "main"

    out2 = tmp_path / "custom.geojson"
    code, _, err = run(capsys, "network", "import-osm", osm, "-o", out2, "--highway",
                       "residential", "--all-components")
    assert code == 0, err
    assert classes(json.loads(out2.read_text())) == {"residential"}


@pytest.mark.parametrize("args, message", [
    (["--highway", "primary,footway"], "highway 'footway' is not a drivable class"),
    (["--highway", "primary,"], "--highway must be comma-separated"),
    (["--roads", "main", "--highway", "primary"], "give --roads or --highway, not both"),
])
def test_cli_bad_selection(osm, tmp_path, capsys, args, message):
    out = tmp_path / "x.geojson"
    code, _, err = run(capsys, "network", "import-osm", osm, "-o", out, *args)
    assert code == 2
    assert message in err and err.count("\n") == 1
    assert not out.exists()


def test_the_import_and_network_info_state_one_length_of_road(tmp_path, capsys):
    """The import said 1,418 km of Porto's road (a two-way road once), `network info` 1,874 km
    (each direction): now both state the road the same way, and info gives the segments'
    total beside it, labelled."""
    import re

    osm = osmxml.write_osm_xml(tmp_path / "mixed.osm", NODES, [
        *WAYS, (15, [5, 3], {"highway": "residential", "oneway": "yes"})])
    out = tmp_path / "mixed.geojson"
    code, text, err = run(capsys, "network", "import-osm", osm, "-o", out, "--all-components")
    assert code == 0, err
    imported = re.search(r"([0-9.]+) km of road \(a two-way road counted once\)", text)
    assert imported, text
    code, text, err = run(capsys, "network", "info", out)
    assert code == 0, err
    road = re.search(r"road: ([0-9.]+) km \([0-9.]+ mi\), a two-way road counted once; "
                     r"segments: ([0-9.]+) km \([0-9.]+ mi\), each direction counted", text)
    assert road, text
    assert road[1] == imported[1]
    doc = json.loads(out.read_text())
    lengths = [f["properties"]["length_m"] for f in doc["features"]
               if f["geometry"]["type"] == "LineString"]
    one_way = [f["properties"]["length_m"] for f in doc["features"]
               if f["geometry"]["type"] == "LineString"
               and 15 in f["properties"]["osm_way_ids"]]
    assert len(one_way) == 1  # the one-way road is one segment, counted once either way
    assert float(road[2]) == pytest.approx(sum(lengths) / 1000, abs=0.01)
    assert float(road[1]) == pytest.approx((sum(lengths) + one_way[0]) / 2000, abs=0.01)
    code, text, err = run(capsys, "network", "info", out, "--format", "json")
    info = json.loads(text)
    assert info["road_km"] == pytest.approx(float(imported[1]), abs=0.005)
    assert info["segments_km"] == pytest.approx(info["road_mi"] * 1.609344)
