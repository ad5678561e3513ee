"""Placing a query's ends on the network: a node id, or a position snapped to the nearest node.

The CLI (``--from``/``--to``, batch rows) and the service (``origin``/``destination``) both
resolve their ends here, with the same snap limit and the same messages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Hashable

from .._checks import (
    LATITUDE_DEG,
    LONGITUDE_DEG,
    SNAP_DISTANCE_M,
    is_finite_number,
    shown,
)
from .._errors import TooFarError, UnknownNodeError, VpcroError
from .network import MAX_NODE_ID_CHARS, Network

#: A position farther than this from every node (metres) is refused rather than snapped.
DEFAULT_MAX_SNAP_M = 1000.0


@dataclass(frozen=True)
class Endpoint:
    """Where a query's end was placed on the network.

    Attributes
    ----------
    node
        The node's id.
    index
        The node's index.
    lon, lat
        The node's coordinates.
    snapped_m
        How far the given position is from the node, in metres; None when a node id was given.
    """

    node: Hashable
    index: int
    lon: float
    lat: float
    snapped_m: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """The endpoint as JSON-ready values.

        Returns
        -------
        dict
            ``node``, ``lon``, ``lat`` and ``snapped_m``.
        """
        return {"node": self.node, "lon": self.lon, "lat": self.lat, "snapped_m": self.snapped_m}


def resolve_endpoint(net: Network, value: Any, *, max_snap_m: float = DEFAULT_MAX_SNAP_M,
                     name: str = "endpoint") -> Endpoint:
    """Place a query's end on the network.

    Parameters
    ----------
    net
        The network.
    value
        A node id (a string that spells an integer id also matches it), a ``"lon,lat"`` string,
        or a ``(lon, lat)`` pair; a string is a node id first, a position only when no node has
        that id.
    max_snap_m
        The farthest a position may be from its nearest node, in metres
        (``_checks.SNAP_DISTANCE_M``).
    name
        What the end is called in messages (``origin``, ``destination``).

    Returns
    -------
    Endpoint

    Raises
    ------
    UnknownNodeError
        For a value that is neither a node id of ``net`` nor a position.
    TooFarError
        For a position farther than ``max_snap_m`` from every node (saying so when the two
        numbers look swapped).
    VpcroError
        For a position outside [-180, 180] x [-90, 90], or a ``max_snap_m`` outside its range.
    """
    SNAP_DISTANCE_M.check(max_snap_m, "max_snap_m")
    if isinstance(value, (tuple, list)):
        position = _pair(value)
    else:
        try:
            return _at(net, net.node_index(value), None)
        except UnknownNodeError:
            position = _text_position(value)
        if position is None:
            raise UnknownNodeError(f"{name}: unknown node {shown(value)} in {net.label} (give a "
                                   f"node id, or a position lon,lat)") from None
    lon, lat, (x, y) = position
    given = _written(value, x, y)
    if not _on_earth(lon, lat):
        raise VpcroError(f"{name}: {given}: lon,lat out of range"
                         f"{_swap_hint(net, value, position, max_snap_m)}")
    idx, metres = net.nearest_node(lon, lat)
    if metres > max_snap_m:
        raise TooFarError(f"{name}: {given} is {_distance(metres)} from the nearest node of "
                          f"{net.label} (at most {max_snap_m:g} m)"
                          f"{_swap_hint(net, value, position, max_snap_m)}")
    return _at(net, idx, metres)


# A position: lon, lat, and its two numbers as the caller wrote them (to write them back).
_Position = tuple[float, float, tuple[str, str]]


def _pair(value: tuple | list) -> _Position:
    if len(value) != 2 or not all(is_finite_number(x) for x in value):
        raise VpcroError(f"position {shown(value)} is not [lon, lat]")
    lon, lat = (float(x) for x in value)
    return lon, lat, (repr(lon), repr(lat))


def _text_position(value: Any) -> _Position | None:
    """``"lon,lat"`` read as a position, or None when ``value`` is not one (also when it is
    longer than any node id may be: no one writes a position's numbers to 200 digits)."""
    parts = value.split(",") if isinstance(value, str) and len(value) <= MAX_NODE_ID_CHARS else []
    try:
        lon, lat = (float(p) for p in parts)
    except ValueError:
        return None
    if not (math.isfinite(lon) and math.isfinite(lat)):
        return None
    return lon, lat, (parts[0].strip(), parts[1].strip())


def _on_earth(lon: float, lat: float) -> bool:
    return LONGITUDE_DEG.contains(lon) and LATITUDE_DEG.contains(lat)


def _swap_hint(net: Network, value: Any, position: _Position, max_snap_m: float) -> str:
    """A hint for a position given as lat,lon: what to write when swapping its two numbers
    lands within the snap limit, else nothing."""
    lon, lat, (x, y) = position
    if not _on_earth(lat, lon) or net.nearest_node(lat, lon)[1] > max_snap_m:
        return ""
    return f"; did you mean {_written(value, y, x)} (lat,lon swapped)?"


def _written(value: Any, x: str, y: str) -> str:
    """Two numbers as a position in the caller's notation: ``x,y`` text or an ``[x, y]`` pair."""
    return f"{x},{y}" if isinstance(value, str) else f"[{x}, {y}]"


def _at(net: Network, idx: int, metres: float | None) -> Endpoint:
    return Endpoint(node=net.node_ids[idx], index=idx, lon=float(net.lon[idx]),
                    lat=float(net.lat[idx]), snapped_m=metres)


def _distance(metres: float) -> str:
    return f"{metres:.0f} m" if metres < 10_000 else f"{metres / 1000:,.0f} km"
