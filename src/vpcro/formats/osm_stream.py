"""Import an OpenStreetMap extract straight into a binary network folder, in bounded memory.

The same network as ``formats.osm.import_osm`` followed by ``formats.binary`` writing its
document (the tagging rules, splitting, merging of degree-two nodes, component filter and every
column are ``formats.osm``'s; a test holds the two equal array for array), without a Python
object per node, way piece or feature: a region of millions of nodes would need tens of
gigabytes as a GeoJSON document, and hours to build it.

How
---
1. One pass over the extract's ways (pyosmium, with its index of node locations): each
   drivable way's tags become a few small integer codes (road class, direction, the name, ref,
   roundabout and speed limit as indices into tables of distinct values, toll), and its node
   references and coordinates are appended to flat typed buffers.
2. Cutting at missing nodes and the bbox, dropping repeated references, splitting at junctions:
   whole-array numpy operations on those buffers.
3. Merging chains through degree-two nodes: a walk over integer arrays (one step per chain),
   in the order ``formats.osm`` merges them, giving for each merged chain the list of
   (chain, reversed) it is made of; its nodes and coordinates are then gathered in one
   indexing operation.
4. Lengths, directions, the component filter, the network's arrays (``core.network
   .build_network``) and the document's columns (``formats.binary``'s layout) from arrays,
   each saved as soon as it is made (``binary.FolderWriter``); the segments' positions and
   OSM node ids, the largest, block by block, never whole in memory.

Measured on copies of the Porto extract (``benchmarks/bench_region.py``): about 42 MB of peak
memory and 3.7 s of CPU per copy of its 52,035 nodes, beyond 0.18 GB for the first.
"""

from __future__ import annotations

import itertools
import math
from array import array
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .._checks import SEGMENT_LENGTH_M
from .._errors import VpcroError
from ..core.network import build_network
from ..core.traffic import CLASSES, METRES_PER_MILE
from . import binary
from .osm import (
    _ROUNDABOUT,
    DEFAULT_SPEED_KPH,
    DEFAULT_TRAFFIC,
    DRIVABLE,
    ImportReport,
    _direction,
    check_arguments,
    drivable_ways,
    geodesic_lengths,
    import_metadata,
    is_tolled,
    kept_component,
    no_roads,
    parse_maxspeed,
)


#: Segments whose positions are gathered at once.
_BLOCK = 1 << 18


class _Codes:
    """Distinct values, each given the next integer code."""

    def __init__(self) -> None:
        self.index: dict[Any, int] = {}

    def code(self, value: Any) -> int:
        k = self.index.get(value)
        if k is None:
            k = self.index[value] = len(self.index)
        return k

    def values(self) -> list:
        return list(self.index)


class _Ways:
    """What pass 1 keeps: per drivable way its codes, per node reference its id and place."""

    def __init__(self) -> None:
        self.refs = array("q")
        self.lon = array("d")
        self.lat = array("d")
        self.way_of_ref = array("i")
        self.way_id = array("q")
        self.direction = array("b")
        self.highway = array("b")
        self.name = array("i")
        self.ref = array("i")
        self.junction = array("i")
        self.maxspeed = array("i")  # code of the parsed speed (None included)
        self.toll = array("b")
        self.names, self.road_refs, self.junctions, self.speeds = (
            _Codes(), _Codes(), _Codes(), _Codes())
        self.keys = _Codes()
        self.key = array("i")


def _read(path: Path, report: ImportReport, highways: tuple[str, ...]) -> _Ways:
    ways = _Ways()
    nan = math.nan
    refs, lons, lats, owner = ways.refs, ways.lon, ways.lat, ways.way_of_ref
    for obj, tags in drivable_ways(path, report, highways):
        k = len(ways.way_id)
        for nd in obj.nodes:
            loc = nd.location
            refs.append(nd.ref)
            if loc.valid():
                lons.append(loc.lon)
                lats.append(loc.lat)
            else:
                lons.append(nan)
                lats.append(nan)
            owner.append(k)
        highway = tags["highway"]
        junction = tags.get("junction", "")
        codes = (DRIVABLE.index(highway),
                 ways.speeds.code(parse_maxspeed(tags.get("maxspeed"))),
                 ways.names.code(tags.get("name", "").strip()),
                 ways.road_refs.code(tags.get("ref", "").strip()),
                 ways.junctions.code(junction if junction in _ROUNDABOUT else ""),
                 int(is_tolled(tags)))
        ways.way_id.append(obj.id)
        ways.direction.append(_direction(tags))
        ways.highway.append(codes[0])
        ways.maxspeed.append(codes[1])
        ways.name.append(codes[2])
        ways.ref.append(codes[3])
        ways.junction.append(codes[4])
        ways.toll.append(codes[5])
        ways.key.append(ways.keys.code(codes))  # chains merge only with equal keys
    return ways


def _np(buf: array, dtype: Any) -> np.ndarray:
    return np.frombuffer(buf, dtype=dtype) if len(buf) else np.zeros(0, dtype=dtype)


def _pieces(ways: _Ways, bbox: tuple[float, float, float, float] | None,
            report: ImportReport) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                           np.ndarray]:
    """Every way cut into pieces at missing nodes and the bbox, repeated references dropped:
    the kept references' ids, lon, lat, and each piece's first position and way."""
    refs, lon, lat = _np(ways.refs, np.int64), _np(ways.lon, np.float64), _np(ways.lat, np.float64)
    owner = _np(ways.way_of_ref, np.int32)
    ok = ~np.isnan(lon)
    if bbox is not None:
        ok &= (bbox[0] <= lon) & (lon <= bbox[2]) & (bbox[1] <= lat) & (lat <= bbox[3])
    report.missing_node_refs += int((~ok).sum())
    if not ok.any():
        empty = np.zeros(0, dtype=np.int64)
        return empty, np.zeros(0), np.zeros(0), empty, empty
    same = np.zeros(len(refs), dtype=bool)  # the reference before is of the same way and kept
    same[1:] = (owner[1:] == owner[:-1]) & ok[:-1]
    run_start = ok & ~same
    repeated = np.zeros(len(refs), dtype=bool)
    repeated[1:] = same[1:] & ok[1:] & (refs[1:] == refs[:-1])
    keep = ok & ~repeated
    run = np.cumsum(run_start) - 1  # the run of each kept reference
    run_way = owner[run_start]
    sizes = np.bincount(run[keep], minlength=int(run_start.sum()))
    report.pieces_dropped += int((sizes == 1).sum())
    report.ways_kept += len(np.unique(run_way[sizes >= 2]))
    keep &= (sizes >= 2)[run]
    kept_run = run[keep]
    first = np.ones(len(kept_run), dtype=bool)
    first[1:] = kept_run[1:] != kept_run[:-1]
    starts = np.flatnonzero(first)
    return (refs[keep], lon[keep], lat[keep], starts,
            run_way[kept_run[starts]] if len(starts) else np.zeros(0, np.int32))


def _chains(node: np.ndarray, starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pieces split at nodes shared with other pieces (or repeated within one), as
    ``formats.osm`` splits them: each chain's first and last position (``node`` is each
    position's dense node index)."""
    total = len(node)
    last = np.zeros(total, dtype=bool)
    last[np.concatenate((starts[1:] - 1, [total - 1]))] = True
    piece_first = np.zeros(total, dtype=bool)
    piece_first[starts] = True
    weight = np.where(piece_first | last, 2, 1)
    uses = np.bincount(node, weights=weight)
    cut = ~piece_first & ~last & (uses[node] > 1)
    chain_first = np.flatnonzero(piece_first | cut)
    chain_last = np.flatnonzero(last | cut)
    return chain_first, chain_last


def _merge(first: np.ndarray, last: np.ndarray, direction: np.ndarray, key: np.ndarray,
           n_nodes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Chains joined through degree-two nodes where they agree (``formats.osm``'s
    ``_merge_degree_two``, in its order): each merged chain's parts as (chain, reversed), and
    where each merged chain's parts begin (one more entry than merged chains)."""
    c = len(first)
    ends = np.empty(2 * c, dtype=np.int64)
    ends[0::2], ends[1::2] = first, last
    order = np.argsort(ends, kind="stable")
    count = np.bincount(ends, minlength=n_nodes)
    begin = np.concatenate(([0], np.cumsum(count)))
    two = np.flatnonzero(count == 2)
    a = order[begin[two]] // 2
    b = order[begin[two] + 1] // 2
    flow_a = np.where(last[a] == two, direction[a], -direction[a])
    flow_b = np.where(first[b] == two, direction[b], -direction[b])
    through = np.zeros(n_nodes, dtype=bool)
    through[two] = (a != b) & (key[a] == key[b]) & (flow_a == flow_b)
    t0 = np.full(n_nodes, -1, dtype=np.int64)
    t1 = np.full(n_nodes, -1, dtype=np.int64)
    t0[two], t1[two] = a, b
    # The nodes in the order chains first name them (the insertion order of osm's ``ends``).
    named = np.flatnonzero(count > 0)
    visit = named[np.argsort(order[begin[named]], kind="stable")]
    visit = visit[~through[visit]]

    # The walk reads single entries: array.array's are read faster than numpy's, and the
    # numpy temporaries go first (a region's walk is where the import's memory peaks).
    F, L = array("q", first.tobytes()), array("q", last.tobytes())
    T0, T1 = array("q", t0.tobytes()), array("q", t1.tobytes())
    thru = bytearray(through.tobytes())
    order_l, begin_l = array("q", order.tobytes()), array("q", begin.tobytes())
    visit_l = array("q", visit.tobytes())
    del ends, order, count, begin, two, a, b, flow_a, flow_b, through, t0, t1, named, visit
    used = bytearray(c)
    parts, revs, bounds = array("q"), array("b"), array("q", [0])

    def walk(start: int, chain: int) -> None:
        end = start
        while True:
            rev = F[chain] != end
            parts.append(chain)
            revs.append(rev)
            used[chain] = 1
            end = F[chain] if rev else L[chain]
            if not thru[end]:
                break
            chain = T1[end] if T0[end] == chain else T0[end]
            if used[chain]:
                break
        bounds.append(len(parts))

    for node in visit_l:
        for e in range(begin_l[node], begin_l[node + 1]):
            chain = order_l[e] // 2
            if not used[chain]:
                walk(node, chain)
    for chain in np.flatnonzero(np.frombuffer(bytes(used), dtype=np.uint8) == 0).tolist():
        if not used[chain]:  # closed rings of degree-two nodes: start anywhere
            walk(F[chain], chain)
    return (_np(parts, np.int64), _np(revs, np.int8).astype(bool), _np(bounds, np.int64))


def _gather(chain_first: np.ndarray, chain_last: np.ndarray, parts: np.ndarray,
            revs: np.ndarray, bounds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The positions of each merged chain's nodes, end to end, and where each begins."""
    lo, hi = chain_first[parts], chain_last[parts]
    lead = np.zeros(len(parts), dtype=bool)
    lead[bounds[:-1]] = True
    take = hi - lo + 1 - (~lead)  # a later part's first node is the one before's last
    offsets = np.concatenate(([0], np.cumsum(take)))
    group = np.repeat(np.arange(len(parts)), take)
    step = np.arange(offsets[-1]) - offsets[group] + (~lead)[group]
    positions = np.where(revs[group], hi[group] - step, lo[group] + step)
    sizes = np.add.reduceat(take, bounds[:-1]) if len(parts) else np.zeros(0, np.int64)
    return positions, np.concatenate(([0], np.cumsum(sizes)))


def _unique_in_order(group: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per group (ascending, contiguous), its values without repeats in first-seen order."""
    order = np.lexsort((values, group))
    g, v = group[order], values[order]
    new = np.ones(len(order), dtype=bool)
    new[1:] = (g[1:] != g[:-1]) | (v[1:] != v[:-1])
    keep = np.sort(order[new])
    return group[keep], values[keep]


def _str_column(codes: np.ndarray, texts: Sequence[str], strings: binary._Strings
                ) -> np.ndarray:
    """A string column's indices into the folder's table (-1 where absent), the table filled
    in the order the features name its strings, as ``formats.binary`` fills it."""
    present = codes >= 0
    shown = codes[present]
    out = np.full(len(codes), -1, dtype=np.int32)
    if not len(shown):
        return out
    distinct, first = np.unique(shown, return_index=True)
    table = np.zeros(int(distinct.max()) + 1, dtype=np.int32)
    for k in np.argsort(first, kind="stable").tolist():
        table[distinct[k]] = strings.add(texts[distinct[k]])
    out[present] = table[shown]
    return out


def import_osm_binary(path: str | Path, output: str | Path, *,
                      bbox: tuple[float, float, float, float] | None = None,
                      all_components: bool = False, roads: str | None = None,
                      highways: Sequence[str] | None = None, units: str | None = None
                      ) -> tuple[dict[str, Any], ImportReport]:
    """Import the drivable roads of an OpenStreetMap extract into a binary network folder.

    Parameters
    ----------
    path, bbox, all_components, roads, highways, units
        As for :func:`vpcro.formats.osm.import_osm`.
    output
        The ``NAME.vpcro`` folder to write (replaced only if it is a vpcro network folder).

    Returns
    -------
    tuple of (dict, ImportReport)
        The network's ``metadata`` (as ``import_osm``'s document has it) and the counts of what
        was read, kept and dropped. The folder holds what writing ``import_osm``'s document
        in the binary format holds, array for array.

    Raises
    ------
    VpcroError
        As ``import_osm``; and when ``output`` cannot be written or is something else.
    """
    path, chosen, roads = check_arguments(path, bbox, roads, highways, units)
    binary.check_replaceable(Path(output))
    report = ImportReport()
    ways = _read(path, report, chosen)
    refs, lon, lat, piece_start, piece_way = _pieces(ways, bbox, report)
    if not len(piece_start):
        raise no_roads(path, bbox, chosen, roads)
    del ways.refs, ways.lon, ways.lat, ways.way_of_ref
    node_id, node = np.unique(refs, return_inverse=True)
    node = node.reshape(-1)
    chain_first, chain_last = _chains(node, piece_start)
    chain_piece = np.searchsorted(piece_start, chain_first, side="right") - 1
    chain_way = piece_way[chain_piece]
    w_dir = _np(ways.direction, np.int8).astype(np.int64)
    w_key = _np(ways.key, np.int32)
    parts, revs, bounds = _merge(node[chain_first], node[chain_last], w_dir[chain_way],
                                 w_key[chain_way], len(node_id))
    del chain_piece
    positions, offsets = _gather(chain_first, chain_last, parts, revs, bounds)
    del chain_first, chain_last
    sizes = np.diff(offsets)
    m_lon, m_lat, m_ref = lon[positions], lat[positions], refs[positions]
    del lon, lat, refs, node, positions
    lengths = geodesic_lengths(m_lon, m_lat, sizes)

    lead = parts[bounds[:-1]]  # each merged chain's first chain, whose tags it has
    lead_rev = revs[bounds[:-1]]
    way = chain_way[lead]
    direction = np.where(lead_rev, -w_dir[way], w_dir[way])
    part_group = np.repeat(np.arange(len(lead)), np.diff(bounds))
    wgroup, wvalues = _unique_in_order(part_group, _np(ways.way_id, np.int64)[chain_way[parts]])
    del parts, revs, part_group, chain_way
    way_offsets = np.concatenate(([0], np.cumsum(np.bincount(wgroup, minlength=len(lead)))))

    # Directed segments: each merged chain along its flow, two-way ones also against it.
    twice = direction == 0
    per = 1 + twice
    seg_chain = np.repeat(np.arange(len(lead)), per)
    seg_rev = np.zeros(len(seg_chain), dtype=bool)
    seg_rev[np.cumsum(per)[twice] - 1] = True
    seg_rev |= np.repeat(direction < 0, per)
    first_ref, last_ref = m_ref[offsets[:-1]], m_ref[offsets[1:] - 1]
    ends_id = np.unique(np.concatenate((first_ref, last_ref)))
    from_id = np.where(seg_rev, last_ref[seg_chain], first_ref[seg_chain])
    to_id = np.where(seg_rev, first_ref[seg_chain], last_ref[seg_chain])
    tails, heads = np.searchsorted(ends_id, from_id), np.searchsorted(ends_id, to_id)
    n = len(ends_id)
    keep_node, keep_seg = kept_component(tails, heads, n, all_components, report)

    seg_chain, seg_rev = seg_chain[keep_seg], seg_rev[keep_seg]
    from_id, to_id = from_id[keep_seg], to_id[keep_seg]
    del tails, heads, keep_seg
    w_speed = np.array([math.nan if v is None else v for v in ways.speeds.values()])
    speed = w_speed[_np(ways.maxspeed, np.int32)[way]]
    defaulted = np.isnan(speed)
    report.free_flow_defaulted = int(defaulted[seg_chain].sum())
    counted = np.unique(seg_chain)
    road_m = 0.0
    for metres in lengths[counted].tolist():  # summed as osm sums them, to the same float
        road_m += metres / 1000.0
    report.road_km = road_m
    node_ids = ends_id[keep_node]
    report.nodes, report.segments = len(node_ids), len(seg_chain)
    if not len(seg_chain):
        raise VpcroError(f"{output}: no segments (LineString features): nothing to route on")

    highway = _np(ways.highway, np.int8)[way]
    tolled = _np(ways.toll, np.int8)[way].astype(bool)
    junction = _np(ways.junction, np.int32)[way]
    metadata = import_metadata(path, bbox, chosen, roads, int(tolled[seg_chain].sum()),
                               report, units)
    head = {"type": "FeatureCollection", "metadata": metadata}

    # The features: the kept nodes in id order, then the kept segments. Each array is saved
    # as soon as it is made, and let go.
    made = _Features(
        node_ids=node_ids, ends_id=ends_id, first_ref=first_ref, last_ref=last_ref,
        offsets=offsets, sizes=sizes, seg_chain=seg_chain, seg_rev=seg_rev, from_id=from_id,
        to_id=to_id, lengths=lengths, twice=twice, way=way, highway=highway, speed=speed,
        defaulted=defaulted, tolled=tolled, junction=junction, wvalues=wvalues,
        way_offsets=way_offsets)
    with binary.FolderWriter(Path(output)) as writer:
        specs = _write_features(writer, made, ways, m_lon, m_lat, m_ref)
        del m_lon, m_lat, m_ref
        k, m = len(node_ids), len(seg_chain)
        seg_class = np.array([CLASSES.index(DEFAULT_TRAFFIC[h]) for h in DRIVABLE])[
            highway[seg_chain]]
        net = build_network(
            node_ids.tolist(), made.node_xy[:, 0], made.node_xy[:, 1],
            tail=np.searchsorted(node_ids, from_id), head=np.searchsorted(node_ids, to_id),
            length_mi=made.chain_m[seg_chain] / METRES_PER_MILE, traffic=seg_class,
            feature=np.arange(k, k + m), reversed_=np.zeros(m, dtype=bool),
            toll=tolled[seg_chain], toll_usd=np.full(m, math.nan), metadata=metadata,
            source=str(output))
        classes = np.concatenate((np.full(k, -1, np.intp), seg_class))[None, :]
        writer.add_network(net, classes)
        writer.finish(head, specs, [], net, k + m)
    return metadata, report


@dataclass
class _Features:
    """What the features' columns are made from (see ``import_osm_binary``)."""

    node_ids: np.ndarray
    ends_id: np.ndarray
    first_ref: np.ndarray
    last_ref: np.ndarray
    offsets: np.ndarray
    sizes: np.ndarray
    seg_chain: np.ndarray
    seg_rev: np.ndarray
    from_id: np.ndarray
    to_id: np.ndarray
    lengths: np.ndarray
    twice: np.ndarray
    way: np.ndarray
    highway: np.ndarray
    speed: np.ndarray
    defaulted: np.ndarray
    tolled: np.ndarray
    junction: np.ndarray
    wvalues: np.ndarray
    way_offsets: np.ndarray
    node_xy: np.ndarray | None = None
    chain_m: np.ndarray | None = None


def _write_features(writer: binary.FolderWriter, x: _Features, ways: _Ways,
                    m_lon: np.ndarray, m_lat: np.ndarray, m_ref: np.ndarray) -> dict:
    """Save the document's arrays (``formats.binary``'s layout, in its order: feature kinds,
    positions, each property column, the string table); the column specs. Sets ``x.node_xy``
    and ``x.chain_m``, which the network is built from."""
    node_ids, seg_chain, offsets = x.node_ids, x.seg_chain, x.offsets
    k, m = len(node_ids), len(seg_chain)
    f = k + m
    n = len(x.ends_id)
    node_xy = np.empty((n, 2))
    node_xy[np.searchsorted(x.ends_id, x.first_ref)] = np.column_stack(
        (m_lon[offsets[:-1]], m_lat[offsets[:-1]]))
    node_xy[np.searchsorted(x.ends_id, x.last_ref)] = np.column_stack(
        (m_lon[offsets[1:] - 1], m_lat[offsets[1:] - 1]))
    x.node_xy = node_xy = node_xy[np.searchsorted(x.ends_id, node_ids)]
    writer.add("feature.kind", np.concatenate((np.zeros(k, np.int8), np.ones(m, np.int8))))
    seg_sizes = x.sizes[seg_chain]
    ends = np.cumsum(seg_sizes)
    total = int(ends[-1]) if m else 0

    def blocks():
        """Each segment's positions among the merged chains' (backwards for a reversed one),
        a block of segments at a time: one block's temporaries, never the region's."""
        for lo in range(0, m, _BLOCK):
            hi = min(lo + _BLOCK, m)
            group = np.repeat(np.arange(lo, hi), seg_sizes[lo:hi])
            step = np.arange(int(ends[lo] - seg_sizes[lo]), int(ends[hi - 1]))
            step -= (ends - seg_sizes)[group]
            chains = seg_chain[group]
            yield np.where(x.seg_rev[group], offsets[1:][chains] - 1 - step,
                           offsets[:-1][chains] + step)

    writer.add_blocks("positions", "<f8", (k + total, 2), itertools.chain(
        [node_xy], (np.column_stack((m_lon[at], m_lat[at])) for at in blocks())))
    pos_offsets = np.zeros(f + 1, dtype=np.int64)
    pos_offsets[1:k + 1] = np.arange(1, k + 1)
    pos_offsets[k + 1:] = k + ends
    writer.add("positions.offsets", pos_offsets)
    del pos_offsets

    strings = binary._Strings()
    specs: list[list[str]] = []

    def add(key: str, kind: str, parts: dict[str, np.ndarray]) -> None:
        name = f"p{len(specs)}"
        specs.append([key, kind, name])
        for part, arr in parts.items():
            writer.add(f"{name}.{part}", arr)

    is_node = np.zeros(f, dtype=bool)
    is_node[:k] = True
    add("id", "int", {"values": np.concatenate((node_ids, np.zeros(m, np.int64))),
                      "present": is_node})
    for key, ids in (("from", x.from_id), ("to", x.to_id)):
        add(key, "int", {"values": np.concatenate((np.zeros(k, np.int64), ids)),
                         "present": ~is_node})
    low = SEGMENT_LENGTH_M.low
    x.chain_m = chain_m = np.array([max(round(v, 3), low) for v in x.lengths.tolist()])
    add("length_m", "float", {"values": np.concatenate((np.full(k, math.nan),
                                                        chain_m[seg_chain]))})

    def strs(values_by_chain: np.ndarray, texts: Sequence[str]) -> dict[str, np.ndarray]:
        codes = np.concatenate((np.full(k, -1), values_by_chain[seg_chain]))
        return {"index": _str_column(codes, texts, strings)}

    def flags(values_by_segment: np.ndarray) -> dict[str, np.ndarray]:
        return {"values": np.concatenate((np.full(k, -1, np.int8),
                                          values_by_segment.astype(np.int8)))}

    highway = x.highway
    traffic_names = sorted(set(DEFAULT_TRAFFIC.values()))
    traffic = np.array([traffic_names.index(DEFAULT_TRAFFIC[h]) for h in DRIVABLE])[highway]
    add("traffic", "str", strs(traffic, traffic_names))
    add("oneway", "bool", flags(np.ones(m, dtype=bool)))
    add("two_way_road", "bool", flags(x.twice[seg_chain]))
    add("highway", "str", strs(highway.astype(np.int64), DRIVABLE))
    add("name", "str", strs(_np(ways.name, np.int32)[x.way], ways.names.values()))
    add("ref", "str", strs(_np(ways.ref, np.int32)[x.way], ways.road_refs.values()))
    add("osm_way_ids", "intlist", {
        "values": _repeat_lists(x.wvalues, x.way_offsets, seg_chain),
        "offsets": _list_offsets(np.diff(x.way_offsets)[seg_chain], k),
        "present": ~is_node})
    name = f"p{len(specs)}"
    specs.append(["osm_node_ids", "intlist", name])
    writer.add_blocks(f"{name}.values", "<i8", (total,), (m_ref[at] for at in blocks()))
    writer.add(f"{name}.offsets", _list_offsets(seg_sizes, k))
    writer.add(f"{name}.present", ~is_node)
    default_kph = np.array([DEFAULT_SPEED_KPH[h] for h in DRIVABLE])[highway]
    add("free_flow_kph", "float", {"values": np.concatenate((
        np.full(k, math.nan), np.where(x.defaulted, default_kph, x.speed)[seg_chain]))})
    add("free_flow_source", "str", strs(x.defaulted.astype(np.int64), ("maxspeed", "default")))
    # toll and junction: present on some segments only; a column where the first feature
    # that has the key puts it (toll before junction within a feature).
    seg_toll = x.tolled[seg_chain]
    seg_junction = x.junction[seg_chain]
    junction_texts = ways.junctions.values()
    has_junction = np.array([bool(t) for t in junction_texts])[seg_junction]
    later = []
    if seg_toll.any():
        later.append((int(np.argmax(seg_toll)), 0, "toll"))
    if has_junction.any():
        later.append((int(np.argmax(has_junction)), 1, "junction"))
    for _, _, key in sorted(later):
        if key == "toll":
            add("toll", "bool", {"values": np.concatenate((
                np.full(k, -1, np.int8), np.where(seg_toll, 1, -1).astype(np.int8)))})
        else:
            codes = np.concatenate((np.full(k, -1), np.where(has_junction, seg_junction, -1)))
            add("junction", "str", {"index": _str_column(codes, junction_texts, strings)})
    for name, arr in strings.arrays().items():
        writer.add(name, arr)
    return {"properties": specs, "feature": [], "geometry": []}


def _list_offsets(sizes: np.ndarray, k: int) -> np.ndarray:
    """Offsets of an intlist column: ``k`` empty lists (the nodes), then lists of ``sizes``."""
    return np.concatenate(([0], np.zeros(k, np.int64), np.cumsum(sizes)))


def _repeat_lists(flat: np.ndarray, offsets: np.ndarray, which: np.ndarray) -> np.ndarray:
    """The lists ``which`` (indices into lists held end to end in ``flat`` with ``offsets``),
    end to end."""
    sizes = np.diff(offsets)[which]
    group = np.repeat(np.arange(len(which)), sizes)
    start = np.concatenate(([0], np.cumsum(sizes)[:-1]))
    step = np.arange(int(sizes.sum())) - start[group]
    return flat[offsets[:-1][which][group] + step]
