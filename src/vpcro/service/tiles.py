"""The network for the web map in web-mercator tiles: the lines of one tile, simplified for its
zoom, so that a page draws what it shows instead of the whole network.

One ``NetworkTiles`` per engine is built once from the network's arrays (in a second on Porto's
all-roads network, 125,000 segments): the two directions of a two-way road become one line
(both traffic classes kept), each line gets a road class rank (from the ``highway`` property
where the network has one, else from its free-flow speed) and its bounding box, and the lines
are indexed by the web-mercator cells of zoom ``INDEX_ZOOM`` that their boxes touch, sorted by
rank and then by each cell's Morton (Z-order) key. A tile of zoom ``z <= INDEX_ZOOM`` covers
one contiguous run of those keys, found by binary search, for each rank shown at ``z``; a tile
of a deeper zoom lies inside one cell. So a tile's work is bounded by the lines it may show,
never by the network's size.

A tile is compact JSON of columns rather than GeoJSON: a line's points as one flat array of
numbers rounded to a fraction of the tile's pixel (not nested ``[lon, lat]`` pairs), and its
properties as one array per property, not one object per feature: on Porto's all-roads network
0.42 to 0.54 of the bytes of the same lines as GeoJSON features (zooms 11 to 16), and bytes are
what decide how soon a phone shows the map. Lines are not cut at the tile's edges: one that crosses into a neighbour is in both, under
the same ``id`` and with the same points at one zoom, and the page draws it once.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
import orjson
import shapely

from .._lru import LRU
from ..core.network import Network, index_ranges
from ..core.traffic import CLASSES, METRES_PER_MILE

#: The deepest tile zoom served: its tiles hold every line of the network, at most lightly
#: simplified (a 256-pixel tile of zoom 16 is ~600 m across at mid latitudes). A page zoomed
#: in further draws these.
MAX_ZOOM = 16
#: The zoom of the index's cells: a tile of this zoom or less is a run of whole cells.
INDEX_ZOOM = 14
#: Web mercator's latitude limit (degrees): the square world of the XYZ tiles.
MAX_LAT = 85.0511287798
#: The road class ranks, major first, and the least zoom at which each is drawn: motorways
#: and trunk roads at every zoom, primary roads from a region's, secondary and tertiary from a
#: city district's, every other road from a neighbourhood's.
RANK_MIN_ZOOM = (0, 9, 12, 13, 14)
#: A ``highway`` class's rank (a link has its road's); a class not listed is a minor road.
HIGHWAY_RANK = {
    "motorway": 0, "motorway_link": 0, "trunk": 0, "trunk_link": 0,
    "primary": 1, "primary_link": 1, "secondary": 2, "secondary_link": 2,
    "tertiary": 3, "tertiary_link": 3,
}
#: Without a ``highway`` class, the rank by free-flow speed: at least this many km/h for each
#: rank but the last.
RANK_MIN_KPH = (80.0, 60.0, 45.0, 35.0)
#: The most lines a tile below ``MAX_ZOOM`` holds: the major ones first, then the longest
#: (the tile says ``truncated``). About what a browser draws as SVG paths without lag.
MAX_TILE_LINES = 3000
#: How far a line may stray from its points once simplified, in the tile's pixels.
SIMPLIFY_PX = 0.5
#: The encoded tiles each engine keeps.
CACHE_BYTES = 64 << 20
#: The zooms whose tiles over the network are made at start-up (``NetworkTiles.warm``), from 0
#: up while they number at most ``WARM_TILES`` in all: a region's first view is at one of them
#: (zoom 7 for 100 Porto copies), where each tile reads every major road it covers, 50-100 ms
#: on 12.5 million segments, one tile after another on a worker; below them only the major
#: roads are drawn.
WARM_MAX_ZOOM = RANK_MIN_ZOOM[1] - 1
WARM_TILES = 64
TILE_PX = 256


class TileError(ValueError):
    """A tile that does not exist: its zoom, or its x or y at that zoom, out of range."""


@dataclass(frozen=True)
class _Lines:
    """The map's lines: each one segment, or the two directions of a two-way road."""

    seg: np.ndarray  # the segment whose direction the line's points run in
    back: np.ndarray  # the other direction's segment, or -1 for a one-way road
    rank: np.ndarray  # road class rank (0: major)
    length: np.ndarray  # miles, for which to keep when a tile holds too many


class NetworkTiles:
    """The network's map tiles, built once and then read by every request.

    Parameters
    ----------
    net
        The network.
    cache_bytes
        The encoded tiles kept (least recently used dropped first).
    """

    def __init__(self, net: Network, *, cache_bytes: int = CACHE_BYTES) -> None:
        self.net = net
        self._cache: LRU[tuple[int, int, int], bytes] = LRU(max_bytes=cache_bytes, nbytes=len)
        self._lock = threading.Lock()

    @cached_property
    def lines(self) -> _Lines:
        """The lines: each two-way road's two directions paired (the k-th segment one way with
        the k-th the other way between the same nodes and of the same length)."""
        net = self.net
        tail, head = net.tail.astype(np.int64), net.head.astype(np.int64)
        length = np.round(net.length_mi * 1e6).astype(np.int64)  # one file value both ways
        # Each segment's group of (lower end, upper end, length), numbered in that order: as
        # numpy.unique's rows would be, by a sort on two keys (three times quicker: 1.5 s on 1.1
        # million segments).
        ends = np.minimum(tail, head) * max(net.n_nodes, 1) + np.maximum(tail, head)
        by = np.lexsort((length, ends))
        new = np.r_[True, (ends[by][1:] != ends[by][:-1]) | (length[by][1:] != length[by][:-1])] \
            if len(by) else np.zeros(0, dtype=bool)
        group = np.empty(len(by), dtype=np.int64)
        group[by] = np.cumsum(new) - 1
        way = (tail > head).astype(np.int64)  # a loop (tail == head) is one-way
        order = np.lexsort((np.arange(len(group)), way, group))
        g, w = group[order], way[order]
        run = np.r_[True, (g[1:] != g[:-1]) | (w[1:] != w[:-1])] if len(g) else np.zeros(0, bool)
        first = np.maximum.accumulate(np.where(run, np.arange(len(g)), 0))
        rank_in_run = np.arange(len(g)) - first
        pair = g * (len(g) + 1) + rank_in_run
        fwd, bwd = order[w == 0], order[w == 1]
        fwd_pair, bwd_pair = pair[w == 0], pair[w == 1]
        sort = np.argsort(fwd_pair)
        at = np.searchsorted(fwd_pair[sort], bwd_pair)
        hit = at < len(fwd)
        hit[hit] = fwd_pair[sort][at[hit]] == bwd_pair[hit]
        back = np.full(net.n_segments, -1, dtype=np.int64)
        back[fwd[sort][at[hit]]] = bwd[hit]
        merged = np.zeros(net.n_segments, dtype=bool)
        merged[bwd[hit]] = True
        seg = np.flatnonzero(~merged)
        return _Lines(seg=seg, back=back[seg], rank=self._ranks()[seg],
                      length=net.length_mi[seg])

    def _ranks(self) -> np.ndarray:
        """Each segment's road class rank."""
        net = self.net
        by_feature = _feature_values(net, "highway")
        last = len(RANK_MIN_ZOOM) - 1
        kph = np.divide(net.length_mi * METRES_PER_MILE / 1000, net.time_h,
                        out=np.zeros(net.n_segments), where=net.time_h > 0)
        rank = np.full(net.n_segments, last, dtype=np.int8)
        for r, floor in reversed(list(enumerate(RANK_MIN_KPH))):
            rank[kph >= floor] = r
        if by_feature is None:
            return rank
        classes = np.array([HIGHWAY_RANK.get(h, last) if isinstance(h, str) else -1
                            for h in by_feature], dtype=np.int8)
        f = net.feature
        own = (f >= 0) & (f < len(classes))
        given = np.full(net.n_segments, -1, dtype=np.int8)
        given[own] = classes[f[own]]
        return np.where(given >= 0, given, rank)

    @cached_property
    def _points(self) -> tuple[np.ndarray, np.ndarray]:
        """Every line's points (``[lon, lat]`` rows, end to end) and where each one's begin."""
        # The lines' segments' points alone (``Network.points_of``): on a region, not a
        # gigabyte of every segment's beside them.
        coords, first, end = self.net.points_of(self.lines.seg)
        seg = self.lines.seg
        begin = np.zeros(len(seg) + 1, dtype=np.int64)
        np.cumsum(end - first, out=begin[1:])
        return coords[index_ranges(first, end), :2], begin

    @cached_property
    def _index(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rank, Morton key of an ``INDEX_ZOOM`` cell, line) for every cell a line's box
        touches, sorted, as three arrays; and so each rank's runs of cells."""
        points, begin = self._points
        n = len(self.lines.seg)
        if n == 0:
            empty = np.zeros(0, dtype=np.int64)
            return empty, empty, empty
        x, y = _tile_xy(points[:, 0], points[:, 1], INDEX_ZOOM)
        x0, x1 = np.minimum.reduceat(x, begin[:-1]), np.maximum.reduceat(x, begin[:-1])
        y0, y1 = np.minimum.reduceat(y, begin[:-1]), np.maximum.reduceat(y, begin[:-1])
        w, h = x1 - x0 + 1, y1 - y0 + 1
        cells = w * h
        line = np.repeat(np.arange(n), cells)
        k = np.arange(int(cells.sum())) - np.repeat(np.cumsum(cells) - cells, cells)
        cx = x0[line] + k % w[line]
        cy = y0[line] + k // w[line]
        rank = self.lines.rank[line].astype(np.int64)
        key = _morton(cx, cy)
        order = np.lexsort((line, key, rank))
        return rank[order], key[order], line[order]

    def warm(self) -> "NetworkTiles":
        """Build the lines, their points, the index and the features' names now, and the
        tiles of the low zooms over the network (``WARM_MAX_ZOOM``, ``WARM_TILES``), so that
        no request pays for them (on a region of 17.7 million features the names, read on the
        first tile, and the first view's tiles made one by one took its first view from 3 s to
        10). Returns the tiles."""
        self._index, self.names  # noqa: B018
        for z, x, y in self.warm_tiles():
            self.tile(z, x, y)
        return self

    def warm_tiles(self) -> list[tuple[int, int, int]]:
        """The tiles ``warm`` makes: each zoom's tiles over the network's extent, from zoom 0
        up to ``WARM_MAX_ZOOM`` while they number at most ``WARM_TILES`` in all."""
        bbox = self.net.bbox
        found: list[tuple[int, int, int]] = []
        if bbox is None:
            return found
        west, south, east, north = bbox
        for z in range(WARM_MAX_ZOOM + 1):
            (x0, x1), (y1, y0) = _tile_xy(np.array([west, east]), np.array([south, north]), z)
            tiles = [(z, int(x), int(y)) for x in range(int(x0), int(x1) + 1)
                     for y in range(int(y0), int(y1) + 1)]
            if len(found) + len(tiles) > WARM_TILES:
                break
            found += tiles
        return found

    def tile(self, z: int, x: int, y: int) -> bytes:
        """One tile, encoded (kept in the cache once made).

        Parameters
        ----------
        z, x, y
            The tile's zoom (0 to ``MAX_ZOOM``) and its column and row at that zoom (0 to
            ``2**z - 1``, from the west and from the north).

        Returns
        -------
        bytes
            JSON: ``z``, ``x``, ``y``, ``truncated`` (whether lines were left out, beyond
            ``MAX_TILE_LINES``), ``classes`` (the traffic class names the codes index) and
            ``lines``, columns of equal length: ``id`` (the line's own number, the same in
            every tile), ``from`` and ``to`` (its first and last nodes' ids), ``traffic`` (its
            class code), ``back`` (the other direction's class code, -1 on a one-way road),
            ``toll`` (1 where either direction is tolled), ``name`` (or null), ``m`` and ``s``
            (its direction's length in metres and time in seconds), ``sb`` (the other
            direction's time, or null) and ``coords``
            (each line's ``lon, lat, lon, lat, ...``).

        Raises
        ------
        TileError
            For a zoom, x or y out of range.
        """
        check_tile(z, x, y)
        with self._lock:
            found = self._cache.get((z, x, y))
        if found is not None:
            return found
        body = self._encode(z, x, y)
        with self._lock:
            self._cache.put((z, x, y), body)
        return body

    def tile_lines(self, z: int, x: int, y: int) -> tuple[np.ndarray, bool]:
        """The lines one tile holds (indices into ``lines``) and whether some were left out.

        Parameters
        ----------
        z, x, y
            As for ``tile``.

        Returns
        -------
        (lines, truncated)
        """
        check_tile(z, x, y)
        line = self._index[2]
        picked = [line[i:j] for i, j in self.runs(z, x, y)]
        found = np.unique(np.concatenate(picked)) if picked else np.zeros(0, dtype=np.int64)
        if z > INDEX_ZOOM and len(found):
            found = found[self._touches(found, z, x, y)]
        truncated = z < MAX_ZOOM and len(found) > MAX_TILE_LINES
        if truncated:
            lines = self.lines
            keep = np.lexsort((-lines.length[found], lines.rank[found]))[:MAX_TILE_LINES]
            found = np.sort(found[keep])
        return found, bool(truncated)

    def runs(self, z: int, x: int, y: int) -> list[tuple[int, int]]:
        """The runs of the index a tile reads: for each road class its zoom shows, the entries
        of the index cells inside the tile (of the one cell holding it, past ``INDEX_ZOOM``),
        found by binary search; what a tile costs is what these hold.

        Parameters
        ----------
        z, x, y
            A tile (already checked).

        Returns
        -------
        list of (start, end)
            Slices of the index's arrays.
        """
        rank, key, _ = self._index
        if z >= INDEX_ZOOM:
            shift = z - INDEX_ZOOM
            lo = hi = int(_morton(np.array([x >> shift]), np.array([y >> shift]))[0])
        else:
            shift = 2 * (INDEX_ZOOM - z)
            lo = int(_morton(np.array([x]), np.array([y]))[0]) << shift
            hi = lo + (1 << shift) - 1
        out = []
        for r, zoom in enumerate(RANK_MIN_ZOOM):
            if zoom > z:
                continue
            a = int(np.searchsorted(rank, r, side="left"))
            b = int(np.searchsorted(rank, r, side="right"))
            out.append((a + int(np.searchsorted(key[a:b], lo, side="left")),
                        a + int(np.searchsorted(key[a:b], hi, side="right"))))
        return out

    def _touches(self, found: np.ndarray, z: int, x: int, y: int) -> np.ndarray:
        """Which of the lines have a box that touches tile ``z/x/y`` (one cell of the index
        holds the lines of several deeper tiles)."""
        points, begin = self._points
        at = index_ranges(begin[found], begin[found + 1])
        px, py = _tile_xy(points[at, 0], points[at, 1], z)
        counts = begin[found + 1] - begin[found]
        starts = np.r_[0, np.cumsum(counts)[:-1]]
        return ((np.minimum.reduceat(px, starts) <= x) & (np.maximum.reduceat(px, starts) >= x)
                & (np.minimum.reduceat(py, starts) <= y) & (np.maximum.reduceat(py, starts) >= y))

    def _encode(self, z: int, x: int, y: int) -> bytes:
        found, truncated = self.tile_lines(z, x, y)
        net, lines = self.net, self.lines
        points, begin = self._points
        seg, back = lines.seg[found], lines.back[found]
        # Half a pixel of the tile, in degrees of longitude at its middle latitude (a pixel
        # spans fewer degrees of latitude than of longitude away from the equator).
        pixel = 360.0 / (TILE_PX << z)
        lat = _tile_lat(y + 0.5, z)
        tolerance = SIMPLIFY_PX * pixel * math.cos(math.radians(lat))
        decimals = max(0, math.ceil(-math.log10(tolerance / 4)))
        coords: list[list[float]] = []
        if len(found):
            at = index_ranges(begin[found], begin[found + 1])
            counts = begin[found + 1] - begin[found]
            geoms = shapely.linestrings(points[at], indices=np.repeat(np.arange(len(found)),
                                                                      counts))
            simple = shapely.simplify(geoms, tolerance, preserve_topology=False)
            xy, which = shapely.get_coordinates(simple, return_index=True)
            flat = np.round(xy, decimals).ravel().tolist()
            ends = np.searchsorted(which, np.arange(len(found) + 1)) * 2
            coords = [flat[a:b] for a, b in zip(ends[:-1].tolist(), ends[1:].tolist())]
        ids = net.node_id_array
        has_back = back >= 0
        back_traffic = np.where(has_back, net.traffic[np.maximum(back, 0)], -1)
        toll = net.toll[seg] | (has_back & net.toll[np.maximum(back, 0)])
        names = self.names
        name = [None] * len(seg)
        if names is not None:
            f = net.feature[seg]
            name = [names[k] if 0 <= k < len(names) and isinstance(names[k], str) and names[k]
                    else None for k in f.tolist()]
        doc = {
            "z": z, "x": x, "y": y, "truncated": truncated, "classes": list(CLASSES),
            "lines": {
                "id": found.tolist(),
                "from": ids[net.tail[seg]].tolist(), "to": ids[net.head[seg]].tolist(),
                "traffic": net.traffic[seg].tolist(), "back": back_traffic.tolist(),
                "toll": toll.astype(np.int8).tolist(), "name": name,
                "m": np.round(net.length_mi[seg] * METRES_PER_MILE, 1).tolist(),
                "s": np.round(net.time_h[seg] * 3600, 1).tolist(),
                "sb": [None if b < 0 else t for b, t in zip(
                    back.tolist(), np.round(net.time_h[np.maximum(back, 0)] * 3600, 1).tolist())],
                "coords": coords,
            },
        }
        return orjson.dumps(doc)

    @cached_property
    def names(self) -> list[Any] | None:
        """Each source feature's ``name`` (read once; see ``_feature_values``)."""
        return _feature_values(self.net, "name")


def check_tile(z: int, x: int, y: int) -> None:
    """Raise ``TileError`` unless ``z/x/y`` is a tile: ``0 <= z <= MAX_ZOOM`` and x and y in
    ``[0, 2**z)``."""
    if not 0 <= z <= MAX_ZOOM:
        raise TileError(f"tile zoom {z} is out of range: 0 to {MAX_ZOOM} (a tile of zoom "
                        f"{MAX_ZOOM} holds every line of its area)")
    side = 1 << z
    for name, v in (("x", x), ("y", y)):
        if not 0 <= v < side:
            raise TileError(f"tile {name} {v} is out of range at zoom {z}: 0 to {side - 1}")


def _feature_values(net: Network, key: str) -> list[Any] | None:
    """One pass-through property of every source feature (None for a network whose features
    have none); a mapped network's column is read whole."""
    props = net.properties
    if not len(props):
        return None
    column = getattr(props, "column", None)  # the network's columns, read one key whole
    if column is not None:
        return column(key)
    values = [p.get(key) for p in props]
    return values if any(v is not None for v in values) else None


def _tile_xy(lon: np.ndarray, lat: np.ndarray, z: int) -> tuple[np.ndarray, np.ndarray]:
    """The column and row of the zoom-``z`` tile each position lies in."""
    side = 1 << z
    lat = np.radians(np.clip(lat, -MAX_LAT, MAX_LAT))
    fx = (np.asarray(lon) + 180.0) / 360.0
    fy = (1.0 - np.arcsinh(np.tan(lat)) / math.pi) / 2.0
    return (np.clip((fx * side).astype(np.int64), 0, side - 1),
            np.clip((fy * side).astype(np.int64), 0, side - 1))


def _tile_lat(row: float, z: int) -> float:
    """The latitude of a (fractional) tile row, in degrees."""
    return math.degrees(math.atan(math.sinh(math.pi * (1 - 2 * row / (1 << z)))))


def _spread(v: np.ndarray) -> np.ndarray:
    """The bits of ``v`` (< 2**16) moved to the even places (0, 2, 4, ...)."""
    v = v.astype(np.int64) & 0xFFFF
    v = (v | (v << 8)) & 0x00FF00FF
    v = (v | (v << 4)) & 0x0F0F0F0F
    v = (v | (v << 2)) & 0x33333333
    return (v | (v << 1)) & 0x55555555


def _morton(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The Z-order key of cells: the tile of zoom ``z`` holding a cell of ``INDEX_ZOOM`` is its
    key's leading ``2 z`` bits, so a tile's cells are one run of keys."""
    return (_spread(y) << 1) | _spread(x)
