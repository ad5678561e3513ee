"""Writing small OpenStreetMap XML files for tests."""

from __future__ import annotations

from pathlib import Path


def write_osm_xml(path: Path, nodes: dict, ways: list, relations: list = ()) -> Path:
    """An .osm file with ``nodes`` ({id: (lon, lat)}), ``ways`` ([(id, [refs], {tags})]) and
    ``relations`` ([(id, [(type, ref, role)], {tags})])."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', '<osm version="0.6" generator="test">']
    for i, (lon, lat) in nodes.items():
        lines.append(f'  <node id="{i}" version="1" lat="{lat:.7f}" lon="{lon:.7f}"/>')
    for way_id, refs, tags in ways:
        lines.append(f'  <way id="{way_id}" version="1">')
        lines += [f'    <nd ref="{r}"/>' for r in refs]
        lines += [f'    <tag k="{k}" v="{v}"/>' for k, v in tags.items()]
        lines.append("  </way>")
    for rel_id, members, tags in relations:
        lines.append(f'  <relation id="{rel_id}" version="1">')
        lines += [f'    <member type="{t}" ref="{r}" role="{role}"/>' for t, r, role in members]
        lines += [f'    <tag k="{k}" v="{v}"/>' for k, v in tags.items()]
        lines.append("  </relation>")
    lines.append("</osm>")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
