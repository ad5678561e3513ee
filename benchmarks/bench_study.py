#!/usr/bin/env python
"""Benchmark the whole VPCRO study against a straightforward networkx implementation.

Run from the repository root (needs networkx and pyarrow, the ``bench`` extra)::

    python benchmarks/bench_study.py [--repeat 5] [--nx-origins 8] [--grid-nodes 350] [--seed 1]

For each of two networks, the shipped central Helsinki (166 nodes) and a synthetic
perturbed grid of about ``--grid-nodes`` intersections with mixed traffic (19 x 19 = 361 nodes by
default, built with ``vpcro.build_network`` by ``bench_trees.make_network``), it times:

* **vpcro**: the whole default study, as ``vpcro study --no-figures`` runs it: every ordered pair
  of distinct nodes, the six vehicles (PHEV20 at SOC 0.9, 0.6 and 0.4), three strategies, all
  metrics. That is ``run_study`` (trees, pricing, ``summarize``, ``battery_reach``, the map
  samples) plus
  ``write_study(..., figures=False)`` (the pairs dataset and ``summary.json``). Median of
  ``--repeat`` runs after one warm-up run.
* **networkx**: the same computation written plainly, for ``--nx-origins`` seeded origins (every
  destination of each): ``nx.single_source_dijkstra`` for shortest distance, shortest time and
  the fixed-cost vehicles (CV, HEV, BEV100), a ``heapq`` label-setting search with one label per
  node for the plug-in hybrids, each route priced in Python segment by segment as
  ``docs/model.md`` says, and the same changed/saving/SOC metrics per pair. Its time per pair is
  extrapolated to all pairs.

Every networkx pair must equal vpcro's row (costs, energies, distances, times and per-class
miles and hours of the three strategies' routes to rtol 1e-9; the changed flags exactly; savings
to rtol 1e-9): otherwise the script prints ``CORRECTNESS FAILURE`` and exits 1. Targets: the
~350-node study in at most 2 s, and at least 50x networkx per pair; a missed target exits 2 (0
with ``--no-fail``). The script also prints where vpcro's time goes (``time.perf_counter``
splits of ``run_study``).

Then, on the shipped default network (Porto, 2,820 nodes), money against time and tolls, from a
seeded sample of ``--default-origins`` origins (the whole default study takes about 2 min and
1.2 GB; the ratios are per origin, so a sample gives them): the default study (its eight cases,
its pairs dataset, no figures; ``run_and_write_study`` in this process) with the value-of-time
levels 0,5,10,20,30 against the same study without them (``--values-of-time ''``): target at
most ``MAX_LEVELS_RATIO`` (2x), median of ``--repeat`` runs each. And the study at the
network's toll rate that the default study adds (``study.tolls``: the value-of-time levels, no
dataset, from ``COMPARE_SHARE`` of the nodes): its time per origin times its default number of
origins, as a share of the default study's, reported (no target). ``--only-default`` runs this
part alone; ``--default-origins 0`` skips it.
"""

from __future__ import annotations

import argparse
import functools
import itertools
import math
import platform
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy

import vpcro
import vpcro.study.chunks
import vpcro.study.run
from vpcro.core.traffic import CLASSES, SPEED_MPH
from vpcro.core.vehicles import BATTERY_ELECTRIC, PLUG_IN_HYBRID
from vpcro.formats.geojson import shipped_network_path
from vpcro.study import make_cases, pick_origins, run_study, write_study
from vpcro.study.cases import DEFAULT_SOC_VEHICLES, DEFAULT_SOCS, DEFAULT_VEHICLES
from vpcro.study.dataset import dataset_bytes
from vpcro.study.output import StudyOptions, run_and_write_study
from vpcro.study.periods import compare_origins
from vpcro.study.timevalue import DEFAULT_VALUES_OF_TIME

try:
    import networkx as nx
    import pyarrow
except ImportError:  # pragma: no cover - the script says what to install
    sys.exit("bench_study.py needs networkx and pyarrow: pip install '.[bench]'")

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_common import machine_state, verdict
from bench_trees import make_network  # the synthetic grid of the trees benchmark
from nx_reference import phev_label_setting

MAX_STUDY_S = 2.0        # the ~350-node network's whole study
MIN_SPEEDUP = 50.0       # networkx time per pair over vpcro's
MAX_LEVELS_RATIO = 2.0   # the default study with its value-of-time levels over it without
RTOL = 1e-9
REL_TOL = 1e-9           # "changed": strictly cheaper by more than this fraction (vpcro.study.run)

# docs/model.md, written out here rather than taken from vpcro
P_ELE, P_GAS = 0.114, 2.75
SPEED = {"low": 48.28, "average": 19.58, "heavy": 7.05}


# --------------------------------------------------------------------------------------------
# The networkx implementation
# --------------------------------------------------------------------------------------------

def to_networkx(net: vpcro.Network, vehicles) -> nx.DiGraph:
    """The network as a DiGraph (a MultiDiGraph when it has parallel segments). Each edge holds
    its segment index, length, class, time, and each fixed-cost vehicle's cost in dollars."""
    assert all(SPEED[c] == SPEED_MPH[i] for i, c in enumerate(CLASSES))
    speed = [SPEED[c] for c in CLASSES]
    g = nx.MultiDiGraph() if net.has_parallel else nx.DiGraph()
    g.add_nodes_from(range(net.n_nodes))
    for s, (u, v, d, k) in enumerate(zip(net.tail.tolist(), net.head.tolist(),
                                         net.length_mi.tolist(), net.traffic.tolist())):
        attr = {"seg": s, "length_mi": d, "traffic": k, "time_h": d / speed[k]}
        for veh in vehicles:
            if veh.kind == BATTERY_ELECTRIC:
                attr[f"usd_{veh.name}"] = P_ELE * (d / float(veh.mi_per_kwh[k]))
            elif veh.kind != PLUG_IN_HYBRID:
                attr[f"usd_{veh.name}"] = P_GAS * (d / float(veh.mi_per_gal[k]))
        if net.has_parallel:
            g.add_edge(u, v, key=s, **attr)
        else:
            g.add_edge(u, v, **attr)
    return g


def edge(g, u, v, weight):
    """The edge from u to v a Dijkstra on ``weight`` used: the lightest (lowest index on a tie)."""
    data = g[u][v]
    if not g.is_multigraph():
        return data
    return min(data.values(), key=lambda a: (a[weight], a["seg"]))


def phev_tree(g, origin, vehicle, soc):
    """Least-cost tree of a plug-in hybrid (the shared networkx reference): the edge by which
    each reached node is entered."""
    return phev_label_setting(g, origin, vehicle, soc, P_ELE, P_GAS)[1]


def tree_edges(pred, net, origin, dest):
    """The route to ``dest`` as its edges in driving order, from a predecessor-edge map."""
    out = []
    node = dest
    while node != origin:
        attr = pred[node]
        out.append(attr)
        node = int(net.tail[attr["seg"]])
    return out[::-1]


def price(edges, vehicle, soc):
    """docs/model.md, one segment at a time: (distance, time, cost, kWh, gal, feasible, miles
    per class, hours per class)."""
    mu_cd = vehicle.mi_per_kwh.tolist() if vehicle.mi_per_kwh is not None else None
    mu_cs = vehicle.mi_per_gal.tolist() if vehicle.mi_per_gal is not None else None
    e_rem = e_ini = vehicle.battery_kwh * max(0.0, soc - vehicle.target_soc)
    kind = vehicle.kind
    dist = hours = cost = kwh = gal = 0.0
    miles, times = [0.0] * len(CLASSES), [0.0] * len(CLASSES)
    for a in edges:
        d, k, h = a["length_mi"], a["traffic"], a["time_h"]
        dist += d
        hours += h
        miles[k] += d
        times[k] += h
        if kind == BATTERY_ELECTRIC:
            e = d / mu_cd[k]
            cost += P_ELE * e
            kwh += e
        elif kind == PLUG_IN_HYBRID:
            e = d / mu_cd[k]
            if e_rem >= e:
                cost += P_ELE * e
                kwh += e
                e_rem -= e
            elif e_rem > 0:
                g = (d - mu_cd[k] * e_rem) / mu_cs[k]
                cost += P_ELE * e_rem + P_GAS * g
                kwh += e_rem
                gal += g
                e_rem = 0.0
            else:
                g = d / mu_cs[k]
                cost += P_GAS * g
                gal += g
        else:
            g = d / mu_cs[k]
            cost += P_GAS * g
            gal += g
    feasible = kind != BATTERY_ELECTRIC or kwh <= e_ini
    return dist, hours, cost, kwh, gal, feasible, miles, times


def nx_study(g, net, origins, cases):
    """The study for ``origins``: {(case label, origin, dest): figures}, as vpcro.study.run defines
    them (changed when strictly cheaper by more than REL_TOL; saving over the other's cost)."""
    out = {}
    top = {}
    for c in cases:
        if c.vehicle.name not in top or c.soc > top[c.vehicle.name].soc:
            top[c.vehicle.name] = c
    for o in origins:
        static = {}
        for s, weight in (("distance", "length_mi"), ("time", "time_h")):
            _, paths = nx.single_source_dijkstra(g, o, weight=weight)
            static[s] = {t: [edge(g, a, b, weight) for a, b in itertools.pairwise(p)]
                         for t, p in paths.items() if t != o}
        least = {}
        for c in cases:
            v = c.vehicle
            if v.kind == PLUG_IN_HYBRID:
                pred = phev_tree(g, o, v, c.soc)
                least[c.label] = {t: tree_edges(pred, net, o, t) for t in pred if t != o}
            else:
                weight = f"usd_{v.name}"
                _, paths = nx.single_source_dijkstra(g, o, weight=weight)
                least[c.label] = {t: [edge(g, a, b, weight) for a, b in itertools.pairwise(p)]
                                  for t, p in paths.items() if t != o}
        for c in cases:
            v, routes = c.vehicle, least[c.label]
            ref = top[v.name]
            for t in static["distance"]:
                row = {}
                for s, r in (("distance", static["distance"][t]), ("time", static["time"][t]),
                             ("cost", routes[t])):
                    (row[f"{s}_distance_mi"], row[f"{s}_time_h"], row[f"{s}_cost_usd"],
                     row[f"{s}_kwh"], row[f"{s}_gal"], row[f"{s}_feasible"], miles,
                     times) = price(r, v, c.soc)
                    for cls, mi, h in zip(CLASSES, miles, times):
                        row[f"{s}_{cls}_mi"], row[f"{s}_{cls}_h"] = mi, h
                best = row["cost_cost_usd"]
                for other in ("distance", "time"):
                    theirs = row[f"{other}_cost_usd"]
                    changed = best < theirs * (1 - REL_TOL)
                    row[f"changed_vs_{other}"] = changed
                    row[f"saving_vs_{other}_pct"] = (100 * (theirs - best) / theirs
                                                     if changed else 0.0)
                if ref is c:
                    row["changed_vs_top_soc"] = False
                else:
                    at_this_soc = price(least[ref.label][t], v, c.soc)[2]
                    row["changed_vs_top_soc"] = best < at_this_soc * (1 - REL_TOL)
                out[c.label, o, t] = row
    return out


def check_against(result, ref, net) -> tuple[int, float]:
    """Every networkx row equals vpcro's; returns (rows checked, largest relative difference)."""
    pairs = result.pairs
    q = len(result.cases)
    m = len(pairs["case"]) // q
    index = {(net.node_index(o), net.node_index(d)): j
             for j, (o, d) in enumerate(zip(pairs["origin"][:m].tolist(),
                                            pairs["destination"][:m].tolist()))}
    offset = {}
    for i, c in enumerate(result.cases):
        assert pairs["case"][i * m] == c.label and pairs["case"][(i + 1) * m - 1] == c.label
        offset[c.label] = i * m
    worst = 0.0
    for (label, o, t), row in ref.items():
        j = offset[label] + index[o, t]
        for key, want in row.items():
            got = pairs[key][j].item()
            if isinstance(want, bool):
                ok = got == want
            else:
                ok = math.isclose(got, want, rel_tol=RTOL, abs_tol=1e-12)
                if want:
                    worst = max(worst, abs(got - want) / abs(want))
            if not ok:
                print(f"CORRECTNESS FAILURE: {label}, pair {net.node_ids[o]} -> "
                      f"{net.node_ids[t]}: {key} is {got!r} in vpcro, {want!r} in networkx")
                sys.exit(1)
    per_case: dict[str, int] = {}
    for label, _, _ in ref:
        per_case[label] = per_case.get(label, 0) + 1
    ids = [net.node_ids[o] for o in {o for _, o, _ in ref}]
    vpcro_pairs = int(np.isin(pairs["origin"][:m], ids).sum())
    if set(per_case.values()) != {vpcro_pairs} or len(per_case) != q:
        print(f"CORRECTNESS FAILURE: networkx has {per_case} pairs per case, vpcro "
              f"{vpcro_pairs} for the same origins")
        sys.exit(1)
    return len(ref), worst


# --------------------------------------------------------------------------------------------
# Timing
# --------------------------------------------------------------------------------------------

@dataclass
class Timing:
    total: list[float] = field(default_factory=list)
    run: list[float] = field(default_factory=list)
    write: list[float] = field(default_factory=list)


def study_once(net, cases, out: Path):
    t0 = time.perf_counter()
    result = run_study(net, cases, keep_pairs=True)
    t1 = time.perf_counter()
    write_study(result, out, figures=False)
    t2 = time.perf_counter()
    return result, t1 - t0, t2 - t1


# Each function is patched in the module that calls it (where ``run_study`` and ``write_study``
# look the name up), not where it is defined.
SPLITS = [(vpcro.study.run, "route_chunk", "route_chunk (trees, pricing, pairs of a chunk)"),
          (vpcro.study.chunks, "trees", "  of which trees (all Dijkstra searches)"),
          (vpcro.study.chunks, "level_energy", "  of which level_energy (kWh, gallons along "
                                               "the trees)"),
          (vpcro.study.chunks, "same_route", "  of which same_route (least-cost route = a "
                                             "baseline's?)"),
          (vpcro.study.run, "summarize", "summarize (summary.json figures)"),
          (vpcro.study.run, "battery_reach", "battery_reach (the report's SOC reach)"),
          (vpcro.study.run, "pick_samples", "pick_samples (the report's map trips, repriced)")]


def splits(net, cases, out: Path, runs: int) -> dict[str, float]:
    """Mean seconds per study in each part, from ``time.perf_counter`` wrappers."""
    acc: dict[str, float] = {}
    saved = []
    for mod, name, label in SPLITS:
        fn = getattr(mod, name)
        saved.append((mod, name, fn))

        def wrapper(*a, _fn=fn, _label=label, **kw):
            t = time.perf_counter()
            try:
                return _fn(*a, **kw)
            finally:
                acc[_label] = acc.get(_label, 0.0) + time.perf_counter() - t

        setattr(mod, name, functools.wraps(fn)(wrapper))
    try:
        for _ in range(runs):
            _, run_s, write_s = study_once(net, cases, out)
            acc["run_study"] = acc.get("run_study", 0.0) + run_s
            acc["write_study"] = acc.get("write_study", 0.0) + write_s
    finally:
        for mod, name, fn in saved:
            setattr(mod, name, fn)
    return {k: v / runs for k, v in acc.items()}


def time_and_tolls(origins: int, repeat: int, tmp: Path) -> list[str]:
    """The value-of-time levels' and the tolled study's cost on the default network, from a
    sample of ``origins`` origins (see the module docstring); the missed targets."""
    net = vpcro.load_network(shipped_network_path("porto"))
    library = vpcro.load_vehicles()
    cases = make_cases([library[v] for v in DEFAULT_VEHICLES], DEFAULT_SOCS,
                       DEFAULT_SOC_VEHICLES)
    chosen = pick_origins(net, min(origins, net.n_nodes), 0)
    rate, _ = net.toll_rate
    tolled = vpcro.Prices(toll_rate_usd_per_mi=rate)
    n_tolls = len(compare_origins(net, np.arange(net.n_nodes)))  # the default study's
    print(f"\nPorto (the default network): {net.n_nodes} nodes, {int(net.toll.sum())} tolled "
          f"segments at ${rate:g}/mi; {len(chosen)} sampled origins of the default study's "
          f"{net.n_nodes}, {len(cases)} cases, one process; median of {repeat}")

    def main_study(levels) -> float:
        t = time.perf_counter()
        run_and_write_study(net, cases, tmp / "porto", StudyOptions(
            origins=chosen, seed=0, figures=False, values_of_time=levels, resume="never",
            force=True))
        return time.perf_counter() - t

    def tolls_study() -> float:
        t = time.perf_counter()
        run_study(net, cases, prices=tolled, origins=chosen, seed=0, samples=False)
        return time.perf_counter() - t

    main_study(())  # warm-up
    plain = statistics.median(main_study(()) for _ in range(repeat))
    levels = statistics.median(main_study(DEFAULT_VALUES_OF_TIME) for _ in range(repeat))
    toll = statistics.median(tolls_study() for _ in range(repeat))
    ratio = levels / plain
    # Per origin, scaled to the default study's origins: the tolled study runs from n_tolls.
    added = toll / len(chosen) * n_tolls / (levels / len(chosen) * net.n_nodes)
    levels_text = ",".join(f"{v:g}" for v in DEFAULT_VALUES_OF_TIME)
    print(f"  without value-of-time levels: {plain:.2f} s ({1e3 * plain / len(chosen):.0f} ms "
          f"per origin; all {net.n_nodes} origins ~{plain / len(chosen) * net.n_nodes:.0f} s)")
    print(f"  with levels {levels_text}: {levels:.2f} s "
          f"({1e3 * levels / len(chosen):.0f} ms per origin)")
    print(f"  the study at tolls ${rate:g}/mi (levels, no dataset): {toll:.2f} s "
          f"({1e3 * toll / len(chosen):.0f} ms per origin), from {n_tolls} origins by default: "
          f"~{toll / len(chosen) * n_tolls:.1f} s added")
    ok = ratio <= MAX_LEVELS_RATIO
    print(f"  value-of-time levels: {ratio:.2f}x the study without them (target <= "
          f"{MAX_LEVELS_RATIO:g}x): {'PASS' if ok else 'missed'}")
    print(f"  the tolled study adds {100 * added:.1f}% to the default study's routing "
          f"(no target)")
    return [] if ok else [f"Porto: value-of-time levels {ratio:.2f}x > {MAX_LEVELS_RATIO:g}x"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=5, help="timed vpcro studies per network")
    parser.add_argument("--nx-origins", type=int, default=8, help="origins for networkx")
    parser.add_argument("--grid-nodes", type=int, default=350,
                        help="about how many nodes in the synthetic grid")
    parser.add_argument("--seed", type=int, default=1, help="grid and networkx origin seed")
    parser.add_argument("--no-fail", action="store_true", help="exit 0 when a target is missed")
    parser.add_argument("--default-origins", type=int, default=100,
                        help="sampled origins of the default network for the value-of-time "
                             "and toll costs (0 to skip)")
    parser.add_argument("--only-default", action="store_true",
                        help="measure the value-of-time and toll costs only")
    args = parser.parse_args(argv)
    if args.repeat < 1 or args.nx_origins < 1 or args.default_origins < 0:
        parser.error("--repeat and --nx-origins must be at least 1, --default-origins 0 or more")
    if args.only_default:
        print("machine before: " + "; ".join(machine_state()[:2]))
        with tempfile.TemporaryDirectory(prefix="bench-study-") as tmp:
            failures = time_and_tolls(max(args.default_origins, 1), args.repeat, Path(tmp))
        print("machine after: " + machine_state()[1])
        return verdict(failures, no_fail=args.no_fail)

    t_start = time.perf_counter()
    print(f"python {platform.python_version()} on {platform.machine()} ({platform.system()}), "
          f"numpy {np.__version__}, scipy {scipy.__version__}, networkx {nx.__version__}, "
          f"pyarrow {pyarrow.__version__}, vpcro {vpcro.__version__}")
    print("machine before: " + "; ".join(machine_state()[:2]))

    library = vpcro.load_vehicles()
    vehicles = [library[v] for v in DEFAULT_VEHICLES]
    cases = make_cases(vehicles, DEFAULT_SOCS, DEFAULT_SOC_VEHICLES)
    print(f"cases: {', '.join(c.label for c in cases)}")
    grid, side = make_network(args.grid_nodes, args.seed)
    networks = [("Helsinki", vpcro.load_network(shipped_network_path("helsinki"))),
                (f"grid {side}x{side}", grid)]

    rows, failures, where = [], [], {}
    with tempfile.TemporaryDirectory(prefix="bench-study-") as tmp:
        for name, net in networks:
            out = Path(tmp) / name.split()[0]
            share = net.summary()["traffic_share_by_distance"]
            print(f"\n{name}: {net.n_nodes} nodes, {net.n_segments} segments, "
                  f"{net.length_mi.sum():.1f} road mi, traffic by distance "
                  + ", ".join(f"{k} {100 * v:.0f}%" for k, v in share.items()))
            study_once(net, cases, out)  # warm-up
            timing = Timing()
            for _ in range(args.repeat):
                result, run_s, write_s = study_once(net, cases, out)
                timing.run.append(run_s)
                timing.write.append(write_s)
                timing.total.append(run_s + write_s)
            n_pairs = result.summary.pairs
            size_mb = dataset_bytes(out) / 1e6
            print(f"  vpcro: {n_pairs} pairs x {len(cases)} cases = {len(result.pairs['case'])} "
                  f"rows; study {statistics.median(timing.total):.3f} s (run_study "
                  f"{statistics.median(timing.run):.3f} s + write "
                  f"{statistics.median(timing.write):.3f} s), pairs dataset {size_mb:.0f} MB")

            rng = np.random.default_rng(args.seed)
            origins = sorted(rng.choice(net.n_nodes, size=min(args.nx_origins, net.n_nodes),
                                        replace=False).tolist())
            build_s = time.perf_counter()
            g = to_networkx(net, vehicles)
            build_s = time.perf_counter() - build_s
            nx_s = time.perf_counter()
            ref = nx_study(g, net, origins, cases)
            nx_s = time.perf_counter() - nx_s
            checked, worst = check_against(result, ref, net)
            nx_pairs = checked // len(cases)
            print(f"  networkx: {len(origins)} origins, {nx_pairs} pairs in {nx_s:.2f} s "
                  f"(graph built in {build_s:.2f} s, not counted); {checked} rows equal "
                  f"vpcro's (largest relative difference {worst:.1e})")

            total = statistics.median(timing.total)
            vp_pair = total / n_pairs
            nx_pair = nx_s / nx_pairs
            speedup = nx_pair / vp_pair
            speedup_run = nx_pair / (statistics.median(timing.run) / n_pairs)
            big = net is grid
            missed = []
            if big and total > MAX_STUDY_S:
                missed.append(f"study {total:.2f} s > {MAX_STUDY_S:g} s")
            if speedup < MIN_SPEEDUP:
                missed.append(f"{speedup:.0f}x networkx < {MIN_SPEEDUP:g}x")
            failures += [f"{name}: {m}" for m in missed]
            rows.append((name, net.n_nodes, n_pairs, timing, vp_pair, nx_pair, nx_s * n_pairs
                         / nx_pairs, speedup, speedup_run, big, missed))
            where[name] = splits(net, cases, out, args.repeat)
        if args.default_origins:
            failures += time_and_tolls(args.default_origins, args.repeat, Path(tmp))

    print("\nmachine after: " + machine_state()[1])
    print(f"\n| network | nodes | pairs | vpcro study s (median of {args.repeat}) | min-max s | "
          f"run_study s | write s | target | vpcro us/pair | networkx us/pair | networkx "
          f"all pairs s (extrapolated) | speedup | speedup (run_study only) | result |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for (name, n, pairs, t, vp, nxp, nx_all, sp, sp_run, big, missed) in rows:
        print(f"| {name} | {n} | {pairs} | **{statistics.median(t.total):.3f}** | "
              f"{min(t.total):.3f}-{max(t.total):.3f} | {statistics.median(t.run):.3f} | "
              f"{statistics.median(t.write):.3f} | {'<= 2 s' if big else '-'} | {1e6 * vp:.1f} | "
              f"{1e6 * nxp:.0f} | {nx_all:.0f} | **{sp:.0f}x** | {sp_run:.0f}x | "
              f"{'missed' if missed else 'PASS'} |")
    print("\nwhere vpcro's time goes (perf_counter splits, mean of "
          f"{args.repeat} instrumented runs, ms):")
    labels = ["run_study", *(label for _, _, label in SPLITS), "write_study"]
    print("| part | " + " | ".join(where) + " |")
    print("|---|" + "---|" * len(where))
    for label in labels:
        print(f"| {label} | " + " | ".join(f"{1e3 * w.get(label, 0.0):.0f}"
                                           for w in where.values()) + " |")
    print(f"\ntotal run time {time.perf_counter() - t_start:.0f} s")
    return verdict(failures, no_fail=args.no_fail)


if __name__ == "__main__":
    sys.exit(main())
