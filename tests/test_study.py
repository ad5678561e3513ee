"""The study (``vpcro.study.run``, ``vpcro study``) specified as tests.

* Batched trees and vectorised tree pricing equal one search and one ``price_route`` per route.
* The metrics on hand-built networks whose answers are worked out below from Table 2's factors.
* ``summary.json`` recomputed from the written pairs dataset (``routes/`` joined with
  ``cases/``) by independent code; the typed ``Summary`` the study returns is what
  ``summary.json`` says.
* Determinism, bad arguments through the real command, all-or-nothing outputs, the CLI end to
  end (with the report when ``vpcro.study.report`` is there).
"""

from __future__ import annotations

import base64
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import vpcro
from vpcro._io import MARKER
from vpcro.core.network import build_network
from vpcro.core.pricing import price_route
from vpcro.core.search import tree, trees
from vpcro.core.traffic import CLASSES
from vpcro.study import Case, make_cases, pick_origins, run_study, write_study
from vpcro.study.cases import default_soc_vehicles
from vpcro.study.dataset import PairsWriter
from vpcro.study.pricing import price_trees
from vpcro.study.summary import ChangedRoutes, SocStudy

VEHICLES = ("CV", "HEV", "PHEV20", "PHEV40", "PHEV60", "BEV100")
SOCS = (0.9, 0.4, 0.32, 0.2)
PRICES = (vpcro.Prices(), vpcro.Prices(electricity_usd_per_kwh=0.6))
P_ELE, P_GAS = 0.114, 2.75
LOW, AVERAGE, HEAVY = 0, 1, 2
STRATEGIES = ("distance", "time", "cost")
VPCRO = Path(sys.executable).with_name("vpcro")


# ---------------------------------------------------------------------------------------------
# Batched trees and tree pricing against one search / one price_route at a time
# ---------------------------------------------------------------------------------------------

@st.composite
def networks(draw):
    """A random directed network of 2-7 nodes (parallel segments and two-way pairs allowed) and
    a list of origins (any order, repeats allowed)."""
    n = draw(st.integers(2, 7))
    pairs = [(u, v) for u in range(n) for v in range(n) if u != v]
    chosen = draw(st.lists(st.sampled_from(pairs), min_size=1, max_size=min(len(pairs) + 3, 16)))
    lengths = draw(st.lists(st.floats(0.05, 4.0), min_size=len(chosen), max_size=len(chosen)))
    classes = draw(st.lists(st.integers(0, 2), min_size=len(chosen), max_size=len(chosen)))
    net = build_network([f"n{i}" for i in range(n)], np.linspace(0, 0.01, n), np.zeros(n),
                        tail=[u for u, _ in chosen], head=[v for _, v in chosen],
                        length_mi=lengths, traffic=classes)
    origins = draw(st.lists(st.integers(0, n - 1), min_size=1, max_size=n + 1))
    return net, np.array(origins)


TREE_SETTINGS = settings(max_examples=40, deadline=None,
                         suppress_health_check=[HealthCheck.too_slow,
                                                HealthCheck.data_too_large])


def route_figures(r) -> dict:
    """``price_route``'s figures under ``price_trees``' keys."""
    out = {"distance_mi": r.distance_mi, "time_h": r.time_h, "cost_usd": r.cost_usd,
           "electricity_kwh": r.electricity_kwh, "gasoline_gal": r.gasoline_gal,
           "toll_usd": r.toll_usd, "feasible": r.feasible}
    for c in CLASSES:
        out[f"{c}_mi"] = r.distance_by_traffic_mi[c]
        out[f"{c}_h"] = r.time_by_traffic_h[c]
    return out


def check_batched(net, origins, objective, vehicle, soc, prices, priced_for):
    """``trees`` equals one ``tree`` per origin; ``price_trees`` equals ``price_route`` on every
    tree path, for each (vehicle, soc, prices) of ``priced_for``."""
    batch = trees(net, origins, objective, vehicle=vehicle, soc=soc, prices=prices)
    assert batch.value.shape == batch.pred.shape == (len(origins), net.n_nodes)
    for r, o in enumerate(origins):
        one = tree(net, int(o), objective, vehicle=vehicle, soc=soc, prices=prices)
        np.testing.assert_allclose(batch.value[r], one.value, rtol=1e-12, atol=0)
        assert np.array_equal(batch.pred[r], one.pred), (objective, r)
    for v, s, p in priced_for:
        priced = price_trees(batch, v, soc=s, prices=p)
        assert set(priced) == set(route_figures(price_route(net, [], v, soc=s, prices=p,
                                                            origin="n0")))
        for r, o in enumerate(origins):
            t = batch.tree(r)
            for dest in range(net.n_nodes):
                got = {k: priced[k][r, dest] for k in priced}
                if not t.reachable(dest):
                    assert not got["feasible"] and math.isnan(got["cost_usd"])
                    continue
                want = route_figures(price_route(net, t.path(dest), v, soc=s, prices=p,
                                                 origin=net.node_ids[int(o)]))
                for k, w in want.items():
                    if k == "feasible":
                        assert bool(got[k]) == w, (k, v.name, s, r, dest)
                    else:
                        assert math.isclose(got[k], w, rel_tol=1e-12, abs_tol=1e-12), \
                            (k, v.name, s, r, dest, got[k], w)


@pytest.mark.parametrize("name", VEHICLES)
@TREE_SETTINGS
@given(case=networks())
def test_batched_least_cost_trees_equal_single_trees(library, name, case):
    net, origins = case
    v = library[name]
    for soc in SOCS:
        for prices in PRICES:
            check_batched(net, origins, "cost", v, soc, prices, [(v, soc, prices)])


@pytest.mark.parametrize("objective", ["distance", "time"])
@TREE_SETTINGS
@given(case=networks(), name=st.sampled_from(VEHICLES), soc=st.sampled_from(SOCS),
       prices=st.sampled_from(PRICES))
def test_batched_shortest_trees_equal_single_trees(library, objective, case, name, soc, prices):
    net, origins = case
    check_batched(net, origins, objective, None, 0.9, vpcro.Prices(),
                  [(library[name], soc, prices)])


# ---------------------------------------------------------------------------------------------
# Metrics on hand-built networks
# ---------------------------------------------------------------------------------------------

def two_routes(heavy_mi: float = 1.0, low_mi: float = 1.32) -> vpcro.Network:
    """o -> a -> t: two segments of ``heavy_mi`` in heavy traffic; o -> b -> t: two of
    ``low_mi`` in low traffic (one-way, so the pairs are o-a, o-b, o-t, a-t, b-t)."""
    return build_network(["o", "a", "b", "t"], [0, 0.01, 0.01, 0.02], [0, 0.01, -0.01, 0],
                         tail=[0, 1, 0, 2], head=[1, 3, 2, 3],
                         length_mi=[heavy_mi, heavy_mi, low_mi, low_mi],
                         traffic=[HEAVY, HEAVY, LOW, LOW])


def row(result, label, origin, destination) -> dict:
    """The pairs row of one case and pair, as a dict of plain values."""
    p = result.pairs
    hit = np.flatnonzero((p["case"] == label) & (p["origin"] == origin)
                         & (p["destination"] == destination))
    assert len(hit) == 1, (label, origin, destination)
    return {k: v[hit[0]].item() if hasattr(v[hit[0]], "item") else v[hit[0]]
            for k, v in p.items()}


def metrics(result, name, soc=0.9):
    return result.summary.vehicles[name][soc]


def test_cv_and_hev_prefer_different_routes(library):
    """o -> t: 2 mi heavy (via a) or 2.64 mi low (via b).

    Shortest distance: via a (2 < 2.64). Shortest time: via b (2.64/48.28 = 0.0547 h against
    2/7.05 = 0.284 h).
    CV (16.4 heavy, 52.8 low mi/gal): via a 2.75 * 2/16.4 = $0.33537, via b 2.75 * 2.64/52.8 =
    $0.13750, so least cost is via b: changed against shortest distance, saving
    (0.33537 - 0.13750)/0.33537 = 59.0 %; the same route as shortest time, not changed.
    HEV (48.0 heavy, 59.7 low): via a 2.75 * 2/48 = $0.11458, via b 2.75 * 2.64/59.7 = $0.12161,
    so least cost is via a: the shortest route (not changed), changed against shortest time,
    saving (0.12161 - 0.11458)/0.12161 = 5.78 %.
    """
    net = two_routes()
    res = run_study(net, make_cases([library["CV"], library["HEV"]], [0.9], []), keep_pairs=True)
    cv_a, cv_b = P_GAS * 2 / 16.4, P_GAS * 2.64 / 52.8
    hev_a, hev_b = P_GAS * 2 / 48.0, P_GAS * 2.64 / 59.7
    assert cv_b < cv_a and hev_a < hev_b  # the two vehicles disagree

    cv = row(res, "CV", "o", "t")
    assert cv["distance_distance_mi"] == pytest.approx(2.0)
    assert cv["time_distance_mi"] == pytest.approx(2.64)
    assert cv["cost_distance_mi"] == pytest.approx(2.64)
    assert cv["cost_heavy_mi"] == 0 and cv["cost_low_mi"] == pytest.approx(2.64)
    assert cv["distance_cost_usd"] == pytest.approx(cv_a, rel=1e-12)
    assert cv["cost_cost_usd"] == pytest.approx(cv_b, rel=1e-12)
    assert cv["changed_vs_distance"] and not cv["changed_vs_time"]
    assert cv["saving_vs_distance_pct"] == pytest.approx(100 * (cv_a - cv_b) / cv_a, rel=1e-12)
    assert cv["saving_vs_distance_pct"] == pytest.approx(59.0, abs=0.05)
    assert cv["saving_vs_time_pct"] == 0.0

    hev = row(res, "HEV", "o", "t")
    assert hev["cost_distance_mi"] == pytest.approx(2.0)
    assert hev["cost_cost_usd"] == pytest.approx(hev_a, rel=1e-12)
    assert hev["time_cost_usd"] == pytest.approx(hev_b, rel=1e-12)
    assert not hev["changed_vs_distance"] and hev["changed_vs_time"]
    assert hev["saving_vs_distance_pct"] == 0.0
    assert hev["saving_vs_time_pct"] == pytest.approx(100 * (hev_b - hev_a) / hev_b, rel=1e-12)
    assert hev["saving_vs_time_pct"] == pytest.approx(5.78, abs=0.005)

    # Every other pair has one route only: 1 changed pair of 5 for each vehicle.
    s_cv, s_hev = metrics(res, "CV"), metrics(res, "HEV")
    assert res.summary.pairs == s_cv.pairs == 5
    assert s_cv.vs_shortest_distance == ChangedRoutes(
        changed_pct=20.0, changed_pairs=1,
        avg_saving_pct=pytest.approx(100 * (cv_a - cv_b) / cv_a, rel=1e-12),
        max_saving_pct=pytest.approx(100 * (cv_a - cv_b) / cv_a, rel=1e-12))
    assert s_cv.vs_shortest_time.changed_pct == 0.0
    assert s_hev.vs_shortest_distance.changed_pct == 0.0
    assert s_hev.vs_shortest_time.changed_pct == 20.0
    assert s_hev.vs_shortest_time.avg_saving_pct == pytest.approx(
        100 * (hev_b - hev_a) / hev_b, rel=1e-12)
    # The map sample: CV, HEV and the shortest route are not all different here.
    assert "cv_hev" not in res.samples


def test_exactly_equal_costs_are_not_changed(library):
    """Two parallel roads o -> t: 16.4 mi heavy and 52.8 mi low. For the CV each takes exactly
    one gallon (16.4/16.4 = 52.8/52.8 = 1, exact in floating point), $2.75 either way.
    Shortest distance takes the heavy road, shortest time the low one (52.8/48.28 = 1.09 h
    against 16.4/7.05 = 2.33 h): whichever the least-cost search keeps, one strategy drove the
    other road at exactly the same cost, which is not a changed route and saves nothing."""
    net = build_network(["o", "t"], [0, 0.01], [0, 0], tail=[0, 0], head=[1, 1],
                        length_mi=[16.4, 52.8], traffic=[HEAVY, LOW])
    res = run_study(net, make_cases([library["CV"]], [0.9], []), keep_pairs=True)
    r = row(res, "CV", "o", "t")
    assert r["distance_distance_mi"] == pytest.approx(16.4)
    assert r["time_distance_mi"] == pytest.approx(52.8)
    assert r["distance_cost_usd"] == r["time_cost_usd"] == r["cost_cost_usd"] == P_GAS
    assert not r["changed_vs_distance"] and not r["changed_vs_time"]
    assert r["saving_vs_distance_pct"] == r["saving_vs_time_pct"] == 0.0
    m = metrics(res, "CV")
    for other in ("distance", "time"):
        assert m.vs(other) == ChangedRoutes(changed_pct=0.0, changed_pairs=0,
                                            avg_saving_pct=0.0, max_saving_pct=0.0)


def test_mirror_image_routes_tie(library):
    """o -> a -> t is 1 mi heavy then 2 mi average, o -> b -> t the same two roads in the other
    order: every objective and every vehicle's cost are the same sums in another order (exactly
    equal), so no strategy's route is ever cheaper than another's; and a 1e-12 relative
    difference (o -> c -> t, a hair longer) is a tie too."""
    net = build_network(
        ["o", "a", "b", "c", "t"], [0, 1, 1, 1, 2], [0, 1, -1, 2, 0],
        tail=[0, 1, 0, 2, 0, 3], head=[1, 4, 2, 4, 3, 4],
        length_mi=[1.0, 2.0, 2.0, 1.0, 1.0, 2.0 * (1 + 1e-12)],
        traffic=[HEAVY, AVERAGE, AVERAGE, HEAVY, HEAVY, AVERAGE])
    res = run_study(net, make_cases([library[v] for v in VEHICLES], [0.9, 0.3], ["PHEV20"]), keep_pairs=True)
    assert not res.pairs["changed_vs_distance"].any()
    assert not res.pairs["changed_vs_time"].any()
    assert not res.pairs["changed_vs_top_soc"].any()
    assert not res.pairs["saving_vs_distance_pct"].any()
    for socs in res.summary.vehicles.values():
        for m in socs.values():
            assert m.vs_shortest_distance.changed_pct == 0.0
            assert m.vs_shortest_time.changed_pct == 0.0


def test_phev_route_changes_with_soc(library):
    """The same two routes for a PHEV20 (4.2 heavy, 5.7 low mi/kWh; 45.7 heavy, 58.6 low mi/gal).

    At SOC 0.9 it has 9.9 * 0.6 = 5.94 kWh: all electric, via a 2/4.2 = 0.4762 kWh, via b
    2.64/5.7 = 0.4632 kWh, so least cost is via b, 0.114 * 2.64/5.7 = $0.05280.
    At SOC 0.3 it has nothing usable: all gasoline, via a 2/45.7 = 0.04376 gal ($0.12035), via b
    2.64/58.6 = 0.04505 gal ($0.12389), so least cost is via a. The SOC-0.9 route (via b) costs
    more at SOC 0.3 than SOC 0.3's own: the route changed, for 1 of the 5 pairs (20 %).
    """
    net = two_routes()
    phev = library["PHEV20"]
    res = run_study(net, make_cases([phev], [0.9, 0.3], ["PHEV20"]), keep_pairs=True)
    assert [c.label for c in res.cases] == ["PHEV20 @ 90%", "PHEV20 @ 30%"]
    full, empty = row(res, "PHEV20 @ 90%", "o", "t"), row(res, "PHEV20 @ 30%", "o", "t")
    assert full["cost_distance_mi"] == pytest.approx(2.64)
    assert full["cost_cost_usd"] == pytest.approx(P_ELE * 2.64 / 5.7, rel=1e-12)
    assert full["cost_gal"] == 0.0 and not full["changed_vs_top_soc"]
    assert empty["cost_distance_mi"] == pytest.approx(2.0)
    assert empty["cost_kwh"] == 0.0
    assert empty["cost_cost_usd"] == pytest.approx(P_GAS * 2 / 45.7, rel=1e-12)
    assert P_GAS * 2 / 45.7 < P_GAS * 2.64 / 58.6
    assert empty["changed_vs_top_soc"]
    # Only o -> t has two routes.
    assert res.pairs["changed_vs_top_soc"].sum() == 1
    assert res.summary.soc_study == {
        "PHEV20": SocStudy(reference_soc=0.9, changed_pct={0.3: 20.0})}
    assert res.summary.to_dict()["soc_study"] == {
        "PHEV20": {"reference_soc": 0.9, "changed_pct": {"0.3": 20.0}}}
    # The report's sample is this trip, with each SOC's own route.
    sample = res.samples["phev_soc"]
    assert (sample.origin, sample.destination) == ("o", "t")
    assert [r.nodes for r in sample.routes.values()] == [["o", "b", "t"], ["o", "a", "t"]]
    # Each route priced at both SOCs: its own column repeats its cost, and at SOC 0.3 the SOC
    # 0.9 route costs more than SOC 0.3's own (which is why the route changed).
    assert [(c.vehicle.name, c.soc) for c in sample.states] == [("PHEV20", 0.9),
                                                                 ("PHEV20", 0.3)]
    for k, (label, r) in enumerate(sample.routes.items()):
        assert sample.repriced[label][k].cost_usd == r.cost_usd
    assert sample.repriced["PHEV20 @ 90%"][1].cost_usd > \
        sample.repriced["PHEV20 @ 30%"][1].cost_usd
    # The battery's reach at SOC 0.3: nothing usable, every trip on gasoline; the five pairs
    # are 1, 1.32, 2 (o -> a -> t), 1 and 1.32 mi.
    (reach,) = res.reach
    assert reach.case is res.cases[1]
    assert reach.usable_kwh == 0.0 and reach.electric_mi == (0.0, 0.0)
    assert reach.gasoline_pct == 100.0
    assert reach.longest_trip_mi == pytest.approx(2.0)
    assert reach.mean_trip_mi == pytest.approx(6.64 / 5)


def test_soc_reference_is_the_highest_soc_in_any_order(library):
    """Cases given lowest SOC first still compare against the highest SOC's routes."""
    net = two_routes()
    phev = library["PHEV20"]
    res = run_study(net, [Case(phev, 0.3), Case(phev, 0.9)], keep_pairs=True)
    assert res.summary.soc_study["PHEV20"] == SocStudy(reference_soc=0.9,
                                                       changed_pct={0.3: 20.0})
    assert row(res, "PHEV20 @ 30%", "o", "t")["changed_vs_top_soc"]


def test_socs_that_do_not_print_short_stay_apart(library):
    """SOCs one percent apart (or finer) keep their own labels, keys and rows."""
    net = two_routes()
    cases = make_cases([library["PHEV20"]], [0.9, 0.321, 0.324, 0.1234567], ["PHEV20"])
    labels = [c.label for c in cases]
    assert labels == ["PHEV20 @ 90%", "PHEV20 @ 32.4%", "PHEV20 @ 32.1%", "PHEV20 @ 12.3457%"]
    res = run_study(net, cases, keep_pairs=True)
    entry = res.summary.vehicles["PHEV20"]
    assert set(entry) == {0.9, 0.321, 0.324, 0.1234567}
    assert all(m.pairs == 5 for m in entry.values())
    assert set(res.summary.soc_study["PHEV20"].changed_pct) == {0.321, 0.324, 0.1234567}
    # summary.json's string keys read back as the same SOCs, none lost to another.
    written = res.summary.to_dict()
    assert {float(k) for k in written["vehicles"]["PHEV20"]["soc"]} == {
        0.9, 0.321, 0.324, 0.1234567}
    assert {float(k) for k in written["soc_study"]["PHEV20"]["changed_pct"]} == {
        0.321, 0.324, 0.1234567}
    json.dumps(written, allow_nan=False)


def test_no_pairs_gives_zeros_not_nan(library, tmp_path):
    """A sample of origins with no way out: no pairs, and a summary that is still valid JSON."""
    net = two_routes()
    res = run_study(net, make_cases([library["CV"], library["PHEV20"]], [0.9, 0.3], ["PHEV20"]),
                    origins=np.array([3]), keep_pairs=True)  # t has no outgoing segment
    assert res.summary.pairs == 0
    write_study(res, tmp_path / "out", figures=False)
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["pairs"] == 0
    assert res.reach[0].mean_trip_mi is None and res.reach[0].gasoline_pct is None


def test_study_result_repr_is_short(helsinki_sample):
    """Not the network and the pair arrays: what the study is, in one line."""
    name = helsinki_sample.summary.network.name
    assert repr(helsinki_sample) == (
        f"StudyResult(network={name!r}, cases={len(helsinki_sample.cases)}, origins=40, "
        f"pairs={helsinki_sample.summary.pairs})")
    assert len(repr(helsinki_sample)) < 200


def test_mixed_integer_and_string_node_ids_are_written(library, tmp_path):
    import pyarrow.parquet as pq

    net = build_network(["a", 1, "b"], [0, 1, 2], [0, 0, 0], tail=[0, 1, 2, 1],
                        head=[1, 2, 0, 0], length_mi=[1.0] * 4, traffic=[0] * 4)
    res = run_study(net, make_cases([library["CV"]], [0.9], []), keep_pairs=True)
    write_study(res, tmp_path / "out", figures=False)
    for name in ("routes", "cases"):
        table = pq.read_table(tmp_path / "out" / name)
        assert set(table.column("origin").to_pylist()) == {"a", "1", "b"}, name
        assert set(table.column("destination").to_pylist()) == {"a", "1", "b"}, name


def test_repeated_vehicle_is_refused(library):
    with pytest.raises(vpcro.VpcroError, match="twice"):
        make_cases([library["CV"], library["cv"]], [0.9], [])


def test_soc_vehicles_by_default_are_the_papers_or_the_smallest_plug_in(library):
    """PHEV20 where it is studied; else the plug-in hybrid with the smallest battery (whose
    routes depend the most on the SOC); else none. Named SOC vehicles must be studied."""
    def soc_labels(names, **kw):
        cases = make_cases([library[n] for n in names], [0.9, 0.4], **kw)
        return [c.label for c in cases if c.soc != 0.9]

    assert default_soc_vehicles([library[v] for v in VEHICLES]) == ("PHEV20",)
    assert soc_labels(VEHICLES) == ["PHEV20 @ 40%"]
    assert soc_labels(["CV", "PHEV60", "PHEV40", "BEV100"]) == ["PHEV40 @ 40%"]
    assert soc_labels(["CV", "HEV", "BEV100"]) == []
    with pytest.raises(vpcro.VpcroError, match="not among the study's vehicles"):
        make_cases([library["CV"]], [0.9], ["PHEV20"])


def test_a_summary_with_an_infinity_is_one_clear_error_and_writes_nothing(small_result,
                                                                          tmp_path, monkeypatch):
    """json.dumps(allow_nan=False) refuses NaN and infinities; the study says which number."""
    monkeypatch.setattr(type(small_result.summary), "to_dict",
                        lambda self: {"vehicles": {"CV": [1.0, float("inf")]}})
    with pytest.raises(vpcro.VpcroError) as err:
        write_study(small_result, tmp_path / "study", figures=False)
    assert "summary.json cannot be written: vehicles/CV/1 is inf" in str(err.value)
    assert "\n" not in str(err.value)
    assert list(tmp_path.iterdir()) == []
    monkeypatch.setattr(type(small_result.summary), "to_dict",
                        lambda self: {float("nan"): 1.0})  # a key: named by json's own words
    with pytest.raises(vpcro.VpcroError, match="summary.json cannot be written: .*nan"):
        write_study(small_result, tmp_path / "study", figures=False)


# ---------------------------------------------------------------------------------------------
# summary.json recomputed from the pairs file
# ---------------------------------------------------------------------------------------------

#: The pairs dataset's columns (``vpcro.study.dataset``): the routes that do not depend on the
#: vehicle, once per pair, and each case's, partitioned by vehicle and SOC. Low traffic is the
#: rest of the miles and hours, not stored.
ROUTE_SUMS = ("mi", "h", "average_mi", "heavy_mi", "average_h", "heavy_h")
ROUTE_COLUMNS = ["origin", "destination",
                 *(f"{s}_{name}" for s in ("distance", "time") for name in ROUTE_SUMS)]
CASE_COLUMNS = ["origin", "destination", "cost_route", *(f"cost_{n}" for n in ROUTE_SUMS),
                *(f"{s}_usd" for s in STRATEGIES), "cost_kwh", "cost_gal",
                *(f"{s}_feasible" for s in STRATEGIES), "changed_vs_distance",
                "changed_vs_time", "changed_vs_top_soc"]


def read_dataset(folder: Path) -> tuple[dict[str, list], dict[str, list]]:
    """The written routes and cases datasets as columns of plain Python values (the cases with
    their Hive partition columns ``vehicle`` and ``soc``, as strings)."""
    import pyarrow.dataset as ds

    routes = ds.dataset(folder / "routes", format="parquet").to_table()
    cases = ds.dataset(folder / "cases", format="parquet", partitioning="hive").to_table()
    assert routes.column_names == ROUTE_COLUMNS
    assert cases.column_names == [*CASE_COLUMNS, "vehicle", "soc"]
    return routes.to_pydict(), cases.to_pydict()


def route_sums(cols: dict[str, list], prefix: str, i: int) -> dict[str, float]:
    """Row ``i``'s sums of one route (``{prefix}_mi``, ...) under the old names: miles, hours
    and miles and hours by traffic class, low traffic being the rest."""
    mi, h = cols[f"{prefix}_mi"][i], cols[f"{prefix}_h"][i]
    avg_mi, heavy_mi = cols[f"{prefix}_average_mi"][i], cols[f"{prefix}_heavy_mi"][i]
    avg_h, heavy_h = cols[f"{prefix}_average_h"][i], cols[f"{prefix}_heavy_h"][i]
    return {"distance_mi": mi, "time_h": h, "low_mi": mi - avg_mi - heavy_mi,
            "average_mi": avg_mi, "heavy_mi": heavy_mi, "low_h": h - avg_h - heavy_h,
            "average_h": avg_h, "heavy_h": heavy_h}


def read_pairs(folder: Path, label_of) -> dict[str, list]:
    """The written pairs, one row per pair and case, with the old wide columns: each case row
    joined to its pair's routes on (origin, destination); where ``cost_route`` names a
    baseline, the least-cost route's sums are that route's in ``routes`` (null in ``cases``).
    ``label_of(vehicle, soc)`` names a case."""
    routes, cases = read_dataset(folder)
    at = {(o, d): i for i, (o, d) in enumerate(zip(routes["origin"], routes["destination"]))}
    assert len(at) == len(routes["origin"]), "a pair twice in routes/"
    out: dict[str, list] = {k: [] for k in ("origin", "destination", "vehicle", "soc", "case")}
    for i in range(len(cases["origin"])):
        j = at[cases["origin"][i], cases["destination"][i]]
        vehicle, soc = cases["vehicle"][i], float(cases["soc"][i])
        row = {"origin": cases["origin"][i], "destination": cases["destination"][i],
               "vehicle": vehicle, "soc": soc, "case": label_of(vehicle, soc)}
        for s in ("distance", "time"):
            row.update({f"{s}_{k}": v for k, v in route_sums(routes, s, j).items()})
        own = [cases[f"cost_{n}"][i] for n in ROUTE_SUMS]
        which = cases["cost_route"][i]
        assert which in ("distance", "time", "own"), which
        # The cost route's sums are stored exactly where it is its own route.
        assert all(x is not None for x in own) if which == "own" else \
            all(x is None for x in own), (which, own)
        sums = route_sums(cases, "cost", i) if which == "own" else route_sums(routes, which, j)
        row.update({f"cost_{k}": v for k, v in sums.items()})
        for s in STRATEGIES:
            row[f"{s}_cost_usd"] = cases[f"{s}_usd"][i]
            row[f"{s}_feasible"] = cases[f"{s}_feasible"][i]
        row["cost_kwh"], row["cost_gal"] = cases["cost_kwh"][i], cases["cost_gal"][i]
        for k in ("changed_vs_distance", "changed_vs_time", "changed_vs_top_soc"):
            row[k] = cases[k][i]
        for k, v in row.items():
            out.setdefault(k, []).append(v)
    return out


#: Two float32 roundings apart at most, relative (2**-24 each), with room to spare.
F32 = 2.5e-7
#: summary.json's figures are float64 over float64 pairs; the recomputation reads float32.
MEAN_REL, MEAN_ABS = 1e-5, 1e-6
#: Figures counted from the stored flags alone, recomputed exactly.
EXACT = {"pairs", "changed_pairs", "changed_pct", "infeasible_pct"}


def mean(xs) -> float:
    xs = list(xs)
    return math.fsum(xs) / len(xs) if xs else 0.0


def recompute_summary(cols: dict[str, list]) -> dict:
    """The study's figures from the pairs alone, by the definitions in the docstring of
    ``vpcro.study.run``, written out independently of it."""
    n = len(cols["case"])
    by_case: dict[str, list[int]] = {}
    for i in range(n):
        by_case.setdefault(cols["case"][i], []).append(i)
    out: dict = {"vehicles": {}, "soc_study": {}}
    socs_of: dict[str, dict[float, list[int]]] = {}
    for label, idx in by_case.items():
        vehicle = {cols["vehicle"][i] for i in idx}
        soc = {cols["soc"][i] for i in idx}
        assert len(vehicle) == len(soc) == 1, label
        vehicle, soc = vehicle.pop(), soc.pop()
        socs_of.setdefault(vehicle, {})[soc] = idx
        m: dict = {"label": label, "pairs": len(idx)}
        least = [cols["cost_cost_usd"][i] for i in idx]
        for other, key in (("distance", "vs_shortest_distance"), ("time", "vs_shortest_time")):
            theirs = [cols[f"{other}_cost_usd"][i] for i in idx]
            flags = [cols[f"changed_vs_{other}"][i] for i in idx]
            # The flags were set in float64 (strictly cheaper beyond 1e-9); the costs are
            # stored in float32: they agree beyond float32's rounding (F32).
            for a, b, f in zip(least, theirs, flags):
                assert a <= b * (1 + F32), (label, other, a, b)  # least cost is the cheapest
                assert f or a >= b * (1 - F32), (label, other, a, b)  # cheaper: changed
            savings = [100 * (b - a) / b for a, b, f in zip(least, theirs, flags) if f]
            m[key] = {"changed_pct": 100.0 * sum(flags) / len(idx) if idx else 0.0,
                      "changed_pairs": sum(flags), "avg_saving_pct": mean(savings),
                      "max_saving_pct": max(savings, default=0.0)}
        m["traffic_shares"] = {"distance": {}, "time": {}}
        for s in STRATEGIES:
            for dim, total_col, unit in (("distance", "distance_mi", "mi"),
                                         ("time", "time_h", "h")):
                total = math.fsum(cols[f"{s}_{total_col}"][i] for i in idx)
                m["traffic_shares"][dim][s] = {
                    c: math.fsum(cols[f"{s}_{c}_{unit}"][i] for i in idx) / total if total else 0.0
                    for c in CLASSES}
        for key, col in (("mean_distance_mi", "distance_mi"), ("mean_time_h", "time_h"),
                         ("mean_cost_usd", "cost_usd")):
            m[key] = {s: mean(cols[f"{s}_{col}"][i] for i in idx) for s in STRATEGIES}
        m["infeasible_pct"] = {s: 100.0 * sum(not cols[f"{s}_feasible"][i] for i in idx)
                               / len(idx) for s in STRATEGIES}
        out["vehicles"].setdefault(vehicle, {"soc": {}})["soc"][soc] = m
    for vehicle, socs in socs_of.items():
        if len(socs) > 1:
            top = max(socs)
            assert not any(cols["changed_vs_top_soc"][i] for i in socs[top])
            out["soc_study"][vehicle] = {"reference_soc": top, "changed_pct": {
                s: 100.0 * sum(cols["changed_vs_top_soc"][i] for i in idx) / len(idx)
                for s, idx in socs.items() if s != top}}
    out["pairs"] = len(next(iter(by_case.values()))) if by_case else 0
    out["origins"] = len(set(cols["origin"]))
    return out


def assert_close(got, want, where="summary", exact=False) -> None:
    """Nested dicts equal: the same keys; counts and the percentages of flagged pairs (under an
    ``EXACT`` key) exactly; other numbers (means, shares, savings: from float32 values) to a
    relative ``MEAN_REL``; the rest exactly."""
    if isinstance(want, dict):
        assert isinstance(got, dict) and set(got) == set(want), (where, got, want)
        for k in want:
            assert_close(got[k], want[k], f"{where}/{k}", exact or k in EXACT)
    elif (isinstance(want, float) or isinstance(got, float)) and not exact:
        assert math.isclose(got, want, rel_tol=MEAN_REL, abs_tol=MEAN_ABS), (where, got, want)
    else:
        assert got == want, (where, got, want)


def assert_summary_matches(written: dict, mine: dict) -> None:
    """``summary.json`` against the recomputed figures (SOC keys matched by value)."""
    assert written["pairs"] == mine["pairs"]
    assert set(written["vehicles"]) == set(mine["vehicles"])
    for vehicle, entry in written["vehicles"].items():
        # Money against time is checked against its own reference (test_study_timevalue).
        assert_close({float(k): {f: x for f, x in v.items()
                                 if f not in ("minutes_per_usd_saved", "value_of_time")}
                      for k, v in entry["soc"].items()},
                     mine["vehicles"][vehicle]["soc"], f"vehicles/{vehicle}")
    assert set(written["soc_study"]) == set(mine["soc_study"])
    for vehicle, s in written["soc_study"].items():
        assert_close({"reference_soc": s["reference_soc"],
                      "changed_pct": {float(k): v for k, v in s["changed_pct"].items()}},
                     mine["soc_study"][vehicle], f"soc_study/{vehicle}")


@pytest.fixture(scope="module")
def helsinki():
    return vpcro.load_network(vpcro.formats.geojson.shipped_network_path("helsinki"))


@pytest.fixture(scope="module")
def helsinki_sample(helsinki, library):
    """The default network, 40 origins drawn with seed 3, five vehicles, two of them at three
    SOCs (the BEV100 at 0.301 runs out on some routes: infeasible ones are in the file)."""
    cases = make_cases([library[v] for v in ("CV", "HEV", "PHEV20", "PHEV60", "BEV100")],
                       [0.9, 0.301, 0.2], ["PHEV20", "BEV100"])
    return run_study(helsinki, cases, origins=pick_origins(helsinki, 40, 3), seed=3, keep_pairs=True)


def labels_of(cases):
    """``read_pairs``' ``label_of`` for a study's cases (vehicle name, SOC) -> label."""
    by = {(c.vehicle.name, c.soc): c.label for c in cases}
    return lambda vehicle, soc: by[vehicle, soc]


def assert_dataset_holds_the_pairs(cols: dict[str, list], pairs: dict[str, np.ndarray]):
    """The dataset read back (``read_pairs``) is the study's kept pairs, row for row, numbers
    to float32's rounding."""
    key = list(zip(pairs["case"], pairs["origin"].tolist(), pairs["destination"].tolist()))
    at = {k: i for i, k in enumerate(key)}
    assert len(at) == len(key) == len(cols["case"])
    rows = np.array([at[k] for k in zip(cols["case"], cols["origin"], cols["destination"])])
    assert sorted(rows.tolist()) == list(range(len(key)))
    for name, values in cols.items():
        if name in ("case", "origin", "destination"):
            continue
        want = pairs[name][rows]
        if want.dtype == bool or want.dtype == object:
            assert np.array_equal(np.asarray(values, dtype=want.dtype), want), name
        else:
            np.testing.assert_allclose(np.asarray(values, dtype=float), want, rtol=F32,
                                       atol=1e-6, err_msg=name)


def test_summary_recomputed_from_pairs_file_default_network(helsinki_sample, tmp_path):
    written = write_study(helsinki_sample, tmp_path / "out", figures=False)
    assert written["routes"].name == "routes" and written["cases"].name == "cases"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [MARKER, "cases", "routes",
                                                                      "summary.json"]
    summary = json.loads(written["summary"].read_text(encoding="utf-8"))
    assert summary["sampled"] is True and summary["seed"] == 3 and summary["origins"] == 40
    cols = read_pairs(tmp_path / "out", labels_of(helsinki_sample.cases))
    assert_dataset_holds_the_pairs(cols, helsinki_sample.pairs)
    mine = recompute_summary(cols)
    assert mine["origins"] == 40  # the network is strongly connected: every origin has pairs
    assert_summary_matches(summary, mine)
    # The sample exercises what it should: changed routes, infeasible BEV routes, SOC changes.
    bev = mine["vehicles"]["BEV100"]["soc"]
    assert 0 < bev[0.301]["infeasible_pct"]["cost"] < 100
    assert bev[0.2]["infeasible_pct"]["cost"] == 100
    assert mine["soc_study"]["PHEV20"]["changed_pct"][0.2] > 0
    assert mine["vehicles"]["CV"]["soc"][0.9]["vs_shortest_distance"]["changed_pairs"] > 0


def test_summary_recomputed_from_pairs_file_hand_built(library, tmp_path):
    net = two_routes()
    res = run_study(net, make_cases([library[v] for v in VEHICLES], [0.9, 0.32, 0.3],
                                    ["PHEV20", "BEV100"]), keep_pairs=True)
    write_study(res, tmp_path / "out", figures=False)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text(encoding="utf-8"))
    mine = recompute_summary(read_pairs(tmp_path / "out", labels_of(res.cases)))
    assert summary["sampled"] is False and summary["origins"] == 4
    assert mine["origins"] == 3  # t has no way out
    assert_summary_matches(summary, mine)
    # SOC 0.32 leaves 9.9 * 0.02 = 0.198 kWh, short of either route's first segment (1.32/5.7
    # = 0.2316, 1/4.2 = 0.2381 kWh): both spend it and go on gasoline, via a for
    # 2.75 * (1 - 4.2 * 0.198 + 1)/45.7 = $0.07031 against via b 2.75 * (1.32 - 5.7 * 0.198 +
    # 1.32)/58.6 = $0.07093 (plus $0.02257 of electricity each), so the route changes there too.
    assert P_GAS * (2 - 4.2 * 0.198) / 45.7 < P_GAS * (2.64 - 5.7 * 0.198) / 58.6
    assert mine["soc_study"]["PHEV20"]["changed_pct"] == {0.32: 20.0, 0.3: 20.0}


# ---------------------------------------------------------------------------------------------
# Determinism
# ---------------------------------------------------------------------------------------------

def test_same_seed_same_study_other_seed_other_sample(helsinki, library, tmp_path):
    import pyarrow.parquet as pq
    cases = make_cases([library[v] for v in ("CV", "PHEV20")], [0.9, 0.2], ["PHEV20"])

    def once(seed, out):
        res = run_study(helsinki, cases, origins=pick_origins(helsinki, 25, seed), seed=seed, keep_pairs=True)
        write_study(res, tmp_path / out, figures=False)
        return res

    a, b, c = once(7, "a"), once(7, "b"), once(8, "c")
    assert (tmp_path / "a" / "summary.json").read_bytes() == \
        (tmp_path / "b" / "summary.json").read_bytes()
    for name in ("routes", "cases"):
        files = {p.relative_to(tmp_path / "a") for p in (tmp_path / "a" / name).rglob("*")}
        assert files == {p.relative_to(tmp_path / "b")
                         for p in (tmp_path / "b" / name).rglob("*")}, name
        first = pq.read_table(tmp_path / "a" / name)
        assert first.num_rows > 0, name
        assert first.equals(pq.read_table(tmp_path / "b" / name)), name
    for key, col in a.pairs.items():
        assert np.array_equal(col, b.pairs[key]), key
    assert np.array_equal(a.origins, b.origins)
    assert not np.array_equal(a.origins, c.origins)
    assert set(a.pairs["origin"]) != set(c.pairs["origin"])
    assert json.loads((tmp_path / "c" / "summary.json").read_text())["seed"] == 8


# ---------------------------------------------------------------------------------------------
# Bad arguments through the real command
# ---------------------------------------------------------------------------------------------

BAD_ARGS = {
    "unknown vehicle": ["--vehicles", "CV,Trabant"],
    "soc above 1": ["--socs", "0.9,1.5"],
    "soc below 0": ["--socs", "0.9,-0.1"],
    "soc not a number": ["--socs", "0.9,half"],
    "soc in percent without its %": ["--socs", "90,60"],
    "repeated soc": ["--socs", "0.9,0.4,0.9"],
    "too many origins": ["--origins", "100000"],
    "zero origins": ["--origins", "0"],
    "soc vehicle not studied": ["--vehicles", "CV,HEV", "--soc-vehicles", "PHEV20"],
    "repeated vehicle": ["--vehicles", "CV,HEV,cv"],
    "negative seed": ["--seed", "-1"],
    "no such vehicle file": ["--vehicles", "mine.toml"],
    "infinite price": ["--gasoline-price", "inf"],
    # Refused by the prices or, as an infinite cost, by the summary: one line either way.
    "overflowing price": ["--gasoline-price", "1e308", "--origins", "2"],
}


def test_bad_arguments_exit_2_with_one_line(tmp_path):
    assert VPCRO.exists(), VPCRO
    env = {k: v for k, v in os.environ.items() if k != "VPCRO_NETWORK"}
    procs = {}
    for name, args in BAD_ARGS.items():
        out = tmp_path / name.replace(" ", "-") / "study"
        out.parent.mkdir()
        procs[name] = (out, subprocess.Popen(
            [str(VPCRO), "study", "--no-figures", "--out", str(out), *args], env=env,
            cwd=out.parent, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    for name, (out, proc) in procs.items():
        stdout, stderr = proc.communicate(timeout=60)
        assert proc.returncode == 2, (name, stdout, stderr)
        lines = stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith("vpcro:"), (name, stderr)
        assert "Traceback" not in stderr + stdout
        assert list(out.parent.iterdir()) == [], name  # no output, no temporary folder


# ---------------------------------------------------------------------------------------------
# All or nothing
# ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def small_result(library):
    return run_study(two_routes(), make_cases([library["CV"], library["PHEV20"]], [0.9, 0.3],
                                              ["PHEV20"]), keep_pairs=True)


@pytest.fixture(scope="module")
def other_result(library):
    return run_study(two_routes(1.1, 1.3), make_cases([library["HEV"]], [0.9], []), keep_pairs=True)


def snapshot(folder: Path) -> dict[str, bytes | None]:
    """Every file and folder under ``folder`` (the datasets' parts too), by relative path."""
    return {str(p.relative_to(folder)): None if p.is_dir() else p.read_bytes()
            for p in sorted(folder.rglob("*"))}


def test_failure_after_summary_leaves_nothing(small_result, tmp_path):
    out = tmp_path / "study"
    with pytest.raises(RuntimeError, match="injected"):
        write_study(small_result, out, figures=False, fail_after="summary")
    assert list(tmp_path.iterdir()) == []


def test_failure_keeps_the_older_study(small_result, other_result, tmp_path):
    out = tmp_path / "study"
    write_study(other_result, out, figures=False)
    before = snapshot(out)
    assert set(before) >= {"summary.json", "routes", "routes/part-00000.parquet"}
    with pytest.raises(RuntimeError, match="injected"):
        write_study(small_result, out, figures=False, fail_after="summary", force=True)
    assert [p.name for p in tmp_path.iterdir()] == ["study"]
    assert snapshot(out) == before


def test_keyboard_interrupt_mid_way_leaves_nothing(small_result, other_result, tmp_path,
                                                   monkeypatch):
    def interrupted(self, columns, path):  # the first part of the pairs dataset, half written
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"half a file")
        raise KeyboardInterrupt

    monkeypatch.setattr(PairsWriter, "_write", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_study(small_result, tmp_path / "study", figures=False)
    assert list(tmp_path.iterdir()) == []
    monkeypatch.undo()

    write_study(other_result, tmp_path / "study", figures=False)
    before = snapshot(tmp_path / "study")
    monkeypatch.setattr(PairsWriter, "_write", interrupted)
    with pytest.raises(KeyboardInterrupt):  # another study: replaced only when forced
        write_study(small_result, tmp_path / "study", figures=False, force=True)
    assert [p.name for p in tmp_path.iterdir()] == ["study"]
    assert snapshot(tmp_path / "study") == before


def test_interrupt_at_the_swap_keeps_the_older_study(small_result, other_result, tmp_path,
                                                     monkeypatch):
    """The new study takes the old one's place in one step; an interrupt there must not lose
    it (tests/test_outputs.py kills the writer at every step)."""
    out = tmp_path / "study"
    write_study(other_result, out, figures=False)
    before = snapshot(out)

    def exchange(a, b):
        raise KeyboardInterrupt

    monkeypatch.setattr("vpcro._io.exchange", exchange)
    with pytest.raises(KeyboardInterrupt):
        write_study(small_result, out, figures=False, force=True)
    monkeypatch.undo()
    assert [p.name for p in tmp_path.iterdir()] == ["study"]
    assert snapshot(out) == before


# ---------------------------------------------------------------------------------------------
# The command end to end
# ---------------------------------------------------------------------------------------------

def run_cli(args, monkeypatch, capsys):
    from vpcro import cli

    monkeypatch.delenv("VPCRO_NETWORK", raising=False)
    cli.main(["study", *args])
    return capsys.readouterr()


def test_cli_study_without_figures(tmp_path, monkeypatch, capsys):
    out = tmp_path / "study"
    got = run_cli(["--origins", "20", "--no-figures", "--out", str(out)], monkeypatch, capsys)
    names = sorted(p.name for p in out.iterdir())
    assert names == [MARKER, "cases", "routes", "summary.json"]
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summary["origins"] == 20 and summary["sampled"] and summary["seed"] == 0
    # The default network: Porto's main roads at the morning peak, and its other periods on the
    # same sample (it is smaller than the comparison's default sample).
    assert summary["network"]["nodes"] == 2820 and summary["network"]["period"]["name"] == "am-peak"
    assert {name: (s["origins"], s["network"]["period"]["name"])
            for name, s in summary["other_periods"].items()} == {
        "early-morning": (20, "early-morning"), "off-peak": (20, "off-peak")}
    assert set(summary["vehicles"]) == set(VEHICLES)
    assert set(summary["vehicles"]["PHEV20"]["soc"]) == {"0.9", "0.6", "0.4"}
    assert "20 origins" in got.out
    assert f"wrote cases/, routes/, summary.json to {out}" in got.out
    assert "pairs dataset: " in got.out and " MB of Parquet, every pair, in " in got.out
    assert [p.name for p in tmp_path.iterdir()] == ["study"]


def test_cli_study_with_report(tmp_path, monkeypatch, capsys):
    report = pytest.importorskip("vpcro.study.report")
    out = tmp_path / "study"
    # SOC 0.2 makes the PHEV20's routes change, so both map samples exist.
    run_cli(["--origins", "20", "--socs", "0.9,0.2", "--out", str(out)], monkeypatch, capsys)
    names = {p.name for p in out.iterdir()}
    assert {"report.html", "report.md", "summary.json"} <= names
    html = (out / "report.html").read_text(encoding="utf-8")
    for fig in report.FIGURES:
        png = out / f"{fig}.png"
        assert png.exists(), fig
        data = base64.b64encode(png.read_bytes()).decode("ascii")
        assert f"data:image/png;base64,{data}" in html, fig
    assert [p.name for p in tmp_path.iterdir()] == ["study"]


def summary_of(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text(encoding="utf-8"))


def test_cli_soc_study_follows_the_vehicles(tmp_path, monkeypatch, capsys):
    """Without PHEV20 the SOC study takes the smallest plug-in hybrid studied, or is skipped;
    the printed text says which."""
    got = run_cli(["--vehicles", "CV", "--origins", "3", "--no-figures", "--out",
                   str(tmp_path / "cv")], monkeypatch, capsys)
    assert summary_of(tmp_path / "cv")["soc_study"] == {}
    assert "no SOC study: PHEV20 is not among the study's vehicles" in got.out
    got = run_cli(["--vehicles", "CV,PHEV60,PHEV40", "--origins", "3", "--no-figures", "--out",
                   str(tmp_path / "plug-ins")], monkeypatch, capsys)
    assert list(summary_of(tmp_path / "plug-ins")["soc_study"]) == ["PHEV40"]
    assert ("SOC study of PHEV40, the studied plug-in hybrid with the smallest battery: PHEV20 "
            "is not among the study's vehicles") in got.out
    assert "PHEV40 routes changed from SOC 90%: at 60% " in got.out
    got = run_cli(["--origins", "3", "--no-figures", "--out", str(tmp_path / "default")],
                  monkeypatch, capsys)
    assert "SOC study of" not in got.out and "no SOC study" not in got.out


MY_VEHICLES = """
[vehicles.MYPHEV]
base = "PHEV20"
battery_kwh = 12.0

[vehicles.MYCV]
base = "CV"
"""


def test_cli_vehicles_takes_a_vehicle_file(tmp_path, monkeypatch, capsys):
    """``--vehicles FILE`` studies the file's vehicles, in its order; names of the library win
    over a file of the same name (``./CV`` names the file)."""
    monkeypatch.chdir(tmp_path)
    Path("mycar.toml").write_text(MY_VEHICLES, encoding="utf-8")
    got = run_cli(["--vehicles", "mycar.toml", "--origins", "3", "--no-figures", "--out",
                   "file"], monkeypatch, capsys)
    summary = summary_of(tmp_path / "file")
    assert list(summary["vehicles"]) == ["MYPHEV", "MYCV"]
    assert set(summary["vehicles"]["MYPHEV"]["soc"]) == {"0.9", "0.6", "0.4"}
    assert "SOC study of MYPHEV" in got.out
    # The older spelling: the file adds to the library, --vehicles names what to study.
    run_cli(["--vehicle-file", "mycar.toml", "--vehicles", "CV,MYCV", "--origins", "3",
             "--no-figures", "--out", "names"], monkeypatch, capsys)
    assert list(summary_of(tmp_path / "names")["vehicles"]) == ["CV", "MYCV"]
    Path("CV").write_text("not a vehicle file", encoding="utf-8")
    run_cli(["--vehicles", "CV", "--origins", "3", "--no-figures", "--out", "name"],
            monkeypatch, capsys)
    assert list(summary_of(tmp_path / "name")["vehicles"]) == ["CV"]
    Path("other.toml").write_text(MY_VEHICLES, encoding="utf-8")
    for args in (["--vehicles", "./CV"], ["--vehicles", "mycar.toml", "--vehicle-file",
                                          "other.toml"]):
        with pytest.raises(SystemExit) as exited:
            run_cli([*args, "--origins", "3", "--no-figures", "--out", "bad"], monkeypatch,
                    capsys)
        assert exited.value.code == 2
        err = capsys.readouterr().err
        assert len(err.splitlines()) == 1 and err.startswith("vpcro: error:"), err
    assert not Path("bad").exists()


# ---------------------------------------------------------------------------------------------
# No user's file is lost: the real command against folders it must not replace
# ---------------------------------------------------------------------------------------------

def study_process(out: str, cwd: Path, **env: str) -> subprocess.Popen:
    """``vpcro study --out OUT`` on two origins without figures, started in ``cwd``."""
    environ = {k: v for k, v in os.environ.items() if k != "VPCRO_NETWORK"}
    return subprocess.Popen([str(VPCRO), "study", "--origins", "2", "--no-figures", "--out",
                             out], cwd=cwd, env={**environ, **env}, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_cli_refuses_folders_it_did_not_write(tmp_path):
    """A folder holding a user's file, the current folder, its parent and the home folder
    (``~`` as the shell expands it, and as given) are refused in one line, before the work."""
    user = tmp_path / "work" / "thesis"
    user.mkdir(parents=True)
    (user / "thesis.docx").write_bytes(b"four years of work")
    home = tmp_path / "home"
    home.mkdir()
    (home / ".profile").write_text("# mine\n", encoding="utf-8")
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    runs = {"a user's folder": study_process("thesis", user.parent),
            "the current folder": study_process(".", user),
            "its parent": study_process("..", user),
            "the home folder": study_process(str(home), user, HOME=str(home)),
            "~ as given": study_process("~", user, HOME=str(home))}
    for name, proc in runs.items():
        stdout, stderr = proc.communicate(timeout=60)
        assert proc.returncode == 2, (name, stdout, stderr)
        assert len(stderr.splitlines()) == 1 and stderr.startswith("vpcro: error:"), stderr
        assert "refusing" in stderr, (name, stderr)
    assert (user / "thesis.docx").read_bytes() == b"four years of work"
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before


def test_cli_second_study_replaces_the_first_and_a_killed_ones_leftovers(tmp_path):
    first = study_process("study", tmp_path)
    assert first.communicate(timeout=60)[0] and first.returncode == 0
    assert summary_of(tmp_path / "study")["origins"] == 2
    (tmp_path / "study" / "summary.json").write_text("{}", encoding="utf-8")  # to tell apart
    # What a study killed while filling leaves: a marked temporary folder with its pid.
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    leftover = tmp_path / f".study.vpcro-tmp-{dead.pid}-x1y2"
    leftover.mkdir()
    (leftover / MARKER).write_text("{}", encoding="utf-8")
    (leftover / "routes").mkdir()
    (leftover / "routes" / "part-00000.parquet").write_bytes(b"half a file")
    second = study_process("study", tmp_path)
    stdout, stderr = second.communicate(timeout=60)
    assert second.returncode == 0, stderr
    assert summary_of(tmp_path / "study")["origins"] == 2
    assert [p.name for p in tmp_path.iterdir()] == ["study"]
    assert sorted(p.name for p in (tmp_path / "study").iterdir()) == [
        MARKER, "cases", "routes", "summary.json"]


# ---------------------------------------------------------------------------------------------
# The study's one tolerance
# ---------------------------------------------------------------------------------------------

def test_the_study_states_its_tolerance_once_and_every_use_reads_it(monkeypatch):
    from vpcro.study import cases, chunks, summary
    from vpcro.study.report import prose

    tol = cases.TOLERANCE
    assert float(cases.TOLERANCE_TEXT) == tol
    other = np.array([1.0, 1.0])
    assert chunks.changed(other * (1 - 2 * tol), other).all()  # cheaper beyond it: changed
    assert not chunks.changed(other * (1 - tol / 2), other).any()  # within it: a tie
    # The words that define "changed" cite it.
    assert f"(1 - {cases.TOLERANCE_TEXT})" in summary.DEFINITIONS["changed"]
    assert f"relative tolerance {cases.TOLERANCE_TEXT}" in prose.WHY_DIFFER
    # Two SOCs within it are one (the paper's nominal SOC is the study's).
    assert summary._at_soc({0.6: 12.5}, 0.6 + tol / 2) == 12.5
    assert summary._at_soc({0.6: 12.5}, 0.6 + 2 * tol) is None
    monkeypatch.setattr(chunks, "TOLERANCE", 0.5)  # the rule reads the named constant
    assert chunks.changed(np.array([0.6]), np.array([1.0])).tolist() == [False]
    # No other module of the study writes the number itself.
    root = Path(vpcro.__file__).parent / "study"
    stated = [str(f.relative_to(root)) for f in sorted(root.rglob("*.py"))
              if f.name != "cases.py" and "1e-9" in f.read_text(encoding="utf-8")]
    assert not stated, stated
