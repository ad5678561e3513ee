"""The network's map tiles: every segment in the tiles of the deepest zoom, only the major roads
at a low zoom, simplified lines that keep their ends, bounded work per tile, and the HTTP
answers (tiles, metadata, the nearest node) with their errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("fastapi")
pytest.importorskip("shapely")
from fastapi.testclient import TestClient  # noqa: E402

import vpcro  # noqa: E402
from vpcro.core.network import build_network  # noqa: E402
from vpcro.formats.geojson import shipped_network_path  # noqa: E402
from vpcro.service import ServiceConfig, create_app  # noqa: E402
from vpcro.service import tiles as tiles_module  # noqa: E402
from vpcro.service.tiles import (  # noqa: E402
    HIGHWAY_RANK,
    INDEX_ZOOM,
    MAX_ZOOM,
    RANK_MIN_ZOOM,
    NetworkTiles,
    TileError,
    _tile_xy,
)

from test_service_api import assert_error_doc  # noqa: E402


@pytest.fixture(scope="module")
def helsinki() -> vpcro.Network:
    return vpcro.load_network(shipped_network_path("helsinki"))


@pytest.fixture(scope="module")
def porto() -> vpcro.Network:
    return vpcro.load_network(shipped_network_path("porto"))


@pytest.fixture(scope="module")
def client() -> TestClient:
    return TestClient(create_app(ServiceConfig(network="helsinki")))


def random_network(seed: int, n: int = 60) -> vpcro.Network:
    """Nodes scattered over a few km, segments between near ones (some one way, some both ways,
    a few parallel), each with a bent geometry of its own."""
    rng = np.random.default_rng(seed)
    lon = 8.0 + rng.random(n) * 0.05
    lat = 47.0 + rng.random(n) * 0.04
    tail, head, geoms, length = [], [], [], []
    for u in range(n):
        for v in rng.choice(n, size=3, replace=False).tolist():
            if u == v:
                continue
            ways = [(u, v), (v, u)] if rng.random() < 0.6 else [(u, v)]
            bend = [(lon[u] + lon[v]) / 2 + rng.normal(0, 2e-4),
                    (lat[u] + lat[v]) / 2 + rng.normal(0, 2e-4)]
            line = [[lon[u], lat[u]], bend, [lon[v], lat[v]]]
            miles = float(rng.uniform(0.1, 2.0))
            for a, b in ways:
                tail.append(a)
                head.append(b)
                geoms.append(line if a == u else line[::-1])
                length.append(miles)
    s = len(tail)
    return build_network([f"n{i}" for i in range(n)], lon.tolist(), lat.tolist(), tail=tail,
                         head=head, length_mi=length, traffic=rng.integers(0, 3, s).tolist(),
                         geometries=geoms,
                         properties=[{"highway": str(rng.choice(list(HIGHWAY_RANK) + ["residential"]))}
                                     for _ in range(s)])


def tile_doc(t: NetworkTiles, z: int, x: int, y: int) -> dict:
    return json.loads(t.tile(z, x, y))


def covered(doc: dict) -> set[tuple]:
    """The directed (from, to) node pairs a tile's lines draw."""
    c = doc["lines"]
    pairs = set(zip(c["from"], c["to"]))
    pairs |= {(b, a) for a, b, back in zip(c["from"], c["to"], c["back"]) if back >= 0}
    return pairs


# ---- what the tiles hold ---------------------------------------------------------------------

@pytest.mark.parametrize("which", ["helsinki", "random"])
def test_every_segment_is_in_the_deepest_tile_of_each_of_its_points(which, helsinki):
    net = helsinki if which == "helsinki" else random_network(3)
    t = NetworkTiles(net)
    coords, start = net.segment_coordinates()
    docs: dict[tuple, dict] = {}
    ids = net.node_ids
    for s in range(net.n_segments):
        want = (ids[int(net.tail[s])], ids[int(net.head[s])])
        pts = coords[start[s]:start[s + 1]]
        xs, ys = _tile_xy(pts[:, 0], pts[:, 1], MAX_ZOOM)
        for x, y in {(int(a), int(b)) for a, b in zip(xs, ys)}:
            key = (MAX_ZOOM, x, y)
            if key not in docs:
                docs[key] = tile_doc(t, *key)
                assert not docs[key]["truncated"]
            assert want in covered(docs[key]), (s, key)


def test_a_two_way_road_is_one_line_with_both_traffic_classes(helsinki):
    t = NetworkTiles(helsinki)
    lines = t.lines
    two_way = lines.back >= 0
    assert two_way.any() and (~two_way).any()
    # Every segment is one line's, once.
    drawn = np.concatenate([lines.seg, lines.back[two_way]])
    assert sorted(drawn.tolist()) == list(range(helsinki.n_segments))
    seg, back = lines.seg[two_way], lines.back[two_way]
    assert (helsinki.tail[seg] == helsinki.head[back]).all()
    assert (helsinki.head[seg] == helsinki.tail[back]).all()
    # In a tile, each direction's class.
    x, y = _tile_xy(np.array([float(np.median(helsinki.lon))]),
                    np.array([float(np.median(helsinki.lat))]), 15)
    doc = tile_doc(t, 15, int(x[0]), int(y[0]))
    c = doc["lines"]
    for k, line in enumerate(c["id"]):
        assert c["traffic"][k] == int(helsinki.traffic[lines.seg[line]])
        other = lines.back[line]
        assert c["back"][k] == (int(helsinki.traffic[other]) if other >= 0 else -1)
        assert c["toll"][k] == int(helsinki.toll[lines.seg[line]]
                                   or (other >= 0 and helsinki.toll[other]))


def _ranks_in(t: NetworkTiles, doc: dict) -> set[int]:
    return {int(t.lines.rank[i]) for i in doc["lines"]["id"]}


def test_a_low_zoom_shows_only_the_major_roads(porto):
    t = NetworkTiles(porto)
    highways = [porto.segment_properties(s).get("highway") for s in t.lines.seg.tolist()]
    middle = (np.array([float(np.median(porto.lon))]), np.array([float(np.median(porto.lat))]))
    seen = {}
    for z in range(6, MAX_ZOOM + 1):
        x, y = _tile_xy(*middle, z)
        doc = tile_doc(t, z, int(x[0]), int(y[0]))
        seen[z] = {highways[i] for i in doc["lines"]["id"]}
        assert all(RANK_MIN_ZOOM[r] <= z for r in _ranks_in(t, doc))
    assert seen[8] and seen[8] <= {"motorway", "motorway_link", "trunk", "trunk_link"}
    assert "primary" in seen[12], "primary roads are drawn from a region's zoom"


def test_without_road_classes_the_slow_roads_wait_for_a_deeper_zoom():
    # A fast (low-traffic) and a slow (heavy-traffic) road side by side, no highway class.
    net = build_network(["a", "b", "c", "d"], [8.0, 8.02, 8.0, 8.02], [47.0, 47.0, 47.001, 47.001],
                        tail=[0, 2], head=[1, 3], length_mi=[1.0, 1.0], traffic=[0, 2])
    t = NetworkTiles(net)
    fast, slow = (t.lines.seg == 0).argmax(), (t.lines.seg == 1).argmax()
    assert RANK_MIN_ZOOM[t.lines.rank[fast]] < RANK_MIN_ZOOM[t.lines.rank[slow]]
    z = RANK_MIN_ZOOM[t.lines.rank[fast]]
    x, y = _tile_xy(np.array([8.01]), np.array([47.0005]), z)
    assert covered(tile_doc(t, z, int(x[0]), int(y[0]))) == {("a", "b")}
    x, y = _tile_xy(np.array([8.01]), np.array([47.0005]), MAX_ZOOM - 1)
    assert covered(tile_doc(t, MAX_ZOOM - 1, int(x[0]), int(y[0]))) == {("a", "b"), ("c", "d")}


def test_lines_are_simplified_for_the_zoom_and_keep_their_ends(porto):
    t = NetworkTiles(porto)
    ids = porto.node_ids
    where = {ids[i]: (float(porto.lon[i]), float(porto.lat[i])) for i in range(porto.n_nodes)}
    middle = (np.array([float(np.median(porto.lon))]), np.array([float(np.median(porto.lat))]))
    points = {}
    for z in (10, MAX_ZOOM):
        x, y = _tile_xy(*middle, z)
        doc = tile_doc(t, z, int(x[0]), int(y[0]))
        c = doc["lines"]
        pixel = 360 / (256 << z)
        for k, flat in enumerate(c["coords"]):
            assert len(flat) >= 4 and len(flat) % 2 == 0
            for end, node in ((flat[:2], c["from"][k]), (flat[-2:], c["to"][k])):
                assert math.dist(end, where[node]) < pixel / 4
            points[c["id"][k], z] = len(flat) // 2
    shared = [i for (i, z) in points if z == 10 and (i, MAX_ZOOM) in points]
    full = [len(porto.segment_geometry(int(t.lines.seg[i]))) for i in shared]
    simple = [points[i, 10] for i in shared]
    assert shared and sum(simple) < sum(full)


# ---- bounded work ----------------------------------------------------------------------------

def test_a_tile_at_a_low_zoom_holds_at_most_its_cap_major_roads_first(porto, monkeypatch):
    monkeypatch.setattr(tiles_module, "MAX_TILE_LINES", 40)
    t = NetworkTiles(porto)
    middle = (np.array([float(np.median(porto.lon))]), np.array([float(np.median(porto.lat))]))
    x, y = _tile_xy(*middle, 12)
    found, truncated = t.tile_lines(12, int(x[0]), int(y[0]))
    assert truncated and len(found) == 40
    monkeypatch.setattr(tiles_module, "MAX_TILE_LINES", 10 ** 9)
    every, more = t.tile_lines(12, int(x[0]), int(y[0]))
    assert not more and len(every) > 40 and set(found) <= set(every)
    ranks = t.lines.rank
    # The kept ones are the major first: none left out outranks one kept.
    left = np.setdiff1d(every, found)
    assert ranks[left].min() >= ranks[found].max()
    # The deepest zoom holds every line of its area, however many.
    monkeypatch.setattr(tiles_module, "MAX_TILE_LINES", 1)
    x, y = _tile_xy(*middle, MAX_ZOOM)
    assert not t.tile_lines(MAX_ZOOM, int(x[0]), int(y[0]))[1]


def test_a_tile_reads_only_index_entries_of_lines_it_may_show(porto):
    # The index holds one entry per (line, cell of zoom INDEX_ZOOM its box touches); a tile reads
    # the runs of its own cells for the classes its zoom shows, and nothing else.
    t = NetworkTiles(porto)
    rank, key, line = t._index
    points, begin = t._points
    cx, cy = _tile_xy(points[:, 0], points[:, 1], INDEX_ZOOM)
    middle = (np.array([float(np.median(porto.lon))]), np.array([float(np.median(porto.lat))]))
    for z in (4, 9, 12, INDEX_ZOOM, MAX_ZOOM):
        x, y = (int(v[0]) for v in _tile_xy(*middle, z))
        read = np.concatenate([np.arange(i, j) for i, j in t.runs(z, x, y)])
        assert len(read) and len(read) < len(key)
        shown = [r for r, zoom in enumerate(RANK_MIN_ZOOM) if zoom <= z]
        assert np.isin(rank[read], shown).all()
        for e in read[:: max(1, len(read) // 200)].tolist():  # each read line's box is in the tile
            pts = slice(begin[line[e]], begin[line[e] + 1])
            if z <= INDEX_ZOOM:
                s = INDEX_ZOOM - z
                assert (cx[pts] >> s).min() <= x <= (cx[pts] >> s).max()
                assert (cy[pts] >> s).min() <= y <= (cy[pts] >> s).max()
            else:
                s = z - INDEX_ZOOM
                assert cx[pts].min() <= x >> s <= cx[pts].max()
    # Every entry of a shown class in the tile is read: the tile's lines are all there.
    assert not t.runs(MAX_ZOOM, 0, 0) or all(i == j for i, j in t.runs(MAX_ZOOM, 0, 0))
    assert len(t.tile_lines(0, 0, 0)[0]) > 0


@pytest.mark.parametrize("z, x, y", [(-1, 0, 0), (MAX_ZOOM + 1, 0, 0), (3, 8, 0), (3, 0, -1),
                                     (0, 1, 0), (2, 2 ** 40, 0)])
def test_a_tile_out_of_range_is_refused(helsinki, z, x, y):
    with pytest.raises(TileError):
        NetworkTiles(helsinki).tile(z, x, y)


def test_the_low_zooms_over_the_network_are_made_at_start_up(porto):
    """``warm`` makes every tile of the zooms up to ``WARM_MAX_ZOOM`` over the network, while
    they number at most ``WARM_TILES``: the first view of a region is served from them."""
    t = NetworkTiles(porto).warm()
    made = t.warm_tiles()
    assert made and len(made) <= tiles_module.WARM_TILES
    assert {z for z, _, _ in made} == set(range(tiles_module.WARM_MAX_ZOOM + 1))
    for z, x, y in made:
        assert (z, x, y) in t._cache
        doc = tile_doc(t, z, x, y)  # what the tile holds: the lines in it, or none
        assert doc["z"] == z
    # Each zoom's tiles cover the nodes; none is out of range.
    for z in range(tiles_module.WARM_MAX_ZOOM + 1):
        xs, ys = _tile_xy(porto.lon, porto.lat, z)
        assert {(int(a), int(b)) for a, b in zip(xs, ys)} <= {(x, y) for zz, x, y in made
                                                                if zz == z}


def test_a_tile_is_made_once_then_kept(helsinki):
    t = NetworkTiles(helsinki)
    first = t.tile(14, 9326, 4743)
    assert t.tile(14, 9326, 4743) is first
    small = NetworkTiles(helsinki, cache_bytes=1)
    small.tile(14, 9326, 4743)
    small.tile(13, 4663, 2371)
    assert len(small._cache) == 1


# ---- over HTTP -------------------------------------------------------------------------------

def test_tiles_over_http(client, helsinki):
    x, y = _tile_xy(np.array([float(np.median(helsinki.lon))]),
                    np.array([float(np.median(helsinki.lat))]), 15)
    resp = client.get(f"/v1/network/tiles/15/{int(x[0])}/{int(y[0])}")
    assert resp.status_code == 200 and resp.headers["content-type"] == "application/json"
    assert "max-age" in resp.headers["cache-control"]
    doc = resp.json()
    assert doc["lines"]["id"] and doc["classes"] == list(vpcro.CLASSES)
    assert resp.content == NetworkTiles(helsinki).tile(15, int(x[0]), int(y[0]))


@pytest.mark.parametrize("path, status", [
    ("/v1/network/tiles/17/0/0", 404), ("/v1/network/tiles/3/8/0", 404),
    ("/v1/network/tiles/3/0/-1", 404), ("/v1/network/tiles/99999999999999999999/0/0", 404),
    ("/v1/network/tiles/z/0/0", 422), ("/v1/network/tiles/1.5/0/0", 422),
    ("/v1/network/nearest?lon=200&lat=0", 422), ("/v1/network/nearest?lon=0", 422),
    ("/v1/network/nearest?lon=nan&lat=0", 422),
])
def test_bad_tiles_and_positions_are_refused_with_json(client, path, status):
    resp = client.get(path)
    assert_error_doc(resp.status_code, resp.json(), status)


def test_the_metadata_comes_without_the_features(client, helsinki):
    meta = client.get("/v1/network/meta").json()
    full = json.loads(client.get("/v1/network").content)
    assert "features" not in meta and len(full["features"]) == helsinki.n_segments
    assert meta == full["metadata"]
    assert meta["bbox"] == helsinki.summary()["bbox"] and meta["attribution"]
    assert meta["tiles"]["max_zoom"] == MAX_ZOOM


def test_the_nearest_node_is_the_networks(client, helsinki):
    lon, lat = float(helsinki.lon[7]) + 0.003, float(helsinki.lat[7]) - 0.002
    got = client.get(f"/v1/network/nearest?lon={lon}&lat={lat}").json()
    idx, metres = helsinki.nearest_node(lon, lat)
    assert got["node"] == helsinki.node_ids[idx]
    assert got["snapped_m"] == pytest.approx(metres)
    assert (got["lon"], got["lat"]) == (float(helsinki.lon[idx]), float(helsinki.lat[idx]))


@pytest.mark.parametrize("big", [False, True])
def test_a_mapped_network_has_the_same_tiles(porto, tmp_path, monkeypatch, big):
    # Read from the binary format's columns (the road classes and names) instead of per feature;
    # for a network as big as a region, from its lines' own points (``Network.points_of``).
    import vpcro.core.network as network
    from vpcro.formats.binary import write_binary_network
    from vpcro.formats.geojson import load_network_document

    doc, net = load_network_document(shipped_network_path("porto"))
    write_binary_network(doc, net, tmp_path / "porto.vpcro")
    if big:
        monkeypatch.setattr(network, "MAX_WHOLE_POINTS_SEGMENTS", 0)
    mapped = NetworkTiles(vpcro.load_network(tmp_path / "porto.vpcro"))
    loaded = NetworkTiles(porto)
    assert np.array_equal(mapped.lines.rank, loaded.lines.rank)
    middle = (np.array([float(np.median(porto.lon))]), np.array([float(np.median(porto.lat))]))
    for z in (8, 12, MAX_ZOOM):
        x, y = (int(v[0]) for v in _tile_xy(*middle, z))
        assert mapped.tile(z, x, y) == loaded.tile(z, x, y)
    assert ("_coordinates" in mapped.net.__dict__) is not big
