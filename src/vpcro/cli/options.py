"""What every ``vpcro`` command shares: context settings, common options, output helpers."""

from __future__ import annotations

import json
from typing import Any

import click

from .._checks import (
    ELECTRICITY_USD_PER_KWH,
    GASOLINE_USD_PER_GAL,
    SNAP_DISTANCE_M,
    TOLL_RATE_USD_PER_MI,
    Range,
    parse_soc,
)
from .._errors import VpcroError
from .._io import atomic_write_text, refuse_overwriting_inputs
from ..core.endpoints import DEFAULT_MAX_SNAP_M
from ..core.network import Network
from ..core.vehicles import Prices

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}
#: More worker processes than this is a typo, not a machine.
MAX_WORKERS = 1024


class HelpGroup(click.Group):
    """A command group whose help lists each command's whole first sentence, wrapped, where
    click would cut it at the terminal's width with "..."."""

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = []
        for name in self.list_commands(ctx):
            command = self.get_command(ctx, name)
            if command is not None and not command.hidden:
                rows.append((name, command.get_short_help_str(limit=1000)))
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)

class InRange(click.ParamType):
    """A number option checked against one of the documented physical ranges (docs/limits.md),
    so that a flag and a file field take the same values."""

    def __init__(self, limits: Range):
        self.limits = limits
        self.name = limits.interval()

    def convert(self, value, param, ctx):
        if isinstance(value, float):
            number = value
        else:
            try:
                number = float(value)
            except (TypeError, ValueError):
                self.fail(f"{value!r} is not a number", param, ctx)
        try:
            return self.limits.check(number, where=f"{param.opts[0] if param else 'value'}")
        except VpcroError as exc:
            self.fail(str(exc), param, ctx)


def _retired_vehicles(ctx: click.Context, param: click.Parameter, value: str | None) -> None:
    if value is not None:
        raise click.UsageError(f"--vehicles is not an option of `{ctx.command_path}`: give the "
                               f"vehicle file as --vehicle-file {value} (--vehicles is the list "
                               f"of vehicle names of `vpcro study`)", ctx)


def vehicles_option(f):
    """Add ``--vehicle-file FILE`` to a command, and refuse the retired ``--vehicles FILE``.

    ``--vehicles`` was this option's other name in route, batch, vehicles, serve and obd; in
    ``study`` it is a list of names. One meaning for one name: elsewhere it is refused in one
    line that gives the spelling to use.
    """
    f = click.option("--vehicles", "retired_vehicles", default=None, hidden=True,
                     expose_value=False, callback=_retired_vehicles)(f)
    return click.option(
        "--vehicle-file", "vehicles_file", type=click.Path(dir_okay=False), default=None,
        help="TOML file of vehicles to add to (or replace in) the shipped library.")(f)


# Not the `traffic apply --period HH:MM-HH:MM` of the data's time bins: this one names a
# period the network file already carries.
period_option = click.option(
    "--period", "period", default=None, metavar="NAME",
    help="Use the network's traffic in this named period (see `vpcro network info`) "
         "[default: the network's default period].")


max_snap_option = click.option(
    "--max-snap-m", type=InRange(SNAP_DISTANCE_M), default=DEFAULT_MAX_SNAP_M,
    show_default=True,
    help="A lon,lat farther than this (metres) from every node is refused, not snapped.")


def prices_from(electricity: float | None, gasoline: float | None,
                toll_rate: float | None = None) -> Prices:
    """The prices of the ``--electricity-price`` / ``--gasoline-price`` / ``--toll-rate``
    options (Table 4's where one is left out, and no tolls)."""
    base = Prices()
    return Prices(base.electricity_usd_per_kwh if electricity is None else electricity,
                  base.gasoline_usd_per_gal if gasoline is None else gasoline,
                  base.toll_rate_usd_per_mi if toll_rate is None else toll_rate)


def driver_toll_rate(net: Network, toll_rate: float | None) -> tuple[float, str]:
    """The toll rate a driver's routes are priced at, and where it comes from: ``--toll-rate``
    when given, else the network's own (``Network.toll_rate``, with its source), else 0."""
    if toll_rate is not None:
        return toll_rate, "--toll-rate"
    own = net.toll_rate
    return own if own is not None else (0.0, "")


def toll_text(rate: float, source: str) -> str:
    """A toll rate as every output that uses one states it: ``tolls $0.166/mi (source: ...)``."""
    return f"tolls ${rate:g}/mi" + (f" (source: {source})" if source else "")


def to_json(value: Any) -> str:
    """``value`` as indented JSON (never with NaN or infinities)."""
    return json.dumps(value, indent=2, ensure_ascii=False, allow_nan=False)


def emit(text: str, out: str | None, *, inputs: tuple[str | None, ...] = ()) -> None:
    """Print ``text``, or write it whole to the file ``out`` (refused when ``out`` is one of
    the command's ``inputs``)."""
    if out:
        refuse_overwriting_inputs(out, inputs)
        atomic_write_text(out, [text if text.endswith("\n") else text + "\n"])
    else:
        click.echo(text)


price_options = [
    click.option("--electricity-price", type=InRange(ELECTRICITY_USD_PER_KWH), default=None,
                 help=f"Electricity price in $/kWh [default: {Prices().electricity_usd_per_kwh}]."),
    click.option("--gasoline-price", type=InRange(GASOLINE_USD_PER_GAL), default=None,
                 help=f"Gasoline price in $/US gal [default: {Prices().gasoline_usd_per_gal}]."),
]


def with_prices(f):
    """Add the price options to a command."""
    for option in reversed(price_options):
        f = option(f)
    return f


class StateOfCharge(click.ParamType):
    """A state of charge as a person writes it: a fraction (``0.9``) or a percentage
    (``90%``), taken as the fraction (``_checks.parse_soc``)."""

    name = "0.9|90%"

    def convert(self, value, param, ctx):
        try:
            return parse_soc(value, param.opts[0] if param else "soc")
        except VpcroError as exc:  # the message names the option already
            raise click.UsageError(str(exc), ctx) from None


soc_type = StateOfCharge()


def toll_option(default_help: str):
    """The ``--toll-rate`` option, its default said by ``default_help``."""
    return click.option(
        "--toll-rate", type=InRange(TOLL_RATE_USD_PER_MI), default=None,
        help="Toll in $ per mile of every segment the network flags as tolled (a segment's "
             f"own toll_usd wins) [default: {default_help}].")


#: ``--toll-rate`` of the commands a driver uses: the network's own rate by default.
driver_toll_option = toll_option("the network's own rate (Porto: 0.166, from the A2's 2019 "
                                 "car toll), else 0")

