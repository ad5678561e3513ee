"""The shipped SUMO scenario of the adoption study, ``vpcro/data/porto-sumo/``: what the study
trusts of it without checking at run time (format, network, span, order, edges)."""

from __future__ import annotations

import gzip
import hashlib
import json
import math
import re
import xml.etree.ElementTree as ET
from importlib import resources

import pytest

DATA = resources.files("vpcro") / "data"
FOLDER = DATA / "porto-sumo"


def clock(text: str) -> int:
    h, m = text.split(":")
    return int(h) * 3600 + int(m) * 60


@pytest.fixture(scope="module")
def scenario() -> dict:
    return json.loads((FOLDER / "scenario.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def trips(scenario) -> list[dict[str, str]]:
    with gzip.open(FOLDER / scenario["trips"], "rb") as fh:
        root = ET.parse(fh).getroot()
    assert root.tag == "routes"
    return [dict(t.attrib) for t in root]


def test_scenario_json_is_the_shared_format(scenario):
    assert scenario["format"] == "vpcro-sumo-scenario" and scenario["version"] == 1
    assert scenario["modelled"] is True
    for key in ("name", "network", "sumo_net", "trips", "begin", "end", "period",
                "sumo_version", "provenance"):
        assert isinstance(scenario[key], str if key != "provenance" else dict), key
    assert scenario["sumo_net"].endswith(".xml.gz") and scenario["trips"].endswith(".xml.gz")
    assert (FOLDER / scenario["sumo_net"]).is_file() and (FOLDER / scenario["trips"]).is_file()
    assert re.fullmatch(r"\d+\.\d+\.\d+", scenario["sumo_version"])
    assert isinstance(scenario["seed"], int) and isinstance(scenario["bin_minutes"], int)
    begin, end = clock(scenario["begin"]), clock(scenario["end"])
    assert begin < end and (end - begin) % (60 * scenario["bin_minutes"]) == 0
    opts = scenario["sumo_options"]
    assert all(isinstance(o, str) for o in opts) and opts[opts.index("--mesosim") + 1] == "true"
    # The study gives SUMO the net, the trips, its outputs, the span and the seed itself.
    for own in ("--net-file", "-n", "--route-files", "-r", "--begin", "-b", "--end", "-e",
                "--additional-files", "-a", "--seed", "--no-step-log"):
        assert own not in opts, own
    assert 0 < scenario["scale"] <= 1
    prov = scenario["provenance"]
    assert "ODbL" in prov["licence"] and "OpenStreetMap contributors" in prov["licence"]
    assert prov["built_by"] == "scripts/build_porto_adoption.py"


def test_the_network_it_belongs_to_is_the_shipped_one_and_has_its_period(scenario):
    network = DATA / scenario["network"]
    assert hashlib.sha256(network.read_bytes()).hexdigest() == scenario["network_sha256"]
    meta = json.loads(network.read_text(encoding="utf-8"))["metadata"]
    period = next(p for p in meta["traffic_periods"] if p["name"] == scenario["period"])
    # The span is a warm-up before the period and ends with it.
    assert clock(scenario["begin"]) < clock(period["begin"])
    assert scenario["end"] == period["end"]


def test_trips_are_sorted_inside_the_span_and_counted(scenario, trips):
    assert len(trips) == scenario["trips_count"] > 0
    ids = [t["id"] for t in trips]
    assert len(set(ids)) == len(ids)
    departs = [float(t["depart"]) for t in trips]
    assert all(math.isfinite(d) for d in departs)
    assert departs == sorted(departs)
    assert clock(scenario["begin"]) <= departs[0] and departs[-1] < clock(scenario["end"])
    # (A few start and end on one long edge: randomTrips' minimum distance is straight-line.)
    assert all(t["from"] and t["to"] for t in trips)


def test_every_trip_starts_and_ends_on_an_edge_of_the_net(scenario, trips):
    sumolib = pytest.importorskip("sumolib")
    net = sumolib.net.readNet(str(FOLDER / scenario["sumo_net"]), withInternal=False)
    edges = {e.getID(): e for e in net.getEdges()}
    missing = [(t["id"], end) for t in trips for end in (t["from"], t["to"]) if end not in edges]
    assert missing == []
    assert all(edges[t["from"]].allows("passenger") and edges[t["to"]].allows("passenger")
               for t in trips)


def test_the_package_ships_the_folder():
    # pyproject's package-data must list the folder, or `pip install .` leaves it out.
    import tomllib
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    config = tomllib.loads((root / "pyproject.toml").read_text(encoding="utf-8"))
    patterns = config["tool"]["setuptools"]["package-data"]["vpcro"]
    shipped = sorted(p.name for p in (root / "src" / "vpcro" / "data" / "porto-sumo").iterdir())
    for name in shipped:
        assert any(Path("data/porto-sumo", name).match(p) for p in patterns), name
