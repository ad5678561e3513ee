"""What every ``vpcro`` command module shares: context settings and common options."""

from __future__ import annotations

import click

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}

vehicles_option = click.option(
    "--vehicles", "vehicles_file", type=click.Path(dir_okay=False), default=None,
    help="TOML file of vehicles to add to (or replace in) the shipped library.")
