"""One path per job: the endpoint resolver, the query function and the batch loop that the CLI
and the service share, their error codes, and the short reprs of the core's objects."""

from __future__ import annotations

import math

import numpy as np
import pytest

import vpcro
from vpcro.core.batch import result_row, run_queries
from vpcro.core.endpoints import DEFAULT_MAX_SNAP_M, resolve_endpoint
from vpcro.core.queries import Query, answer
from vpcro.formats.geojson import shipped_network_path

GRID = vpcro.load_network(shipped_network_path("example-grid"))
CITY = vpcro.load_network("helsinki")


# --- endpoints ----------------------------------------------------------------------------------

@pytest.mark.parametrize("value", ["A1", "121.44,31.2", " 121.44 , 31.2 ", (121.44, 31.2),
                                   [121.44, 31.2]])
def test_an_end_is_a_node_id_or_a_position(value):
    end = resolve_endpoint(GRID, value)
    assert (end.node, end.index) == ("A1", GRID.node_index("A1"))
    assert (end.lon, end.lat) == (121.44, 31.2)
    assert end.snapped_m == (None if value == "A1" else pytest.approx(0.0, abs=1e-6))


def test_a_string_is_a_node_id_before_it_is_a_position():
    net = vpcro.build_network(["121.44,31.2", "b"], [0.0, 121.44], [0.0, 31.2], tail=[0],
                              head=[1], length_mi=[1.0], traffic=[0])
    assert resolve_endpoint(net, "121.44,31.2").index == 0
    assert resolve_endpoint(net, "121.44, 31.2").index == 1


@pytest.mark.parametrize("value, error, code, text", [
    ("Z9", vpcro.UnknownNodeError, "unknown_node", "origin: unknown node 'Z9' in "
                                                   "example-grid.geojson"),
    ("1,2,3", vpcro.UnknownNodeError, "unknown_node", "unknown node '1,2,3'"),
    ("nan,1", vpcro.UnknownNodeError, "unknown_node", "unknown node 'nan,1'"),
    ("121.42,31.2", vpcro.TooFarError, "too_far", "origin: 121.42,31.2 is 1906 m from the "
                                                  "nearest node of example-grid.geojson (at most "
                                                  "1000 m)"),
    ((0.0, 0.0), vpcro.TooFarError, "too_far", "origin: [0.0, 0.0] is 12,964 km from"),
    ("200,1", vpcro.VpcroError, "invalid_request", "origin: 200,1: lon,lat out of range"),
    ((1.0,), vpcro.VpcroError, "invalid_request", "is not [lon, lat]"),
])
def test_bad_ends_name_the_end_and_carry_a_code(value, error, code, text):
    with pytest.raises(error) as info:
        resolve_endpoint(GRID, value, name="origin")
    assert info.value.code == code
    assert text in str(info.value) and "\n" not in str(info.value)
    assert "swapped" not in str(info.value)


def test_the_snap_limit_is_the_callers():
    assert DEFAULT_MAX_SNAP_M == 1000.0
    assert resolve_endpoint(GRID, "121.42,31.2", max_snap_m=2000).node == "A1"
    with pytest.raises(vpcro.TooFarError):
        resolve_endpoint(GRID, "121.4401,31.2", max_snap_m=5)


@pytest.mark.parametrize("value, hint", [
    ("60.1643,24.9404", "did you mean 24.9404,60.1643 (lat,lon swapped)?"),
    ((60.1643, 24.9404), "did you mean [24.9404, 60.1643] (lat,lon swapped)?"),
])
def test_swapped_numbers_get_a_hint(value, hint):
    with pytest.raises(vpcro.TooFarError, match=r"km from the nearest node") as info:
        resolve_endpoint(CITY, value)
    assert str(info.value).endswith(hint)
    assert resolve_endpoint(CITY, (24.9404, 60.1643)).snapped_m < 10


# --- the query function and the batch loop ------------------------------------------------------

def test_answer_places_the_ends_and_routes_every_objective(library):
    found = answer(GRID, Query("121.44,31.2", "H8", "PHEV20", soc=0.4))
    assert found.origin.node == "A1" and found.origin.snapped_m == pytest.approx(0, abs=1e-6)
    assert found.destination.snapped_m is None
    assert found.vehicle.to_dict() == library["PHEV20"].to_dict()
    expected = vpcro.compare(GRID, "A1", "H8", "PHEV20", soc=0.4)
    assert list(found.comparison.routes) == list(vpcro.OBJECTIVES)
    for name, r in expected.routes.items():
        assert found.comparison.routes[name].cost_usd == r.cost_usd
        assert found.comparison.routes[name].nodes == r.nodes


def test_a_vehicle_given_by_its_fields(library):
    found = answer(GRID, Query("A1", "H8", {"name": "mine", "base": "CV",
                                            "mi_per_gal": {"low": 40, "average": 25,
                                                           "heavy": 12}}))
    assert found.vehicle.name == "mine" and found.vehicle.kind == "conventional"
    with pytest.raises(vpcro.InvalidVehicleError) as info:
        answer(GRID, Query("A1", "H8", {"kind": "battery electric"}))
    assert info.value.code == "invalid_vehicle" and "battery_kwh" in str(info.value)


BAD_QUERIES = [
    (Query("A1", "ZZ", "CV"), "unknown_node", "destination: unknown node 'ZZ'"),
    (Query("121.42,31.2", "H8", "CV"), "too_far", "1906 m from the nearest node"),
    (Query("A1", "H8", "PHEV2"), "unknown_vehicle", "did you mean 'PHEV20'"),
    (Query("A1", "H8", {"base": "XX"}), "invalid_vehicle", "unknown vehicle 'XX'"),
    (Query("A1", "H8", "CV", soc=1.5), "invalid_request", "soc must be a fraction"),
    (Query("A1", "H8", "CV", objectives=("fastest",)), "invalid_request", "unknown objective"),
    ({"origin": "A1", "destination": "H8", "vehicle": "CV", "soc": "abc"}, "invalid_request",
     "soc 'abc': not a state of charge: give a fraction from 0 to 1 (0.9) or a percentage"),
    # What a hostile run sent: a 5,000-digit id, in a row among good ones, and values outside
    # their ranges; each row gets its error and the batch goes on.
    ({"origin": "9" * 5000, "destination": "H8", "vehicle": "CV"}, "unknown_node",
     "origin: unknown node '99999"),
    (Query("A1", "9" * 5000, "CV"), "unknown_node", "(5,000 characters)"),
    (Query("A1", 10 ** 5000, "CV"), "unknown_node", "an integer of about 5,000 digits"),
    (Query("A1", ["A1"], "CV"), "invalid_request", "is not [lon, lat]"),
    (Query({"A1": 1}, "H8", "CV"), "unknown_node", "unknown node {'A1': 1}"),
    (Query("A1", "H8", {"kind": "conventional",
                        "mi_per_gal": {"low": 5e-324, "average": 30, "heavy": 20}}),
     "invalid_vehicle", "mi_per_gal.low must be a number in [0.1, 1000] mi/gal, got 5e-324"),
    (Query("A1", "H8", "CV", prices=vpcro.Prices(1e-4, 1e3)), None, None),
    ({"origin": "A1", "destination": "H8", "vehicle": "X" * 100_000}, "unknown_vehicle",
     "(100,000 characters)"),
    ({"origin": "A1", "destination": "H8", "vehicle": "CV", "soc": "1e400"}, "invalid_request",
     "soc 1e400: a state of charge is a fraction from 0 to 1 (0.9) or a percentage (90%)"),
    ({"origin": "A1", "destination": "H8", "vehicle": "CV", "objective": "all"}, None, None),
]


def test_the_batch_loop_gives_one_outcome_per_query_with_one_error_shape():
    outcomes = list(run_queries(GRID, [q for q, _, _ in BAD_QUERIES]))
    assert [o.item for o in outcomes] == [q for q, _, _ in BAD_QUERIES]
    for outcome, (query, code, text) in zip(outcomes, BAD_QUERIES):
        if code is None:
            assert outcome.ok and outcome.error is None
            assert list(outcome.answer.comparison.routes) == list(vpcro.OBJECTIVES)
            continue
        assert not outcome.ok and outcome.answer is None
        assert isinstance(outcome.error, vpcro.VpcroError)
        assert outcome.error.code == code and text in str(outcome.error), str(outcome.error)
        assert len(str(outcome.error)) < 300
        # What a single query raises is what the loop records.
        if isinstance(query, Query):
            with pytest.raises(vpcro.VpcroError) as info:
                answer(GRID, query)
            assert (info.value.code, str(info.value)) == (code, str(outcome.error))


@pytest.mark.parametrize("value", ["9" * 5000, "-" + "1" * 4999, " " + "7" * 300 + " ",
                                   pytest.param(10 ** 5000, id="huge-int"), 2 ** 63, ["A1"],
                                   {"x": 1}, None, 1.5, True])
def test_any_value_that_is_no_node_id_is_an_unknown_node(value):
    with pytest.raises(vpcro.UnknownNodeError) as info:
        GRID.node_index(value)
    assert len(str(info.value)) < 200


def test_a_long_position_text_is_no_position():
    text = "121.44" + "0" * 300 + ",31.2"
    with pytest.raises(vpcro.UnknownNodeError, match=r"\(311 characters\)"):
        resolve_endpoint(GRID, text)


@pytest.mark.parametrize("max_snap_m", [0.0, -1.0, math.nan, math.inf, 3e7])
def test_the_snap_limit_has_a_range(max_snap_m):
    with pytest.raises(vpcro.VpcroError, match="max_snap_m must be a number in"):
        resolve_endpoint(GRID, "A1", max_snap_m=max_snap_m)
    with pytest.raises(vpcro.VpcroError, match="max_snap_m"):
        list(run_queries(GRID, [Query("A1", "H8", "CV")], max_snap_m=max_snap_m))
    assert resolve_endpoint(GRID, (0.0, 0.0), max_snap_m=20_037_509).node in GRID.node_ids


def test_no_route_has_its_code(tmp_path):
    net = vpcro.build_network(["a", "b"], [0, 0.01], [0, 0], tail=[0], head=[1], length_mi=[1.0],
                              traffic=[0])
    (outcome,) = run_queries(net, [Query("b", "a", "CV")])
    assert isinstance(outcome.error, vpcro.NoRouteError) and outcome.error.code == "no_route"


def test_result_rows_echo_the_query_as_given():
    q = Query("A1", "H8", vpcro.load_vehicles()["CV"], objectives=("time",))
    row = result_row(next(run_queries(GRID, [q])))
    assert (row["origin"], row["vehicle"], row["objective"]) == ("A1", "CV", "time")
    assert row["nodes"] == vpcro.route(GRID, "A1", "H8", "CV", objective="time").nodes


def test_a_battery_electric_trip_beyond_its_charge_is_an_answer_not_an_error():
    (outcome,) = run_queries(GRID, [Query("A1", "H8", "BEV100", soc=0.3)])
    assert outcome.ok
    for r in outcome.answer.comparison.routes.values():
        assert not r.feasible and "not feasible without charging" in r.message


# --- reprs --------------------------------------------------------------------------------------

def test_reprs_are_short_and_say_what_they_hold(library):
    assert repr(CITY) == f"Network({CITY.n_nodes} nodes, {CITY.n_segments} segments, " \
                         "source='helsinki.geojson')"
    bare = vpcro.build_network(["a"], [0.0], [0.0], tail=[0], head=[0], length_mi=[1.0],
                               traffic=[0])
    assert repr(bare) == "Network(1 nodes, 1 segments)"
    t = vpcro.tree(CITY, 3, "cost", vehicle=library["CV"])
    assert repr(t) == f"Tree(origin=3, objective='cost', reachable={CITY.n_nodes}/{CITY.n_nodes})"
    ts = vpcro.trees(GRID, [0, 1], "time")
    assert repr(ts) == f"Trees(origins=2, objective='time', reachable={2 * GRID.n_nodes}/" \
                       f"{2 * GRID.n_nodes})"
    empty = vpcro.least_cost_tree(GRID, 0, library["BEV100"], soc=0.3)
    assert repr(empty).endswith(f"reachable={GRID.n_nodes}/{GRID.n_nodes})")
    for obj in (CITY, t, ts):
        assert len(repr(obj)) < 100 and len(str(obj)) < 100


def test_the_network_offers_its_csr_arrays_in_scipys_index_type():
    assert CITY.csr_indices.dtype == np.int32 and CITY.csr_indptr.dtype == np.int32
    assert np.array_equal(CITY.csr_indices, CITY.head)
    assert np.array_equal(CITY.csr_indptr, CITY.indptr)
    assert not CITY.csr_indices.flags.writeable and not CITY.csr_indptr.flags.writeable
    assert math.isclose(CITY.length_mi.sum(), CITY.summary()["road_mi"])
