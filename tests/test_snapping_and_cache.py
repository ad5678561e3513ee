"""Snapping a position to the nearest node, and the tree cache the batch and the service share."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import vpcro
from vpcro._geo import geod
from vpcro.core import search
from vpcro.core.network import build_network
from vpcro.core.search import TreeCache, tree

CITY = vpcro.load_network("helsinki")


def grid_network(side: int, seed: int = 0):
    """A ``side`` x ``side`` grid of two-way streets, random lengths and traffic (fast to build:
    40,000 nodes in about 0.1 s)."""
    rng = np.random.default_rng(seed)
    n = side * side
    rows, cols = np.divmod(np.arange(n), side)
    idx = np.arange(n).reshape(side, side)
    a, b = idx[:, :-1].ravel(), idx[:, 1:].ravel()
    c, d = idx[:-1, :].ravel(), idx[1:, :].ravel()
    tail, head = np.concatenate([a, b, c, d]), np.concatenate([b, a, d, c])
    return build_network(list(range(n)), 24.9 + cols * 0.001, 60.1 + rows * 0.0005,
                         tail=tail, head=head, length_mi=rng.uniform(0.03, 0.08, len(tail)),
                         traffic=rng.integers(0, 3, len(tail)), metadata={"name": f"grid{side}"})


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 60),
       lat0=st.floats(-70, 70), span=st.sampled_from([0.001, 0.05, 2.0]))
def test_nearest_node_is_the_nearest(seed, n, lat0, span):
    rng = np.random.default_rng(seed)
    lon = rng.uniform(-span, span, n) + 10.0
    lat = rng.uniform(-span, span, n) + lat0
    # one segment, since a network without any is refused; snapping looks at nodes only
    net = build_network(list(range(n)), lon, lat, tail=[0], head=[0], length_mi=[1.0],
                        traffic=[0])
    qlon, qlat = rng.uniform(10 - 2 * span, 10 + 2 * span), rng.uniform(lat0 - 2 * span,
                                                                         lat0 + 2 * span)
    idx, metres = net.nearest_node(qlon, qlat)
    _, _, every = geod().inv(np.full(n, qlon), np.full(n, qlat), lon, lat)
    # The index ranks on the sphere and reports on the ellipsoid: a near tie may go either way.
    assert metres == pytest.approx(every[idx], rel=1e-9, abs=1e-6)
    assert metres <= every.min() * (1 + 5e-3) + 1e-6


def _vehicle(library, name, soc_scale=1.0):
    # A fresh object every call, as a service request's inline vehicle is.
    base = library[name]
    return vpcro.Vehicle(name="fresh", kind=base.kind, mi_per_gal=base.mi_per_gal,
                         mi_per_kwh=None if base.mi_per_kwh is None else base.mi_per_kwh * soc_scale,
                         battery_kwh=base.battery_kwh, target_soc=base.target_soc)


def test_cached_trees_equal_fresh_ones(library):
    cache = TreeCache(size=64)
    rng = np.random.default_rng(3)
    names = list(library)
    for _ in range(300):
        origin = int(rng.integers(CITY.n_nodes))
        objective = str(rng.choice(["distance", "time", "cost"]))
        v = _vehicle(library, str(rng.choice(names)), float(rng.choice([1.0, 0.5])))
        soc = float(rng.choice([0.2, 0.4, 0.9]))
        prices = vpcro.Prices(float(rng.choice([0.114, 0.6])), 2.75)
        got = cache(CITY, origin, objective, vehicle=v, soc=soc, prices=prices)
        want = tree(CITY, origin, objective, vehicle=v, soc=soc, prices=prices)
        assert np.array_equal(got.value, want.value, equal_nan=True)
        del v  # freed at once (reference counting): its id may be reused by the next one


def test_a_new_vehicle_never_gets_an_old_ones_tree(library):
    cache = TreeCache(size=64)
    o = int(np.argmin(CITY.lon))
    for name in ["CV", "BEV100", "PHEV20", "HEV", "CV", "PHEV60", "BEV100"] * 3:
        v = _vehicle(library, name)  # likely at the address of the one freed just before
        got = cache(CITY, o, "cost", vehicle=v, soc=0.9)
        assert np.array_equal(got.value, tree(CITY, o, "cost", vehicle=v, soc=0.9).value), name
        del v


def test_cache_size_zero_keeps_nothing(library):
    cache = TreeCache(size=0)
    a = cache(CITY, 0, "distance")
    assert cache(CITY, 0, "distance") is not a


def _inline(library, factor: float) -> vpcro.Vehicle:
    base = library["PHEV20"]
    return vpcro.Vehicle(name="inline", kind=base.kind, mi_per_gal=base.mi_per_gal,
                         mi_per_kwh=base.mi_per_kwh * factor, battery_kwh=base.battery_kwh,
                         target_soc=base.target_soc)


def test_the_cache_is_bounded_in_bytes_not_count(library):
    net = grid_network(60)  # 3,600 nodes: a plug-in hybrid's cost tree is ~63 kB here
    one = TreeCache.tree_nbytes(tree(net, 0, "cost", vehicle=_inline(library, 1.0), soc=0.4))
    cache = TreeCache(None, max_bytes=8 * one)
    for k in range(60):  # each request's inline vehicle is new: each its own tree
        v = _inline(library, 1.0 + k / 100)
        got = cache(net, k, "cost", vehicle=v, soc=0.4)
        assert cache.nbytes <= cache.max_bytes
        assert cache(net, k, "cost", vehicle=v, soc=0.4) is got  # the newest is kept
    assert len(cache) == 8 and cache.nbytes == 8 * one
    # The trees' arrays are what is counted, with the entry's overhead.
    assert one == (search.ENTRY_OVERHEAD_BYTES
                   + net.n_nodes * (8 + 8 + 1))  # value, pred, electric
    huge = TreeCache(None, max_bytes=one - 1)
    huge(net, 0, "cost", vehicle=_inline(library, 1.0), soc=0.4)
    assert len(huge) == 0 and huge.nbytes == 0  # a tree larger than the bound is not kept


def test_threads_share_one_cache(library):
    net = grid_network(30)
    cache = TreeCache(None, max_bytes=20 * TreeCache.tree_nbytes(tree(net, 0, "distance")))
    failures = []

    def work(seed: int) -> None:
        rng = np.random.default_rng(seed)
        for _ in range(60):
            origin, objective = int(rng.integers(40)), str(rng.choice(["distance", "cost"]))
            v = _inline(library, float(rng.choice([1.0, 1.1])))
            got = cache(net, origin, objective, vehicle=v, soc=0.4)
            want = tree(net, origin, objective, vehicle=v, soc=0.4)
            if not np.array_equal(got.value, want.value):
                failures.append((origin, objective))

    threads = [threading.Thread(target=work, args=(s,)) for s in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert not failures
    kept = sum(TreeCache.tree_nbytes(t) for t in cache._trees.values())
    assert cache.nbytes == kept <= cache.max_bytes
