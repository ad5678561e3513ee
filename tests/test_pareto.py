"""Money against time, exactly: the Pareto set, the least generalized cost and the cheapest route
at most X slower than the fastest, against brute force over every simple path of small random
networks (priced by model.md's literal rules, ``test_search_exact.literal_cost``), for every
powertrain, low charge and dear electricity included."""

from __future__ import annotations

import math
import random
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_search_exact import (TOLL_PRICES, literal_cost, literal_toll, networks, simple_routes,
                               tolled_networks)

import vpcro
from vpcro.core import pareto
from vpcro.core.costs import split_segment
from vpcro.core.network import build_network
from vpcro.core.pricing import price_route

TOL = 1e-9
DEAR = vpcro.Prices(electricity_usd_per_kwh=0.60)  # electricity dearer per mile than gasoline
PRICES = [vpcro.Prices(), DEAR]
#: (vehicle, SOC): every powertrain; a plug-in hybrid full, part-charged, at its target, with a
#: few hundredths of a kWh; a battery electric vehicle full and all but empty (often infeasible).
CASES = [("CV", 0.9), ("HEV", 0.9), ("PHEV20", 0.9), ("PHEV20", 0.35), ("PHEV20", 0.2),
         ("PHEV20", 0.302), ("BEV100", 0.9), ("BEV100", 0.305)]
QUICK = settings(max_examples=25, deadline=None,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def brute(net, origin, target, vehicle, soc, prices):
    """(money, time, feasible, segments) of every simple route, by the literal rules."""
    out = []
    for segs in simple_routes(net, origin, target):
        cost, feasible = literal_cost(net, segs, vehicle, soc, prices)
        out.append((cost, float(sum(net.time_h[s] for s in segs)), feasible, segs))
    return out


def beats(a, b) -> bool:
    """Whether point ``a`` (money, time) beats ``b`` by more than the tolerance."""
    no_worse = a[0] <= b[0] * (1 + TOL) + 1e-15 and a[1] <= b[1] * (1 + TOL) + 1e-15
    better = a[0] < b[0] * (1 - TOL) - 1e-15 or a[1] < b[1] * (1 - TOL) - 1e-15
    return no_worse and better


def matches(a, b) -> bool:
    """Whether ``a`` is as good as ``b`` in both, within the tolerance."""
    return a[0] <= b[0] * (1 + TOL) + 1e-15 and a[1] <= b[1] * (1 + TOL) + 1e-15


def check_route(net, r, vehicle, soc, prices):
    """A returned route is a simple path whose figures are what pricing and the literal rules
    give it."""
    nodes = r.nodes
    assert len(set(nodes)) == len(nodes), "a Pareto route is a simple path"
    again = price_route(net, r.segments, vehicle, soc=soc, prices=prices)
    assert (again.cost_usd, again.time_h, again.feasible) == (r.cost_usd, r.time_h, r.feasible)
    cost, _ = literal_cost(net, r.segments.tolist(), vehicle, soc, prices)
    assert math.isclose(r.cost_usd, cost, rel_tol=TOL, abs_tol=1e-15)


def check_front(s, feasible) -> None:
    """A whole Pareto set (feasible) is the front of the brute-force points ``feasible``: each
    of its points unbeaten, each of theirs matched, none two within the tolerance."""
    mine = [(r.cost_usd, r.time_h) for r in s.routes]
    assert mine == [(c, t) for c, t, _ in s.points]  # the search's sums are the prices'
    assert s.feasible and all(r.feasible for r in s.routes)
    assert mine == sorted(mine) and all(a[1] > b[1] for a, b in zip(mine, mine[1:]))
    for p in mine:
        assert not any(beats(q, p) for q in feasible), (p, "is beaten")
    for q in feasible:
        assert any(matches(p, q) for p in mine), (q, "is not matched")
    assert not any(matches(a, b) for a in mine for b in mine if a is not b)


@pytest.mark.parametrize("prices", PRICES, ids=["table4", "dear-electricity"])
@pytest.mark.parametrize("name,soc", CASES)
@QUICK
@given(case=networks())
def test_the_pareto_set_is_that_of_all_simple_paths(library, name, soc, prices, case):
    net, origin = case
    vehicle = library[name]
    for target in range(net.n_nodes):
        if target == origin:
            continue
        routes = brute(net, origin, target, vehicle, soc, prices)
        if not routes:
            with pytest.raises(vpcro.NoRouteError):
                pareto.pareto_routes(net, f"n{origin}", f"n{target}", vehicle, soc=soc,
                                     prices=prices)
            continue
        s = pareto.pareto_routes(net, f"n{origin}", f"n{target}", vehicle, soc=soc,
                                 prices=prices, max_routes=None)
        assert not s.truncated and s.size == len(s.routes)
        for r in s.routes:
            check_route(net, r, vehicle, soc, prices)
        feasible = [(c, t) for c, t, ok, _ in routes if ok]
        if not feasible:  # a battery electric vehicle beyond its charge on every route
            assert not s.feasible and len(s.routes) == 1 and not s.routes[0].feasible
            assert math.isclose(s.routes[0].cost_usd, min(c for c, _, _, _ in routes),
                                rel_tol=TOL)
            continue
        check_front(s, feasible)


@pytest.mark.parametrize("prices", PRICES, ids=["table4", "dear-electricity"])
@pytest.mark.parametrize("name,soc", CASES)
@QUICK
@given(case=networks(), value=st.sampled_from([0.0, 0.05, 0.3, 2.0, 15.0, 60.0, 900.0]))
def test_the_least_generalized_cost_is_that_of_all_simple_paths(library, name, soc, prices,
                                                               case, value):
    net, origin = case
    vehicle = library[name]
    for target in range(net.n_nodes):
        routes = brute(net, origin, target, vehicle, soc, prices) if target != origin else []
        if not routes:
            continue
        r = pareto.value_of_time_route(net, f"n{origin}", f"n{target}", vehicle, soc=soc,
                                       prices=prices, value_of_time=value)
        check_route(net, r, vehicle, soc, prices)
        feasible = [c + value * t for c, t, ok, _ in routes if ok]
        if not feasible:
            assert not r.feasible
            assert math.isclose(r.cost_usd, min(c for c, *_ in routes), rel_tol=TOL)
            continue
        assert r.feasible
        best = min(feasible)
        assert math.isclose(r.cost_usd + value * r.time_h, best, rel_tol=TOL, abs_tol=1e-15)
        # On the Pareto set: no route beats it, and the set's own choice costs the same.
        s = pareto.pareto_routes(net, f"n{origin}", f"n{target}", vehicle, soc=soc,
                                 prices=prices, max_routes=2)
        point = (r.cost_usd, r.time_h)
        assert not any(beats((c, t), point) for c, t, ok, _ in routes if ok)
        assert any(matches(p, point) and matches(point, p) for p in
                   ((c, t) for c, t, _ in s.points))
        picked = s.for_value_of_time(value)
        assert math.isclose(picked.cost_usd + value * picked.time_h, best, rel_tol=TOL,
                            abs_tol=1e-15)
        if value == 0.0:
            plain = vpcro.route(net, f"n{origin}", f"n{target}", vehicle, soc=soc,
                                prices=prices)
            assert math.isclose(r.cost_usd, plain.cost_usd, rel_tol=TOL)


def check_within(r, feasible, kind: str, x: float) -> float:
    """Route ``r`` is the cheapest of the brute-force points ``feasible`` (money, time) within
    ``x`` minutes or percent (``kind``) of their fastest; that money."""
    fastest = min(t for _, t in feasible)
    most = fastest + x / 60.0 if kind == "extra_minutes" else fastest * (1 + x / 100.0)
    best = min(c for c, t in feasible if t <= most * (1 + TOL))
    assert r.feasible and r.time_h <= most * (1 + TOL)
    assert math.isclose(r.cost_usd, best, rel_tol=TOL, abs_tol=1e-15)
    return best


@pytest.mark.parametrize("prices", PRICES, ids=["table4", "dear-electricity"])
@pytest.mark.parametrize("name,soc", CASES)
@QUICK
@given(case=networks(), limit=st.sampled_from([("extra_minutes", 0.0), ("extra_minutes", 1.5),
                                               ("extra_minutes", 20.0), ("extra_percent", 10.0),
                                               ("extra_percent", 80.0)]))
def test_the_cheapest_route_within_a_time_limit_is_that_of_all_simple_paths(
        library, name, soc, prices, case, limit):
    net, origin = case
    vehicle = library[name]
    kind, x = limit
    for target in range(net.n_nodes):
        routes = brute(net, origin, target, vehicle, soc, prices) if target != origin else []
        if not routes:
            continue
        r = pareto.cheapest_within(net, f"n{origin}", f"n{target}", vehicle, soc=soc,
                                   prices=prices, **{kind: x})
        check_route(net, r, vehicle, soc, prices)
        feasible = [(c, t) for c, t, ok, _ in routes if ok]
        if not feasible:
            assert not r.feasible
            continue
        best = check_within(r, feasible, kind, x)
        s = pareto.pareto_routes(net, f"n{origin}", f"n{target}", vehicle, soc=soc,
                                 prices=prices, max_routes=2)
        assert math.isclose(s.within(**{kind: x}).cost_usd, best, rel_tol=TOL, abs_tol=1e-15)


def ladder(rungs: int) -> vpcro.Network:
    """``rungs`` routes from ``s`` to ``t`` through ``m0``, ``m1``, ...: route ``k`` drives
    ``0.4 - 0.01 k`` miles of heavy traffic and ``1 + sum of steps`` miles of low traffic, each
    step between 3.5 and 6.5 times the heavy mile it replaces, so that for a conventional car
    (a low mile costs 0.31 of a heavy one in money, 0.15 in time) each route is dearer and
    quicker than the last: ``rungs`` Pareto points, not all on the set's convex hull."""
    tail, head, length, traffic = [], [], [], []
    ids = ["s", "t"] + [f"m{k}" for k in range(rungs)]
    rng = random.Random(7)
    low = 1.0
    for k in range(rungs):
        m = 2 + k
        tail += [0, m]
        head += [m, 1]
        length += [low, 0.4 - 0.01 * k]
        traffic += [0, 2]
        low += 0.01 * rng.uniform(3.5, 6.5)
    n = len(ids)
    return build_network(ids, np.linspace(0, 0.01, n), np.zeros(n), tail=tail, head=head,
                         length_mi=length, traffic=traffic)


def test_a_thinned_set_keeps_the_cheapest_the_fastest_and_every_value_of_times_route(library):
    net = ladder(30)
    full = pareto.pareto_routes(net, "s", "t", "CV", max_routes=None)
    assert full.size == len(full.routes) > 8
    thin = pareto.pareto_routes(net, "s", "t", "CV", max_routes=8)
    assert len(thin.routes) == 8 and thin.size == full.size and thin.thinned
    assert thin.cheapest.cost_usd == full.cheapest.cost_usd
    assert thin.fastest.time_h == full.fastest.time_h
    kept = {(r.cost_usd, r.time_h) for r in thin.routes}
    for v in (0.0, 1.0, 5.0, 20.0, 100.0, 1e4):
        best = full.for_value_of_time(v)
        assert thin.for_value_of_time(v).cost_usd == best.cost_usd
        exact = pareto.value_of_time_route(net, "s", "t", "CV", value_of_time=v)
        assert math.isclose(exact.cost_usd + v * exact.time_h,
                            best.cost_usd + v * best.time_h, rel_tol=TOL)
        # The hull fits in 8 here: the slider's every answer is among the routes returned.
        assert (best.cost_usd, best.time_h) in kept


def test_thin_keeps_ends_and_hull_corners_then_spreads_in_time():
    # money ascending, time descending; 2 and 4 lie above the hull of the others
    points = [(1.0, 10.0), (2.0, 7.0), (2.9, 6.9), (4.0, 4.0), (5.5, 3.9), (7.0, 2.0),
              (9.0, 1.5), (12.0, 1.0)]
    assert pareto.thin(points, None) == list(range(8))
    assert pareto.thin(points, 8) == list(range(8))
    chosen = pareto.thin(points, 6)
    assert chosen == [0, 1, 3, 5, 6, 7]  # all hull corners
    two = pareto.thin(points, 2)
    assert two == [0, 7]
    three = pareto.thin(points, 3)
    assert three[0] == 0 and three[-1] == 7 and three[1] in (1, 3, 5, 6)


def test_a_label_cap_says_the_set_was_truncated(library):
    net = ladder(12)
    # Going on from ``t`` to ``x``, every route shares ``t``, which then holds one label per
    # Pareto point.
    n = net.n_nodes
    merged = build_network([*net.node_ids, "x"], np.linspace(0, 0.01, n + 1), np.zeros(n + 1),
                           tail=[*net.tail.tolist(), 1], head=[*net.head.tolist(), n],
                           length_mi=[*net.length_mi.tolist(), 0.5],
                           traffic=[*net.traffic.tolist(), 0])
    full = pareto.pareto_routes(merged, "s", "x", "CV", max_routes=None)
    assert not full.truncated and full.size == 12
    s = pareto.pareto_routes(merged, "s", "x", "CV", max_routes=None, max_labels_per_node=1)
    assert s.truncated and s.size < 12
    for r in s.routes:  # still real, priced routes
        again = price_route(merged, r.segments, library["CV"])
        assert (again.cost_usd, again.time_h) == (r.cost_usd, r.time_h)


def test_split_money_is_split_segment_priced(library):
    rng = np.random.default_rng(3)
    phev = library["PHEV20"]
    for prices in PRICES:
        for _ in range(300):
            c = int(rng.integers(0, 3))
            d = float(rng.uniform(0.01, 5.0))
            mu = float(phev.mi_per_kwh[c])
            left = float(rng.uniform(0.0, d / mu))
            kwh, gal = split_segment(np.array([d]), np.array([d]) / mu, mi_per_kwh=np.array([mu]),
                                     mi_per_gal=np.array([phev.mi_per_gal[c]]),
                                     energy_left=left)
            want = prices.electricity_usd_per_kwh * kwh + prices.gasoline_usd_per_gal * gal
            got = pareto.split_money(d, mu, float(phev.mi_per_gal[c]), left, prices)
            assert got == float(want[0])


def test_a_plug_in_hybrid_set_needs_its_energy_in_the_labels(library):
    """With electricity dearer per mile than gasoline, reaching ``m`` cheaply on gasoline would
    seem to beat reaching it on electricity, but the charge left then buys a dear
    continuation; plain (money, time) labels would lose a Pareto point here."""
    net = build_network(["o", "a", "b", "m", "t", "f"], np.linspace(0, 0.01, 6), np.zeros(6),
                        tail=[0, 1, 0, 2, 3, 3, 4], head=[1, 3, 2, 3, 4, 5, 5],
                        length_mi=[0.3, 0.3, 0.5, 0.5, 1.0, 1.0, 0.2],
                        traffic=[2, 2, 0, 0, 0, 2, 0])
    phev = library["PHEV20"]
    for prices in PRICES:
        for soc in (0.9, 0.35, 0.31):
            routes = brute(net, 0, 5, phev, soc, prices)
            s = pareto.pareto_routes(net, "o", "f", phev, soc=soc, prices=prices,
                                     max_routes=None)
            mine = [(r.cost_usd, r.time_h) for r in s.routes]
            for q in ((c, t) for c, t, _, _ in routes):
                assert any(matches(p, q) for p in mine)
                assert not any(beats(q, p) for p in mine)


def test_a_value_of_time_search_needs_the_energy_in_its_labels(library):
    """Reaching ``m`` by 2 mi of low traffic is quicker and, at 0.2 $/h, of lower generalized
    cost than by 1 mi of heavy traffic, but leaves 0.113 kWh less for the 10 mi after it, on
    which the battery runs out: each kWh more there displaces 0.15 $ of gasoline net, more than
    the 0.007 $ the quicker start saves. A label of lower generalized cost that has less energy
    left does not make the other unnecessary (model.md's rule, with ``s_down``)."""
    net = build_network(["o", "m", "t"], [0, 0.005, 0.01], [0, 0, 0], tail=[0, 0, 1],
                        head=[1, 1, 2], length_mi=[2.0, 1.0, 10.0], traffic=[0, 2, 0])
    phev = library["PHEV20"]
    soc = 0.3 + 1.0 / phev.battery_kwh  # 1 kWh usable
    r = pareto.value_of_time_route(net, "o", "t", phev, soc=soc, value_of_time=0.2)
    routes = brute(net, 0, 2, phev, soc, vpcro.Prices())
    best = min(routes, key=lambda x: x[0] + 0.2 * x[1])
    assert r.segments.tolist() == best[3] == [1, 2]
    assert r.cost_usd + 0.2 * r.time_h == pytest.approx(best[0] + 0.2 * best[1], rel=TOL)


@pytest.mark.parametrize("prices", [*PRICES, vpcro.Prices(electricity_usd_per_kwh=0.26)],
                         ids=["table4", "dear-electricity", "dear-in-town"])
@pytest.mark.parametrize("soc", [0.9, 0.35, 0.302])
@QUICK
@given(case=networks(), value=st.sampled_from([0.0, 0.3, 15.0, 900.0]))
def test_a_plug_in_hybrids_all_electric_answer_is_that_of_all_simple_paths(library, soc, prices,
                                                                          case, value):
    """Where the one additive query answers (``_all_electric_route``: its route all on
    electricity, each segment's cheaper mode electricity), the route is a least generalized
    cost route of all simple paths, and the label search it spares finds the same cost; the
    landmarks' kWh bound that skips the query is never above the least kWh."""
    net, origin = case
    phev = library["PHEV20"]
    for target in range(net.n_nodes):
        routes = brute(net, origin, target, phev, soc, prices) if target != origin else []
        if not routes:
            continue
        trip = pareto._trip(net, f"n{origin}", f"n{target}", phev, soc, prices, None)
        least_kwh = min(float(trip.weights.kwh[segs].sum()) for *_, segs in routes)
        assert pareto._least_kwh_bound(trip) <= least_kwh * (1 + TOL)
        r = pareto._all_electric_route(trip, value)
        if r is None:
            continue
        assert r.gasoline_gal == 0.0 and r.electricity_kwh <= trip.usable
        check_route(net, r, phev, soc, prices)
        best = min(c + value * t for c, t, _, _ in routes)
        assert math.isclose(r.cost_usd + value * r.time_h, best, rel_tol=TOL, abs_tol=1e-15)
        searched = pareto._plug_in_value_of_time(trip, value, pareto.DEFAULT_MAX_LABELS_PER_NODE)
        assert math.isclose(searched.cost_usd + value * searched.time_h, best, rel_tol=TOL,
                            abs_tol=1e-15)


def test_a_plug_in_hybrid_searches_labels_only_where_its_battery_or_prices_say_so(
        library, worked_example, monkeypatch):
    """On model.md's worked example the battery covers the trip at SOC 0.9: the additive query
    answers, no label search. At 0.35 the battery runs out on the way, and with electricity
    dearer per mile than gasoline in town (0.26 $/kWh: dearer on the heavy and average
    classes, not the low one) the cheaper mode of the town segments is gasoline: the label
    search answers both, as it does a trip with no charge to use (SOC 0.2). A trip on low
    traffic alone at 0.26 $/kWh is again one query."""
    net, phev = worked_example, library["PHEV20"]
    searched = []
    search = pareto._plug_in_value_of_time
    monkeypatch.setattr(pareto, "_plug_in_value_of_time",
                        lambda *a: searched.append(a[0].soc) or search(*a))
    in_town = vpcro.Prices(electricity_usd_per_kwh=0.26)
    for soc, prices, to, labels in [(0.9, vpcro.Prices(), "D", False),
                                    (0.35, vpcro.Prices(), "D", True),
                                    (0.2, vpcro.Prices(), "D", True),
                                    (0.9, in_town, "D", True), (0.9, in_town, "B", False)]:
        searched.clear()
        r = pareto.value_of_time_route(net, "A", to, phev, soc=soc, prices=prices,
                                       value_of_time=15.0)
        assert bool(searched) == labels, (soc, prices, to)
        plain = vpcro.route(net, "A", to, phev, soc=soc, prices=prices)
        assert (r.cost_usd, r.time_h) == (plain.cost_usd, plain.time_h)  # one route each


@pytest.mark.parametrize("soc", [0.9, 0.4])
def test_the_all_electric_answer_is_the_label_searchs_on_real_trips(library, soc, monkeypatch):
    """On Porto's main roads, with the hierarchy prepared and its metrics customized at once
    (so the additive query is answered on its customized metric, and the label search guided
    by the hierarchy's exact bounds): every answer, taken by the additive query or not, is the
    landmark-guided label search's route to the bit, and the additive query answers most
    trips at SOC 0.9."""
    from vpcro.core import point

    net = vpcro.load_network()
    vpcro.prepare(net, vehicles=[library["PHEV20"]])
    monkeypatch.setattr(point.engine(net), "customize_after", 0.0)
    rng = np.random.default_rng(7)
    ids, quick, trips = net.node_ids, 0, 0
    for value in (5.0, 15.0, 60.0):
        for _ in range(40):
            o, d = (ids[int(k)] for k in rng.integers(0, net.n_nodes, 2))
            if o == d:
                continue
            trip = pareto._trip(net, o, d, "PHEV20", soc, vpcro.Prices(), None)
            r = pareto.value_of_time_route(net, o, d, "PHEV20", soc=soc, value_of_time=value)
            old = pareto._plug_in_value_of_time(trip, value, pareto.DEFAULT_MAX_LABELS_PER_NODE)
            assert r.segments.tolist() == old.segments.tolist()
            assert (r.cost_usd, r.time_h) == (old.cost_usd, old.time_h)
            quick += pareto._all_electric_route(trip, value) is not None
            trips += 1
            assert pareto._generalized_metrics(trip, value) is not None
    if soc == 0.9:
        assert quick > trips / 2


@pytest.mark.parametrize("prices", [*PRICES, vpcro.Prices(electricity_usd_per_kwh=0.26),
                                    TOLL_PRICES[0]],
                         ids=["table4", "dear-electricity", "dear-in-town", "tolls"])
@pytest.mark.parametrize("soc", [0.9, 0.35, 0.302, 0.2])
@QUICK
@given(case=tolled_networks(), value=st.sampled_from([0.0, 0.3, 15.0, 900.0]))
def test_a_plug_in_hybrids_search_on_the_hierarchys_bounds_is_that_of_all_simple_paths(
        library, soc, prices, case, value):
    """The label search guided by each node's exact least weights to the destination on
    ``lower + v * hours`` and ``gas + v * hours`` (the two metrics customized on the
    network's hierarchy) finds a least generalized cost route of all simple paths, as the
    landmark-guided search does, reading the bounds only where it needs them."""
    from vpcro.core import cch

    net, origin = case
    phev = library["PHEV20"]
    hierarchy = cch.Hierarchy.build(net, np.random.default_rng(origin).permutation(net.n_nodes))
    for target in range(net.n_nodes):
        routes = tolled_brute(net, origin, target, phev, soc, prices) \
            if target != origin else []
        if not routes:
            continue
        trip = pareto._trip(net, f"n{origin}", f"n{target}", phev, soc, prices, None)
        w = trip.weights
        metrics = [hierarchy.metric(x + value * net.time_h) for x in (w.lower, w.gas)]
        r = pareto._plug_in_value_of_time(trip, value, pareto.DEFAULT_MAX_LABELS_PER_NODE,
                                          metrics)
        assert len(set(r.nodes)) == len(r.nodes)
        again = price_route(net, r.segments, phev, soc=soc, prices=prices)
        assert (again.cost_usd, again.time_h) == (r.cost_usd, r.time_h)
        best = min(c + value * t for c, t, *_ in routes)
        assert math.isclose(r.cost_usd + value * r.time_h, best, rel_tol=TOL, abs_tol=1e-15)
        old = pareto._plug_in_value_of_time(trip, value, pareto.DEFAULT_MAX_LABELS_PER_NODE)
        assert math.isclose(r.cost_usd + value * r.time_h, old.cost_usd + value * old.time_h,
                            rel_tol=TOL, abs_tol=1e-15)


@pytest.mark.parametrize("seed", range(4))
def test_the_hierarchys_bounds_are_the_least_weights_to_the_destination(seed):
    """``kernels.hierarchy_bounds``: every node's bound, made in any order, is its least
    weight to the destination (scipy's Dijkstra on the reversed network), for both metrics."""
    from scipy.sparse.csgraph import dijkstra

    from vpcro.core import cch

    net = random_network(seed)
    rng = np.random.default_rng(seed)
    hierarchy = cch.Hierarchy.build(net, rng.permutation(net.n_nodes))
    weights = [rng.uniform(0.0, 2.0, net.n_segments) for _ in range(2)]
    metrics = [hierarchy.metric(w) for w in weights]
    for d in rng.integers(0, net.n_nodes, 5).tolist():
        tree = pareto._hierarchy_bounds(net, metrics, d)
        a, b = np.full(net.n_nodes, np.nan), np.full(net.n_nodes, np.nan)
        for u in rng.permutation(net.n_nodes).tolist():
            pareto._kernels()._hierarchy_fill(tree, a, b, u, 1.0)
        for got, w in zip((a, b), weights):
            want = dijkstra(_reversed(net, w), indices=d)
            assert np.allclose(got, want, rtol=1e-12, atol=0.0)


def _reversed(net, weights):
    from scipy.sparse import csr_matrix

    # The lightest of parallel segments, as a shortest path takes it.
    order = np.lexsort((weights, net.tail, net.head))
    pair = net.head[order] * net.n_nodes + net.tail[order]
    keep = np.concatenate(([True], pair[1:] != pair[:-1]))
    o = order[keep]
    return csr_matrix((weights[o] + 1e-300, (net.head[o], net.tail[o])),
                      shape=(net.n_nodes, net.n_nodes))


@QUICK
@given(case=networks(), value=st.sampled_from([0.0, 3.0, 40.0]))
def test_a_value_of_times_metric_is_exact_on_trees_and_on_the_hierarchy(library, case, value):
    """``PointEngine.weighted_path``: a tree at first, the customized metric once it pays (here
    at once), the same least generalized cost either way."""
    from vpcro.core import cch, point

    if not cch.available():
        pytest.skip("the contraction hierarchy's library is not installed")
    net, origin = case
    cv = library["CV"]
    money = 2.75 * net.length_mi / cv.mi_per_gal[net.traffic]
    weights = money + value * net.time_h
    eager = point.PointEngine(net, customize_after=0.0)
    eager.prepare()
    lazy = point.PointEngine(net)
    for target in range(net.n_nodes):
        routes = list(simple_routes(net, origin, target)) if target != origin else []
        if not routes:
            continue
        best = min(float(weights[r].sum()) for r in routes)
        for eng in (eager, lazy):
            segs = eng.weighted_path(("test", value), lambda: weights, origin, target)
            assert math.isclose(float(weights[segs].sum()), best, rel_tol=1e-6)
    assert lazy.counts["hierarchy"] == 0 and eager.counts["tree"] == 0


def test_bad_arguments_are_one_line_errors(library, worked_example):
    net = worked_example
    for bad in (-1.0, math.nan, math.inf, "5", True, 1e9):
        with pytest.raises(vpcro.VpcroError, match="value_of_time"):
            pareto.value_of_time_route(net, "A", "D", "CV", value_of_time=bad)
    with pytest.raises(vpcro.VpcroError, match="exactly one of extra_minutes"):
        pareto.cheapest_within(net, "A", "D", "CV")
    with pytest.raises(vpcro.VpcroError, match="exactly one of extra_minutes"):
        pareto.cheapest_within(net, "A", "D", "CV", extra_minutes=1, extra_percent=1)
    with pytest.raises(vpcro.VpcroError, match="extra_percent"):
        pareto.cheapest_within(net, "A", "D", "CV", extra_percent=-5)
    for bad in (1, 0, 2.5, "3"):
        with pytest.raises(vpcro.VpcroError, match="max_routes"):
            pareto.pareto_routes(net, "A", "D", "CV", max_routes=bad)
    with pytest.raises(vpcro.VpcroError, match="max_labels_per_node"):
        pareto.pareto_routes(net, "A", "D", "CV", max_labels_per_node=0)
    with pytest.raises(vpcro.UnknownNodeError):
        pareto.pareto_routes(net, "A", "Z", "CV")
    with pytest.raises(vpcro.NoRouteError, match="no route from 'D' to 'A'"):
        pareto.pareto_routes(net, "D", "A", "CV")
    for e in (pareto.pareto_routes(net, "A", "A", "CV").routes[0],
              pareto.value_of_time_route(net, "A", "A", "CV", value_of_time=3),
              pareto.cheapest_within(net, "A", "A", "CV", extra_minutes=3)):
        assert e.nodes == ["A"] and e.cost_usd == 0.0


def test_the_worked_example_has_one_point(worked_example):
    s = pareto.pareto_routes(worked_example, "A", "D", "PHEV20", soc=0.35)
    assert s.size == 1
    assert s.cheapest.cost_usd == pytest.approx(0.19906, abs=1e-5)
    assert s.cheapest.time_h == pytest.approx(0.33649, abs=1e-5)


def test_on_the_default_network_the_ends_are_the_strategies_routes(library):
    net = vpcro.load_network()
    rng = np.random.default_rng(11)
    ids = net.node_ids
    for name, soc in (("CV", 0.9), ("PHEV20", 0.35), ("BEV100", 0.9)):
        for _ in range(4):
            o, d = (ids[int(k)] for k in rng.integers(0, net.n_nodes, 2))
            s = pareto.pareto_routes(net, o, d, name, soc=soc)
            c = vpcro.compare(net, o, d, name, soc=soc, objectives=("cost", "time"))
            assert not s.truncated
            if not c.routes["cost"].feasible:
                assert not s.feasible
                continue
            assert math.isclose(s.cheapest.cost_usd, c.routes["cost"].cost_usd, rel_tol=1e-9)
            if c.routes["time"].feasible:
                assert math.isclose(s.fastest.time_h, c.routes["time"].time_h, rel_tol=1e-9)
            pts = [(r.cost_usd, r.time_h) for r in s.routes]
            assert not any(beats(a, b) for a in pts for b in pts)
            v = pareto.value_of_time_route(net, o, d, name, soc=soc, value_of_time=20.0)
            picked = s.for_value_of_time(20.0)
            assert math.isclose(v.cost_usd + 20 * v.time_h,
                                picked.cost_usd + 20 * picked.time_h, rel_tol=1e-9)


TOLLED_CASES = [("CV", 0.9), ("HEV", 0.9), ("PHEV20", 0.9), ("PHEV20", 0.35), ("PHEV20", 0.302)]


def literal_money(net, segs, vehicle, soc, prices):
    """A route's energy cost by the literal rules plus its tolls (a segment's own, else the
    rate per mile on a tolled segment)."""
    cost, _ = literal_cost(net, segs, vehicle, soc, prices)
    for s in segs:
        if net.toll[s]:
            own = float(net.toll_usd[s])
            cost += own if not math.isnan(own) else prices.toll_rate_usd_per_mi * float(
                net.length_mi[s])
    return cost


@pytest.mark.parametrize("name,soc", TOLLED_CASES)
@QUICK
@given(case=tolled_networks(), value=st.sampled_from([0.0, 3.0, 40.0]))
def test_with_tolls_the_pareto_set_and_value_of_time_are_those_of_all_simple_paths(
        library, name, soc, case, value):
    """Tolls are part of every route's money: the set the search finds is the brute-force set
    of money (tolls included) and time, and its sums are the prices' to the bit."""
    net, origin = case
    vehicle = library[name]
    prices = vpcro.Prices(toll_rate_usd_per_mi=0.4)
    for target in range(net.n_nodes):
        if target == origin:
            continue
        routes = [(literal_money(net, segs, vehicle, soc, prices),
                   float(sum(net.time_h[s] for s in segs))) for segs in
                  simple_routes(net, origin, target)]
        if not routes:
            continue
        s = pareto.pareto_routes(net, f"n{origin}", f"n{target}", vehicle, soc=soc,
                                 prices=prices, max_routes=None)
        mine = [(r.cost_usd, r.time_h) for r in s.routes]
        assert mine == [(c, t) for c, t, _ in s.points]
        for p in mine:
            assert not any(beats(q, p) for q in routes), (p, "is beaten")
        for q in routes:
            assert any(matches(p, q) for p in mine), (q, "is not matched")
        best = min(c + value * t for c, t in routes)
        r = pareto.value_of_time_route(net, f"n{origin}", f"n{target}", vehicle, soc=soc,
                                       prices=prices, value_of_time=value)
        assert math.isclose(r.cost_usd + value * r.time_h, best, rel_tol=TOL, abs_tol=1e-12)


#: A battery electric vehicle where tolls cost something: full, and at charges where a toll
#: route within the charge competes with a cheaper detour beyond it.
TOLLED_SOCS = [0.9, 0.305, 0.31]


def tolled_brute(net, origin, target, vehicle, soc, prices):
    """(money, time, feasible, segments, kWh) of every simple route by the literal rules, its
    tolls included."""
    out = []
    for c, t, ok, segs in brute(net, origin, target, vehicle, soc, prices):
        kwh = sum(float(net.length_mi[s]) / vehicle.mi_per_kwh[int(net.traffic[s])]
                  for s in segs)
        out.append((c + literal_toll(net, segs, prices), t, ok, segs, kwh))
    return out


def tolled_trips(net, origin, vehicle, soc, prices):
    """Every destination reachable from ``origin`` and its ``tolled_brute`` routes."""
    for target in range(net.n_nodes):
        routes = tolled_brute(net, origin, target, vehicle, soc, prices) \
            if target != origin else []
        if routes:
            yield target, routes


def check_tolled_route(net, r, vehicle, soc, prices, routes):
    """A returned route is a simple path priced as pricing and the literal rules price it; with
    no route within the charge, it is the least-energy route, not feasible."""
    assert len(set(r.nodes)) == len(r.nodes), "a route is a simple path"
    again = price_route(net, r.segments, vehicle, soc=soc, prices=prices)
    assert (again.cost_usd, again.time_h, again.feasible) == (r.cost_usd, r.time_h, r.feasible)
    cost, _ = literal_cost(net, r.segments.tolist(), vehicle, soc, prices)
    assert math.isclose(r.cost_usd, cost + literal_toll(net, r.segments.tolist(), prices),
                        rel_tol=TOL, abs_tol=1e-15)
    if not any(ok for _, _, ok, _, _ in routes):
        assert not r.feasible
        assert math.isclose(r.electricity_kwh, min(k for *_, k in routes), rel_tol=TOL)


@pytest.mark.parametrize("prices", TOLL_PRICES, ids=["toll", "dear-electricity", "dear-toll"])
@pytest.mark.parametrize("soc", TOLLED_SOCS)
@QUICK
@given(case=tolled_networks())
def test_a_battery_electric_pareto_set_with_tolls_is_that_of_all_simple_paths(
        library, soc, prices, case):
    net, origin = case
    vehicle = library["BEV100"]
    for target, routes in tolled_trips(net, origin, vehicle, soc, prices):
        s = pareto.pareto_routes(net, f"n{origin}", f"n{target}", vehicle, soc=soc,
                                 prices=prices, max_routes=None)
        assert not s.truncated and s.size == len(s.routes)
        for r in s.routes:
            check_tolled_route(net, r, vehicle, soc, prices, routes)
        feasible = [(c, t) for c, t, ok, _, _ in routes if ok]
        if not feasible:
            assert not s.feasible and len(s.routes) == 1
            continue
        check_front(s, feasible)


@pytest.mark.parametrize("prices", TOLL_PRICES, ids=["toll", "dear-electricity", "dear-toll"])
@pytest.mark.parametrize("soc", TOLLED_SOCS)
@QUICK
@given(case=tolled_networks(), value=st.sampled_from([0.0, 0.3, 2.0, 15.0, 60.0, 900.0]))
def test_a_battery_electric_value_of_time_route_with_tolls_is_that_of_all_simple_paths(
        library, soc, prices, case, value):
    net, origin = case
    vehicle = library["BEV100"]
    for target, routes in tolled_trips(net, origin, vehicle, soc, prices):
        r = pareto.value_of_time_route(net, f"n{origin}", f"n{target}", vehicle, soc=soc,
                                       prices=prices, value_of_time=value)
        check_tolled_route(net, r, vehicle, soc, prices, routes)
        feasible = [c + value * t for c, t, ok, _, _ in routes if ok]
        if feasible:
            assert r.feasible
            assert math.isclose(r.cost_usd + value * r.time_h, min(feasible), rel_tol=TOL,
                                abs_tol=1e-15)


@pytest.mark.parametrize("prices", TOLL_PRICES, ids=["toll", "dear-electricity", "dear-toll"])
@pytest.mark.parametrize("soc", TOLLED_SOCS)
@QUICK
@given(case=tolled_networks(), limit=st.sampled_from([("extra_minutes", 0.0),
                                                      ("extra_minutes", 1.5),
                                                      ("extra_percent", 10.0),
                                                      ("extra_percent", 80.0)]))
def test_a_battery_electric_route_within_a_time_limit_with_tolls_is_that_of_all_simple_paths(
        library, soc, prices, case, limit):
    net, origin = case
    vehicle = library["BEV100"]
    kind, x = limit
    for target, routes in tolled_trips(net, origin, vehicle, soc, prices):
        r = pareto.cheapest_within(net, f"n{origin}", f"n{target}", vehicle, soc=soc,
                                   prices=prices, **{kind: x})
        check_tolled_route(net, r, vehicle, soc, prices, routes)
        feasible = [(c, t) for c, t, ok, _, _ in routes if ok]
        if not feasible:
            continue
        check_within(r, feasible, kind, x)


def test_a_battery_electric_vehicle_takes_the_toll_its_charge_needs(library):
    """Where the cheap detour round a toll is beyond the charge, the tolled road within it is
    the whole Pareto set; with charge enough, the detour is its cheapest point."""
    net = build_network(["o", "a", "t"], [0, 1, 2], [0, 1, 0], tail=[0, 0, 1], head=[2, 1, 2],
                        length_mi=[1.0, 0.65, 0.65], traffic=[0, 0, 0],
                        toll=[True, False, False])
    tolled = vpcro.Prices(toll_rate_usd_per_mi=0.17)
    bev = library["BEV100"]
    # Between the direct road's 1.0 mi and the detour's 1.3 mi of charge.
    low = bev.target_soc + 1.15 / bev.mi_per_kwh[0] / bev.battery_kwh
    full = pareto.pareto_routes(net, "o", "t", bev, prices=tolled)
    assert [r.nodes for r in full.routes] == [["o", "a", "t"], ["o", "t"]]
    short = pareto.pareto_routes(net, "o", "t", bev, soc=low, prices=tolled)
    assert short.feasible and [r.nodes for r in short.routes] == [["o", "t"]]
    for r in (pareto.value_of_time_route(net, "o", "t", bev, soc=low, prices=tolled,
                                         value_of_time=0.0),
              pareto.cheapest_within(net, "o", "t", bev, soc=low, prices=tolled,
                                     extra_percent=80.0)):
        assert r.feasible and r.nodes == ["o", "t"] and r.toll_usd > 0
    # The other powertrains avoid the toll where it pays, as vpcro.route does.
    assert pareto.pareto_routes(net, "o", "t", "CV", prices=tolled).cheapest.nodes == \
        vpcro.route(net, "o", "t", "CV", prices=tolled).nodes


def test_a_battery_electric_label_cheaper_and_faster_does_not_hide_one_using_less_energy(
        library):
    """At ``u`` the untolled road is cheaper and faster than the tolled one but takes more
    energy: only the tolled one leaves charge for the fast road on, so its route is the fastest
    within the charge, which a search on money and time alone would drop at ``u``."""
    net = build_network(["o", "u", "t"], [0, 1, 2], [0, 0, 0], tail=[0, 0, 1, 1],
                        head=[1, 1, 2, 2], length_mi=[1.3, 0.9, 1.0, 0.4],
                        traffic=[0, 1, 0, 2], toll=[False, True, False, False])
    bev = library["BEV100"]
    soc = bev.target_soc + 0.42 / bev.battery_kwh
    tolled = vpcro.Prices(toll_rate_usd_per_mi=0.17)
    s = pareto.pareto_routes(net, "o", "t", bev, soc=soc, prices=tolled, max_routes=None)
    assert s.feasible
    assert [r.segments.tolist() for r in s.routes] == [[0, 3], [1, 2]]
    fast = pareto.cheapest_within(net, "o", "t", bev, soc=soc, prices=tolled,
                                  extra_minutes=0.0)
    assert fast.segments.tolist() == [1, 2] and fast.feasible
    r = pareto.value_of_time_route(net, "o", "t", bev, soc=soc, prices=tolled,
                                   value_of_time=1000.0)
    assert r.segments.tolist() == [1, 2] and r.feasible


def probe_values(ranges) -> list[float]:
    """Values of time inside every range (its start, just above, its middle) and beyond."""
    out = []
    for a, b, _ in ranges:
        out += [a * (1 + 1e-7) + 1e-12, a + (((b - a) / 2) if b is not None else 1.0)]
        if b is not None:
            out.append(b * (1 - 1e-7))
    last = ranges[-1][0]
    return out + [last * 3 + 50.0, 1e4]


@pytest.mark.parametrize("name,soc", [("CV", 0.9), ("BEV100", 0.305), ("PHEV20", 0.302),
                                      ("PHEV20", 0.2)])
@QUICK
@given(case=networks(), values=st.lists(st.floats(0.0, 500.0), min_size=5, max_size=5))
def test_value_of_time_ranges_pick_what_for_value_of_time_picks(library, name, soc, case,
                                                               values):
    net, origin = case
    vehicle = library[name]
    for target in range(net.n_nodes):
        routes = brute(net, origin, target, vehicle, soc, vpcro.Prices()) \
            if target != origin else []
        if not routes:
            continue
        s = pareto.pareto_routes(net, f"n{origin}", f"n{target}", vehicle, soc=soc)
        ranges = s.value_of_time_ranges()
        assert ranges[0][0] == 0.0 and ranges[-1][1] is None
        assert all(a[1] == b[0] and a[0] < a[1] and a[2] != b[2]
                   for a, b in zip(ranges, ranges[1:]))
        feasible = [(c, t) for c, t, ok, _ in routes if ok]
        for v in [*values, *probe_values(ranges)]:
            k = next(k for a, b, k in ranges if a <= v and (b is None or v < b))
            picked = s.for_value_of_time(v)
            assert (s.routes[k].cost_usd, s.routes[k].time_h) == (picked.cost_usd,
                                                                 picked.time_h), v
            if feasible:  # and it is the least generalized cost of every simple route
                best = min(c + v * t for c, t in feasible)
                got = picked.cost_usd + v * picked.time_h
                assert math.isclose(got, best, rel_tol=TOL, abs_tol=1e-12), (v, got, best)
        for a, _, k in ranges[1:]:  # at a breakpoint the two routes cost the same
            before = next(r for r in ranges if r[1] == a)[2]
            g = [s.routes[j].cost_usd + a * s.routes[j].time_h for j in (before, k)]
            assert math.isclose(g[0], g[1], rel_tol=1e-9)


def test_when_the_hull_does_not_fit_a_range_names_the_nearest_route_kept(library):
    net = ladder(30)
    full = pareto.pareto_routes(net, "s", "t", "CV", max_routes=None)
    corners = pareto.lower_hull(full.points)
    assert len(corners) > 4
    s = pareto.pareto_routes(net, "s", "t", "CV", max_routes=4)
    ranges = s.value_of_time_ranges()
    assert [k for _, _, k in ranges] == sorted({k for _, _, k in ranges})
    assert ranges[0][2] == 0 and ranges[-1][2] == len(s.routes) - 1
    # Over the whole set the ranges are the hull's, one a corner.
    assert len(full.value_of_time_ranges()) == len(corners)


@QUICK
@given(case=networks(), data=st.data())
def test_the_compiled_bounds_are_scipys_dijkstra_to_the_bit(case, data):
    """The reverse Dijkstra of the bounds gives scipy's distances exactly, run at once or first
    to a node and then to a limit; its next segments lead along such a least route."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    net, _ = case
    graph = pareto._graph(net)
    n = net.n_nodes
    weights = net.length_mi * np.asarray(data.draw(st.lists(
        st.floats(0.5, 2.0), min_size=net.n_segments, max_size=net.n_segments)))
    d = data.draw(st.integers(0, n - 1))
    stop = data.draw(st.integers(0, n - 1))
    reverse = csr_matrix((weights[graph.rev_seg], graph.rev_tail, graph.rev_indptr),
                         shape=(n, n))
    expected = dijkstra(reverse, indices=d)
    bound = pareto._bound(graph, weights, d)
    bound.run(stop=stop)
    limit = data.draw(st.sampled_from([math.inf, float(np.nanmax(
        np.where(np.isfinite(expected), expected, np.nan)) / 2)]))
    dist, nxt = bound.finish(limit=limit)
    assert np.array_equal(dist, dijkstra(reverse, indices=d, limit=limit))
    for u in np.flatnonzero(np.isfinite(dist)):
        segs = pareto._kernels().follow(nxt, graph.head, int(u), d)
        assert math.isclose(float(weights[segs].sum()), dist[u], rel_tol=1e-12)
        assert (int(net.head[segs[-1]]) if len(segs) else int(u)) == d


def test_warm_up_compiles_every_kernel_a_query_calls():
    """``warm_up`` (a service's start) leaves no kernel that a query calls from Python to be
    compiled on a user's request: in a fresh process, each has a compiled signature after it,
    the plug-in hybrid point query's battery reach included."""
    import subprocess
    import sys

    script = ("from numba.core.registry import CPUDispatcher\n"
              "from vpcro.core import kernels, pareto\n"
              "pareto.warm_up()\n"
              "print(' '.join(n for n, f in vars(kernels).items() if isinstance(f, CPUDispatcher)"
              " and f.signatures))\n")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         check=True).stdout.split()
    called = {"reach", "reach_crossing", "reach_path", "_landmark_bound", "fixed_search",
              "plug_in_search", "label_path", "follow", "_dijkstra_run", "_beyond_to_inf",
              "hierarchy_bounds"}
    assert called <= set(out), called - set(out)


def random_network(seed: int, n: int = 60):
    """A random strongly connected-ish road-like network: a ring both ways and random chords,
    node positions on a plane (for the landmarks)."""
    rng = np.random.default_rng(seed)
    tail = [*range(n), *((k + 1) % n for k in range(n))]
    head = [*((k + 1) % n for k in range(n)), *range(n)]
    for _ in range(2 * n):
        u, v = (int(x) for x in rng.integers(0, n, 2))
        if u != v:
            tail.append(u)
            head.append(v)
    m = len(tail)
    return build_network(list(range(n)), rng.uniform(0, 0.1, n), rng.uniform(0, 0.1, n),
                         tail=tail, head=head, length_mi=rng.uniform(0.05, 3.0, m),
                         traffic=rng.integers(0, 3, m))


def check_guided(net, weights, o, d, limit):
    """A guided bound (an A* towards ``o`` on landmarks) gives the plain run's distance
    wherever it gives one, gives one at every node a route from ``o`` within ``limit``
    passes, and its run to ``o`` gives ``o``'s least route."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    graph = pareto._graph(net)
    n = net.n_nodes
    key = ("test landmarks", weights.tobytes())
    plain = pareto._bound(graph, weights, d).finish(limit=limit)[0]
    guided = pareto._bound(graph, weights, d, guide=pareto._guide(net, key, lambda: weights, o))
    guided.run(stop=o)
    if np.isfinite(plain[o]):
        assert guided.dist[o] == plain[o]
        segs = pareto._kernels().follow(guided.nxt, graph.head, o, d)
        assert math.isclose(float(weights[segs].sum()), guided.dist[o], rel_tol=1e-12)
    dist, _ = guided.finish(limit=limit)
    given = np.isfinite(dist)
    assert np.array_equal(dist[given], plain[given])
    forward = dijkstra(csr_matrix((weights, net.head, net.indptr), shape=(n, n)), indices=o)
    assert given[np.isfinite(plain) & (forward + plain <= limit)].all()


@QUICK
@given(case=networks(), data=st.data())
def test_a_guided_bound_is_the_plain_one_where_a_route_from_the_origin_can_read_it(case, data):
    net, o = case
    weights = net.length_mi * np.asarray(data.draw(st.lists(
        st.floats(0.5, 2.0), min_size=net.n_segments, max_size=net.n_segments)))
    d = data.draw(st.integers(0, net.n_nodes - 1))
    limit = data.draw(st.sampled_from([math.inf, float(weights.sum()) / 4,
                                       float(weights.min()) * 2]))
    check_guided(net, weights, o, d, limit)


@pytest.mark.parametrize("seed", range(6))
def test_a_guided_bound_on_a_larger_network_gives_the_plain_ones(seed):
    net = random_network(seed)
    rng = np.random.default_rng(seed)
    weights = net.length_mi * rng.uniform(0.5, 2.0, net.n_segments)
    for _ in range(10):
        o, d = (int(x) for x in rng.integers(0, net.n_nodes, 2))
        for limit in (math.inf, float(np.median(weights)) * 6):
            check_guided(net, weights, o, d, limit)


def test_the_hulls_turns_are_exact_near_a_line():
    rng = random.Random(3)
    for _ in range(20_000):
        p1, p3 = (rng.random(), rng.random()), (rng.random(), rng.random())
        t = rng.random()
        p2 = (p1[0] + t * (p3[0] - p1[0]), p1[1] + t * (p3[1] - p1[1]))  # on it, but rounded
        exact = [(Fraction(x), Fraction(y)) for x, y in (p1, p2, p3)]
        (x1, y1), (x2, y2), (x3, y3) = exact
        det = (x2 - x1) * (y3 - y1) - (y2 - y1) * (x3 - x1)
        turn = pareto._turn(p1, p2, p3)
        assert (turn > 0) - (turn < 0) == (det > 0) - (det < 0)
