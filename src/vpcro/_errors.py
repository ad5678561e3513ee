"""The one exception type vpcro raises for bad input."""

from __future__ import annotations


class VpcroError(ValueError):
    """A bad input (file, argument, query) described in one line.

    The CLI prints the message and exits 2; the batch runner records it in the row's result.
    """


class NoRouteError(VpcroError):
    """The destination cannot be reached from the origin on the network's directed segments."""
