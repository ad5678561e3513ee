"""``vpcro network`` and ``vpcro traffic``: network files, their import and their traffic."""

from __future__ import annotations

import json
from typing import Any

import click

from .._checks import ROAD_SPEED_KPH
from .._errors import VpcroError
from .._io import refuse_overwriting_inputs
from ..core.network import KM_PER_MILE, ROAD_COUNTED
from ..core.traffic import CLASSES
from ..formats.binary import check_binary_network, is_binary_network
from ..formats.geojson import (
    network_from_geojson,
    period_label,
    traffic_periods,
)
from ..formats.network_files import (
    is_binary_output,
    load_network,
    load_network_document,
    write_network,
)
from ..formats.osm import ROADS, UNITS, import_osm, parse_bbox, parse_highways
from ..formats.osm_stream import import_osm_binary
from ..formats.traffic_data import (
    DEFAULT_THRESHOLDS,
    apply_traffic,
    parse_period,
    read_sumo_edgedata,
    read_traffic_csv,
)
from .options import CONTEXT, HelpGroup, InRange, period_option, to_json


@click.group(cls=HelpGroup, context_settings=CONTEXT)
def network() -> None:
    """Road network files."""


@network.command("info", context_settings=CONTEXT)
@click.argument("network_path", metavar="[NETWORK]", required=False, type=click.Path())
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text",
              show_default=True, help="Lines for a person, or the same facts as JSON.")
@period_option
def network_info(network_path, fmt, period) -> None:
    """Size, extent, traffic (in each named traffic period) and provenance of a network."""
    net = load_network(network_path, period=period)
    info = {"file": net.source, **net.summary(), "metadata": dict(net.metadata)}
    if fmt == "json":
        click.echo(to_json(info))
        return
    lines = [f"file: {net.source}",
             f"nodes: {info['nodes']}, segments: {info['segments']} (one a direction)",
             f"road: {info['road_km']:.2f} km ({info['road_km'] / KM_PER_MILE:.2f} mi), "
             f"{ROAD_COUNTED}; segments: {info['segments_km']:.2f} km "
             f"({info['road_mi']:.2f} mi), each direction counted",
             "bbox (W,S,E,N): " + (", ".join(f"{x:.5f}" for x in info["bbox"])
                                   if info["bbox"] else "-"),
             "traffic by distance: " + ", ".join(
                 f"{k} {100 * s:.1f}%" for k, s in info["traffic_share_by_distance"].items())]
    if net.has_tolls:
        rate = net.toll_rate
        lines.append(f"tolls: {info['tolled_segments']} segments, {info['tolled_mi']:.2f} mi"
                     + (f"; the network's own rate ${rate[0]:g}/mi" if rate else ""))
    periods = traffic_periods(net.metadata, source=net.source)
    if periods:
        chosen = net.metadata["period"]["name"]
        lines.append("traffic periods (the first is the default; * the one shown):")
        lines.extend(f"  {'*' if p['name'] == chosen else '-'} {period_label(p)}"
                     for p in periods)
    lines.append("provenance:")
    for key, value in net.metadata.items():
        if key not in ("traffic_periods", "period"):  # listed above
            lines.extend(_metadata_lines(key, value, "  "))
    click.echo("\n".join(lines))


@network.command("import-osm", context_settings=CONTEXT)
@click.argument("osm_file", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(),
              help="The network to write: GeoJSON, or the binary format for a NAME.vpcro "
                   "folder (or --format binary).")
@click.option("--format", "fmt", type=click.Choice(["geojson", "binary"]), default=None,
              help="The output's format  [default: by its suffix: binary for .vpcro].")
@click.option("--bbox", default=None, metavar="W,S,E,N",
              help="Keep only roads inside this box (degrees); ways are cut at its edge.")
@click.option("--all-components", is_flag=True,
              help="Keep every component, not only the largest strongly connected one.")
@click.option("--roads", type=click.Choice(list(ROADS)), default=None,
              help="main: motorway, trunk, primary and their links; all: every drivable class "
                   "[default: all].")
@click.option("--highway", "highway_list", default=None, metavar="LIST",
              help="Keep only these highway classes (comma-separated, each a drivable class), "
                   "instead of --roads.")
@click.option("--units", type=click.Choice(list(UNITS)), default=None,
              help="The network's units for turn lists (metadata.units) [default: from the "
                   "extract's speed limits, mph or km/h; none if it has none].")
def network_import_osm(osm_file, output, fmt, bbox, all_components, roads, highway_list,
                       units) -> None:
    """Import drivable roads from an OpenStreetMap extract (.osm.pbf or .osm).

    Keeps drivable highway classes (or those --roads or --highway choose), directions from
    oneway tags, one segment per chain of degree-two nodes, and the largest strongly connected
    component; prints what was kept. Map data: (c) OpenStreetMap contributors, ODbL.
    """
    highways = parse_highways(highway_list) if highway_list is not None else None
    if highways is not None and roads is not None:
        raise VpcroError("give --roads or --highway, not both")
    refuse_overwriting_inputs(output, (osm_file,))
    options = {"bbox": parse_bbox(bbox) if bbox else None, "all_components": all_components,
               "roads": roads, "highways": highways, "units": units}
    if is_binary_output(output, fmt):  # streamed into arrays: a region fits in memory
        meta, report = import_osm_binary(osm_file, output, **options)
    else:
        doc, report = import_osm(osm_file, **options)
        write_network(doc, output, fmt=fmt)
        meta = doc["metadata"]
    said = ([f"units: {meta['units']} ({meta['units_source']})"] if "units" in meta
            else ["units: none recorded (no usable maxspeed; turn lists default to imperial)"])
    click.echo("\n".join([*report.lines(), *said, f"wrote {output}",
                          f"Map data: {meta['attribution']}, {meta['licence']}"]))


@network.command("convert", context_settings=CONTEXT)
@click.argument("input_path", metavar="IN", type=click.Path())
@click.argument("output", metavar="OUT", type=click.Path())
@click.option("--format", "fmt", type=click.Choice(["geojson", "binary"]), default=None,
              help="OUT's format  [default: by its suffix: binary for .vpcro, else GeoJSON].")
def network_convert(input_path, output, fmt) -> None:
    """Convert a network between GeoJSON and the binary format (a NAME.vpcro folder of arrays,
    mapped at load), either way, without loss."""
    refuse_overwriting_inputs(output, (input_path,))
    if is_binary_network(input_path):
        check_binary_network(input_path)  # every array's hash: what is converted is whole
    doc, net = load_network_document(input_path)
    refuse_overwriting_inputs(output, (net.source,))  # a shipped network, if named
    write_network(doc, output, fmt=fmt, net=net)
    kind = "binary" if is_binary_output(output, fmt) else "GeoJSON"
    click.echo(f"wrote {output} ({kind}: {net.n_nodes} nodes, {net.n_segments} segments)")


@network.command("check", context_settings=CONTEXT)
@click.argument("network_path", metavar="[NETWORK]", required=False, type=click.Path())
def network_check(network_path) -> None:
    """Check a network whole: a binary network's every array against its recorded sha256
    (a load checks headers, sizes and indices, not hashes); a GeoJSON network by loading it."""
    if network_path is not None and is_binary_network(network_path):
        count = check_binary_network(network_path)
        click.echo(f"{network_path}: ok ({count} arrays, every sha256 as recorded)")
        return
    net = load_network(network_path)
    click.echo(f"{net.source}: ok ({net.n_nodes} nodes, {net.n_segments} segments)")


@network.command("index", context_settings=CONTEXT)
@click.argument("network_path", metavar="[NETWORK]", required=False, type=click.Path())
@click.option("-o", "--output", default=None, type=click.Path(dir_okay=False),
              help="The index file to write  [default: NAME.cch.npz beside the network].")
def network_index(network_path, output) -> None:
    """Order a network's nodes for point queries and save the order beside it.

    Point queries run on a contraction hierarchy once many are asked (a batch, the service).
    Its slow part, ordering the nodes, is saved here; `vpcro serve` and `vpcro batch` then load
    it, checked against the network by a checksum, instead of ordering again.
    """
    import time

    from ..core.cch import Hierarchy
    from ..formats.cch_index import index_path, save_index

    net = load_network(network_path)
    path = output if output is not None else index_path(net)
    refuse_overwriting_inputs(path, (net.source,))
    start = time.perf_counter()
    hierarchy = Hierarchy.build(net)
    seconds = time.perf_counter() - start
    written = save_index(net, hierarchy.order, path)
    click.echo(f"ordered {net.n_nodes} nodes and {net.n_segments} segments in {seconds:.1f} s; "
               f"wrote {written}")


@click.group(cls=HelpGroup, context_settings=CONTEXT)
def traffic() -> None:
    """Traffic data on networks."""


@traffic.command("apply", context_settings=CONTEXT)
@click.argument("network_path", metavar="NETWORK", type=click.Path())
@click.argument("data", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(),
              help="The network to write, with traffic applied: GeoJSON, or the binary format "
                   "for a NAME.vpcro folder.")
@click.option("--sumo-net", type=click.Path(dir_okay=False), default=None,
              help="DATA is SUMO edge data simulated on this SUMO network (.net.xml).")
@click.option("--period", default=None, metavar="HH:MM-HH:MM",
              help="Use the time bins inside this period (needed when DATA has several).")
@click.option("--as-period", default=None, metavar="NAME",
              help="Store the classes as the network's traffic period NAME (with --period's "
                   "times), added or replacing the one of that name, instead of as its traffic.")
@click.option("--period-description", default=None, metavar="TEXT",
              help="The description of --as-period's period.")
@click.option("--thresholds", default=",".join(map(str, DEFAULT_THRESHOLDS)), show_default=True,
              metavar="LOW,AVERAGE",
              help="Speed / free-flow ratios at or above which traffic is low, else average; "
                   "below the second, heavy.")
@click.option("--default-class", type=click.Choice(list(CLASSES)), default=None,
              help="Class for segments without data [default: keep their class].")
@click.option("--free-flow-kph", type=InRange(ROAD_SPEED_KPH), default=None,
              help="Free-flow speed for segments that have no free_flow_kph property.")
def traffic_apply(network_path, data, output, sumo_net, period, as_period, period_description,
                  thresholds, default_class, free_flow_kph) -> None:
    """Set each segment's traffic class from observed speeds or classes.

    DATA is a CSV keyed by from,to or osm_way_id with traffic or speed_kph (optional begin,end
    time bins), or SUMO edge data with --sumo-net.
    """
    try:
        ratios = tuple(float(x) for x in thresholds.split(","))
    except ValueError:
        ratios = ()
    if len(ratios) != 2:
        raise VpcroError(f"--thresholds must be two ratios LOW,AVERAGE, got {thresholds!r}")
    if period_description is not None and as_period is None:
        raise VpcroError("--period-description goes with --as-period")
    refuse_overwriting_inputs(output, (network_path, data, sumo_net))
    doc, net = load_network_document(network_path)
    refuse_overwriting_inputs(output, (net.source,))  # a shipped network, if named
    obs = (read_sumo_edgedata(data, sumo_net, net) if sumo_net else read_traffic_csv(data, net))
    out, report = apply_traffic(doc, net, obs, period=parse_period(period) if period else None,
                                thresholds=ratios, default_class=default_class,
                                free_flow_kph=free_flow_kph, as_period=as_period,
                                period_description=period_description)
    written = network_from_geojson(out, source=str(output))  # what is written must load
    write_network(out, output, net=written)
    click.echo("\n".join([*report.lines(), f"wrote {output}"]))


def _metadata_lines(key: str, value: Any, indent: str = "") -> list[str]:
    """Provenance as readable lines: nested objects indented, lists one item a line."""
    if isinstance(value, dict):
        out = [f"{indent}{key}:"]
        for k, v in value.items():
            out.extend(_metadata_lines(k, v, indent + "  "))
        return out
    if isinstance(value, list) and value and all(isinstance(v, str) for v in value):
        return [f"{indent}{key}:", *(f"{indent}  - {v}" for v in value)]
    if value is None:
        text = "none"  # e.g. an import's bbox filter that was not given, not the network's extent
    else:
        text = value if isinstance(value, str) else json.dumps(value, ensure_ascii=False)
    return [f"{indent}{key}: {text}"]
