"""The road network: immutable numpy arrays in CSR order, built once from plain arrays.

Reading and writing network files is ``vpcro.formats.geojson``'s job; everything here works on
arrays already in memory.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Hashable, Mapping, Sequence

import numpy as np

from .._errors import VpcroError
from .._geo import geod, unit_vectors
from .traffic import CLASSES, SPEED_MPH

_INTEGER = re.compile(r"-?[0-9]+")  # how a string spells an integer node id (ASCII digits only)


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr = np.ascontiguousarray(arr)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Network:
    """A directed road network, built once and read by everything.

    Segments are stored in CSR order: the segments leaving node ``u`` are
    ``indptr[u]:indptr[u + 1]``; ``tail``/``head`` are node indices, ``length_mi`` and ``time_h``
    per segment, ``traffic`` the class code (``traffic.CLASSES``). ``feature[s]`` is the index of
    the source feature of segment ``s`` (or -1) and ``reversed[s]`` tells that ``s`` is the reverse
    direction of a two-way feature.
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
    geometries: tuple[Any, ...] = ()
    properties: tuple[Mapping[str, Any], ...] = ()
    metadata: Mapping[str, Any] = field(default_factory=dict)
    source: str = ""
    _index: dict = field(default_factory=dict, repr=False)
    #: True when two segments join the same ordered pair of nodes.
    has_parallel: bool = False
    # The CSR structure in the index type scipy.sparse.csgraph works in, made once.
    _csr32: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)

    @property
    def n_nodes(self) -> int:
        return len(self.node_ids)

    @property
    def n_segments(self) -> int:
        return len(self.head)

    def node_index(self, node_id: Any) -> int:
        """The index of node ``node_id``; a string that spells an integer id also matches it."""
        idx = self._index.get(id_key(node_id))
        if idx is None and isinstance(node_id, str):
            stripped = node_id.strip()
            if _INTEGER.fullmatch(stripped):
                idx = self._index.get(id_key(int(stripped)))
        if idx is None:
            where = f" in {self.source}" if self.source else ""
            raise VpcroError(f"unknown node {node_id!r}{where}")
        return idx

    def nearest_node(self, lon: float, lat: float) -> tuple[int, float]:
        """The index of the node nearest to (``lon``, ``lat``) and its distance in metres."""
        if not self.n_nodes:
            raise VpcroError("the network has no nodes")
        # Nearest on the sphere (chord length orders points as arc length does); the ellipsoid
        # gives the reported distance.
        _, idx = self._spatial_index.query(unit_vectors(np.array([lon]), np.array([lat]))[0])
        idx = int(idx)
        _, _, metres = geod().inv(lon, lat, float(self.lon[idx]), float(self.lat[idx]))
        return idx, float(metres)

    @cached_property
    def _spatial_index(self):
        from scipy.spatial import cKDTree

        return cKDTree(unit_vectors(self.lon, self.lat))

    def resolve_node(self, text: Any) -> tuple[Hashable, float | None]:
        """A node id as given, or ``"lon,lat"`` snapped to the nearest node: ``(id, metres)``
        (metres is None for an id)."""
        try:
            return self.node_ids[self.node_index(text)], None
        except VpcroError:
            parts = str(text).split(",") if isinstance(text, str) else []
            try:
                lon, lat = (float(p) for p in parts)
            except ValueError:
                raise VpcroError(f"unknown node {text!r}"
                                 + (f" in {self.source}" if self.source else "")
                                 + " (give a node id or lon,lat)") from None
            if not (-180 <= lon <= 180 and -90 <= lat <= 90):
                raise VpcroError(f"{text!r}: lon,lat out of range") from None
            idx, metres = self.nearest_node(lon, lat)
            return self.node_ids[idx], metres

    def segments_from(self, u: int) -> range:
        """The segment indices leaving node index ``u``."""
        return range(int(self.indptr[u]), int(self.indptr[u + 1]))

    def segment_geometry(self, s: int) -> list[list[float]]:
        """The segment's coordinates in driving order (a straight line when none were given).

        The outer list is the caller's; the ``[lon, lat]`` points are shared, not to be changed.
        """
        return list(self._segment_coords[s])

    @cached_property
    def _segment_coords(self) -> list[list[list[float]]]:
        # Made once: routes are drawn from these on every request of the service.
        out = []
        for s in range(self.n_segments):
            f = int(self.feature[s])
            coords = self.geometries[f] if 0 <= f < len(self.geometries) else None
            if coords is None:
                u, v = int(self.tail[s]), int(self.head[s])
                out.append([[float(self.lon[u]), float(self.lat[u])],
                            [float(self.lon[v]), float(self.lat[v])]])
                continue
            points = [list(c) for c in coords]
            out.append(points[::-1] if self.reversed[s] else points)
        return out

    def segment_properties(self, s: int) -> Mapping[str, Any]:
        """The pass-through properties of segment ``s``'s source feature."""
        f = int(self.feature[s])
        return self.properties[f] if 0 <= f < len(self.properties) else {}

    def summary(self) -> dict[str, Any]:
        """Counts, extent and traffic shares, for ``vpcro network info``."""
        shares = {}
        total = float(self.length_mi.sum()) or 1.0
        for code, name in enumerate(CLASSES):
            shares[name] = float(self.length_mi[self.traffic == code].sum()) / total
        return {
            "nodes": self.n_nodes,
            "segments": self.n_segments,
            "road_mi": float(self.length_mi.sum()),
            "bbox": [float(self.lon.min()), float(self.lat.min()),
                     float(self.lon.max()), float(self.lat.max())] if self.n_nodes else None,
            "traffic_share_by_distance": shares,
        }


def id_key(node_id: Any) -> tuple[str, Any]:
    # Keep 1 and "1" apart as the file does, but never let True pass for 1.
    return (type(node_id).__name__, node_id)


def build_network(node_ids: Sequence[Hashable], lon: Sequence[float], lat: Sequence[float],
                  tail: Sequence[int], head: Sequence[int], length_mi: Sequence[float],
                  traffic: Sequence[int], *, feature: Sequence[int] | None = None,
                  reversed_: Sequence[bool] | None = None, geometries: Sequence[Any] = (),
                  properties: Sequence[Mapping[str, Any]] = (),
                  metadata: Mapping[str, Any] | None = None, source: str = "") -> Network:
    """Build a network from plain arrays: node ids and coordinates, and one entry per directed
    segment (tail and head node indices, length in miles, traffic class code).

    Segments are reordered into CSR order; ``feature`` and ``reversed_`` follow them.
    """
    n = len(node_ids)
    tail_a = np.asarray(tail, dtype=np.int64)
    head_a = np.asarray(head, dtype=np.int64)
    length = np.asarray(length_mi, dtype=np.float64)
    cls = np.asarray(traffic, dtype=np.intp)  # intp: indexing factor tables with it is cheapest
    m = len(tail_a)
    if not (len(head_a) == len(length) == len(cls) == m):
        raise VpcroError("segment arrays must have one entry per segment")
    if m and (tail_a.min() < 0 or head_a.min() < 0 or tail_a.max() >= n or head_a.max() >= n):
        raise VpcroError("segment endpoints must be node indices")
    if m and not (np.all(np.isfinite(length)) and length.min() > 0):
        raise VpcroError("segment lengths must be positive and finite")
    if m and (cls.min() < 0 or cls.max() >= len(CLASSES)):
        raise VpcroError("traffic codes must index traffic.CLASSES")
    feat = np.arange(m) if feature is None else np.asarray(feature, dtype=np.int64)
    rev = np.zeros(m, bool) if reversed_ is None else np.asarray(reversed_, dtype=bool)
    order = np.argsort(tail_a, kind="stable")
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(tail_a, minlength=n), out=indptr[1:])
    index = {}
    for i, node_id in enumerate(node_ids):
        index[id_key(node_id)] = i
    if len(index) != n:
        raise VpcroError("node ids must be unique")
    length = length[order]
    cls = cls[order]
    tail_a, head_a = tail_a[order], head_a[order]
    pair = np.sort(tail_a * max(n, 1) + head_a)
    has_parallel = bool(np.any(pair[1:] == pair[:-1])) if m > 1 else False
    return Network(
        node_ids=tuple(node_ids), lon=_frozen(np.asarray(lon, dtype=np.float64)),
        lat=_frozen(np.asarray(lat, dtype=np.float64)), indptr=_frozen(indptr),
        tail=_frozen(tail_a), head=_frozen(head_a), length_mi=_frozen(length),
        traffic=_frozen(cls), time_h=_frozen(length / SPEED_MPH[cls]),
        feature=_frozen(feat[order]), reversed=_frozen(rev[order]),
        geometries=tuple(geometries), properties=tuple(properties),
        metadata=dict(metadata or {}), source=source, _index=index, has_parallel=has_parallel,
        _csr32=(_frozen(head_a.astype(np.int32)), _frozen(indptr.astype(np.int32))))
