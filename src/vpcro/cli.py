"""The ``vpcro`` command: a thin shell over the library API."""

from __future__ import annotations

import csv
import io
import json
import sys
from typing import Any, Iterable, Iterator

import click
from rich.console import Console
from rich.table import Table

from ._cli_common import CONTEXT, vehicles_option
from ._errors import NoRouteError, VpcroError
from ._io import atomic_write_text
from .batch import QUERY_COLUMNS, RESULT_KEYS, read_queries, run_batch
from .cli_obd import obd
from .cli_serve import serve
from .costs import OBJECTIVES
from .network import (
    Network,
    load_network,
    load_network_document,
    network_from_geojson,
    write_network_document,
)
from .routes import STRATEGY_NAMES, Comparison, compare
from .study import DEFAULT_SOC_VEHICLES, DEFAULT_SOCS, DEFAULT_VEHICLES
from .traffic import CLASSES
from .vehicles import KINDS, Prices, VehicleLibrary, load_vehicles


def _network(path: str | None) -> Network:
    return load_network(path)


def _prices(electricity: float | None, gasoline: float | None) -> Prices:
    base = Prices()
    return Prices(base.electricity_usd_per_kwh if electricity is None else electricity,
                  base.gasoline_usd_per_gal if gasoline is None else gasoline)


def _json(value: Any) -> str:
    return json.dumps(value, indent=2, ensure_ascii=False, allow_nan=False)


def _emit(text: str, out: str | None) -> None:
    if out:
        atomic_write_text(out, [text if text.endswith("\n") else text + "\n"])
    else:
        click.echo(text)


price_options = [
    click.option("--electricity-price", type=float, default=None,
                 help=f"Electricity price in $/kWh [default: {Prices().electricity_usd_per_kwh}]."),
    click.option("--gasoline-price", type=float, default=None,
                 help=f"Gasoline price in $/US gal [default: {Prices().gasoline_usd_per_gal}]."),
]


def _with_prices(f):
    for option in reversed(price_options):
        f = option(f)
    return f


@click.group(context_settings=CONTEXT)
@click.version_option(package_name="vpcro")
def cli() -> None:
    """vpcro: least-cost routes for a vehicle's powertrain, traffic and state of charge,
    next to the shortest and fastest routes, all priced with the same cost model.

    NETWORK is a GeoJSON network file; where it is left out, the shipped default network is used.
    """


@cli.command(context_settings=CONTEXT)
@click.argument("network", required=False, type=click.Path(dir_okay=False))
@click.option("--from", "origin", required=True,
              help="Origin: a node id, or lon,lat (snapped to the nearest node).")
@click.option("--to", "destination", required=True,
              help="Destination: a node id, or lon,lat (snapped to the nearest node).")
@click.option("--vehicle", required=True, help="Vehicle name (see `vpcro vehicles`).")
@click.option("--soc", type=float, default=0.9, show_default=True,
              help="State of charge at the start, a fraction in [0, 1].")
@click.option("--objective", type=click.Choice([*OBJECTIVES, "all"]), default="all",
              show_default=True, help="Which strategy's route to give; all compares the three.")
@click.option("--format", "fmt", type=click.Choice(["text", "json", "geojson"]), default="text",
              show_default=True)
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None,
              help="Write to this file instead of standard output.")
@vehicles_option
@_with_prices
def route(network, origin, destination, vehicle, soc, objective, fmt, output, vehicles_file,
          electricity_price, gasoline_price) -> None:
    """The shortest-distance, shortest-time and least-cost routes from one node to another."""
    library = load_vehicles(vehicles_file)
    prices = _prices(electricity_price, gasoline_price)
    net = _network(network)
    vehicle = library[vehicle]
    (origin, snap_o), (destination, snap_d) = net.resolve_node(origin), net.resolve_node(destination)
    objectives = OBJECTIVES if objective == "all" else (objective,)
    comparison = compare(net, origin, destination, vehicle, soc, objectives=objectives,
                         prices=prices)
    for label, node, metres in (("origin", origin, snap_o), ("destination", destination, snap_d)):
        if metres is not None:
            click.echo(f"{label}: snapped to node {node} ({metres:.0f} m away)", err=True)
    if fmt == "json":
        doc = (comparison.to_dict() if objective == "all"
               else comparison.routes[objective].to_dict())
        doc.update(_provenance(net, ("attribution",)))
        _emit(_json(doc), output)
    elif fmt == "geojson":
        _emit(_json(comparison.to_feature_collection(
            _provenance(net, ("name", "attribution", "licence", "source", "traffic")))), output)
    else:
        _emit(_route_text(comparison, net), output)


def _provenance(net: Network, keys: tuple[str, ...]) -> dict[str, Any]:
    """The network's provenance fields among ``keys`` (map outputs carry the attribution)."""
    return {k: net.metadata[k] for k in keys if k in net.metadata}


def _route_text(comparison: Comparison, net: Network) -> str:
    first = next(iter(comparison.routes.values()))
    v = first.vehicle
    buf = io.StringIO()
    console = Console(file=buf, width=110, color_system=None, highlight=False)
    soc_text = f", SOC {first.soc:g} ({first.usable_kwh:.2f} kWh usable)" if v.uses_battery else ""
    console.print(f"{first.origin} -> {first.destination}: {v.name} ({v.kind}){soc_text}; "
                  f"electricity ${first.prices.electricity_usd_per_kwh:g}/kWh, gasoline "
                  f"${first.prices.gasoline_usd_per_gal:g}/gal")
    table = Table(show_edge=False, pad_edge=False)
    for col in ("strategy", "miles", "minutes", "cost $", "kWh", "gal",
                "low/avg/heavy mi", "least cost saves"):
        table.add_column(col, justify="left" if col == "strategy" else "right")
    savings = comparison.savings()
    for name, r in comparison.routes.items():
        by = r.distance_by_traffic_mi
        saving = savings.get(name)
        table.add_row(STRATEGY_NAMES[name], f"{r.distance_mi:.2f}", f"{60 * r.time_h:.1f}",
                      f"{r.cost_usd:.4f}", f"{r.electricity_kwh:.3f}", f"{r.gasoline_gal:.4f}",
                      "/".join(f"{by[c]:.2f}" for c in CLASSES),
                      "-" if saving is None else
                      f"${saving['saving_usd']:.4f} ({saving['saving_pct']:.1f}%)")
    console.print(table)
    for name, r in comparison.routes.items():
        notes = []
        if r.switch_to_gasoline_mi is not None:
            notes.append(f"switches to gasoline at {r.switch_to_gasoline_mi:.2f} mi")
        if not r.feasible:
            notes.append(f"NOT FEASIBLE: {r.message}")
        path = " ".join(map(str, r.nodes))
        suffix = f" [{'; '.join(notes)}]" if notes else ""
        console.print(f"{STRATEGY_NAMES[name]}: {path}{suffix}", markup=False,
                      soft_wrap=True)
    attribution = net.metadata.get("attribution")
    if attribution:
        console.print(f"Map data: {attribution}", soft_wrap=True, markup=False)
    return buf.getvalue().rstrip("\n")


@cli.command(context_settings=CONTEXT)
@click.argument("paths", nargs=-1, required=True, metavar="[NETWORK] QUERIES.csv")
@click.option("--format", "fmt", type=click.Choice(["jsonl", "csv"]), default="jsonl",
              show_default=True)
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None,
              help="Write to this file (whole, or not at all) instead of standard output.")
@vehicles_option
@_with_prices
def batch(paths, fmt, output, vehicles_file, electricity_price, gasoline_price) -> None:
    """Route every query of a CSV (columns origin,destination,vehicle[,soc][,objective]).

    One result per query, in input order; a bad query gets an "error" in its result and the
    batch goes on. The network is loaded once and trees are shared between queries.
    """
    if len(paths) > 2:
        raise click.UsageError("give at most NETWORK and QUERIES.csv")
    network, queries_path = (None, paths[0]) if len(paths) == 1 else paths
    library = load_vehicles(vehicles_file)
    prices = _prices(electricity_price, gasoline_price)
    queries = read_queries(queries_path)
    net = _network(network)
    results = run_batch(net, queries, vehicles=library, prices=prices)
    chunks = _jsonl(results) if fmt == "jsonl" else _csv(results)
    if output:
        atomic_write_text(output, chunks)
    else:
        for chunk in chunks:
            click.echo(chunk, nl=False)


def _jsonl(results: Iterable[dict[str, Any]]) -> Iterator[str]:
    for r in results:
        yield json.dumps(r, ensure_ascii=False, allow_nan=False) + "\n"


_CSV_EXTRA = ("saving_vs_distance_pct", "saving_vs_time_pct", "error")


def _csv(results: Iterable[dict[str, Any]]) -> Iterator[str]:
    columns = [*QUERY_COLUMNS, *RESULT_KEYS, *_CSV_EXTRA]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for r in results:
        row = dict(r)
        if "nodes" in row:
            row["nodes"] = " ".join(map(str, row["nodes"]))
        for other, saving in row.pop("savings", {}).items():
            row[f"saving_vs_{other}_pct"] = saving["saving_pct"]
        writer.writerow(row)
        yield buf.getvalue()
        buf.seek(0)
        buf.truncate()
    if buf.getvalue():
        yield buf.getvalue()


@cli.command(context_settings=CONTEXT)
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text",
              show_default=True)
@vehicles_option
def vehicles(fmt, vehicles_file) -> None:
    """The vehicle library: powertrains and conversion factors per traffic class."""
    library = load_vehicles(vehicles_file)
    if fmt == "json":
        click.echo(_json([v.to_dict() for v in library.values()]))
        return
    click.echo(_vehicles_text(library))


def _vehicles_text(library: VehicleLibrary) -> str:
    buf = io.StringIO()
    console = Console(file=buf, width=120, color_system=None, highlight=False)
    table = Table(show_edge=False, pad_edge=False)
    for col in ("name", "kind", "battery kWh", "target SOC", "mi/gal low/avg/heavy",
                "mi/kWh low/avg/heavy"):
        table.add_column(col)
    for v in library.values():
        table.add_row(v.name, v.kind, f"{v.battery_kwh:g}" if v.battery_kwh else "-",
                      f"{v.target_soc:g}" if v.uses_battery else "-",
                      "/".join(f"{x:g}" for x in v.mi_per_gal) if v.mi_per_gal is not None else "-",
                      "/".join(f"{x:g}" for x in v.mi_per_kwh) if v.mi_per_kwh is not None else "-")
    console.print(table)
    console.print("Traffic classes are drive cycles: low = HWFET, average = UDDS, heavy = NYCC. "
                  f"Kinds: {', '.join(KINDS)}.", soft_wrap=True)
    return buf.getvalue().rstrip("\n")


@cli.group(context_settings=CONTEXT)
def network() -> None:
    """Road network files."""


@network.command("info", context_settings=CONTEXT)
@click.argument("network_path", metavar="[NETWORK]", required=False,
                type=click.Path(dir_okay=False))
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text",
              show_default=True)
def network_info(network_path, fmt) -> None:
    """Size, extent, traffic and provenance of a network."""
    net = _network(network_path)
    info = {"file": net.source, **net.summary(), "metadata": dict(net.metadata)}
    if fmt == "json":
        click.echo(_json(info))
        return
    lines = [f"file: {net.source}",
             f"nodes: {info['nodes']}, segments: {info['segments']}, "
             f"road: {info['road_mi']:.2f} mi ({info['road_mi'] * 1.609344:.2f} km)",
             "bbox (W,S,E,N): " + (", ".join(f"{x:.5f}" for x in info["bbox"])
                                   if info["bbox"] else "-"),
             "traffic by distance: " + ", ".join(
                 f"{k} {100 * s:.1f}%" for k, s in info["traffic_share_by_distance"].items())]
    for key, value in net.metadata.items():
        lines.extend(_metadata_lines(key, value))
    click.echo("\n".join(lines))


@network.command("import-osm", context_settings=CONTEXT)
@click.argument("osm_file", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="The network GeoJSON to write.")
@click.option("--bbox", default=None, metavar="W,S,E,N",
              help="Keep only roads inside this box (degrees); ways are cut at its edge.")
@click.option("--all-components", is_flag=True,
              help="Keep every component, not only the largest strongly connected one.")
def network_import_osm(osm_file, output, bbox, all_components) -> None:
    """Import drivable roads from an OpenStreetMap extract (.osm.pbf or .osm).

    Keeps drivable highway classes, directions from oneway tags, one segment per chain of
    degree-two nodes, and the largest strongly connected component; prints what was kept.
    Map data: (c) OpenStreetMap contributors, ODbL.
    """
    from .osm import import_osm, parse_bbox  # needs the osm extra (pyosmium)

    doc, report = import_osm(osm_file, bbox=parse_bbox(bbox) if bbox else None,
                             all_components=all_components)
    write_network_document(doc, output)
    click.echo("\n".join([*report.lines(), f"wrote {output}",
                          f"Map data: {doc['metadata']['attribution']}, {doc['metadata']['licence']}"]))


@cli.group(context_settings=CONTEXT)
def traffic() -> None:
    """Traffic data on networks."""


@traffic.command("apply", context_settings=CONTEXT)
@click.argument("network_path", metavar="NETWORK", type=click.Path(dir_okay=False))
@click.argument("data", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="The network GeoJSON to write, with traffic applied.")
@click.option("--sumo-net", type=click.Path(dir_okay=False), default=None,
              help="DATA is SUMO edge data simulated on this SUMO network (.net.xml).")
@click.option("--period", default=None, metavar="HH:MM-HH:MM",
              help="Use the time bins inside this period (needed when DATA has several).")
@click.option("--thresholds", default="0.75,0.5", show_default=True, metavar="LOW,AVERAGE",
              help="Speed / free-flow ratios at or above which traffic is low, else average; "
                   "below the second, heavy.")
@click.option("--default-class", type=click.Choice(list(CLASSES)), default=None,
              help="Class for segments without data [default: keep their class].")
@click.option("--free-flow-kph", type=float, default=None,
              help="Free-flow speed for segments that have no free_flow_kph property.")
def traffic_apply(network_path, data, output, sumo_net, period, thresholds, default_class,
                  free_flow_kph) -> None:
    """Set each segment's traffic class from observed speeds or classes.

    DATA is a CSV keyed by from,to or osm_way_id with traffic or speed_kph (optional begin,end
    time bins), or SUMO edge data with --sumo-net.
    """
    from .traffic_data import (
        apply_traffic,
        parse_period,
        read_sumo_edgedata,
        read_traffic_csv,
    )

    try:
        ratios = tuple(float(x) for x in thresholds.split(","))
    except ValueError:
        ratios = ()
    if len(ratios) != 2:
        raise VpcroError(f"--thresholds must be two ratios LOW,AVERAGE, got {thresholds!r}")
    doc, net = load_network_document(network_path)
    obs = (read_sumo_edgedata(data, sumo_net, net) if sumo_net else read_traffic_csv(data, net))
    out, report = apply_traffic(doc, net, obs, period=parse_period(period) if period else None,
                                thresholds=ratios, default_class=default_class,
                                free_flow_kph=free_flow_kph)
    network_from_geojson(out, source=str(output))  # what is written must load
    write_network_document(out, output)
    click.echo("\n".join([*report.lines(), f"wrote {output}"]))


@cli.command(context_settings=CONTEXT)
@click.argument("network", required=False, type=click.Path(dir_okay=False))
@click.option("--vehicles", "vehicle_names", default=",".join(DEFAULT_VEHICLES),
              show_default=True, help="Comma-separated vehicle names.")
@click.option("--socs", default=",".join(f"{s:g}" for s in DEFAULT_SOCS), show_default=True,
              help="States of charge for the SOC vehicles; the highest is every vehicle's.")
@click.option("--soc-vehicles", default=",".join(DEFAULT_SOC_VEHICLES), show_default=True,
              help="Vehicles studied at every SOC (comma-separated; empty for none).")
@click.option("--out", "out_dir", default="vpcro-study", show_default=True,
              type=click.Path(file_okay=False), help="Folder for the outputs (replaced whole).")
@click.option("--origins", type=int, default=None,
              help="Study a seeded sample of this many origins instead of every node.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the origin sample.")
@click.option("--vehicle-file", type=click.Path(dir_okay=False), default=None,
              help="TOML file of vehicles to add to (or replace in) the shipped library.")
@click.option("--no-figures", is_flag=True, help="Skip the figures and the report.")
@_with_prices
def study(network, vehicle_names, socs, soc_vehicles, out_dir, origins, seed, vehicle_file,
          no_figures, electricity_price, gasoline_price) -> None:
    """The VPCRO study: every origin-destination pair, vehicle and strategy of a network.

    Writes pairs.parquet (pairs.csv without pyarrow), summary.json, figures, report.html and
    report.md to --out, all at once at the end.
    """
    from rich.progress import Progress

    from .study import make_cases, pick_origins, run_study, write_study

    library = load_vehicles(vehicle_file)
    vehicles = [library[name.strip()] for name in vehicle_names.split(",") if name.strip()]
    if not vehicles:
        raise VpcroError("--vehicles needs at least one vehicle")
    try:
        soc_values = [float(x) for x in socs.split(",") if x.strip()]
    except ValueError:
        raise VpcroError(f"--socs must be comma-separated fractions, got {socs!r}") from None
    cases = make_cases(vehicles, soc_values,
                       [library[x.strip()].name for x in soc_vehicles.split(",") if x.strip()])
    prices = _prices(electricity_price, gasoline_price)
    net = _network(network)
    chosen = pick_origins(net, origins, seed)
    console = Console(stderr=True)
    with Progress(console=console, transient=True) as bar:
        task = bar.add_task("routing", total=len(cases) + 1)

        def step(label: str) -> None:
            bar.update(task, advance=1, description=f"routing {label}")

        result = run_study(net, cases, prices=prices, origins=chosen, seed=seed, progress=step)
        bar.update(task, description="writing the report")
        written = write_study(result, out_dir, figures=not no_figures)
        bar.update(task, advance=1)
    click.echo(_study_text(result, written))


def _study_text(result, written) -> str:
    s = result.summary
    lines = [f"{s['network']['name']}: {s['origins']} origins, {s['pairs']} pairs per case, "
             f"{len(result.cases)} cases"]
    for name, entry in s["vehicles"].items():
        for m in entry["soc"].values():
            d, t = m["vs_shortest_distance"], m["vs_shortest_time"]
            lines.append(f"  {m['label']:<14} changed vs shortest distance {d['changed_pct']:5.1f}% "
                         f"(avg {d['avg_saving_pct']:.1f}%, max {d['max_saving_pct']:.1f}%); "
                         f"vs shortest time {t['changed_pct']:5.1f}% "
                         f"(avg {t['avg_saving_pct']:.1f}%, max {t['max_saving_pct']:.1f}%)")
    for name, soc in s["soc_study"].items():
        lines.append(f"  {name} routes changed from SOC {soc['reference_soc']:g}: " + ", ".join(
            f"{k}: {v:.1f}%" for k, v in soc["changed_pct"].items()))
    folder = next(iter(written.values())).parent
    lines.append(f"wrote {', '.join(sorted(p.name for p in written.values()))} to {folder}")
    return "\n".join(lines)


def _metadata_lines(key: str, value: Any, indent: str = "") -> list[str]:
    """Provenance as readable lines: nested objects indented, lists one item a line."""
    if isinstance(value, dict):
        out = [f"{indent}{key}:"]
        for k, v in value.items():
            out.extend(_metadata_lines(k, v, indent + "  "))
        return out
    if isinstance(value, list) and value and all(isinstance(v, str) for v in value):
        return [f"{indent}{key}:", *(f"{indent}  - {v}" for v in value)]
    text = value if isinstance(value, str) else json.dumps(value, ensure_ascii=False)
    return [f"{indent}{key}: {text}"]


cli.add_command(obd)
cli.add_command(serve)


def main(argv: list[str] | None = None) -> None:
    """Entry point: run the CLI; every error is one line on stderr and a non-zero exit."""
    try:
        cli.main(args=argv, prog_name="vpcro", standalone_mode=False)
    except NoRouteError as exc:
        click.echo(f"vpcro: {exc}", err=True)
        sys.exit(1)
    except VpcroError as exc:
        click.echo(f"vpcro: error: {exc}", err=True)
        sys.exit(2)
    except click.exceptions.NoArgsIsHelpError as exc:
        click.echo(exc.ctx.get_help() if exc.ctx else str(exc))
        sys.exit(0)
    except click.ClickException as exc:
        hint = f" (see '{exc.ctx.command_path} --help')" if getattr(exc, "ctx", None) else ""
        click.echo(f"vpcro: error: {exc.format_message()}{hint}", err=True)
        sys.exit(exc.exit_code)
    except click.exceptions.Abort:
        click.echo("vpcro: aborted", err=True)
        sys.exit(130)
    except BrokenPipeError:
        sys.exit(0)


if __name__ == "__main__":
    main()
