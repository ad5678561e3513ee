"""A small SUMO scenario for the adoption study's tests: a 4 x 4 grid of streets with a main road,
imported into vpcro from OpenStreetMap XML and converted by netconvert from the same file, and a
seeded morning of trips across it."""

from __future__ import annotations

import gzip
import hashlib
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from osmxml import write_osm_xml

ROWS = COLS = 4
BEGIN, END = 7 * 3600, 7 * 3600 + 1800  # 07:00-07:30


def node_id(r: int, c: int) -> int:
    return 100 + 10 * r + c


#: The twisted town's parallel road: from main-road junction (1, 1) to (1, 2) in a bow north
#: of the main road, one OSM node between.
PARALLEL_WAY, BOW_NODE = 30, 900
#: The twisted town's turn restriction: no left turn at junction (1, 1) from the main road's
#: first stretch (eastbound) onto column 1 northward.
MAIN_WEST, COLUMN_NORTH = 41, 42


def grid_osm(path: Path, twisted: bool = False) -> Path:
    """The grid's OpenStreetMap XML; ``twisted`` adds a parallel road beside the main road
    (``PARALLEL_WAY``) and a turn restriction (``MAIN_WEST`` to ``COLUMN_NORTH``)."""
    nodes = {node_id(r, c): (-8.61 + 0.0025 * c, 41.15 + 0.0019 * r)
             for r in range(ROWS) for c in range(COLS)}
    ways = []
    main = {"highway": "secondary", "maxspeed": "50", "lanes": "2"}
    side = {"highway": "residential", "maxspeed": "30", "lanes": "1"}
    relations = []
    for r in range(ROWS):  # row 1 is the main road: faster, two lanes a way
        refs = [node_id(r, c) for c in range(COLS)]
        if r == 1 and twisted:  # its first stretch a way of its own, for the restriction
            ways.append((MAIN_WEST, refs[:2], main))
            refs = refs[1:]
        ways.append((10 + r, refs, main if r == 1 else side))
    for c in range(COLS):
        refs = [node_id(r, c) for r in range(ROWS)]
        if c == 1 and twisted:
            ways.append((20 + c, refs[:2], side))
            ways.append((COLUMN_NORTH, refs[1:], side))
            continue
        ways.append((20 + c, refs, side))
    if twisted:
        (lon0, lat0), (lon1, _) = nodes[node_id(1, 1)], nodes[node_id(1, 2)]
        nodes[BOW_NODE] = ((lon0 + lon1) / 2, lat0 + 0.0004)
        ways.append((PARALLEL_WAY, [node_id(1, 1), BOW_NODE, node_id(1, 2)], side))
        relations.append((1, [("way", MAIN_WEST, "from"), ("node", node_id(1, 1), "via"),
                              ("way", COLUMN_NORTH, "to")],
                          {"type": "restriction", "restriction": "no_left_turn"}))
    return write_osm_xml(path, nodes, ways, relations)


def build_town(folder: Path, n_trips: int = 1200, seed: int = 7, twisted: bool = False) -> dict:
    """The scenario folder, the network file and what a test needs to know of them
    (``twisted``: the grid of ``grid_osm(..., twisted=True)``)."""
    pytest.importorskip("osmium")
    sumo = pytest.importorskip("sumo")
    sumolib = pytest.importorskip("sumolib")
    from vpcro.formats.geojson import write_network_document
    from vpcro.formats.osm import import_osm
    from vpcro.study.adoption.simulate import installed_version

    home = Path(sumo.SUMO_HOME)
    netconvert = shutil.which("netconvert", path=str(home / "bin"))
    if not netconvert:
        pytest.skip("SUMO's netconvert is not installed")
    folder.mkdir(parents=True, exist_ok=True)
    osm = grid_osm(folder / "town.osm", twisted)
    doc, _ = import_osm(osm, all_components=True)
    # Shipped classes of a morning period: some segments heavy, some average, the rest low.
    lines = [f for f in doc["features"] if f["geometry"]["type"] == "LineString"]
    for i, f in enumerate(lines):
        f["properties"]["traffic"] = ("low", "average", "heavy")[i % 3]
    doc["metadata"]["traffic_periods"] = [{"name": "am-peak", "begin": "07:10",
                                           "end": "07:30"}]
    net_path = folder / "town.geojson"
    write_network_document(doc, net_path)
    scen = folder / "town-sumo"
    scen.mkdir()
    proc = subprocess.run([netconvert, "--osm-files", str(osm), "-o", str(scen / "net.xml.gz"),
                           "--no-turnarounds", "true", "--junctions.join", "false",
                           "--geometry.remove", "false", "--seed", "42"],
                          capture_output=True, text=True, env={"SUMO_HOME": str(home)},
                          timeout=60, check=False)
    assert proc.returncode == 0, proc.stderr
    snet = sumolib.net.readNet(str(scen / "net.xml.gz"))
    # Into the grid from its west and south sides, out of it on the east and north: every
    # trip crosses it, and the main road draws them.
    west = {str(node_id(r, 0)) for r in range(ROWS)} | {str(node_id(0, c)) for c in range(COLS)}
    east = {str(node_id(r, COLS - 1)) for r in range(ROWS)} | {
        str(node_id(ROWS - 1, c)) for c in range(COLS)}
    starts = sorted(e.getID() for e in snet.getEdges() if e.getFromNode().getID() in west
                    and e.getToNode().getID() not in west)
    ends = sorted(e.getID() for e in snet.getEdges() if e.getToNode().getID() in east
                  and e.getFromNode().getID() not in east)
    rng = np.random.default_rng(seed)
    departs = np.sort(rng.uniform(BEGIN, END - 300, n_trips))
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', "<routes>",
             '  <vType id="car" vClass="passenger"/>']
    for i, t in enumerate(departs):
        a, b = starts[rng.integers(len(starts))], ends[rng.integers(len(ends))]
        while b.lstrip("-") == a.lstrip("-"):
            b = ends[rng.integers(len(ends))]
        lines.append(f'  <trip id="t{i}" type="car" depart="{t:.2f}" from="{a}" to="{b}" '
                     f'departLane="best"/>')
    lines.append("</routes>")
    (scen / "trips.xml.gz").write_bytes(gzip.compress(("\n".join(lines) + "\n").encode(),
                                                      mtime=0))
    sha = hashlib.sha256(net_path.read_bytes()).hexdigest()
    scenario = {"format": "vpcro-sumo-scenario", "version": 1, "name": "A test grid",
                "network": "town.geojson", "network_sha256": sha, "sumo_net": "net.xml.gz",
                "trips": "trips.xml.gz", "begin": "07:00", "end": "07:30",
                "period": "am-peak", "bin_minutes": 5, "seed": seed,
                "sumo_version": installed_version(), "sumo_options": ["--mesosim", "true",
                                                         "--time-to-teleport", "300",
                                                         "--meso-junction-control", "true"],
                "trips_count": n_trips, "modelled": True, "provenance": {"source": "a test"}}
    (scen / "scenario.json").write_text(json.dumps(scenario, indent=1) + "\n")
    return {"scenario": scen, "network": net_path, "snet": snet, "osm": osm}
