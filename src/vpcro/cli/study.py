"""``vpcro study``: every pair of a network for every vehicle and strategy, and its report."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Mapping

import click
from rich.console import Console

from .._errors import VpcroError
from ..core.vehicles import load_vehicles
from ..formats.geojson import load_network
from ..study.cases import DEFAULT_SOC_VEHICLES, DEFAULT_SOCS, DEFAULT_VEHICLES
from ..study.summary import soc_key
from .options import CONTEXT, prices_from, with_prices

if TYPE_CHECKING:
    from ..study.results import StudyResult


@click.command(context_settings=CONTEXT)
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
@with_prices
def study(network, vehicle_names, socs, soc_vehicles, out_dir, origins, seed, vehicle_file,
          no_figures, electricity_price, gasoline_price) -> None:
    """The VPCRO study: every origin-destination pair, vehicle and strategy of a network.

    Writes pairs.parquet (pairs.csv without pyarrow), summary.json, figures, report.html and
    report.md to --out, all at once at the end.
    """
    from rich.progress import Progress

    from ..study import make_cases, pick_origins, run_study, write_study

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
    prices = prices_from(electricity_price, gasoline_price)
    net = load_network(network)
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


def _study_text(result: StudyResult, written: Mapping[str, Path]) -> str:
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
    for name, soc in s.soc_study.items():
        lines.append(f"  {name} routes changed from SOC {soc.reference_soc:g}: " + ", ".join(
            f"{soc_key(k)}: {v:.1f}%" for k, v in soc.changed_pct.items()))
    folder = next(iter(written.values())).parent
    lines.append(f"wrote {', '.join(sorted(p.name for p in written.values()))} to {folder}")
    return "\n".join(lines)
