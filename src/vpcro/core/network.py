"""The road network: immutable numpy arrays in CSR order, built once from plain arrays.

Reading and writing network files is ``vpcro.formats.geojson``'s job; everything here works on
arrays already in memory.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any, Hashable, Mapping, Sequence

import numpy as np

from .._checks import LATITUDE_DEG, LONGITUDE_DEG, SEGMENT_LENGTH_M, TOLL_USD, shown
from .._errors import UnknownNodeError, VpcroError
from .._geo import geod, unit_vector, unit_vectors
from .._io import paused_gc
from .traffic import CLASSES, METRES_PER_MILE, SPEED_MPH

_INTEGER = re.compile(r"-?[0-9]+")  # how a string spells an integer node id (ASCII digits only)

#: The longest node id text, in characters: far beyond any real id, and what the service's
#: schema allows, so that a 5,000-digit id is an unknown node at once, never a 5,000-digit
#: conversion.
MAX_NODE_ID_CHARS = 200
#: The range of an integer node id, and of every integer a network file may hold: the signed
#: 64-bit integers (OpenStreetMap's ids are such), which every JSON writer and reader can carry.
INT64_MIN, INT64_MAX = -(2 ** 63), 2 ** 63 - 1
#: ``_checks.SEGMENT_LENGTH_M`` in miles, the unit of ``Network.length_mi``: a length in metres
#: is inside it exactly when its conversion (``metres / METRES_PER_MILE``) is inside this.
SEGMENT_LENGTH_MI = SEGMENT_LENGTH_M.divided(METRES_PER_MILE, "length_mi", "mi")
#: Kilometres in a mile, for the lengths a person reads in km.
KM_PER_MILE = METRES_PER_MILE / 1000
#: How a length of road counts a two-way road, in every line that states one.
ROAD_COUNTED = "a two-way road counted once"


def node_id_problem(node_id: Any) -> str | None:
    """Why a value cannot be a node id of a network, or None when it can.

    Parameters
    ----------
    node_id
        The value.

    Returns
    -------
    str or None
        What is wrong, for a message: a node id is a string of 1 to ``MAX_NODE_ID_CHARS``
        characters, or an integer (not a boolean) from ``INT64_MIN`` to ``INT64_MAX``.
    """
    if isinstance(node_id, bool) or not isinstance(node_id, (str, int)):
        return f"must be a string or an integer, got {shown(node_id)}"
    if isinstance(node_id, int) and not INT64_MIN <= node_id <= INT64_MAX:
        return f"must be a 64-bit integer, got {shown(node_id)}"
    if isinstance(node_id, str) and not 1 <= len(node_id) <= MAX_NODE_ID_CHARS:
        return (f"must be a string of 1 to {MAX_NODE_ID_CHARS} characters, got "
                f"{shown(node_id)}")
    return None


def _points(coords: Any) -> np.ndarray | None:
    """A feature's positions as an ``(n, 2)`` or ``(n, 3)`` array (``[lon, lat]`` where their
    lengths differ), or None for a feature without them."""
    if not coords:
        return None
    try:
        return np.asarray(coords, dtype=float)
    except ValueError:  # positions of two and three numbers mixed
        return np.asarray([p[:2] for p in coords], dtype=float)


def _point_json(point: Any) -> str:
    """A position as JSON text: repr is the shortest text that reads back as the same float
    (every coordinate is finite)."""
    return "[" + ",".join(map(repr, point)) + "]"


def _points_json(points: np.ndarray) -> str:
    """Positions (one a row) as a JSON array: ``_point_json``'s text, written by orjson where
    it is installed (the service's dependency; 60 times quicker than repr point by point: 3 ms
    for a route of 15,000 points)."""
    try:
        import orjson
    except ImportError:
        return "[" + ",".join(map(_point_json, points.tolist())) + "]"
    return orjson.dumps(np.ascontiguousarray(points, dtype=np.float64),
                        option=orjson.OPT_SERIALIZE_NUMPY).decode("ascii")


def index_ranges(starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """The indices ``starts[0]:ends[0]``, then ``starts[1]:ends[1]``, ..., in one array (the
    segments leaving some nodes, from ``indptr``; the points of some segments)."""
    count = np.asarray(ends) - np.asarray(starts)
    return np.repeat(ends - np.cumsum(count), count) + np.arange(int(count.sum()))


#: The most points a network's segments may have for their JSON text to be written once for
#: every route (``Network.path_coordinates_json``): 18 MB of text on Porto all-roads' 0.6
#: million. Beyond it (a region of millions of segments: gigabytes of text, and several times
#: that in the strings it is joined from) a route's points are written when it is asked for.
MAX_TEXT_POINTS = 20_000_000

#: The most segments a network may have for a route's points to be read from every segment's,
#: made once (``Network.points_of``): 1 GB and 3 GB of temporaries on a region of 12.5 million
#: segments, tens of MB and a fraction of a second on a metropolitan network.
MAX_WHOLE_POINTS_SEGMENTS = 2_000_000
#: The network's per-segment arrays (one entry per directed segment, in CSR order) that a saved
#: network carries as they are: a new per-segment property is saved and read back by naming it
#: here. ``traffic`` and ``time_h`` depend on the traffic period and are saved per period.
SEGMENT_ARRAYS = ("tail", "head", "length_mi", "feature", "reversed", "toll", "toll_usd")
#: The per-segment arrays that depend on the traffic period the network was loaded with.
PERIOD_ARRAYS = ("traffic", "time_h")
#: What a mapped network's files hold, checked (by identity) before it is pickled as their path.
_MAPPED_FIELDS = ("node_ids", "lon", "lat", "indptr", *SEGMENT_ARRAYS, *PERIOD_ARRAYS,
                  "metadata", "source", "_csr32")


class NodeIds(Sequence):
    """Integer node ids held as one int64 array (a saved network's, mapped), read one at a
    time as Python ints: a network of millions of nodes keeps no object per node."""

    __slots__ = ("array",)

    def __init__(self, array: np.ndarray) -> None:
        self.array = array

    def __len__(self) -> int:
        return len(self.array)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return tuple(self.array[i].tolist())
        return int(self.array[i])

    def __iter__(self):
        return iter(self.array.tolist())

    def __eq__(self, other: object) -> bool:
        return isinstance(other, (tuple, NodeIds)) and tuple(self) == tuple(other)

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"NodeIds({len(self)} ids)"


class BufferGeometries(Sequence):
    """Features' coordinates read from one buffer of positions and each feature's offsets, as
    ``Network.geometries`` holds them (a feature's list of positions; None for a feature
    without any): a list is made only when one is asked for."""

    __slots__ = ("positions", "offsets")

    def __init__(self, positions: np.ndarray, offsets: np.ndarray) -> None:
        self.positions, self.offsets = positions, offsets

    def __len__(self) -> int:
        return len(self.offsets) - 1

    def __getitem__(self, i):
        a, b = int(self.offsets[i]), int(self.offsets[i + 1])
        if a == b:
            return None
        block = self.positions[a:b].tolist()
        if self.positions.shape[1] == 2:
            return block
        return [p[:2] if p[2] != p[2] else p for p in block]  # NaN: no altitude


_ABSENT = object()  # a feature without the key


class ColumnProperties(Sequence):
    """Features' pass-through properties held key by key, as ``Network.properties`` holds them
    (a feature's dict, made when one is asked for): strings as indices into one table of the
    distinct ones (a street's name, its ``ref``), numbers and flags as arrays, anything else
    (lists, objects; rare) as the values themselves, so that a network read from GeoJSON keeps
    no dict per feature.

    Parameters
    ----------
    rows
        Each feature's properties.
    """

    __slots__ = ("count", "columns", "texts")

    def __init__(self, rows: Sequence[Mapping[str, Any]]) -> None:
        n = self.count = len(rows)
        values: dict[str, list] = {}
        for i, row in enumerate(rows):
            for key, value in row.items():
                col = values.get(key)
                if col is None:
                    col = values[key] = [_ABSENT] * n
                col[i] = value
        texts: dict[str, int] = {}
        self.columns: list[tuple[str, str, Any, np.ndarray | None]] = []
        for key, col in values.items():
            present = np.array([v is not _ABSENT for v in col], dtype=bool)
            kinds = {type(v) for v in col if v is not _ABSENT}
            if kinds == {str}:
                held = _frozen(np.array([texts.setdefault(v, len(texts)) if v is not _ABSENT
                                         else -1 for v in col], dtype=np.int32))
                self.columns.append((key, "str", held, None))
                continue
            kind, dtype, blank = {frozenset({bool}): ("bool", bool, False),
                                  frozenset({float}): ("float", np.float64, 0.0),
                                  frozenset({int}): ("int", np.int64, 0)}.get(
                frozenset(kinds), ("object", None, None))
            if kind == "object":
                self.columns.append((key, kind, tuple(col), None))
            else:
                held = _frozen(np.array([blank if v is _ABSENT else v for v in col],
                                        dtype=dtype))
                self.columns.append((key, kind, held, _frozen(present)))
        self.texts = tuple(texts)

    def __len__(self) -> int:
        return self.count

    def __getitem__(self, i):
        if isinstance(i, slice):
            return tuple(self[k] for k in range(*i.indices(self.count)))
        if not -self.count <= i < self.count:
            raise IndexError("feature index out of range")
        out: dict[str, Any] = {}
        for key, kind, held, present in self.columns:
            if kind == "str":
                k = int(held[i])
                if k >= 0:
                    out[key] = self.texts[k]
            elif kind == "object":
                if held[i] is not _ABSENT:
                    out[key] = held[i]
            elif present[i]:
                out[key] = held[i].item()
        return out

    def column(self, key: str) -> list[Any] | None:
        """Every feature's value of ``key`` (None where a feature has none), or None when no
        feature has it: one key read whole, without a dict per feature."""
        for name, kind, held, present in self.columns:
            if name != key:
                continue
            if kind == "str":
                texts = self.texts
                return [texts[k] if k >= 0 else None for k in held.tolist()]
            if kind == "object":
                return [None if v is _ABSENT else v for v in held]
            return [v if ok else None for v, ok in zip(held.tolist(), present.tolist())]
        return None

    def __repr__(self) -> str:
        return f"ColumnProperties({self.count} features, {len(self.columns)} keys)"


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr = np.ascontiguousarray(arr)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Network:
    """A directed road network, built once (by ``build_network``) and read by everything.

    Attributes
    ----------
    node_ids
        The node ids, by node index: a tuple, or, where every id is an integer, a ``NodeIds``
        (one int64 array, read an id at a time).
    lon, lat
        Node coordinates in WGS84 degrees.
    indptr
        CSR offsets: the segments leaving node index ``u`` are ``indptr[u]:indptr[u + 1]``.
    tail, head
        Each segment's end node indices (``head`` is CSR's column indices).
    length_mi, time_h, traffic
        Each segment's length, travel time and traffic class code (``traffic.CLASSES``).
    feature, reversed
        The source feature of each segment (or -1), and whether the segment is the reverse
        direction of a two-way feature.
    toll, toll_usd
        Whether each segment is tolled, and its own toll in US dollars where the network gives
        one (NaN where the toll is the prices' rate per mile, and on untolled segments):
        ``costs.segment_toll_usd`` prices them.
    geometries, properties, metadata, source
        The source features' coordinates and pass-through properties (sequences by feature;
        a network read from a file reads its coordinates, and a mapped one its properties, from
        arrays when one is asked for), the network's provenance and the file it was read
        from.
    has_parallel
        True when two segments join the same ordered pair of nodes.
    csr_indices, csr_indptr
        ``head`` and ``indptr`` as int32, the index type ``scipy.sparse.csgraph`` works in.

    Every array is read-only.
    """

    node_ids: tuple[Hashable, ...]
    lon: np.ndarray
    lat: np.ndarray
    indptr: np.ndarray
    tail: np.ndarray
    head: np.ndarray
    length_mi: np.ndarray
    traffic: np.ndarray
    time_h: np.ndarray
    feature: np.ndarray
    reversed: np.ndarray
    toll: np.ndarray = field(default=None)  # type: ignore[assignment]  (build_network sets it)
    toll_usd: np.ndarray = field(default=None)  # type: ignore[assignment]
    geometries: tuple[Any, ...] = ()
    properties: tuple[Mapping[str, Any], ...] = ()
    metadata: Mapping[str, Any] = field(default_factory=dict)
    source: str = ""
    _index: dict = field(default_factory=dict, repr=False)
    has_parallel: bool = False
    # Made once by build_network: every search builds its scipy matrices on these.
    _csr32: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    # A saved network's: every source feature's positions end to end (one row a position) and
    # where each feature's begin (one more entry than features), from which segments' points
    # are read without a Python list per feature.
    _geometry_buffer: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    # For int64 ids held in node_id_array (a NodeIds): the node indices in ascending id order,
    # looked up by binary search instead of a dict of every id.
    _id_order: np.ndarray | None = field(default=None, repr=False)
    # A mapped network's: ``(loader, args)`` that map the same files again in another process,
    # so that pickling it sends its folder's path, not its arrays (``__reduce_ex__``).
    _mapped: tuple[Any, tuple, tuple] | None = field(default=None, repr=False)

    def __reduce_ex__(self, protocol):
        """Pickle a mapped network as the path of its folder (``loader(*args, search)``), so that
        a worker process maps the same files (one copy in the page cache for every process)
        instead of unpickling a copy of its arrays; any other network as its arrays."""
        if self._mapped is None:
            return object.__reduce_ex__(self, protocol)
        if not self.is_mapped:
            # Made from a mapped network with other arrays or metadata (by
            # ``dataclasses.replace``): the files no longer say what it holds.
            return replace(self, _mapped=None).__reduce_ex__(protocol)
        loader, args, _ = self._mapped
        search = isinstance(self.properties, tuple) and not self.properties \
            and self._geometry_buffer is None
        return loader, (*args, search)

    def _held(self) -> tuple[int, ...]:
        """The identities of what a mapped network's files hold: its arrays, ids, metadata."""
        return tuple(id(getattr(self, name)) for name in _MAPPED_FIELDS)

    def mapped_as(self, loader: Any, args: tuple) -> Network:
        """The same network, pickled as ``loader(*args, search)`` (``search``: whether it is
        ``for_search``'s) for as long as its arrays and metadata are these: what a reader of
        mapped files (``formats.binary``) marks its networks with."""
        return replace(self, _mapped=(loader, args, self._held()))

    @property
    def is_mapped(self) -> bool:
        """Whether the network's arrays are mapped from a folder's files (and it pickles as
        the folder's path)."""
        return self._mapped is not None and self._mapped[2] == self._held()

    def in_memory(self) -> Network:
        """The same network, pickled as its arrays even where it is mapped: for a process on
        another machine, which cannot map this machine's files."""
        return replace(self, _mapped=None) if self.is_mapped else self

    def __repr__(self) -> str:
        source = f", source={self.label!r}" if self.source else ""
        return f"Network({self.n_nodes} nodes, {self.n_segments} segments{source})"

    def for_search(self) -> Network:
        """The same network without its features' coordinates and properties, which only
        routes shown to a user need: what worker processes that search and price are sent
        (Porto's all-roads network is then 9 MB to send instead of 38, and 0.05 s to unpack
        instead of 4.5)."""
        return replace(self, geometries=(), properties=(), _geometry_buffer=None)

    def warm(self) -> Network:
        """Build now what answering routes reads (every segment's coordinates, as numbers and,
        up to ``MAX_TEXT_POINTS``, as JSON text, unless routes read their own segments' points
        beyond ``MAX_WHOLE_POINTS_SEGMENTS``, the index of nearest nodes, the ids as an
        array, the segments by their ends), so that no request pays for it: a server's,
        before it serves (on Porto all-roads about 2 s, and a million
        temporary objects that would otherwise be made during a request). Returns the
        network."""
        with paused_gc():  # what it makes all lives on: the collector would rescan the network
            if not self._points_per_route:  # a region's routes read their own points
                coords, _ = self._coordinates
                if len(coords) <= MAX_TEXT_POINTS:
                    self._segment_texts  # noqa: B018
            self._spatial_index  # noqa: B018
            self.node_id_array, self.pair_order, self.pair_shared  # noqa: B018
        return self

    @cached_property
    def node_id_array(self) -> np.ndarray:
        """``node_ids`` as an array (int64 when every id is an integer that fits, else
        objects), for reading many ids at once: ``node_id_array[indices].tolist()``."""
        ids = self.node_ids
        if isinstance(ids, NodeIds):
            return ids.array
        try:
            arr = np.array(ids, dtype=np.int64) if all(type(i) is int for i in ids) else None
        except OverflowError:
            arr = None
        if arr is None:
            arr = np.empty(len(ids), dtype=object)
            arr[:] = ids
        arr.setflags(write=False)
        return arr

    @cached_property
    def node_id_texts(self) -> np.ndarray:
        """``node_ids`` as text (an array of ``str``), for writing many ids at once:
        ``" ".join(node_id_texts[indices].tolist())``, a tenth of the time of formatting each."""
        arr = np.empty(len(self.node_ids), dtype=object)
        arr[:] = [str(i) for i in self.node_ids]
        arr.setflags(write=False)
        return arr

    @cached_property
    def has_tolls(self) -> bool:
        """Whether any segment is tolled."""
        return bool(self.toll.any())

    @cached_property
    def has_own_tolls(self) -> bool:
        """Whether a tolled segment has a toll of its own above zero (``toll_usd``), which
        costs something at any toll rate: read once, not per query (a pass over the segments:
        milliseconds at region scale)."""
        return self.has_tolls and bool((self.toll_usd[self.toll] > 0).any())

    @property
    def toll_rate(self) -> tuple[float, str] | None:
        """The network's own toll rate for a driver's routes, ``(usd_per_mi, source)``, from
        its ``metadata["toll_rate"]`` (checked when the file is read), or None."""
        rate = self.metadata.get("toll_rate")
        if not isinstance(rate, Mapping):
            return None
        return float(rate["usd_per_mi"]), str(rate.get("source", ""))

    @property
    def n_nodes(self) -> int:
        """The number of nodes."""
        return len(self.node_ids)

    @property
    def n_segments(self) -> int:
        """The number of directed segments."""
        return len(self.head)

    @property
    def csr_indices(self) -> np.ndarray:
        """Each segment's head node index as int32, in CSR order (scipy's ``indices``)."""
        return self._csr32[0]

    @property
    def csr_indptr(self) -> np.ndarray:
        """The CSR offsets as int32 (scipy's ``indptr``)."""
        return self._csr32[1]

    @property
    def label(self) -> str:
        """The network's file name (not its folder), to name it in a one-line message."""
        return Path(self.source).name if self.source else "the network"

    def node_index(self, node_id: Any) -> int:
        """The index of a node.

        Parameters
        ----------
        node_id
            A node id; a string that spells an integer id also matches it.

        Returns
        -------
        int

        Raises
        ------
        UnknownNodeError
            When the network has no such node (also for a value that cannot be an id at all:
            too long, or not hashable).
        """
        try:
            idx = self._lookup(node_id)
        except TypeError:  # unhashable: a list or a mapping is no node's id
            idx = None
        if idx is None and isinstance(node_id, str):
            stripped = node_id.strip()
            # Bounded before the conversion, whose work grows with the square of the digits.
            if len(stripped) <= MAX_NODE_ID_CHARS and _INTEGER.fullmatch(stripped):
                idx = self._lookup(int(stripped))
        if idx is None:
            where = f" in {self.source}" if self.source else ""
            raise UnknownNodeError(f"unknown node {shown(node_id)}{where}")
        return idx

    def _lookup(self, node_id: Any) -> int | None:
        """The index of the node whose id is exactly ``node_id`` (type included), or None."""
        if self._id_order is None:
            return self._index.get(id_key(node_id))
        if type(node_id) is not int or not INT64_MIN <= node_id <= INT64_MAX:
            return None
        ids = self.node_id_array
        at = int(np.searchsorted(ids, node_id, sorter=self._id_order))
        if at < len(ids) and int(ids[self._id_order[at]]) == node_id:
            return int(self._id_order[at])
        return None

    def nearest_node(self, lon: float, lat: float) -> tuple[int, float]:
        """The node nearest to a position.

        Parameters
        ----------
        lon, lat
            WGS84 degrees.

        Returns
        -------
        index : int
            The node's index.
        metres : float
            Its geodesic distance from the position.

        Raises
        ------
        VpcroError
            When the network has no nodes.
        """
        if not self.n_nodes:
            raise VpcroError("the network has no nodes")
        # Nearest on the sphere (chord length orders points as arc length does); the ellipsoid
        # gives the reported distance.
        _, idx = self._spatial_index.query(unit_vector(lon, lat))
        idx = int(idx)
        _, _, metres = geod().inv(lon, lat, float(self.lon[idx]), float(self.lat[idx]))
        return idx, float(metres)

    @cached_property
    def _spatial_index(self):
        from scipy.spatial import cKDTree

        return cKDTree(unit_vectors(self.lon, self.lat))

    def segments_from(self, u: int) -> range:
        """The segments leaving a node.

        Parameters
        ----------
        u
            A node index.

        Returns
        -------
        range
            Segment indices.
        """
        return range(int(self.indptr[u]), int(self.indptr[u + 1]))

    def segment_coordinates(self) -> tuple[np.ndarray, np.ndarray]:
        """Every segment's points in driving order, end to end, and where each one's begin.

        Returns
        -------
        (coords, start) : numpy.ndarray
            ``coords[start[s]:start[s + 1]]`` are segment ``s``'s points (``[lon, lat]`` rows,
            ``[lon, lat, altitude]`` as ``segment_geometry``'s), read-only.
        """
        return self._coordinates

    def segment_geometry(self, s: int) -> list[list[float]]:
        """A segment's coordinates in driving order (a straight line when none were given).

        Parameters
        ----------
        s
            A segment index.

        Returns
        -------
        list
            ``[lon, lat]`` points (``[lon, lat, altitude]`` where every position of the
            network's file has one), the caller's.
        """
        coords, first, end = self.points_of(np.array([s], dtype=np.int64))
        return coords[int(first[0]):int(end[0])].tolist()

    def points_of(self, segments: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Some segments' points (``segment_geometry``'s), read without every segment's.

        Parameters
        ----------
        segments
            Segment indices.

        Returns
        -------
        (coords, first, end) : numpy.ndarray
            ``coords[first[k]:end[k]]`` are ``segments[k]``'s points: every segment's points
            (``segment_coordinates``, made once), unless the network has more than
            ``MAX_WHOLE_POINTS_SEGMENTS`` segments and they are not made yet (``warm``); then
            only these segments' points, read off the buffer of its features' positions.
        """
        segs = np.asarray(segments, dtype=np.int64)
        if not self._points_per_route:
            coords, start = self._coordinates
            return coords, start[segs], start[segs + 1]
        coords, start = self._buffer_points(segs)
        return coords, start[:-1], start[1:]

    @cached_property
    def pair_order(self) -> tuple[np.ndarray, np.ndarray]:
        """Each segment's key ``tail * n_nodes + head``, ascending, and the segments in that
        order (parallel segments in index order): for finding the segments between nodes."""
        key = self.tail * self.n_nodes + self.head
        order = np.argsort(key, kind="stable")
        return _frozen(key[order]), _frozen(order)

    @cached_property
    def pair_shared(self) -> np.ndarray:
        """For each place in ``pair_order``, whether its segment has a parallel one."""
        keys, _ = self.pair_order
        same = keys[1:] == keys[:-1]
        shared = np.zeros(len(keys), dtype=bool)
        shared[1:] |= same
        shared[:-1] |= same
        return _frozen(shared)

    @cached_property
    def parallel_groups(self) -> tuple[np.ndarray, np.ndarray]:
        """The segments that share their tail and head with another, and their groups.

        Returns
        -------
        (segments, group) : numpy.ndarray
            The segments, ascending within each group, and each one's group number (groups in
            (tail, head) order); both empty without parallel segments.
        """
        if not self.has_parallel:
            empty = np.zeros(0, dtype=np.int64)
            return empty, empty
        k, order = self.pair_order
        start = np.r_[True, k[1:] != k[:-1]]
        size = np.diff(np.r_[np.flatnonzero(start), len(k)])
        group = np.repeat(np.arange(len(size)), size)
        shared = size[group] > 1
        segs, group = order[shared], group[shared]
        return _frozen(segs), _frozen(np.unique(group, return_inverse=True)[1])

    def path_geometry(self, segments: np.ndarray) -> list[list[float]]:
        """The coordinates of consecutive segments in driving order, each joint once.

        Parameters
        ----------
        segments
            Segment indices in driving order (not empty).

        Returns
        -------
        list
            ``[lon, lat]`` points, as ``segment_geometry``'s; ``path_coordinates`` as lists.
        """
        return self.path_coordinates(segments).tolist()

    def path_coordinates(self, segments: np.ndarray) -> np.ndarray:
        """``path_geometry`` as an array, one row a point."""
        coords, first, end = self.points_of(segments)
        first = first.copy()
        first[1:] += 1  # each later segment's first point is the previous one's last
        return coords[index_ranges(first, end)]

    def path_coordinates_json(self, segments: np.ndarray) -> str:
        """``path_geometry`` as JSON text (a GeoJSON LineString's ``coordinates``), joined from
        each segment's points written once: the service embeds it in its answer instead of
        writing a route's thousand floats on every request (a quarter of a request's time)."""
        segs = np.asarray(segments, dtype=np.int64)
        if self._points_per_route:
            return _points_json(self.path_coordinates(segs))
        coords, start = self._coordinates
        if len(coords) > MAX_TEXT_POINTS:
            return _points_json(self.path_coordinates(segs))
        text, first, end = self._segment_texts
        joined = text[index_ranges(first[segs], end[segs])].tobytes().decode("ascii")
        return "[" + _point_json(coords[start[segs[0]]].tolist()) + joined + "]"

    @cached_property
    def _segment_texts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # Each segment's points after its first as JSON, each after a comma (18 MB on Porto
        # all roads' 125,137 segments), in one buffer of bytes, and where each segment's begin
        # and end; a route's first point is written when asked for. One buffer, not a string
        # per segment: a forked worker reads it without writing to the pages it shares with
        # its parent (a string's reference count is written each time it is used).
        coords, start = self._coordinates
        points = ([f",[{x!r},{y!r}]" for x, y in coords.tolist()] if coords.shape[1] == 2
                  else ["," + _point_json(p) for p in coords.tolist()])
        at = np.zeros(len(points) + 1, dtype=np.int64)
        at[1:] = np.cumsum([len(p) for p in points])
        text = np.frombuffer("".join(points).encode("ascii"), dtype=np.uint8)
        return _frozen(text), _frozen(at[start[:-1] + 1]), _frozen(at[start[1:]])

    @cached_property
    def _coordinates(self) -> tuple[np.ndarray, np.ndarray]:
        # Made once: routes are drawn from these on every request of the service. Every
        # segment's points in driving order, end to end, and where each one's begin. A
        # position keeps its altitude only where every segment's positions have one (a segment
        # without its own geometry runs between its nodes, which have none).
        if self._geometry_buffer is not None:
            return self._buffer_points()
        arrays = [_points(c) for c in self.geometries]
        own = [arrays[f] if 0 <= f < len(arrays) else None for f in self.feature.tolist()]
        width = 3 if own and all(a is not None and a.shape[1] == 3 for a in own) else 2
        lines = []
        for s, a in enumerate(own):
            if a is None:
                u, v = int(self.tail[s]), int(self.head[s])
                a = np.array([[self.lon[u], self.lat[u]], [self.lon[v], self.lat[v]]])
            lines.append(a[::-1] if self.reversed[s] else a)
        start = np.zeros(self.n_segments + 1, dtype=np.int64)
        start[1:] = np.cumsum([len(a) for a in lines])
        coords = (np.concatenate([a[:, :width] for a in lines]) if lines
                  else np.zeros((0, width)))
        return _frozen(coords), _frozen(start)

    @property
    def _points_per_route(self) -> bool:
        """Whether a route's points are read off the position buffer for its segments alone
        (``points_of``), not from every segment's made once."""
        return (self.n_segments > MAX_WHOLE_POINTS_SEGMENTS and self._geometry_buffer is not None
                and "_coordinates" not in self.__dict__)

    def _buffer_points(self, segs: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The points of ``segs`` (every segment by default: ``_coordinates``) read off
        ``_geometry_buffer`` with whole-array operations, end to end, and where each one's
        begin (one more entry than segments)."""
        positions, offsets = self._geometry_buffer
        if segs is None:
            feat, rev, tail, head = self.feature, self.reversed, self.tail, self.head
        else:
            feat, rev, tail, head = (a[segs] for a in (self.feature, self.reversed, self.tail,
                                                        self.head))
        n = len(feat)
        own = (feat >= 0) & (feat < len(offsets) - 1)
        f = np.where(own, feat, 0)
        first = np.where(own, offsets[f], 0)
        count = np.where(own, offsets[f + 1] - first, 2)
        own &= count > 0
        count = np.where(own, count, 2)
        start = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(count, out=start[1:])
        seg = np.repeat(np.arange(n), count)
        k = np.arange(int(start[-1])) - start[seg]  # each point's place in its segment
        k = np.where(rev[seg], count[seg] - 1 - k, k)
        mine = own[seg]
        at = first[seg[mine]] + k[mine]
        width = self._buffer_width
        coords = np.empty((int(start[-1]), width))
        coords[mine] = positions[at, :width]
        # A segment without its own positions runs straight between its nodes (reversed, as
        # the features' lists are, when it is the reverse direction).
        other = seg[~mine]
        ends = np.where(k[~mine] == 0, tail[other], head[other])
        coords[~mine, 0] = self.lon[ends]
        coords[~mine, 1] = self.lat[ends]
        return _frozen(coords), _frozen(start)

    @cached_property
    def _buffer_width(self) -> int:
        """2, or 3 where every segment has positions of its own and each has an altitude: a
        position keeps its altitude only then (``_coordinates``)."""
        positions, offsets = self._geometry_buffer
        if positions.shape[1] != 3:
            return 2
        feat = self.feature
        if not ((feat >= 0) & (feat < len(offsets) - 1)).all():
            return 2
        if (offsets[feat + 1] == offsets[feat]).any():
            return 2
        used = np.zeros(len(offsets) - 1, dtype=bool)
        used[feat] = True
        return 2 if np.isnan(positions[np.repeat(used, np.diff(offsets)), 2]).any() else 3

    def segment_properties(self, s: int) -> Mapping[str, Any]:
        """The pass-through properties of a segment's source feature.

        Parameters
        ----------
        s
            A segment index.

        Returns
        -------
        Mapping
            The properties (empty when the segment has no source feature).
        """
        f = int(self.feature[s])
        return self.properties[f] if 0 <= f < len(self.properties) else {}

    def road_length_mi(self) -> float:
        """The length of road, in miles, a two-way road counted once.

        A two-way road is two segments, one each way between the same nodes and of the same
        length; the segments of one pair of nodes are matched that way as far as they go, and
        what is left (one-way roads) counts whole. This is what ``vpcro network import-osm``
        reports as the km of road; the segments' own total counts each direction.

        Returns
        -------
        float
        """
        if not self.n_segments:
            return 0.0
        tail, head = self.tail.astype(np.int64), self.head.astype(np.int64)
        # The two directions of one road have one length (one file value): match it to the
        # micromile, so that the conversion's last bits do not part them.
        length = np.round(self.length_mi * 1e6).astype(np.int64)
        key = np.column_stack([np.minimum(tail, head), np.maximum(tail, head), length])
        _, group = np.unique(key, axis=0, return_inverse=True)
        group = group.ravel()
        forward = tail <= head
        ways = np.maximum(np.bincount(group[forward], minlength=group.max() + 1),
                          np.bincount(group[~forward], minlength=group.max() + 1))
        per_group = np.zeros(len(ways))
        per_group[group] = self.length_mi
        return float((per_group * ways).sum())

    @property
    def bbox(self) -> list[float] | None:
        """The nodes' extent: W, S, E, N in degrees (None without nodes)."""
        if not self.n_nodes:
            return None
        return [float(self.lon.min()), float(self.lat.min()), float(self.lon.max()),
                float(self.lat.max())]

    def summary(self) -> dict[str, Any]:
        """Counts, extent and traffic shares, for ``vpcro network info``.

        Returns
        -------
        dict
            ``nodes``, ``segments``; ``road_km`` (the length of road, a two-way road counted
            once, as ``vpcro network import-osm`` reports it) and ``segments_km`` and
            ``road_mi`` (the length of the directed segments, in km and in miles: each
            direction of a two-way road counted); ``bbox`` (W, S, E, N, or None),
            ``traffic_share_by_distance`` (by class name), and ``tolled_segments`` and
            ``tolled_mi``.
        """
        shares = {}
        total = float(self.length_mi.sum()) or 1.0
        for code, name in enumerate(CLASSES):
            shares[name] = float(self.length_mi[self.traffic == code].sum()) / total
        return {
            "nodes": self.n_nodes,
            "segments": self.n_segments,
            "road_km": self.road_length_mi() * KM_PER_MILE,
            "segments_km": float(self.length_mi.sum()) * KM_PER_MILE,
            "road_mi": float(self.length_mi.sum()),
            "bbox": self.bbox,
            "traffic_share_by_distance": shares,
            "tolled_segments": int(self.toll.sum()),
            "tolled_mi": float(self.length_mi[self.toll].sum()),
        }


def id_key(node_id: Any) -> tuple[str, Any]:
    """The key a node id is looked up by.

    Parameters
    ----------
    node_id
        A node id.

    Returns
    -------
    tuple
        ``(type name, id)``: 1 and "1" stay apart as in the file, and True never passes for 1.
    """
    return (type(node_id).__name__, node_id)


def _numbers(values: Sequence[Any], name: str, dtype: type) -> np.ndarray:
    """``values`` as a one-dimensional array of ``dtype``; refused unless they are numbers
    (integers where ``dtype`` is, so that no index or code is silently truncated)."""
    try:
        arr = np.asarray(values)
    except (ValueError, TypeError):  # ragged: lists of different lengths inside
        arr = np.empty((0, 0))
    kinds = "iu" if np.issubdtype(dtype, np.integer) else "fiu"
    if arr.ndim != 1 or (arr.size and arr.dtype.kind not in kinds):
        raise VpcroError(f"{name} must be a list of "
                         f"{'integers' if kinds == 'iu' else 'numbers'}")
    return arr.astype(dtype, copy=False)


def build_network(node_ids: Sequence[Hashable], lon: Sequence[float], lat: Sequence[float], *,
                  tail: Sequence[int], head: Sequence[int], length_mi: Sequence[float],
                  traffic: Sequence[int], feature: Sequence[int] | None = None,
                  reversed_: Sequence[bool] | None = None, toll: Sequence[bool] | None = None,
                  toll_usd: Sequence[float] | None = None, geometries: Sequence[Any] = (),
                  properties: Sequence[Mapping[str, Any]] = (),
                  metadata: Mapping[str, Any] | None = None, source: str = "",
                  geometry_buffer: tuple[np.ndarray, np.ndarray] | None = None) -> Network:
    """Build a network from plain arrays.

    Parameters
    ----------
    node_ids, lon, lat
        One entry per node: its id (unique) and WGS84 coordinates.
    tail, head, length_mi, traffic
        One entry per directed segment: its end node indices, length in miles (positive) and
        traffic class code (``traffic.CLASSES``).
    feature, reversed_
        Per segment, the index of its source feature in ``geometries``/``properties`` (default:
        the segment's own index) and whether it runs against that feature's coordinates.
    toll, toll_usd
        Per segment, whether it is tolled (default: none is) and its own toll in US dollars,
        NaN where the prices' rate per mile applies (default: everywhere); a segment with a
        toll of its own is tolled.
    geometries, properties
        Per source feature, its coordinates (or None) and pass-through properties.
    metadata
        The network's provenance (``vocabulary.PROVENANCE_KEYS``).
    source
        The file the network was read from.
    geometry_buffer
        Instead of ``geometries``: every feature's positions end to end (one row a position,
        ``[lon, lat]``, or ``[lon, lat, altitude]`` with NaN where a position has none) and
        where each feature's begin (one more entry than features; a feature without
        coordinates has none), so that the network holds no list per feature.

    Returns
    -------
    Network
        With the segments reordered into CSR order (``feature`` and ``reversed_`` follow them).

    Raises
    ------
    VpcroError
        For a network without segments, arrays of different lengths, endpoints that are not
        node indices, lengths outside ``SEGMENT_LENGTH_MI``, coordinates off the earth, unknown
        traffic codes, tolls outside ``_checks.TOLL_USD``, or string and integer node ids
        that are repeated or that ``node_id_problem`` refuses.
    """
    n = len(node_ids)
    tail_a = _numbers(tail, "tail", np.int64)
    head_a = _numbers(head, "head", np.int64)
    length = _numbers(length_mi, "length_mi", np.float64)
    cls = _numbers(traffic, "traffic", np.intp)  # intp: indexing factor tables with it is cheapest
    lon_a = _numbers(lon, "lon", np.float64)
    lat_a = _numbers(lat, "lat", np.float64)
    m = len(tail_a)
    # Nothing to route on: every search, study and summary would be of nothing.
    if not m:
        raise VpcroError(f"{source or 'the network'}: no segments"
                         + ("" if n else " and no nodes"))
    if not (len(head_a) == len(length) == len(cls) == m):
        raise VpcroError("segment arrays must have one entry per segment")
    if not (len(lon_a) == len(lat_a) == n):
        raise VpcroError("node arrays must have one entry per node")
    if tail_a.min() < 0 or head_a.min() < 0 or tail_a.max() >= n or head_a.max() >= n:
        raise VpcroError("segment endpoints must be node indices")
    bad = SEGMENT_LENGTH_MI.first_outside(length)
    if bad is not None:
        raise VpcroError(f"segment {bad}: length_mi must be {SEGMENT_LENGTH_MI.describe()}, "
                         f"got {shown(float(length[bad]))}")
    for name, valid, values in (("lon", LONGITUDE_DEG, lon_a), ("lat", LATITUDE_DEG, lat_a)):
        bad = valid.first_outside(values)
        if bad is not None:
            raise VpcroError(f"node {bad}: {name} must be {valid.describe()}, "
                             f"got {shown(float(values[bad]))}")
    if cls.min() < 0 or cls.max() >= len(CLASSES):
        raise VpcroError("traffic codes must index traffic.CLASSES")
    feat = np.arange(m) if feature is None else np.asarray(feature, dtype=np.int64)
    rev = np.zeros(m, bool) if reversed_ is None else np.asarray(reversed_, dtype=bool)
    own_toll = (np.full(m, np.nan) if toll_usd is None
                else _numbers(toll_usd, "toll_usd", np.float64).copy())
    tolled = np.zeros(m, bool) if toll is None else np.asarray(toll, dtype=bool)
    if not (len(own_toll) == len(tolled) == m):
        raise VpcroError("segment arrays must have one entry per segment")
    given = ~np.isnan(own_toll)
    bad = TOLL_USD.first_outside(own_toll[given])
    if bad is not None:
        bad = int(np.flatnonzero(given)[bad])
        raise VpcroError(f"segment {bad}: toll_usd must be {TOLL_USD.describe()}, "
                         f"got {shown(float(own_toll[bad]))}")
    tolled = tolled | given
    order = np.argsort(tail_a, kind="stable")
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(tail_a, minlength=n), out=indptr[1:])
    ids_held, index, id_order = _id_index(node_ids)
    length = length[order]
    cls = cls[order]
    tail_a, head_a = tail_a[order], head_a[order]
    pair = np.sort(tail_a * max(n, 1) + head_a)
    has_parallel = bool(np.any(pair[1:] == pair[:-1])) if m > 1 else False
    if geometry_buffer is not None:
        positions, offsets = geometry_buffer
        geometry_buffer = (_frozen(positions), _frozen(offsets))
        geometries = BufferGeometries(geometry_buffer[0], geometry_buffer[1])
    return Network(
        node_ids=ids_held, lon=_frozen(lon_a), lat=_frozen(lat_a), indptr=_frozen(indptr),
        tail=_frozen(tail_a), head=_frozen(head_a), length_mi=_frozen(length),
        traffic=_frozen(cls), time_h=_frozen(length / SPEED_MPH[cls]),
        feature=_frozen(feat[order]), reversed=_frozen(rev[order]),
        toll=_frozen(tolled[order]), toll_usd=_frozen(own_toll[order]),
        geometries=geometries if isinstance(geometries, BufferGeometries) else tuple(geometries),
        properties=_held_properties(properties),
        metadata=dict(metadata or {}), source=source, _index=index, has_parallel=has_parallel,
        _csr32=(_frozen(head_a.astype(np.int32)), _frozen(indptr.astype(np.int32))),
        _geometry_buffer=geometry_buffer, _id_order=id_order)


def _held_properties(properties: Sequence[Mapping[str, Any]]) -> Sequence[Mapping[str, Any]]:
    """Features' properties as a network holds them: by key (``ColumnProperties``) where there
    are any, else as given."""
    if isinstance(properties, Sequence) and not isinstance(properties, (str, bytes)) and \
            all(isinstance(p, Mapping) for p in properties) and any(properties):
        return ColumnProperties(properties)
    return tuple(properties)


def _id_index(node_ids: Sequence[Hashable]) -> tuple[Sequence[Hashable], dict,
                                                     np.ndarray | None]:
    """The ids as the network holds them, and how they are looked up: integer ids (all of
    them; OpenStreetMap's) as one int64 array searched in sorted order, other ids by a dict.

    Raises
    ------
    VpcroError
        For an id ``node_id_problem`` refuses, or one given twice.
    """
    if node_ids and all(type(i) is int for i in node_ids):
        try:
            arr = np.array(node_ids, dtype=np.int64)
        except OverflowError:
            arr = None  # the loop below names the id
        if arr is not None:
            order = np.argsort(arr, kind="stable")
            if len(arr) > 1 and bool(np.any(arr[order[1:]] == arr[order[:-1]])):
                raise VpcroError("node ids must be unique")
            return NodeIds(_frozen(arr)), {}, _frozen(order)
    index = {}
    for i, node_id in enumerate(node_ids):
        if isinstance(node_id, (str, int)):  # other hashable ids are the caller's affair
            problem = node_id_problem(node_id)
            if problem:
                raise VpcroError(f"node {i}: id {problem}")
        index[id_key(node_id)] = i
    if len(index) != len(node_ids):
        raise VpcroError("node ids must be unique")
    return tuple(node_ids), index, None
