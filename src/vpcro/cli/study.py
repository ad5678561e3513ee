"""``vpcro study``: every pair of a network for every vehicle and strategy, and its report."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

import click
import numpy as np
from rich.console import Console

from .._errors import VpcroError
from .._io import check_output_folder
from ..core.vehicles import Vehicle, VehicleLibrary, load_vehicle_file, load_vehicles
from ..formats.geojson import load_network
from ..study.cases import (
    DEFAULT_SOC_VEHICLES,
    DEFAULT_SOCS,
    DEFAULT_VEHICLES,
    default_soc_vehicles,
)
from ..study.summary import soc_key
from .options import CONTEXT, period_option, prices_from, with_prices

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
@period_option
@with_prices
def study(network, vehicle_names, socs, soc_vehicles, out_dir, origins, seed, vehicle_file,
          no_figures, period, electricity_price, gasoline_price) -> None:
    """The VPCRO study: every origin-destination pair, vehicle and strategy of a network.

    Writes pairs.parquet, summary.json, figures, report.html and report.md to --out, all at once
    at the end (pairs.csv where pyarrow cannot be imported, and it says so).
    """
    from rich.progress import Progress

    from ..study import make_cases, pick_origins, run_study, write_study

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
    prices = prices_from(electricity_price, gasoline_price)
    net = load_network(network, period=period)
    # "--out '~'" as well as the home folder the shell makes of "--out ~" is refused.
    out_dir = os.path.expanduser(out_dir)
    inputs = [net.source, vehicle_file, vehicles_read]
    check_output_folder(out_dir, kind="study", inputs=inputs)  # before the work, not after
    chosen = pick_origins(net, origins, seed)
    console = Console(stderr=True)
    # Off a terminal the bar would leave an empty line on stderr, before any error's one line.
    with Progress(console=console, transient=True, disable=not console.is_terminal) as bar:
        task = bar.add_task("routing", total=len(cases) + 1)

        def step(label: str) -> None:
            bar.update(task, advance=1, description=f"routing {label}")

        # A cost that overflows is an infinity, which write_study refuses in one line; numpy's
        # warning about it would only be noise before that line.
        with np.errstate(over="ignore"):
            result = run_study(net, cases, prices=prices, origins=chosen, seed=seed,
                               progress=step)
        bar.update(task, description="writing the report")
        written = write_study(result, out_dir, figures=not no_figures, inputs=inputs)
        bar.update(task, advance=1)
    notes = [] if soc_vehicles is not None else _default_soc_note(soc_names)
    click.echo(_study_text(result, written, notes))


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
    from ..study.output import parquet_unavailable

    s = result.summary
    lines = [f"{s.network.name}: {s.origins} origins, {s.pairs} pairs per case, "
             f"{len(result.cases)} cases"]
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
    folder = next(iter(written.values())).parent
    lines.append(f"wrote {', '.join(sorted(p.name for p in written.values()))} to {folder}")
    pairs = written["pairs"]
    if pairs.suffix == ".csv":
        size = pairs.stat().st_size / 1e6
        lines.append(f"note: {pairs.name} ({size:.1f} MB) is CSV, not Parquet, because pyarrow "
                     f"cannot be imported ({parquet_unavailable()}); with pyarrow installed "
                     f"(pip install pyarrow) the study writes pairs.parquet, several times "
                     f"smaller")
    return "\n".join(lines)
