"""The study's compared traffic periods: which other periods of a network are studied beside the
main one, and from which origins (the policy ``vpcro study`` follows by default)."""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from .._errors import VpcroError
from ..core.network import Network
from ..formats.geojson import network_from_geojson
from ..formats.network_files import load_network
from .run import pick_origins

#: The compared periods' origins by default: this share of the nodes, at least COMPARE_MIN.
COMPARE_SHARE = 0.05
COMPARE_MIN = 100


def period_names(net: Network, names: Sequence[str] | None = None) -> list[str]:
    """The periods compared with the one ``net`` is at: ``names`` (checked), or by default
    every period of the network but the studied one.

    Raises
    ------
    VpcroError
        When the network has no period of one of ``names``.
    """
    known = [p["name"] for p in (net.metadata.get("traffic_periods") or [])]
    studied = (net.metadata.get("period") or {}).get("name")
    if names is None:
        return [n for n in known if n != studied]
    for name in names:
        if name not in known:
            listed = ", ".join(known) if known else "none: the network has no traffic periods"
            raise VpcroError(f"--compare-periods: {net.source} has no traffic period {name!r} "
                             f"(its periods: {listed})")
    return [n for n in dict.fromkeys(names) if n != studied]


def compare_origins(net: Network, chosen: np.ndarray, count: int | None = None,
                    seed: int | None = 0) -> np.ndarray:
    """The origins of the compared periods: a seeded sample of ``count`` nodes (by default
    ``COMPARE_SHARE`` of them, at least ``COMPARE_MIN``), never more than the study's own
    ``chosen`` origins, which are taken whole when the sample would not be smaller."""
    n = min(net.n_nodes, count or max(COMPARE_MIN, round(COMPARE_SHARE * net.n_nodes)),
            len(chosen))
    return pick_origins(net, n, seed) if n < len(chosen) else np.asarray(chosen)


def compared_periods(doc: Mapping[str, Any] | None, net: Network, chosen: np.ndarray, *,
                     names: Sequence[str] | None = None, count: int | None = None,
                     seed: int | None = 0) -> dict[str, tuple[Network, np.ndarray]]:
    """The other periods to study beside ``net``, as ``run_and_write_study``'s ``periods``.

    Parameters
    ----------
    doc : mapping or None
        The network's GeoJSON document (``formats.geojson.load_network_document``): each
        period is the same document with other traffic classes; None to load each period
        from ``net.source`` (a binary network, whose periods are arrays of its own).
    net : Network
        The studied network, at its period.
    chosen : numpy.ndarray
        The study's origins.
    names, count, seed
        As for ``period_names`` and ``compare_origins``.

    Returns
    -------
    dict of str to (Network, numpy.ndarray)
        Period name -> (the network at that period, its origins).
    """
    others = period_names(net, names)
    sample = compare_origins(net, chosen, count, seed)
    return {name: (network_from_geojson(doc, source=net.source, period=name) if doc is not None
                   else load_network(net.source, period=name), sample)
            for name in others}
