"""Snapping a position to the nearest node, and the tree cache the batch and the service share."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import vpcro
from vpcro._geo import geod
from vpcro.core.network import build_network
from vpcro.core.search import TreeCache, tree

CITY = vpcro.load_network()


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 60),
       lat0=st.floats(-70, 70), span=st.sampled_from([0.001, 0.05, 2.0]))
def test_nearest_node_is_the_nearest(seed, n, lat0, span):
    rng = np.random.default_rng(seed)
    lon = rng.uniform(-span, span, n) + 10.0
    lat = rng.uniform(-span, span, n) + lat0
    net = build_network(list(range(n)), lon, lat, tail=[], head=[], length_mi=[], traffic=[])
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
