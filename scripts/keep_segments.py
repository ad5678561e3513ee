"""Rebuild a shipped network's roads onto the segments it has: what a fresh OpenStreetMap import
adds to each segment (``ADDED``), nothing else changed, so that the segments' order and
indices (and the traffic simulated on them) stay as they are.

Not a vpcro module: the network build scripts import it from beside them. Each segment of the
built file must be made up, end to end by OSM nodes, of segments of the import that agree with
it on ``AGREED``, its ways, its name and its geometry (to 6 decimals, about 0.1 m); the import
may split it where it has split since (at a change of name or ref), and the segment then stays
one, its refs joined with "; " as its name was.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import compare_networks  # noqa: E402  (a sibling script)

#: What a rebuild that keeps the segments adds to them from the import.
ADDED = ("ref", "junction")
#: What the import and the kept segment must agree on: every piece has the segment's value.
AGREED = ("highway", "oneway", "two_way_road", "free_flow_kph", "free_flow_source", "toll")


def joined(values) -> str:
    """The distinct non-empty texts in order, joined with "; " (how the import joined the names
    of the ways one segment was merged from before it split at a change of name)."""
    return "; ".join(dict.fromkeys(v for v in values if v))


def pieces_along(props: dict, by_start: dict) -> list[dict] | None:
    """The import's segments that make up one segment (its OSM nodes, in driving order, end to
    end), or None when they do not."""
    ids, out, at = props["osm_node_ids"], [], 0
    while at < len(ids) - 1:
        piece = by_start.get((ids[at], ids[at + 1]))
        if piece is None or ids[at:at + len(piece["osm_node_ids"])] != piece["osm_node_ids"]:
            return None
        out.append(piece)
        at += len(piece["osm_node_ids"]) - 1
    return out


def add_from_import(built: dict, doc: dict) -> list[str]:
    """Give each segment of ``built`` (in place) the ``ADDED`` properties of the import ``doc``'s
    segments along it, keeping everything else; returns what does not match, a line each."""
    by_start, geometry = {}, {}
    for f in doc["features"]:
        props = f["properties"]
        if "from" in props:
            by_start[tuple(props["osm_node_ids"][:2])] = props
            geometry[id(props)] = _rounded(f["geometry"]["coordinates"])
    problems = []
    for i, f in enumerate(built["features"]):
        props = f["properties"]
        if "from" not in props:
            continue
        where = f"feature {i} ({props['from']} -> {props['to']})"
        pieces = pieces_along(props, by_start)
        if pieces is None:
            problems.append(f"{where}: not made up of segments of the import")
            continue
        wrong = [k for k in AGREED if any(p.get(k) != props.get(k) for p in pieces)]
        # The import listed a segment's ways, and joined their names, in the order it walked
        # the road's chain, which may be against the driving order: the segment's first way
        # tells which.
        ways = [w for p in pieces for w in p["osm_way_ids"]]
        if sorted(set(ways)) != sorted(props["osm_way_ids"]):
            wrong.append("osm_way_ids")
        first_way = props["osm_way_ids"][0] if props["osm_way_ids"] else None
        chain = (pieces[::-1] if first_way not in pieces[0]["osm_way_ids"]
                 and first_way in pieces[-1]["osm_way_ids"] else pieces)
        if joined(p["name"] for p in chain) != props["name"]:
            wrong.append("name")
        coords = [geometry[id(pieces[0])][0]] + [c for p in pieces for c in geometry[id(p)][1:]]
        if coords != _rounded(f["geometry"]["coordinates"]):
            wrong.append("geometry")
        if abs(sum(p["length_m"] for p in pieces) - props["length_m"]) > 0.051 * len(pieces):
            wrong.append("length_m")
        junctions = {p.get("junction") for p in pieces}
        if len(junctions) > 1:
            wrong.append("junction (a roundabout and not)")
        # A ref tag may hold several (OSM's "IC 1;IC 23"): each once, in the same list.
        added = {"ref": joined(r.strip() for p in chain for r in p.get("ref", "").split(";")),
                 "junction": junctions.pop()}
        wrong += [k for k in ADDED if k in props and props[k] != added[k]]
        if wrong:
            problems.append(f"{where}: differs from the import in {', '.join(wrong)}")
            continue
        out = {}
        for key, value in props.items():
            if key not in ADDED:
                out[key] = value
            if key == "name":
                out["ref"] = added["ref"]
        if added["junction"]:
            out["junction"] = added["junction"]
        f["properties"] = out
    return problems


def write_document(doc: dict, output: Path) -> str:
    """Write ``doc`` compactly (temporary file, then renamed); returns its text."""
    text = json.dumps(doc, ensure_ascii=False, separators=(",", ":")) + "\n"
    tmp_out = output.with_name(output.name + ".tmp")
    tmp_out.write_text(text, encoding="utf-8")
    tmp_out.replace(output)
    return text


#: What the metadata of a network rebuilt this way may gain, besides ``ADDED`` on segments.
MAY_ADD = (*ADDED, "refs", "units", "units_source")


def _rounded(coords: list) -> list:
    return [[round(x, 6), round(y, 6)] for x, y in coords]


def refs_note(imported_with: str, built: str) -> str:
    """The metadata's ``refs``: where the added properties come from."""
    return (f"ref and junction of every segment from the OpenStreetMap extract ({imported_with}), "
            f"added to the segments of the build of {built} without changing them: the refs "
            "of a segment made of several ways are joined with '; ', as its name")


def check_only_added(before: dict, after: dict, source: Path) -> None:
    """Print what differs between the document before and after; exit unless the differences
    are ``MAY_ADD`` keys added."""
    diff = compare_networks.differences(before, after)
    print(f"against {source}:", *compare_networks.report(diff), sep="\n  ")
    if not compare_networks.only_added(diff, MAY_ADD):
        sys.exit(f"the rebuild differs from {source} beyond the keys it may add")


def rebuild(built: dict, doc: dict, source: Path, output: Path, units: dict[str, str],
            otherwise: str) -> str:
    """``built`` (read from ``source``) with what the import ``doc`` adds to its segments, the
    metadata's ``refs`` note and ``units``, checked (``check_only_added``) and written to
    ``output``; returns the text. Exits naming the first segment that does not match, and
    ``otherwise``, what to do instead."""
    before = json.loads(json.dumps(built))
    problems = add_from_import(built, doc)
    if problems:
        sys.exit(f"{len(problems)} segments of {source} differ from the import ({otherwise}): "
                 f"{problems[0]}")
    meta = built["metadata"]
    meta["refs"] = refs_note(doc["metadata"]["imported_with"], meta.get("built", "?"))
    meta.update(units)
    check_only_added(before, built, source)
    return write_document(built, output)

