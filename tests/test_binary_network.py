"""The binary network format: a lossless round trip with GeoJSON, the same network array for
array, the same answers, and one-line refusals of truncated, damaged and foreign folders."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from test_cli import run, run_many
from test_osm import assert_one_line_error

import vpcro
from vpcro._errors import VpcroError
from vpcro.core.network import NodeIds
from vpcro.formats.binary import (
    binary_document,
    check_binary_network,
    load_binary_network,
    write_binary_network,
)
from vpcro.formats.cch_index import fingerprint
from vpcro.formats.geojson import load_network_document, network_from_geojson
from vpcro.formats.network_files import load_network, write_network

ARRAYS = ("lon", "lat", "indptr", "tail", "head", "length_mi", "traffic", "time_h", "feature",
          "reversed", "csr_indices", "csr_indptr")


def hand_made() -> dict:
    """A small network using what the format must carry: nodes and segments interleaved,
    string and integer ids, an altitude, a two-way segment without length_m, traffic periods,
    and properties of every kind (strings, numbers, flags, integer lists, objects, null, keys
    only some features have), with members on features and geometries beyond GeoJSON's."""
    def node(i, x, y, **extra):
        return {"type": "Feature", "properties": {"id": i, **extra},
                "geometry": {"type": "Point", "coordinates": [x, y]}}

    def seg(a, b, coords, **props):
        return {"type": "Feature", "properties": {"from": a, "to": b, **props},
                "geometry": {"type": "LineString", "coordinates": coords}}

    periods = [{"name": "am", "begin": "07:00", "end": "09:00"},
               {"name": "pm", "begin": "16:00", "end": "18:00", "description": "evening"}]
    features = [
        node("a", 0.0, 0.0),
        seg("a", 7, [[0.0, 0.0], [0.0005, 0.0001, 12.5], [0.001, 0.0]], traffic="low",
            length_m=120.0, highway="primary", name="Rua A", osm_node_ids=[1, 2, 3],
            tags={"lanes": 2, "ref": None}, traffic_by_period={"pm": "heavy"}),
        node(7, 0.001, 0.0, kind="junction"),
        node("c", 0.002, 0.001),
        seg(7, "c", [[0.001, 0.0], [0.002, 0.001]], traffic="average", oneway=False,
            highway="residential", maxspeed=30, bridge=True, note=None),
        {**seg("c", "a", [[0.002, 0.001], [0.0, 0.0]], traffic="heavy", length_m=260.5,
               name="Rua \u00c7", traffic_by_period={"am": "heavy", "pm": "low"}),
         "id": "way/9"},
    ]
    features[4]["geometry"]["bbox"] = [0.001, 0.0, 0.002, 0.001]
    return {"type": "FeatureCollection", "name": "hand-made",
            "metadata": {"name": "hand-made", "traffic_periods": periods,
                         "traffic_data_by_period": {"pm": {"traffic": "counted"}}},
            "features": features}


def assert_same_network(a: vpcro.Network, b: vpcro.Network) -> None:
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and np.array_equal(x, y), name
    assert tuple(a.node_ids) == tuple(b.node_ids)
    assert a.metadata == b.metadata and a.has_parallel == b.has_parallel
    assert all(a.segment_properties(s) == b.segment_properties(s) for s in range(a.n_segments))
    assert all(a.segment_geometry(s) == b.segment_geometry(s) for s in range(a.n_segments))
    assert fingerprint(a) == fingerprint(b)  # the saved point-query index serves either


def round_trip(doc: dict, folder: Path, period: str | None = None) -> None:
    net = network_from_geojson(doc, source="x")
    write_binary_network(doc, net, folder)
    assert binary_document(folder) == doc
    for p in [None, *[q["name"] for q in doc.get("metadata", {}).get("traffic_periods", [])]]:
        assert_same_network(network_from_geojson(doc, source="x", period=p),
                            load_binary_network(folder, period=p))


def test_a_hand_made_network_round_trips_without_loss(tmp_path):
    doc = hand_made()
    round_trip(doc, tmp_path / "h.vpcro")
    net = load_binary_network(tmp_path / "h.vpcro", period="pm")
    assert net.node_index(7) == 1 and net.node_index("7") == 1 and net.node_index("a") == 0
    seg = int(np.flatnonzero(net.feature == 1)[0])
    assert net.segment_properties(seg)["tags"] == {"lanes": 2, "ref": None}
    assert net.traffic[seg] == vpcro.core.traffic.CLASSES.index("heavy")


@pytest.mark.parametrize("name", ["porto", "helsinki"])
def test_shipped_networks_round_trip_and_route_alike(tmp_path, name, library):
    doc, net = load_network_document(name)
    folder = tmp_path / f"{name}.vpcro"
    write_network(doc, folder, net=net)
    assert binary_document(folder) == doc
    mapped = load_network(folder)
    assert isinstance(mapped.node_ids, NodeIds)  # no Python int per node
    assert_same_network(net, mapped)
    ids = net.node_ids
    for o, d in ((ids[0], ids[-1]), (ids[5], ids[len(ids) // 2])):
        a = vpcro.compare(net, o, d, library["CV"])
        b = vpcro.compare(mapped, o, d, library["CV"])
        assert json.dumps(a.to_dict()) == json.dumps(b.to_dict()).replace(str(folder), net.source)
        assert a.routes["cost"].turns() == b.routes["cost"].turns()
    # What a turn list reads: the streets' names, refs and roundabouts, and the units.
    assert mapped.metadata["units"] == net.metadata["units"] == "metric"
    for key in ("name", "ref", "junction"):
        assert [mapped.segment_properties(s).get(key) for s in range(net.n_segments)] == [
            net.segment_properties(s).get(key) for s in range(net.n_segments)]
    if name == "porto":  # central Helsinki's streets have no road numbers
        assert any(net.segment_properties(s)["ref"] for s in range(net.n_segments))


def test_convert_both_ways_and_commands_read_either(tmp_path):
    bin_, back = tmp_path / "grid.vpcro", tmp_path / "back.geojson"
    assert run("network", "convert", "example-grid", bin_).returncode == 0
    assert run("network", "convert", bin_, back).returncode == 0
    original = json.loads(vpcro.formats.geojson.shipped_network_path("example-grid").read_text())
    assert json.loads(back.read_text()) == original
    info, check, route, ident = run_many(
        ("network", "info", bin_, "--format", "json"), ("network", "check", bin_),
        ("route", bin_, "--from", "A1", "--to", "H8", "--vehicle", "CV", "--format", "json"),
        ("route", "--from", "A1", "--to", "H8", "--vehicle", "CV", "--format", "json"))
    assert info.returncode == 0 and json.loads(info.stdout)["nodes"] == 64
    assert check.returncode == 0 and "every sha256" in check.stdout
    assert route.returncode == 0 and json.loads(route.stdout) == json.loads(ident.stdout)


def damage(folder: Path, name: str) -> Path:
    return folder / f"{name}.npy"


@pytest.mark.parametrize("how, needle", [
    ("truncate", "truncated or damaged"),
    ("header", "the manifest says"),
    ("huge", "the manifest says"),
    ("garbage", "not a .npy array"),
    ("missing", "missing"),
    ("index", "entries must be from"),
    ("meta", "not valid JSON"),
    ("foreign", "not a vpcro network's metadata"),
    ("shape", "has no shape"),
    ("columns", "lacks its counts, columns or manifest"),
    ("empty", "no network.json"),
])
def test_damaged_folders_are_refused_in_one_line(tmp_path, how, needle):
    folder = tmp_path / "g.vpcro"
    doc, net = load_network_document("example-grid")
    write_binary_network(doc, net, folder)
    head = damage(folder, "segment.head")
    if how == "truncate":
        head.write_bytes(head.read_bytes()[:-8])
    elif how == "header":  # a header giving another shape, the size kept
        arr = np.load(head)
        np.save(head, arr.astype(np.int32).repeat(2))
    elif how == "huge":  # a header claiming 10^12 entries: never allocated
        with open(head, "wb") as fh:
            np.lib.format.write_array_header_1_0(
                fh, {"descr": "<i8", "fortran_order": False, "shape": (10 ** 12,)})
            fh.write(b"\x00" * 8 * net.n_segments)
    elif how == "garbage":
        head.write_bytes(b"\x00" * 200)
    elif how == "missing":
        head.unlink()
    elif how == "index":  # a head past the last node, the hash left to vpcro network check
        arr = np.load(head).copy()
        arr[3] = 10 ** 6
        np.save(head, arr)
    elif how == "meta":
        (folder / "network.json").write_text("{", encoding="utf-8")
    elif how in ("shape", "columns"):
        meta = json.loads((folder / "network.json").read_text(encoding="utf-8"))
        if how == "shape":
            meta["arrays"]["segment.head"]["shape"] = 5
        else:
            meta["columns"]["properties"][0] = ["id"]
        (folder / "network.json").write_text(json.dumps(meta), encoding="utf-8")
    elif how == "foreign":
        (folder / "network.json").write_text('{"format": "other"}', encoding="utf-8")
    else:
        shutil.rmtree(folder)
        folder.mkdir()
    with pytest.raises(VpcroError, match=needle) as err:
        load_network(folder)
    assert "\n" not in str(err.value) and str(folder) in str(err.value)
    assert_one_line_error(run("network", "info", folder), 2)


def test_a_changed_value_is_found_by_check_not_at_load(tmp_path):
    folder = tmp_path / "g.vpcro"
    doc, net = load_network_document("example-grid")
    write_binary_network(doc, net, folder)
    lengths = damage(folder, "segment.length_mi")
    arr = np.load(lengths).copy()
    arr[0] *= 2
    np.save(lengths, arr)
    load_network(folder)  # in range: a load does not hash
    with pytest.raises(VpcroError, match="segment.length_mi.npy: its sha256 differs"):
        check_binary_network(folder)
    assert_one_line_error(run("network", "check", folder), 2)


def test_only_vpcro_folders_are_replaced(tmp_path):
    doc, net = load_network_document("example-grid")
    mine = tmp_path / "g.vpcro"
    write_binary_network(doc, net, mine)
    write_binary_network(doc, net, mine)  # ours: replaced
    theirs = tmp_path / "theirs.vpcro"
    theirs.mkdir()
    (theirs / "keep.txt").write_text("x", encoding="utf-8")
    with pytest.raises(VpcroError, match="not a vpcro network folder; refusing"):
        write_binary_network(doc, net, theirs)
    assert (theirs / "keep.txt").read_text(encoding="utf-8") == "x"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.vpcro", "theirs.vpcro"]


def test_the_service_answers_from_a_folder_as_from_geojson(tmp_path):
    pytest.importorskip("fastapi")
    from fastapi.testclient import TestClient

    from vpcro.service import ServiceConfig, create_app

    folder = tmp_path / "helsinki.vpcro"
    doc, net = load_network_document("helsinki")
    write_binary_network(doc, net, folder)
    ids = net.node_ids
    request = {"origin": ids[0], "destination": ids[-1], "vehicle": "PHEV20", "soc": 0.4}
    answers = []
    for network in ("helsinki", str(folder)):
        client = TestClient(create_app(ServiceConfig(network=network)))
        route = client.post("/v1/route", json=request)
        assert route.status_code == 200, route.text
        shown = client.get("/v1/network").json()
        answers.append((route.json()["routes"], shown["features"]))
    assert answers[0] == answers[1]


def test_import_osm_writes_the_binary_format(tmp_path):
    pytest.importorskip("osmium")
    from test_osm import HELSINKI

    geo, folder = tmp_path / "hel.geojson", tmp_path / "hel.vpcro"
    done = run_many(("network", "import-osm", HELSINKI, "-o", geo),
                    ("network", "import-osm", HELSINKI, "-o", folder))
    assert [p.returncode for p in done] == [0, 0], [p.stderr for p in done]
    assert binary_document(folder) == json.loads(geo.read_text(encoding="utf-8"))
    assert_same_network(load_network(geo), load_network(folder))


def retained_bytes(load) -> int:
    """What a loaded network keeps of Python's allocations (the parse's garbage collected)."""
    import gc
    import tracemalloc

    gc.collect()
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        net = load()
        gc.collect()
        return tracemalloc.get_traced_memory()[0] - before if net is not None else 0
    finally:
        tracemalloc.stop()


def test_a_loaded_network_is_arrays_not_objects_per_node_or_position(tmp_path):
    from vpcro.core.network import BufferGeometries

    net = load_network("porto")
    assert isinstance(net.node_ids, NodeIds) and isinstance(net.geometries, BufferGeometries)
    # Porto's main roads: 2,717 nodes, 48,786 positions. A dict of ids and a list per position
    # held 13 MB; the id array, the coordinate buffer and the segments' property dicts hold 6.
    assert retained_bytes(lambda: load_network("porto")) < 8e6
    doc, net = load_network_document("porto")
    write_binary_network(doc, net, tmp_path / "p.vpcro")
    assert retained_bytes(lambda: load_network(tmp_path / "p.vpcro")) < 0.5e6  # mapped


_TOUCH = r"""
import json, sys
def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key + ":"):
            return int(line.split()[1]) * 1024
from vpcro.formats.network_files import load_network
anon, file = status("RssAnon"), status("RssFile")
net = load_network(sys.argv[1])
touched = sum(float(getattr(net, a).sum()) for a in
              ("lon", "lat", "indptr", "tail", "head", "length_mi", "time_h", "feature"))
print(json.dumps([status("RssAnon") - anon, status("RssFile") - file]))
"""


def grid_document(side: int) -> dict:
    """A side x side grid of two-way streets 100 m long (as big as a test needs)."""
    step = 0.0009
    features = [{"type": "Feature", "properties": {"id": i * side + j},
                 "geometry": {"type": "Point", "coordinates": [j * step, i * step]}}
                for i in range(side) for j in range(side)]
    for i in range(side):
        for j in range(side):
            for di, dj in ((0, 1), (1, 0)):
                if i + di < side and j + dj < side:
                    features.append({"type": "Feature", "properties": {
                        "from": i * side + j, "to": (i + di) * side + j + dj, "traffic": "low",
                        "length_m": 100.0, "oneway": False},
                        "geometry": {"type": "LineString", "coordinates": [
                            [j * step, i * step], [(j + dj) * step, (i + di) * step]]}})
    return {"type": "FeatureCollection", "features": features}


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads /proc")
def test_a_mapped_network_is_file_pages_that_processes_share(tmp_path):
    import subprocess
    import sys

    doc = grid_document(150)  # 22,500 nodes, 89,400 segments: 4.5 MB of these arrays
    net = network_from_geojson(doc)
    folder = tmp_path / "grid.vpcro"
    write_binary_network(doc, net, folder)
    arrays = sum(getattr(net, a).nbytes for a in ("lon", "lat", "indptr", "tail", "head",
                                                  "length_mi", "time_h", "feature"))
    out = subprocess.run([sys.executable, "-c", _TOUCH, str(folder)], capture_output=True,
                         text=True, check=True, timeout=120)
    anon, file = json.loads(out.stdout)
    # What the process read is the page cache's (one copy for every process), not its own:
    # arrays read into the process would add their size to its private memory.
    assert file >= 0.5 * arrays and anon < 0.25 * arrays, (anon, file, arrays)


def test_a_big_network_draws_a_route_from_its_own_segments_points(tmp_path, monkeypatch,
                                                                   library):
    """Above ``MAX_WHOLE_POINTS_SEGMENTS`` segments a route's points and tolled stretches
    are read off the position buffer for its segments alone, and are what every segment's
    points made once give."""
    import vpcro.core.network as network

    doc, net = load_network_document("porto")
    write_binary_network(doc, net, tmp_path / "p.vpcro")
    whole = load_network(tmp_path / "p.vpcro")
    monkeypatch.setattr(network, "MAX_WHOLE_POINTS_SEGMENTS", 0)
    alone = load_network(tmp_path / "p.vpcro")
    rng = np.random.default_rng(3)
    tolled = 0
    for o, d in rng.integers(0, net.n_nodes, size=(30, 2)).tolist():
        ids = net.node_ids
        try:
            a = vpcro.compare(whole, ids[o], ids[d], library["CV"])
        except VpcroError:
            continue
        b = vpcro.compare(alone, ids[o], ids[d], library["CV"])
        for k, r in a.routes.items():
            assert b.routes[k].geometry() == r.geometry()
            assert b.routes[k].toll_stretches() == r.toll_stretches()
            tolled += bool(r.toll_stretches())
    assert tolled  # Porto's tolled motorways are on some of them
    segs = rng.integers(0, net.n_segments, size=200).tolist()
    assert [alone.segment_geometry(s) for s in segs] == [whole.segment_geometry(s) for s in segs]
    assert "_coordinates" not in alone.__dict__  # no segment's points but the routes'
    # With an altitude on some positions only (the hand-made network), none is kept, as before.
    round_trip(hand_made(), tmp_path / "h.vpcro")


def test_traffic_apply_writes_a_folder(tmp_path):
    doc, net = load_network_document("example-grid")
    data = tmp_path / "t.csv"
    data.write_text("from,to,traffic\nA1,A2,heavy\n", encoding="utf-8")
    folder, geo = tmp_path / "t.vpcro", tmp_path / "t.geojson"
    done = run_many(("traffic", "apply", "example-grid", data, "-o", folder),
                    ("traffic", "apply", "example-grid", data, "-o", geo))
    assert [p.returncode for p in done] == [0, 0], [p.stderr for p in done]
    assert binary_document(folder) == json.loads(geo.read_text(encoding="utf-8"))
