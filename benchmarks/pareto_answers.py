#!/usr/bin/env python
"""Write every money-against-time answer of a sample of trips to a file, or compare two such
files to the bit: the check that a faster search gives the same answers as the one before it.

Run from the repository root, once with each version of the code on the path::

    PYTHONPATH=OLD/src python benchmarks/pareto_answers.py dump old.pkl [--network PATH]
    PYTHONPATH=src python benchmarks/pareto_answers.py dump new.pkl [--network PATH]
    python benchmarks/pareto_answers.py compare old.pkl new.pkl

``dump`` draws ``--queries`` random pairs of distinct nodes (seeded) and, for CV, HEV, BEV100
at SOC 0.9 and 0.4 and PHEV20 at SOC 0.9 and 0.4, without tolls and with Portugal's motorway
rate, records ``vpcro.pareto_routes`` (every point's money, time and segments, every returned
route's money, time, kWh, gallons, tolls and feasibility, the size, the flags and the labels
settled), ``vpcro.value_of_time_route`` at 15 $/h and ``vpcro.cheapest_within`` 5 minutes, or
the error each raised. With ``--prepare`` the network's hierarchy is built first and every
metric customized on first use, so that the answers found on it are those compared. ``compare`` prints how many answers differ (and the first few), and exits 1 if any.
"""

from __future__ import annotations

import argparse
import pickle
import sys

import numpy as np

import vpcro

CASES = [("CV", 0.9), ("HEV", 0.9), ("BEV100", 0.9), ("BEV100", 0.4), ("PHEV20", 0.9),
         ("PHEV20", 0.4)]
TOLL_RATE = 0.166  # $/mi, as bench_pareto's


def _route(r: vpcro.Route) -> tuple:
    return (r.cost_usd, r.time_h, r.electricity_kwh, r.gasoline_gal, r.toll_usd, r.feasible,
            r.objective, r.segments.tobytes())


def _answer(fn) -> tuple:
    try:
        return ("ok", fn())
    except vpcro.VpcroError as exc:
        return ("error", type(exc).__name__, str(exc))


def dump(args: argparse.Namespace) -> int:
    net = vpcro.load_network(args.network) if args.network else vpcro.load_network()
    if args.prepare:
        from vpcro.core import point

        vpcro.prepare(net)
        point.engine(net).customize_after = 0.0
    rng = np.random.default_rng(args.seed)
    pairs = []
    while len(pairs) < args.queries:
        o, d = (int(k) for k in rng.integers(0, net.n_nodes, 2))
        if o != d:
            pairs.append((net.node_ids[o], net.node_ids[d]))
    out = {}
    for prices in (vpcro.Prices(), vpcro.Prices(toll_rate_usd_per_mi=TOLL_RATE)):
        toll = prices.toll_rate_usd_per_mi
        for name, soc in CASES:
            for o, d in pairs:
                def pareto() -> tuple:
                    s = vpcro.pareto_routes(net, o, d, name, soc=soc, prices=prices)
                    return (s.size, s.truncated, s.feasible, s.labels,
                            tuple(map(_route, s.routes)),
                            tuple((c, t, segs.tobytes()) for c, t, segs in s.points))
                out[("pareto", toll, name, soc, o, d)] = _answer(pareto)
                out[("vot", toll, name, soc, o, d)] = _answer(lambda: _route(
                    vpcro.value_of_time_route(net, o, d, name, soc=soc, prices=prices,
                                              value_of_time=15.0)))
                out[("within", toll, name, soc, o, d)] = _answer(lambda: _route(
                    vpcro.cheapest_within(net, o, d, name, soc=soc, prices=prices,
                                          extra_minutes=5.0)))
    with open(args.file, "wb") as fh:
        pickle.dump({"network": net.label, "answers": out}, fh)
    print(f"{len(out)} answers of {len(pairs)} trips on {net.label} written to {args.file}")
    return 0


def compare(args: argparse.Namespace) -> int:
    with open(args.old, "rb") as fh:
        old = pickle.load(fh)
    with open(args.new, "rb") as fh:
        new = pickle.load(fh)
    a, b = old["answers"], new["answers"]
    if a.keys() != b.keys():
        print("the files hold different questions")
        return 1
    differ = [k for k in a if a[k] != b[k]]
    print(f"{old['network']}: {len(a)} answers, {len(differ)} differ")
    for k in differ[:5]:
        print(" ", k, "\n    old:", a[k], "\n    new:", b[k])
    return 1 if differ else 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    d = sub.add_parser("dump")
    d.add_argument("file")
    d.add_argument("--network", default=None)
    d.add_argument("--queries", type=int, default=300)
    d.add_argument("--seed", type=int, default=7)
    d.add_argument("--prepare", action="store_true",
                   help="build the hierarchy and customize every metric on first use")
    c = sub.add_parser("compare")
    c.add_argument("old")
    c.add_argument("new")
    args = ap.parse_args(argv)
    return dump(args) if args.command == "dump" else compare(args)


if __name__ == "__main__":
    sys.exit(main())
