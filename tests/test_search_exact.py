"""Exactness: every tree equals brute-force enumeration of simple paths on random small networks.

The brute force prices each simple path with its own literal reading of model.md (a loop over
segments carrying the remaining battery energy), independent of ``costs`` and ``pricing``.
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import vpcro
from vpcro.core.network import build_network
from vpcro.core.pricing import price_route
from vpcro.core.traffic import SPEED_MPH

SOCS = [0.9, 0.6, 0.4, 0.32, 0.2]
PRICES = [vpcro.Prices(), vpcro.Prices(electricity_usd_per_kwh=0.60)]


@st.composite
def networks(draw):
    """A random directed network of 2-7 nodes; parallel segments and two-way pairs allowed."""
    n = draw(st.integers(2, 7))
    pairs = [(u, v) for u in range(n) for v in range(n) if u != v]
    chosen = draw(st.lists(st.sampled_from(pairs), min_size=1, max_size=min(len(pairs) + 3, 18)))
    lengths = draw(st.lists(st.floats(0.05, 4.0), min_size=len(chosen), max_size=len(chosen)))
    classes = draw(st.lists(st.integers(0, 2), min_size=len(chosen), max_size=len(chosen)))
    tail = [u for u, _ in chosen]
    head = [v for _, v in chosen]
    ids = [f"n{i}" for i in range(n)]
    net = build_network(ids, np.linspace(0, 0.01, n), np.zeros(n), tail=tail, head=head,
                        length_mi=lengths, traffic=classes)
    origin = draw(st.integers(0, n - 1))
    return net, origin


def literal_cost(net, segs, vehicle, soc, prices):
    """(cost, kWh, feasible) of a route by model.md's rules, one segment at a time."""
    e_rem = vehicle.battery_kwh * max(0.0, soc - vehicle.target_soc)
    cost = kwh_total = 0.0
    for s in segs:
        d = float(net.length_mi[s])
        c = int(net.traffic[s])
        if vehicle.kind in ("conventional", "hybrid"):
            cost += prices.gasoline_usd_per_gal * d / vehicle.mi_per_gal[c]
        elif vehicle.kind == "battery electric":
            e = d / vehicle.mi_per_kwh[c]
            cost += prices.electricity_usd_per_kwh * e
            kwh_total += e
        else:
            e = d / vehicle.mi_per_kwh[c]
            if e_rem >= e:
                cost += prices.electricity_usd_per_kwh * e
                e_rem -= e
                kwh_total += e
            elif e_rem > 0:
                cost += (prices.electricity_usd_per_kwh * e_rem + prices.gasoline_usd_per_gal
                         * (d - vehicle.mi_per_kwh[c] * e_rem) / vehicle.mi_per_gal[c])
                kwh_total += e_rem
                e_rem = 0.0
            else:
                cost += prices.gasoline_usd_per_gal * d / vehicle.mi_per_gal[c]
    usable = vehicle.battery_kwh * max(0.0, soc - vehicle.target_soc)
    feasible = vehicle.kind != "battery electric" or kwh_total <= usable + 1e-12
    return cost, feasible


def simple_routes(net, origin, target):
    """Every simple path as a list of segments (each parallel segment choice separately)."""
    g = nx.MultiDiGraph()
    g.add_nodes_from(range(net.n_nodes))
    for s in range(net.n_segments):
        g.add_edge(int(net.tail[s]), int(net.head[s]), key=s)
    for path in nx.all_simple_edge_paths(g, origin, target):
        yield [key for _, _, key in path]


def check_tree(net, origin, t, value_of_route):
    for target in range(net.n_nodes):
        if target == origin:
            assert t.value[target] == 0.0
            continue
        values = [value_of_route(r) for r in simple_routes(net, origin, target)]
        if not values:
            assert not t.reachable(target)
            continue
        best = min(values)
        assert math.isclose(t.value[target], best, rel_tol=1e-9, abs_tol=1e-15), (target, best)
        path = t.path(target)
        nodes = [origin, *net.head[path].tolist()]
        assert len(set(nodes)) == len(nodes), "a least-cost route is a simple path"
        assert nodes[-1] == target
        assert math.isclose(value_of_route(path.tolist()), best, rel_tol=1e-9, abs_tol=1e-15)


FAST = settings(max_examples=70, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@pytest.mark.parametrize("objective", ["distance", "time"])
@FAST
@given(case=networks())
def test_shortest_trees_are_exact(objective, case):
    net, origin = case
    weights = net.length_mi if objective == "distance" else net.length_mi / SPEED_MPH[net.traffic]
    t = vpcro.shortest_tree(net, origin, objective)
    check_tree(net, origin, t, lambda segs: float(sum(weights[s] for s in segs)))


@pytest.mark.parametrize("prices", PRICES, ids=["table4", "dear-electricity"])
@pytest.mark.parametrize("name", ["CV", "HEV", "PHEV20", "PHEV40", "PHEV60", "BEV100"])
@FAST
@given(case=networks(), soc=st.sampled_from(SOCS))
def test_least_cost_trees_are_exact(library, name, prices, case, soc):
    net, origin = case
    vehicle = library[name]
    t = vpcro.least_cost_tree(net, origin, vehicle, soc=soc, prices=prices)
    check_tree(net, origin, t, lambda segs: literal_cost(net, segs, vehicle, soc, prices)[0])
    for target in range(net.n_nodes):
        if t.reachable(target) and target != origin:
            r = price_route(net, t.path(target), vehicle, soc=soc, prices=prices)
            assert math.isclose(r.cost_usd, t.value[target], rel_tol=1e-9)
            if vehicle.kind == "battery electric":
                # The least-cost route is the least-energy one: infeasible only if all are.
                any_feasible = any(literal_cost(net, segs, vehicle, soc, prices)[1]
                                   for segs in simple_routes(net, origin, target))
                assert r.feasible == any_feasible


def phev_trap() -> vpcro.Network:
    """A network where the best PHEV route depends on the charge left at the start.

    o -> a -> t is 2 mi of heavy traffic, o -> b -> t 2.64 mi of low traffic. Heavy traffic costs
    a PHEV20 36% more electricity per mile than low traffic (1/4.2 against 1/5.7 kWh) but only
    28% more gasoline (1/45.7 against 1/58.6 gal), so on electricity the longer light route is
    cheaper (2.64/5.7 < 2/4.2 kWh) and on gasoline the short heavy one (2/45.7 < 2.64/58.6 gal).
    """
    return build_network(["o", "a", "b", "t"], [0, 1, 1, 2], [0, 1, -1, 0],
                         tail=[0, 1, 0, 2], head=[1, 3, 2, 3],
                         length_mi=[1.0, 1.0, 1.32, 1.32], traffic=[2, 2, 0, 0])


def test_phev_route_changes_with_soc(library):
    net = phev_trap()
    phev = library["PHEV20"]
    full = vpcro.route(net, "o", "t", phev, soc=0.9)
    empty = vpcro.route(net, "o", "t", phev, soc=0.3)
    assert 2.64 / 5.7 < 2 / 4.2 and 2 / 45.7 < 2.64 / 58.6
    assert full.nodes == ["o", "b", "t"]
    assert empty.nodes == ["o", "a", "t"]
    assert empty.electricity_kwh == 0.0


def test_cv_and_hev_prefer_different_routes(library):
    net = phev_trap()
    assert vpcro.route(net, "o", "t", "CV").nodes == ["o", "b", "t"]
    assert vpcro.route(net, "o", "t", "HEV").nodes == ["o", "a", "t"]
    # by hand: CV 2 mi heavy = 2/16.4 gal > 2.64 mi low = 2.64/52.8 gal; HEV 2/48 < 2.64/59.7
    assert 2 / 16.4 > 2.64 / 52.8 and 2 / 48.0 < 2.64 / 59.7


def test_parallel_segments_use_the_cheapest(library):
    # Two segments a -> b: 1 mi heavy and 1.2 mi low. CV takes the low one, distance the short one.
    net = build_network(["a", "b"], [0, 1], [0, 0], tail=[0, 0], head=[1, 1], length_mi=[1.0, 1.2],
                        traffic=[2, 0])
    cv = vpcro.route(net, "a", "b", "CV")
    short = vpcro.route(net, "a", "b", "CV", objective="distance")
    assert cv.distance_mi == 1.2 and short.distance_mi == 1.0
    assert cv.cost_usd == pytest.approx(2.75 * 1.2 / 52.8)


def test_unreachable_destination_raises(library):
    net = build_network(["a", "b"], [0, 1], [0, 0], tail=[0], head=[1], length_mi=[1.0],
                        traffic=[0])
    with pytest.raises(vpcro.NoRouteError, match="no route from 'b' to 'a'"):
        vpcro.route(net, "b", "a", "CV")


@FAST
@given(case=networks(), data=st.data())
def test_the_segment_between_two_nodes_is_the_lightest_of_their_parallel_ones(case, data):
    """Of the segments joining one ordered pair of nodes, the lightest (the first on a tie)."""
    from vpcro.core.cch import Weights

    net, _ = case
    weights = np.array(data.draw(st.lists(st.sampled_from([0.5, 1.0, 2.0]),
                                          min_size=net.n_segments, max_size=net.n_segments)))
    pairs: dict[tuple[int, int], list[int]] = {}
    for s in range(net.n_segments):
        pairs.setdefault((int(net.tail[s]), int(net.head[s])), []).append(s)
    plain = Weights.of(net, weights)
    for (u, v), segs in pairs.items():
        want = min(segs, key=lambda s: (weights[s], s))
        assert plain.segments(np.array([u, v])).tolist() == [want]


def test_searches_name_a_node_index_apart_from_a_node_id(worked_example, library):
    """``route`` and ``compare`` take node ids (``origin``); a tree search and a point query
    take node indices, and say so (``origin_index``)."""
    import inspect

    from vpcro.core import point, search

    net, cv = worked_example, library["CV"]
    for fn in (search.tree, search.shortest_tree, search.least_cost_tree,
               search.TreeCache.__call__, search.TreeCache.get, point.PointEngine.path):
        names = list(inspect.signature(fn).parameters)
        assert "origin_index" in names and "origin" not in names, fn.__qualname__
    for fn in (search.trees, search.weight_trees):
        names = list(inspect.signature(fn).parameters)
        assert "origin_indices" in names and "origins" not in names, fn.__qualname__
    assert "origin" in inspect.signature(vpcro.route).parameters  # a node id there
    a, d = net.node_index("A"), net.node_index("D")
    by_keyword = vpcro.least_cost_tree(net, origin_index=a, vehicle=cv)
    assert by_keyword.value[d] == vpcro.route(net, "A", "D", cv).cost_usd
    assert np.array_equal(search.TreeCache()(net, origin_index=a, objective="time").pred,
                          vpcro.shortest_tree(net, a, "time").pred)


@st.composite
def tolled_networks(draw):
    """A random network of ``networks`` whose segments may be tolled: by the rate, or by a toll
    of their own."""
    net, origin = draw(networks())
    m = net.n_segments
    toll = draw(st.lists(st.booleans(), min_size=m, max_size=m))
    own = draw(st.lists(st.one_of(st.just(math.nan), st.floats(0.0, 0.5)), min_size=m,
                        max_size=m))
    net = build_network(list(net.node_ids), net.lon, net.lat, tail=net.tail, head=net.head,
                        length_mi=net.length_mi, traffic=net.traffic, toll=toll, toll_usd=own)
    return net, origin


def literal_toll(net, segs, prices):
    """The tolls of a route by model.md's rule: a segment's own toll, else the rate per mile
    on a tolled segment."""
    total = 0.0
    for s in segs:
        if not net.toll[s]:
            continue
        own = float(net.toll_usd[s])
        total += own if not math.isnan(own) else prices.toll_rate_usd_per_mi * float(
            net.length_mi[s])
    return total


TOLL_PRICES = [vpcro.Prices(toll_rate_usd_per_mi=0.17),
               vpcro.Prices(electricity_usd_per_kwh=0.60, toll_rate_usd_per_mi=0.05),
               vpcro.Prices(toll_rate_usd_per_mi=2.0)]


@pytest.mark.parametrize("prices", TOLL_PRICES, ids=["porto", "dear-electricity", "dear-toll"])
@pytest.mark.parametrize("name", ["CV", "HEV", "PHEV20", "PHEV40", "BEV100"])
@FAST
@given(case=tolled_networks(), soc=st.sampled_from(SOCS))
def test_least_cost_trees_with_tolls_are_exact(library, name, prices, case, soc):
    net, origin = case
    vehicle = library[name]

    def money(segs):
        return literal_cost(net, segs, vehicle, soc, prices)[0] + literal_toll(net, segs, prices)

    t = vpcro.least_cost_tree(net, origin, vehicle, soc=soc, prices=prices)
    check_tree(net, origin, t, money)
    for target in range(net.n_nodes):
        if t.reachable(target) and target != origin:
            r = price_route(net, t.path(target), vehicle, soc=soc, prices=prices)
            assert math.isclose(r.cost_usd, t.value[target], rel_tol=1e-9)
            assert math.isclose(r.toll_usd, literal_toll(net, t.path(target), prices),
                                rel_tol=1e-9, abs_tol=1e-15)
            # The point query (the engine every route goes through) agrees with the tree.
            q = vpcro.route(net, net.node_ids[origin], net.node_ids[target], vehicle, soc=soc,
                            prices=prices)
            assert math.isclose(q.cost_usd, t.value[target], rel_tol=1e-9)


def toll_trap() -> vpcro.Network:
    """o -> t directly on a 1 mi tolled motorway, or by o -> a -> t, 1.3 mi untolled."""
    return build_network(["o", "a", "t"], [0, 1, 2], [0, 1, 0], tail=[0, 0, 1],
                         head=[2, 1, 2], length_mi=[1.0, 0.65, 0.65], traffic=[0, 0, 0],
                         toll=[True, False, False])


@pytest.mark.parametrize("name", ["CV", "PHEV20", "BEV100"])
def test_the_least_cost_route_avoids_a_toll_when_it_pays(library, name):
    net = toll_trap()
    vehicle = library[name]
    free = vpcro.route(net, "o", "t", vehicle)
    tolled = vpcro.route(net, "o", "t", vehicle, prices=vpcro.Prices(toll_rate_usd_per_mi=0.17))
    assert free.nodes == ["o", "t"] and free.toll_usd == 0.0
    assert tolled.nodes == ["o", "a", "t"] and tolled.toll_usd == 0.0
    # The shortest route keeps the motorway, and pays its toll in its cost.
    short = vpcro.route(net, "o", "t", vehicle, objective="distance",
                        prices=vpcro.Prices(toll_rate_usd_per_mi=0.17))
    assert short.nodes == ["o", "t"]
    assert short.toll_usd == pytest.approx(0.17)
    assert short.cost_usd == pytest.approx(free.cost_usd + 0.17)
    assert short.segment_rows()[0]["toll_usd"] == pytest.approx(0.17)
    assert short.to_dict()["toll_usd"] == pytest.approx(0.17)


@pytest.mark.parametrize("name", ["PHEV20", "PHEV40", "CV"])
@FAST
@given(case=tolled_networks(), soc=st.sampled_from(SOCS))
def test_trees_with_tolls_price_every_route_as_it_is_priced_alone(library, name, case, soc):
    """Every origin's trees at once, priced along their routes (``price_trees``, as the study
    prices them), against each route priced alone: a plug-in hybrid's routes with tolls may
    form no tree, and are summed along their labels."""
    from vpcro.study.pricing import price_trees
    from vpcro.core.search import trees

    net, _ = case
    vehicle = library[name]
    prices = vpcro.Prices(toll_rate_usd_per_mi=0.3)
    t = trees(net, range(net.n_nodes), "cost", vehicle=vehicle, soc=soc, prices=prices)
    priced = price_trees(t, vehicle, soc=soc, prices=prices)
    for row in range(net.n_nodes):
        one = t.tree(row)
        for target in range(net.n_nodes):
            if target == row or not one.reachable(target):
                continue
            r = price_route(net, one.path(target), vehicle, soc=soc, prices=prices)
            assert math.isclose(priced["cost_usd"][row, target], r.cost_usd, rel_tol=1e-9)
            assert math.isclose(priced["cost_usd"][row, target], t.value[row, target],
                                rel_tol=1e-9)
            assert math.isclose(priced["toll_usd"][row, target], r.toll_usd, rel_tol=1e-9,
                                abs_tol=1e-15)
            assert math.isclose(priced["distance_mi"][row, target], r.distance_mi,
                                rel_tol=1e-9)


def test_a_plug_in_hybrids_routes_with_tolls_that_form_no_tree_are_exact(library):
    """Random tolled networks (seeded) until the least-cost routes of some origin form no
    tree (the cheaper way to a node leaves less energy for the rest of another node's route),
    then each route against brute force and against ``price_trees``."""
    from vpcro.study.pricing import price_trees
    from vpcro.core.search import trees

    vehicle = library["PHEV20"]
    prices = vpcro.Prices(toll_rate_usd_per_mi=0.3)
    rng = np.random.default_rng(1)
    found = 0
    for _ in range(3000):
        n, m = int(rng.integers(3, 8)), int(rng.integers(3, 18))
        tail = rng.integers(0, n, m)
        head = (tail + rng.integers(1, n, m)) % n
        net = build_network([f"n{i}" for i in range(n)], np.linspace(0, 0.01, n), np.zeros(n),
                            tail=tail, head=head, length_mi=rng.uniform(0.05, 4, m),
                            traffic=rng.integers(0, 3, m), toll=rng.random(m) < 0.5)
        soc = float(rng.choice([0.9, 0.6, 0.4, 0.32]))
        t = trees(net, range(n), "cost", vehicle=vehicle, soc=soc, prices=prices)
        if t.labels is None:
            continue
        found += 1
        priced = price_trees(t, vehicle, soc=soc, prices=prices)
        for row in range(n):
            check_tree(net, row, t.tree(row), lambda segs: literal_cost(
                net, segs, vehicle, soc, prices)[0] + literal_toll(net, segs, prices))
            for target in range(n):
                if target != row and t.tree(row).reachable(target):
                    assert math.isclose(priced["cost_usd"][row, target], t.value[row, target],
                                        rel_tol=1e-9)
        if found == 5:
            break
    assert found == 5
