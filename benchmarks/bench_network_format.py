#!/usr/bin/env python
"""Benchmark loading a network from GeoJSON against the binary format (a mapped ``.vpcro``
folder), and a route answered on each.

Run from the repository root, after ``python scripts/build_porto_all.py``::

    python benchmarks/bench_network_format.py [--network porto] [--network build/porto-all.geojson]
                                              [--no-fail]

For each network (the shipped Porto main roads, and Porto all roads when it is built) the
binary folder is written beside the GeoJSON (``build/NAME.vpcro``, with ``vpcro network
convert``'s function, timed) when it is missing; then, each in a fresh process (so neither
load profits from the other's):

* **load**: the wall time of ``vpcro.load_network(path)``, the median of ``--binary-loads``
  (7) fresh processes for the folder, ``--geojson-loads`` (1) for the GeoJSON, and the fastest;
* **memory** of the loaded network: the process's private memory added by the load (``RssAnon``
  from ``/proc/self/status``: what every extra process pays again; the mapped arrays' pages are
  file pages, one copy in the page cache for every process), and its resident memory added
  (``VmRSS``: private pages and the mapped pages the load read);
* **a route**: ``vpcro.route`` between two fixed nodes for a CV, with both networks loaded in
  one process and their routes timed in turn (the same machine load for both): the first
  answer (which builds what the network makes on first use) and the median of ``--routes``
  (15) more; the binary's over the GeoJSON's.

Then, on Porto all roads' folder, **the service's workers** (``--serve-workers`` 2): ``vpcro
serve build/porto-all.vpcro --workers 2`` is started (as ``bench_service.py`` starts it), sent
``--warmup-requests`` (400) distinct ``POST /v1/route`` bodies of ``bench_service.py``'s mix on
8 connections (which the kernel spreads over the workers), and each process's private memory is
read from ``/proc/PID/smaps_rollup`` (``Private_Clean + Private_Dirty``: what that process alone
holds; pages it shares with the others, the mapped files' and the forked app's, are not
counted), idle and after the warm-up. Twice: with the mix's library vehicles only (what every
worker answers from the shared network, hierarchy and metrics), and with the whole mix (users'
own vehicles and prices too, whose trees and metrics each worker makes and caches for itself,
up to ``--cache-mb``). The server's own process holds the one full copy of the app (its
resident memory, ``Rss``); the ratio of a worker's private memory to it says how much of the
app a worker holds again (a worker that loaded its own held about as much as the app).

Targets (Porto all roads, the issue "a network format built for millions of nodes"): load
<= 0.2 s, private memory of the loaded network <= 60 MB, a route answered as fast as from
GeoJSON (median ratio <= 1.1); each extra ``vpcro serve`` worker <= 30 MB of private memory
after the library vehicles' warm-up (the issue "a loaded network is arrays shared by every
worker"). The shipped network has no target. A missed target exits 2 (0 with ``--no-fail``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_common import LOAD_SCRIPT, fresh, machine_state, print_targets, verdict  # noqa: E402

ROOT = HERE.parent
PORTO_ALL = ROOT / "build" / "porto-all.geojson"

# Both networks in one process, their routes timed in turn (the same machine load for both).
_ROUTES = r"""
import json, statistics, sys, time
import vpcro
vehicle = vpcro.load_vehicles()["CV"]
nets = [vpcro.load_network(p) for p in sys.argv[1:3]]
o, d = nets[0].node_ids[0], nets[0].node_ids[nets[0].n_nodes // 2]
first, times, costs = [], [[], []], []
for net in nets:
    start = time.perf_counter()
    route = vpcro.route(net, o, d, vehicle)
    first.append(time.perf_counter() - start)
    costs.append([route.cost_usd, len(route.segments)])
for _ in range(int(sys.argv[3])):
    for k, net in enumerate(nets):
        start = time.perf_counter()
        vpcro.route(net, o, d, vehicle)
        times[k].append(time.perf_counter() - start)
print(json.dumps({"first_s": first, "route_s": [statistics.median(t) for t in times],
                  "costs": costs}))
"""


def loads(path: Path, times: int) -> dict:
    """The median load of ``times`` fresh processes (the machine may be shared), its memory."""
    runs = sorted((fresh(LOAD_SCRIPT, path) for _ in range(times)), key=lambda r: r["load_s"])
    median = runs[len(runs) // 2]
    return {**median, "min_s": runs[0]["load_s"], "runs": times}


def binary_beside(network: str) -> tuple[Path, Path, float | None]:
    """The GeoJSON file, its binary folder (written when missing) and the conversion's time."""
    from vpcro.formats.geojson import resolve_network_path
    from vpcro.formats.network_files import load_network_document, write_network

    src = resolve_network_path(network)
    folder = ROOT / "build" / (src.stem + ".vpcro")
    if folder.exists():
        return src, folder, None
    folder.parent.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    doc, net = load_network_document(src)
    write_network(doc, folder, net=net)
    return src, folder, time.perf_counter() - start


def private_bytes(pid: int, fields: tuple[str, ...] = ("Private_Clean:", "Private_Dirty:")
                  ) -> int:
    """A process's private memory: ``Private_Clean + Private_Dirty`` of its smaps_rollup (or
    the sum of other ``fields``)."""
    with open(f"/proc/{pid}/smaps_rollup") as fh:
        return sum(int(line.split()[1]) * 1024 for line in fh if line.startswith(fields))


def serve_memory(folder: Path, workers: int, requests: int, library_only: bool
                 ) -> tuple[int, list[int], list[int], int]:
    """Start ``vpcro serve FOLDER --workers N``, warm it with ``requests`` bodies of the
    service benchmark's mix: the server process's resident bytes (the whole app), each
    worker's private bytes idle and after the warm-up, and the requests answered."""
    import tempfile

    import bench_service

    import vpcro

    net = vpcro.load_network(folder)
    bodies, _ = bench_service.make_bodies(net, vpcro.load_vehicles(), 2 * requests, 1)
    if library_only:
        bodies = [b for b in bodies if '"base"' not in b and '"prices"' not in b]
    bodies = bodies[:requests]
    with tempfile.TemporaryDirectory(prefix="bench-serve-") as logs:
        server = bench_service.Server(workers, Path(logs), network=str(folder))
        try:
            server.start(timeout_s=300)
            kids = [p for p in bench_service.cpu_seconds(server.proc.pid)
                    if p != server.proc.pid and _is_worker(p)]
            idle = [private_bytes(p) for p in kids]
            ok = bench_service.precheck(server.url, bodies, 8)[0]
            warm = [private_bytes(p) for p in kids]
            return private_bytes(server.proc.pid, ("Rss:",)), idle, warm, len(ok)
        finally:
            server.stop()


def _is_worker(pid: int) -> bool:
    """Whether a child of the server is one of its workers (not multiprocessing's helper)."""
    with open(f"/proc/{pid}/cmdline", "rb") as fh:
        return b"resource_tracker" not in fh.read()


def mb(x: float) -> str:
    """Bytes in MB, for the tables."""
    return f"{x / 1e6:.1f} MB"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--network", action="append", default=None,
                        help="A GeoJSON network (or shipped name); repeatable.")
    parser.add_argument("--binary-loads", type=int, default=7,
                        help="Fresh processes loading the binary folder (the median is kept).")
    parser.add_argument("--geojson-loads", type=int, default=1,
                        help="Fresh processes loading the GeoJSON file.")
    parser.add_argument("--routes", type=int, default=15, help="Timed routes on each.")
    parser.add_argument("--serve-workers", type=int, default=2,
                        help="Workers of the service whose memory is read (0: not measured).")
    parser.add_argument("--warmup-requests", type=int, default=400,
                        help="Route requests sent to the service before its memory is read.")
    parser.add_argument("--no-fail", action="store_true")
    args = parser.parse_args(argv)
    networks = args.network or ["porto", *([str(PORTO_ALL)] if PORTO_ALL.exists() else [])]
    print("\n".join(machine_state()))
    if not PORTO_ALL.exists() and args.network is None:
        print(f"({PORTO_ALL} is not built: python scripts/build_porto_all.py; no target checked)")
    rows = []
    for network in networks:
        src, folder, convert_s = binary_beside(network)
        geo, bin_ = loads(src, args.geojson_loads), loads(folder, args.binary_loads)
        routes = fresh(_ROUTES, src, folder, args.routes)
        size = sum(p.stat().st_size for p in folder.iterdir())
        print(f"\n## {src.name} ({src.stat().st_size / 1e6:.1f} MB GeoJSON) vs {folder.name} "
              f"({size / 1e6:.1f} MB of arrays)"
              + (f"; converted in {convert_s:.1f} s" if convert_s is not None else ""))
        print("| | load (median) | fastest | private memory | resident | first route | "
              f"route (median of {args.routes}) |\n|---|---|---|---|---|---|---|")
        for k, (label, r) in enumerate((("GeoJSON", geo), ("binary", bin_))):
            print(f"| {label} | {r['load_s']:.3f} s of {r['runs']} | {r['min_s']:.3f} s | "
                  f"{mb(r['anon'])} | {mb(r['rss'])} | {1000 * routes['first_s'][k]:.1f} ms | "
                  f"{1000 * routes['route_s'][k]:.2f} ms |")
        ratio = routes["route_s"][1] / routes["route_s"][0]
        print(f"load {geo['load_s'] / bin_['load_s']:.0f}x faster; route time binary / GeoJSON "
              f"= {ratio:.2f} (same process, in turn)")
        same = routes["costs"][0] == routes["costs"][1]
        rows.append((f"{src.stem}: the same route from either", "same" if same else "differs",
                     "same", same))
        if Path(src).resolve() == PORTO_ALL.resolve():
            rows += [
                ("Porto all roads: load", f"{bin_['load_s']:.3f} s", "<= 0.2 s",
                 bin_["load_s"] <= 0.2),
                ("Porto all roads: private memory of the loaded network", mb(bin_["anon"]),
                 "<= 60 MB", bin_["anon"] <= 60e6),
                ("Porto all roads: route time, binary / GeoJSON", f"{ratio:.2f}", "<= 1.1",
                 ratio <= 1.1),
            ]
            if args.serve_workers > 1:
                rows += serve_rows(folder, args.serve_workers, args.warmup_requests)
    return verdict(print_targets(rows), no_fail=args.no_fail)


def serve_rows(folder: Path, workers: int, requests: int) -> list[tuple[str, str, str, bool]]:
    """The service's workers' private memory (see the module docstring): printed, and the
    target's row."""
    print(f"\n## vpcro serve {folder.name} --workers {workers}: private memory "
          f"(Private_Clean + Private_Dirty)\n| warm-up | the app (server process, resident) | "
          f"each worker, idle | each worker, after | worker / app |\n|---|---|---|---|---|")
    rows = []
    for library_only in (True, False):
        server, idle, warm, answered = serve_memory(folder, workers, requests, library_only)
        label = "library vehicles" if library_only else "the whole mix"
        print(f"| {answered} requests, {label} | {mb(server)} | "
              f"{', '.join(mb(x) for x in idle)} | {', '.join(mb(x) for x in warm)} | "
              f"{max(warm) / server:.2f} |")
        if library_only:
            rows.append((f"Porto all roads: private memory of each extra serve worker "
                         f"({answered} requests)", mb(max(warm)), "<= 30 MB",
                         max(warm) <= 30e6))
    print(f"machine: {machine_state()[1]}")
    return rows


if __name__ == "__main__":
    sys.exit(main())
