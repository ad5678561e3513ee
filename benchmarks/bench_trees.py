#!/usr/bin/env python
"""Benchmark vpcro's least-cost trees on a ~100k-node synthetic road network.

Run from the repository root (needs networkx, the ``bench`` extra)::

    python benchmarks/bench_trees.py [--nodes 100000] [--repeat 5] [--seed 1]
    python benchmarks/bench_trees.py --network build/porto-all.geojson   # a real network

It measures, in one run on one graph:

* the baseline: one plain ``scipy.sparse.csgraph.dijkstra(csr, indices=origin,
  return_predecessors=True)`` on segment lengths (the CSR matrix is built once, outside the timing);
* ``vpcro.least_cost_tree`` for every vehicle of ``vpcro.load_vehicles()`` at SOC 0.9, and the
  PHEV20 at SOC 0.4 (all of the call: weights, CSR matrices, Dijkstra runs, predecessor segments);
* a networkx reference of the same cost model (``docs/model.md``): ``nx.single_source_dijkstra``
  on a per-segment cost attribute for CV, HEV and BEV100, and a Python ``heapq`` label-setting
  search with one (cost, energy left) label per node for the plug-in hybrids.

Timings are medians of ``--repeat`` runs per origin (``--nx-repeat`` for networkx), averaged over
three fixed origins. The reference's cost at every node must equal ``tree.value`` (rtol 1e-9), and
``price_route`` must price sampled tree paths at ``tree.value``; otherwise the script stops with
exit status 1. It exits with status 2 when a performance target is missed (``--no-fail`` to exit 0).
"""

from __future__ import annotations

import argparse
import cProfile
import gc
import math
import os
import pstats
import statistics
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

import vpcro
from vpcro.core.traffic import CLASSES, METRES_PER_MILE
from vpcro.core.vehicles import BATTERY_ELECTRIC, PLUG_IN_HYBRID

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_common import machine_state, verdict  # noqa: E402  (sibling benchmark modules)
from nx_reference import phev_label_setting  # noqa: E402

try:
    import networkx as nx
except ImportError:  # pragma: no cover - the script says what to install
    sys.exit("bench_trees.py needs networkx: pip install '.[bench]'")

LOW, AVERAGE, HEAVY = (CLASSES.index(c) for c in ("low", "average", "heavy"))
BLOCK_M = 150.0            # grid spacing between intersections
JITTER_M = 25.0            # standard deviation of the coordinate jitter (clipped at 2 sigma)
ARTERIAL_EVERY = 10        # every 10th row and column is an arterial (low traffic)
REMOVED_SHARE = 0.03       # share of local streets removed at random
CENTRE = (42.2808, -83.7430)  # lat, lon the synthetic grid is placed around (Ann Arbor, MI)
EARTH_M_PER_DEG = 111_320.0

#: Targets: tree time over one plain scipy Dijkstra, and speed-up over networkx.
FIXED_COST_MAX_RATIO = 1.3
PHEV_MAX_RATIO = 2.0
MIN_SPEEDUP = 30.0
ORIGINS_AT = ((0.5, 0.5), (0.3, 0.7), (0.85, 0.15))  # (row, column) fractions of the grid
RTOL = 1e-9


# --------------------------------------------------------------------------------------------
# The synthetic network
# --------------------------------------------------------------------------------------------

def make_network(n_nodes: int, seed: int) -> tuple[vpcro.Network, int]:
    """A perturbed grid of about ``n_nodes`` intersections, every street two-way.

    Returns the network and the grid's side (rows = columns). Deterministic for a given seed.
    """
    side = max(2, round(math.sqrt(n_nodes)))
    rng = np.random.default_rng(seed)
    n = side * side
    row, col = np.divmod(np.arange(n), side)
    jitter = np.clip(rng.normal(0.0, JITTER_M, (2, n)), -2 * JITTER_M, 2 * JITTER_M)
    x = col * BLOCK_M + jitter[0]
    y = row * BLOCK_M + jitter[1]

    grid = np.arange(n).reshape(side, side)
    # Streets between neighbouring intersections: east-west, then north-south.
    a = np.concatenate([grid[:, :-1].ravel(), grid[:-1, :].ravel()])
    b = np.concatenate([grid[:, 1:].ravel(), grid[1:, :].ravel()])
    east_west = np.arange(len(a)) < side * (side - 1)
    arterial = np.where(east_west, row[a] % ARTERIAL_EVERY == 0, col[a] % ARTERIAL_EVERY == 0)

    # Local streets: heavy with a probability that peaks at the centre, else average.
    mid_r, mid_c = (row[a] + row[b]) / 2, (col[a] + col[b]) / 2
    rho = np.hypot(mid_r - (side - 1) / 2, mid_c - (side - 1) / 2) / ((side - 1) / 2)
    p_heavy = 0.08 + 0.62 * np.exp(-(rho / 0.45) ** 2)
    traffic = np.where(arterial, LOW, np.where(rng.random(len(a)) < p_heavy, HEAVY, AVERAGE))
    keep = arterial | (rng.random(len(a)) >= REMOVED_SHARE)
    a, b, traffic = a[keep], b[keep], traffic[keep]

    # Lengths from the planar coordinates: a local flat-earth approximation, good enough for a
    # synthetic benchmark graph (the real loader measures geodesics with pyproj).
    length_mi = np.hypot(x[b] - x[a], y[b] - y[a]) / METRES_PER_MILE
    lat0, lon0 = CENTRE
    lat = lat0 + (y - y.mean()) / EARTH_M_PER_DEG
    lon = lon0 + (x - x.mean()) / (EARTH_M_PER_DEG * math.cos(math.radians(lat0)))

    m = len(a)
    net = vpcro.build_network(
        list(range(n)), lon, lat,
        tail=np.concatenate([a, b]), head=np.concatenate([b, a]),
        length_mi=np.concatenate([length_mi, length_mi]),
        traffic=np.concatenate([traffic, traffic]),
        feature=np.concatenate([np.arange(m), np.arange(m)]),
        reversed_=np.concatenate([np.zeros(m, bool), np.ones(m, bool)]),
        metadata={"source": f"synthetic perturbed grid, seed {seed}"}, source="<synthetic>")
    return net, side


def pick_origins(net: vpcro.Network, side: int) -> list[int]:
    """Fixed origins at ``ORIGINS_AT``, moved to the next intersection that has a way out."""
    out_degree = np.diff(net.indptr)
    origins = []
    for fr, fc in ORIGINS_AT:
        i = round(fr * (side - 1)) * side + round(fc * (side - 1))
        while out_degree[i] == 0:
            i = (i + 1) % net.n_nodes
        origins.append(int(i))
    return origins


# --------------------------------------------------------------------------------------------
# The networkx reference (docs/model.md, written out independently of vpcro.core.costs)
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Case:
    vehicle: vpcro.Vehicle
    soc: float

    @property
    def label(self) -> str:
        return f"{self.vehicle.name} @ {self.soc:g}"

    @property
    def is_phev(self) -> bool:
        return self.vehicle.kind == PLUG_IN_HYBRID


def fixed_cost_attr(vehicle: vpcro.Vehicle) -> str:
    return f"usd_{vehicle.name}"


def to_networkx(net: vpcro.Network, vehicles: list[vpcro.Vehicle],
                prices: vpcro.Prices) -> "nx.DiGraph":
    """The network as a networkx DiGraph: length and traffic class on every edge, plus the fixed
    per-segment cost of each vehicle that has one (CV and HEV: gasoline, BEV: electricity)."""
    p_ele, p_gas = prices.electricity_usd_per_kwh, prices.gasoline_usd_per_gal
    fixed = [v for v in vehicles if v.kind != PLUG_IN_HYBRID]
    tails, heads = net.tail.tolist(), net.head.tolist()
    lengths, classes = net.length_mi.tolist(), net.traffic.tolist()
    factors = []
    for v in fixed:
        if v.kind == BATTERY_ELECTRIC:
            factors.append((fixed_cost_attr(v), p_ele, v.mi_per_kwh.tolist()))
        else:
            factors.append((fixed_cost_attr(v), p_gas, v.mi_per_gal.tolist()))
    g = nx.DiGraph()
    g.add_nodes_from(range(net.n_nodes))

    def edges():
        for u, w, d, k in zip(tails, heads, lengths, classes):
            attr = {"length_mi": d, "traffic": k}
            for name, price, mu in factors:
                attr[name] = price * d / mu[k]
            yield u, w, attr

    g.add_edges_from(edges())
    if g.number_of_edges() != net.n_segments:
        raise SystemExit("the benchmark network has parallel segments; a DiGraph cannot hold them")
    return g


def nx_fixed_cost(g: "nx.DiGraph", origin: int, vehicle: vpcro.Vehicle, *,
                  paths: bool = True) -> dict[int, float]:
    """networkx's own Dijkstra on the vehicle's fixed per-segment cost."""
    if paths:
        dist, _ = nx.single_source_dijkstra(g, origin, weight=fixed_cost_attr(vehicle))
        return dist
    return nx.single_source_dijkstra_path_length(g, origin, weight=fixed_cost_attr(vehicle))


def nx_phev(g: "nx.DiGraph", origin: int, vehicle: vpcro.Vehicle, soc: float,
            prices: vpcro.Prices) -> dict[int, float]:
    """Label-setting search for a plug-in hybrid (``nx_reference.phev_label_setting``): the
    cost of each node; the search keeps a predecessor per node, a tree as vpcro returns."""
    return phev_label_setting(g, origin, vehicle, soc, prices.electricity_usd_per_kwh,
                              prices.gasoline_usd_per_gal)[0]


# --------------------------------------------------------------------------------------------
# Timing and checks
# --------------------------------------------------------------------------------------------

def timed(fn, *args, **kwargs):
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return time.perf_counter() - t0, out


@dataclass
class Result:
    case: Case
    vpcro_s: list[float] = field(default_factory=list)    # per origin: median seconds
    nx_s: list[float] = field(default_factory=list)       # per origin: as the brief asks
    nx_dist_s: list[float] = field(default_factory=list)  # per origin: distances only
    electric_share: list[float] = field(default_factory=list)


def check_equal(name: str, ref: dict[int, float], value: np.ndarray) -> float:
    """Fail loudly unless ``ref`` (node -> cost) equals ``value`` at every reachable node."""
    ref_arr = np.full(len(value), np.inf)
    ref_arr[np.fromiter(ref.keys(), np.int64, len(ref))] = np.fromiter(ref.values(), float,
                                                                       len(ref))
    fin_ref, fin_val = np.isfinite(ref_arr), np.isfinite(value)
    if not np.array_equal(fin_ref, fin_val):
        bad = np.flatnonzero(fin_ref != fin_val)
        raise SystemExit(f"CORRECTNESS FAILURE {name}: reachability differs at {len(bad)} nodes, "
                         f"e.g. node {bad[0]}: networkx {ref_arr[bad[0]]}, vpcro {value[bad[0]]}")
    a, b = ref_arr[fin_ref], value[fin_ref]
    if not np.allclose(b, a, rtol=RTOL, atol=0.0):
        rel = np.abs(b - a) / np.maximum(np.abs(a), 1e-300)
        i = int(np.argmax(rel))
        node = int(np.flatnonzero(fin_ref)[i])
        raise SystemExit(f"CORRECTNESS FAILURE {name}: {int((rel > RTOL).sum())} nodes differ "
                         f"by more than rtol {RTOL:g}; worst node {node}: networkx {a[i]!r}, "
                         f"vpcro {b[i]!r} (relative {rel[i]:.3e})")
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.abs(b - a) / np.abs(a)
    return float(np.nanmax(np.where(a > 0, rel, 0.0))) if len(a) else 0.0


def check_priced_paths(net, tree, case: Case, prices, rng, k: int = 8) -> float:
    """``price_route`` must price tree paths to sampled nodes at ``tree.value``."""
    reachable = np.flatnonzero(np.isfinite(tree.value))
    worst = 0.0
    for node in rng.choice(reachable, size=min(k, len(reachable)), replace=False):
        if node == tree.origin:
            continue
        priced = vpcro.price_route(net, tree.path(int(node)), case.vehicle, soc=case.soc,
                                   prices=prices)
        expect = float(tree.value[node])
        rel = abs(priced.cost_usd - expect) / expect
        if not rel <= RTOL:
            raise SystemExit(f"CORRECTNESS FAILURE {case.label}: price_route prices the tree "
                             f"path to node {node} at {priced.cost_usd!r}, the tree says "
                             f"{expect!r}")
        worst = max(worst, rel)
    return worst


def profile_cases(net, origin, cases, prices, top: int = 12) -> None:
    """cProfile one least_cost_tree call per case: where vpcro's time goes."""
    for case in cases:
        prof = cProfile.Profile()
        prof.enable()
        for _ in range(5):
            vpcro.least_cost_tree(net, origin, case.vehicle, soc=case.soc, prices=prices)
        prof.disable()
        print(f"\n--- profile: least_cost_tree {case.label}, 5 calls, origin {origin} ---")
        pstats.Stats(prof).sort_stats("tottime").print_stats(top)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--nodes", type=int, default=100_000, help="about how many nodes")
    parser.add_argument("--network", default=None,
                        help="a network file instead of the synthetic grid (three seeded "
                             "origins; a real network has parallel segments and hubs)")
    parser.add_argument("--repeat", type=int, default=5, help="timed runs per origin (vpcro, "
                        "scipy)")
    parser.add_argument("--nx-repeat", type=int, default=2, help="timed runs per origin "
                        "(networkx, slow)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--profile", action="store_true", help="also cProfile least_cost_tree")
    parser.add_argument("--no-fail", action="store_true", help="exit 0 when a target is missed")
    args = parser.parse_args(argv)
    if args.repeat < 1 or args.nx_repeat < 1 or args.nodes < 4:
        parser.error("--repeat and --nx-repeat must be >= 1, --nodes >= 4")

    t_start = time.perf_counter()
    print("machine:")
    for line in machine_state():
        print("  " + line)
    print(f"  networkx {nx.__version__}")

    if args.network:
        build_s, net = timed(vpcro.load_network, args.network)
        print(f"\nnetwork: {args.network}, {net.n_nodes} nodes, {net.n_segments} segments "
              f"({'with' if net.has_parallel else 'without'} parallel segments), "
              f"{net.length_mi.sum():.0f} road miles, loaded in {build_s:.1f} s")
        origins = sorted(np.random.default_rng(args.seed).choice(net.n_nodes, 3,
                                                                 replace=False).tolist())
    else:
        build_s, (net, side) = timed(make_network, args.nodes, args.seed)
        print(f"\nnetwork: {side} x {side} perturbed grid, {net.n_nodes} nodes, "
              f"{net.n_segments} segments, {net.length_mi.sum():.0f} road miles, built in "
              f"{build_s:.1f} s")
        origins = pick_origins(net, side)
    share = net.summary()["traffic_share_by_distance"]
    print("  traffic share by distance: "
          + ", ".join(f"{k} {100 * v:.1f}%" for k, v in share.items()))
    print(f"  origins (node index): {origins}")

    prices = vpcro.Prices()
    library = vpcro.load_vehicles()
    vehicles = [library[name] for name in library]
    cases = [Case(v, 0.9) for v in vehicles]
    if "PHEV20" in library:
        cases.insert(next(i for i, c in enumerate(cases) if c.vehicle.name == "PHEV20") + 1,
                     Case(library["PHEV20"], 0.4))

    csr = csr_matrix((net.length_mi, net.head, net.indptr), shape=(net.n_nodes, net.n_nodes))

    # Warm up every code path once, then time vpcro and the baseline interleaved: in each round,
    # for each origin, the baseline then every case, so that drift in the machine's speed touches
    # all of them alike.
    for o in origins:
        dijkstra(csr, indices=o, return_predecessors=True)
        for case in cases:
            vpcro.least_cost_tree(net, o, case.vehicle, soc=case.soc, prices=prices)
    base = {o: [] for o in origins}
    runs = {(c.label, o): [] for c in cases for o in origins}
    gc.collect()
    gc.disable()
    try:
        for _ in range(args.repeat):
            for o in origins:
                base[o].append(timed(dijkstra, csr, indices=o, return_predecessors=True)[0])
                for case in cases:
                    runs[case.label, o].append(timed(vpcro.least_cost_tree, net, o, case.vehicle,
                                                     soc=case.soc, prices=prices)[0])
    finally:
        gc.enable()
    base_med = [statistics.median(base[o]) for o in origins]
    base_ms = 1e3 * statistics.fmean(base_med)
    results = {c.label: Result(c, vpcro_s=[statistics.median(runs[c.label, o]) for o in origins])
               for c in cases}

    # The networkx reference: time it and check its costs against vpcro's trees. A DiGraph
    # holds one segment per pair of nodes: on a network with parallel segments there is none.
    with_nx = not net.has_parallel
    worst_nx = worst_priced = 0.0
    rng = np.random.default_rng(args.seed)
    if not with_nx:
        print("  networkx reference skipped: the network has parallel segments, which a "
              "DiGraph cannot hold; price_route is still checked on sampled tree paths")
        for case in cases:
            for o in origins:
                tree = vpcro.least_cost_tree(net, o, case.vehicle, soc=case.soc, prices=prices)
                worst_priced = max(worst_priced,
                                   check_priced_paths(net, tree, case, prices, rng))
                if tree.electric is not None:
                    results[case.label].electric_share.append(float(
                        tree.electric.sum() / np.isfinite(tree.value).sum()))
    else:
        nx_build_s, g = timed(to_networkx, net, vehicles, prices)
        print(f"  networkx DiGraph built in {nx_build_s:.1f} s")
        gc.collect()
        for case in cases:
            res = results[case.label]
            for o in origins:
                tree = vpcro.least_cost_tree(net, o, case.vehicle, soc=case.soc, prices=prices)
                if tree.electric is not None:
                    res.electric_share.append(float(tree.electric.sum()
                                                    / np.isfinite(tree.value).sum()))
                times, times_dist = [], []
                gc.disable()
                try:
                    for _ in range(args.nx_repeat):
                        if case.is_phev:
                            dt, ref = timed(nx_phev, g, o, case.vehicle, case.soc, prices)
                            times.append(dt)
                            times_dist.append(dt)  # it computes costs only, no paths
                        else:
                            dt, ref = timed(nx_fixed_cost, g, o, case.vehicle, paths=True)
                            times.append(dt)
                            del ref
                            dt, ref = timed(nx_fixed_cost, g, o, case.vehicle, paths=False)
                            times_dist.append(dt)
                finally:
                    gc.enable()
                res.nx_s.append(statistics.median(times))
                res.nx_dist_s.append(statistics.median(times_dist))
                worst_nx = max(worst_nx, check_equal(f"{case.label}, origin {o}", ref, tree.value))
                worst_priced = max(worst_priced, check_priced_paths(net, tree, case, prices, rng))
                del ref
        del g
        gc.collect()
        print(f"  correctness: networkx costs equal tree.value at every node of every tree "
              f"(largest relative difference {worst_nx:.1e}); price_route matches sampled tree "
              f"paths (largest relative difference {worst_priced:.1e})")

    # The table.
    print(f"\nbaseline: one plain scipy dijkstra(csr, indices=origin, return_predecessors=True) "
          f"= {base_ms:.2f} ms (mean over {len(origins)} origins of the median of "
          f"{args.repeat}; per origin {', '.join(f'{1e3 * b:.2f}' for b in base_med)} ms)")
    print(f"targets: CV, HEV, BEV <= {FIXED_COST_MAX_RATIO}x baseline; PHEV <= "
          f"{PHEV_MAX_RATIO}x baseline; >= {MIN_SPEEDUP:g}x faster than networkx\n")
    header = (f"{'vehicle':<8} {'soc':>4} {'E kWh':>6} {'elec%':>6} {'vpcro ms':>9} "
              f"{'x scipy':>8} {'target':>7} {'nx ms':>9} {'speedup':>8} {'nx-dist ms':>11} "
              f"{'speedup':>8}  result")
    print(header)
    print("-" * len(header))
    failures = []
    for case in cases:
        res = results[case.label]
        v_ms = 1e3 * statistics.fmean(res.vpcro_s)
        nx_ms = 1e3 * statistics.fmean(res.nx_s) if res.nx_s else math.nan
        nxd_ms = 1e3 * statistics.fmean(res.nx_dist_s) if res.nx_dist_s else math.nan
        ratio = v_ms / base_ms
        limit = PHEV_MAX_RATIO if case.is_phev else FIXED_COST_MAX_RATIO
        speedup, speedup_dist = nx_ms / v_ms, nxd_ms / v_ms
        missed = []
        if ratio > limit:
            missed.append(f"{ratio:.2f}x scipy > {limit}x")
        if with_nx and speedup < MIN_SPEEDUP:
            missed.append(f"{speedup:.1f}x networkx < {MIN_SPEEDUP:g}x")
        if missed:
            failures.append(f"{case.label}: " + "; ".join(missed))
        energy = case.vehicle.usable_energy_kwh(case.soc)
        elec = f"{100 * statistics.fmean(res.electric_share):.1f}" if res.electric_share else "-"
        if with_nx:
            nx_cols = (f"{nx_ms:>9.0f} {speedup:>7.1f}x {nxd_ms:>11.0f} {speedup_dist:>7.1f}x")
        else:  # no networkx reference on this network: say so rather than print nan
            nx_cols = f"{'-':>9} {'-':>8} {'-':>11} {'-':>8}"
        print(f"{case.vehicle.name:<8} {case.soc:>4.2f} {energy:>6.2f} {elec:>6} {v_ms:>9.2f} "
              f"{ratio:>7.2f}x {'<=' + str(limit):>7} {nx_cols}  {'FAIL' if missed else 'PASS'}")

    print("\nper origin (vpcro ms / ratio to that origin's baseline):")
    for case in cases:
        res = results[case.label]
        print(f"  {case.label:<14} " + "   ".join(
            f"{1e3 * v:7.2f} ms {v / b:5.2f}x" for v, b in zip(res.vpcro_s, base_med)))
    print("\nnx ms: nx.single_source_dijkstra (distances and a path to every node) for CV, HEV, "
          "BEV100;\n       the heapq label-setting search (costs only) for the plug-in hybrids.")
    print("nx-dist ms: nx.single_source_dijkstra_path_length (distances only) for CV, HEV, "
          "BEV100,\n       the same heapq search for the plug-in hybrids. vpcro returns costs "
          "and a predecessor\n       segment per node. elec%: share of reachable nodes reached "
          "all-electric (plug-in hybrids).")

    if args.profile:
        profile_cases(net, origins[0], cases, prices)

    print("\nmachine after the run:")
    for line in machine_state()[1:2]:
        print("  " + line)
    print(f"total run time {time.perf_counter() - t_start:.0f} s")
    return verdict(failures, no_fail=args.no_fail)


if __name__ == "__main__":
    sys.exit(main())
