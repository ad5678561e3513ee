"""Network files: GeoJSON read and write, and the networks shipped in the package.

A network file is a GeoJSON FeatureCollection whose Point features are nodes
(``properties.id``, a string or an integer) and whose LineString features are segments
(``properties.from``, ``to``, ``traffic`` in ``low|average|heavy``, optional ``length_m`` and
``oneway``, default true). Other segment properties are kept and passed through to outputs.
A top-level ``metadata`` object (sources, licences, how the file was derived) is kept as the
network's provenance.

Tolls
-----
A segment feature may say ``toll: true`` (a tolled road: it costs the prices' toll rate per
mile) and may give its own toll, ``toll_usd`` (US dollars, in ``_checks.TOLL_USD``; such a
segment is tolled, so ``toll: false`` beside it is refused). ``metadata.toll_rate``,
``{"usd_per_mi": R, "source": "..."}`` (R in ``_checks.TOLL_RATE_USD_PER_MI``), is the
network's own rate for a driver's routes (``vpcro route``, the service), stated with its
source wherever it is used; the study does not use it (its default rate is 0).

Traffic periods
---------------
A network may carry traffic for several named periods of the day. ``metadata.traffic_periods``
is a list of objects ``{"name": "am-peak", "begin": "07:30", "end": "09:30", "description":
"..."}`` (``name``: ``[a-z0-9-]{1,40}``, unique; ``begin`` and ``end``: ``HH:MM``, the end
after the begin; ``description`` optional text); the first is the default period. A segment
feature may have ``traffic_by_period``, an object mapping period names to classes; its plain
``traffic`` stays the default period's class, so readers that know no periods (and files
without them) work as before. Loaded with a period, a segment takes that period's class, or
keeps its ``traffic`` when ``traffic_by_period`` does not name the period. The period a network
was loaded with (the default one when none is asked for) is in its ``metadata["period"]``, and
its ``metadata["traffic"]`` is the network's own ``traffic`` text followed by
``metadata.traffic_data_by_period[NAME].traffic`` where that is text (``vpcro traffic apply
--as-period`` records it there).

Shipped networks
----------------
Every ``vpcro/data/NAME.geojson`` is a shipped network; wherever a network file is taken, a
value that is not an existing file but is such a NAME (``porto``, the default; ``helsinki``,
``example-grid``) loads it.
A path always wins over a name.
"""

from __future__ import annotations

import difflib
import json
import math
import os
import re
from importlib import resources
from itertools import chain
from pathlib import Path
from typing import Any, Hashable, Mapping

import numpy as np

from .._checks import (
    LATITUDE_DEG,
    LONGITUDE_DEG,
    SEGMENT_LENGTH_M,
    TOLL_RATE_USD_PER_MI,
    TOLL_USD,
    is_finite_number,
    shown,
)
from .._errors import VpcroError
from .._geo import geod
from .._io import atomic_write_text, paused_gc, read_bytes
from ..core.network import (
    INT64_MAX,
    INT64_MIN,
    Network,
    build_network,
    id_key,
    node_id_problem,
)
from ..core.traffic import CLASSES, METRES_PER_MILE
from .traffic_data import PERIOD_NAME, format_bin, parse_clock

# traffic_by_period is read here, not passed through: a route's rows carry the class it used.
_SEGMENT_KEYS = ("from", "to", "traffic", "length_m", "oneway", "traffic_by_period")
_PERIOD_KEYS = ("name", "begin", "end", "description")
# What may name a shipped network (and so is not taken for a missing file with a typo'd path).
_NETWORK_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]*$")

#: The environment variable that names the network to use when a command is given none.
DEFAULT_NETWORK_ENV = "VPCRO_NETWORK"
#: The shipped network used where none is named: Porto's main roads, a metropolitan network
#: whose trips are long enough for the paper's findings to show.
DEFAULT_NETWORK = "porto"
#: The largest network file read, in bytes. Parsed GeoJSON takes about ten times its size in
#: memory, so this keeps a load within a large machine's memory; a whole country's roads as
#: vpcro imports them is well under it.
MAX_NETWORK_BYTES = 1 << 30


def shipped_network_path(name: str) -> Path:
    """The path of a network file shipped in the package.

    Parameters
    ----------
    name
        ``"porto"`` (the default network), ``"helsinki"`` (a city centre) or
        ``"example-grid"`` (a synthetic grid).

    Returns
    -------
    Path
        ``vpcro/data/<name>.geojson`` inside the installed package (whether or not it exists).
    """
    return Path(str(resources.files("vpcro").joinpath(f"data/{name}.geojson")))


def shipped_networks() -> tuple[str, ...]:
    """The names of the networks shipped in the package.

    Returns
    -------
    tuple of str
        Every ``NAME`` of a ``vpcro/data/NAME.geojson``, sorted.
    """
    data = resources.files("vpcro").joinpath("data")
    return tuple(sorted(entry.name[:-len(".geojson")] for entry in data.iterdir()
                        if entry.name.endswith(".geojson")))


def resolve_network_path(value: str | Path | None) -> Path:
    """The file a network argument stands for: a path, or the name of a shipped network.

    Parameters
    ----------
    value
        A path; a shipped network's name (see :func:`shipped_networks`) that is not an
        existing file; or ``None`` for the file ``$VPCRO_NETWORK`` names (a path or a name),
        else the shipped default network (``DEFAULT_NETWORK``).

    Returns
    -------
    Path
        ``value`` itself when it exists (a path always wins over a name), else the shipped
        network's file. A value that cannot be a name (a folder in it, a suffix) is returned
        as it is, for the reader to say what is wrong with it.

    Raises
    ------
    VpcroError
        For a value that is not an existing file and looks like a name, but names no shipped
        network: the shipped names, and the closest.
    """
    if value is None:
        value = os.environ.get(DEFAULT_NETWORK_ENV) or DEFAULT_NETWORK
    path = Path(value)
    text = str(value)
    if os.path.lexists(path) or not _NETWORK_NAME.match(text):
        return path
    names = shipped_networks()
    if text in names:
        return shipped_network_path(text)
    close = difflib.get_close_matches(text, names, n=1)
    hint = f"; did you mean {close[0]}?" if close else ""
    raise VpcroError(f"{text}: no such network file, and no shipped network of that name "
                     f"(shipped: {', '.join(names)}){hint}")


def default_network_path() -> Path:
    """The network used when a command is given none.

    Returns
    -------
    Path
        The file ``$VPCRO_NETWORK`` names (a path or a shipped network's name) if it is set,
        else the shipped default network (``DEFAULT_NETWORK``).

    Raises
    ------
    VpcroError
        As :func:`resolve_network_path`.
    """
    return resolve_network_path(None)


def load_network(path: str | Path | None = None, *, period: str | None = None) -> Network:
    """Load and validate a GeoJSON network file.

    Parameters
    ----------
    path
        The network file (see the module docstring), or a shipped network's name
        (``"helsinki"``); ``None`` for :func:`default_network_path`.
    period
        The traffic period whose classes to use (see "Traffic periods" in the module
        docstring); ``None`` for the default one (or the plain classes of a network without
        periods).

    Returns
    -------
    Network

    Raises
    ------
    VpcroError
        When the file cannot be read or is not a valid network: one line naming the file, the
        feature index and the field; for an unknown name or period.
    """
    return load_network_document(path, period=period)[1]


def load_network_document(path: str | Path | None = None, *, period: str | None = None
                          ) -> tuple[dict[str, Any], Network]:
    """Load a network file, keeping its GeoJSON document beside the network built from it.

    Parameters
    ----------
    path, period
        As for :func:`load_network`.

    Returns
    -------
    tuple of (dict, Network)
        The parsed document (to transform and write again, as traffic import does) and the
        network.

    Raises
    ------
    VpcroError
        As :func:`load_network`.
    """
    path = resolve_network_path(path)
    data = read_bytes(path, "network file", max_bytes=MAX_NETWORK_BYTES)
    with paused_gc():
        try:
            doc = json.loads(data)
        except (ValueError, RecursionError) as exc:
            # JSONDecodeError, UnicodeDecodeError, and the plain ValueError json raises for an
            # integer too long to convert; RecursionError for absurdly deep nesting.
            raise VpcroError(f"{path}: not valid JSON: {exc}") from None
        return doc, network_from_geojson(doc, source=str(path), period=period)


def write_network_document(doc: dict[str, Any], path: str | Path) -> None:
    """Write a network GeoJSON document whole (through a temporary file) or not at all.

    Parameters
    ----------
    doc
        A GeoJSON FeatureCollection, e.g. from :func:`vpcro.formats.osm.import_osm` or
        :func:`vpcro.formats.traffic_data.apply_traffic`.
    path
        The file to write (replaced).

    Raises
    ------
    VpcroError
        When the file cannot be written.
    """
    atomic_write_text(path, [json.dumps(doc, ensure_ascii=False, allow_nan=False,
                                        separators=(",", ":")), "\n"])


def network_from_geojson(doc: Any, *, source: str = "<geojson>",
                         period: str | None = None) -> Network:
    """Build a network from a parsed GeoJSON FeatureCollection.

    Parameters
    ----------
    doc
        The parsed document (see the module docstring for its fields).
    source
        What messages call the document, and the network's ``source``.
    period
        As for :func:`load_network`.

    Returns
    -------
    Network
        Segment lengths are ``length_m`` or else the LineString's geodesic length (WGS84);
        a two-way feature gives two directed segments.

    Raises
    ------
    VpcroError
        For the first problem found, naming ``source``, the feature index and the field; for a
        document without segments; for a length outside ``_checks.SEGMENT_LENGTH_M``; for an
        unknown period.
    """
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection":
        raise VpcroError(f"{source}: not a GeoJSON FeatureCollection")
    features = doc.get("features")
    if not isinstance(features, list):
        raise VpcroError(f"{source}: 'features' must be a list")
    metadata = doc.get("metadata", {})
    if not isinstance(metadata, dict):
        raise VpcroError(f"{source}: 'metadata' must be an object")
    _check_passed_through(metadata, f"{source}: metadata")
    periods = traffic_periods(metadata, source=source)
    chosen = _chosen_period(periods, period, source)
    metadata = period_metadata(metadata, chosen)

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
            problem = node_id_problem(node_id)
            if problem:
                raise VpcroError(f"{where}: properties.id {problem}")
            key = id_key(node_id)
            if key in index:
                raise VpcroError(f"{where}: properties.id {shown(node_id)} duplicates feature "
                                 f"{_node_feature(features, index[key])}")
            index[key] = len(node_ids)
            node_ids.append(node_id)
            lon.append(float(coords[0]))
            lat.append(float(coords[1]))
        elif gtype == "LineString":
            segment_features.append(i)
        else:
            raise VpcroError(f"{where}: geometry must be a Point (node) or a LineString "
                             f"(segment), got {shown(gtype or geom)}")
    if not segment_features:
        raise VpcroError(f"{source}: no segments (LineString features)"
                         + (" and no nodes" if not node_ids else "") + ": nothing to route on")

    toll_rate(metadata, source)
    tails: list[int] = []
    heads: list[int] = []
    tolled: list[bool] = []
    own_tolls: list[float] = []
    lengths: list[float] = []
    classes: list[int] = []
    feats: list[int] = []
    revs: list[bool] = []
    lines: list[Any] = []  # each segment feature's positions, in segment_features' order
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
            node = (index.get(id_key(ref))
                    if isinstance(ref, (str, int)) and not isinstance(ref, bool) else None)
            if node is None:
                raise VpcroError(f"{where}: properties.{key} names unknown node "
                                 f"{shown(props[key])}")
            ends.append(node)
        cls = props.get("traffic")
        if cls not in CLASSES:
            got = "missing" if "traffic" not in props else f"got {shown(cls)}"
            raise VpcroError(f"{where}: properties.traffic must be one of "
                             f"{', '.join(CLASSES)}: {got}")
        cls = _period_class(props, cls, periods, chosen, where)
        oneway = props.get("oneway", True)
        if not isinstance(oneway, bool):
            raise VpcroError(f"{where}: properties.oneway must be true or false, got "
                             f"{shown(oneway)}")
        toll, toll_usd = _segment_toll(props, where)
        if "length_m" in props:
            miles = SEGMENT_LENGTH_M.check(props["length_m"], f"{where}: properties.length_m"
                                           ) / METRES_PER_MILE
        else:
            miles = math.nan  # geodesic length, filled in below for both directions
            missing_length.append((len(lengths), i))
        lines.append(coords)
        properties[i] = {k: v for k, v in props.items() if k not in _SEGMENT_KEYS}
        _check_passed_through(properties[i], f"{where}: properties")
        code = CLASSES.index(cls)
        for rev in ((False,) if oneway else (False, True)):
            u, v = (ends[1], ends[0]) if rev else (ends[0], ends[1])
            tails.append(u)
            heads.append(v)
            lengths.append(miles)
            classes.append(code)
            feats.append(i)
            revs.append(rev)
            tolled.append(toll)
            own_tolls.append(toll_usd)

    if missing_length:
        ellipsoid = geod()
        by_feature: dict[int, float] = {}
        for _, i in missing_length:
            coords = features[i]["geometry"]["coordinates"]
            metres = ellipsoid.line_length([c[0] for c in coords], [c[1] for c in coords])
            if not SEGMENT_LENGTH_M.contains(metres):
                raise VpcroError(f"{source}: feature {i}: the geometry is {metres:g} m long, and "
                                 f"a segment's length must be {SEGMENT_LENGTH_M.describe()}; "
                                 f"give properties.length_m")
            by_feature[i] = metres / METRES_PER_MILE
        for k, i in enumerate(feats):
            if math.isnan(lengths[k]):
                lengths[k] = by_feature[i]

    return build_network(node_ids, lon, lat, tail=tails, head=heads, length_mi=lengths,
                         traffic=classes, feature=feats, reversed_=revs, toll=tolled,
                         toll_usd=own_tolls, properties=properties, metadata=metadata,
                         source=source,
                         geometry_buffer=_geometry_buffer(len(features), segment_features,
                                                          lines))


def _geometry_buffer(count: int, segment_features: list[int], lines: list[list]
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The segments' (checked) positions as one array and each feature's offsets into it
    (``build_network``'s ``geometry_buffer``): the network keeps no list per position."""
    offsets = np.zeros(count + 1, dtype=np.int64)
    sizes = np.zeros(count, dtype=np.int64)
    sizes[segment_features] = [len(c) for c in lines]
    np.cumsum(sizes, out=offsets[1:])
    total = int(offsets[-1])
    flat = np.fromiter(chain.from_iterable(chain.from_iterable(lines)), dtype=np.float64)
    if len(flat) == 2 * total:  # every position [lon, lat]: the common case, one pass
        return flat.reshape(total, 2), offsets
    positions = np.full((total, 3), math.nan)  # some with an altitude: NaN where none is
    points = [p for c in lines for p in c]
    positions[:, :2] = [p[:2] for p in points]
    positions[:, 2] = [p[2] if len(p) == 3 else math.nan for p in points]
    return positions, offsets


def period_metadata(metadata: Mapping[str, Any], chosen: Mapping[str, Any] | None
                    ) -> dict[str, Any]:
    """A network's metadata as loaded with a traffic period (see "Traffic periods" in the
    module docstring): ``period`` set, and ``traffic`` saying where the period's classes came
    from; the metadata itself (a copy) for a network without periods."""
    # A copy: the document's own metadata is written out again by traffic import.
    metadata = dict(metadata)
    if chosen is not None:
        metadata["period"] = dict(chosen)
        said = (metadata.get("traffic_data_by_period") or {}).get(chosen["name"])
        if isinstance(said, dict) and isinstance(said.get("traffic"), str):
            # Where this period's classes came from, after what the network says of its traffic
            # as a whole (that it is simulated, say), which must show wherever the traffic does.
            # (Where ``traffic`` is itself one period's record, as traffic apply leaves it for
            # the default period, the record alone is the whole story.)
            whole = metadata.get("traffic")
            records = [r.get("traffic") for r in metadata["traffic_data_by_period"].values()
                       if isinstance(r, dict)]
            metadata["traffic"] = (
                f"{whole}; {chosen['name']}: {said['traffic']}"
                if isinstance(whole, str) and whole and whole not in records
                else said["traffic"])
    return metadata


def _segment_toll(props: Mapping[str, Any], where: str) -> tuple[bool, float]:
    """A segment's ``toll`` flag and own ``toll_usd`` (NaN when it gives none), checked."""
    toll = props.get("toll", False)
    if not isinstance(toll, bool):
        raise VpcroError(f"{where}: properties.toll must be true or false, got {shown(toll)}")
    if "toll_usd" not in props:
        return toll, math.nan
    own = TOLL_USD.check(props["toll_usd"], f"{where}: properties.toll_usd")
    if "toll" in props and not toll:
        raise VpcroError(f"{where}: properties.toll_usd is given but properties.toll is false")
    return True, own


def toll_rate(metadata: Mapping[str, Any], source: str = "<geojson>"
              ) -> tuple[float, str] | None:
    """A network's own toll rate, ``metadata.toll_rate`` (see "Tolls" in the module
    docstring), checked: ``(usd_per_mi, source)``, or None when it gives none.

    Raises
    ------
    VpcroError
        For a rate that is not an object with a number ``usd_per_mi`` in range and a text
        ``source``.
    """
    raw = metadata.get("toll_rate")
    if raw is None:
        return None
    where = f"{source}: metadata.toll_rate"
    if not isinstance(raw, dict):
        raise VpcroError(f"{where} must be an object with usd_per_mi and source")
    rate = TOLL_RATE_USD_PER_MI.check(raw.get("usd_per_mi"), f"{where}.usd_per_mi")
    said = raw.get("source", "")
    if not isinstance(said, str):
        raise VpcroError(f"{where}.source must be text, got {shown(said)}")
    return rate, said


def traffic_periods(metadata: Mapping[str, Any], *, source: str = "<geojson>"
                    ) -> list[dict[str, Any]]:
    """The traffic periods of a network's metadata, checked.

    Parameters
    ----------
    metadata
        The network document's (or a network's) metadata.
    source
        What messages call the document.

    Returns
    -------
    list of dict
        ``metadata["traffic_periods"]`` (see the module docstring), the default first; empty
        when the network has no periods.

    Raises
    ------
    VpcroError
        For the first bad field, naming ``source`` and the period.
    """
    raw = metadata.get("traffic_periods")
    if raw is None:
        return []
    where = f"{source}: metadata.traffic_periods"
    if not isinstance(raw, list) or not raw:
        raise VpcroError(f"{where} must be a non-empty list of periods")
    seen: set[str] = set()
    for k, p in enumerate(raw):
        at = f"{where}[{k}]"
        if not isinstance(p, dict):
            raise VpcroError(f"{at} must be an object with name, begin and end")
        extra = sorted(set(p) - set(_PERIOD_KEYS))
        if extra:
            raise VpcroError(f"{at}: unknown field {shown(extra[0])} (fields: "
                             f"{', '.join(_PERIOD_KEYS)})")
        name = p.get("name")
        if not isinstance(name, str) or not PERIOD_NAME.match(name):
            raise VpcroError(f"{at}.name must be 1 to 40 of a-z, 0-9 and -, got {shown(name)}")
        if name in seen:
            raise VpcroError(f"{at}.name {shown(name)} is given twice")
        seen.add(name)
        for key in ("begin", "end"):
            if not isinstance(p.get(key), str):
                raise VpcroError(f"{at}.{key} must be a time HH:MM, got {shown(p.get(key))}")
        if parse_clock(p["end"], f"{at}.end") <= parse_clock(p["begin"], f"{at}.begin"):
            raise VpcroError(f"{at}: end {p['end']} must be after begin {p['begin']}")
        if not isinstance(p.get("description", ""), str):
            raise VpcroError(f"{at}.description must be text, got {shown(p['description'])}")
    return [dict(p) for p in raw]


def period_label(period: Mapping[str, Any]) -> str:
    """A traffic period for a person.

    Parameters
    ----------
    period
        One of :func:`traffic_periods`.

    Returns
    -------
    str
        ``am-peak (07:30-09:30)``, with its description after a colon when it has one.
    """
    when = format_bin((parse_clock(period["begin"], "begin"), parse_clock(period["end"], "end")))
    text = period.get("description")
    return f"{period['name']} ({when})" + (f": {text}" if text else "")


def _chosen_period(periods: list[dict[str, Any]], name: str | None,
                   source: str) -> dict[str, Any] | None:
    if name is None:
        return periods[0] if periods else None
    for p in periods:
        if p["name"] == name:
            return p
    if not periods:
        raise VpcroError(f"{source}: the network has no traffic periods, so no period "
                         f"{shown(name)} can be chosen")
    raise VpcroError(f"{source}: no traffic period {shown(name)} (periods: "
                     f"{', '.join(p['name'] for p in periods)})")


def _period_class(props: Mapping[str, Any], cls: str, periods: list[dict[str, Any]],
                  chosen: Mapping[str, Any] | None, where: str) -> str:
    """Check a segment's ``traffic_by_period`` and return its class in the chosen period."""
    if "traffic_by_period" not in props:
        return cls
    by_period = props["traffic_by_period"]
    if not periods:
        raise VpcroError(f"{where}: properties.traffic_by_period needs metadata.traffic_periods")
    if not isinstance(by_period, dict):
        raise VpcroError(f"{where}: properties.traffic_by_period must be an object of period "
                         f"names and classes, got {shown(by_period)}")
    names = [p["name"] for p in periods]
    for name, value in by_period.items():
        if name not in names:
            raise VpcroError(f"{where}: properties.traffic_by_period names unknown period "
                             f"{shown(name)} (periods: {', '.join(names)})")
        if value not in CLASSES:
            raise VpcroError(f"{where}: properties.traffic_by_period.{name} must be one of "
                             f"{', '.join(CLASSES)}, got {shown(value)}")
    # Readers that know no periods take traffic as the default period's: they must agree.
    default = by_period.get(names[0], cls)
    if default != cls:
        raise VpcroError(f"{where}: properties.traffic_by_period.{names[0]} is {default} but "
                         f"properties.traffic (the default period's class) is {cls}")
    return by_period.get(chosen["name"], cls) if chosen is not None else cls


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
    # The common case first (two floats from the parser; a NaN or an infinity fails the range
    # comparisons), then the whole rule; the two accept the same positions.
    if type(c) is list and len(c) == 2:
        x, y = c
        if type(x) is float and type(y) is float and -180.0 <= x <= 180.0 and -90.0 <= y <= 90.0:
            return True
    return (isinstance(c, list) and len(c) in (2, 3)
            and LONGITUDE_DEG.contains(c[0]) and LATITUDE_DEG.contains(c[1])
            and (len(c) == 2 or (is_finite_number(c[2]) and _outputs_can_carry(c[2]))))


def _outputs_can_carry(x: Any) -> bool:
    """Whether a number can go into every output as it is: Python's json reads NaN, Infinity,
    1e400 (as inf) and integers of any size, which JSON outputs (``allow_nan=False``) and the
    service's writer (64-bit integers) refuse."""
    if isinstance(x, float):
        return math.isfinite(x)
    return not isinstance(x, int) or isinstance(x, bool) or INT64_MIN <= x <= INT64_MAX


def _check_passed_through(values: Mapping[str, Any], where: str) -> None:
    """Refuse, naming the key, a pass-through value (segment properties, metadata) holding a
    number no output can carry: they go into every route and network written."""
    for key, value in values.items():
        kind = type(value)
        if kind is str or kind is bool or value is None or (
                kind is float and math.isfinite(value)) or (
                kind is int and INT64_MIN <= value <= INT64_MAX) or (
                kind is list and all(type(v) is int and INT64_MIN <= v <= INT64_MAX
                                     for v in value)):
            continue  # the common cases (OpenStreetMap ids among them): nothing to look into
        stack = [value]
        while stack:  # not recursive: the parser allows nesting deeper than Python's stack
            v = stack.pop()
            if isinstance(v, dict):
                stack.extend(v.values())
            elif isinstance(v, list):
                stack.extend(v)
            elif not _outputs_can_carry(v):
                raise VpcroError(f"{where}.{key} holds the number {shown(v)}: only finite "
                                 f"numbers and 64-bit integers can be written out again")
