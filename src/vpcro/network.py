"""The road network: immutable numpy arrays in CSR order, and loading it from GeoJSON.

A network file is a GeoJSON FeatureCollection whose Point features are nodes
(``properties.id``, a string or an integer) and whose LineString features are segments
(``properties.from``, ``to``, ``traffic`` in ``low|average|heavy``, optional ``length_m`` and
``oneway``, default true). Other segment properties are kept and passed through to outputs.
A top-level ``metadata`` object (sources, licences, how the file was derived) is kept as the
network's provenance.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any, Hashable, Mapping, Sequence

import numpy as np

from ._checks import is_finite_number, is_positive
from ._errors import VpcroError
from ._geo import geod, unit_vectors
from ._io import atomic_write_text
from .traffic import CLASSES, METRES_PER_MILE, SPEED_MPH

_SEGMENT_KEYS = ("from", "to", "traffic", "length_m", "oneway")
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
        idx = self._index.get(_id_key(node_id))
        if idx is None and isinstance(node_id, str):
            stripped = node_id.strip()
            if _INTEGER.fullmatch(stripped):
                idx = self._index.get(_id_key(int(stripped)))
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


def _id_key(node_id: Any) -> tuple[str, Any]:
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
        index[_id_key(node_id)] = i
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


DEFAULT_NETWORK_ENV = "VPCRO_NETWORK"


def shipped_network_path(name: str) -> Path:
    """A network file shipped in the package: ``helsinki`` (the default) or ``example-grid``."""
    return Path(str(resources.files("vpcro").joinpath(f"data/{name}.geojson")))


def default_network_path() -> Path:
    """The network used when a command is given none: ``$VPCRO_NETWORK`` if set, else the
    shipped default city."""
    env = os.environ.get(DEFAULT_NETWORK_ENV)
    return Path(env) if env else shipped_network_path("helsinki")


def load_network(path: str | Path | None = None) -> Network:
    """Load and validate a GeoJSON network file (the shipped default when ``path`` is None).

    Raises ``VpcroError`` with a one-line message naming the file, the feature index and the field
    for every problem found.
    """
    return load_network_document(path)[1]


def load_network_document(path: str | Path | None = None) -> tuple[dict[str, Any], Network]:
    """The parsed GeoJSON document of a network file and the network built from it."""
    path = default_network_path() if path is None else Path(path)
    try:
        with open(path, "rb") as fh:
            doc = json.load(fh)
    except OSError as exc:
        raise VpcroError(f"{path}: cannot read network file: {exc.strerror or exc}") from None
    except (ValueError, RecursionError) as exc:
        # JSONDecodeError, UnicodeDecodeError, and the plain ValueError json raises for an
        # integer too long to convert; RecursionError for absurdly deep nesting.
        raise VpcroError(f"{path}: not valid JSON: {exc}") from None
    return doc, network_from_geojson(doc, source=str(path))


def write_network_document(doc: dict[str, Any], path: str | Path) -> None:
    """Write a network GeoJSON document whole (through a temporary file) or not at all."""
    atomic_write_text(path, [json.dumps(doc, ensure_ascii=False, allow_nan=False,
                                        separators=(",", ":")), "\n"])


def network_from_geojson(doc: Any, *, source: str = "<geojson>") -> Network:
    """Build a network from a parsed GeoJSON FeatureCollection (see the module docstring)."""
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection":
        raise VpcroError(f"{source}: not a GeoJSON FeatureCollection")
    features = doc.get("features")
    if not isinstance(features, list):
        raise VpcroError(f"{source}: 'features' must be a list")
    metadata = doc.get("metadata", {})
    if not isinstance(metadata, dict):
        raise VpcroError(f"{source}: 'metadata' must be an object")

    node_ids: list[Hashable] = []
    lon: list[float] = []
    lat: list[float] = []
    index: dict[tuple[str, Any], int] = {}
    segment_features: list[int] = []
    for i, feat in enumerate(features):
        where = f"{source}: feature {i}"
        if not isinstance(feat, dict) or feat.get("type") != "Feature":
            raise VpcroError(f"{where}: not a GeoJSON Feature")
        geom = feat.get("geometry")
        props = feat.get("properties")
        if not isinstance(props, dict):
            raise VpcroError(f"{where}: properties must be an object")
        gtype = geom.get("type") if isinstance(geom, dict) else None
        if gtype == "Point":
            coords = geom.get("coordinates")
            if not _is_position(coords):
                raise VpcroError(f"{where}: geometry: a Point needs [lon, lat] with lon in "
                                 f"[-180, 180] and lat in [-90, 90]")
            if "id" not in props:
                raise VpcroError(f"{where}: properties.id is missing for a node")
            node_id = props["id"]
            if isinstance(node_id, bool) or not isinstance(node_id, (str, int)):
                raise VpcroError(f"{where}: properties.id must be a string or an integer, "
                                 f"got {node_id!r}")
            key = _id_key(node_id)
            if key in index:
                raise VpcroError(f"{where}: properties.id {node_id!r} duplicates feature "
                                 f"{_node_feature(features, index[key])}")
            index[key] = len(node_ids)
            node_ids.append(node_id)
            lon.append(float(coords[0]))
            lat.append(float(coords[1]))
        elif gtype == "LineString":
            segment_features.append(i)
        else:
            raise VpcroError(f"{where}: geometry must be a Point (node) or a LineString "
                             f"(segment), got {gtype or geom!r}")

    tails: list[int] = []
    heads: list[int] = []
    lengths: list[float] = []
    classes: list[int] = []
    feats: list[int] = []
    revs: list[bool] = []
    geometries: list[Any] = [None] * len(features)
    properties: list[Mapping[str, Any]] = [{}] * len(features)
    missing_length: list[tuple[int, int]] = []  # (position in lengths, feature index)
    for i in segment_features:
        feat = features[i]
        where = f"{source}: feature {i}"
        props = feat["properties"]
        coords = feat["geometry"].get("coordinates")
        if not (isinstance(coords, list) and len(coords) >= 2 and all(map(_is_position, coords))):
            raise VpcroError(f"{where}: geometry: a LineString needs two or more [lon, lat] "
                             f"positions with lon in [-180, 180] and lat in [-90, 90]")
        ends = []
        for key in ("from", "to"):
            if key not in props:
                raise VpcroError(f"{where}: properties.{key} is missing for a segment")
            ref = props[key]
            # Only a string or an integer can name a node (and a list or object is unhashable).
            node = (index.get(_id_key(ref))
                    if isinstance(ref, (str, int)) and not isinstance(ref, bool) else None)
            if node is None:
                raise VpcroError(f"{where}: properties.{key} names unknown node {props[key]!r}")
            ends.append(node)
        cls = props.get("traffic")
        if cls not in CLASSES:
            got = "missing" if "traffic" not in props else f"got {cls!r}"
            raise VpcroError(f"{where}: properties.traffic must be one of "
                             f"{', '.join(CLASSES)}: {got}")
        oneway = props.get("oneway", True)
        if not isinstance(oneway, bool):
            raise VpcroError(f"{where}: properties.oneway must be true or false, got {oneway!r}")
        if "length_m" in props:
            length_m = props["length_m"]
            if not is_positive(length_m):
                raise VpcroError(f"{where}: properties.length_m must be a positive number, "
                                 f"got {length_m!r}")
            miles = float(length_m) / METRES_PER_MILE
        else:
            miles = math.nan  # geodesic length, filled in below for both directions
            missing_length.append((len(lengths), i))
        geometries[i] = coords
        properties[i] = {k: v for k, v in props.items() if k not in _SEGMENT_KEYS}
        code = CLASSES.index(cls)
        for rev in ((False,) if oneway else (False, True)):
            u, v = (ends[1], ends[0]) if rev else (ends[0], ends[1])
            tails.append(u)
            heads.append(v)
            lengths.append(miles)
            classes.append(code)
            feats.append(i)
            revs.append(rev)

    if missing_length:
        ellipsoid = geod()
        by_feature: dict[int, float] = {}
        for _, i in missing_length:
            coords = features[i]["geometry"]["coordinates"]
            metres = ellipsoid.line_length([c[0] for c in coords], [c[1] for c in coords])
            if not metres > 0:
                raise VpcroError(f"{source}: feature {i}: geometry has zero length and no "
                                 f"properties.length_m")
            by_feature[i] = metres / METRES_PER_MILE
        for k, i in enumerate(feats):
            if math.isnan(lengths[k]):
                lengths[k] = by_feature[i]

    return build_network(node_ids, lon, lat, tails, heads, lengths, classes, feature=feats,
                         reversed_=revs, geometries=geometries, properties=properties,
                         metadata=metadata, source=source)


def _node_feature(features: list, node_position: int) -> int:
    count = -1
    for i, feat in enumerate(features):
        geom = feat.get("geometry") if isinstance(feat, dict) else None
        if isinstance(geom, dict) and geom.get("type") == "Point":
            count += 1
            if count == node_position:
                return i
    return -1


def _is_position(c: Any) -> bool:
    return (isinstance(c, list) and len(c) in (2, 3)
            and all(is_finite_number(x) for x in c)
            and -180.0 <= c[0] <= 180.0 and -90.0 <= c[1] <= 90.0)
