"""``vpcro study``: every pair of a network for every vehicle and strategy, and its report."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from contextlib import contextmanager
from typing import TYPE_CHECKING, Callable, Iterator, Sequence

import click
import numpy as np
from rich.console import Console

from .._checks import parse_soc, soc_percent
from .._errors import VpcroError
from .._io import check_output_folder, work_folder
from ..core.vehicles import Vehicle, VehicleLibrary, load_vehicle_file, load_vehicles
from ..formats.binary import is_binary_network
from ..formats.geojson import resolve_network_path
from ..formats.network_files import load_network, load_network_document
from ..study.cases import (
    DEFAULT_SOC_VEHICLES,
    DEFAULT_SOCS,
    DEFAULT_VEHICLES,
    default_soc_vehicles,
)
from ..study.output import DATASET_SAMPLE_ORIGINS, DATASETS, StudyCallbacks, StudyOptions
from ..study.periods import COMPARE_MIN, COMPARE_SHARE, compared_periods
from ..study.timevalue import DEFAULT_VALUES_OF_TIME, parse_values_of_time
from .options import (
    CONTEXT,
    MAX_WORKERS,
    period_option,
    prices_from,
    toll_option,
    toll_text,
    with_prices,
)

if TYPE_CHECKING:
    from ..study.output import WrittenStudy
    from ..study.results import StudyResult


class _StudyCommand(click.Command):
    """``vpcro study``, whose first argument may also be ``adoption``: the adoption study."""

    def make_context(self, info_name, args, parent=None, **extra):
        if args and args[0] == "adoption":
            return adoption.make_context(f"{info_name} adoption", list(args[1:]), parent=parent,
                                         **extra)
        return super().make_context(info_name, args, parent=parent, **extra)


@click.command(context_settings=CONTEXT, cls=_StudyCommand,
               epilog="vpcro study adoption --help: the adoption study (many drivers on "
                      "vpcro's routes, simulated with SUMO).")
@click.argument("network", required=False, type=click.Path())
@click.option("--vehicles", "vehicle_names", default=",".join(DEFAULT_VEHICLES),
              show_default=True, metavar="NAMES|FILE",
              help="Comma-separated vehicle names, or a vehicle file (TOML) to study all of its "
                   "vehicles.")
@click.option("--socs", default=",".join(soc_percent(s) for s in DEFAULT_SOCS),
              show_default=True,
              help="States of charge for the SOC vehicles, each a percentage (90%) or a "
                   "fraction (0.9); the highest is every vehicle's.")
@click.option("--soc-vehicles", default=None,
              show_default=f"{','.join(DEFAULT_SOC_VEHICLES)}, else the studied plug-in hybrid "
                           f"with the smallest battery",
              help="Vehicles studied at every SOC (comma-separated; empty for none).")
@click.option("--out", "out_dir", default="vpcro-study", show_default=True,
              type=click.Path(file_okay=False),
              help="Folder for the outputs, replaced whole (only if it is new, empty or "
                   "written by vpcro; a study of other inputs, or one holding files vpcro did "
                   "not write, only with --force).")
@click.option("--force", is_flag=True,
              help="Replace the --out folder even when it holds a study of other inputs or "
                   "files vpcro did not write there (never a folder vpcro did not write).")
@click.option("--dataset", type=click.Choice(DATASETS), default="all", show_default=True,
              help=f"The pairs dataset (Parquet) to write: every pair, the pairs of a seeded "
                   f"sample of {DATASET_SAMPLE_ORIGINS} origins, or none. The summary, figures "
                   f"and report are of every pair whatever it is.")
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
@click.option("--resume", is_flag=True,
              help="Go on with the unfinished run of this same study (killed or failed), and "
                   "fail if there is none. Without --resume or --restart, an unfinished run of "
                   "the same study is taken up too.")
@click.option("--restart", is_flag=True,
              help="Start over, discarding the finished chunks of an unfinished run.")
@click.option("--values-of-time", "values_of_time",
              default=",".join(f"{v:g}" for v in DEFAULT_VALUES_OF_TIME), show_default=True,
              metavar="USD_PER_H,...",
              help="Value-of-time levels ($/h, each 0 to 200; empty for none): the share of "
                   "routes that change against the fastest route at each, per case, in the "
                   "summary and the report.")
@period_option
@click.option("--compare-periods", default=None, metavar="NAMES",
              show_default="the network's other periods",
              help="Also study these traffic periods (comma-separated; empty for none), for the "
                   "report's side-by-side table.")
@click.option("--compare-origins", type=click.IntRange(min=1), default=None,
              show_default=f"{COMPARE_SHARE:.0%} of the nodes, at least {COMPARE_MIN}",
              help="Seeded sample of origins for the compared periods and toll rate (all pairs "
                   "from each).")
@with_prices
@toll_option("0: the paper's study has no tolls")
@click.option("--compare-toll-rate", default=None, metavar="USD_PER_MI",
              show_default="the network's own rate (Porto: 0.166) when it has tolled segments",
              help="Also study at this toll rate ($ per tolled mile, 0 to 5; empty for none) "
                   "from the --compare-origins sample, for the report's side by side with the "
                   "study at --toll-rate.")
@click.option("--adoption", "adoption_dir", default=None, type=click.Path(file_okay=False),
              help="The folder of an adoption study of this network (vpcro study adoption "
                   "--out DIR), whose levels the report shows beside the paper.")
def study(network, vehicle_names, socs, soc_vehicles, out_dir, force, dataset, origins, seed,
          vehicle_file, no_figures, workers, cluster, resume, restart, values_of_time, period,
          compare_periods, compare_origins, electricity_price, gasoline_price,
          toll_rate, compare_toll_rate, adoption_dir) -> None:
    """The VPCRO study: every origin-destination pair, vehicle and strategy of a network.

    Writes the pairs dataset (Parquet: routes/ and cases/; --dataset), summary.json, figures,
    report.html and report.md to --out; the folder appears whole at the end, or not at all.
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

    from ..study import compared_tolls, make_cases, pick_origins, run_and_write_study
    from ..study.run import default_workers

    if resume and restart:
        raise VpcroError("give --resume or --restart, not both (--resume goes on with the "
                         "unfinished run, --restart discards it)")
    if cluster is not None:
        from ..study.cluster import check_cluster
        check_cluster(cluster)  # a typo, or Dask missing, fails before the network is read
        if workers is not None:
            raise click.UsageError("give --workers or --cluster, not both (--cluster local:N "
                                   "starts N workers)")
    levels = parse_values_of_time(values_of_time)  # a typo fails before the network is read
    other_rate = _compare_toll_rate(compare_toll_rate)
    library, vehicles, vehicles_read = _study_vehicles(vehicle_names, vehicle_file)
    soc_values = [parse_soc(x, "--socs") for x in socs.split(",") if x.strip()]
    if soc_vehicles is None:
        soc_names = default_soc_vehicles(vehicles)
    else:
        soc_names = tuple(library[x.strip()].name for x in soc_vehicles.split(",") if x.strip())
    cases = make_cases(vehicles, soc_values, soc_names)
    prices = prices_from(electricity_price, gasoline_price, toll_rate)
    # "--out '~'" as well as the home folder the shell makes of "--out ~" is refused.
    out_dir = os.path.expanduser(out_dir)
    console = Console(stderr=True)
    # Off a terminal the bars would leave empty lines on stderr, before any error's one line:
    # a log line now and then says instead that the work goes on.
    log = None if console.is_terminal else _LogLines()
    columns = (SpinnerColumn(), TextColumn("{task.description}"), BarColumn(),
               MofNCompleteColumn(), TimeElapsedColumn(), TextColumn("ETA"),
               TimeRemainingColumn())
    with Progress(*columns, console=console, transient=True,
                  disable=not console.is_terminal) as bar:
        loading = bar.add_task("loading the network", total=None)
        if is_binary_network(resolve_network_path(network)):
            # Its periods are arrays of its own: no document to rebuild.
            doc, net = None, load_network(network, period=period)
        else:
            doc, net = load_network_document(network, period=period)
        bar.update(loading, total=1, completed=1)
        adoption_summary, adoption_file = _adoption_summary(adoption_dir, net)
        inputs = (net.source, vehicle_file, vehicles_read, adoption_file)
        # Before the work, not after (the study itself is compared once its inputs are known).
        check_output_folder(out_dir, kind="study", inputs=inputs, force=force)
        chosen = pick_origins(net, origins, seed)
        names = None if compare_periods is None else [
            x.strip() for x in compare_periods.split(",") if x.strip()]
        periods = compared_periods(doc, net, chosen, names=names, count=compare_origins,
                                   seed=seed)
        tolls = None if other_rate is False else compared_tolls(
            net, prices, chosen, rate=other_rate, source="--compare-toll-rate",
            count=compare_origins, seed=seed)
        what = f"routing {len(chosen)} origins x {len(cases)} cases"
        routing = bar.add_task(what, total=None)
        steps = {}

        def progress(done: int, total: int) -> None:
            bar.update(routing, completed=done, total=total)
            if log:
                log.step(what, done, total, "chunks")

        def stage(name: str, done: int, total: int) -> None:
            if name not in steps:
                for task in steps.values():  # the step before is over
                    bar.update(task, total=1, completed=1)
                steps[name] = bar.add_task(f"drawing the {name}" if name == "figures"
                                           else f"writing the {name}", total=total)
            bar.update(steps[name], completed=done, total=total)
            if log:
                log.step(f"drawing the {name}" if name == "figures" else f"writing the {name}",
                         done, total, name if name == "figures" else None)

        def routing_progress(label: str) -> Callable[[int, int], None]:
            """A compared study's bar (a period's, the other toll rate's)."""
            task = bar.add_task(label, total=None)

            def update(done: int, total: int) -> None:
                bar.update(task, completed=done, total=total)
                if log:
                    log.step(label, done, total, "chunks")
            return update

        options = StudyOptions(
            prices=prices, origins=chosen, seed=seed, figures=not no_figures, dataset=dataset,
            periods=periods, inputs=inputs, workers=workers or default_workers(),
            cluster=cluster, force=force, values_of_time=levels, tolls=tolls,
            resume="require" if resume else "never" if restart else "auto",
            adoption=adoption_summary)
        callbacks = StudyCallbacks(
            routing=progress, stage=stage,
            periods={name: routing_progress(f"routing the {name} period "
                                                f"({len(periods[name][1])} origins)")
                     for name in periods},
            tolls=None if tolls is None else routing_progress(
                f"routing at tolls ${tolls.rate:g}/mi ({len(tolls.origins)} origins)"),
            note=lambda line: console.print(f"vpcro: {line}", markup=False, highlight=False,
                                            soft_wrap=True))
        # A cost that overflows is an infinity, which the study refuses in one line; numpy's
        # warning about it would only be noise before that line.
        with np.errstate(over="ignore"), _resumable(out_dir):
            written = run_and_write_study(net, cases, out_dir, options, callbacks=callbacks)
    notes = [] if soc_vehicles is not None else _default_soc_note(soc_names)
    click.echo(_study_text(written, notes))


class _LogLines:
    """Log lines on stderr as a long step goes, for an output that is not a terminal (a log
    file, CI): one when a step starts, then one each tenth of it or each ``every`` seconds,
    whichever comes first, and one when it ends."""

    def __init__(self, every: float = 10.0):
        self.every = every
        self.start = time.monotonic()
        self.last: dict[str, tuple[float, int]] = {}

    def step(self, what: str, done: int, total: int, unit: str | None) -> None:
        """Log step ``what`` at ``done`` of ``total`` ``unit`` (None: a step of one piece,
        logged once)."""
        now = time.monotonic()
        seen = self.last.get(what)
        tenth = 10 * done // max(1, total)
        if seen is not None and done < total and tenth == seen[1] and now - seen[0] < self.every:
            return
        if seen is not None and seen[1] == 11:
            return  # its end was logged
        if unit is None:
            self.last[what] = (now, 11)
            click.echo(f"vpcro study: {what}, {now - self.start:.0f} s", err=True)
            return
        self.last[what] = (now, 11 if done >= total else tenth)
        share = f" ({done / total:.0%})" if total else ""
        click.echo(f"vpcro study: {what}: {done}/{total} {unit}{share}, "
                   f"{now - self.start:.0f} s", err=True)


@contextmanager
def _resumable(out_dir: str) -> Iterator[None]:
    """Say, when the study is interrupted, that its finished chunks wait for the same command."""
    try:
        yield
    except KeyboardInterrupt:
        click.echo(f"vpcro: interrupted; the finished chunks are kept in {work_folder(out_dir)}: "
                   f"the same command resumes the study", err=True)
        sys.exit(130)


def _compare_toll_rate(value: str | None) -> float | None | bool:
    """``--compare-toll-rate``: a rate ($/mi, range-checked by ``study.tolls``), None for the
    network's own by default, False for none (an empty value)."""
    if value is None:
        return None
    if not value.strip():
        return False
    try:
        return float(value)
    except ValueError:
        raise VpcroError(f"--compare-toll-rate must be a toll in $ per mile (0 to 5), or empty "
                         f"for none, got {value!r}") from None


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


def _study_text(written: WrittenStudy, notes: Sequence[str] = ()) -> str:
    from ..study.dataset import CASES, ROUTES

    result = written.result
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
        lines.append(f"  {name} routes changed from SOC {soc_percent(soc.reference_soc)}: "
                     + ", ".join(f"at {soc_percent(k)} {v:.1f}%"
                                 for k, v in soc.changed_pct.items()))
    if s.values_of_time:
        lines.append("  changed vs shortest time as the value of time rises ($/h: %; ~ where a "
                     "plug-in hybrid's share is estimated from a sample):")
        for socs in s.vehicles.values():
            for m in socs.values():
                lines.append(f"    {m.label:<14} " + ", ".join(
                    f"{k}: {'' if x['exact'] else '~'}{x['changed_pct']:.1f}%"
                    for k, x in m.value_of_time.items()))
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
    if result.tolls is not None:
        lines += _tolls_text(result)
    folder = written.folder
    names = sorted(p.name + ("/" if p.is_dir() else "") for p in written.files.values())
    lines.append(f"wrote {', '.join(names)} to {folder}")
    size = _megabytes(written.dataset_bytes)
    if written.dataset == "none":
        lines.append("pairs dataset: not written (--dataset none); --dataset all writes every "
                     "pair, --dataset sample those of a sample of origins")
        return "\n".join(lines)
    what = ("every pair" if written.dataset == "all" else
            f"the pairs of a seeded sample of {len(written.dataset_origins)} origins (listed in "
            f"summary.json)")
    lines.append(f"pairs dataset: {size} of Parquet, {what}, in {folder / ROUTES} (the routes "
                 f"that do not depend on the vehicle) and {folder / CASES} (per case), written "
                 f"in {result.sink_seconds:.1f} s of worker time")
    if written.dataset == "all":
        lines.append("  --dataset sample writes the pairs of a sample of origins only, "
                     "--dataset none no dataset")
    return "\n".join(lines)


def _tolls_text(result: StudyResult) -> list[str]:
    """The study at the other toll rate, each case beside the main study's figures."""
    t = result.tolls
    other = t.summary
    main_rate = result.summary.prices.toll_rate_usd_per_mi
    lines = [f"  {toll_text(t.rate, t.source)} on {t.tolled_segments} tolled segments, "
             f"{other.origins} {'sampled ' if other.sampled else ''}origins, {other.pairs} pairs "
             f"per case (in brackets: the study at "
             f"{'no tolls' if not main_rate else f'tolls ${main_rate:g}/mi'}):"]
    for name, socs in result.summary.vehicles.items():
        for soc, m in socs.items():
            x = other.vehicles.get(name, {}).get(soc)
            if x is None:
                continue
            d, t_ = x.vs_shortest_distance, x.vs_shortest_time
            lines.append(f"    {m.label:<14} changed vs shortest distance {d.changed_pct:5.1f}% "
                         f"({m.vs_shortest_distance.changed_pct:.1f}%), avg saving "
                         f"{d.avg_saving_pct:.1f}% ({m.vs_shortest_distance.avg_saving_pct:.1f}%);"
                         f" vs shortest time {t_.changed_pct:5.1f}% "
                         f"({m.vs_shortest_time.changed_pct:.1f}%), avg saving "
                         f"{t_.avg_saving_pct:.1f}% ({m.vs_shortest_time.avg_saving_pct:.1f}%)")
    return lines


def _adoption_summary(folder: str | None, net) -> tuple[dict | None, Path | None]:
    """The adoption study's summary in ``folder`` (``--adoption``) and its file, checked to be
    of ``net``'s file; (None, None) without a folder."""
    if folder is None:
        return None, None
    from .._io import file_sha256
    from ..study.report.adoption import load_summary

    path = Path(os.path.expanduser(folder)) / "summary.json"
    if not path.is_file():
        raise VpcroError(f"--adoption {folder}: no summary.json in it (write one with vpcro "
                         f"study adoption --out {folder})")
    summary = load_summary(path)
    sha = (summary.get("network") or {}).get("sha256")
    if Path(net.source).is_file() and sha and sha != file_sha256(net.source):
        raise VpcroError(f"--adoption {folder}: the adoption study is of another network "
                         f"({(summary.get('network') or {}).get('source')}), not "
                         f"{Path(net.source).name}")
    return summary, path


def _megabytes(size: int) -> str:
    return f"{size / 1e9:.2f} GB" if size >= 1e9 else f"{size / 1e6:.1f} MB"


# --------------------------------------------------------------------------------------------
# vpcro study adoption


@click.command(context_settings=CONTEXT)
@click.argument("network", required=False, type=click.Path())
@click.option("--scenario", "scenario_dir", default=None, type=click.Path(),
              show_default="the shipped Porto scenario (porto-sumo)",
              help="The SUMO scenario folder (scenario.json, its SUMO network and trips) tied "
                   "to the network.")
@click.option("--levels", default="0,10,25,50,100", show_default=True, metavar="PCT,...",
              help="Adoption levels, percent of the simulated trips (0, the baseline, always "
                   "runs).")
@click.option("--fleet", "fleet_file", default=None, type=click.Path(dir_okay=False),
              show_default="CV 60%, HEV 20%, PHEV20/40/60 and BEV100 5% each at SOC 90% "
                           "(assumed)",
              help="The fleet mix: CSV (vehicle,share,soc) or TOML ([[fleet]] tables).")
@click.option("--vehicle-file", type=click.Path(dir_okay=False), default=None,
              help="TOML file of vehicles the fleet may name, beside the shipped library.")
@click.option("--seed", type=click.IntRange(0, 2 ** 32 - 1), default=42, show_default=True,
              help="Seed of the draw (vehicles, adopters) and of SUMO.")
@click.option("--period", default=None, show_default="the scenario's (am-peak)",
              help="The traffic period whose shipped classes the study starts from.")
@click.option("--tolerance", type=float, default=0.01, show_default=True,
              help="Converged when the adopters' relative gap is at most this: the share of "
                   "their money they could still save by changing route.")
@click.option("--max-iterations", type=int, default=8, show_default=True,
              help="Simulations per level at most (1 to 50).")
@click.option("--jobs", type=int, default=None,
              show_default="2, or 1 on a one-CPU machine",
              help="Levels simulated at once, one process each (1: one after another); the "
                   "results are the same whatever it is.")
@click.option("--out", "out_dir", default="vpcro-adoption", show_default=True,
              type=click.Path(file_okay=False),
              help="Folder for summary.json and the checkpoints (new, empty or written by "
                   "vpcro; a rerun of the same study takes up its finished iterations).")
@click.option("--force", is_flag=True,
              help="Take the --out folder even when it holds a study of other inputs (never a "
                   "folder vpcro did not write).")
@with_prices
@toll_option("0: the paper's study has no tolls")
def adoption(network, scenario_dir, levels, fleet_file, vehicle_file, seed, period, tolerance,
             max_iterations, jobs, out_dir, force, electricity_price, gasoline_price,
             toll_rate) -> None:
    """The adoption study: congestion and savings when a share of the fleet follows vpcro.

    For each adoption level the adopters take vpcro's least-cost routes, the others SUMO's; the
    traffic is simulated, re-classed and routed again until the routes settle. Writes
    summary.json (and the report, where vpcro has it) to --out.
    """
    import importlib
    import importlib.util

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, SpinnerColumn, \
        TextColumn, TimeElapsedColumn

    from ..study.adoption import (
        DEFAULT_SCENARIO,
        AdoptionOptions,
        Callbacks,
        default_fleet,
        default_jobs,
        finish_study,
        load_fleet,
        open_study,
        parse_levels,
        run_adoption_study,
    )
    from ..study.adoption.loop import MAX_JOBS, NOISE_LEVEL, check_options
    from ..study.adoption.simulate import installed_version

    chosen_levels = parse_levels(levels)
    fleet = (load_fleet(fleet_file, vehicle_file) if fleet_file is not None
             else default_fleet(load_vehicles(vehicle_file)))
    options = AdoptionOptions(fleet=fleet, levels=chosen_levels, seed=seed, period=period,
                              tolerance=tolerance, max_iterations=max_iterations,
                              prices=prices_from(electricity_price, gasoline_price, toll_rate))
    check_options(options)
    jobs = default_jobs() if jobs is None else jobs
    if not 1 <= jobs <= MAX_JOBS:
        raise VpcroError(f"--jobs must be 1 to {MAX_JOBS}, got {jobs}")
    folder = DEFAULT_SCENARIO if scenario_dir is None else scenario_dir
    if scenario_dir is None and not os.path.isdir(folder):
        raise VpcroError(f"the shipped SUMO scenario ({folder}) is not installed; give "
                         f"--scenario DIR")
    out_dir = os.path.expanduser(out_dir)
    console = Console(stderr=True)
    log = None if console.is_terminal else _LogLines()
    columns = (SpinnerColumn(), TextColumn("{task.description}"), BarColumn(),
               MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=console, transient=True,
                  disable=not console.is_terminal) as bar:
        loading = bar.add_task("loading the scenario and the network", total=None)
        scenario, net_path, net = open_study(folder, network, options)
        bar.update(loading, total=1, completed=1)
        installed = installed_version()
        if scenario.sumo_version and installed and installed != scenario.sumo_version:
            console.print(f"vpcro: note: the scenario was built with SUMO "
                          f"{scenario.sumo_version}, this is SUMO {installed}: the simulated "
                          f"traffic may differ from the scenario's own", markup=False,
                          highlight=False, soft_wrap=True)
        task = bar.add_task(f"levels ({jobs} at once)", total=len(chosen_levels))
        lines: dict[float, int] = {}  # a progress line per level at work
        finished: set[float] = set()

        def step(level: float, k: int, what: str) -> None:
            name = "noise floor (level 0, another seed)" if level == NOISE_LEVEL else \
                f"level {level:g}%"
            said = f"{name}: iteration {k}: {what}"
            if what == "done":
                if level in lines:
                    bar.remove_task(lines.pop(level))
                if level != NOISE_LEVEL:
                    finished.add(level)
                    bar.update(task, completed=len(finished & set(chosen_levels)))
            elif what != "pricing":
                if level not in lines:
                    lines[level] = bar.add_task(said, total=None)
                bar.update(lines[level], description=said)
            else:
                bar.update(task, description=said)
            if log:
                log.step(said, 0, 0, None)

        callbacks = Callbacks(step=step, note=lambda line: console.print(
            f"vpcro: {line}", markup=False, highlight=False, soft_wrap=True))
        try:
            out, summary = run_adoption_study(scenario, net_path, net, out_dir, options,
                                              callbacks=callbacks, force=force, jobs=jobs)
        except KeyboardInterrupt:
            click.echo(f"vpcro: interrupted; the finished iterations are kept in {out_dir}: "
                       f"the same command resumes the study", err=True)
            sys.exit(130)
        bar.update(task, completed=len(chosen_levels))
    # The report is another module's; written only where this vpcro has it.
    if importlib.util.find_spec("vpcro.study.report.adoption") is not None:
        report = importlib.import_module("vpcro.study.report.adoption")
        report.write_report(out, summary, net)
    finish_study(out, scenario, net_path, options)
    click.echo(_adoption_text(out, summary))


def _adoption_text(out, summary: dict) -> str:
    lines = [f"{summary['network']['name']}: {summary['scenario']['trips']} simulated trips "
             f"({summary['scenario']['name']}), period {summary['period']}, seed "
             f"{summary['seed']}"]
    for e in summary["per_level"]:
        fleet, sav = e["fleet"], e["adopter_savings"]
        bits = [f"level {e['level']:>5g}%: {e['adopters_count']} adopters of {e['trips']}",
                f"{e['iterations']} iterations (relative gap {100 * e['residual']:.2f}%"
                f"{'' if e['converged'] else ', not converged'})",
                f"fleet ${fleet['money_usd']:.2f}, {fleet['time_h']:.1f} h"
                if fleet["trips"] else "no trips"]
        if sav["survives_pct"] is not None:
            bits.append(f"adopters save {sav['pct']:.1f}% ({sav['survives_pct']:.0f}% of the "
                        f"one-driver saving)")
        bits.append(f"{len(e['changed_segments'])} segments changed class")
        lines.append("  " + "; ".join(bits))
    noise = summary.get("noise_floor")
    if noise:
        lines.append(f"  noise floor (level 0 with SUMO seed {noise['seed']}): "
                     f"{noise['changed_segments']} segments changed class, fleet mean time "
                     f"{noise['mean_time_min_change_pct']:+.2f}%, money "
                     f"{noise['mean_money_usd_change_pct']:+.2f}%")
    sim = sum(e["seconds"]["simulation"] for e in summary["per_level"])
    routing = sum(e["seconds"]["routing"] for e in summary["per_level"])
    lines.append(f"  time: simulation {sim:.1f} s, routing {routing:.1f} s, total "
                 f"{summary['seconds']['total']:.1f} s")
    lines.append(f"wrote summary.json to {out}")
    return "\n".join(lines)
