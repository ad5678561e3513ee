"""The adoption study (``vpcro.study.adoption``, ``vpcro study adoption``) on a small SUMO grid.

The grid is built here (``adoption_town``: OpenStreetMap XML imported by vpcro and converted by
netconvert), with a morning of trips that crosses it; expected figures come from the documented
rules (pivot-point ratios, successive averages, the class thresholds), recomputed from the
checkpoints the study leaves, or from pricing the routes with the library directly.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from adoption_town import build_town
from clirun import one_line_error, run_cli

from vpcro import VpcroError
from vpcro.core.pricing import price_route
from vpcro.core.search import shortest_tree
from vpcro.formats.traffic_data import classify_speed, read_sumo_edgedata
from vpcro.study.adoption import (
    AdoptionOptions,
    default_fleet,
    draw,
    load_fleet,
    load_scenario,
    open_study,
    parse_levels,
    run_adoption_study,
)
from vpcro.study.adoption import simulate
from vpcro.study.adoption.loop import (
    classes_of,
    load_iteration,
    pivot,
    prepare_study,
    representative_ratios,
    route_trips,
    with_classes,
)

LEVELS = "0,50,100"
MAX_IT = 3
SRC = Path(__file__).resolve().parents[1] / "src"


@pytest.fixture(scope="module")
def town(tmp_path_factory):
    return build_town(tmp_path_factory.mktemp("adoption"), n_trips=800)


def options(**kw) -> AdoptionOptions:
    return AdoptionOptions(fleet=default_fleet(), levels=parse_levels(LEVELS),
                           max_iterations=MAX_IT, **kw)


@pytest.fixture(scope="module")
def reference(town, tmp_path_factory):
    """One study, run in this process: its folder and summary."""
    opts = options()
    scenario, net_path, net = open_study(town["scenario"], None, opts)
    out, summary = run_adoption_study(scenario, net_path, net,
                                      tmp_path_factory.mktemp("ref") / "out", opts)
    return out, summary, net


def cli(*args: str, **kw) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": f"{SRC}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    return subprocess.run([sys.executable, "-m", "vpcro", "study", "adoption", *args],
                          capture_output=True, text=True, env=env, timeout=300, **kw)


def study_args(town, out: Path) -> list[str]:
    return [str(town["network"]), "--scenario", str(town["scenario"]), "--levels", LEVELS,
            "--max-iterations", str(MAX_IT), "--out", str(out)]


def without_seconds(doc):
    if isinstance(doc, dict):
        return {k: without_seconds(v) for k, v in doc.items() if k != "seconds"}
    if isinstance(doc, list):
        return [without_seconds(v) for v in doc]
    return doc


# --- the fleet and the draw ---------------------------------------------------------------------

@pytest.mark.parametrize("name, text, message", [
    ("f.csv", "vehicle,share\nCV,0.5\nHEV,0.4\n", "the shares must sum to 1, they sum to 0.9"),
    ("f.csv", "vehicle,share\nCV,1.2\n", "row 2: share must be a fraction from 0 to 1"),
    ("f.csv", "vehicle,share\nCV,-0.1\nHEV,1.1\n", "row 2: share must be a fraction"),
    ("f.csv", "vehicle,share\nCV,abc\n", "row 2: share must be a fraction"),
    ("f.csv", "vehicle,share\nCX,1\n", "row 2: vehicle:"),
    ("f.csv", "vehicle,share,soc\nCV,0.5,0.9\nHEV,0.5,\n", "row 2: CV has no battery"),
    ("f.csv", "vehicle,share,soc\nBEV100,1,1.5\n", "row 2: soc"),
    ("f.csv", "vehicle,share\nCV,0.5\nCV,0.5\n", "row 3: CV at this SOC is already in row 2"),
    ("f.csv", "name,share\nCV,1\n", "the header needs columns vehicle,share"),
    ("f.csv", "vehicle,share\n", "no fleet entries"),
    ("f.toml", "[[fleet]]\nvehicle = 'CV'\nshare = 0.7\n", "the shares must sum to 1"),
    ("f.toml", "[[fleet]]\nvehicle = 'CV'\nshare = 1\ncolour = 'red'\n",
     "fleet entry 1: unknown field 'colour'"),
    ("f.toml", "fleet = 3\n", "expected one or more [[fleet]] tables"),
    ("f.toml", "[[fleet]\n", "not valid TOML"),
])
def test_bad_fleet_files_are_refused_in_one_line(tmp_path, name, text, message):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(VpcroError) as err:
        load_fleet(path)
    said = str(err.value)
    assert message in said and "\n" not in said and str(path) in said


def test_a_fleet_file_and_the_default_fleet(tmp_path):
    path = tmp_path / "fleet.csv"
    path.write_text("vehicle,share,soc\ncv,0.5,\nPHEV20,0.25,50%\nBEV100,0.25,\n")
    fleet = load_fleet(path)
    assert [(s.vehicle.name, s.share, s.soc) for s in fleet.shares] == [
        ("CV", 0.5, None), ("PHEV20", 0.25, 0.5), ("BEV100", 0.25, 0.9)]
    assert fleet.source == "fleet.csv"
    toml = tmp_path / "fleet.toml"
    toml.write_text("[[fleet]]\nvehicle = 'HEV'\nshare = 1.0\n")
    assert [s.vehicle.name for s in load_fleet(toml).shares] == ["HEV"]
    default = default_fleet()
    assert math.isclose(sum(s.share for s in default.shares), 1.0)
    assert default.source == "default (assumed)"


def test_the_draw_is_nested_across_levels_and_seeded():
    fleet = default_fleet()
    d = draw(5000, fleet, 42)
    eligible = np.random.default_rng(1).random(5000) < 0.9
    sets = [d.adopters(level, eligible) for level in (0, 10, 25, 50, 100)]
    for small, big in zip(sets, sets[1:]):
        assert not (small & ~big).any()  # the adopters at a level are among the next level's
    for level, chosen in zip((0, 10, 25, 50, 100), sets):
        assert chosen.sum() == round(level / 100 * eligible.sum())
        assert not (chosen & ~eligible).any()
    again = draw(5000, fleet, 42)
    assert (again.entry == d.entry).all() and (again.rank == d.rank).all()
    assert not (draw(5000, fleet, 43).entry == d.entry).all()
    shares = np.bincount(d.entry, minlength=len(fleet.shares)) / 5000
    assert np.allclose(shares, [s.share for s in fleet.shares], atol=0.03)


@pytest.mark.parametrize("text, message", [
    ("0,150", "each level must be a percentage from 0 to 100"),
    ("ten", "each level must be a percentage"), ("-5", "each level must be a percentage")])
def test_bad_levels(text, message):
    with pytest.raises(VpcroError, match=message):
        parse_levels(text)


def test_level_zero_always_runs():
    assert parse_levels("25,10") == (0.0, 10.0, 25.0)


# --- the scenario -------------------------------------------------------------------------------

def test_scenario_checks(town, tmp_path):
    scenario = load_scenario(town["scenario"])
    assert scenario.begin == 7 * 3600 and scenario.bin_minutes == 5
    with pytest.raises(VpcroError, match="no such scenario folder"):
        load_scenario(tmp_path / "nope")
    with pytest.raises(VpcroError, match="not a SUMO scenario"):
        load_scenario(tmp_path)
    doc = json.loads((town["scenario"] / "scenario.json").read_text())
    for change, message in [({"format": "other"}, "not a vpcro SUMO scenario"),
                            ({"version": 2}, "version 2 of vpcro-sumo-scenario is not supported"),
                            ({"bin_minutes": 7}, "bin_minutes must be"),
                            ({"sumo_options": ["--seed", "1"]}, "may not give --seed"),
                            ({"trips": "../x.xml"}, "trips '../x.xml': no such file"),
                            ({"end": "06:00"}, "end must be after begin")]:
        folder = tmp_path / "s"
        folder.mkdir(exist_ok=True)
        for f in ("net.xml.gz", "trips.xml.gz"):
            (folder / f).write_bytes((town["scenario"] / f).read_bytes())
        (folder / "scenario.json").write_text(json.dumps({**doc, **change}))
        with pytest.raises(VpcroError, match=message):
            load_scenario(folder)


def test_a_network_of_other_content_is_refused(town, tmp_path):
    other = tmp_path / "town.geojson"
    other.write_text(town["network"].read_text().replace('"heavy"', '"low"', 1))
    with pytest.raises(VpcroError, match="is not the network the scenario"):
        open_study(town["scenario"], other, options())


# --- re-classing, routes in SUMO ----------------------------------------------------------------

def edgedata(path: Path, speeds: dict[str, float], begin: int, end: int) -> Path:
    lines = ['<meandata>', f'  <interval begin="{begin}" end="{end}" id="x">']
    lines += [f'    <edge id="{e}" sampledSeconds="10" speed="{v}"/>' for e, v in speeds.items()]
    path.write_text("\n".join(lines + ["  </interval>", "</meandata>"]) + "\n")
    return path


def test_re_classing_from_given_edge_data(town, tmp_path):
    opts = options()
    scenario, net_path, net = open_study(town["scenario"], None, opts)
    study = prepare_study(net, net_path, scenario, opts)
    chains = study.sumo.chains
    rng = np.random.default_rng(3)
    base_v = {e: float(rng.uniform(2, 12)) for chain in chains.values() for e in chain}
    level_v = {e: v * float(rng.uniform(0.3, 1.3)) for e, v in base_v.items()}
    unused = sorted(chains)[0]  # no vehicle on it at the level: keeps its ratio
    for e in chains[unused]:
        del level_v[e]
    span = study.span
    base = simulate.segment_speeds(edgedata(tmp_path / "b.xml", base_v, *span), study.sumo, span)
    level = simulate.segment_speeds(edgedata(tmp_path / "l.xml", level_v, *span), study.sumo,
                                    span)
    ratios = pivot(study.shipped_ratio, base, level, study.free_kph)
    classes = classes_of(ratios, study.thresholds)
    rep = representative_ratios(study.thresholds)
    for s, chain in chains.items():
        # A segment's speed is its length over its edges' summed times (m/s -> km/h).
        lengths = [study.sumo.match.edges[e][1] for e in chain]
        v0 = 3.6 * sum(lengths) / sum(x / base_v[e] for x, e in zip(lengths, chain))
        shipped = rep[net.traffic[s]]
        if s == unused:
            assert ratios[s] == shipped
            continue
        v1 = 3.6 * sum(lengths) / sum(x / level_v[e] for x, e in zip(lengths, chain))
        expected = min(1.5, shipped * v1 / v0)
        assert ratios[s] == pytest.approx(expected, rel=1e-9)
        assert classes[s] == ("low", "average", "heavy").index(
            classify_speed(expected, 1.0, thresholds=study.thresholds))
    # The grid has no roads side by side: the edge data read with the study's matching are
    # those read with the SUMO network (traffic apply's matching).
    alone = read_sumo_edgedata(tmp_path / "l.xml", scenario.sumo_net, net)
    matched = read_sumo_edgedata(tmp_path / "l.xml", scenario.sumo_net, net,
                                 match=study.sumo.match)
    assert dict(alone.by_segment) == dict(matched.by_segment) and alone.by_segment
    assert alone.unmatched == matched.unmatched
    # The baseline against itself is the shipped classes, to the bit.
    same = pivot(study.shipped_ratio, base, base, study.free_kph)
    assert (same == study.shipped_ratio).all()
    assert (classes_of(same, study.thresholds) == net.traffic).all()


def test_routes_as_sumo_edges_are_accepted_by_sumo(town, tmp_path):
    opts = options()
    scenario, net_path, net = open_study(town["scenario"], None, opts)
    study = prepare_study(net, net_path, scenario, opts)
    sumo = study.sumo
    rows = np.flatnonzero(study.eligible)[:200]
    routes = route_trips(study, net, rows, "cost")
    fixed = {int(i): sumo.route_edges(study.trips[int(i)], r) for i, r in zip(rows, routes)}
    whole = [edges for edges, ok in fixed.values() if ok]
    # The grid has no turn SUMO forbids and vpcro takes: every route is SUMO's to drive.
    assert len(whole) == len(fixed)
    for (edges, ok), i in zip(fixed.values(), rows):
        t = study.trips[int(i)]
        # A route that turns back on its first (last) street departs (arrives) on the
        # street's other direction.
        assert sumo.junctions[edges[0]] in (sumo.junctions[t.origin_edge],
                                            sumo.junctions[t.origin_edge][::-1])
        assert sumo.junctions[edges[-1]] in (sumo.junctions[t.destination_edge],
                                             sumo.junctions[t.destination_edge][::-1])
        assert all(b in sumo.outgoing[a] for a, b in zip(edges, edges[1:]))
    simulate.write_routes(tmp_path / simulate.ROUTES_FILE, study.trips, study.others, fixed)
    vehicles = ET.parse(tmp_path / simulate.ROUTES_FILE).getroot().findall("vehicle")
    assert len(vehicles) == len(whole)
    simulate.run_sumo(scenario, tmp_path, seed=42)  # raises when SUMO refuses a route
    log = (tmp_path / simulate.LOG_FILE).read_text()
    assert "Error" not in log


def test_a_route_that_turns_back_departs_the_other_way(town):
    """vpcro routes from the end of the trip's first edge's segment: where the destination
    lies behind, its route's first segment runs back along that street. The vehicle departs
    on the street's other direction where it stands, and drives on along vpcro's route; a
    route going on ahead starts on the trip's own first edge."""
    opts = options()
    scenario, net_path, net = open_study(town["scenario"], None, opts)
    study = prepare_study(net, net_path, scenario, opts)
    sumo = study.sumo
    rows = np.flatnonzero(study.eligible)[:200]
    routes = route_trips(study, net, rows, "cost")
    kinds = set()
    for i, r in zip(rows, routes):
        t = study.trips[int(i)]
        route = sumo.route(t, r)
        first = sumo.match.edges[t.origin_edge][0]
        nodes = net.segment_properties(first)["osm_node_ids"]
        back = net.segment_properties(int(r[0]))["osm_node_ids"] == nodes[::-1]
        if back:
            a, b = sumo.junctions[t.origin_edge]
            assert sumo.junctions[route.edges[0]] == (b, a) and route.turned >= 1
            chain = sumo.chains[int(r[0])]
            assert route.edges[:len(chain) - chain.index(route.edges[0])] == chain[
                chain.index(route.edges[0]):]
        else:
            assert route.edges[0] == t.origin_edge
        kinds.add(bool(back))
    assert kinds == {True, False}


@pytest.fixture(scope="module")
def twisted(tmp_path_factory):
    """The grid with a road beside the main road and a turn SUMO forbids (an OpenStreetMap
    turn restriction, which vpcro's network does not have)."""
    from adoption_town import COLUMN_NORTH, MAIN_WEST, PARALLEL_WAY, node_id

    town = build_town(tmp_path_factory.mktemp("twisted"), n_trips=200, twisted=True)
    opts = options()
    scenario, net_path, net = open_study(town["scenario"], None, opts)
    study = prepare_study(net, net_path, scenario, opts)

    def segment(a: int, b: int, way: int) -> int:
        u, v = net.node_index(a), net.node_index(b)
        return next(s for s in net.segments_from(u) if net.head[s] == v
                    and way in net.segment_properties(s)["osm_way_ids"])
    return {**town, "study": study, "segment": segment, "node": node_id,
            "ways": (PARALLEL_WAY, MAIN_WEST, COLUMN_NORTH)}


def trip(origin: str, destination: str, k: int = 0):
    from vpcro.study.adoption.scenario import Trip

    return Trip(f"probe{k}", 7 * 3600 + 60 + k, origin, destination, (("departLane", "best"),))


def test_a_road_beside_another_runs_on_its_own_sumo_edge(twisted):
    """Two roads between the same two junctions: each SUMO edge is matched to the segment of
    its own OpenStreetMap way, so a route over the side road is driven over it in SUMO."""
    from vpcro.formats.traffic_data import match_sumo_edges

    study, node, segment = twisted["study"], twisted["node"], twisted["segment"]
    parallel, main_west, _ = twisted["ways"]
    sumo = study.sumo
    bow = segment(node(1, 1), node(1, 2), parallel)
    main = segment(node(1, 1), node(1, 2), 11)
    assert sumo.chains[bow] == [str(parallel)] and sumo.chains[main] == ["11#0"]
    route = sumo.route(trip(str(main_west), "11#1"), [bow])
    assert route.kind == "fixed" and route.edges == [str(main_west), str(parallel), "11#1"]
    # traffic apply's matching stays as it was: both edges on the segment with fewer nodes.
    plain = match_sumo_edges(twisted["snet"], study.net)
    assert plain.edges[str(parallel)][0] == main and plain.edges["11#0"][0] == main


def test_a_turn_sumo_forbids_goes_the_shortest_way_round(twisted, tmp_path, monkeypatch):
    """vpcro turns left where SUMO's network forbids it: the route takes SUMO's shortest way
    round when it is within MAX_DETOUR_M, else it is a trip through vpcro's edges that SUMO
    joins itself; SUMO drives both."""
    import dataclasses

    study, node, segment = twisted["study"], twisted["node"], twisted["segment"]
    _, main_west, column_north = twisted["ways"]
    sumo = study.sumo
    left = segment(node(1, 1), node(2, 1), column_north)
    a, b = str(main_west), f"{column_north}#0"
    assert b not in sumo.outgoing[a]
    t = trip(a, f"{column_north}#1")
    route = sumo.route(t, [left])
    snet = twisted["snet"]
    way, _ = snet.getShortestPath(snet.getEdge(a), snet.getEdge(b), vClass="passenger")
    between = [e.getID() for e in way[1:-1]]
    assert route.kind == "fixed" and route.detours == 1
    assert route.edges == [a, *between, b, t.destination_edge]
    assert 0 < sum(sumo.length[e] for e in between) <= simulate.MAX_DETOUR_M
    # No way round that short: a trip through vpcro's edges.
    monkeypatch.setattr(simulate, "MAX_DETOUR_M", 100.0)
    strict = dataclasses.replace(sumo)
    via = strict.route(t, [left])
    assert via.kind == "via" and via.edges == [a, b, t.destination_edge]
    # ... and none at all (no way from the one edge to the other): SUMO's own trip.
    cut = {e: out - {b} for e, out in sumo.outgoing.items()}
    apart = {**sumo.component, b: -7}
    own = dataclasses.replace(sumo, outgoing=cut, component=apart).route(t, [left])
    assert own.kind == "own" and own.edges == [t.origin_edge, t.destination_edge]
    t2 = trip(a, t.destination_edge, 1)
    simulate.write_routes(tmp_path / simulate.ROUTES_FILE, [t, t2], study.others,
                          {0: (route.edges, True), 1: (via.edges, False)})
    scenario = study.scenario
    simulate.run_sumo(scenario, tmp_path, seed=42)  # raises when SUMO refuses a route
    assert "Error" not in (tmp_path / simulate.LOG_FILE).read_text()


def test_the_route_split_script_prints_how_routes_reach_sumo(twisted):
    script = Path(__file__).resolve().parents[1] / "scripts" / "adoption_routes.py"
    proc = subprocess.run([sys.executable, str(script), "--scenario", str(twisted["scenario"]),
                           "--network", str(twisted["network"]), "--level", "50",
                           "--as-before"], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(SRC)})
    assert proc.returncode == 0, proc.stderr
    adopters = len(twisted["study"].adopters(50))
    for label in ("now:", "before:"):
        line = next(x for x in proc.stdout.splitlines() if x.startswith(label))
        counts = [int(w) for w in line.replace(",", " ").split() if w.isdigit()]
        assert sum(counts) == adopters and len(counts) == 3


# --- the loop and its summary -------------------------------------------------------------------

def test_zero_adoption_reproduces_the_shipped_period(reference, town):
    out, summary, net = reference
    zero = summary["per_level"][0]
    assert zero["level"] == 0 and zero["adopters_count"] == 0
    assert zero["changed_segments"] == []
    ratios = load_iteration(out, 0, zero["iterations"], _key(out, town), net.n_segments).ratios
    opts = options()
    scenario, net_path, _ = open_study(town["scenario"], None, opts)
    study = prepare_study(net, net_path, scenario, opts)
    assert (classes_of(ratios, study.thresholds) == net.traffic).all()
    # Every trip on its fastest route on the shipped classes, priced for its vehicle.
    money, hours, count = fastest_priced(study, net)
    assert zero["fleet"]["trips"] == count
    assert zero["fleet"]["money_usd"] == pytest.approx(money, rel=1e-12)
    assert zero["fleet"]["time_h"] == pytest.approx(hours, rel=1e-12)
    assert zero["adopters"]["trips"] == 0 and zero["adopters"]["money_usd"] is None
    km = sum(zero["classes"].values())
    assert km == pytest.approx(float(net.length_mi.sum()) * 1.609344)


def fastest_priced(study, net) -> tuple[float, float, int]:
    """Every eligible trip on its fastest route on ``net``, priced for its vehicle with the
    library: money, hours and the count of trips."""
    money = hours = 0.0
    rows = np.flatnonzero(study.eligible)
    for i in rows:
        share = study.options.fleet.shares[study.draw.entry[i]]
        tree = shortest_tree(net, int(study.origin[i]), "time")
        r = price_route(net, tree.path(int(study.destination[i])), share.vehicle,
                        soc=0.9 if share.soc is None else share.soc)
        money += r.cost_usd
        hours += r.time_h
    return money, hours, len(rows)


def _key(out: Path, town) -> str:
    return json.loads((out / "levels" / "0" / "iter-0" / "iteration.json").read_text())["key"]


def test_convergence_iterations_and_residuals(reference, town):
    out, summary, net = reference
    assert summary["format"] == "vpcro-adoption-study" and summary["levels"] == [0, 50, 100]
    assert summary["convergence"]["max_iterations"] == MAX_IT
    opts = options()
    scenario, net_path, _ = open_study(town["scenario"], None, opts)
    study = prepare_study(net, net_path, scenario, opts)
    key = _key(out, town)
    base = load_iteration(out, 0, 1, key, net.n_segments).speeds
    some_change = False
    for e in summary["per_level"]:
        its = [load_iteration(out, e["level"], k, key, net.n_segments)
               for k in range(e["iterations"] + 1)]
        assert all(it is not None for it in its)
        assert not (out / "levels" / str(e["level"]) / f"iter-{e['iterations'] + 1}").exists()
        assert 1 <= e["iterations"] <= MAX_IT
        assert e["converged"] == (e["residual"] <= summary["convergence"]["tolerance"])
        if not e["converged"]:
            assert e["iterations"] == MAX_IT
        assert e["adopters_count"] == round(e["level"] / 100 * e["trips"])
        rows = study.adopters(e["level"])
        for k in range(1, len(its)):
            prev, it = its[k - 1], its[k]
            # Successive averages of the pivot-point ratios.
            new = pivot(study.shipped_ratio, base if e["level"] else it.speeds, it.speeds,
                        study.free_kph)
            assert np.allclose(it.ratios, prev.ratios + (new - prev.ratios) / k, rtol=0,
                               atol=1e-15)
            # The residual: the relative gap of the routes simulated on the classes they made.
            net_k = with_classes(net, classes_of(it.ratios, study.thresholds))
            best = route_trips(study, net_k, rows, "cost")
            paid = least = 0.0
            for i, was, now in zip(rows, prev.routes, best):
                share = study.options.fleet.shares[study.draw.entry[i]]
                soc = 0.9 if share.soc is None else share.soc
                paid += price_route(net_k, was, share.vehicle, soc=soc).cost_usd
                least += price_route(net_k, now, share.vehicle, soc=soc).cost_usd
            assert it.residual == pytest.approx((paid - least) / paid if rows.size else 0.0,
                                                rel=1e-9, abs=1e-12)
            assert it.residual >= 0
            # Route swapping: a share 1/(k+1) of those whose best route differs move to it.
            differ = [j for j, (a, b) in enumerate(zip(prev.routes, best))
                      if not np.array_equal(a, b)]
            moved = [j for j in differ if np.array_equal(it.routes[j], best[j])]
            kept = [j for j in range(len(rows)) if j not in set(moved)]
            assert len(moved) == math.ceil(len(differ) / (k + 1))
            assert all(np.array_equal(it.routes[j], prev.routes[j]) for j in kept)
            assert it.best_changed == pytest.approx(len(differ) / max(len(rows), 1))
            assert it.moved == pytest.approx(len(moved) / max(len(rows), 1))
            step = e["history"][k - 1]
            assert step == {"iteration": k, "relative_gap": it.residual,
                            "best_route_changed": it.best_changed, "moved": it.moved}
        assert e["residual"] == its[-1].residual
        codes = classes_of(its[-1].ratios, study.thresholds)
        assert len(e["changed_segments"]) == int((codes != net.traffic).sum())
        some_change |= bool(e["changed_segments"])
        for group in ("fleet", "adopters", "others"):
            assert e[group]["trips"] == (e["trips"] if group == "fleet" else e["adopters_count"]
                                         if group == "adopters" else
                                         e["trips"] - e["adopters_count"])
        assert sum(b["fleet"]["trips"] for b in e["by_powertrain"].values()) == e["trips"]
    assert some_change  # the demand is heavy enough for adoption to move congestion
    full = summary["per_level"][-1]
    sav = full["adopter_savings"]
    assert sav["survives_pct"] == pytest.approx(100 * sav["usd"] / sav["fixed_traffic_usd"])


def checkpoint_files(out: Path) -> dict[str, object]:
    """Every checkpoint file of a study folder: its bytes, or its JSON without the seconds."""
    files: dict[str, object] = {}
    for p in sorted([*out.glob("levels/*/iter-*/*"), *out.glob("noise-floor/*")]):
        rel = str(p.relative_to(out))
        if p.suffix == ".json":
            files[rel] = without_seconds(json.loads(p.read_text()))
        elif p.is_file():
            files[rel] = p.read_bytes()
    return files


@pytest.mark.parametrize("jobs", ["1", "2", "3"])
def test_the_same_results_whatever_the_jobs(reference, town, tmp_path, jobs):
    out, summary, _ = reference
    proc = cli(*study_args(town, tmp_path / "again"), "--jobs", jobs)
    assert proc.returncode == 0, proc.stderr
    again = json.loads((tmp_path / "again" / "summary.json").read_text())
    assert without_seconds(again) == without_seconds(summary)
    mine = checkpoint_files(tmp_path / "again")
    assert mine == checkpoint_files(out)
    assert any(k.startswith("noise-floor/") for k in mine) and len(mine) > 10
    assert "wrote summary.json" in proc.stdout


def test_the_noise_floor(reference, town):
    """Level 0's demand with the next SUMO seed, pivoted on level 0's run and priced."""
    out, summary, net = reference
    noise = summary["noise_floor"]
    assert noise["seed"] == 43
    opts = options()
    scenario, net_path, _ = open_study(town["scenario"], None, opts)
    study = prepare_study(net, net_path, scenario, opts)
    base = load_iteration(out, 0, 1, _key(out, town), net.n_segments).speeds
    speeds = np.load(out / "noise-floor" / "speeds.npy")
    assert not np.array_equal(speeds, base)  # another seed, another simulation
    codes = classes_of(pivot(study.shipped_ratio, base, speeds, study.free_kph),
                       study.thresholds)
    assert noise["changed_segments"] == int((codes != net.traffic).sum())
    money, hours, count = fastest_priced(study, with_classes(net, codes))
    zero = summary["per_level"][0]["fleet"]
    assert noise["fleet"]["mean_time_min"] == pytest.approx(60 * hours / count, rel=1e-12)
    assert noise["mean_money_usd_change"] == pytest.approx(
        money / count - zero["mean_money_usd"], rel=1e-9, abs=1e-12)
    assert noise["mean_time_min_change_pct"] == pytest.approx(
        100 * (60 * hours / count - zero["mean_time_min"]) / zero["mean_time_min"])


def descendants(pid: int) -> list[int]:
    """The processes below ``pid`` (Linux ``/proc``)."""
    found = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            kids = [int(x) for x in (task / "children").read_text().split()]
        except OSError:
            continue
        for kid in kids:
            found += [kid, *descendants(kid)]
    return found


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped by its new parent, does not)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_resume_after_a_kill(reference, town, tmp_path):
    _, summary, _ = reference
    out = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": f"{SRC}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.Popen([sys.executable, "-m", "vpcro", "study", "adoption",
                             *study_args(town, out), "--jobs", "2"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    first = out / "levels" / "50" / "iter-1" / "iteration.json"
    deadline = time.monotonic() + 120
    while not first.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    children = descendants(proc.pid)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert first.exists()
    assert children  # the levels' processes (and their SUMO runs) ...
    deadline = time.monotonic() + 30
    while any(alive(pid) for pid in children) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(alive(pid) for pid in children)  # ... ended with the command
    finished = {p: p.stat().st_mtime_ns for p in out.glob("levels/*/iter-*/iteration.json")}
    assert not (out / "summary.json").exists()
    done = cli(*study_args(town, out))
    assert done.returncode == 0, done.stderr
    for p, mtime in finished.items():
        assert p.stat().st_mtime_ns == mtime  # finished iterations are not computed again
    again = json.loads((out / "summary.json").read_text())
    assert without_seconds(again) == without_seconds(summary)
    assert not list(out.glob("levels/*/.*vpcro-tmp*"))  # the killed run's leftovers are gone


def refused(capsys, *args) -> str:
    """Run ``vpcro ARGS[:-1]`` in this process and check it fails in one line saying
    ``ARGS[-1]``."""
    code, _, err = run_cli(capsys, *args[:-1])
    return one_line_error(code, err, args[-1])


def test_the_command_refuses_bad_inputs_in_one_line(town, tmp_path, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    refused(capsys, "study", "adoption", *study_args(town, mine), "vpcro did not write")
    assert [p.name for p in mine.iterdir()] == ["notes.txt"]
    scenario = ("--scenario", town["scenario"])
    refused(capsys, "study", "adoption", town["network"], "--scenario", tmp_path / "none",
            "--out", tmp_path / "o", "no such scenario folder")
    refused(capsys, "study", "adoption", "--fleet", tmp_path / "missing.csv", *scenario,
            "missing.csv")
    refused(capsys, "study", "adoption", "--levels", "0,101", *scenario, "--levels")
    refused(capsys, "study", "adoption", "--max-iterations", "0", *scenario,
            "--max-iterations must be 1 to 50")
    assert not (tmp_path / "o").exists()
