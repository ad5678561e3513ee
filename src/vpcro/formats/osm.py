"""Import an OpenStreetMap extract (.osm.pbf or .osm XML) into a vpcro network, with pyosmium.

What is kept
------------
- Ways whose ``highway`` tag is one of ``DRIVABLE`` (the classes a car may use; ``service``,
  tracks, paths and the like are left out), or of the classes chosen among them (``ROADS``:
  ``main`` is motorway, trunk, primary and their links; or an explicit list), unless ``area=yes`` or motor vehicles are barred
  (``access``, ``motor_vehicle`` or ``motorcar`` is ``no`` or ``private``, and no later key of
  those says ``yes``, ``permissive``, ``designated`` or ``destination``).
- Direction: ``oneway=yes|true|1`` forward, ``oneway=-1|reverse`` backward, ``oneway=no`` both
  ways; without ``oneway``, ``junction=roundabout|circular`` and ``highway=motorway`` are
  one-way forward, everything else two-way. Each direction is written as its own segment, so
  traffic can differ by direction.
- Nodes are OSM nodes where ways meet or end; chains of nodes of degree two are one segment that
  keeps its full geometry and summed geodesic length (WGS84). A degree-two node stays where the
  two chains differ in road class, speed limit, direction, name, ref, roundabout or toll (so
  that a turn list can say where a street changes its name, and where a roundabout begins, and
  a route's tolls are on its tolled roads alone).
- Tolls: a way is tolled for a car when ``toll:motorcar`` is ``yes``, or when it has no
  ``toll:motorcar`` of ``yes`` or ``no`` and ``toll`` is ``yes`` (``toll:motorcar=no`` frees a
  car from a ``toll=yes``); its segments carry ``toll: true``.
- The largest strongly connected component (every node reaches every other), unless told to keep
  all; what was dropped is counted.
- Clipped extracts: a way whose nodes are missing from the file (or outside ``bbox``) is cut
  there and its remaining pieces are kept; pieces of fewer than two nodes are dropped and counted.

Each segment carries ``osm_way_ids``, ``osm_node_ids`` (every OSM node along it, in driving
order), ``highway``, ``name``, ``ref`` (the road's number, ``A28``; "" for none), ``junction``
where it is ``roundabout`` or ``circular``, ``free_flow_kph`` (from ``maxspeed``, else ``DEFAULT_SPEED_KPH``
of its road class) with ``free_flow_source``, and a default traffic class by road class
(``DEFAULT_TRAFFIC``) until traffic data is applied.

Units
-----
The network's ``metadata.units`` (``metric`` or ``imperial``: how its turn lists give
distances unless asked otherwise) is the import's ``units`` when given; else what the extract's
speed limits say of its country: imperial where most ``maxspeed`` values are in mph or name a
country that signs miles (``US:``, ``GB:``, ``LR:``, ``MM:``), metric where most are in km/h;
none when no way has a usable one. ``metadata.units_source`` says which.
"""

from __future__ import annotations

import importlib.metadata
import re
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from .._checks import LATITUDE_DEG, LONGITUDE_DEG, ROAD_SPEED_KPH, SEGMENT_LENGTH_M
from .._errors import VpcroError
from .._geo import geod
from ..core.network import ROAD_COUNTED
from ..core.traffic import METRES_PER_MILE

#: The ``highway`` classes a car may use, in the order the metadata lists them.
DRIVABLE: tuple[str, ...] = (
    "motorway", "motorway_link", "trunk", "trunk_link", "primary", "primary_link",
    "secondary", "secondary_link", "tertiary", "tertiary_link", "unclassified", "residential",
    "living_street", "road")

#: The road selections ``import_osm`` knows by name: the main roads a metropolitan network
#: needs, or every drivable class.
ROADS: dict[str, tuple[str, ...]] = {
    "main": ("motorway", "motorway_link", "trunk", "trunk_link", "primary", "primary_link"),
    "all": DRIVABLE,
}

#: Free-flow speed (km/h) where a way has no usable ``maxspeed``; urban defaults by road class.
DEFAULT_SPEED_KPH: dict[str, float] = {
    "motorway": 100.0, "motorway_link": 60.0, "trunk": 80.0, "trunk_link": 50.0,
    "primary": 50.0, "primary_link": 40.0, "secondary": 50.0, "secondary_link": 40.0,
    "tertiary": 40.0, "tertiary_link": 30.0, "unclassified": 40.0, "residential": 30.0,
    "living_street": 20.0, "road": 40.0}

#: Traffic class of an imported segment before traffic data is applied: free-flowing on
#: motorways and trunk roads, average elsewhere.
DEFAULT_TRAFFIC: dict[str, str] = {k: ("low" if k.startswith(("motorway", "trunk")) else "average")
                                   for k in DRIVABLE}

#: What every network imported from OpenStreetMap must say about its data.
ATTRIBUTION = "© OpenStreetMap contributors"
LICENCE = "ODbL-1.0 (Open Database License), https://www.openstreetmap.org/copyright"

#: The unit systems a network's metadata may name (``core.turns.UNITS``).
UNITS: tuple[str, ...] = ("metric", "imperial")
# Countries whose road signs give miles, by the ISO code a maxspeed zone names (GB:nsl_single).
_MILES_COUNTRIES = {"US", "GB", "LR", "MM"}
_ROUNDABOUT = ("roundabout", "circular")
_BARRED = {"no", "private"}
_ALLOWED = {"yes", "permissive", "designated", "destination"}
_KM_PER_MILE = METRES_PER_MILE / 1000.0


@dataclass
class ImportReport:
    """Counts of what an import read, kept and dropped.

    Attributes
    ----------
    ways_read, ways_kept
        Drivable ways in the extract, and those with a piece in the network.
    missing_node_refs, pieces_dropped
        Node references missing from the extract or outside the bbox; way pieces of one node.
    nodes, segments, road_km
        The network written (``road_km`` counts a two-way road once).
    components_dropped, nodes_dropped, segments_dropped
        What the largest strongly connected component left out.
    free_flow_defaulted
        Segments whose free-flow speed is the road-class default (no usable ``maxspeed``).
    """

    ways_read: int = 0
    ways_kept: int = 0
    missing_node_refs: int = 0
    pieces_dropped: int = 0
    nodes: int = 0
    segments: int = 0
    road_km: float = 0.0
    components_dropped: int = 0
    nodes_dropped: int = 0
    segments_dropped: int = 0
    free_flow_defaulted: int = 0
    # Ways whose maxspeed is in mph (or names a country that signs miles), and in km/h.
    maxspeed_mph: int = 0
    maxspeed_kmh: int = 0

    def lines(self) -> list[str]:
        """The report as lines for a person (and for the network's metadata)."""
        return [
            f"ways: {self.ways_read} drivable read, {self.ways_kept} kept; "
            f"{self.missing_node_refs} node references missing from the extract or outside the "
            f"bbox, {self.pieces_dropped} way pieces too short to use dropped",
            f"network: {self.nodes} nodes, {self.segments} segments, {self.road_km:.2f} km of "
            f"road ({ROAD_COUNTED})",
            f"largest strongly connected component kept: {self.components_dropped} other "
            f"components dropped ({self.nodes_dropped} nodes, {self.segments_dropped} segments)",
            f"free-flow speed from road-class defaults on {self.free_flow_defaulted} segments "
            f"(no usable maxspeed)",
        ]


def parse_maxspeed(value: str | None) -> float | None:
    """The speed limit in km/h of an OSM ``maxspeed`` value.

    Parameters
    ----------
    value
        The tag's value: ``50``, ``30 mph``, ``50;30`` (the first counts).

    Returns
    -------
    float or None
        km/h; ``None`` where the value gives no number (``none``, ``signals``, country codes
        such as ``FI:urban``), a speed outside ``_checks.ROAD_SPEED_KPH`` (a tagging slip such
        as ``maxspeed=5000``), or is missing.
    """
    if not value:
        return None
    m = re.match(r"\s*([0-9]+(?:\.[0-9]+)?)\s*(mph|km/h|kmh|kph)?\s*$", value.split(";")[0])
    if not m:
        return None
    speed = float(m.group(1)) * (_KM_PER_MILE if m.group(2) == "mph" else 1.0)
    return speed if ROAD_SPEED_KPH.contains(speed) else None


def is_tolled(tags: dict[str, str]) -> bool:
    """Whether a car pays a toll on a way with these tags (see "Tolls" in the module
    docstring).

    Parameters
    ----------
    tags
        The way's OSM tags.

    Returns
    -------
    bool
    """
    motorcar = tags.get("toll:motorcar")
    if motorcar in ("yes", "no"):  # the more specific key wins
        return motorcar == "yes"
    return tags.get("toll") == "yes"


def _direction(tags: dict[str, str]) -> int:
    """+1 one-way forward, -1 one-way against the way's node order, 0 both ways."""
    oneway = tags.get("oneway")
    if oneway in ("yes", "true", "1"):
        return 1
    if oneway in ("-1", "reverse"):
        return -1
    if oneway == "no":
        return 0
    if tags.get("junction") in ("roundabout", "circular") or tags.get("highway") == "motorway":
        return 1
    return 0


def is_drivable(tags: dict[str, str]) -> bool:
    """Whether a way with these tags is imported (see "What is kept" in the module docstring).

    Parameters
    ----------
    tags
        The way's OSM tags.

    Returns
    -------
    bool
        True for a ``DRIVABLE`` highway that is not an area and not closed to motor vehicles.
    """
    if tags.get("highway") not in DRIVABLE or tags.get("area") == "yes":
        return False
    verdict = True
    for key in ("access", "motor_vehicle", "motorcar"):  # the more specific key wins
        value = tags.get(key)
        if value in _BARRED:
            verdict = False
        elif value in _ALLOWED:
            verdict = True
    return verdict


@dataclass
class _Chain:
    nodes: list[int]
    coords: list[tuple[float, float]]
    direction: int
    way_id: int
    highway: str
    name: str
    ref: str
    junction: str
    maxspeed: float | None
    ways: list[int] = field(default_factory=list)
    toll: bool = False

    def key(self) -> tuple[str, float | None, str, str, str, bool]:
        return (self.highway, self.maxspeed, self.name, self.ref, self.junction, self.toll)


def drivable_ways(path: Path, report: ImportReport, highways: tuple[str, ...]
                  ) -> Iterator[tuple[Any, dict[str, str]]]:
    """The extract's drivable ways of the classes ``highways``, with their node locations, and
    each way's tags (counted in ``report``: ways read, and their speed limits' units).

    Raises
    ------
    VpcroError
        When pyosmium is missing, or the file cannot be read as OSM data.
    """
    try:
        import osmium  # the OSM reader is only needed here
    except ImportError:
        raise VpcroError("importing OpenStreetMap data needs pyosmium: pip install 'vpcro[osm]'"
                         ) from None
    try:
        processor = (osmium.FileProcessor(str(path), osmium.osm.NODE | osmium.osm.WAY)
                     .with_locations().with_filter(osmium.filter.KeyFilter("highway")))
        for obj in processor:
            if not obj.is_way():
                continue
            if obj.tags.get("highway") not in highways:  # most highway ways are footways
                continue
            tags = {t.k: t.v for t in obj.tags}
            if not is_drivable(tags):
                continue
            report.ways_read += 1
            _count_speed_unit(tags.get("maxspeed"), report)
            yield obj, tags
    except RuntimeError as exc:  # osmium reports unreadable and malformed files this way
        raise VpcroError(f"{path}: cannot read OSM data: {exc}") from None


def _read_ways(path: Path, bbox: tuple[float, float, float, float] | None,
               report: ImportReport, highways: tuple[str, ...]) -> list[_Chain]:
    pieces: list[_Chain] = []
    for obj, tags in drivable_ways(path, report, highways):
        kept_any = False
        run_nodes: list[int] = []
        run_coords: list[tuple[float, float]] = []
        refs = list(obj.nodes)
        for nd in refs + [None]:  # None closes the last run
            ok = False
            if nd is not None and nd.location.valid():
                lon, lat = nd.location.lon, nd.location.lat
                ok = bbox is None or (bbox[0] <= lon <= bbox[2] and bbox[1] <= lat <= bbox[3])
                if ok and not (run_nodes and run_nodes[-1] == nd.ref):  # a repeated ref
                    run_nodes.append(nd.ref)                           # adds nothing
                    run_coords.append((lon, lat))
            if nd is not None and not ok:
                report.missing_node_refs += 1
            if not ok:
                if len(run_nodes) >= 2:
                    pieces.append(_Chain(
                        run_nodes, run_coords, _direction(tags), obj.id, tags["highway"],
                        tags.get("name", "").strip(), tags.get("ref", "").strip(),
                        tags.get("junction", "") if tags.get("junction") in _ROUNDABOUT
                        else "", parse_maxspeed(tags.get("maxspeed")),
                        toll=is_tolled(tags)))
                    kept_any = True
                elif run_nodes:
                    report.pieces_dropped += 1
                run_nodes, run_coords = [], []
        report.ways_kept += kept_any
    return pieces


def _split_at_junctions(pieces: list[_Chain]) -> list[_Chain]:
    """Cut every way piece at nodes shared with other pieces (or repeated within one)."""
    uses: dict[int, int] = defaultdict(int)
    for p in pieces:
        for i, n in enumerate(p.nodes):
            uses[n] += 2 if i in (0, len(p.nodes) - 1) else 1
    chains = []
    for p in pieces:
        start = 0
        for i in range(1, len(p.nodes)):
            if i == len(p.nodes) - 1 or uses[p.nodes[i]] > 1:
                chains.append(_Chain(p.nodes[start:i + 1], p.coords[start:i + 1], p.direction,
                                     p.way_id, p.highway, p.name, p.ref, p.junction,
                                     p.maxspeed, [p.way_id], p.toll))
                start = i
    return chains


def _oriented(chain: _Chain, at_start: int) -> tuple[list[int], list, int]:
    """The chain's nodes, coordinates and flow (+1 along, -1 against, 0 both) read from node
    ``at_start``."""
    if chain.nodes[0] == at_start:
        return chain.nodes, chain.coords, chain.direction
    return chain.nodes[::-1], chain.coords[::-1], -chain.direction


def _merge_degree_two(chains: list[_Chain]) -> list[_Chain]:
    """Join chains through nodes where exactly two chains meet end to end and agree in road
    class, speed limit, name, ref, roundabout, toll and direction of flow."""
    ends: dict[int, list[int]] = defaultdict(list)
    for i, c in enumerate(chains):
        ends[c.nodes[0]].append(i)
        ends[c.nodes[-1]].append(i)

    def through(node: int) -> bool:
        inc = ends[node]
        if len(inc) != 2 or inc[0] == inc[1]:
            return False
        a, b = chains[inc[0]], chains[inc[1]]
        if a.key() != b.key():
            return False
        # Flow into the node along a, then out of it along b, must agree.
        _, _, flow_a = _oriented(a, a.nodes[0] if a.nodes[-1] == node else a.nodes[-1])
        _, _, flow_b = _oriented(b, node)
        return flow_a == flow_b

    used = [False] * len(chains)
    merged: list[_Chain] = []

    def walk(start_node: int, first: int) -> _Chain:
        nodes, coords, flow = _oriented(chains[first], start_node)
        nodes, coords = list(nodes), list(coords)
        ways = list(chains[first].ways)
        used[first] = True
        current = first
        while through(nodes[-1]):
            nxt = next(i for i in ends[nodes[-1]] if i != current)
            if used[nxt]:
                break
            more_nodes, more_coords, _ = _oriented(chains[nxt], nodes[-1])
            nodes.extend(more_nodes[1:])
            coords.extend(more_coords[1:])
            ways.extend(w for w in chains[nxt].ways if w not in ways)
            used[nxt] = True
            current = nxt
        c = chains[first]  # every chain merged has its name, ref, roundabout and toll (key())
        return _Chain(nodes, coords, flow, c.way_id, c.highway, c.name, c.ref, c.junction,
                      c.maxspeed, ways, c.toll)

    for node, inc in ends.items():
        if through(node):
            continue
        for i in inc:
            if not used[i]:
                merged.append(walk(node, i))
    for i in range(len(chains)):  # closed rings of degree-two nodes: start anywhere
        if not used[i]:
            merged.append(walk(chains[i].nodes[0], i))
    return merged


def _geodesic_lengths(chains: list[_Chain]) -> np.ndarray:
    lon = np.concatenate([np.array([c[0] for c in ch.coords]) for ch in chains])
    lat = np.concatenate([np.array([c[1] for c in ch.coords]) for ch in chains])
    sizes = np.array([len(ch.coords) for ch in chains])
    return geodesic_lengths(lon, lat, sizes)


def geodesic_lengths(lon: np.ndarray, lat: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """The geodesic length (WGS84, metres) of each of the lines held end to end in ``lon`` and
    ``lat``, ``sizes`` positions each (two or more)."""
    starts = np.concatenate(([0], np.cumsum(sizes)[:-1]))
    _, _, dist = geod().inv(lon[:-1], lat[:-1], lon[1:], lat[1:])
    dist = np.concatenate((dist, [0.0]))
    last = starts + sizes - 1
    dist[last] = 0.0  # no step from one chain's last point to the next chain's first
    return np.add.reduceat(dist, starts)


def import_osm(path: str | Path, *, bbox: tuple[float, float, float, float] | None = None,
               all_components: bool = False, roads: str | None = None,
               highways: Sequence[str] | None = None, units: str | None = None
               ) -> tuple[dict[str, Any], ImportReport]:
    """Import the drivable roads of an OpenStreetMap extract as a network document.

    Parameters
    ----------
    path
        An ``.osm.pbf`` or ``.osm`` XML file.
    bbox
        ``(west, south, east, north)`` in degrees: keep only what lies inside (ways are cut at
        its edge).
    all_components
        Keep every component instead of the largest strongly connected one.
    roads
        A selection of ``ROADS`` by name (``"main"`` or ``"all"``); ``None`` is ``"all"``
        unless ``highways`` is given.
    highways
        The highway classes to keep, each one of ``DRIVABLE``, instead of ``roads``.
    units
        The network's ``metadata.units`` (one of ``UNITS``); ``None`` to take it from the
        extract's speed limits (see "Units" in the module docstring).

    Returns
    -------
    tuple of (dict, ImportReport)
        The GeoJSON network document (see the module docstring for what is kept and what each
        segment carries; write it with :func:`vpcro.formats.geojson.write_network_document`)
        and the counts of what was read, kept and dropped.

    Raises
    ------
    VpcroError
        When pyosmium is not installed, the file is missing or unreadable, the bbox is not
        W < E and S < N, ``roads`` and ``highways`` are both given, ``roads`` is unknown, a
        highway class is not drivable, ``units`` is not one of ``UNITS``, or no road of the
        chosen classes is left.
    """
    path, chosen, roads = check_arguments(path, bbox, roads, highways, units)
    report = ImportReport()
    chains = _merge_degree_two(_split_at_junctions(_read_ways(path, bbox, report, chosen)))
    if not chains:
        raise no_roads(path, bbox, chosen, roads)
    lengths = _geodesic_lengths(chains)

    directed: list[tuple[int, bool]] = []  # (chain index, reversed)
    for i, c in enumerate(chains):
        if c.direction >= 0:
            directed.append((i, False))
        if c.direction <= 0:
            directed.append((i, True))
    node_ids = sorted({n for c in chains for n in (c.nodes[0], c.nodes[-1])})
    index = {n: k for k, n in enumerate(node_ids)}
    tails = np.array([index[chains[i].nodes[-1 if r else 0]] for i, r in directed])
    heads = np.array([index[chains[i].nodes[0 if r else -1]] for i, r in directed])
    keep_node, keep_seg = kept_component(tails, heads, len(node_ids), all_components, report)

    features: list[dict[str, Any]] = []
    coords_of = {}
    for c in chains:
        coords_of[c.nodes[0]] = c.coords[0]
        coords_of[c.nodes[-1]] = c.coords[-1]
    for k, node in enumerate(node_ids):
        if keep_node[k]:
            lon, lat = coords_of[node]
            features.append({"type": "Feature", "properties": {"id": node},
                             "geometry": {"type": "Point", "coordinates": [lon, lat]}})
    counted_chains = set()
    for (i, rev), keep in zip(directed, keep_seg):
        if not keep:
            continue
        c = chains[i]
        nodes = c.nodes[::-1] if rev else c.nodes
        coords = c.coords[::-1] if rev else c.coords
        speed = c.maxspeed
        report.free_flow_defaulted += speed is None
        if i not in counted_chains:
            counted_chains.add(i)
            report.road_km += float(lengths[i]) / 1000.0
        props = {
            "from": nodes[0], "to": nodes[-1],
            # At least the shortest length a network may have, for co-located nodes.
            "length_m": max(round(float(lengths[i]), 3), SEGMENT_LENGTH_M.low),
            "traffic": DEFAULT_TRAFFIC[c.highway], "oneway": True, "two_way_road": c.direction == 0,
            "highway": c.highway, "name": c.name, "ref": c.ref, "osm_way_ids": c.ways,
            "osm_node_ids": nodes,
            "free_flow_kph": speed if speed is not None else DEFAULT_SPEED_KPH[c.highway],
            "free_flow_source": "maxspeed" if speed is not None else "default",
            **({"toll": True} if c.toll else {})}
        if c.junction:
            props["junction"] = c.junction
        features.append({"type": "Feature", "properties": props,
                         "geometry": {"type": "LineString",
                                      "coordinates": [list(p) for p in coords]}})
    report.nodes = int(keep_node.sum())
    report.segments = int(keep_seg.sum())
    tolled = sum(1 for f in features if f["properties"].get("toll") is True)
    doc = {"type": "FeatureCollection",
           "metadata": import_metadata(path, bbox, chosen, roads, tolled, report, units),
           "features": features}
    return doc, report


def kept_component(tails: np.ndarray, heads: np.ndarray, n: int, all_components: bool,
                   report: ImportReport) -> tuple[np.ndarray, np.ndarray]:
    """The nodes and directed segments kept: the largest strongly connected component's
    (counted in ``report``), or all of them with ``all_components``."""
    if all_components:
        return np.ones(n, dtype=bool), np.ones(len(tails), dtype=bool)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(len(tails)), (tails, heads)), shape=(n, n)).tocsr()
    count, labels = connected_components(graph, directed=True, connection="strong")
    largest = np.argmax(np.bincount(labels))
    keep_node = labels == largest
    keep_seg = keep_node[tails] & keep_node[heads]
    report.components_dropped = int(count - 1)
    report.nodes_dropped = int((~keep_node).sum())
    report.segments_dropped = int((~keep_seg).sum())
    return keep_node, keep_seg


def check_arguments(path: str | Path, bbox: tuple[float, float, float, float] | None,
                    roads: str | None, highways: Sequence[str] | None, units: str | None
                    ) -> tuple[Path, tuple[str, ...], str]:
    """An import's arguments checked (as :func:`import_osm` documents): the path, the highway
    classes kept and the name of the selection."""
    chosen, roads = _road_classes(roads, highways)
    if units is not None and units not in UNITS:
        raise VpcroError(f"units must be one of {', '.join(UNITS)}, got {units!r}")
    path = Path(path)
    if not path.is_file():
        raise VpcroError(f"{path}: no such OSM file")
    if bbox is not None:
        w, s, e, n = bbox
        if not (LONGITUDE_DEG.contains(w) and LONGITUDE_DEG.contains(e) and w < e
                and LATITUDE_DEG.contains(s) and LATITUDE_DEG.contains(n) and s < n):
            raise VpcroError(f"bbox must be W,S,E,N with W < E and S < N in degrees, got {bbox}")
    return path, chosen, roads


def no_roads(path: Path, bbox: tuple[float, float, float, float] | None,
             chosen: tuple[str, ...], roads: str) -> VpcroError:
    """The error of an import that found no road to keep."""
    return VpcroError(f"{path}: no drivable roads found"
                      + (f" of the classes {', '.join(chosen)}" if roads != "all" else "")
                      + (" inside the bbox" if bbox else ""))


def import_metadata(path: Path, bbox: tuple[float, float, float, float] | None,
                    chosen: tuple[str, ...], roads: str, tolled: int, report: ImportReport,
                    units: str | None) -> dict[str, Any]:
    """An imported network's ``metadata``: provenance, licence, what was kept and the report."""
    return {
        "name": path.name.split(".")[0],
        "source": f"OpenStreetMap extract {path.name}",
        "attribution": ATTRIBUTION,
        "licence": LICENCE,
        "imported_with": f"vpcro network import-osm (pyosmium "
                         f"{importlib.metadata.version('osmium')})",
        "bbox": list(bbox) if bbox else None,
        "highway_filter": ", ".join(chosen),
        "roads": roads,
        "traffic": "default by road class (motorway and trunk low, other roads average); "
                   "no traffic data applied",
        "tolls": f"toll: true on the {tolled} segments of ways tagged toll=yes or "
                 "toll:motorcar=yes (toll:motorcar=no overrides) in the OpenStreetMap extract",
        "import_report": report.lines(),
        **_units_metadata(units, report),
    }


def _count_speed_unit(value: str | None, report: ImportReport) -> None:
    """Tally what a way's ``maxspeed`` says of the country's unit of distance."""
    if not value:
        return
    first = value.split(";")[0].strip()
    zone = re.match(r"([A-Z]{2}):", first)
    if zone:
        if zone.group(1) in _MILES_COUNTRIES:
            report.maxspeed_mph += 1
        else:
            report.maxspeed_kmh += 1
    elif first.endswith("mph"):
        report.maxspeed_mph += parse_maxspeed(first) is not None
    else:
        report.maxspeed_kmh += parse_maxspeed(first) is not None


def _units_metadata(units: str | None, report: ImportReport) -> dict[str, str]:
    """The network's ``units`` and ``units_source`` (see "Units" in the module docstring)."""
    if units is not None:
        return {"units": units, "units_source": "given to the import"}
    mph, kmh = report.maxspeed_mph, report.maxspeed_kmh
    if not mph + kmh:
        return {}
    return {"units": "imperial" if mph > kmh else "metric",
            "units_source": f"the extract's speed limits: {mph} ways in mph, {kmh} in km/h"}


def _road_classes(roads: str | None, highways: Sequence[str] | None
                  ) -> tuple[tuple[str, ...], str]:
    """The highway classes to keep, in ``DRIVABLE``'s order, and what the metadata calls the
    selection (a ``ROADS`` name, or ``"custom"`` for a list)."""
    if highways is not None:
        if roads is not None:
            raise VpcroError("give roads or highways, not both")
        if isinstance(highways, str):  # a bare string would be taken letter by letter
            highways = (highways,)
        if not highways:
            raise VpcroError("highways must name at least one drivable class")
        for h in highways:
            if h not in DRIVABLE:
                raise VpcroError(f"highway {h!r} is not a drivable class (choose from "
                                 f"{', '.join(DRIVABLE)})")
        return tuple(h for h in DRIVABLE if h in highways), "custom"
    roads = "all" if roads is None else roads
    if roads not in ROADS:
        raise VpcroError(f"roads must be one of {', '.join(ROADS)}, got {roads!r}")
    return ROADS[roads], roads


def parse_highways(text: str) -> tuple[str, ...]:
    """Parse a highway list option.

    Parameters
    ----------
    text
        Comma-separated highway classes, e.g. ``primary,secondary``.

    Returns
    -------
    tuple of str
        The classes, as given.

    Raises
    ------
    VpcroError
        For an empty item, or a class that is not one of ``DRIVABLE``.
    """
    items = tuple(p.strip() for p in text.split(","))
    if not all(items):
        raise VpcroError(f"--highway must be comma-separated highway classes, got {text!r}")
    _road_classes(None, items)  # the same check, and message, as the library's
    return items


def parse_bbox(text: str) -> tuple[float, float, float, float]:
    """Parse a bbox option.

    Parameters
    ----------
    text
        ``W,S,E,N`` in degrees.

    Returns
    -------
    tuple of four floats

    Raises
    ------
    VpcroError
        Unless the text is four numbers separated by commas.
    """
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 4:
        raise VpcroError(f"bbox must be four numbers W,S,E,N, got {text!r}")
    return values  # type: ignore[return-value]
