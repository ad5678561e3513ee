"""Point queries on a contraction hierarchy (``core.cch``, ``core.point``) specified as tests.

* On random small networks (parallel segments, two-way pairs, unreachable nodes), every route
  the hierarchy gives costs what brute-force enumeration of simple paths finds least, to within
  ``cch.GAP``, for every powertrain, SOC and price (dear electricity too), and is as feasible as
  the tree's.
* On the shipped networks, the hierarchy's routes agree with the tree search on random queries.
* The engine answers with trees until a hierarchy pays, then on it; a saved order is checked.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from test_search_exact import FAST, PRICES, SOCS, literal_cost, networks, simple_routes

import vpcro
from vpcro._errors import NoRouteError, VpcroError
from vpcro.core import cch, point
from vpcro.core.pricing import price_route
from vpcro.core.search import tree
from vpcro.core.traffic import SPEED_MPH

VEHICLES = ["CV", "HEV", "PHEV20", "PHEV40", "PHEV60", "BEV100"]


def hierarchy_path(net, origin, target, objective, vehicle=None, soc=0.9,
                   prices=vpcro.Prices()):
    """The hierarchy's own answer (None where it defers to the tree search)."""
    eng = point.PointEngine(net, customize_after=0.0)
    eng.prepare()
    return eng._on_hierarchy(origin, target, objective, vehicle, soc, prices)


@pytest.mark.parametrize("objective", ["distance", "time"])
@FAST
@given(case=networks())
def test_shortest_point_queries_are_exact(objective, case):
    net, origin = case
    weights = net.length_mi if objective == "distance" else net.length_mi / SPEED_MPH[net.traffic]
    eng = point.PointEngine(net, customize_after=0.0)
    eng.prepare()
    for target in range(net.n_nodes):
        if target == origin:
            continue
        best = min((sum(weights[s] for s in r) for r in simple_routes(net, origin, target)),
                   default=None)
        found = eng._on_hierarchy(origin, target, objective, None, 0.9, vpcro.Prices())
        if best is None:
            assert found is None  # unreachable: the tree search then says so
            with pytest.raises(NoRouteError):
                eng.path(origin, target, objective)
            continue
        assert found is not None
        assert net.tail[found[0]] == origin and net.head[found[-1]] == target
        assert np.array_equal(net.head[found[:-1]], net.tail[found[1:]])
        assert math.isclose(weights[found].sum(), best, rel_tol=cch.GAP, abs_tol=0.0)


@pytest.mark.parametrize("prices", PRICES, ids=["table4", "dear-electricity"])
@pytest.mark.parametrize("name", VEHICLES)
@FAST
@given(case=networks(), soc=st.sampled_from(SOCS))
def test_least_cost_point_queries_are_exact(library, name, prices, case, soc):
    """Against brute force, and as feasible as the tree's route, for every target."""
    net, origin = case
    vehicle = library[name]
    eng = point.PointEngine(net, customize_after=0.0)
    eng.prepare()
    answered = 0
    for target in range(net.n_nodes):
        if target == origin:
            continue
        routes = list(simple_routes(net, origin, target))
        segs = eng.path(origin, target, "cost", vehicle=vehicle, soc=soc, prices=prices) \
            if routes else None
        if not routes:
            with pytest.raises(NoRouteError):
                eng.path(origin, target, "cost", vehicle=vehicle, soc=soc, prices=prices)
            continue
        best = min(literal_cost(net, r, vehicle, soc, prices)[0] for r in routes)
        got = price_route(net, segs, vehicle, soc=soc, prices=prices)
        assert net.tail[segs[0]] == origin and net.head[segs[-1]] == target
        assert math.isclose(got.cost_usd, best, rel_tol=cch.GAP, abs_tol=0.0), (target, best)
        t = tree(net, origin, "cost", vehicle=vehicle, soc=soc, prices=prices)
        assert got.feasible == price_route(net, t.path(target), vehicle, soc=soc,
                                           prices=prices).feasible
        answered += 1
    # The hierarchy answered (the tree search only where a query is not certified).
    assert eng.counts["hierarchy"] >= answered - eng.counts["tree"] and (
        answered == 0 or eng.counts["hierarchy"] >= 0.8 * answered)


@FAST
@given(case=networks())
def test_plain_weights_and_metrics_take_the_segments_the_trees_take(case):
    """Between two nodes with parallel segments, the lightest (the first on a tie): a route's
    nodes give back the segments of the tree on the same weights, customized or not."""
    from vpcro.core.search import weight_trees

    net, origin = case
    weights = np.round(net.length_mi * 4) / 4 + 0.25  # ties between parallel segments too
    metric = cch.Hierarchy.build(net).metric(weights)
    plain = cch.Weights.of(net, weights)
    t = weight_trees(net, [origin], weights, objective="distance").tree(0)
    for target in range(net.n_nodes):
        if target != origin and np.isfinite(t.value[target]):
            segs = t.path(target)
            nodes = np.r_[net.tail[segs[0]], net.head[segs]]
            assert np.array_equal(plain.segments(nodes), segs)
            assert np.array_equal(metric.segments(nodes), segs)


@pytest.mark.parametrize("slack", [1.0, 2.5])
@FAST
@given(case=networks())
def test_a_search_within_a_known_length_is_exact(slack, case):
    """Given the length of any route (here the optimum, or 2.5 times it), a Dijkstra limited to
    it finds a lightest path."""
    net, origin = case
    weights = cch.Weights.of(net, net.length_mi / SPEED_MPH[net.traffic])
    for target in range(net.n_nodes):
        if target == origin:
            continue
        routes = map(list, simple_routes(net, origin, target))
        best = min((weights.weights[r].sum() for r in routes), default=None)
        if best is None:
            continue
        found = point.within(weights, origin, target, best * slack)
        assert found is not None
        assert net.tail[found[0]] == origin and net.head[found[-1]] == target
        assert np.array_equal(net.head[found[:-1]], net.tail[found[1:]])
        assert math.isclose(weights.weights[found].sum(), best, rel_tol=1e-12, abs_tol=0.0)


@pytest.mark.parametrize("proxy", [False, True], ids=["whole-reach", "within-shortest"])
@pytest.mark.parametrize("prices", PRICES, ids=["table4", "dear-electricity"])
@pytest.mark.parametrize("name", ["PHEV20", "PHEV60"])
@FAST
@given(case=networks(), soc=st.sampled_from(SOCS))
def test_a_plug_in_hybrid_without_its_electricity_metric_is_exact(library, name, prices, proxy,
                                                                  case, soc):
    """A user's own battery: its reach searched on the plain kWh weights (as far as the
    shortest route's kWh where that is within the battery), the continuation on the hierarchy;
    the least cost is brute force's."""
    net, origin = case
    vehicle = library[name]
    eng = point.PointEngine(net, customize_after=0.0)
    eng.prepare()
    if proxy:
        eng._metric_of(("distance",), None)
    kwh_key = point._kwh_key(vehicle)
    for target in range(net.n_nodes):
        if target == origin:
            continue
        routes = list(simple_routes(net, origin, target))
        found = eng._on_hierarchy(origin, target, "cost", vehicle, soc, prices, [kwh_key])
        if not routes:
            assert found is None
            continue
        if found is None:  # not certified: the tree search answers
            continue
        best = min(literal_cost(net, r, vehicle, soc, prices)[0] for r in routes)
        assert net.tail[found[0]] == origin and net.head[found[-1]] == target
        got = price_route(net, found, vehicle, soc=soc, prices=prices).cost_usd
        assert math.isclose(got, best, rel_tol=cch.GAP, abs_tol=0.0), (target, best)
    assert kwh_key not in eng._metrics


@pytest.fixture(scope="module")
def porto():
    return vpcro.load_network("porto")


@pytest.mark.parametrize("name,soc", [("CV", 0.9), ("HEV", 0.9), ("BEV100", 0.9),
                                      ("BEV100", 0.2), ("PHEV20", 0.9), ("PHEV20", 0.4),
                                      ("PHEV20", 0.32), ("PHEV60", 0.6)])
@pytest.mark.parametrize("prices", PRICES, ids=["table4", "dear-electricity"])
def test_point_queries_agree_with_the_trees_on_porto(porto, library, name, soc, prices):
    vehicle = library[name]
    eng = point.PointEngine(porto, customize_after=0.0)
    eng.prepare()
    rng = np.random.default_rng(hash((name, soc)) % 2**32)
    origins = rng.choice(porto.n_nodes, 6, replace=False)
    for o in origins.tolist():
        t = tree(porto, o, "cost", vehicle=vehicle, soc=soc, prices=prices)
        for d in rng.choice(porto.n_nodes, 25, replace=False).tolist():
            if d == o:
                continue
            got = price_route(porto, eng.path(o, d, "cost", vehicle=vehicle, soc=soc,
                                              prices=prices), vehicle, soc=soc, prices=prices)
            want = price_route(porto, t.path(d), vehicle, soc=soc, prices=prices)
            assert math.isclose(got.cost_usd, t.value[d], rel_tol=cch.GAP), (o, d)
            assert got.feasible == want.feasible
    assert eng.counts["tree"] <= 0.02 * eng.counts["hierarchy"]


def test_plug_in_hybrid_continuations_run_out_of_battery_on_the_way(porto, library):
    """At a low SOC most trips outlast the battery: the multi-source continuation answers them,
    each route switching to gasoline once, on a segment leaving the battery's reach."""
    vehicle = library["PHEV20"]
    eng = point.PointEngine(porto, customize_after=0.0)
    eng.prepare()
    rng = np.random.default_rng(3)
    switched = 0
    for o, d in rng.choice(porto.n_nodes, (40, 2)).tolist():
        if o == d:
            continue
        segs = eng._on_hierarchy(o, d, "cost", vehicle, 0.4, vpcro.Prices())
        assert segs is not None
        r = price_route(porto, segs, vehicle, soc=0.4)
        switched += r.switch_to_gasoline_mi is not None
    assert switched >= 30


def test_vpcro_route_uses_the_hierarchy_once_it_pays(porto, library, monkeypatch):
    """Trees first (a single query is cheaper on a tree than building a hierarchy), then the
    hierarchy, with the same routes."""
    monkeypatch.setattr(point, "MIN_NODES", 100)
    monkeypatch.setattr(point, "ORDER_SECONDS_PER_NODE", 1e-9)  # pays after one tree
    eng = point.PointEngine(porto, customize_after=0.0)
    ids = porto.node_ids
    first = eng.path(0, 100, "cost", vehicle=library["CV"])
    assert eng.counts == {"hierarchy": 0, "tree": 1, "exact": 0} and eng.hierarchy is None
    again = eng.path(0, 100, "cost", vehicle=library["CV"])
    assert eng.counts == {"hierarchy": 1, "tree": 1, "exact": 0} and eng.hierarchy is not None
    assert math.isclose(price_route(porto, again, library["CV"]).cost_usd,
                        price_route(porto, first, library["CV"]).cost_usd, rel_tol=cch.GAP)
    # The library's call goes through the network's engine, here with the vehicle's metrics.
    point.prepare(porto, vehicles=[library["PHEV20"]])
    before = point.engine(porto).counts["hierarchy"]
    vpcro.compare(porto, ids[5], ids[900], "PHEV20", soc=0.4)
    assert point.engine(porto).counts["hierarchy"] == before + 3


def test_small_networks_keep_the_trees(library):
    net = vpcro.load_network("helsinki")
    eng = point.PointEngine(net, customize_after=0.0)
    for d in range(1, 30):
        eng.path(0, d, "cost", vehicle=library["CV"])
    assert eng.hierarchy is None and eng.counts["hierarchy"] == 0


def test_metrics_are_cached_per_vehicle_and_bounded(porto, library):
    eng = point.PointEngine(porto, max_metrics=2, customize_after=0.0)
    eng.prepare()
    eng.path(0, 50, "cost", vehicle=library["CV"])
    eng.path(0, 50, "cost", vehicle=library["CV"], prices=vpcro.Prices(gasoline_usd_per_gal=9))
    assert len(eng._metrics) == 1  # the gallons metric does not depend on the price
    eng.path(0, 50, "distance")
    eng.path(0, 50, "cost", vehicle=library["HEV"])
    assert len(eng._metrics) == 2 and ("distance",) in eng._metrics


def test_the_metrics_kept_fill_a_memory_budget(porto, library):
    assert point.PointEngine(porto).max_metric_bytes == point.MAX_METRIC_BYTES
    # On a large network the budget holds the library's metrics and more: none is dropped
    # and customized again while a service answers the library's vehicles.
    region = SimpleNamespace(n_segments=12_500_000)
    assert point.metric_budget(region) == (
        point.MIN_METRICS * point.METRIC_BYTES_PER_SEGMENT * region.n_segments)
    eng = point.PointEngine(porto, customize_after=0.0)
    eng.prepare()
    one = eng.metric(("distance",), lambda: porto.length_mi).nbytes
    assert one == 8 * porto.n_segments + 24 * eng.hierarchy.n_arcs
    eng.max_metric_bytes = 2 * one  # two metrics' worth: the third drops the oldest
    for objective in ("time", "distance"):
        eng.path(0, 50, objective)
    eng.path(0, 50, "cost", vehicle=library["CV"])
    assert len(eng._metrics) == 2 and ("distance",) in eng._metrics
    assert eng._metrics.nbytes <= eng.max_metric_bytes


def test_a_query_is_known_to_be_quick_only_on_prepared_metrics(porto, library):
    eng = point.PointEngine(porto)
    assert not eng.answers_quickly("distance")  # no hierarchy yet
    eng.prepare(vehicles=[library["CV"], library["PHEV20"]])
    assert eng.answers_quickly("distance") and eng.answers_quickly("time")
    assert eng.answers_quickly("cost", library["CV"])
    assert not eng.answers_quickly("cost", library["BEV100"])  # its metric is not customized
    # Its battery's reach is searched at most once: quick on a network this size, not beyond.
    assert eng.answers_quickly("cost", library["PHEV20"])
    assert not eng.answers_quickly("cost")
    eng.net = SimpleNamespace(n_segments=point.QUICK_REACH_SEGMENTS + 1, has_tolls=False)
    assert not eng.answers_quickly("cost", library["PHEV20"])
    assert eng.answers_quickly("cost", library["CV"])


def test_trees_answer_a_plug_in_hybrid_where_the_hierarchy_cannot_certify(porto, library,
                                                                           monkeypatch):
    phev = library["PHEV20"]
    pairs = np.random.default_rng(8).choice(porto.n_nodes, (120, 2)).tolist()
    certifying = point.PointEngine(porto, customize_after=0.0)
    certifying.prepare(vehicles=[phev])
    for o, d in pairs:
        certifying.path(o, d, "cost", vehicle=phev, soc=0.2)
    assert certifying.continuations[0] > point.JUDGE_AFTER and certifying.continuations[1] == 0

    monkeypatch.setattr(cch, "GAP", 0.0)  # no rounded answer is certified
    eng = point.PointEngine(porto, customize_after=0.0)
    eng.prepare(vehicles=[phev])
    for o, d in pairs:
        got = price_route(porto, eng.path(o, d, "cost", vehicle=phev, soc=0.2), phev, soc=0.2)
        want = price_route(porto, tree(porto, o, "cost", vehicle=phev, soc=0.2).path(d), phev,
                           soc=0.2)
        assert got.cost_usd == pytest.approx(want.cost_usd, rel=1e-9)
    assert eng.continuations == [point.JUDGE_AFTER, point.JUDGE_AFTER]  # then trees from the start


def test_a_query_with_a_limit_gives_no_path_beyond_it(porto):
    """A plug-in hybrid's all-electric check: a route whose lower bound is over the battery is
    not unpacked."""
    metric = cch.Hierarchy.build(porto).metric(porto.length_mi)
    segs, _, bound, length = metric.path(3, 900)
    assert metric.path(3, 900, limit=bound * 0.999) is None
    again = metric.path(3, 900, limit=bound * 1.001)
    assert again is not None and np.array_equal(again[0], segs) and again[3] == length


def test_a_saved_order_is_checked(porto):
    h = cch.Hierarchy.build(porto)
    again = cch.Hierarchy.build(porto, h.order)
    assert np.array_equal(again.order, h.order)
    with pytest.raises(VpcroError, match="not a permutation"):
        cch.Hierarchy.build(porto, h.order[:-1])
    with pytest.raises(VpcroError, match="not a permutation"):
        cch.Hierarchy.build(porto, np.r_[h.order[:-1], h.order[0]])


def test_threads_share_an_engine(porto, library):
    eng = point.PointEngine(porto, customize_after=0.0)
    eng.prepare()
    pairs = np.random.default_rng(5).choice(porto.n_nodes, (60, 2)).tolist()
    want = [eng.path(o, d, "cost", vehicle=library["PHEV20"], soc=0.4).tolist()
            for o, d in pairs]
    got: dict[int, list] = {}

    def work(k: int) -> None:
        got[k] = [eng.path(o, d, "cost", vehicle=library["PHEV20"], soc=0.4).tolist()
                  for o, d in pairs]

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(got[k] == want for k in range(4))


@FAST
@given(case=networks(), limits=st.lists(st.floats(0.0, 6.0), min_size=1, max_size=4),
       origins=st.lists(st.integers(0, 6), min_size=1, max_size=4))
def test_a_battery_reach_is_scipys_limited_dijkstra(case, limits, origins):
    """``PointEngine.reach`` (a compiled Dijkstra on arrays kept from one search to the next):
    for any origin and limit in any order, the distances are scipy's to the bit, each path's
    weight is its node's distance, the crossing segments are those leaving the reach, and a
    search stopped at a destination within the limit has that destination's distance."""
    from scipy.sparse.csgraph import dijkstra

    net, _ = case
    weights = net.length_mi / 3.0
    graph = cch.Weights.of(net, weights).graph
    eng = point.PointEngine(net)
    for o, limit in zip(origins, limits):
        o %= net.n_nodes
        want = dijkstra(graph, indices=o, limit=limit)
        for to in range(-1, net.n_nodes):
            reach = eng.reach(weights, o, to, limit)
            if to >= 0 and want[to] <= limit:
                assert reach.dist[to] == want[to]
                assert math.isclose(float(weights[reach.path(to)].sum()), want[to],
                                    rel_tol=1e-12, abs_tol=1e-15)
                continue
            assert reach.dist.tolist() == want.tolist()
            inside = want <= limit
            for u in np.flatnonzero(inside):
                segs = reach.path(u)
                assert net.tail[segs[0]] == o if len(segs) else u == o
                assert math.isclose(float(weights[segs].sum()), want[u], rel_tol=1e-12,
                                    abs_tol=1e-15)
            leaving = [s for s in range(net.n_segments)
                       if inside[net.tail[s]] and not inside[net.head[s]]]
            assert reach.crossing().tolist() == leaving


def test_threads_keep_their_own_battery_reach(porto, library):
    """Each thread searches on its own arrays: reaches of different origins at once give each
    thread its own distances."""
    eng = point.PointEngine(porto)
    kwh = point.electricity_kwh(porto, library["PHEV20"])
    origins = np.random.default_rng(9).choice(porto.n_nodes, 12).tolist()
    want = {o: eng.reach(kwh, o, -1, 1.0).dist.copy() for o in origins}
    bad: list[int] = []

    def work(k: int) -> None:
        for o in origins[k::3] * 5:
            if not np.array_equal(eng.reach(kwh, o, -1, 1.0).dist, want[o]):
                bad.append(o)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not bad


def test_a_chain_of_short_segments_beside_long_roads_is_weighed_exactly():
    """Beside 2,400 miles of road, a chain of 30 segments a little longer than the single
    segment beside it: rounded to integer units of the longest trip (2**30 of them), each chain
    segment would lose almost a unit and the chain look shorter. In double precision the single
    segment is the answer, certified, its bound short of its length by the rounding alone."""
    n = 34
    tail = [*range(30), 0, 30, 31, 32, 33]
    head = [*range(1, 31), 30, 31, 32, 33, 0]
    unit = 2400.0 / 2 ** 30
    net = vpcro.build_network([f"n{i}" for i in range(n)], np.linspace(0, 1, n), np.zeros(n),
                              tail=tail, head=head,
                              length_mi=[540.999 * unit] * 30 + [16229.5 * unit] + [600.0] * 4,
                              traffic=[0] * len(tail))
    single = (net.tail == 0) & (net.head == 30)
    chain = ~single & (net.length_mi < 1)
    units = np.floor(net.length_mi / unit)
    assert units[chain].sum() < units[single].sum()  # what rounding would have picked
    assert net.length_mi[chain].sum() > net.length_mi[single].sum()
    eng = point.PointEngine(net, customize_after=0.0)
    eng.prepare()
    m = eng.metric(("distance",), lambda: net.length_mi)
    segs, start, bound, length = m.path(0, 30)
    assert start == 0 and len(segs) == 1 and net.head[segs[0]] == 30
    assert bound <= length <= bound * (1 + 1e-12) and cch.certified(length, bound)
    found = eng._on_hierarchy(0, 30, "distance", None, 0.9, vpcro.Prices())
    assert list(found) == list(segs) and eng.counts["exact"] == 0


# --- the saved index ----------------------------------------------------------------------------

def test_network_index_is_saved_beside_the_network_and_checked(tmp_path, porto):
    import subprocess
    import sys

    from vpcro.formats.cch_index import index_path, load_index, save_index

    src = tmp_path / "porto.geojson"
    src.write_bytes(open(porto.source, "rb").read())
    cmd = [sys.executable, "-m", "vpcro", "network", "index", str(src)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "wrote" in done.stdout and (tmp_path / "porto.cch.npz").is_file()
    net = vpcro.load_network(src)
    assert index_path(net) == tmp_path / "porto.cch.npz"
    order = load_index(net)
    assert np.array_equal(np.sort(order), np.arange(net.n_nodes))
    hierarchy = vpcro.prepare(net)  # from the saved order
    assert np.array_equal(hierarchy.order, order)
    # Written again over its own file; a file vpcro did not write is refused, untouched.
    save_index(net, order)
    mine = tmp_path / "notes.cch.npz"
    mine.write_text("my notes")
    with pytest.raises(VpcroError, match="not a vpcro index"):
        save_index(net, order, mine)
    assert mine.read_text() == "my notes"
    # An index of another network is refused in one line, naming the fix.
    other = vpcro.load_network("helsinki")
    with pytest.raises(VpcroError, match="made for another network") as err:
        load_index(other, tmp_path / "porto.cch.npz")
    assert "vpcro network index" in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(VpcroError, match="not a vpcro index"):
        load_index(net, mine)
    bad = subprocess.run([sys.executable, "-m", "vpcro", "network", "index", str(src), "-o",
                          str(src)], capture_output=True, text=True, timeout=120)
    assert bad.returncode != 0 and "input" in bad.stderr and bad.stderr.count("\n") == 1


def test_the_service_answers_on_the_hierarchy_of_a_larger_network(porto):
    from fastapi.testclient import TestClient

    from vpcro.service import ServiceConfig, create_app

    app = create_app(ServiceConfig(), net=porto)
    eng = point.engine(porto)
    assert eng.hierarchy is not None  # prepared at start
    client = TestClient(app)
    ids = porto.node_ids
    before = eng.counts["hierarchy"]
    for o, d in [(3, 2000), (150, 40), (2500, 7)]:
        # Without tolls (Porto's own rate would send a plug-in hybrid to labels' trees).
        resp = client.post("/v1/route", json={"origin": ids[o], "destination": ids[d],
                                              "vehicle": "PHEV20", "soc": 0.4,
                                              "prices": {"toll_rate_usd_per_mi": 0}})
        assert resp.status_code == 200, resp.text
        got = resp.json()["routes"]["cost"]["properties"]["cost_usd"]
        want = tree(porto, o, "cost", vehicle=vpcro.load_vehicles()["PHEV20"], soc=0.4).value[d]
        assert math.isclose(got, want, rel_tol=cch.GAP)
    assert eng.counts["hierarchy"] >= before + 9  # three strategies a request


def test_a_vehicle_gets_its_metric_once_its_trees_have_cost_a_customization(porto, library):
    """A vehicle asked for once (a user's own, sent inline) costs a tree, not a customization;
    one asked for again and again gets its metric, with the same routes."""
    eng = point.PointEngine(porto, customize_after=0.002)  # a few trees here
    eng.prepare()
    own = vpcro.Vehicle("mine", library["HEV"].kind, library["HEV"].mi_per_gal * 1.1, None)
    pairs = np.random.default_rng(2).choice(porto.n_nodes, (40, 2)).tolist()
    routes = []
    for k, (o, d) in enumerate(pairs):
        routes.append(eng.path(o, d, "cost", vehicle=own))
        if k == 0:
            assert eng.counts == {"hierarchy": 0, "tree": 1, "exact": 0} and not eng._metrics
    key = ("gal", own.energy_key[1])
    assert key in eng._metrics and key not in eng._pending
    assert eng.counts["tree"] >= 1 and eng.counts["hierarchy"] >= 1
    for (o, d), segs in zip(pairs, routes):
        want = tree(porto, o, "cost", vehicle=own).value[d]
        assert math.isclose(price_route(porto, segs, own).cost_usd, want, rel_tol=cch.GAP)


def test_a_users_own_vehicle_is_searched_within_the_shortest_routes_length(porto, library):
    """Before its metric pays, a user's own vehicle needs no tree: its route is searched
    exactly within the length (in its gallons) of the shortest route."""
    hev = library["HEV"]
    own = dataclasses.replace(hev, name="mine", mi_per_gal=hev.mi_per_gal * 1.1)
    eng = point.PointEngine(porto, customize_after=1e9)
    eng.prepare(vehicles=[library["CV"]])  # distance, time and the CV's gallons
    rng = np.random.default_rng(8)
    for o, d in rng.choice(porto.n_nodes, (20, 2)).tolist():
        if o == d:
            continue
        segs = eng.path(o, d, "cost", vehicle=own)
        want = tree(porto, o, "cost", vehicle=own).value[d]
        assert math.isclose(price_route(porto, segs, own).cost_usd, want, rel_tol=1e-12)
    assert eng.counts["tree"] == 0 and eng.counts["exact"] == eng.counts["hierarchy"] >= 15
    assert ("gal", own.energy_key[1]) not in eng._metrics


def test_a_users_own_battery_is_answered_on_the_library_vehicles_gasoline_metric(porto,
                                                                                 library):
    """A plug-in hybrid whose battery alone differs from a library vehicle's needs no tree:
    its gasoline metric is customized, its reach is searched on plain weights; its routes are
    the tree's, and what they cost counts towards customizing its electricity metric."""
    base = library["PHEV20"]
    eng = point.PointEngine(porto, customize_after=1e9)
    eng.prepare(vehicles=[base])
    own = dataclasses.replace(base, name="mine", mi_per_kwh=base.mi_per_kwh * 0.9)
    rng = np.random.default_rng(5)
    for soc in (0.9, 0.4):
        for o, d in rng.choice(porto.n_nodes, (15, 2)).tolist():
            if o == d:
                continue
            segs = eng.path(o, d, "cost", vehicle=own, soc=soc)
            want = tree(porto, o, "cost", vehicle=own, soc=soc).value[d]
            assert math.isclose(price_route(porto, segs, own, soc=soc).cost_usd, want,
                                rel_tol=cch.GAP)
    assert eng.counts["tree"] <= 1 and eng.counts["hierarchy"] >= 25
    kwh_key = point._kwh_key(own)
    assert kwh_key not in eng._metrics and eng._pending[kwh_key] > 0
    # Another gasoline economy too: no metric of the vehicle's is customized, trees answer.
    other = dataclasses.replace(own, name="other", mi_per_gal=base.mi_per_gal * 1.1)
    eng.path(3, 900, "cost", vehicle=other, soc=0.4)
    assert eng.counts["tree"] >= 1


def test_one_off_vehicles_cannot_grow_the_engines_counts_without_bound(porto, library,
                                                                        monkeypatch):
    monkeypatch.setattr(point, "MAX_PENDING", 5)
    eng = point.PointEngine(porto, customize_after=1e9)
    eng.prepare()
    for k in range(12):
        own = vpcro.Vehicle(f"v{k}", library["CV"].kind, library["CV"].mi_per_gal * (1 + k / 50), None)
        eng.path(0, 40, "cost", vehicle=own)
    assert len(eng._pending) == 5 and not eng._metrics and eng.counts["hierarchy"] == 0


def test_prepare_with_vehicles_customizes_their_metrics_now(porto, library):
    eng = point.PointEngine(porto)
    eng.prepare(vehicles=[library["CV"], library["PHEV20"]])
    assert set(eng._metrics) == {("distance",), ("time",), ("gal", library["CV"].energy_key[1]),
                                 ("kwh", library["PHEV20"].energy_key[2]),
                                 ("gal", library["PHEV20"].energy_key[1])}
    eng.path(3, 900, "cost", vehicle=library["PHEV20"], soc=0.4)
    eng.path(3, 900, "time")
    assert eng.counts == {"hierarchy": 2, "tree": 0, "exact": 0}


def _index_file(path, members):
    """An index file made by hand: ``members`` maps a member's name to an array, or to a raw
    ``.npy`` header dictionary (with a few bytes after it)."""
    import io
    import zipfile

    with zipfile.ZipFile(path, "w") as zf:
        for name, value in members.items():
            buf = io.BytesIO()
            if isinstance(value, dict):
                np.lib.format.write_array_header_1_0(buf, value)
                buf.write(b"\0" * 64)
            else:
                np.lib.format.write_array(buf, np.asarray(value), allow_pickle=False)
            zf.writestr(f"{name}.npy", buf.getvalue())


def test_a_tampered_or_hand_made_index_is_refused_in_one_line(tmp_path, capsys):
    from clirun import run_cli

    from vpcro.formats.cch_index import KIND, fingerprint, load_index, save_index, seal

    src = tmp_path / "net.geojson"
    src.write_bytes(open(vpcro.load_network("helsinki").source, "rb").read())
    net = vpcro.load_network(src)
    n, stamp = net.n_nodes, fingerprint(net)
    good = cch.Hierarchy.build(net).order
    path = tmp_path / "net.cch.npz"
    shuffled = np.random.default_rng(1).permutation(n).astype(np.int32)
    kind = np.array(KIND)
    cases = {
        # A header claiming 10^12 nodes (3.64 TiB): refused from its header, nothing allocated.
        "huge": {"kind": kind, "fingerprint": np.array(stamp),
                 "order": {"descr": "<i4", "fortran_order": False, "shape": (10 ** 12,)}},
        "float": {"kind": kind, "fingerprint": np.array(stamp),
                  "order": good.astype(np.float64)},
        # A valid-looking permutation put in by hand, as an index of an older vpcro holds it.
        "hand-made": {"kind": kind, "fingerprint": np.array(stamp), "order": shuffled},
        # The same, under the seal of the order vpcro wrote.
        "tampered": {"kind": kind, "fingerprint": np.array(stamp), "order": shuffled,
                     "seal": np.array(seal(stamp, good))},
    }
    said = {}
    for name, members in cases.items():
        _index_file(path, members)
        with pytest.raises(VpcroError) as err:
            load_index(net, path)
        said[name] = str(err.value)
        assert str(path) in said[name] and "\n" not in said[name], said[name]
        assert "vpcro network index" in said[name], said[name]
    assert "int32" in said["huge"] and "int32" in said["float"]
    assert "older vpcro" in said["hand-made"] and "checksum differs" in said["tampered"]
    # `vpcro batch` says it in one line too (it had failed allocating 3.64 TiB).
    _index_file(path, cases["huge"])
    queries = tmp_path / "q.csv"
    queries.write_text(f"origin,destination,vehicle\n{net.node_ids[0]},{net.node_ids[5]},CV\n")
    code, _, err = run_cli(capsys, "batch", src, queries)
    assert code != 0 and str(path) in err and err.count("\n") == 1, err
    assert "Traceback" not in err and "MemoryError" not in err
    # An index of an older vpcro is replaced by `vpcro network index`, as any of vpcro's.
    _index_file(path, cases["hand-made"])
    save_index(net, good, path)
    assert np.array_equal(load_index(net, path), good)


def _grid(n: int = 10) -> vpcro.Network:
    """An n x n grid of two-way segments of one length and class: ties everywhere."""
    ids = [f"{r}-{c}" for r in range(n) for c in range(n)]
    tail, head = [], []
    for r in range(n):
        for c in range(n):
            for rr, cc in ((r, c + 1), (r + 1, c), (r, c - 1), (r - 1, c)):
                if 0 <= rr < n and 0 <= cc < n:
                    tail.append(r * n + c)
                    head.append(rr * n + cc)
    return vpcro.build_network(ids, np.tile(np.arange(n) * 1e-3, n),
                               np.repeat(np.arange(n) * 1e-3, n), tail=tail, head=head,
                               length_mi=[0.25] * len(tail), traffic=[1] * len(tail))


@pytest.mark.skipif(not cch.available(), reason="routingkit-cch is not installed")
def test_a_tie_may_be_settled_by_earlier_queries_but_never_the_cost(monkeypatch):
    """README (The model) and ``point``'s docstring: among routes of equal cost, which one a
    query gets may depend on the queries asked before it in the process; the cost may not."""
    monkeypatch.setattr(point, "MIN_NODES", 10)
    monkeypatch.setattr(point, "ORDER_SECONDS_PER_NODE", 1e-12)  # pays after one tree
    used = _grid()
    point.engine(used).customize_after = 0.0  # and so does each metric
    ids = used.node_ids
    pairs = [(ids[0], ids[-1]), (ids[90], ids[9]), (ids[3], ids[77]), (ids[12], ids[95])]
    for _ in range(2):  # earlier queries, after which the hierarchy pays
        vpcro.route(used, ids[50], ids[51], "CV")
    before = point.engine(used).counts["tree"]
    differ = 0
    for o, d in pairs:
        first = vpcro.compare(_grid(), o, d, "CV")  # a network's first query: a tree
        later = vpcro.compare(used, o, d, "CV")
        for name, r in first.routes.items():
            s = later.routes[name]
            value = {"distance": "distance_mi", "time": "time_h", "cost": "cost_usd"}[name]
            assert math.isclose(getattr(s, value), getattr(r, value), rel_tol=cch.GAP), (o, d)
            differ += s.nodes != r.nodes
    assert point.engine(used).counts["tree"] == before  # every later one on the hierarchy
    assert differ, "no tie settled differently: the docs say it may be"
