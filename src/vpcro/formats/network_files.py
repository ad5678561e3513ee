"""Network files in either format: GeoJSON (``formats.geojson``, the interchange format) or a
binary network folder (``formats.binary``, mapped at load), told apart by what the path is.

Every command, the service and ``vpcro.load_network`` read networks through here: a folder is a
binary network, anything else a GeoJSON file or a shipped network's name. Writers choose by the
output's suffix: ``.vpcro`` writes the binary format, anything else GeoJSON.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from ..core.network import Network
from . import binary, geojson


def load_network(path: str | Path | None = None, *, period: str | None = None) -> Network:
    """Load a network in either format (see ``geojson.load_network`` for ``path`` and
    ``period``; a folder is a binary network, mapped rather than parsed).

    Raises
    ------
    VpcroError
        As ``geojson.load_network`` and ``binary.load_binary_network``: one line naming the
        file.
    """
    resolved = geojson.resolve_network_path(path)
    if binary.is_binary_network(resolved):
        return binary.load_binary_network(resolved, period=period)
    return geojson.load_network(resolved, period=period)


def load_network_document(path: str | Path | None = None, *, period: str | None = None
                          ) -> tuple[dict[str, Any], Network]:
    """A network's GeoJSON document and the network, from either format (a binary network's
    document rebuilt from its columns).

    Raises
    ------
    VpcroError
        As :func:`load_network`.
    """
    resolved = geojson.resolve_network_path(path)
    if binary.is_binary_network(resolved):
        net = binary.load_binary_network(resolved, period=period)
        return binary.binary_document(resolved), net
    return geojson.load_network_document(resolved, period=period)


def is_binary_output(path: str | Path, fmt: str | None = None) -> bool:
    """Whether an output is to be written in the binary format: ``fmt`` (``"binary"`` or
    ``"geojson"``) if given, else its suffix (``.vpcro``)."""
    if fmt is not None:
        return fmt == "binary"
    return Path(path).suffix == binary.SUFFIX


def write_network(doc: Mapping[str, Any], path: str | Path, *, fmt: str | None = None,
                  net: Network | None = None) -> None:
    """Write a network document whole or not at all, as GeoJSON or as a binary folder (see
    :func:`is_binary_output`).

    Parameters
    ----------
    doc
        A network document.
    path
        The output.
    fmt
        ``"binary"`` or ``"geojson"``; None to go by the suffix.
    net
        The network built from ``doc`` in its default period, if the caller has it (the
        binary format holds the network's arrays too); built here otherwise.

    Raises
    ------
    VpcroError
        For a document that is not a valid network (binary) or an output that cannot be
        written.
    """
    if not is_binary_output(path, fmt):
        geojson.write_network_document(dict(doc), path)
        return
    if net is None:
        net = geojson.network_from_geojson(doc, source=str(path))
    binary.write_binary_network(doc, net, path)
