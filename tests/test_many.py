"""Many queries at once (``price_routes``, ``PointEngine.paths``, ``compare_many``,
``answer_many``, and the batch loop over them) specified as tests.

* Each route priced with others has exactly the figures it has priced alone, for every
  powertrain and state of charge (a plug-in hybrid's battery runs out on each route separately),
  with empty routes and routes that do not join among them.
* Each pair or query answered with others gets exactly what it gets alone: the same routes, the
  same figures, or the same error, in its place.
* ``vpcro batch``'s rows are those of each query answered alone.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from test_search_exact import FAST, PRICES, SOCS, networks

import vpcro
from vpcro._errors import NoRouteError, UnknownNodeError, VpcroError
from vpcro.core import batch, point
from vpcro.core.queries import Query, answer, answer_many
from vpcro.core.compare import compare, compare_many
from vpcro.core.pricing import price_route, price_routes
from vpcro.formats.batch_output import FORMATS
from vpcro.formats.batch_workers import batch_text

VEHICLES = ["CV", "HEV", "PHEV20", "PHEV40", "PHEV60", "BEV100"]
FIGURES = ("objective", "origin", "destination", "distance_mi", "time_h", "cost_usd",
           "electricity_kwh", "gasoline_gal", "usable_kwh", "feasible", "switch_to_gasoline_mi",
           "distance_by_traffic_mi", "time_by_traffic_h", "soc")


@pytest.fixture(scope="module")
def porto():
    return vpcro.load_network("porto")


def same_route(a: vpcro.Route, b: vpcro.Route) -> None:
    """Exactly equal: every figure and every per-segment array, bit for bit."""
    for name in FIGURES:
        assert getattr(a, name) == getattr(b, name), name
    for name in ("segments", "segment_kwh", "segment_gal", "segment_cost_usd"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def tree_paths(net, rng, count, objective="distance"):
    """``count`` random routes of ``net``: tree paths from random origins, some empty."""
    paths, origins = [], []
    for _ in range(count):
        o, d = (int(x) for x in rng.integers(net.n_nodes, size=2))
        try:
            paths.append(vpcro.tree(net, o, objective).path(d))
        except NoRouteError:
            continue
        origins.append(net.node_ids[o])
    return paths, origins


@pytest.mark.parametrize("name", VEHICLES)
@pytest.mark.parametrize("soc", [0.9, 0.4, 0.2])
def test_routes_priced_together_are_priced_as_alone(porto, library, name, soc):
    vehicle = library[name]
    paths, origins = tree_paths(porto, np.random.default_rng(7), 40)
    prices = vpcro.Prices(electricity_usd_per_kwh=0.60)
    together = price_routes(porto, paths, vehicle, soc=soc, prices=prices, objective="time",
                            origins=origins)
    assert len(together) == len(paths)
    for path, origin, route in zip(paths, origins, together):
        same_route(route, price_route(porto, path, vehicle, soc=soc, prices=prices,
                                      objective="time", origin=origin))
    if vehicle.switches_to_gasoline and soc < 0.5:  # the case that matters was exercised
        assert sum(r.switch_to_gasoline_mi is not None for r in together) >= 5


def test_each_route_keeps_its_own_objective_and_an_empty_route_its_origin(porto, library):
    paths, origins = tree_paths(porto, np.random.default_rng(3), 3)
    empty_at = porto.node_ids[5]
    routes = price_routes(porto, [paths[0], [], paths[1]], library["PHEV20"], soc=0.3,
                          objective=["cost", "distance", "time"],
                          origins=[origins[0], empty_at, origins[1]])
    assert [r.objective for r in routes] == ["cost", "distance", "time"]
    assert routes[1].origin == routes[1].destination == empty_at
    assert routes[1].distance_mi == 0.0 and routes[1].cost_usd == 0.0
    assert routes[1].nodes == [empty_at]
    same_route(routes[2], price_route(porto, paths[1], library["PHEV20"], soc=0.3,
                                      objective="time"))


def test_a_route_that_does_not_join_is_refused_even_among_others(porto, library):
    paths, _ = tree_paths(porto, np.random.default_rng(4), 2)
    assert len(paths[0]) > 2
    broken = np.concatenate([paths[0][:1], paths[0][2:]])
    with pytest.raises(VpcroError, match="do not form a connected route"):
        price_routes(porto, [paths[1], broken], library["CV"])
    with pytest.raises(VpcroError, match="an empty route needs its origin"):
        price_routes(porto, [paths[1], []], library["CV"])


@pytest.mark.parametrize("name", VEHICLES)
@pytest.mark.parametrize("prices", PRICES, ids=["table4", "dear-electricity"])
@FAST
@given(case=networks(), soc=st.sampled_from(SOCS))
def test_pairs_compared_together_are_compared_as_alone(library, name, prices, case, soc):
    """On random small networks (unreachable nodes, parallel segments): every pair, including
    a node to itself, gets the routes or the error it gets alone."""
    net, _ = case
    vehicle = library[name]
    ids = net.node_ids
    pairs = [(ids[o], ids[d]) for o in range(net.n_nodes) for d in range(net.n_nodes)]
    pairs.append((ids[0], "no such node"))
    together = compare_many(net, pairs, vehicle, soc=soc, prices=prices)
    assert len(together) == len(pairs)
    for (o, d), found in zip(pairs, together):
        try:
            alone = compare(net, o, d, vehicle, soc=soc, prices=prices)
        except VpcroError as exc:
            assert type(found) is type(exc) and str(found) == str(exc)
            continue
        assert list(found.routes) == list(alone.routes)
        for k in alone.routes:
            same_route(found.routes[k], alone.routes[k])
    assert isinstance(together[-1], UnknownNodeError)


@pytest.mark.parametrize("objective", ["distance", "time", "cost"])
def test_the_engines_paths_are_its_path_of_each_pair(porto, library, objective):
    eng = point.engine(porto)
    eng.prepare()
    rng = np.random.default_rng(11)
    pairs = [tuple(int(x) for x in rng.integers(porto.n_nodes, size=2)) for _ in range(60)]
    pairs.append((3, 3))
    for name, soc in [("CV", 0.9), ("BEV100", 0.9), ("PHEV20", 0.3)]:
        vehicle = library[name]
        found = eng.paths(pairs, objective, vehicle=vehicle, soc=soc)
        for (o, d), segs in zip(pairs, found):
            assert np.array_equal(segs, eng.path(o, d, objective, vehicle=vehicle, soc=soc))
    with pytest.raises(VpcroError, match="soc"):
        eng.paths(pairs, "cost", vehicle=library["CV"], soc=1.5)


def test_queries_answered_together_are_answered_as_alone(porto, library):
    """Mixed vehicles, states of charge and objectives, with queries that fail on an end, on
    the vehicle or on the state of charge, in their places."""
    rng = np.random.default_rng(5)
    ids = porto.node_ids
    queries = []
    for k in range(90):
        o, d = (str(ids[int(x)]) for x in rng.integers(porto.n_nodes, size=2))
        vehicle = VEHICLES[k % len(VEHICLES)]
        queries.append(Query(o, d, vehicle, soc=[0.9, 0.3][k % 2],
                             objectives=[("cost",), ("distance", "time", "cost")][k % 3 == 0]))
    pos = f"{porto.lon[7]},{porto.lat[7]}"
    queries[4:4] = [Query("nowhere", ids[1], "CV"), Query(pos, ids[2], "PHEV2"),
                    Query(ids[1], ids[2], "HEV", soc=1.5), Query(pos, ids[9], "BEV100"),
                    Query(ids[1], ids[2], {"base": "PHEV20", "mi_per_kwh": {
                        "low": 3.0, "average": 3.2, "heavy": 3.5}}, soc=0.3)]
    together = answer_many(porto, queries)
    assert len(together) == len(queries)
    failed = 0
    for q, found in zip(queries, together):
        try:
            alone = answer(porto, q)
        except VpcroError as exc:
            failed += 1
            assert type(found) is type(exc) and str(found) == str(exc)
            continue
        assert found.query is q and found.vehicle.to_dict() == alone.vehicle.to_dict()
        assert found.origin == alone.origin and found.destination == alone.destination
        assert list(found.comparison.routes) == list(alone.comparison.routes)
        for k, r in alone.comparison.routes.items():
            same_route(found.comparison.routes[k], r)
    assert failed == 3


@pytest.mark.parametrize("fmt", ["csv", "jsonl"])
def test_batch_rows_are_each_query_answered_alone(porto, fmt):
    rng = np.random.default_rng(9)
    ids = porto.node_ids
    rows = [{"origin": str(ids[int(o)]), "destination": str(ids[int(d)]),
             "vehicle": ["CV", "PHEV40", "BEV100"][k % 3], "soc": ["0.9", "0.25"][k % 2],
             "objective": ["cost", "all", "time"][k % 3]}
            for k, (o, d) in enumerate(rng.integers(porto.n_nodes, size=(120, 2)))]
    rows[7]["destination"] = "no such node"
    text = "".join(batch_text(porto, rows, fmt))
    alone = []
    for row in rows:
        try:
            outcome = batch.Outcome(row, answer=answer(porto, batch.query_from_row(row)))
        except VpcroError as exc:
            outcome = batch.Outcome(row, error=exc)
        alone.append(batch.result_row(outcome, nodes_text=fmt == "csv"))
    write = FORMATS[fmt]
    assert text == "".join(write(alone, header=True))
    assert "unknown node" in text
