"""The one exception type vpcro raises for bad input, and its kinds, each with a machine code."""

from __future__ import annotations

from typing import TypeVar

T = TypeVar("T")


class VpcroError(ValueError):
    """A bad input (file, argument, query) described in one line.

    The CLI prints the message and exits 2; the batch runner records it in the row's result; the
    service answers with ``code`` and the message. Subclasses name the kinds a caller may want to
    tell apart.
    """

    #: What kind of bad input this is, for machines (the service's ``error`` field).
    code = "invalid_request"


class NoRouteError(VpcroError):
    """The destination cannot be reached from the origin on the network's directed segments."""

    code = "no_route"


class UnknownNodeError(VpcroError):
    """A node id the network does not have."""

    code = "unknown_node"


class TooFarError(VpcroError):
    """A position farther from every node of the network than the snap limit."""

    code = "too_far"


class UnknownVehicleError(VpcroError):
    """A vehicle name the vehicle library does not have."""

    code = "unknown_vehicle"


class InvalidVehicleError(VpcroError):
    """A vehicle given by its fields that does not make a valid vehicle."""

    code = "invalid_vehicle"


def raised(found: T | VpcroError) -> T:
    """``found``, raised when it is an error: one query's answer from a function that answers
    many at once and returns each query's error in its place."""
    if isinstance(found, VpcroError):
        raise found
    return found
