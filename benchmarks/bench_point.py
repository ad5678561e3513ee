#!/usr/bin/env python
"""Benchmark point queries on a contraction hierarchy against the tree search, per powertrain.

Run from the repository root, after ``python scripts/build_porto_all.py``::

    python benchmarks/bench_point.py [--network build/porto-all.geojson] [--queries 2000]
                                     [--agree 10000] [--grids 100000] [--grids 100000,1000000]
                                     [--no-fail]

For each network (the Porto all-roads network, then synthetic perturbed grids from
``bench_trees.make_network``) it measures:

* **preprocessing**: ordering the nodes (inertial nested dissection) and contracting them;
  **customization** of one metric; the process's resident memory before and after;
* **per query**, through the library call a user makes (``vpcro.route(net, o, d, vehicle, soc=...)``,
  objective cost, the route priced as always) with the hierarchy and the cases' metrics prepared
  (``vpcro.prepare(net, vehicles=...)``):
  p50 and p99 over ``--queries`` random pairs with distinct origins, for CV, HEV, BEV100 and
  PHEV20 at SOC 0.9 and 0.4; against the **tree-based answer** to the same queries (the
  least-cost tree from the origin, the route read off it and priced alike), in the same run;
* **agreement**: ``--agree`` random queries per case (``--agree / 100`` origins, 100
  destinations each) whose cost is within ``cch.GAP`` (1e-6) relative of the tree's and whose
  feasibility is the same, with the worst relative difference seen;
* **when the hierarchy pays**: how many point queries its preprocessing costs, at the tree's
  per-query time; the engine (``core.point``) builds it after about that many;
* **a user's own vehicle**, its first query (a new vehicle each query, so no metric of its is
  customized: an HEV with its own gallons, a PHEV20 with its own kWh, per mile scaled by
  0.8-1.1), p50 and p99 over ``--own`` queries, against the tree-based answer.

Targets (issue "point queries at contraction-hierarchy speed", on Porto all-roads): p50 <= 0.3 ms
and p99 <= 2 ms for CV, HEV and BEV100; PHEV20 at SOC 0.9 and 0.4 p50 <= 0.6 ms; each >= 20x the
tree-based answer; every agreement query within 1e-6 and as feasible. The grids have no target.
A missed target exits 2 (0 with ``--no-fail``).
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import resource
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_common import machine_state, verdict  # noqa: E402
from bench_trees import make_network  # noqa: E402

import vpcro  # noqa: E402
from vpcro.core import cch, point  # noqa: E402
from vpcro.core.pricing import price_route  # noqa: E402
from vpcro.core.vehicles import resolve_vehicle  # noqa: E402
from vpcro.core.search import tree  # noqa: E402

CASES = [("CV", 0.9), ("HEV", 0.9), ("BEV100", 0.9), ("PHEV20", 0.9), ("PHEV20", 0.4)]
TARGET_P50_MS = {"CV": 0.3, "HEV": 0.3, "BEV100": 0.3, "PHEV20": 0.6}
TARGET_P99_MS = {"CV": 2.0, "HEV": 2.0, "BEV100": 2.0}
TARGET_SPEEDUP = 20.0


def rss_mb() -> float:
    """The process's resident memory now, in MB (from /proc; the peak where there is none)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * resource.getpagesize() / 1e6
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3


def percentiles(seconds: list[float]) -> tuple[float, float]:
    return float(np.percentile(seconds, 50) * 1e3), float(np.percentile(seconds, 99) * 1e3)


def bench_network(label: str, net: vpcro.Network, args, rng: np.random.Generator,
                  failures: list[str] | None) -> None:
    print(f"\n## {label}: {net.n_nodes} nodes, {net.n_segments} segments")
    gc.collect()
    before = rss_mb()
    start = time.perf_counter()
    hierarchy = cch.Hierarchy.build(net)
    order_s = time.perf_counter() - start
    start = time.perf_counter()
    again = cch.Hierarchy.build(net, hierarchy.order)
    contract_s = time.perf_counter() - start
    start = time.perf_counter()
    again.metric(net.length_mi)
    customize_s = time.perf_counter() - start
    # The cases' metrics too, as a service does at start: the queries timed are the hierarchy's.
    point.prepare(net, hierarchy.order, [resolve_vehicle(name) for name, _ in CASES])
    print(f"preprocessing: ordering {order_s:.2f} s, contraction {contract_s:.3f} s; one "
          f"customization {customize_s * 1e3:.0f} ms")
    ids = net.node_ids
    n_q = args.queries
    origins = rng.choice(net.n_nodes, size=n_q, replace=n_q > net.n_nodes)
    dests = rng.integers(0, net.n_nodes, n_q)
    rows = []
    for name, soc in CASES:
        vehicle = resolve_vehicle(name)
        vpcro.route(net, ids[origins[0]], ids[dests[0]], name, soc=soc)  # customizes
        times = []
        for o, d in zip(origins.tolist(), dests.tolist()):
            t0 = time.perf_counter()
            vpcro.route(net, ids[o], ids[d], name, soc=soc)
            times.append(time.perf_counter() - t0)
        p50, p99 = percentiles(times)
        n_tree = min(n_q, args.tree_queries)
        tree_times = []
        for o, d in zip(origins[:n_tree].tolist(), dests[:n_tree].tolist()):
            t0 = time.perf_counter()
            price_route(net, tree(net, o, "cost", vehicle=vehicle, soc=soc).path(d), vehicle,
                        soc=soc)
            tree_times.append(time.perf_counter() - t0)
        t50, _ = percentiles(tree_times)
        worst, disagree, checked = agreement(net, vehicle, soc, args.agree, rng)
        rows.append((name, soc, p50, p99, t50, worst, disagree, checked))
        if failures is not None:
            label_case = f"{name} @ {soc:g}"
            if p50 > TARGET_P50_MS[name]:
                failures.append(f"{label_case}: p50 {p50:.3f} ms (goal <= {TARGET_P50_MS[name]})")
            if name in TARGET_P99_MS and p99 > TARGET_P99_MS[name]:
                failures.append(f"{label_case}: p99 {p99:.3f} ms (goal <= {TARGET_P99_MS[name]})")
            if t50 / p50 < TARGET_SPEEDUP:
                failures.append(f"{label_case}: {t50 / p50:.1f}x the tree (goal >= 20x)")
            if disagree:
                failures.append(f"{label_case}: {disagree} of {checked} queries disagree")
    gc.collect()
    counts = point.engine(net).counts
    print(f"memory: {before:.0f} MB before the hierarchy, {rss_mb():.0f} MB with it and "
          f"{len(point.engine(net)._metrics)} metrics")
    print(f"queries answered on the hierarchy {counts['hierarchy']:,} (of which searched exactly "
          f"within the query's length, being uncertified: {counts['exact']:,}), by a tree "
          f"{counts['tree']:,}")
    print("\n| case | p50 ms | p99 ms | tree p50 ms | speed-up | agreement (worst rel. diff.) "
          "| hierarchy pays after |")
    print("|---|---|---|---|---|---|---|")
    for name, soc, p50, p99, t50, worst, disagree, checked in rows:
        saved_s = t50 / 1e3 - p50 / 1e3  # what a query on the hierarchy saves over a tree
        pays = f"{(order_s + contract_s + 2 * customize_s) / saved_s:.0f} queries" \
            if saved_s > 0 else "never (no quicker than the tree)"
        print(f"| {name} @ {soc:g} | {p50:.3f} | {p99:.3f} | {t50:.2f} | {_times(t50 / p50)} | "
              f"{checked - disagree}/{checked} ({worst:.1e}) | {pays} |")
    own_vehicles(net, origins[:args.own], dests[:args.own], rng)


def own_vehicles(net: vpcro.Network, origins: np.ndarray, dests: np.ndarray,
                 rng: np.random.Generator) -> None:
    """The first query of a user's own vehicle (a new one each query), against the tree."""
    print("\n| a user's own vehicle, first query | p50 ms | p99 ms | tree p50 ms | speed-up | "
          "answered by |\n|---|---|---|---|---|---|")
    counts = point.engine(net).counts
    for name, soc, field in (("HEV", 0.9, "mi_per_gal"), ("PHEV20", 0.9, "mi_per_kwh"),
                             ("PHEV20", 0.4, "mi_per_kwh")):
        base = resolve_vehicle(name)
        before = dict(counts)
        times, tree_times = [], []
        for k, (o, d) in enumerate(zip(origins.tolist(), dests.tolist())):
            own = dataclasses.replace(base, name=f"own{k}", **{
                field: getattr(base, field) * float(rng.uniform(0.8, 1.1))})
            t0 = time.perf_counter()
            vpcro.route(net, net.node_ids[o], net.node_ids[d], own, soc=soc)
            times.append(time.perf_counter() - t0)
            if k < 100:
                t0 = time.perf_counter()
                price_route(net, tree(net, o, "cost", vehicle=own, soc=soc).path(d), own,
                            soc=soc)
                tree_times.append(time.perf_counter() - t0)
        p50, p99 = percentiles(times)
        t50, _ = percentiles(tree_times)
        by = ", ".join(f"{k} {counts[k] - before[k]}" for k in counts)
        print(f"| {name} ({field} x 0.8-1.1) @ {soc:g} | {p50:.2f} | {p99:.2f} | {t50:.2f} | "
              f"{t50 / p50:.1f}x | {by} |")


def agreement(net, vehicle, soc, count: int, rng) -> tuple[float, int, int]:
    """(worst relative difference, disagreements, queries) against the tree search."""
    per = 100
    worst, bad, checked = 0.0, 0, 0
    eng = point.engine(net)
    for o in rng.choice(net.n_nodes, size=max(1, count // per), replace=False).tolist():
        t = tree(net, o, "cost", vehicle=vehicle, soc=soc)
        for d in rng.integers(0, net.n_nodes, per).tolist():
            if d == o:
                continue
            got = price_route(net, eng.path(o, d, "cost", vehicle=vehicle, soc=soc), vehicle,
                              soc=soc)
            want = price_route(net, t.path(d), vehicle, soc=soc)
            rel = abs(got.cost_usd - want.cost_usd) / want.cost_usd if want.cost_usd else 0.0
            worst = max(worst, rel)
            bad += rel > cch.GAP or got.feasible != want.feasible
            checked += 1
    return worst, bad, checked


def _times(ratio: float) -> str:
    """A speed-up as printed: a decimal below 10x, where the rounding would hide it."""
    return f"{ratio:.1f}x" if ratio < 10 else f"{ratio:.0f}x"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--network", type=Path, default=Path("build/porto-all.geojson"))
    parser.add_argument("--queries", type=int, default=2000)
    parser.add_argument("--tree-queries", type=int, default=200)
    parser.add_argument("--own", type=int, default=300,
                        help="first queries of users' own vehicles, per case")
    parser.add_argument("--agree", type=int, default=10_000)
    parser.add_argument("--grids", default="100000",
                        help="comma-separated grid sizes (nodes); empty for none")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--no-fail", action="store_true")
    args = parser.parse_args(argv)
    print("\n".join(machine_state()))
    if not args.network.exists():
        print(f"{args.network}: missing; build it with python scripts/build_porto_all.py",
              file=sys.stderr)
        return 1
    rng = np.random.default_rng(args.seed)
    failures: list[str] = []
    start = time.perf_counter()
    net = vpcro.load_network(args.network)
    print(f"loaded {args.network} in {time.perf_counter() - start:.1f} s")
    bench_network(f"Porto all roads ({args.network})", net, args, rng, failures)
    for size in [int(x) for x in args.grids.split(",") if x.strip()]:
        grid, _ = make_network(size, args.seed)
        bench_network(f"synthetic grid of {size} nodes (no target)", grid, args, rng, None)
    print("\nmachine after: " + machine_state()[1])
    return verdict(failures, no_fail=args.no_fail)


if __name__ == "__main__":
    sys.exit(main())
