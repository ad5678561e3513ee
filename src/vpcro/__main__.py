"""``python -m vpcro``: the same as the ``vpcro`` command."""

from .cli.main import main

main()
