"""A route a driver can follow: its turn list (manoeuvre, street, distance), from the network's
street names and segment geometry.

Streets
-------
A segment's ``name`` and ``ref`` may each hold several, separated by ";" (OpenStreetMap's
multiple values, ``IC 1;IC 23``, or the names of the ways one segment was merged from,
``Rua A; Rua B``): each is split there, and each part is kept once. A turn's ``name`` is its
names joined with " / " (``Rua A / Rua B``), its ``ref`` its refs joined the same way. Its
street, as OSRM's instruction texts give a way: the name and the first ref, ``Via Norte
(N 13)``, but the first ref alone on a motorway (``A 28``, when it holds a digit); the name
alone, or the first ref alone, when there is only one; else what the road is, by its class
(``ROAD_CLASSES``: "the motorway link"), or "an unnamed road". The texts are held once, in a
table; each segment holds indices into it (``Streets``), never a Python object of its own. A
segment is on a roundabout when its ``junction`` is ``roundabout`` or ``circular``.

Manoeuvres
----------
At each node where a route goes from segment ``a`` onto segment ``b``, the turn angle is the
bearing leaving the node along ``b`` less the bearing arriving along ``a``, in (-180, 180]
degrees, positive to the right. A bearing is taken from the node to the first point of the
segment's geometry at least ``BEARING_REACH_M`` away (the far end if none is), so that a
kink of a metre at the junction does not decide it. The manoeuvre by the angle's size:
under ``STRAIGHT_DEG`` continue, under ``SLIGHT_DEG`` slight, under ``SHARP_DEG`` left or
right, under ``UTURN_DEG`` sharp, else a U-turn.

Consecutive segments are one instruction while they are on the same street and the route
either goes straight on (continue), or has no other way to go there (a bend, not a turn: the
node has no other exit but back), or bends slightly where no other way goes on ahead (the
other ways are turns off it).

A fork is a node where the route's way and another way on (not back) both leave under
``SLIGHT_DEG`` of straight on; but not where the route goes straight on (under
``STRAIGHT_DEG``) and every other way bends off, nor where the route bends off onto another
street while its street goes on straight ahead (a slight turn off it). At a fork the
manoeuvre is "keep-left" or "keep-right" (the route's way is left or right of every other way
of the fork) or "keep-straight" (between them), as OSRM's guidance says it: "Keep right to
stay on EN 105" on the same street, "Keep right onto the motorway link" onto another. A turn
at a junction that stays on the same street says so: "Turn left to stay on Rua X" ("Make a
U-turn on Rua X").

Segments are on the same street while their street is said alike (``A 41`` on a motorway,
whatever its name), or they share a name (of the names every segment of the instruction so
far has); where either has none, while they share a ref;
where neither has a name or a ref, while their road class is the same. So a change of ref on
a named street, or a segment that also bears the next street's name, is no new instruction. A
change of street is always an instruction, "continue" when straight on. Entering a roundabout
is one instruction, "roundabout", with the number of the exit taken (the exits passed are
counted at the roundabout's nodes that have a way out), and it covers the roundabout and the
street it leaves by; a route that sets out on a roundabout goes round it in its first
instruction, and leaves it by "exit-roundabout". Each instruction's distance is what
is driven from it to the next, so that they add up to the route's length; the last is
"arrive", of no distance, on the street of the route's last segment.

Units
-----
``metric``: under 1 km, metres rounded to the nearest 10 m (whole metres under 10 m); else
kilometres to one decimal. ``imperial``: under 0.1 mi, feet rounded to the nearest 10 ft (whole
feet under 10 ft); else miles to one decimal. A network's own ``metadata.units`` is its
default, else imperial (the paper's units).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np

from .._errors import VpcroError
from .network import Network
from .traffic import METRES_PER_MILE

#: The unit systems a turn list can be given in.
UNITS: tuple[str, ...] = ("metric", "imperial")
#: The units of a network that says nothing of its own: the paper's.
DEFAULT_UNITS = "imperial"
#: Turn angles (degrees, either side) below which a manoeuvre is straight on, slight, plain
#: and sharp; at or above ``UTURN_DEG`` it is a U-turn.
STRAIGHT_DEG, SLIGHT_DEG, SHARP_DEG, UTURN_DEG = 20.0, 45.0, 120.0, 165.0
#: How far from a junction (metres along the segment) its bearing is taken.
BEARING_REACH_M = 15.0
#: Every manoeuvre a turn list may hold.
MANOEUVRES: tuple[str, ...] = (
    "depart", "continue", "slight-left", "left", "sharp-left", "slight-right", "right",
    "sharp-right", "uturn", "roundabout", "exit-roundabout", "keep-left", "keep-straight",
    "keep-right", "arrive")

#: What an unnamed road without a ref is called, by its OSM ``highway`` class (any other class
#: is "the" and its class, "an unnamed road" when it has none).
ROAD_CLASSES: dict[str, str] = {
    "motorway": "the motorway", "motorway_link": "the motorway link",
    "trunk": "the trunk road", "trunk_link": "the trunk road link",
    "primary": "the primary road", "primary_link": "the primary road link",
    "secondary": "the secondary road", "secondary_link": "the secondary road link",
    "tertiary": "the tertiary road", "tertiary_link": "the tertiary road link",
    "unclassified": "the minor road", "residential": "the residential street",
    "living_street": "the living street", "service": "the service road", "road": "the road"}
UNNAMED = "an unnamed road"

_ROUNDABOUT = ("roundabout", "circular")
_FEET_PER_METRE = 1 / 0.3048
_EARTH_RADIUS_M = 6_371_008.8
# The manoeuvre of each angle band (searchsorted over the thresholds), left and right.
_KIND_BY_CODE = (("continue", "continue"), ("slight-left", "slight-right"), ("left", "right"),
                 ("sharp-left", "sharp-right"), ("uturn", "uturn"))
_COMPASS = ("north", "northeast", "east", "southeast", "south", "southwest", "west",
            "northwest")


@dataclass(frozen=True, eq=False)
class Streets:
    """The network's street texts, once each, and every segment's indices into them.

    Attributes
    ----------
    texts
        The unique texts; ``texts[0]`` is the empty text.
    name, ref, label
        Per segment, the index in ``texts`` of its names (" / "), its refs (" / "; 0 for
        none) and its street (see the module docstring).
    names, refs
        Per segment, an index into ``parts``: its names, its refs.
    road
        Per segment, an index into ``texts`` of its road class (``highway``).
    parts
        The distinct sets of names or refs (``parts[0]`` is the empty set).
    roundabout
        Per segment, whether it is on a roundabout.
    """

    texts: tuple[str, ...]
    name: np.ndarray
    ref: np.ndarray
    label: np.ndarray
    names: np.ndarray
    refs: np.ndarray
    road: np.ndarray
    parts: tuple[frozenset, ...]
    roundabout: np.ndarray


class Turn(NamedTuple):
    """One instruction of a turn list.

    Attributes
    ----------
    maneuver
        One of ``MANOEUVRES``.
    street, name, ref
        The street driven after it (see "Streets" in the module docstring), and its names and
        its refs, each joined with " / " ("" for none).
    distance_m
        What is driven from it to the next instruction.
    first
        The position, in the route's segments, of its first segment (the route's length for
        "arrive").
    lon, lat
        Where it is: the node it is given at.
    angle_deg
        The turn angle (positive right), None for depart and arrive.
    exit
        The roundabout exit taken, for "roundabout" (None when the route ends on it).
    bearing_deg
        The bearing leaving the node, for "depart".
    stay
        Whether the street after it is the one before it ("to stay on").
    """

    maneuver: str
    street: str
    name: str
    ref: str
    distance_m: float
    first: int
    lon: float
    lat: float
    angle_deg: float | None = None
    exit: int | None = None
    bearing_deg: float | None = None
    stay: bool = False


@dataclass(frozen=True, eq=False)
class _Prepared:
    streets: Streets
    bearing_out: np.ndarray  # per segment, degrees leaving its tail
    bearing_in: np.ndarray   # per segment, degrees arriving at its head


_CACHE: "weakref.WeakKeyDictionary[Network, _Prepared]" = weakref.WeakKeyDictionary()


def check_units(units: str) -> str:
    """``units`` when it is one of ``UNITS``.

    Raises
    ------
    VpcroError
        Naming the choices.
    """
    if units not in UNITS:
        raise VpcroError(f"units must be one of {', '.join(UNITS)}, got {units!r}")
    return units


def network_units(metadata: Mapping[str, Any]) -> str:
    """The units a network's turn lists are given in unless asked otherwise.

    Parameters
    ----------
    metadata
        The network's metadata.

    Returns
    -------
    str
        Its ``units`` when that is one of ``UNITS``, else ``DEFAULT_UNITS``.
    """
    units = metadata.get("units")
    return units if units in UNITS else DEFAULT_UNITS


def streets(net: Network) -> Streets:
    """The network's streets (made once per network, then kept while it lives).

    Parameters
    ----------
    net
        The network (with its features' properties: ``Network.for_search`` drops them).

    Returns
    -------
    Streets
    """
    return _prepared(net).streets


def prepare(net: Network) -> Network:
    """Make now what turn lists of ``net`` read (streets and bearings), so that no request pays
    for it. Returns the network."""
    _prepared(net)
    return net


def _prepared(net: Network) -> _Prepared:
    found = _CACHE.get(net)
    if found is None:
        out, into = _bearings(net)
        found = _Prepared(_streets(net), out, into)
        _CACHE[net] = found
    return found


def _property_columns(properties: Sequence, keys: tuple[str, ...]) -> list[list]:
    """Each feature's value of each key, a text or None (what is not a text names nothing):
    from a saved network's columns where it has them (``column``), else feature by feature."""
    column = getattr(properties, "column", None)
    out = []
    for key in keys:
        values = column(key) if column is not None else None
        if values is None and column is None:
            values = [p.get(key) for p in properties]
        out.append([v if isinstance(v, str) else None for v in values]
                   if values is not None else [None] * len(properties))
    return out


def _split(value: Any) -> tuple[str, ...]:
    """The distinct parts of a ";"-separated text, in order."""
    if not isinstance(value, str):
        return ()
    return tuple(dict.fromkeys(p for p in (q.strip() for q in value.split(";")) if p))


def street(names: Sequence[str], refs: Sequence[str], highway: str = "") -> str:
    """A street as a turn list names it (see "Streets" in the module docstring).

    Parameters
    ----------
    names, refs
        Its names and refs, each once (empty for none).
    highway
        Its OSM road class.

    Returns
    -------
    str
        ``Via Norte (N 13)``, ``A 28``, ``Rua A / Rua B``, ``the motorway link`` ...
    """
    name = " / ".join(names)
    ref = refs[0] if refs else ""
    if name and ref and name != ref:
        if highway in ("motorway", "motorway_link") and any(c.isdigit() for c in ref):
            return ref
        return f"{name} ({ref})"
    if name or ref:
        return name or ref
    if not highway:
        return UNNAMED
    return ROAD_CLASSES.get(highway, f"the {highway.replace('_', ' ')}")


def _streets(net: Network) -> Streets:
    texts: dict[str, int] = {"": 0}
    parts: dict[frozenset, int] = {frozenset(): 0}
    n_features = len(net.properties)
    # Per distinct (name, ref, highway, junction), made once: a region's millions of features
    # share some thousands, and a saved network's columns are read whole, not a feature's
    # dictionary at a time.
    values = _property_columns(net.properties, ("name", "ref", "highway", "junction"))
    distinct: dict[tuple, int] = {}
    which = np.fromiter((distinct.setdefault(key, len(distinct)) for key in zip(*values)),
                        dtype=np.int64, count=n_features)
    rows = {k: np.zeros(len(distinct) + 1, dtype=np.int32)  # the last entry: no feature
            for k in ("name", "ref", "label", "names", "refs", "road")}
    row_round = np.zeros(len(distinct) + 1, dtype=bool)
    for i, (name, ref, road, junction) in enumerate(distinct):
        names, refs = _split(name), _split(ref)
        road = road.strip() if isinstance(road, str) else ""
        row = {"name": " / ".join(names), "ref": " / ".join(refs), "road": road,
               "label": street(names, refs, road)}
        for key, text in row.items():
            rows[key][i] = texts.setdefault(text, len(texts))
        rows["names"][i] = parts.setdefault(frozenset(names), len(parts))
        rows["refs"][i] = parts.setdefault(frozenset(refs), len(parts))
        row_round[i] = junction in _ROUNDABOUT
    rows["label"][len(distinct)] = texts.setdefault(UNNAMED, len(texts))
    which = np.append(which, len(distinct))
    columns = {k: v[which] for k, v in rows.items()}
    f_round = row_round[which]
    feature = np.where((net.feature >= 0) & (net.feature < n_features), net.feature, n_features)

    def frozen(a: np.ndarray) -> np.ndarray:
        a = np.ascontiguousarray(a[feature])
        a.setflags(write=False)
        return a

    c = {k: frozen(v) for k, v in columns.items()}
    return Streets(tuple(texts), c["name"], c["ref"], c["label"], c["names"], c["refs"],
                   c["road"], tuple(parts), frozen(f_round))


class _Street:
    """The street an instruction is on so far, as the next segment is compared with it."""

    __slots__ = ("label", "names", "refs", "road")

    def __init__(self, label: int, names: frozenset, refs: frozenset, road: int) -> None:
        self.label, self.names, self.refs, self.road = label, names, refs, road

    def goes_on(self, label: int, names: frozenset, refs: frozenset, road: int,
                narrow: bool = True) -> bool:
        """Whether a segment of these continues it; if so (and ``narrow``) it is narrowed to
        what they share (see the module docstring)."""
        if label == self.label:
            return True
        if self.names and names:
            shared = self.names & names
            if not shared:
                return False
            if narrow:
                self.names = shared
                self.refs = self.refs & refs if self.refs and refs else self.refs | refs
            return True
        if self.refs or refs:
            shared = self.refs & refs
            if not shared:
                return False
            if narrow:
                self.names, self.refs = self.names | names, shared
            return True
        return not self.names and not names and self.road == road


def _bearing(lon1, lat1, lon2, lat2) -> np.ndarray:
    """Initial great-circle bearings from points 1 to points 2, degrees clockwise from north."""
    p1, p2 = np.radians(lat1), np.radians(lat2)
    dl = np.radians(np.asarray(lon2) - np.asarray(lon1))
    y = np.sin(dl) * np.cos(p2)
    x = np.cos(p1) * np.sin(p2) - np.sin(p1) * np.cos(p2) * np.cos(dl)
    return np.degrees(np.arctan2(y, x)) % 360.0


def _bearings(net: Network) -> tuple[np.ndarray, np.ndarray]:
    """Every segment's bearing leaving its tail and arriving at its head (see the module
    docstring), for the whole network at once."""
    coords, start = net.segment_coordinates()
    first, end = start[:-1], start[1:]
    count = end - first
    seg = np.repeat(np.arange(len(first)), count)
    lon, lat = coords[:, 0], coords[:, 1]
    scale = np.cos(np.radians(lat))

    def reach(anchor: np.ndarray) -> np.ndarray:
        # Equirectangular distance of every point from its segment's anchor point: metres-exact
        # enough for a threshold of a few metres.
        a = anchor[seg]
        dx = np.radians(lon - lon[a]) * scale
        dy = np.radians(lat - lat[a])
        return np.flatnonzero(np.hypot(dx, dy) * _EARTH_RADIUS_M >= BEARING_REACH_M)

    far = reach(first)
    j = np.searchsorted(far, first)
    cand = far[np.minimum(j, len(far) - 1)] if len(far) else np.zeros_like(first)
    ahead = np.where((j < len(far)) & (cand < end), cand, end - 1)
    near = reach(end - 1)
    j = np.searchsorted(near, end) - 1
    cand = near[np.maximum(j, 0)] if len(near) else np.zeros_like(first)
    behind = np.where((j >= 0) & (cand >= first), cand, first)
    out = _bearing(lon[first], lat[first], lon[ahead], lat[ahead])
    into = _bearing(lon[behind], lat[behind], lon[end - 1], lat[end - 1])
    for a in (out, into):
        a.setflags(write=False)
    return out, into


def manoeuvre(angle_deg: float) -> str:
    """The manoeuvre of a turn angle (see the module docstring for the thresholds).

    Parameters
    ----------
    angle_deg
        Degrees in (-180, 180], positive to the right.

    Returns
    -------
    str
        ``continue``, ``slight-left`` ... ``sharp-right`` or ``uturn``.
    """
    size = abs(angle_deg)
    if size < STRAIGHT_DEG:
        return "continue"
    if size >= UTURN_DEG:
        return "uturn"
    side = "right" if angle_deg > 0 else "left"
    if size < SLIGHT_DEG:
        return f"slight-{side}"
    return side if size < SHARP_DEG else f"sharp-{side}"


def turn_angle(bearing_in: float, bearing_out: float) -> float:
    """The turn from arriving at ``bearing_in`` to leaving at ``bearing_out``, in (-180, 180]
    degrees, positive to the right."""
    d = (bearing_out - bearing_in) % 360.0
    return d - 360.0 if d > 180.0 else d


def turn_list(net: Network, segments: Sequence[int] | np.ndarray) -> list[Turn]:
    """A route's turn list (see the module docstring for the rules).

    Parameters
    ----------
    net
        The network the route is on.
    segments
        The route's segment indices in driving order.

    Returns
    -------
    list of Turn
        "depart" first and "arrive" last; only "arrive" for a route of no segments.
    """
    prep = _prepared(net)
    st = prep.streets
    segs = np.asarray(segments, dtype=np.int64)
    n = len(segs)
    if not n:
        return [Turn("arrive", "", "", "", 0.0, 0, math.nan, math.nan)]
    texts, parts = st.texts, st.parts
    label = st.label[segs].tolist()
    seg_names = [parts[i] for i in st.names[segs].tolist()]
    seg_refs = [parts[i] for i in st.refs[segs].tolist()]
    road = st.road[segs].tolist()
    rb = st.roundabout[segs].tolist()
    metres = (net.length_mi[segs] * METRES_PER_MILE).tolist()
    tail = net.tail[segs].tolist()
    head = net.head[segs].tolist()
    indptr, heads = net.indptr, net.head
    # Every joint's angle and manoeuvre at once; the loop below only decides what to say.
    turn = (prep.bearing_out[segs[1:]] - prep.bearing_in[segs[:-1]]) % 360.0
    turn[turn > 180.0] -= 360.0
    size = np.abs(turn)
    code = np.searchsorted(np.array([STRAIGHT_DEG, SLIGHT_DEG, SHARP_DEG, UTURN_DEG]), size,
                           side="right")
    right = turn > 0
    named = [_KIND_BY_CODE[c][r] for c, r in zip(code.tolist(), right.tolist())]
    angles = [0.0, *turn.tolist()]
    kinds = ["depart", *named]

    def other_exits(k: int) -> int:
        """The ways out of segment k's tail besides segment k and back where the route came
        from."""
        node = tail[k]
        exits = heads[indptr[node]:indptr[node + 1]]
        return int(np.count_nonzero(exits != tail[k - 1])) - (head[k] != tail[k - 1])

    bearing_in, bearing_out = prep.bearing_in, prep.bearing_out

    def fork(k: int, on: _Street, same: bool) -> str | None:
        """The keep manoeuvre when segment k's tail is a fork (see the module docstring)."""
        mine = angles[k]
        if abs(mine) >= SLIGHT_DEG:
            return None
        # Plain Python over the node's few ways: numpy's per-call cost is more than the work.
        arriving, own, back = float(bearing_in[segs[k - 1]]), int(segs[k]), tail[k - 1]
        ahead = []  # (angle, way) of every other way on under SLIGHT_DEG of straight
        for w in range(int(indptr[tail[k]]), int(indptr[tail[k] + 1])):
            if w != own and heads[w] != back:
                a = (float(bearing_out[w]) - arriving) % 360.0
                a = a - 360.0 if a > 180.0 else a
                if abs(a) < SLIGHT_DEG:
                    ahead.append((a, w))
        straight = [w for a, w in ahead if abs(a) < STRAIGHT_DEG]
        if not ahead or (abs(mine) < STRAIGHT_DEG and not straight):
            return None
        if not same and abs(mine) >= STRAIGHT_DEG and any(
                on.goes_on(int(st.label[w]), parts[st.names[w]], parts[st.refs[w]],
                           int(st.road[w]), narrow=False) for w in straight):
            return None  # the street goes on straight ahead: the route turns off it
        if all(mine < a for a, _ in ahead):
            return "keep-left"
        return "keep-right" if all(mine > a for a, _ in ahead) else "keep-straight"

    # Each step: [manoeuvre, position of the segment whose street it names, metres, first
    # position, angle, exit, stays on the street].
    steps: list[list[Any]] = [["depart", 0, metres[0], 0, None, None, False]]
    on = _Street(label[0], seg_names[0], seg_refs[0], road[0])
    k = 1
    while k < n:
        kind = kinds[k]
        if head[k] == tail[k - 1] and tail[k] == head[k - 1] and kind != "uturn" and (
                other_exits(k) == 0):
            kind = "uturn"  # the only way on is back: whatever the geometry's angle says
        if rb[k] and not rb[k - 1]:
            # Into a roundabout: one instruction to the street it is left by.
            j, exits = k, 0
            while j < n and rb[j]:
                j += 1
                if j < n:
                    node = tail[j]
                    # A node of the roundabout with a way out of it (the one taken included).
                    exits += bool(not rb[j] or not st.roundabout[indptr[node]:indptr[node + 1]]
                                  .all())
            at = j if j < n else k
            j = min(j + 1, n)
            steps.append(["roundabout", at, sum(metres[k:j]), k, angles[k],
                          exits if at != k else None, False])
            on = _Street(label[at], seg_names[at], seg_refs[at], road[at])
            k = j
            continue
        if rb[k] and rb[k - 1]:
            steps[-1][2] += metres[k]  # round a roundabout the route sets out on
            k += 1
            continue
        if rb[k - 1]:  # off the roundabout the route set out on
            steps.append(["exit-roundabout", k, metres[k], k, angles[k], None, False])
            on = _Street(label[k], seg_names[k], seg_refs[k], road[k])
            k += 1
            continue
        same = on.goes_on(label[k], seg_names[k], seg_refs[k], road[k])
        if same and kind != "uturn" and (kind == "continue" or other_exits(k) == 0):
            steps[-1][2] += metres[k]
            k += 1
            continue
        # (Where ``same`` is false, ``goes_on`` left ``on`` as it was, for ``fork`` to read.)
        keep = fork(k, on, same) if kind == "continue" or kind.startswith("slight-") else None
        if same and keep is None and kind.startswith("slight-"):
            steps[-1][2] += metres[k]
        else:
            steps.append([keep or kind, k, metres[k], k, angles[k], None, same])
            on = _Street(label[k], seg_names[k], seg_refs[k], road[k])
        k += 1
    at = [st_[1] for st_ in steps]
    where = [tail[st_[3]] for st_ in steps] + [head[-1]]
    lons, lats = net.lon[where].tolist(), net.lat[where].tolist()
    names, refs = st.name[segs[at]].tolist(), st.ref[segs[at]].tolist()
    out = [Turn(kind, texts[label[a]], texts[name], texts[ref], far, first, x, y, angle, ex,
                stay=stay)
           for (kind, a, far, first, angle, ex, stay), name, ref, x, y
           in zip(steps, names, refs, lons, lats)]
    out[0] = out[0]._replace(bearing_deg=float(prep.bearing_out[segs[0]]))
    # Arriving is on the last segment's own street (its instruction's may name more).
    end = segs[-1]
    out.append(Turn("arrive", texts[label[-1]], texts[st.name[end]], texts[st.ref[end]], 0.0, n,
                    lons[-1], lats[-1]))
    return out


def format_distance(metres: float, units: str) -> tuple[float, str]:
    """A distance as a driver reads it (see "Units" in the module docstring).

    Parameters
    ----------
    metres
        The distance.
    units
        One of ``UNITS``.

    Returns
    -------
    (float, str)
        The rounded number and its unit: ``m`` or ``km``, ``ft`` or ``mi``.
    """
    if units == "metric":
        small, big, limit, small_unit, big_unit = metres, metres / 1000.0, 1000.0, "m", "km"
    elif units == "imperial":  # 0.1 mi is 528 ft
        small, big, limit, small_unit, big_unit = (metres * _FEET_PER_METRE,
                                                   metres / METRES_PER_MILE, 528.0, "ft", "mi")
    else:
        check_units(units)
    if small < 9.5:
        return float(round(small)), small_unit
    tens = round(small / 10.0) * 10.0
    if tens < limit:
        return float(tens), small_unit
    return round(big, 1), big_unit


def distance_text(metres: float, units: str) -> str:
    """``format_distance`` as text: ``350 m``, ``1.4 km``, ``520 ft``, ``0.8 mi``."""
    value, unit = format_distance(metres, units)
    return f"{value:.0f} {unit}" if unit in ("m", "ft") else f"{value:.1f} {unit}"


def compass(bearing_deg: float) -> str:
    """The nearest of eight compass points to a bearing (``north``, ``northeast``, ...)."""
    return _COMPASS[int(((bearing_deg % 360.0) + 22.5) // 45.0) % 8]


def instruction(turn: Turn) -> str:
    """A turn as a sentence for a driver: ``Turn left onto Rua de Santa Catarina``, ``Keep
    right to stay on EN 105``."""
    onto = f" {'to stay on' if turn.stay else 'onto'} {turn.street}" if turn.street else ""
    kind = turn.maneuver
    if kind == "depart":
        return f"Head {compass(turn.bearing_deg or 0.0)} on {turn.street}"
    if kind == "arrive":
        return "Arrive at the destination" + (f" on {turn.street}" if turn.street else "")
    if kind == "continue":
        return f"Continue{onto}"
    if kind == "uturn":
        return f"Make a U-turn{' on ' + turn.street if turn.stay and turn.street else onto}"
    if kind == "exit-roundabout":
        return f"Exit the roundabout{onto}"
    if kind == "roundabout":
        if turn.exit is None:
            return f"Enter the roundabout{onto}"
        return f"At the roundabout, take exit {turn.exit}{onto}"
    how, _, side = kind.rpartition("-")
    if how == "keep":
        return f"Keep {side}{onto}"
    adverb = {"slight": "slightly ", "sharp": "sharp ", "": ""}[how]
    return f"Turn {adverb}{side}{onto}"


def turn_dicts(turns: Sequence[Turn], units: str) -> list[dict[str, Any]]:
    """A turn list as JSON-ready rows.

    Parameters
    ----------
    turns
        From ``turn_list``.
    units
        One of ``UNITS``: the units of ``distance`` and ``distance_text``.

    Returns
    -------
    list of dict
        Per instruction: ``maneuver``, ``instruction``, ``street``, ``name``, ``ref``,
        ``distance_m`` and ``distance_mi`` (exact), ``distance``, ``distance_unit`` and
        ``distance_text`` (rounded, in ``units``), ``angle_deg``, ``exit``, ``location``
        (``[lon, lat]``) and ``first_segment`` (its position in the route's segments).
    """
    check_units(units)
    rows = []
    for t in turns:
        value, unit = format_distance(t.distance_m, units)
        text = f"{value:.0f} {unit}" if unit in ("m", "ft") else f"{value:.1f} {unit}"
        rows.append({
            "maneuver": t.maneuver, "instruction": instruction(t), "street": t.street,
            "name": t.name, "ref": t.ref, "distance_m": t.distance_m,
            "distance_mi": t.distance_m / METRES_PER_MILE, "distance": value,
            "distance_unit": unit, "distance_text": text,
            "angle_deg": None if t.angle_deg is None else round(t.angle_deg, 1),
            "exit": t.exit,
            "location": None if math.isnan(t.lon) else [t.lon, t.lat],
            "first_segment": t.first})
    return rows
