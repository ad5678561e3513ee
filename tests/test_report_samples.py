"""The report's map trips (``vpcro.study.samples``): the trip where the CV's least-cost route,
the HEV's and the shortest route are three routes is found wherever the study has one."""

from __future__ import annotations

import numpy as np

from vpcro.core.network import build_network
from vpcro.study import make_cases, run_study, stats

LOW, AVERAGE, HEAVY = 0, 1, 2


def _routes(prefix: str, legs: list[tuple[float, int]]) -> tuple[list, list, list, list]:
    """Nodes ``{prefix}o`` and ``{prefix}t`` joined by one two-segment route per leg (its
    length and traffic class), through a node of its own."""
    names = [f"{prefix}o", f"{prefix}t", *(f"{prefix}{k}" for k in range(len(legs)))]
    tail, head, length, traffic = [], [], [], []
    for k, (mi, cls) in enumerate(legs):
        tail += [0, 2 + k]
        head += [2 + k, 1]
        length += [mi / 2, mi / 2]
        traffic += [cls, cls]
    return names, list(zip(tail, head)), length, traffic


def _network():
    """Two trips, apart.

    ``a``: 1 mi heavy (shortest) or 1.25 mi low. CV (16.4 heavy, 52.8 low mi/gal) takes the
    low road, saving 1 - 1.25 / 52.8 * 16.4 = 61.2 %; for the HEV (48.0 heavy, 59.7 low) the
    low road costs more (1.25 / 59.7 > 1 / 48), so its route is the shortest one.
    ``b``: 1 mi heavy (shortest), 1.2 mi average or 1.3 mi low. CV takes the low road
    (1.3 / 52.8 < 1.2 / 32.1 < 1 / 16.4), saving 59.6 %, less than on ``a``; HEV (69.5
    average mi/gal) the average one (1.2 / 69.5 < 1 / 48 < 1.3 / 59.7): three routes.
    """
    names, ids, lon, lat = [], [], [], []
    tail, head, length, traffic = [], [], [], []
    for row, (prefix, legs) in enumerate((("a", [(1.0, HEAVY), (1.25, LOW)]),
                                          ("b", [(1.0, HEAVY), (1.2, AVERAGE), (1.3, LOW)]))):
        n, segs, mi, cls = _routes(prefix, legs)
        base = len(names)
        names += n
        lon += [0.0, 0.02] + [0.01] * len(legs)
        lat += [row * 1.0] * 2 + [row * 1.0 + 0.005 * (k - 1) for k in range(len(legs))]
        tail += [base + u for u, _ in segs]
        head += [base + v for _, v in segs]
        length += mi
        traffic += cls
    return build_network(names, np.array(lon), np.array(lat), tail=tail, head=head,
                         length_mi=length, traffic=traffic)


def test_three_way_trip_is_found_behind_larger_cv_savings(library, monkeypatch):
    """With room for one candidate, the CV's largest saving (trip ``a``, where the HEV drives
    the shortest route) must not take it: the map trip is ``b``, whose three routes differ."""
    monkeypatch.setattr(stats, "CANDIDATES", 1)
    net = _network()
    res = run_study(net, make_cases([library["CV"], library["HEV"]], [0.9], []))
    # Trip a's saving is the larger one (the old candidates' only pick).
    assert res.summary.vehicles["CV"][0.9].vs_shortest_distance.max_saving_pct > 61.0
    sample = res.samples.get("cv_hev")
    assert sample is not None, "no CV/HEV map trip although trip b has one"
    assert (sample.origin, sample.destination) == ("bo", "bt")
    routes = [tuple(r.nodes) for r in sample.routes.values()]
    assert len(set(routes)) == 3
    assert routes == [("bo", "b0", "bt"), ("bo", "b2", "bt"), ("bo", "b1", "bt")]
