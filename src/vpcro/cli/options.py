"""What every ``vpcro`` command shares: context settings, common options, output helpers."""

from __future__ import annotations

import json
from typing import Any

import click

from .._io import atomic_write_text
from ..core.endpoints import DEFAULT_MAX_SNAP_M
from ..core.vehicles import Prices

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}

vehicles_option = click.option(
    "--vehicles", "vehicles_file", type=click.Path(dir_okay=False), default=None,
    help="TOML file of vehicles to add to (or replace in) the shipped library.")


max_snap_option = click.option(
    "--max-snap-m", type=click.FloatRange(0, min_open=True), default=DEFAULT_MAX_SNAP_M,
    show_default=True,
    help="A lon,lat farther than this (metres) from every node is refused, not snapped.")


def prices_from(electricity: float | None, gasoline: float | None) -> Prices:
    """The prices of the ``--electricity-price`` / ``--gasoline-price`` options (Table 4's
    where one is left out)."""
    base = Prices()
    return Prices(base.electricity_usd_per_kwh if electricity is None else electricity,
                  base.gasoline_usd_per_gal if gasoline is None else gasoline)


def to_json(value: Any) -> str:
    """``value`` as indented JSON (never with NaN or infinities)."""
    return json.dumps(value, indent=2, ensure_ascii=False, allow_nan=False)


def emit(text: str, out: str | None) -> None:
    """Print ``text``, or write it whole to the file ``out``."""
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


def with_prices(f):
    """Add the price options to a command."""
    for option in reversed(price_options):
        f = option(f)
    return f
