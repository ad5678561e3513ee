"""``python -m vpcro``: the same as the ``vpcro`` command."""

from .cli import main

main()
