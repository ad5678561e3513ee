"""Money against time in the study: minutes per dollar saved (a mergeable histogram) and the
share of routes changed against the fastest route at value-of-time levels, against one exact
search per pair."""

from __future__ import annotations

import json

import matplotlib.image as mpl_image
import numpy as np
import pytest

import vpcro
from vpcro._errors import VpcroError
from vpcro.core.network import build_network
from vpcro.study import StudyOptions, make_cases, pick_origins, run_and_write_study, run_study
from vpcro.study import timevalue
from vpcro.study.cases import TOLERANCE
from vpcro.study.stats import CaseTally
from vpcro.study.timevalue import (
    MINUTE_BINS,
    bin_edges,
    bin_quantile,
    check_values_of_time,
    minute_bins,
    parse_values_of_time,
)

LEVELS = (0.0, 5.0, 10.0, 20.0, 30.0)


@pytest.fixture(scope="module")
def helsinki():
    return vpcro.load_network("helsinki")


@pytest.fixture(scope="module")
def cases(library):
    # BEV100 at 0.2 and 0.1: routes beyond the charge, and pairs with none within it.
    return make_cases([library[v] for v in ("CV", "HEV", "PHEV20", "BEV100")], [0.9, 0.2, 0.1],
                      ["PHEV20", "BEV100"])


@pytest.fixture(scope="module")
def exact_levels():
    """Every open pair searched: the study's shares are then exact."""
    mp = pytest.MonkeyPatch()
    mp.setattr(timevalue, "SEARCH_EVERY", 1)
    yield
    mp.undo()


@pytest.fixture(scope="module")
def studied(helsinki, cases, exact_levels):
    origins = pick_origins(helsinki, 12, 5)
    return run_study(helsinki, cases, origins=origins, seed=5, keep_pairs=True,
                     values_of_time=LEVELS)


def test_minute_bins_hold_their_values():
    x = np.array([0.0, 0.005, 0.01, 0.5, 1.0, 12.3, 999.0, 1e7, 5e9])
    b = minute_bins(x)
    assert b[0] == b[1] == 0 and b[-1] == b[-2] == MINUTE_BINS - 1
    for v, k in zip(x, b):
        low, high = bin_edges(int(k))
        assert low <= v < high or (k == MINUTE_BINS - 1 and v >= low), (v, k)
    counts = np.bincount(minute_bins(np.array([1.0, 2.0, 3.0, 100.0])), minlength=MINUTE_BINS)
    assert bin_quantile(counts, 0.5) == pytest.approx(2.0, rel=0.012)
    assert bin_quantile(np.zeros(MINUTE_BINS, dtype=np.int64), 0.5) is None


def test_minutes_per_dollar_tally_merges_whatever_the_chunking(helsinki, cases):
    origins = pick_origins(helsinki, 20, 2)
    many = run_study(helsinki, cases, origins=origins, pairs_per_chunk=300,
                     values_of_time=(0.0, 10.0))
    one = run_study(helsinki, cases, origins=origins, pairs_per_chunk=10 ** 9,
                    values_of_time=(0.0, 10.0))
    assert many.summary.to_dict() == one.summary.to_dict()
    cv = one.summary.vehicles["CV"][0.9]
    assert cv.minutes_per_usd_saved["pairs"] == cv.vs_shortest_time.changed_pairs > 0
    m = cv.minutes_per_usd_saved
    assert 0 <= m["p25"] <= m["median"] <= m["p75"]


def test_tally_round_trips_and_merges(studied, cases):
    chunk = studied.chunks[0]
    a = CaseTally.of(chunk.cases[0], {})
    back = CaseTally.from_dict(json.loads(json.dumps(a.to_dict())))
    assert np.array_equal(back.minutes, a.minutes) and back.counts == a.counts
    assert int(a.merge(a).minutes.sum()) == 2 * int(a.minutes.sum())


def test_minutes_per_dollar_against_the_pairs(studied):
    """The median read off the bins is that of the changed pairs' own values."""
    pairs = studied.pairs
    rows = (pairs["case"] == "CV") & pairs["changed_vs_time"]
    extra = 60 * (pairs["cost_time_h"][rows] - pairs["time_time_h"][rows])
    saved = pairs["time_cost_usd"][rows] - pairs["cost_cost_usd"][rows]
    values = np.maximum(extra, 0) / saved
    got = studied.summary.vehicles["CV"][0.9].minutes_per_usd_saved
    assert got["pairs"] == len(values) > 0
    median = np.sort(values)[int(np.ceil(0.5 * len(values))) - 1]
    assert got["median"] == pytest.approx(median, rel=0.012)


def test_share_at_zero_is_the_changed_share_vs_shortest_time(studied):
    for socs in studied.summary.vehicles.values():
        for m in socs.values():
            at0 = m.value_of_time["0"]
            assert at0["exact"] and at0["changed_pct"] == m.vs_shortest_time.changed_pct


def test_shares_match_one_exact_search_per_pair(studied, helsinki):
    """Every case and level against ``value_of_time_route`` pair by pair."""
    pairs = studied.pairs
    fast_t = pairs["time_time_h"]
    checked = 0
    for case in studied.cases:
        rows = np.flatnonzero(pairs["case"] == case.label)
        m = studied.summary.for_case(case)
        for v in LEVELS[1:]:
            moved = 0
            for r in rows:
                best = vpcro.value_of_time_route(
                    helsinki, pairs["origin"][r].item(), pairs["destination"][r].item(),
                    case.vehicle, value_of_time=v, soc=case.soc)
                g_best = best.cost_usd + v * best.time_h
                g_fast = pairs["time_cost_usd"][r] + v * fast_t[r]
                moved += bool(g_best < g_fast * (1 - TOLERANCE)
                              or (best.feasible and not pairs["time_feasible"][r]))
            share = m.value_of_time[f"{v:g}"]
            assert share["exact"]
            assert share["changed_pct"] == pytest.approx(100 * moved / len(rows), abs=1e-9), \
                (case.label, v)
            checked += moved
    assert checked > 0  # some routes change at some level


def grid(seed: int, k: int = 6) -> vpcro.Network:
    """A k x k two-way grid of random lengths (0.3-3 mi) and traffic classes: trips long enough
    for a PHEV20 at SOC 0.5 to run out (its bounds leave pairs open) and a BEV100 at 0.33 to
    run beyond its charge on some of them."""
    rng = np.random.default_rng(seed)
    tail, head = [], []
    for r in range(k):
        for c in range(k):
            for w in ((r * k + c + 1) if c + 1 < k else None, ((r + 1) * k + c) if r + 1 < k
                      else None):
                if w is not None:
                    tail += [r * k + c, w]
                    head += [w, r * k + c]
    m = len(tail)
    return build_network([f"g{i}" for i in range(k * k)], np.repeat(np.arange(k), k) * 0.01,
                         np.tile(np.arange(k), k) * 0.01, tail=tail, head=head,
                         length_mi=rng.uniform(0.3, 3.0, m), traffic=rng.integers(0, 3, m))


def exact_share(net, pairs, case, v, prices=vpcro.Prices()) -> float:
    """The percentage of a case's pairs whose route at value of time ``v`` is changed against
    the fastest, by one exact search each."""
    rows = np.flatnonzero(pairs["case"] == case.label)
    moved = 0
    for r in rows:
        best = vpcro.value_of_time_route(net, pairs["origin"][r], pairs["destination"][r],
                                         case.vehicle, value_of_time=v, soc=case.soc,
                                         prices=prices)
        g_fast = pairs["time_cost_usd"][r] + v * pairs["time_time_h"][r]
        moved += bool(best.cost_usd + v * best.time_h < g_fast * (1 - TOLERANCE)
                      or (best.feasible and not pairs["time_feasible"][r]))
    return 100 * moved / len(rows)


def test_open_pairs_and_routes_beyond_the_charge_against_exact_searches(library, exact_levels):
    net = grid(1)
    cases = make_cases([library[v] for v in ("CV", "PHEV20", "BEV100")], [0.9, 0.5, 0.33],
                       ["PHEV20", "BEV100"])
    result = run_study(net, cases, values_of_time=(10.0, 30.0), keep_pairs=True)
    s = result.summary
    assert s.vehicles["PHEV20"][0.5].value_of_time["10"]["open_pairs"] > 100
    assert 0 < s.vehicles["BEV100"][0.33].infeasible_pct["cost"] < 100
    pairs = result.pairs
    for case in cases:
        for v in (10.0, 30.0):
            share = s.for_case(case).value_of_time[f"{v:g}"]
            assert share["exact"] and share["changed_pct"] == pytest.approx(
                exact_share(net, pairs, case, v), abs=1e-9), (case.label, v)


def test_levels_with_tolls_against_exact_searches(library, exact_levels):
    """Tolls are part of every route's generalized cost; and for a battery electric vehicle
    the least-cost route beyond the charge leaves open whether another is within it: every
    pair's level is still that of the exact search."""
    base = grid(2)
    rng = np.random.default_rng(3)
    net = build_network(list(base.node_ids), base.lon, base.lat, tail=base.tail, head=base.head,
                        length_mi=base.length_mi, traffic=base.traffic,
                        toll=rng.random(base.n_segments) < 0.4)
    prices = vpcro.Prices(toll_rate_usd_per_mi=0.5)
    cases = [c for c in make_cases([library[v] for v in ("CV", "PHEV20", "BEV100")],
                                   [0.9, 0.5, 0.33, 0.31], ["PHEV20", "BEV100"])
             if c.soc != 0.5 or c.vehicle.name == "PHEV20"]
    result = run_study(net, cases, prices=prices, values_of_time=(10.0, 30.0),
                       keep_pairs=True)
    s, pairs = result.summary, result.pairs
    searched = 0
    for case in cases:
        for v in (10.0, 30.0):
            share = s.for_case(case).value_of_time[f"{v:g}"]
            searched += share["open_pairs"] if case.vehicle.name == "BEV100" else 0
            assert share["exact"] and share["changed_pct"] == pytest.approx(
                exact_share(net, pairs, case, v, prices), abs=1e-9), (case.label, v)
    assert searched > 0  # some pairs were left to the search


def test_shares_fall_as_time_is_worth_more(studied):
    cv = studied.summary.vehicles["CV"][0.9].value_of_time
    shares = [cv[f"{v:g}"]["changed_pct"] for v in LEVELS]
    assert shares[0] > shares[-1]
    assert all(cv[k]["low_pct"] <= cv[k]["changed_pct"] <= cv[k]["high_pct"] for k in cv)


def test_sampled_shares_are_within_exact_bounds(helsinki, cases):
    origins = pick_origins(helsinki, 12, 5)
    r = run_study(helsinki, cases, origins=origins, values_of_time=(0.0, 20.0))
    phev = r.summary.vehicles["PHEV20"][0.1].value_of_time["20"]
    assert phev["low_pct"] <= phev["changed_pct"] <= phev["high_pct"]
    assert phev["searched_pairs"] <= phev["open_pairs"]


@pytest.mark.parametrize("bad, says", [
    ("5,-1", "'-1' is outside 0 to 200 $/h"), ("201", "outside 0 to 200"),
    ("nan", "outside 0 to 200"), ("inf", "outside"), ("5,x", "'x' is not a number"),
    ("5,5", "5 $/h is given twice")])
def test_values_of_time_are_checked(bad, says):
    with pytest.raises(VpcroError, match="--values-of-time") as err:
        parse_values_of_time(bad)
    assert says in str(err.value) and "\n" not in str(err.value)


def test_levels_are_on_by_default():
    assert StudyOptions().values_of_time == LEVELS == timevalue.DEFAULT_VALUES_OF_TIME


def test_values_of_time_sorted_and_empty_allowed():
    assert parse_values_of_time("30, 0,5") == (0.0, 5.0, 30.0)
    assert parse_values_of_time("") == ()
    assert check_values_of_time([200]) == (200.0,)


def test_cli_refuses_a_bad_level_in_one_line(tmp_path, capsys):
    from clirun import run_cli

    code, out, err = run_cli(capsys, "study", "helsinki", "--values-of-time", "0,250",
                             "--out", tmp_path / "s")
    assert code != 0 and out == ""
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and "--values-of-time" in lines[0] and "250" in lines[0]
    assert not (tmp_path / "s").exists()


def test_summary_json_and_report_with_levels(helsinki, cases, tmp_path, exact_levels):
    out = tmp_path / "study"
    origins = pick_origins(helsinki, 10, 1)
    written = run_and_write_study(helsinki, cases, out, StudyOptions(
        origins=origins, seed=1, dataset="none", values_of_time=LEVELS))
    doc = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert doc["values_of_time_usd_per_h"] == list(LEVELS)
    cv = doc["vehicles"]["CV"]["soc"]["0.9"]
    assert set(cv["value_of_time"]) == {"0", "5", "10", "20", "30"}
    assert set(cv["value_of_time"]["5"]) == {"changed_pct", "low_pct", "high_pct",
                                             "open_pairs", "searched_pairs", "exact"}
    assert cv["minutes_per_usd_saved"]["pairs"] == cv["vs_shortest_time"]["changed_pairs"]
    assert "changed_at_value_of_time" in doc["definitions"]
    # The figure: a real picture, one curve per vehicle (colours of the default cycle).
    png = out / "value_of_time.png"
    pixels = mpl_image.imread(png)[..., :3]
    assert pixels.shape[0] > 300 and float(np.var(pixels)) > 0
    for hex_colour in ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728"):  # C0..C3
        rgb = np.array([int(hex_colour[i:i + 2], 16) / 255 for i in (1, 3, 5)])
        assert (np.abs(pixels - rgb).max(axis=2) < 0.02).sum() > 50, hex_colour
    md = (out / "report.md").read_text(encoding="utf-8")
    assert "## Money against time" in md and "(value_of_time.png)" in md
    assert "median min/$" in md and "$30/h" in md
    assert written.result.summary.values_of_time == LEVELS


def test_without_levels_the_summary_says_none(helsinki, cases, tmp_path):
    out = tmp_path / "study"
    run_and_write_study(helsinki, cases, out, StudyOptions(
        origins=pick_origins(helsinki, 5, 1), seed=1, dataset="none", values_of_time=()))
    doc = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert doc["values_of_time_usd_per_h"] == []
    assert doc["vehicles"]["CV"]["soc"]["0.9"]["value_of_time"] == {}
    assert not (out / "value_of_time.png").exists()
    assert "--values-of-time" in (out / "report.md").read_text(encoding="utf-8")
