"""``vpcro study``: every pair of a network for every vehicle and strategy, and its report."""

from __future__ import annotations

import os
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Iterator, Mapping, Sequence

import click
import numpy as np
from rich.console import Console

from .._errors import VpcroError
from .._io import check_output_folder, work_folder
from ..core.vehicles import Vehicle, VehicleLibrary, load_vehicle_file, load_vehicles
from ..formats.geojson import load_network_document, network_from_geojson
from ..study.cases import (
    DEFAULT_SOC_VEHICLES,
    DEFAULT_SOCS,
    DEFAULT_VEHICLES,
    default_soc_vehicles,
)
from ..study.summary import soc_key
from .options import (
    CONTEXT,
    MAX_WORKERS,
    period_option,
    prices_from,
    toll_option,
    with_prices,
)

#: The compared periods' origins by default: this share of the nodes, at least COMPARE_MIN.
COMPARE_SHARE = 0.05
COMPARE_MIN = 100

if TYPE_CHECKING:
    from ..study.results import StudyResult


@click.command(context_settings=CONTEXT)
@click.argument("network", required=False, type=click.Path(dir_okay=False))
@click.option("--vehicles", "vehicle_names", default=",".join(DEFAULT_VEHICLES),
              show_default=True, metavar="NAMES|FILE",
              help="Comma-separated vehicle names, or a vehicle file (TOML) to study all of its "
                   "vehicles.")
@click.option("--socs", default=",".join(f"{s:g}" for s in DEFAULT_SOCS), show_default=True,
              help="States of charge for the SOC vehicles; the highest is every vehicle's.")
@click.option("--soc-vehicles", default=None,
              show_default=f"{','.join(DEFAULT_SOC_VEHICLES)}, else the studied plug-in hybrid "
                           f"with the smallest battery",
              help="Vehicles studied at every SOC (comma-separated; empty for none).")
@click.option("--out", "out_dir", default="vpcro-study", show_default=True,
              type=click.Path(file_okay=False),
              help="Folder for the outputs, replaced whole (only if it is new, empty or "
                   "written by vpcro).")
@click.option("--origins", type=int, default=None,
              help="Study a seeded sample of this many origins instead of every node.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Seed of the origin sample.")
@click.option("--vehicle-file", type=click.Path(dir_okay=False), default=None,
              help="TOML file of vehicles to add to (or replace in) the shipped library.")
@click.option("--no-figures", is_flag=True, help="Skip the figures and the report.")
@click.option("--workers", type=click.IntRange(min=1, max=MAX_WORKERS), default=None,
              show_default="one per CPU",
              help="Processes computing the study's chunks of origins.")
@click.option("--cluster", default=None, metavar="local[:N]|tcp://HOST:PORT",
              help="Compute the chunks on a Dask cluster: N worker processes on this machine "
                   "(local:N; local for one per CPU), or the scheduler at an address. Needs "
                   "vpcro[cluster]; the --out folder must be on a file system every worker "
                   "shares.")
@click.option("--resume", "resume", flag_value="require", default=None,
              help="Go on with the unfinished run of this same study (killed or failed), and "
                   "fail if there is none. Without --resume or --restart, an unfinished run of "
                   "the same study is taken up too.")
@click.option("--restart", "resume", flag_value="never",
              help="Start over, discarding the finished chunks of an unfinished run.")
@period_option
@click.option("--compare-periods", default=None, metavar="NAMES",
              show_default="the network's other periods",
              help="Also study these traffic periods (comma-separated; empty for none), for the "
                   "report's side-by-side table.")
@click.option("--compare-origins", type=click.IntRange(min=1), default=None,
              show_default=f"{COMPARE_SHARE:.0%} of the nodes, at least {COMPARE_MIN}",
              help="Seeded sample of origins for the compared periods (all pairs from each).")
@with_prices
@toll_option("0: the paper's study has no tolls")
def study(network, vehicle_names, socs, soc_vehicles, out_dir, origins, seed, vehicle_file,
          no_figures, workers, cluster, resume, period, compare_periods, compare_origins,
          electricity_price, gasoline_price, toll_rate) -> None:
    """The VPCRO study: every origin-destination pair, vehicle and strategy of a network.

    Writes the pairs dataset (Parquet: routes/ and cases/), summary.json, figures, report.html
    and report.md to --out; the folder appears whole at the end, or not at all.
    """
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        SpinnerColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from ..study import make_cases, pick_origins, run_and_write_study
    from ..study.run import default_workers

    if cluster is not None:
        from ..study.cluster import check_cluster
        check_cluster(cluster)  # a typo, or Dask missing, fails before the network is read
        if workers is not None:
            raise click.UsageError("give --workers or --cluster, not both (--cluster local:N "
                                   "starts N workers)")
    library, vehicles, vehicles_read = _study_vehicles(vehicle_names, vehicle_file)
    try:
        soc_values = [float(x) for x in socs.split(",") if x.strip()]
    except ValueError:
        raise VpcroError(f"--socs must be comma-separated fractions, got {socs!r}") from None
    if soc_vehicles is None:
        soc_names = default_soc_vehicles(vehicles)
    else:
        soc_names = tuple(library[x.strip()].name for x in soc_vehicles.split(",") if x.strip())
    cases = make_cases(vehicles, soc_values, soc_names)
    prices = prices_from(electricity_price, gasoline_price, toll_rate)
    # "--out '~'" as well as the home folder the shell makes of "--out ~" is refused.
    out_dir = os.path.expanduser(out_dir)
    console = Console(stderr=True)
    # Off a terminal the bars would leave empty lines on stderr, before any error's one line.
    columns = (SpinnerColumn(), TextColumn("{task.description}"), BarColumn(),
               MofNCompleteColumn(), TimeElapsedColumn(), TextColumn("ETA"),
               TimeRemainingColumn())
    with Progress(*columns, console=console, transient=True,
                  disable=not console.is_terminal) as bar:
        loading = bar.add_task("loading the network", total=None)
        doc, net = load_network_document(network, period=period)
        bar.update(loading, total=1, completed=1)
        inputs = [net.source, vehicle_file, vehicles_read]
        check_output_folder(out_dir, kind="study", inputs=inputs)  # before the work, not after
        chosen = pick_origins(net, origins, seed)
        routing = bar.add_task(f"routing {len(chosen)} origins x {len(cases)} cases",
                               total=None)
        steps = {}

        def progress(done: int, total: int) -> None:
            bar.update(routing, completed=done, total=total)

        def stage(name: str, done: int, total: int) -> None:
            if name not in steps:
                for task in steps.values():  # the step before is over
                    bar.update(task, total=1, completed=1)
                steps[name] = bar.add_task(f"drawing the {name}" if name == "figures"
                                           else f"writing the {name}", total=total)
            bar.update(steps[name], completed=done, total=total)

        others = _compared_periods(net, compare_periods)
        n_compare = min(net.n_nodes, compare_origins or max(
            COMPARE_MIN, round(COMPARE_SHARE * net.n_nodes)), len(chosen))
        pool = workers or default_workers()

        sample = pick_origins(net, n_compare, seed) if n_compare < len(chosen) else chosen
        # The same file read once: each period is the document with other classes.
        periods = {name: (network_from_geojson(doc, source=net.source, period=name), sample)
                   for name in others}
        period_bars = {name: bar.add_task(f"routing the {name} period ({len(sample)} origins)",
                                          total=None) for name in others}

        # A cost that overflows is an infinity, which the study refuses in one line; numpy's
        # warning about it would only be noise before that line.
        with np.errstate(over="ignore"), _resumable(out_dir):
            result, written, _ = run_and_write_study(
                net, cases, out_dir, prices=prices, origins=chosen, seed=seed,
                figures=not no_figures, inputs=inputs, progress=progress, stage=stage,
                workers=pool, cluster=cluster, resume=resume or "auto", periods=periods,
                period_progress={name: (lambda d, t, task=task: bar.update(
                    task, completed=d, total=t)) for name, task in period_bars.items()})
    notes = [] if soc_vehicles is not None else _default_soc_note(soc_names)
    click.echo(_study_text(result, written, notes))


@contextmanager
def _resumable(out_dir: str) -> Iterator[None]:
    """Say, when the study is interrupted, that its finished chunks wait for the same command."""
    try:
        yield
    except KeyboardInterrupt:
        click.echo(f"vpcro: interrupted; the finished chunks are kept in {work_folder(out_dir)}: "
                   f"the same command resumes the study", err=True)
        sys.exit(130)


def _compared_periods(net, value: str | None) -> list[str]:
    """The periods ``--compare-periods`` names: by default every period of the network but the
    studied one."""
    names = [p["name"] for p in (net.metadata.get("traffic_periods") or [])]
    studied = (net.metadata.get("period") or {}).get("name")
    if value is None:
        return [n for n in names if n != studied]
    wanted = [x.strip() for x in value.split(",") if x.strip()]
    for name in wanted:
        if name not in names:
            known = ", ".join(names) if names else "none: the network has no traffic periods"
            raise VpcroError(f"--compare-periods: {net.source} has no traffic period {name!r} "
                             f"(its periods: {known})")
    return [n for n in wanted if n != studied]


def _study_vehicles(value: str, vehicle_file: str | None
                    ) -> tuple[VehicleLibrary, list[Vehicle], str | None]:
    """The library and the vehicles of ``--vehicles``, and the vehicle file it named, if any.

    ``--vehicles`` is a list of names; a value naming an existing file (and not only names of
    the library: ``./CV`` for a file called ``CV``) is a vehicle file, loaded as
    ``--vehicle-file`` is, whose vehicles are all studied in its order.
    """
    library = load_vehicles(vehicle_file)
    names = [n.strip() for n in value.split(",") if n.strip()]
    known = {k.lower() for k in library}
    if os.path.isfile(value) and not all(n.lower() in known for n in names):
        if vehicle_file is not None and not os.path.samefile(value, vehicle_file):
            raise VpcroError(f"--vehicles {value} and --vehicle-file {vehicle_file}: give one "
                             f"vehicle file")
        library, names = load_vehicle_file(value)
        read: str | None = value
    elif value.strip().lower().endswith(".toml"):
        raise VpcroError(f"--vehicles {value}: no such vehicle file")
    else:
        read = None
    if not names:
        raise VpcroError("--vehicles needs at least one vehicle")
    return library, [library[n] for n in names], read


def _default_soc_note(soc_names: Sequence[str]) -> list[str]:
    """What the printed text says when the default SOC vehicles are not among the study's."""
    default = ", ".join(DEFAULT_SOC_VEHICLES)
    if tuple(n.lower() for n in soc_names) == tuple(d.lower() for d in DEFAULT_SOC_VEHICLES):
        return []
    if not soc_names:
        return [f"  no SOC study: {default} is not among the study's vehicles and none of them "
                f"is a plug-in hybrid (--soc-vehicles names vehicles to study at every SOC)"]
    return [f"  SOC study of {', '.join(soc_names)}, the studied plug-in hybrid with the "
            f"smallest battery: {default} is not among the study's vehicles"]


def _study_text(result: StudyResult, written: Mapping[str, Path],
                notes: Sequence[str] = ()) -> str:
    from ..study.dataset import CASES, ROUTES, dataset_bytes

    s = result.summary
    lines = [f"{s.network.name}: {s.origins} origins, {s.pairs} pairs per case, "
             f"{len(result.cases)} cases"]
    if result.chunks_resumed:
        lines.append(f"  resumed: {result.chunks_resumed} chunks of the study from the "
                     f"unfinished run's checkpoint, {result.chunks_computed} computed now")
    if result.chunks_redone:
        lines.append(f"  {sum(result.chunks_redone.values())} recorded chunks did not check out "
                     f"and were computed again: " + "; ".join(
                         f"{why} ({n})" for why, n in result.chunks_redone.items()))
    for socs in s.vehicles.values():
        for m in socs.values():
            d, t = m.vs_shortest_distance, m.vs_shortest_time
            lines.append(f"  {m.label:<14} changed vs shortest distance {d.changed_pct:5.1f}% "
                         f"(avg {d.avg_saving_pct:.1f}%, max {d.max_saving_pct:.1f}%); "
                         f"vs shortest time {t.changed_pct:5.1f}% "
                         f"(avg {t.avg_saving_pct:.1f}%, max {t.max_saving_pct:.1f}%)")
    lines += notes
    for name, soc in s.soc_study.items():
        lines.append(f"  {name} routes changed from SOC {soc.reference_soc:g}: " + ", ".join(
            f"{soc_key(k)}: {v:.1f}%" for k, v in soc.changed_pct.items()))
    if (s.network.period or {}).get("name"):
        lines.insert(1, f"  traffic period: {s.network.period['name']} (SIMULATED traffic where "
                        f"the network says so: `vpcro network info`)")
    for name, other in result.periods.items():
        by = {m.label: m for socs in other.vehicles.values() for m in socs.values()}
        cv, bev = by.get("CV"), next((m for k, m in by.items() if k.startswith("BEV")), None)
        bits = [f"{other.origins} sampled origins, {other.pairs} pairs per case"]
        if cv is not None:
            bits.append(f"CV changed vs shortest distance {cv.vs_shortest_distance.changed_pct:.1f}%"
                        f", vs shortest time {cv.vs_shortest_time.changed_pct:.1f}%")
        if bev is not None:
            bits.append(f"{bev.label} {bev.vs_shortest_distance.changed_pct:.1f}% / "
                        f"{bev.vs_shortest_time.changed_pct:.1f}%")
        lines.append(f"  {name} period: " + "; ".join(bits))
    folder = next(iter(written.values())).parent
    names = sorted(p.name + ("/" if p.is_dir() else "") for p in written.values())
    lines.append(f"wrote {', '.join(names)} to {folder}")
    size = dataset_bytes(folder) / 1e6
    lines.append(f"pairs dataset: {size:.1f} MB of Parquet in {folder / ROUTES} (the routes "
                 f"that do not depend on the vehicle) and {folder / CASES} (per case), written "
                 f"in {result.sink_seconds:.1f} s of worker time")
    return "\n".join(lines)
