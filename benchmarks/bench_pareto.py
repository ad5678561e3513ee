#!/usr/bin/env python
"""Benchmark money against time through the library: the Pareto set and the value-of-time route.

Run from the repository root::

    python benchmarks/bench_pareto.py [--network PATH] [--queries 300] [--value-of-time 15]
                                      [--sections pareto,value-of-time,tolls] [--no-fail]

On the network (the shipped default, Porto main roads, unless ``--network`` names another) and
``--queries`` random pairs of distinct nodes (seeded), for CV, BEV100 and PHEV20 at SOC 0.9 and
0.4, it prints:

* **the Pareto set** (``vpcro.pareto_routes``, default ``max_routes``): p50 and p99 of a query,
  the set's size (median, p99, largest), the labels settled, and how many sets were truncated;
* **the value-of-time route** (``vpcro.value_of_time_route`` at ``--value-of-time`` $/h): p50
  and p99, against a least-cost query of the same vehicle and pairs in the same run, timed
  alternately: ``vpcro.route(..., objective="cost")`` with the network prepared
  (``vpcro.prepare``: contraction hierarchy and the vehicles' metrics, as a service runs), and
  the tree-based answer (``vpcro.least_cost_tree``, the route read off it and priced).

With tolls (the network's own rate, else Portugal's motorway rate ``TOLL_RATE``): for CV and
BEV100 (whose labels then carry the kWh as a third value) the Pareto set and the value-of-time
route against the same query without tolls, timed alternately on the same pairs (ratios).

Then the cold start of the compiled searches (``core.kernels``): ``vpcro route --pareto`` on the
default network in a fresh process with numba's cache empty (a new ``NUMBA_CACHE_DIR``: every
kernel compiled), again with it filled, and ``vpcro route`` without ``--pareto`` (no kernel),
each the median of ``--cold-runs`` (``0``: not measured).

Targets (issue "money against time"): on the default network a Pareto query's p50 <= 2 ms; on a
network of at least ``METRO_NODES`` nodes (Porto all roads) p50 <= 20 ms and p99 <= 300 ms for
CV and BEV100; a value-of-time query's p50 <= 1.5x a least-cost query's (``vpcro.route``,
prepared). A missed target exits 2 (0 with ``--no-fail``).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_common import machine_state, verdict  # noqa: E402

import vpcro  # noqa: E402
from vpcro.core.pricing import price_route  # noqa: E402
from vpcro.core.vehicles import resolve_vehicle  # noqa: E402

CASES = [("CV", 0.9), ("BEV100", 0.9), ("PHEV20", 0.9), ("PHEV20", 0.4)]
TOLL_CASES = [("CV", 0.9), ("BEV100", 0.9), ("BEV100", 0.4)]
#: Portugal's motorway tolls per mile, where the network gives no rate of its own.
TOLL_RATE = 0.166
TARGET_PARETO_P50_MS = 2.0
#: Networks of at least this many nodes are held to the metropolitan targets.
METRO_NODES = 40_000
TARGET_METRO_P50_MS = 20.0
TARGET_METRO_P99_MS = 300.0
TARGET_RATIO = 1.5
#: ``vpcro route --pareto`` on the default network, for the cold start.
COLD_COMMAND = ["route", "--from", "1218949616", "--to", "26122781", "--vehicle", "PHEV20",
                "--soc", "0.35", "--objective", "cost"]


def timed(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def pct(xs: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(xs) * 1e3, q))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--network", default=None, help="a network file (default: the shipped one)")
    ap.add_argument("--queries", type=int, default=300)
    ap.add_argument("--value-of-time", type=float, default=15.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--cold-runs", type=int, default=3)
    ap.add_argument("--sections", default="pareto,value-of-time,tolls",
                    help="which to run, comma-separated (default: all three)")
    ap.add_argument("--no-fail", action="store_true")
    args = ap.parse_args(argv)
    sections = {x.strip() for x in args.sections.split(",") if x.strip()}
    unknown = sections - {"pareto", "value-of-time", "tolls"}
    if unknown:
        ap.error(f"--sections: unknown {', '.join(sorted(unknown))}")

    print("\n".join(machine_state()))
    net = vpcro.load_network(args.network) if args.network else vpcro.load_network()
    default = args.network is None
    metro = net.n_nodes >= METRO_NODES
    print(f"network: {net.label} ({net.n_nodes} nodes, {net.n_segments} segments)")
    rng = np.random.default_rng(args.seed)
    ids = net.node_ids
    pairs = []
    while len(pairs) < args.queries:
        o, d = (int(k) for k in rng.integers(0, net.n_nodes, 2))
        if o != d:
            pairs.append((ids[o], ids[d]))
    vehicles = [resolve_vehicle(name) for name in {n for n, _ in CASES}]
    vpcro.prepare(net, vehicles=vehicles)
    v = args.value_of_time
    failures: list[str] = []

    if "pareto" in sections:
        pareto_section(net, pairs, default, metro, failures)
    if "value-of-time" in sections:
        value_of_time_section(net, pairs, v, failures)
    if "tolls" in sections:
        tolls(net, pairs, v)
    if args.cold_runs > 0:
        cold_start(args.cold_runs)
    return verdict(failures, no_fail=args.no_fail)


def pareto_section(net: vpcro.Network, pairs: list, default: bool, metro: bool,
                   failures: list[str]) -> None:
    """Print the Pareto set's p50, p99, sizes and labels per case, and note missed targets."""
    print(f"\nPareto set (vpcro.pareto_routes), {len(pairs)} queries")
    print(f"{'case':<14}{'p50 ms':>9}{'p99 ms':>9}{'size p50':>10}{'p99':>6}{'max':>6}"
          f"{'labels p50':>12}{'p99':>8}{'truncated':>11}")
    for name, soc in CASES:
        vpcro.pareto_routes(net, *pairs[0], name, soc=soc)  # the vehicle's weights, once
        times, sizes, labels, truncated = [], [], [], 0
        for o, d in pairs:
            start = time.perf_counter()
            s = vpcro.pareto_routes(net, o, d, name, soc=soc)
            times.append(time.perf_counter() - start)
            sizes.append(s.size)
            labels.append(s.labels)
            truncated += s.truncated
        p50, p99 = pct(times, 50), pct(times, 99)
        print(f"{name + ' ' + str(soc):<14}{p50:>9.3f}{p99:>9.3f}"
              f"{np.median(sizes):>10.0f}{np.percentile(sizes, 99):>6.0f}{max(sizes):>6}"
              f"{np.median(labels):>12.0f}{np.percentile(labels, 99):>8.0f}{truncated:>11}")
        if default and name in ("CV", "BEV100") and p50 > TARGET_PARETO_P50_MS:
            failures.append(f"Pareto {name} {soc}: p50 {p50:.3f} ms > {TARGET_PARETO_P50_MS} ms")
        if metro and name in ("CV", "BEV100"):
            if p50 > TARGET_METRO_P50_MS:
                failures.append(f"Pareto {name} {soc}: p50 {p50:.1f} ms > "
                                f"{TARGET_METRO_P50_MS} ms")
            if p99 > TARGET_METRO_P99_MS:
                failures.append(f"Pareto {name} {soc}: p99 {p99:.1f} ms > "
                                f"{TARGET_METRO_P99_MS} ms")


def value_of_time_section(net: vpcro.Network, pairs: list, v: float,
                          failures: list[str]) -> None:
    """Print the value-of-time query against least-cost queries per case (ratios), and note a
    missed target."""
    print(f"\nValue of time {v:g} $/h (vpcro.value_of_time_route) against least cost, "
          f"{len(pairs)} queries each, alternately")
    print(f"{'case':<14}{'VoT p50':>9}{'p99':>8}{'route p50':>11}{'p99':>8}{'tree p50':>10}"
          f"{'VoT/route':>11}{'VoT/tree':>10}")
    for name, soc in CASES:
        vehicle = resolve_vehicle(name)
        vot, plain, tree = [], [], []
        for o, d in pairs:
            vot.append(timed(lambda: vpcro.value_of_time_route(net, o, d, vehicle, soc=soc,
                                                               value_of_time=v)))
            plain.append(timed(lambda: vpcro.route(net, o, d, vehicle, soc=soc)))

            def by_tree() -> None:
                t = vpcro.least_cost_tree(net, net.node_index(o), vehicle, soc=soc)
                price_route(net, t.path(net.node_index(d)), vehicle, soc=soc)
            tree.append(timed(by_tree))
        ratio = pct(vot, 50) / pct(plain, 50)
        print(f"{name + ' ' + str(soc):<14}{pct(vot, 50):>9.3f}{pct(vot, 99):>8.3f}"
              f"{pct(plain, 50):>11.3f}{pct(plain, 99):>8.3f}{pct(tree, 50):>10.3f}"
              f"{ratio:>11.2f}{pct(vot, 50) / pct(tree, 50):>10.2f}")
        if ratio > TARGET_RATIO:
            failures.append(f"value of time {name} {soc}: p50 {ratio:.2f}x a least-cost query "
                            f"> {TARGET_RATIO}x")


def tolls(net: vpcro.Network, pairs: list, v: float) -> None:
    """Print the Pareto set's and the value-of-time route's p50 with tolls against the same
    queries without, timed alternately."""
    rate = net.toll_rate[0] if net.toll_rate else TOLL_RATE
    tolled = vpcro.Prices(toll_rate_usd_per_mi=rate)
    print(f"\nWith tolls at {rate:g} $/mi against none, {len(pairs)} queries each, alternately")
    print(f"{'case':<14}{'Pareto p50':>11}{'p99':>8}{'untolled':>10}{'ratio':>7}"
          f"{'labels p50':>12}{'VoT p50':>9}{'untolled':>10}{'ratio':>7}")
    for name, soc in TOLL_CASES:
        vpcro.pareto_routes(net, *pairs[0], name, soc=soc, prices=tolled)  # weights, once
        with_t, without, labels, vot_t, vot = [], [], [], [], []
        for o, d in pairs:
            start = time.perf_counter()
            s = vpcro.pareto_routes(net, o, d, name, soc=soc, prices=tolled)
            with_t.append(time.perf_counter() - start)
            labels.append(s.labels)
            without.append(timed(lambda: vpcro.pareto_routes(net, o, d, name, soc=soc)))
            vot_t.append(timed(lambda: vpcro.value_of_time_route(
                net, o, d, name, soc=soc, prices=tolled, value_of_time=v)))
            vot.append(timed(lambda: vpcro.value_of_time_route(net, o, d, name, soc=soc,
                                                               value_of_time=v)))
        print(f"{name + ' ' + str(soc):<14}{pct(with_t, 50):>11.3f}{pct(with_t, 99):>8.3f}"
              f"{pct(without, 50):>10.3f}{pct(with_t, 50) / pct(without, 50):>7.2f}"
              f"{np.median(labels):>12.0f}{pct(vot_t, 50):>9.3f}{pct(vot, 50):>10.3f}"
              f"{pct(vot_t, 50) / pct(vot, 50):>7.2f}")


def cold_start(runs: int) -> None:
    """Print the wall seconds of ``vpcro route --pareto`` in a fresh process, numba's cache
    empty and then filled, against ``vpcro route`` alone (medians of ``runs``)."""
    cmd = [sys.executable, "-m", "vpcro", *COLD_COMMAND]

    def wall(extra: list[str], env: dict[str, str]) -> float:
        start = time.perf_counter()
        subprocess.run(cmd + extra, check=True, stdout=subprocess.DEVNULL, env=env)
        return time.perf_counter() - start

    plain, cold, warm = [], [], []
    for _ in range(runs):
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "NUMBA_CACHE_DIR": cache}
            plain.append(wall([], env))
            cold.append(wall(["--pareto"], env))
            warm.append(wall(["--pareto"], env))
    p, c, w = (float(np.median(x)) for x in (plain, cold, warm))
    print(f"\ncold start, {runs} runs (median wall s): vpcro route {p:.2f}; with --pareto, "
          f"numba's cache empty {c:.2f} (+{c - p:.2f}), filled {w:.2f} (+{w - p:.2f})")


if __name__ == "__main__":
    sys.exit(main())
