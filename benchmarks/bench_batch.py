#!/usr/bin/env python
"""Benchmark ``vpcro batch``: queries a second after the network is loaded, on Porto all-roads.

Run from the repository root, after ``python scripts/build_porto_all.py``::

    python benchmarks/bench_batch.py [--network build/porto-all.geojson] [--queries 100000]
                                     [--workers 1,2] [--repeat 2]
                                     [--mixes fixed-cost,library] [--no-fail]

It writes ``--queries`` random queries (seeded; origins and destinations drawn uniformly from the
nodes, so nearly every origin is distinct) for two vehicle mixes:

* **fixed-cost**: CV, HEV and BEV100 in equal shares, each segment's cost fixed per vehicle;
* **library**: the shipped library's six vehicles in equal shares, the plug-in hybrids at SOCs
  0.9, 0.6, 0.4 and 0.2 in equal shares (their low-charge queries need the exact search of the
  battery's reach, about 1-3 ms each).

and runs the command a user runs, ``vpcro batch NETWORK QUERIES.csv --format csv -o OUT``, with
each ``--jobs``. The throughput *after load* is ``(queries - 1) / (T(queries) - T(1))``: the
same command on one query, run alongside, measures what loading costs. The baseline, measured in
the same run, is RoutingKit's bare query with its path on the same pairs and metrics (no pricing,
no rows): the batch's throughput is also given as a fraction of it. Every run's output is checked:
one row per query, none failed.

Target (issue "point queries at contraction-hierarchy speed"): >= 10,000 queries/s after load
with 2 workers on the fixed-cost mix. The library mix is reported without a target. A missed target
exits 2 (0 with ``--no-fail``).
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_common import machine_state, print_targets, verdict  # noqa: E402

import vpcro  # noqa: E402
from vpcro.core import point  # noqa: E402
from vpcro.core.costs import electricity_kwh, gasoline_gal  # noqa: E402
from vpcro.core.vehicles import resolve_vehicle  # noqa: E402

MIXES = {
    "fixed-cost": [("CV", 0.9), ("HEV", 0.9), ("BEV100", 0.9)],
    "library": [("CV", 0.9), ("HEV", 0.9), ("BEV100", 0.9),
                *((f"PHEV{r}", s) for r in (20, 40, 60) for s in (0.9, 0.6, 0.4, 0.2))],
}
TARGET_QPS = 10_000.0
TARGET_MIX, TARGET_JOBS = "fixed-cost", 2


def write_queries(path: Path, net: vpcro.Network, mix: list[tuple[str, float]], count: int,
                  rng: np.random.Generator) -> np.ndarray:
    """Write ``count`` random queries of ``mix``; their (origin, destination, case) indices."""
    pairs = rng.integers(net.n_nodes, size=(count, 2))
    # Vehicles are drawn by name, then SOC within the vehicle's share, so that each vehicle has
    # an equal share whatever the number of SOCs it comes with.
    names = list(dict.fromkeys(name for name, _ in mix))
    by_name = {n: [i for i, (m, _) in enumerate(mix) if m == n] for n in names}
    which = rng.integers(len(names), size=count)
    pick = rng.random(count)
    cases = np.array([by_name[names[w]][int(p * len(by_name[names[w]]))]
                      for w, p in zip(which, pick)])
    ids = net.node_ids
    with open(path, "w", newline="") as fh:
        out = csv.writer(fh)
        # The least-cost route alone, as measured against the bare query (a row without an
        # objective asks for all three).
        out.writerow(["origin", "destination", "vehicle", "soc", "objective"])
        for (o, d), c in zip(pairs.tolist(), cases.tolist()):
            out.writerow([ids[o], ids[d], mix[c][0], mix[c][1], "cost"])
    return np.column_stack([pairs, cases])


def run_batch(network: Path, queries: Path, out: Path, jobs: int) -> float:
    """Wall seconds of one ``vpcro batch`` run; exits when it fails."""
    cmd = [sys.executable, "-m", "vpcro", "batch", str(network), str(queries), "--format",
           "csv", "-o", str(out), "--workers", str(jobs)]
    start = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode:
        sys.exit(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr}")
    return wall


def check_output(out: Path, count: int) -> None:
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if len(rows) != count:
        sys.exit(f"{out}: {len(rows)} rows for {count} queries")
    failed = [r for r in rows if r.get("error")]
    if failed:
        sys.exit(f"{out}: {len(failed)} queries failed, e.g. {failed[0]['error']}")


def bare_queries_per_second(net: vpcro.Network, mix: list[tuple[str, float]],
                            plan: np.ndarray) -> float:
    """RoutingKit's bare query with its path, on each query's metric (kWh or gallons)."""
    eng = point.engine(net)
    metrics = []
    for name, _ in mix:
        v = resolve_vehicle(name)
        metrics.append(eng.metric(("bench", name), (lambda v=v: electricity_kwh(net, v))
                                  if v.uses_battery else (lambda v=v: gasoline_gal(net, v))))
    start = time.perf_counter()
    for o, d, c in plan.tolist():
        metrics[c].path(o, d)
    return len(plan) / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--network", type=Path, default=Path("build/porto-all.geojson"))
    ap.add_argument("--queries", type=int, default=100_000)
    ap.add_argument("--workers", default="1,2", help="comma-separated worker counts")
    ap.add_argument("--repeat", type=int, default=2, help="runs of each, the best counts")
    ap.add_argument("--mixes", default=",".join(MIXES), help="comma-separated mixes to run")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--no-fail", action="store_true")
    args = ap.parse_args(argv)
    if not args.network.exists():
        sys.exit(f"{args.network}: not found; build it with python scripts/build_porto_all.py")
    jobs = [int(j) for j in args.workers.split(",")]
    print("# vpcro batch throughput\n")
    print("\n".join(f"- {line}" for line in machine_state()))
    net = vpcro.load_network(args.network)
    vpcro.prepare(net)
    print(f"\n{args.network}: {net.n_nodes} nodes, {net.n_segments} segments; "
          f"{args.queries} queries a mix, best of {args.repeat}")
    rng = np.random.default_rng(args.seed)
    rows, measured = [], {}
    with tempfile.TemporaryDirectory(prefix="vpcro-bench-batch-") as tmp:
        tmp = Path(tmp)
        print("\n| mix | workers | load s | batch s | queries/s after load | bare RoutingKit q/s "
              "| batch / bare |\n|---|---|---|---|---|---|---|")
        for label in args.mixes.split(","):
            mix = MIXES[label]
            many, one, out = tmp / f"{label}.csv", tmp / f"{label}-1.csv", tmp / "out.csv"
            plan = write_queries(many, net, mix, args.queries, rng)
            write_queries(one, net, mix, 1, rng)
            bare = bare_queries_per_second(net, mix, plan)
            for j in jobs:
                load = min(run_batch(args.network, one, out, j) for _ in range(args.repeat))
                walls = []
                for _ in range(args.repeat):
                    walls.append(run_batch(args.network, many, out, j))
                    check_output(out, args.queries)
                wall = min(walls)
                qps = (args.queries - 1) / max(wall - load, 1e-9)
                measured[label, j] = qps
                print(f"| {label} | {j} | {load:.2f} | {wall:.2f} | {qps:,.0f} | {bare:,.0f} "
                      f"| {qps / bare:.2f} |")
    if (TARGET_MIX, TARGET_JOBS) in measured:
        got = measured[TARGET_MIX, TARGET_JOBS]
        rows.append((f"queries/s after load, {TARGET_MIX} mix, {TARGET_JOBS} workers",
                     f"{got:,.0f}", f">= {TARGET_QPS:,.0f}", got >= TARGET_QPS))
    return verdict(print_targets(rows), no_fail=args.no_fail)


if __name__ == "__main__":
    sys.exit(main())
