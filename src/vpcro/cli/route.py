"""``vpcro route``, ``vpcro batch`` and ``vpcro vehicles``: routes from the library API."""

from __future__ import annotations

import io

import click
from rich.console import Console
from rich.table import Table

from .._checks import soc_percent
from .._io import atomic_write_text, keep_loaded, refuse_overwriting_inputs
from .._processes import usable_cpus
from ..core.batch import read_queries, read_values_of_time
from ..core.network import Network
from ..core.queries import Query, answer
from ..core.results import Comparison
from ..core.traffic import CLASSES
from ..core.turns import UNITS, distance_text, instruction, network_units
from ..core.vehicles import DEFAULT_SOC, KINDS, VehicleLibrary, load_vehicles
from ..core.vocabulary import (
    ALL,
    DEFAULT_OBJECTIVE,
    OBJECTIVE_CHOICES,
    STRATEGY_LABELS,
    objectives_of,
    provenance,
)
from ..formats.batch_workers import batch_text
from ..formats.cch_index import index_path, prepare
from ..formats.network_files import load_network
from .options import (
    CONTEXT,
    MAX_WORKERS,
    driver_toll_option,
    driver_toll_rate,
    emit,
    max_snap_option,
    period_option,
    prices_from,
    soc_type,
    to_json,
    toll_text,
    vehicles_option,
    with_prices,
)
from .tradeoffs import (
    Tradeoffs,
    pareto_lines,
    pareto_rows,
    tradeoff_options,
    tradeoffs,
    value_of_time_options,
)


@click.command(context_settings=CONTEXT)
@click.argument("network", required=False, type=click.Path())
@click.option("--from", "origin", required=True,
              help="Origin: a node id, or lon,lat (snapped to the nearest node).")
@click.option("--to", "destination", required=True,
              help="Destination: a node id, or lon,lat (snapped to the nearest node).")
@click.option("--vehicle", required=True, help="Vehicle name (see `vpcro vehicles`).")
@click.option("--soc", type=soc_type, default=DEFAULT_SOC,
              help=f"State of charge at the start: a percentage (90%) or a fraction (0.9) "
                   f"[default: {soc_percent(DEFAULT_SOC)}].")
@click.option("--objective", type=click.Choice(OBJECTIVE_CHOICES), default=DEFAULT_OBJECTIVE,
              show_default=True,
              help="Which strategy's route to give: all gives the least-cost route beside the "
                   "shortest-distance and shortest-time ones (as a batch row without an "
                   "objective does).")
@click.option("--format", "fmt", type=click.Choice(["text", "json", "geojson"]), default="text",
              show_default=True)
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None,
              help="Write to this file instead of standard output.")
@click.option("--units", type=click.Choice(UNITS), default=None,
              help="Units of the turn list's distances  [default: the network's metadata.units, "
                   "else imperial].")
@period_option
@max_snap_option
@vehicles_option
@with_prices
@driver_toll_option
@tradeoff_options
def route(network, origin, destination, vehicle, soc, objective, fmt, output, units, period,
          max_snap_m, vehicles_file, electricity_price, gasoline_price, toll_rate,
          value_of_time, max_extra_minutes, show_pareto) -> None:
    """The shortest-distance, shortest-time and least-cost routes from one node to another,
    with the turn list of each (the text shows the least-cost route's, or the one asked for).

    --value-of-time and --max-extra-minutes add a route each to the table; --pareto lists
    every route that no other beats in both money and time."""
    asked = bool(value_of_time) or max_extra_minutes is not None or show_pareto
    if asked and fmt == "geojson":
        raise click.UsageError("--value-of-time, --max-extra-minutes and --pareto are for "
                               "--format text or json")
    refuse_overwriting_inputs(output, (network, vehicles_file))
    library = load_vehicles(vehicles_file)
    net = load_network(network, period=period)
    units = units or network_units(net.metadata)
    rate, rate_source = driver_toll_rate(net, toll_rate)
    prices = prices_from(electricity_price, gasoline_price, rate)
    query = Query(origin, destination, vehicle, soc=soc, objectives=objectives_of(objective),
                  prices=prices)
    found = answer(net, query, vehicles=library, max_snap_m=max_snap_m)
    inputs = (net.source, vehicles_file)
    comparison = found.comparison
    more = tradeoffs(net, found.origin.node, found.destination.node,
                     next(iter(comparison.routes.values())), value_of_time=value_of_time,
                     max_extra_minutes=max_extra_minutes, show_pareto=show_pareto,
                     prices=prices)
    for label, end in (("origin", found.origin), ("destination", found.destination)):
        if end.snapped_m is not None:
            click.echo(f"{label}: snapped to node {end.node} ({end.snapped_m:.0f} m away)",
                       err=True)
    if fmt == "json":
        doc = (comparison.to_dict(units=units) if objective == ALL
               else comparison.routes[objective].to_dict(units=units))
        if more.extra:
            routes = doc.setdefault("routes", {})
            routes.update({key: r.to_dict(units=units) for key, _, r in more.extra})
        if value_of_time:
            doc["value_of_time_usd_per_h"] = value_of_time
        if max_extra_minutes is not None:
            doc["max_extra_minutes"] = max_extra_minutes
        if more.pareto is not None:
            doc["pareto"] = pareto_rows(more.pareto)
            doc["pareto_size"] = more.pareto.size
            doc["pareto_truncated"] = more.pareto.truncated
        doc["prices"] = prices.to_dict()
        doc["toll_rate_source"] = rate_source
        # A route answer carries the attribution, as the service's does; a map all provenance.
        doc.update(provenance(net.metadata, ("attribution",)))
        emit(to_json(doc), output, inputs=inputs)
    elif fmt == "geojson":
        doc = comparison.to_feature_collection(provenance(net.metadata), units=units)
        doc["prices"] = prices.to_dict()
        doc["toll_rate_source"] = rate_source
        emit(to_json(doc), output, inputs=inputs)
    else:
        emit(_route_text(comparison, net, units, rate_source, more), output, inputs=inputs)


def _route_text(comparison: Comparison, net: Network, units: str, rate_source: str = "",
                more: Tradeoffs = Tradeoffs((), None)) -> str:
    first = next(iter(comparison.routes.values()))
    v = first.vehicle
    buf = io.StringIO()
    console = Console(file=buf, width=110, color_system=None, highlight=False)
    soc_text = (f", SOC {soc_percent(first.soc)} ({first.usable_kwh:.2f} kWh usable)"
                if v.uses_battery else "")
    # Tolls are stated, and shown, on a network that has them or at a rate asked for.
    tolls = net.has_tolls or bool(first.prices.toll_rate_usd_per_mi)
    console.print(f"{first.origin} -> {first.destination}: {v.name} ({v.kind}){soc_text}; "
                  f"electricity ${first.prices.electricity_usd_per_kwh:g}/kWh, gasoline "
                  f"${first.prices.gasoline_usd_per_gal:g}/gal"
                  + (f", {toll_text(first.prices.toll_rate_usd_per_mi, rate_source)}"
                     if tolls else ""), soft_wrap=True)
    table = Table(show_edge=False, pad_edge=False)
    for col in ("strategy", "miles", "minutes", "cost $", "kWh", "gal",
                *(("toll $",) if tolls else ()), "low/avg/heavy mi", "least cost saves"):
        table.add_column(col, justify="left" if col == "strategy" else "right")
    savings = comparison.savings()
    # The options' routes follow the strategies', each under its own label.
    rows = [(STRATEGY_LABELS[name], name, r) for name, r in comparison.routes.items()]
    rows += [(label, key, r) for key, label, r in more.extra]
    for label, name, r in rows:
        by = r.distance_by_traffic_mi
        saving = savings.get(name) if name in comparison.routes else None
        table.add_row(label, f"{r.distance_mi:.2f}", f"{60 * r.time_h:.1f}",
                      f"{r.cost_usd:.4f}", f"{r.electricity_kwh:.3f}", f"{r.gasoline_gal:.4f}",
                      *((f"{r.toll_usd:.2f}",) if tolls else ()),
                      "/".join(f"{by[c]:.2f}" for c in CLASSES),
                      "-" if saving is None else
                      f"${saving['saving_usd']:.4f} ({saving['saving_pct']:.1f}%)")
    console.print(table)
    if more.pareto is not None:
        for line in pareto_lines(more.pareto):
            console.print(line, markup=False, soft_wrap=True)
    for label, _, r in rows:
        notes = []
        if r.switch_to_gasoline_mi is not None:
            notes.append(f"switches to gasoline at {r.switch_to_gasoline_mi:.2f} mi")
        if not r.feasible:
            notes.append(f"NOT FEASIBLE: {r.message}")
        path = " ".join(map(str, r.nodes))
        suffix = f" [{'; '.join(notes)}]" if notes else ""
        console.print(f"{label}: {path}{suffix}", markup=False,
                      soft_wrap=True)
    # The route a driver is sent on: the least-cost one, or the one strategy asked for.
    name, shown_route = next(((k, r) for k, r in comparison.routes.items() if k == "cost"),
                             next(iter(comparison.routes.items())))
    console.print(f"{STRATEGY_LABELS[name]}, turn by turn ({units}):", soft_wrap=True)
    turns = shown_route.turns()
    said = [instruction(t) for t in turns]
    # Distances in a column, unless a name is very long ("arrive" has none).
    width = min(max(len(text) for turn, text in zip(turns, said) if turn.maneuver != "arrive")
                if len(turns) > 1 else 0, 72)
    for k, (turn, text) in enumerate(zip(turns, said), 1):
        far = "" if turn.maneuver == "arrive" else distance_text(turn.distance_m, units)
        console.print(f"{k:>3}. {text:<{width}}  {far:>7}".rstrip(), markup=False,
                      soft_wrap=True)
    attribution = net.metadata.get("attribution")
    if attribution:
        console.print(f"Map data: {attribution}", soft_wrap=True, markup=False)
    return buf.getvalue().rstrip("\n")


@click.command(context_settings=CONTEXT)
@click.argument("paths", nargs=-1, required=True, metavar="[NETWORK] QUERIES.csv")
@click.option("--format", "fmt", type=click.Choice(["jsonl", "csv"]), default="jsonl",
              show_default=True)
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None,
              help="Write to this file (whole, or not at all) instead of standard output.")
@click.option("--workers", type=click.IntRange(min=1, max=MAX_WORKERS), default=None,
              show_default="one per CPU",
              help="Processes answering the queries (a batch of a few thousand or less is "
                   "answered in one).")
@period_option
@max_snap_option
@vehicles_option
@with_prices
@driver_toll_option
@value_of_time_options
def batch(paths, fmt, output, workers, period, max_snap_m, vehicles_file, electricity_price,
          gasoline_price, toll_rate, value_of_time, max_extra_minutes) -> None:
    """Route every query of a CSV (columns origin,destination,vehicle[,soc][,objective]).

    Origins and destinations are node ids or "lon,lat" (snapped to the nearest node). A row's
    objective is cost, distance, time or all (the default, as in `vpcro route`: the least-cost
    route's figures, and its savings against the other two; cost alone is about half the
    work). One result
    per query, in input order; a bad query gets an "error" in its result and the batch goes on.
    The network is loaded once; a big batch is answered on its contraction hierarchy.

    --value-of-time (or a row's value_of_time column, which overrides it) and
    --max-extra-minutes add
    each row's least generalized-cost route and cheapest route within the allowance, from one
    Pareto search a row: in JSON under routes.value_of_time and routes.within, in CSV as
    columns value_of_time_* and within_*.
    """
    if len(paths) > 2:
        raise click.UsageError("give at most NETWORK and QUERIES.csv")
    network, queries_path = (None, paths[0]) if len(paths) == 1 else paths
    refuse_overwriting_inputs(output, (network, queries_path, vehicles_file))
    library = load_vehicles(vehicles_file)
    queries = read_queries(queries_path)
    # Every row's value of time is checked before any is answered: a bad one is the file's.
    given = read_values_of_time(queries, queries_path)
    net = load_network(network, period=period)
    rate, rate_source = driver_toll_rate(net, toll_rate)
    prices = prices_from(electricity_price, gasoline_price, rate)
    if net.has_tolls or rate:  # the rows' toll_usd are priced at this rate: say which
        click.echo(f"{net.label}: {toll_text(rate, rate_source)}", err=True)
    refuse_overwriting_inputs(output, (net.source,))  # the default network, if it was that
    if net.source and index_path(net).exists():
        prepare(net)  # its saved order: the hierarchy is then ready in a fraction of a second
    keep_loaded()  # the network lives to the end: no collection (in a worker too) scans it
    chunks = batch_text(net, queries, fmt, workers=workers or usable_cpus(), vehicles=library,
                        prices=prices, max_snap_m=max_snap_m, value_of_time=value_of_time,
                        max_extra_minutes=max_extra_minutes, values_of_time_given=given)
    if output:
        atomic_write_text(output, chunks)
    else:
        for chunk in chunks:
            click.echo(chunk, nl=False)


@click.command(context_settings=CONTEXT)
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text",
              show_default=True)
@vehicles_option
def vehicles(fmt, vehicles_file) -> None:
    """The vehicle library: powertrains and conversion factors per traffic class."""
    library = load_vehicles(vehicles_file)
    if fmt == "json":
        click.echo(to_json([v.to_dict() for v in library.values()]))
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
                      soc_percent(v.target_soc) if v.uses_battery else "-",
                      "/".join(f"{x:g}" for x in v.mi_per_gal) if v.mi_per_gal is not None else "-",
                      "/".join(f"{x:g}" for x in v.mi_per_kwh) if v.mi_per_kwh is not None else "-")
    console.print(table)
    console.print("Traffic classes are drive cycles: low = HWFET, average = UDDS, heavy = NYCC. "
                  f"Kinds: {', '.join(KINDS)}.", soft_wrap=True)
    return buf.getvalue().rstrip("\n")
