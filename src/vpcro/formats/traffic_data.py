"""Apply traffic data to a network: observed speeds or classes, per segment and time bin.

Data sources
------------
- A CSV keyed by segment (columns ``from,to``: node ids) or by OpenStreetMap way
  (``osm_way_id``: every segment of that way, both directions), with either ``traffic``
  (``low|average|heavy``) or ``speed_kph`` (observed mean speed). Optional ``begin,end``
  (``HH:MM``) give each row's time bin.
- SUMO edge data (the ``edgeData``/meanData XML that SUMO writes: ``interval`` elements with
  ``edge`` children carrying ``speed`` in m/s and ``sampledSeconds``), read with sumolib, with
  the SUMO network it was simulated on. A SUMO edge is matched to the vpcro segment whose
  ``osm_node_ids`` (written by ``vpcro network import-osm``) contain the edge's from- and
  to-junction ids in driving order with no other SUMO junction between them; netconvert keeps
  OSM node ids as junction ids when junctions are not joined. A segment's speed is its matched
  length over the summed travel time of its matched edges; SUMO edges that match no segment
  (internal edges, parts of the map the network dropped) are counted and skipped.

Classes from speeds
-------------------
A segment's class comes from the ratio of its observed speed to its free-flow speed
(``free_flow_kph``, from the OSM ``maxspeed`` or the road-class default), like a traffic map's
green / amber / red: ratio ``>= 0.75`` low, ``>= 0.5`` average, else heavy (thresholds
configurable).

Time bins
---------
Every bin's speed is kept on the segment (``observed_kph_by_bin``). The class comes from the bins
inside ``period`` (``HH:MM-HH:MM``): speeds are averaged (SUMO: weighted by sampled seconds),
classes take the most frequent (on a tie the heavier). Data with several bins needs a period.
Segments without data keep their class (or take ``default_class``) and are counted.

Named periods
-------------
With ``as_period`` the classes are stored as that named traffic period (the network format's
``metadata.traffic_periods`` and each segment's ``traffic_by_period``, see
:mod:`vpcro.formats.geojson`), added to the network's periods or replacing the one of that
name, and ``traffic`` is left as it is, unless the period is the network's first (its default),
whose classes ``traffic`` always holds. A segment without data in the period has no class for it
(it keeps its ``traffic`` there) unless ``default_class`` is given. Without ``as_period``, the
classes are the default period's: ``traffic`` and the default's ``traffic_by_period`` entry.
"""

from __future__ import annotations

import math
import re
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._checks import OBSERVED_SPEED_KPH, ROAD_SPEED_KPH, shown

#: The speed a standing queue (SUMO mean speed 0 with vehicles on the edge) is counted at:
#: 0.01 km/h, far below the heavy threshold at any free-flow speed in range.
STANDING_MPS = 0.01 / 3.6
from .._errors import VpcroError
from .._io import read_csv
from ..core.network import Network
from ..core.traffic import CLASSES

#: Speed / free-flow ratios at or above which a segment is low, else average; below the
#: second, heavy.
DEFAULT_THRESHOLDS = (0.75, 0.5)
_TIME = re.compile(r"^([01]?[0-9]|2[0-4]):([0-5][0-9])(?::([0-5][0-9]))?$")

Bin = tuple[int, int]  # seconds since midnight, [begin, end)
#: What a named traffic period may be called: short, and safe in file names and URLs.
PERIOD_NAME = re.compile(r"^[a-z0-9-]{1,40}$")


def parse_clock(text: str, where: str) -> int:
    """Seconds since midnight of a clock time.

    Parameters
    ----------
    text
        ``HH:MM`` or ``HH:MM:SS``; ``24:00`` is the end of the day.
    where
        What the message calls the value, e.g. ``"traffic.csv: row 3: begin"``.

    Returns
    -------
    int

    Raises
    ------
    VpcroError
        For anything else, or a time after 24:00.
    """
    m = _TIME.match(text.strip())
    seconds = (int(m.group(1)) * 3600 + int(m.group(2)) * 60 + int(m.group(3) or 0)) if m else -1
    if not 0 <= seconds <= 86400:  # the pattern alone lets 24:01 to 24:59 through
        raise VpcroError(f"{where}: time must be HH:MM, got {shown(text)}")
    return seconds


def format_bin(b: Bin) -> str:
    """A time bin for a person.

    Parameters
    ----------
    b
        ``(begin, end)`` in seconds since midnight.

    Returns
    -------
    str
        ``HH:MM-HH:MM``.
    """
    return "-".join(f"{t // 3600:02d}:{t % 3600 // 60:02d}" for t in b)


def parse_period(text: str) -> Bin:
    """Parse a period option.

    Parameters
    ----------
    text
        ``HH:MM-HH:MM``.

    Returns
    -------
    tuple of (int, int)
        Begin and end in seconds since midnight.

    Raises
    ------
    VpcroError
        Unless the text is two clock times, the second after the first.
    """
    parts = text.split("-")
    if len(parts) != 2:
        raise VpcroError(f"period must be HH:MM-HH:MM, got {shown(text)}")
    begin, end = (parse_clock(p, "period") for p in parts)
    if end <= begin:
        raise VpcroError(f"period must end after it begins, got {shown(text)}")
    return begin, end


@dataclass
class Observations:
    """What traffic data says about each segment of a network.

    Attributes
    ----------
    source
        The data file's name, for messages and metadata.
    kind
        ``"speed"`` (values in km/h) or ``"class"`` (values in ``CLASSES``).
    by_segment
        Segment index -> ``(bin or None, value, weight)`` entries.
    unmatched
        Data records that matched no segment (SUMO only; every CSV row must match).
    """

    source: str
    kind: str  # "speed" or "class"
    by_segment: dict[int, list[tuple[Bin | None, Any, float]]] = field(
        default_factory=lambda: defaultdict(list))
    unmatched: int = 0

    def __repr__(self) -> str:
        return (f"Observations({self.source!r}, kind={self.kind!r}, "
                f"{len(self.by_segment)} segments, {len(self.bins())} bins, "
                f"unmatched={self.unmatched})")

    def bins(self) -> list[Bin]:
        """The time bins the data has, in order."""
        return sorted({b for obs in self.by_segment.values() for b, _, _ in obs if b is not None})


def _segment_lookup(net: Network) -> dict[tuple[Any, Any], list[int]]:
    pairs: dict[tuple[Any, Any], list[int]] = defaultdict(list)
    for s in range(net.n_segments):
        pairs[(net.node_ids[int(net.tail[s])], net.node_ids[int(net.head[s])])].append(s)
    return pairs


def _way_lookup(net: Network) -> dict[int, list[int]]:
    ways: dict[int, list[int]] = defaultdict(list)
    for s in range(net.n_segments):
        for w in net.segment_properties(s).get("osm_way_ids") or ():
            ways[int(w)].append(s)
    return ways


def read_traffic_csv(path: str | Path, net: Network) -> Observations:
    """Read a traffic CSV keyed by segment or by OSM way.

    Parameters
    ----------
    path
        The CSV (see the module docstring for its columns).
    net
        The network it describes; every row must match one of its segments.

    Returns
    -------
    Observations

    Raises
    ------
    VpcroError
        For a file that cannot be read, a header without the key or value columns, and the
        first bad row (named by its line).
    """
    path = Path(path)
    header, rows = read_csv(path, "traffic data")
    by_pair = "from" in header and "to" in header
    by_way = "osm_way_id" in header
    if by_pair == by_way:
        raise VpcroError(f"{path}: key the rows by columns 'from,to' or by 'osm_way_id' "
                         f"(one of them), header has {','.join(header)}")
    if ("speed_kph" in header) == ("traffic" in header):
        raise VpcroError(f"{path}: give column 'speed_kph' or 'traffic' (one of them)")
    timed = "begin" in header or "end" in header
    if timed and not ("begin" in header and "end" in header):
        raise VpcroError(f"{path}: time bins need both columns 'begin' and 'end'")
    obs = Observations(source=path.name, kind="speed" if "speed_kph" in header else "class")
    pairs = _segment_lookup(net) if by_pair else None
    ways = _way_lookup(net) if by_way else None
    for line, row in enumerate(rows, start=2):
        where = f"{path}: row {line}"
        if by_pair:
            try:
                u = net.node_ids[net.node_index(row["from"])]
                v = net.node_ids[net.node_index(row["to"])]
            except VpcroError as exc:
                raise VpcroError(f"{where}: {exc}") from None
            segs = pairs.get((u, v))
            if not segs:
                raise VpcroError(f"{where}: no segment from {shown(row['from'])} to "
                                 f"{shown(row['to'])}")
        else:
            try:
                way = int(row["osm_way_id"])
            except ValueError:
                raise VpcroError(f"{where}: osm_way_id must be an integer, got "
                                 f"{shown(row['osm_way_id'])}") from None
            segs = ways.get(way)
            if not segs:
                raise VpcroError(f"{where}: osm_way_id {way} is on no segment of the network")
        if obs.kind == "speed":
            try:
                value: Any = float(row["speed_kph"])
            except ValueError:
                value = row["speed_kph"]  # not a number: refused below, as written
            if not OBSERVED_SPEED_KPH.contains(value):
                raise VpcroError(f"{where}: speed_kph must be {OBSERVED_SPEED_KPH.describe()}, "
                                 f"got {shown(row['speed_kph'])}")
        else:
            value = row["traffic"]
            if value not in CLASSES:
                raise VpcroError(f"{where}: traffic must be one of {', '.join(CLASSES)}, got "
                                 f"{shown(value)}")
        b = None
        if timed:
            b = (parse_clock(row["begin"], f"{where}: begin"), parse_clock(row["end"], f"{where}: end"))
            if b[1] <= b[0]:
                raise VpcroError(f"{where}: end must be after begin")
        for s in segs:
            obs.by_segment[s].append((b, value, 1.0))
    if not rows:
        raise VpcroError(f"{path}: no data rows")
    return obs


@dataclass(frozen=True)
class SumoMatch:
    """Which vpcro segment each SUMO edge runs along (see the module docstring).

    Attributes
    ----------
    edges
        SUMO edge id -> ``(segment, length_m, first, last)``: the segment, the edge's length,
        and the positions of its from- and to-junction in the segment's ``osm_node_ids``.
    unmatched
        How many SUMO edges match no segment.
    """

    edges: dict[str, tuple[int, float, int, int]]
    unmatched: int

    def segment_edges(self) -> dict[int, list[str]]:
        """Each matched segment's SUMO edges in driving order.

        Returns
        -------
        dict of int to list of str
            Segment index -> edge ids, by their position along the segment.
        """
        chains: dict[int, list[tuple[int, str]]] = defaultdict(list)
        for edge_id, (s, _, first, _) in self.edges.items():
            chains[s].append((first, edge_id))
        return {s: [e for _, e in sorted(chain)] for s, chain in chains.items()}


def read_sumo_net(sumo_net: str | Path) -> Any:
    """Read a SUMO network with sumolib (no internal edges).

    Parameters
    ----------
    sumo_net
        The SUMO network (``.net.xml``, or ``.net.xml.gz``).

    Returns
    -------
    sumolib.net.Net

    Raises
    ------
    VpcroError
        When sumolib is not installed, or the file is missing or not a SUMO network.
    """
    try:
        import sumolib
    except ImportError:
        raise VpcroError("reading SUMO data needs sumolib: pip install 'vpcro[sumo]'") from None
    sumo_net = Path(sumo_net)
    if not sumo_net.is_file():
        raise VpcroError(f"{sumo_net}: no such file")
    try:
        return sumolib.net.readNet(str(sumo_net), withInternal=False)
    except Exception as exc:  # sumolib raises whatever its XML parser raises
        raise VpcroError(f"{sumo_net}: not a readable SUMO network: {exc}") from None


def match_sumo_edges(snet: Any, net: Network, *, by_way: bool = False) -> SumoMatch:
    """Match a SUMO network's edges to a network's segments by their OSM junction ids.

    Parameters
    ----------
    snet
        A SUMO network (:func:`read_sumo_net`).
    net
        A network imported with ``vpcro network import-osm`` (its segments'
        ``osm_node_ids``).
    by_way
        Where several segments run between an edge's junctions (parallel roads: a split
        carriageway, a slip road beside its main road, the two halves of a closed way), match
        the edge to the one on its own OSM way (netconvert names an edge after its way:
        ``[-]WAY[#PART]``), then to the one with the fewest OSM nodes between the junctions,
        then to the one its middle lies closest to. Without it, to the one with the fewest
        OSM nodes between the junctions, the first in the network on a tie (how ``vpcro
        traffic apply`` has always matched: its results stay as they were).

    Returns
    -------
    SumoMatch

    Raises
    ------
    VpcroError
        When the network's segments have no ``osm_node_ids``.
    """
    # Where each OSM node sits on each segment, in driving order.
    position: dict[str, list[tuple[int, int]]] = defaultdict(list)
    nodes_of: list[list[Any]] = []
    for s in range(net.n_segments):
        nodes = net.segment_properties(s).get("osm_node_ids") or ()
        nodes_of.append(list(nodes))
        for k, node in enumerate(nodes):
            position[str(node)].append((s, k))
    if not position:
        raise VpcroError(f"{net.source}: segments have no osm_node_ids (import the network "
                         f"with 'vpcro network import-osm' to match SUMO data)")
    edges: dict[str, tuple[int, float, int, int]] = {}
    unmatched = 0
    junctions = {node.getID() for node in snet.getNodes()}
    geo = snet if by_way and snet.hasGeoProj() else None
    for edge in snet.getEdges():
        a, b = edge.getFromNode().getID(), edge.getToNode().getID()
        at_b = dict(position.get(b, ()))
        # A SUMO edge joins two junctions with none between them: a segment that passes another
        # junction between a and b runs along a different road from a to b.
        found = []
        for s, k in position.get(a, ()):
            j = at_b.get(s, -1)
            if j > k and not any(str(n) in junctions for n in nodes_of[s][k + 1:j]):
                found.append((j - k, s, k, j))
        if not found:
            unmatched += 1
            continue
        if by_way and len(found) > 1:
            found = [(other, span, off, s, k, j) for span, s, k, j in found
                     for other, off in [_way_and_place(edge, net, s, geo)]]
        # min is stable: on a tie, the first in the network, as always.
        *_, s, k, j = min(found, key=lambda c: c[:-3])
        edges[edge.getID()] = (s, edge.getLength(), k, j)
    return SumoMatch(edges, unmatched)


def _way_and_place(edge: Any, net: Network, s: int, geo: Any) -> tuple[bool, float]:
    """How well a SUMO edge fits a segment it might run along: whether it is on another OSM
    way than the segment (netconvert names an edge ``[-]WAY[#PART]...`` after its way), and
    how far (degrees) its middle lies from the segment's nearest point (``geo``: the SUMO
    network, when it has a geographic projection; else 0)."""
    m = re.match(r"^-?(\d+)(?:$|[#._-])", edge.getID())
    ways = [str(w) for w in net.segment_properties(s).get("osm_way_ids") or ()]
    other_way = m is None or m.group(1) not in ways
    if geo is None:
        return other_way, 0.0
    from sumolib import geomhelper

    shape = edge.getShape()
    x, y = geomhelper.positionAtShapeOffset(shape, geomhelper.polyLength(shape) / 2)
    lon, lat = geo.convertXY2LonLat(x, y)
    coords, start = net.segment_coordinates()
    pts = coords[start[s]:start[s + 1], :2]
    return other_way, float(np.min(np.hypot(pts[:, 0] - lon, (pts[:, 1] - lat))))


def read_sumo_edgedata(path: str | Path, sumo_net: str | Path, net: Network, *,
                       match: SumoMatch | None = None) -> Observations:
    """Read SUMO edge data and match its edges to the network's segments.

    Parameters
    ----------
    path
        SUMO ``edgeData`` (meanData) XML.
    sumo_net
        The SUMO network (``.net.xml``) the data was simulated on.
    net
        A network imported with ``vpcro network import-osm`` (its segments' ``osm_node_ids``
        are what SUMO edges are matched by; see the module docstring).
    match
        The SUMO network's edges matched to ``net`` (:func:`match_sumo_edges`), when already
        made: ``sumo_net`` is then not read again.

    Returns
    -------
    Observations
        Speeds per segment and bin, weighted by sampled seconds; ``unmatched`` counts the SUMO
        edges that match no segment.

    Raises
    ------
    VpcroError
        When sumolib is not installed, a file is missing or unreadable, the network has no
        ``osm_node_ids``, or no edge speed matches the network.
    """
    try:
        import sumolib
    except ImportError:
        raise VpcroError("reading SUMO data needs sumolib: pip install 'vpcro[sumo]'") from None
    path, sumo_net = Path(path), Path(sumo_net)
    if not path.is_file():
        raise VpcroError(f"{path}: no such file")
    if match is None:
        match = match_sumo_edges(read_sumo_net(sumo_net), net)
    edge_match = match.edges

    obs = Observations(source=path.name, kind="speed", unmatched=match.unmatched)
    # Per segment and bin: matched length and travel time, and sampled seconds as the weight.
    acc: dict[tuple[int, Bin], list[float]] = defaultdict(lambda: [0.0, 0.0, 0.0])
    try:
        for interval in sumolib.xml.parse(str(path), "interval"):
            b = (int(round(float(interval.begin))), int(round(float(interval.end))))
            for edge in interval.getChild("edge") if interval.hasChild("edge") else ():
                hit = edge_match.get(edge.id)
                speed = getattr(edge, "speed", None)
                if hit is None or speed is None:
                    continue
                speed = float(speed)
                sampled = float(getattr(edge, "sampledSeconds", 0) or 0)
                if sampled == 0:
                    continue  # no vehicle on the edge in the interval: no speed to use
                # SUMO writes m/s; 0 with vehicles on the edge is a standing queue, a speed
                # outside the range a broken file.
                OBSERVED_SPEED_KPH.check(3.6 * speed, f"{path}: interval {format_bin(b)}: edge "
                                                      f"{shown(edge.id)}: speed (in km/h)")
                if not 0 < sampled < math.inf:
                    raise VpcroError(f"{path}: interval {format_bin(b)}: edge {shown(edge.id)}: "
                                     f"sampledSeconds must be a positive number, got "
                                     f"{shown(sampled)}")
                s, length = hit[0], hit[1]
                a = acc[(s, b)]
                a[0] += length
                # A standing queue's time over the edge is unbounded: counted at a crawl, which
                # is heavy traffic at any free-flow speed, and keeps every figure finite.
                a[1] += length / max(speed, STANDING_MPS)
                a[2] += sampled
    except VpcroError:
        raise
    except Exception as exc:
        raise VpcroError(f"{path}: not readable SUMO edge data: {exc}") from None
    if not acc:
        raise VpcroError(f"{path}: no edge speeds that match the network")
    for (s, b), (length, seconds, sampled) in acc.items():
        obs.by_segment[s].append((b, 3.6 * length / seconds, sampled))
    return obs


def in_period(b: Bin | None, period: Bin | None) -> bool:
    """Whether a data entry's bin counts for a period (an entry without a bin, or no period,
    always does)."""
    return b is None or period is None or (period[0] <= b[0] and b[1] <= period[1])


def period_speed(entries: list[tuple[Bin | None, Any, float]], period: Bin | None
                 ) -> float | None:
    """A segment's observed speed in a period: its bins' speeds inside the period, averaged
    by their weights (SUMO: sampled seconds); None without data there."""
    chosen = [(v, w) for b, v, w in entries if in_period(b, period)]
    if not chosen:
        return None
    return sum(v * w for v, w in chosen) / sum(w for _, w in chosen)


@dataclass
class ApplyReport:
    """Counts of what applying traffic data did: segments with and without data, segments by
    class afterwards, and data records that matched no segment."""

    observed: int = 0
    defaulted: int = 0
    by_class: Counter = field(default_factory=Counter)
    unmatched_records: int = 0

    def lines(self) -> list[str]:
        """The report as lines for a person (and for the network's metadata)."""
        shares = ", ".join(f"{c} {self.by_class[c]}" for c in CLASSES)
        return [f"segments with data: {self.observed}; without data (kept their class or the "
                f"default): {self.defaulted}", f"segments by class: {shares}"] + (
            [f"data records matching no segment (skipped): {self.unmatched_records}"]
            if self.unmatched_records else [])


def classify_speed(speed_kph: float, free_flow_kph: float, *,
                   thresholds: tuple[float, float] = DEFAULT_THRESHOLDS) -> str:
    """The traffic class of an observed speed.

    Parameters
    ----------
    speed_kph, free_flow_kph
        Observed and free-flow speed, in one unit (km/h on a network).
    thresholds
        The ratios at or above which traffic is low, else average; below the second, heavy.

    Returns
    -------
    str
        ``"low"``, ``"average"`` or ``"heavy"``.
    """
    ratio = speed_kph / free_flow_kph
    return "low" if ratio >= thresholds[0] else "average" if ratio >= thresholds[1] else "heavy"


def apply_traffic(doc: dict[str, Any], net: Network, obs: Observations, *,
                  period: Bin | None = None, thresholds: tuple[float, float] = DEFAULT_THRESHOLDS,
                  default_class: str | None = None, free_flow_kph: float | None = None,
                  as_period: str | None = None, period_description: str | None = None
                  ) -> tuple[dict[str, Any], ApplyReport]:
    """Apply traffic data to a network document.

    Parameters
    ----------
    doc, net
        The network document and the network loaded from it
        (:func:`vpcro.formats.geojson.load_network_document`).
    obs
        The data, from :func:`read_traffic_csv` or :func:`read_sumo_edgedata`.
    period
        The bin ``(begin, end)`` in seconds whose data counts (:func:`parse_period`); needed
        when the data has several bins.
    thresholds
        As for :func:`classify_speed`.
    default_class
        The class of segments without data; ``None`` keeps their class.
    free_flow_kph
        The free-flow speed of segments without a ``free_flow_kph`` property.
    as_period
        Store the classes as this named traffic period (see "Named periods" in the module
        docstring) instead of as ``traffic``; needs ``period``, which becomes its begin and end.
    period_description
        The named period's description.

    Returns
    -------
    tuple of (dict, ApplyReport)
        A copy of ``doc`` with each segment's class, observed speed and ``traffic_source`` (with
        ``as_period``: its class in the period), and the provenance in its metadata; a two-way
        feature whose directions get different traffic becomes two one-way features.

    Raises
    ------
    VpcroError
        For bad thresholds or default class, a ``free_flow_kph`` (argument or property) outside
        ``_checks.ROAD_SPEED_KPH``, data with several bins and no period, a period with no bin
        inside, a segment with speed data but no free-flow speed, and an ``as_period`` without
        ``period`` or with a name that is not 1 to 40 of ``a-z``, ``0-9`` and ``-``.
    """
    if free_flow_kph is not None:
        ROAD_SPEED_KPH.check(free_flow_kph, "free_flow_kph")
    if not (1 > thresholds[0] > thresholds[1] > 0):
        raise VpcroError(f"thresholds must be two ratios with 1 > low > average > 0, got "
                         f"{thresholds}")
    if default_class is not None and default_class not in CLASSES:
        raise VpcroError(f"default class must be one of {', '.join(CLASSES)}, got "
                         f"{shown(default_class)}")
    if as_period is not None:
        if not isinstance(as_period, str) or not PERIOD_NAME.match(as_period):
            raise VpcroError(f"a period's name must be 1 to 40 of a-z, 0-9 and -, got "
                             f"{shown(as_period)}")
        if period is None:
            raise VpcroError(f"storing traffic as period {as_period} needs its time: give "
                             f"--period HH:MM-HH:MM")
    bins = obs.bins()
    if period is None and len(bins) > 1:
        raise VpcroError(f"{obs.source} has {len(bins)} time bins ({format_bin(bins[0])} to "
                         f"{format_bin(bins[-1])}); choose one with --period HH:MM-HH:MM")
    if period is not None and bins and not any(period[0] <= b[0] and b[1] <= period[1]
                                               for b in bins):
        raise VpcroError(f"{obs.source} has no time bin inside {format_bin(period)} (bins: "
                         f"{', '.join(format_bin(b) for b in bins[:8])}"
                         f"{', ...' if len(bins) > 8 else ''})")
    report = ApplyReport(unmatched_records=obs.unmatched)
    new_props: list[dict[str, Any]] = []
    for s in range(net.n_segments):
        props: dict[str, Any] = {}
        entries = obs.by_segment.get(s, [])
        chosen = [(v, w) for b, v, w in entries if in_period(b, period)]
        if obs.kind == "speed" and entries:
            props["observed_kph_by_bin"] = {format_bin(b): round(v, 3) for b, v, _ in entries
                                            if b is not None} or None
        if chosen:
            if obs.kind == "speed":
                speed = period_speed(entries, period)
                free = net.segment_properties(s).get("free_flow_kph", free_flow_kph)
                if free is None:
                    raise VpcroError(f"{net.source}: feature {int(net.feature[s])}: "
                                     f"properties.free_flow_kph is missing; give "
                                     f"--free-flow-kph")
                ROAD_SPEED_KPH.check(free, f"{net.source}: feature {int(net.feature[s])}: "
                                           f"properties.free_flow_kph")
                props.update(traffic=classify_speed(speed, free, thresholds=thresholds),
                             observed_speed_kph=round(speed, 3),
                             speed_ratio=round(speed / free, 4))
            else:
                counts = Counter(v for v, _ in chosen)
                props["traffic"] = max(CLASSES, key=lambda c: (counts[c], CLASSES.index(c)))
            props["traffic_source"] = "observed"
            report.observed += 1
        else:
            if default_class is not None:
                props["traffic"] = default_class
            props["traffic_source"] = "default"
            report.defaulted += 1
        new_props.append({k: v for k, v in props.items() if v is not None})
    for s in range(net.n_segments):
        report.by_class[CLASSES[int(net.traffic[s])] if "traffic" not in new_props[s]
                        else new_props[s]["traffic"]] += 1
    metadata = dict(doc.get("metadata") or {})
    if as_period is not None:
        new_props, is_default = _as_period(doc, net, new_props, metadata, as_period, period,
                                           period_description)
    elif metadata.get("traffic_periods"):
        # traffic is the default period's class, and its traffic_by_period entry must agree.
        default = metadata["traffic_periods"][0]["name"]
        for s, props in enumerate(new_props):
            old = doc["features"][int(net.feature[s])]["properties"].get("traffic_by_period")
            if "traffic" in props and isinstance(old, dict) and default in old:
                props["traffic_by_period"] = {**old, default: props["traffic"]}

    features = list(doc["features"])
    out_features: list[dict[str, Any]] = []
    by_feature: dict[int, list[int]] = defaultdict(list)
    for s in range(net.n_segments):
        by_feature[int(net.feature[s])].append(s)
    for i, feat in enumerate(features):
        segs = by_feature.get(i)
        if not segs:
            out_features.append(feat)
            continue
        segs.sort(key=lambda s: bool(net.reversed[s]))
        variants = [new_props[s] for s in segs]
        if len(segs) == 1 or variants[0] == variants[1]:
            props = _without_empty_periods({**feat["properties"], **variants[0]})
            out_features.append({**feat, "properties": props})
        else:
            for s, extra in zip(segs, variants):
                props = _without_empty_periods({**feat["properties"], **extra, "oneway": True})
                geom = dict(feat["geometry"])
                if net.reversed[s]:
                    props["from"], props["to"] = feat["properties"]["to"], feat["properties"]["from"]
                    if isinstance(props.get("osm_node_ids"), list):
                        props["osm_node_ids"] = props["osm_node_ids"][::-1]
                    geom["coordinates"] = list(reversed(geom["coordinates"]))
                out_features.append({**feat, "properties": props, "geometry": geom})
    applied = {"source": obs.source, "kind": obs.kind,
               "period": format_bin(period) if period else None,
               "thresholds": {"low_at_least": thresholds[0], "average_at_least": thresholds[1]}
               if obs.kind == "speed" else None,
               "report": report.lines()}
    applied = {k: v for k, v in applied.items() if v is not None}
    how = (f"speed / free-flow ratio >= {thresholds[0]:g} low, >= {thresholds[1]:g} average, "
           f"else heavy" if obs.kind == "speed" else "classes as given")
    said = (f"from {obs.source}" + (f", {format_bin(period)}" if period else "") + f" ({how}); "
            f"{report.defaulted} segments without data kept their class"
            + (f" or took {default_class}" if default_class else ""))
    if as_period is not None:
        # The period's own "traffic" line, which a network loaded in this period shows as its
        # traffic (vpcro.formats.geojson).
        metadata["traffic_data_by_period"] = {**(metadata.get("traffic_data_by_period") or {}),
                                              as_period: {**applied, "traffic": said}}
        if not is_default:  # traffic and its provenance stay the default period's
            return {**doc, "metadata": metadata, "features": out_features}, report
    else:
        metadata["traffic_data"] = applied
    metadata["traffic"] = said
    return {**doc, "metadata": metadata, "features": out_features}, report


def _as_period(doc: dict[str, Any], net: Network, new_props: list[dict[str, Any]],
               metadata: dict[str, Any], name: str, period: Bin,
               description: str | None) -> tuple[list[dict[str, Any]], bool]:
    """Turn each segment's new properties into its class in period ``name`` and add the period
    to ``metadata`` (in place); also say whether it is the default (first) period."""
    begin, end = format_bin(period).split("-")
    entry = {"name": name, "begin": begin, "end": end,
             **({"description": description} if description else {})}
    periods = [dict(p) for p in metadata.get("traffic_periods") or () if isinstance(p, dict)]
    names = [p.get("name") for p in periods]
    if name in names:  # replaced where it stands, so a replaced default stays the default
        periods[names.index(name)] = entry
    else:
        periods.append(entry)
    metadata["traffic_periods"] = periods
    is_default = periods[0]["name"] == name
    features = doc["features"]
    out = []
    for s, props in enumerate(new_props):
        old = features[int(net.feature[s])]["properties"].get("traffic_by_period")
        # Replacing a period replaces all of its classes: a class from before is dropped.
        by_period = {k: v for k, v in (old if isinstance(old, dict) else {}).items() if k != name}
        if "traffic" in props:
            by_period[name] = props["traffic"]
        # None (no class in any period) drops the property when the feature is rebuilt.
        extra: dict[str, Any] = {"traffic_by_period": by_period or None}
        if is_default and "traffic" in props:
            extra["traffic"] = props["traffic"]
        out.append(extra)
    return out, is_default


def _without_empty_periods(props: dict[str, Any]) -> dict[str, Any]:
    if "traffic_by_period" in props and props["traffic_by_period"] is None:
        del props["traffic_by_period"]
    return props
