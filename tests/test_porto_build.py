"""The shipped Porto network (``src/vpcro/data/porto.geojson``, built by
``scripts/build_porto_network.py``): provenance, size and simulated traffic per period."""

from __future__ import annotations

import hashlib
import json

import pytest
from repo import ROOT, load_script

import vpcro
from vpcro.formats.geojson import network_from_geojson, traffic_periods

PORTO = ROOT / "src" / "vpcro" / "data" / "porto.geojson"
PBF = ROOT / "data" / "osm" / "porto_portugal.osm.pbf"

#: What the build printed (2820 nodes, 4392 directed segments); the file may drift by 10%.
NODES, SEGMENTS = 2820, 4392
#: Share of road length by class per period, as the build measured (low, average, heavy).
SHARES = {
    "am-peak": (0.884, 0.031, 0.084),
    "early-morning": (0.959, 0.023, 0.017),
    "off-peak": (0.897, 0.033, 0.070),
}

@pytest.fixture(scope="module")
def doc():
    if not PORTO.exists():
        pytest.skip("porto.geojson not built (scripts/build_porto_network.py)")
    return json.loads(PORTO.read_text(encoding="utf-8"))


def test_extract_committed_with_its_provenance():
    digest = hashlib.sha256(PBF.read_bytes()).hexdigest()
    assert digest == load_script("build_porto_network").PBF_SHA256
    readme = (PBF.parent / "README.md").read_text(encoding="utf-8")
    assert digest in readme and "ODbL" in readme and "© OpenStreetMap contributors" in readme
    assert f"{PBF.stat().st_size:,}" in readme


def test_provenance(doc):
    meta = doc["metadata"]
    assert meta["name"] == ("Porto metropolitan area main roads (OpenStreetMap, simulated weekday "
                            "morning traffic)")
    assert meta["attribution"] == "© OpenStreetMap contributors"
    assert "ODbL" in meta["licence"]
    assert "porto_portugal.osm.pbf" in meta["source"]
    assert meta["traffic"].startswith("SIMULATED, not measured")
    assert meta["highway_filter"] == ("motorway, motorway_link, trunk, trunk_link, primary, "
                                      "primary_link")
    assert meta["traffic_demand"]["peak_rate_vph"] > 0
    assert meta["versions"]["eclipse-sumo"] == "1.28.0"


def test_size(doc):
    net = network_from_geojson(doc, source=str(PORTO))
    assert abs(net.n_nodes - NODES) <= 0.1 * NODES
    assert abs(net.n_segments - SEGMENTS) <= 0.1 * SEGMENTS
    assert PORTO.stat().st_size < 6_000_000
    highways = {f["properties"].get("highway") for f in doc["features"]
                if "from" in f["properties"]}
    assert highways <= {"motorway", "motorway_link", "trunk", "trunk_link", "primary",
                        "primary_link"}


def test_periods_and_shares(doc):
    periods = traffic_periods(doc["metadata"], source=str(PORTO))
    names = [p["name"] for p in periods]
    assert names[0] == "am-peak" and "off-peak" in names
    assert set(names) == set(SHARES)
    segs = [f["properties"] for f in doc["features"] if "from" in f["properties"]]
    total = sum(s["length_m"] for s in segs)
    shares = {}
    for name in names:
        by = {c: sum(s["length_m"] for s in segs if s["traffic_by_period"][name] == c) / total
              for c in ("low", "average", "heavy")}
        shares[name] = (by["low"], by["average"], by["heavy"])
    assert all(s["traffic"] == s["traffic_by_period"]["am-peak"] for s in segs)
    for name, want in SHARES.items():
        if want[0] is None:
            continue
        assert shares[name] == pytest.approx(want, abs=0.02), name
    # The peak is the most congested period; the off-peak is mostly free-flowing.
    assert shares["am-peak"][2] > shares["off-peak"][2]
    assert shares["am-peak"][2] > shares["early-morning"][2]
    assert shares["off-peak"][0] > 0.5


def test_every_period_says_its_traffic_is_simulated(doc):
    for period in doc["metadata"]["traffic_periods"]:
        net = vpcro.load_network(PORTO, period=period["name"])
        assert net.metadata["traffic"].startswith("SIMULATED, not measured"), period["name"]
