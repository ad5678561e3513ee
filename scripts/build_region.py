"""Build a SYNTHETIC region road network as an OpenStreetMap ``.osm.pbf``: a grid of shifted
copies of one extract, for measuring vpcro at region scale (millions of nodes).

    pip install -e '.[osm]'
    python scripts/build_region.py --rows 10 --cols 10 --out build/region-10x10.osm.pbf

The region is modelled from copies, never real: no place has these roads. Each copy is the
extract's roads (every way with a ``highway`` tag, its tags unchanged, and the nodes it uses;
node tags, buildings and relations are left out), moved by whole multiples of the extract's
bounding box plus ``--gap`` degrees (east by column, north by row) and renumbered: node ids
offset by the copy's index times ``NODE_STRIDE`` (a power of ten above the extract's largest
node id), way ids likewise by a stride above its largest way id. Copy 0 (row 0, column 0) is
the extract itself, ids and positions unchanged.

Neighbouring copies are joined by new two-way motorway ways (``highway=motorway``,
``oneway=no``, ``name=region joint``; ids above every copy's): each copy's easternmost node on
a motorway or trunk road to the westernmost such node of the copy east of it, and its
northernmost to the southernmost of the copy north of it. The nodes are chosen among those of
the extract's own network (``vpcro.formats.osm.import_osm``, the largest strongly connected
component), so that the joined copies are one strongly connected network; any road class
serves where an extract has no motorway or trunk road.

The output is written streaming, copy by copy (nodes of every copy first, then ways, as
OpenStreetMap files order them): only the extract itself is held in memory, never the region.
It goes to a temporary file renamed at the end; an existing ``--out`` is replaced only when
this script wrote it (its header's ``generator`` says so), and refused otherwise.

With the default extract, ``data/osm/porto_portugal.osm.pbf`` (provenance in
``data/osm/README.md``; © OpenStreetMap contributors, ODbL 1.0), 10 x 10 copies give about
5.2 million network nodes on all roads once imported with ``vpcro network import-osm --roads
all`` (52,035 a copy), from 35 million OSM nodes and 5.1 million ways.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
EXTRACT = ROOT / "data" / "osm" / "porto_portugal.osm.pbf"
#: What the output's header says wrote it: an existing file is replaced only if it says this.
GENERATOR = "vpcro scripts/build_region.py (synthetic region of shifted copies)"
#: Degrees between neighbouring copies, beyond the extract's bounding box.
DEFAULT_GAP_DEG = 0.02
_JOINT_CLASSES = ("motorway", "trunk")
_JOINT_TAGS = {"highway": "motorway", "oneway": "no", "name": "region joint"}


def _stride(largest: int) -> int:
    """The smallest power of ten above ``largest``."""
    return 10 ** (len(str(max(int(largest), 1))))


class Extract:
    """The extract's roads, held once: its highway ways (ids, tags, node refs) and the nodes
    they use (ids sorted, coordinates in units of 1e-7 degree, as OSM stores them)."""

    def __init__(self, path: Path) -> None:
        import osmium

        self.way_ids: list[int] = []
        self.way_tags: list[list[tuple[str, str]]] = []
        self.way_refs: list[np.ndarray] = []
        for way in osmium.FileProcessor(str(path), osmium.osm.WAY).with_filter(
                osmium.filter.KeyFilter("highway")):
            self.way_ids.append(way.id)
            self.way_tags.append([(t.k, t.v) for t in way.tags])
            self.way_refs.append(np.fromiter((n.ref for n in way.nodes), dtype=np.int64))
        if not self.way_ids:
            raise SystemExit(f"{path}: no highway ways to copy")
        used = np.unique(np.concatenate(self.way_refs))
        ids, x, y = [], [], []
        for node in osmium.FileProcessor(str(path), osmium.osm.NODE):
            loc = node.location
            if loc.valid():
                ids.append(node.id)
                x.append(loc.x)
                y.append(loc.y)
        ids_a = np.array(ids, dtype=np.int64)
        keep = np.isin(ids_a, used)
        order = np.argsort(ids_a[keep], kind="stable")
        self.node_ids = ids_a[keep][order]
        self.node_x = np.array(x, dtype=np.int64)[keep][order]
        self.node_y = np.array(y, dtype=np.int64)[keep][order]
        self.node_stride = _stride(int(self.node_ids.max()) if len(self.node_ids) else 1)
        self.way_stride = _stride(max(self.way_ids))

    def bbox_units(self) -> tuple[int, int, int, int]:
        """West, south, east, north of the nodes, in 1e-7 degree."""
        return (int(self.node_x.min()), int(self.node_y.min()),
                int(self.node_x.max()), int(self.node_y.max()))


def joint_nodes(path: Path, extract: Extract) -> dict[str, int]:
    """The extract's network nodes where joints attach: ``east``, ``west``, ``north``,
    ``south``, each the extreme node of a motorway or trunk segment (of any segment if there
    is none) in the largest strongly connected component."""
    from vpcro.formats.osm import import_osm

    doc, _ = import_osm(path, roads="all")
    feats = doc["features"]
    segs = [f["properties"] for f in feats if f["geometry"]["type"] == "LineString"]
    chosen = {p[k] for p in segs if p["highway"] in _JOINT_CLASSES for k in ("from", "to")}
    if not chosen:
        chosen = {p[k] for p in segs for k in ("from", "to")}
    ids = np.array(sorted(chosen), dtype=np.int64)
    pos = np.searchsorted(extract.node_ids, ids)
    x, y = extract.node_x[pos], extract.node_y[pos]
    # Ties go to the smallest id: the same nodes every run.
    return {"east": int(ids[np.argmax(x)]), "west": int(ids[np.argmin(x)]),
            "north": int(ids[np.argmax(y)]), "south": int(ids[np.argmin(y)])}


def _is_ours(path: Path) -> bool:
    import osmium

    try:
        reader = osmium.io.Reader(str(path), osmium.osm.NOTHING)
        try:
            return reader.header().get("generator") == GENERATOR
        finally:
            reader.close()
    except RuntimeError:
        return False


def build_region(source: Path, out: Path, rows: int, cols: int,
                 gap_deg: float = DEFAULT_GAP_DEG) -> dict[str, int]:
    """Write the region of ``rows`` x ``cols`` copies of ``source`` to ``out`` (see the module
    docstring) and return what it holds: ``nodes``, ``ways``, ``joints``, ``node_stride``,
    ``way_stride``, ``dx_units`` and ``dy_units`` (the shift between copies, 1e-7 degree)."""
    import osmium

    if rows < 1 or cols < 1:
        raise SystemExit("--rows and --cols must be at least 1")
    if out.exists() and not (out.is_file() and _is_ours(out)):
        raise SystemExit(f"{out}: exists and was not written by this script; refusing to "
                         f"replace it")
    extract = Extract(source)
    west, south, east, north = extract.bbox_units()
    gap = round(gap_deg * 1e7)
    dx, dy = east - west + gap, north - south + gap
    if north + (rows - 1) * dy > 89 * 10**7 or east + (cols - 1) * dx > 180 * 10**7:
        raise SystemExit(f"{rows} x {cols} copies do not fit on the globe from this extract")
    ends = joint_nodes(source, extract)
    copies = rows * cols
    if (copies + 1) * extract.node_stride >= 2**62:
        raise SystemExit("too many copies for 64-bit node ids")

    header = osmium.io.Header()
    header.set("generator", GENERATOR)
    header.add_box(osmium.osm.Box(
        osmium.osm.Location(west / 1e7, south / 1e7),
        osmium.osm.Location((east + (cols - 1) * dx) / 1e7, (north + (rows - 1) * dy) / 1e7)))
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}.osm.pbf")
    if tmp.exists():
        tmp.unlink()
    counts = {"nodes": 0, "ways": 0, "joints": 0, "node_stride": extract.node_stride,
              "way_stride": extract.way_stride, "dx_units": dx, "dy_units": dy}
    try:
        writer = osmium.SimpleWriter(str(tmp), 1 << 22, header)
        try:
            node_ids = extract.node_ids.tolist()
            for k in range(copies):
                r, c = divmod(k, cols)
                offset = k * extract.node_stride
                xs = (extract.node_x + c * dx).tolist()
                ys = (extract.node_y + r * dy).tolist()
                for i, x, y in zip(node_ids, xs, ys):
                    writer.add_node(osmium.osm.mutable.Node(
                        id=i + offset, location=osmium.osm.Location(x / 1e7, y / 1e7)))
                counts["nodes"] += len(node_ids)
            for k in range(copies):
                offset, way_offset = k * extract.node_stride, k * extract.way_stride
                for wid, tags, refs in zip(extract.way_ids, extract.way_tags,
                                           extract.way_refs):
                    writer.add_way(osmium.osm.mutable.Way(
                        id=wid + way_offset, nodes=(refs + offset).tolist(), tags=tags))
                counts["ways"] += len(extract.way_ids)
            joint_id = copies * extract.way_stride
            for k in range(copies):
                r, c = divmod(k, cols)
                for nb, here, there in (((r, c + 1), "east", "west"),
                                        ((r + 1, c), "north", "south")):
                    if nb[0] >= rows or nb[1] >= cols:
                        continue
                    other = nb[0] * cols + nb[1]
                    joint_id += 1
                    writer.add_way(osmium.osm.mutable.Way(
                        id=joint_id, tags=_JOINT_TAGS,
                        nodes=[ends[here] + k * extract.node_stride,
                               ends[there] + other * extract.node_stride]))
                    counts["joints"] += 1
        finally:
            writer.close()
        os.replace(tmp, out)
    except BaseException:
        if tmp.exists():
            tmp.unlink()
        raise
    return counts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=10, help="copies north to south [10]")
    parser.add_argument("--cols", type=int, default=10, help="copies west to east [10]")
    parser.add_argument("--out", type=Path, required=True, help="the .osm.pbf to write")
    parser.add_argument("--source", type=Path, default=EXTRACT,
                        help="the extract to copy [data/osm/porto_portugal.osm.pbf]")
    parser.add_argument("--gap", type=float, default=DEFAULT_GAP_DEG,
                        help=f"degrees between copies [{DEFAULT_GAP_DEG}]")
    args = parser.parse_args(argv)
    # Ended by a signal, the temporary file is removed as on an error.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))
    if not (0 < args.gap <= 10 and math.isfinite(args.gap)):
        raise SystemExit("--gap must be more than 0 and at most 10 degrees")
    if not args.source.is_file():
        raise SystemExit(f"{args.source}: no such OSM file")
    counts = build_region(args.source, args.out, args.rows, args.cols, args.gap)
    print(f"wrote {args.out}: SYNTHETIC region of {args.rows} x {args.cols} copies of "
          f"{args.source.name}: {counts['nodes']} nodes, {counts['ways']} ways, "
          f"{counts['joints']} joints")
    return 0


if __name__ == "__main__":
    sys.exit(main())
