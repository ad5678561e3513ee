"""The ``vpcro obd`` commands: calibrate a vehicle from a driving log, record a log live."""

from __future__ import annotations

import io
import json

import click
from rich.console import Console
from rich.table import Table

from .._io import atomic_write_text, refuse_overwriting_inputs
from ..core.vehicles import load_vehicles
from ..obd.calibration import Calibration, calibrate
from ..obd.log import read_log
from .options import CONTEXT, HelpGroup, vehicles_option


@click.group(cls=HelpGroup, context_settings=CONTEXT)
def obd() -> None:
    """Vehicle efficiency from OBD-II data: record a driving log, calibrate a vehicle from it."""


@obd.command("calibrate", context_settings=CONTEXT)
@click.argument("log_path", metavar="LOG.csv", type=click.Path(dir_okay=False))
@click.option("--base", required=True,
              help="Library (or --vehicle-file) vehicle to start from: its kind, battery and the "
                   "factors the log has too little data for.")
@click.option("--name", default=None, help="Name of the calibrated vehicle [default: BASE-obd].")
@vehicles_option
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="The vehicle file to write (whole, or not at all).")
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text",
              show_default=True, help="What to print about the calibration.")
def obd_calibrate(log_path, base, name, vehicles_file, output, fmt) -> None:
    """Measure a vehicle's conversion factors per traffic class from a driving LOG.csv.

    The log is cut into 1-mile windows, each classed low / average / heavy by how it drives
    (against HWFET, UDDS and NYCC); a class with at least 2 miles gets its own factor, the
    others keep the base vehicle's. See docs/obd.md.
    """
    # Before any work: the vehicle file written must not replace the log or the vehicles read.
    refuse_overwriting_inputs(output, [log_path, vehicles_file])
    library = load_vehicles(vehicles_file)
    base_vehicle = library[base]
    cal = calibrate(read_log(log_path), base_vehicle, name=name)
    atomic_write_text(output, [cal.to_toml()])
    if fmt == "json":
        click.echo(json.dumps({**cal.to_dict(), "output": str(output)}, indent=2,
                              ensure_ascii=False, allow_nan=False))
        return
    click.echo(_text(cal))
    click.echo(f"wrote {output}: vehicle {cal.vehicle.name} ({cal.vehicle.kind}); route with "
               f"vpcro route --vehicle-file {output} --vehicle {cal.vehicle.name} ...")


def _text(cal: Calibration) -> str:
    buf = io.StringIO()
    console = Console(file=buf, width=120, color_system=None, highlight=False)
    console.print(cal.summary_line(), soft_wrap=True, markup=False)
    table = Table(show_edge=False, pad_edge=False)
    for col in ("factor", "traffic", "windows", "miles", "minutes", "energy", "measured",
                cal.base.name, "used"):
        table.add_column(col, justify="left" if col in ("factor", "traffic", "used") else "right")
    for f in cal.factors:
        table.add_row(f.unit, f"{f.traffic} ({f.cycle})", str(f.windows), f"{f.miles:.2f}",
                      f"{f.minutes:.1f}", f"{f.energy:.3f} {f.energy_unit}",
                      "-" if f.measured is None else f"{f.measured:.2f}", f"{f.base:g}",
                      f"{f.value:.4g} measured" if not f.kept_from_base
                      else f"{f.value:g} kept: {f.reason}")
    console.print(table)
    for note in cal.notes:
        console.print(f"note: {note}", soft_wrap=True, markup=False)
    return buf.getvalue().rstrip("\n")


@obd.command("record", context_settings=CONTEXT)
@click.option("--port", required=True,
              help="The ELM327 adapter's serial port (/dev/ttyUSB0, /dev/rfcomm0, COM3) or a "
                   "pyserial URL (socket://192.168.0.10:35000).")
@click.option("--duration", type=float, default=None,
              help="Stop after this many seconds [default: until Ctrl-C].")
@click.option("--interval", type=float, default=1.0, show_default=True,
              help="Seconds between polls.")
@click.option("--baudrate", type=int, default=None,
              help="The adapter's baud rate [default: try the usual ones].")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="The log to write; rows are flushed as they are read.")
def obd_record(port, duration, interval, baudrate, output) -> None:
    """Record a driving log (speed, fuel rate, mass air flow) from an ELM327 adapter.

    Needs python-OBD: pip install 'vpcro[obd]'. PIDs the car does not support are skipped.
    """
    from ..obd.record import record  # python-OBD is optional

    rec = record(port, output, duration_s=duration, interval_s=interval, baudrate=baudrate,
                 notify=lambda line: click.echo(line, err=True))
    if rec.stopped == "interrupted":
        click.echo("stopped by Ctrl-C", err=True)
    click.echo(f"{output}: {rec.rows} rows of {', '.join(rec.columns)}")
