"""The ``vpcro`` command: a thin shell over the library API, one module per command group."""

from __future__ import annotations

import sys

import click

from .._errors import NoRouteError, VpcroError
from .network import network, traffic
from .obd import obd
from .options import CONTEXT, HelpGroup
from .route import batch, route, vehicles
from .serve import serve
from .study import study


@click.group(cls=HelpGroup, context_settings=CONTEXT)
@click.version_option(package_name="vpcro")
def cli() -> None:
    """vpcro: least-cost routes for a vehicle's powertrain, traffic and state of charge,
    next to the shortest and fastest routes, all priced with the same cost model.

    NETWORK is a GeoJSON network file or a shipped network's name (porto, the default; helsinki);
    where it is left out, the shipped default network is used.
    """


for command in (route, batch, vehicles, network, traffic, study, obd, serve):
    cli.add_command(command)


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
