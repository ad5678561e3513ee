#!/usr/bin/env python
"""Benchmark vpcro at region scale on a SYNTHETIC region: a grid of shifted copies of the Porto
extract (``scripts/build_region.py``; no real place has these roads).

Run from the repository root::

    python benchmarks/bench_region.py [--rows 2 --cols 2] [--cache build/region] [--queries 200]
                                      [--no-fail]
    nice -n 10 python benchmarks/bench_region.py --rows 10 --cols 10     # the full target

It builds ``region-RxC.osm.pbf`` into the cache folder (once; reused when there), then, each
in a fresh process:

* **import**: ``vpcro network import-osm REGION --roads all -o region-RxC.vpcro`` (the
  streaming import of ``formats.osm_stream``): wall time and the child's peak resident memory
  (``os.wait4``'s rusage);
* **load**: ``vpcro.load_network`` of the folder, wall time; the **loaded size**: the bytes of
  the arrays a route is searched on (segments, traffic, CSR, nodes: mapped, read as searches
  need them) and the process's private memory added by the load (``RssAnon``); the folder's
  whole size beside it (the document's columns, coordinates and OSM ids among them, are read
  only for the routes shown);
* **point queries**, in one process: ordering the nodes and contracting them
  (``core.cch.Hierarchy.build``), one customization (a metric of segment lengths), and
  ``vpcro.route(net, o, d, "CV")`` over ``--queries`` random pairs once the CV metric is
  prepared: p50 and p99, and how many were certified on the hierarchy (none searched exactly
  instead); the process's peak memory. The order is saved beside the folder (``NAME.cch.npz``,
  ``formats.cch_index``) when it is not there, for the next steps;
* **the service** (``--serve-workers``, 2): ``vpcro serve FOLDER --workers 2``, its seconds to
  ready, ``--serve-requests`` route requests of the service benchmark's mix, then the memory
  of all its processes together (PSS, the target's figure, and RSS); stopped, and reported
  so, if their RSS passes ``SERVE_STOP_BYTES`` (14 GB) before;
* **a batch** (``--batch``, 200 CV queries): ``vpcro batch FOLDER Q.csv --workers 1``, wall
  and CPU time, peak RSS.

Targets (region of 10 x 10 copies, about 5 million nodes): import <= 10 min and <= 6 GB peak
memory; loaded network <= 2.5 GB; load <= 2 s; CV point query p50 <= 2 ms, every query
certified on the hierarchy (none searched exactly instead: ``PointEngine.counts``);
``vpcro serve --workers 2`` within 12 GB in all; the batch (one process) within half of that,
6 GB (the network's mapped pages, the hierarchy and its three metrics: about 5.5 GB on 10 x 10,
measured). Ordering and customization have no target (reported). A smaller grid is judged by the full region's figures EXTRAPOLATED from it
and from one copy imported in the same run (linear in copies beyond the first; the load is
judged as measured): it is how a quick run says whether the full one can meet them. The wall
time is judged only on the full region; on a shared machine its CPU time is the figure to
read. A missed target exits 2 (0 with ``--no-fail``).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_common import (  # noqa: E402
    LOAD_SCRIPT,
    fresh,
    machine_state,
    print_targets,
    process_rss,
    verdict,
)

ROOT = HERE.parent
FULL_COPIES = 100
TARGETS = {"import_s": 600.0, "import_rss": 6e9, "loaded_bytes": 2.5e9, "load_s": 2.0,
           "query_p50_ms": 2.0, "serve_bytes": 12e9, "batch_rss": 6e9}
#: The service's processes' RSS at which the serve step stops them (above the target: what a
#: 24 GB machine shared with other work can spare).
SERVE_STOP_BYTES = 14e9

_QUERIES = r"""
import json, resource, sys, time
import numpy as np
import vpcro
from vpcro.core import cch, point
from vpcro.core.vehicles import resolve_vehicle
net = vpcro.load_network(sys.argv[1])
from vpcro.formats.cch_index import index_path, load_index, save_index
saved = load_index(net) if sys.argv[3] == "saved" and index_path(net).exists() else None
start, cpu = time.perf_counter(), time.process_time()
hierarchy = cch.Hierarchy.build(net, saved)
order_s, order_cpu = time.perf_counter() - start, time.process_time() - cpu
if not index_path(net).exists():  # for the service and batch steps, and later runs
    save_index(net, hierarchy.order)
start, cpu = time.perf_counter(), time.process_time()
hierarchy.metric(np.asarray(net.length_mi))
custom_s, custom_cpu = time.perf_counter() - start, time.process_time() - cpu
engine = point.engine(net)
engine.hierarchy = hierarchy  # the one just built, not contracted again
engine.prepare(hierarchy.order, [resolve_vehicle("CV")])
rng = np.random.default_rng(7)
pairs = rng.integers(0, net.n_nodes, size=(int(sys.argv[2]) + 1, 2))
ids = net.node_ids
vpcro.route(net, ids[int(pairs[0, 0])], ids[int(pairs[0, 1])], "CV")  # first use
before = dict(engine.counts)
times = []
for o, d in pairs[1:].tolist():
    t = time.perf_counter()
    vpcro.route(net, ids[o], ids[d], "CV")
    times.append(time.perf_counter() - t)
counts = {k: engine.counts[k] - before[k] for k in before}
print(json.dumps({"order_s": order_s, "custom_s": custom_s, "order_cpu": order_cpu,
                  "custom_cpu": custom_cpu,
                  "p50_ms": 1e3 * float(np.percentile(times, 50)),
                  "p99_ms": 1e3 * float(np.percentile(times, 99)),
                  "certified": counts["hierarchy"] - counts["exact"], "exact": counts["exact"],
                  "trees": counts["tree"], "arcs": hierarchy.n_arcs, "saved": saved is not None,
                  "peak_rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024}))
"""


def _run_measured(argv: list[str]) -> tuple[float, int, float]:
    """Run a command; its wall time, peak resident bytes and CPU seconds (user and system:
    what the wall time would be on an idle core), this child's alone."""
    start = time.perf_counter()
    proc = subprocess.Popen(argv)
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        raise SystemExit(f"{' '.join(argv)}: exit {proc.returncode}")
    return time.perf_counter() - start, usage.ru_maxrss * 1024, usage.ru_utime + usage.ru_stime


#: The arrays a route is searched on (the rest, the document's columns, are read only for the
#: routes shown: their coordinates, names and OSM ids).
_ROUTING = ("segment.", "period", "csr.", "indptr", "node.")


def _folder_bytes(path: Path) -> tuple[int, int]:
    """The folder's bytes: all of them, and the routing arrays'."""
    files = [p for p in path.iterdir() if p.is_file()]
    return (sum(p.stat().st_size for p in files),
            sum(p.stat().st_size for p in files if p.name.startswith(_ROUTING)))


def _one_copy(cache: Path, python: list[str]) -> tuple[float, int, float]:
    """The import of one copy (the extract itself, built as a 1 x 1 region): wall time, peak
    RSS and CPU time."""
    pbf, folder = cache / "region-1x1.osm.pbf", cache / "region-1x1.vpcro"
    if not pbf.exists():
        _run_measured([*python, str(ROOT / "scripts" / "build_region.py"), "--rows", "1",
                       "--cols", "1", "--out", str(pbf)])
    return _run_measured([*python, "-m", "vpcro", "network", "import-osm", str(pbf),
                          "--roads", "all", "-o", str(folder)])


def _smaps(pid: int, field: str) -> int:
    """One field of a process's ``/proc/PID/smaps_rollup``, in bytes (0 once it is gone)."""
    try:
        with open(f"/proc/{pid}/smaps_rollup") as fh:
            return sum(int(line.split()[1]) * 1024 for line in fh if line.startswith(field))
    except (FileNotFoundError, ProcessLookupError):
        return 0


def _serve(folder: Path, workers: int, requests: int) -> dict:
    """``vpcro serve FOLDER --workers N`` (as ``bench_service.py`` starts it), once ready sent
    ``requests`` bodies of the service benchmark's mix on 4 connections: seconds to ready, the
    requests answered, and the memory of the server and its workers together, resident (RSS,
    shared pages counted in each process) and proportional (PSS: each shared page split among
    the processes mapping it, so the sum is what they take in all). Their RSS is sampled each
    second from the start: past ``SERVE_STOP_BYTES`` the server is stopped (a shared machine
    is not run out of memory) and the peak so far reported, with ``stopped``."""
    import tempfile
    import threading

    import bench_service

    import vpcro

    net = vpcro.load_network(folder)
    bodies = bench_service.make_bodies(net, vpcro.load_vehicles(), requests, 1)[0]
    peak, stopped, done = [0], [False], threading.Event()
    with tempfile.TemporaryDirectory(prefix="bench-region-serve-") as logs:
        server = bench_service.Server(workers, Path(logs), network=str(folder))

        def watch() -> None:
            while not done.wait(1.0):
                if server.proc is None:
                    continue
                peak[0] = max(peak[0], sum(process_rss(server.proc.pid).values()))
                if peak[0] > SERVE_STOP_BYTES:
                    stopped[0] = True
                    server.stop()
                    return

        watcher = threading.Thread(target=watch, daemon=True)
        watcher.start()
        try:
            try:
                ready_s = server.start(timeout_s=3600)
            except SystemExit:
                if stopped[0]:
                    return {"stopped": True, "peak_rss": peak[0]}
                raise
            start = time.perf_counter()
            ok = bench_service.precheck(server.url, bodies, 4)[0]
            answer_s = time.perf_counter() - start
            pids = process_rss(server.proc.pid)
            own = [_smaps(p, "Private_Clean:") + _smaps(p, "Private_Dirty:")
                   for p in pids if p != server.proc.pid]
            return {"stopped": False, "ready_s": ready_s, "answered": len(ok),
                    "sent": len(bodies), "answer_s": answer_s, "rss": sum(pids.values()),
                    "pss": sum(_smaps(p, "Pss:") for p in pids), "processes": len(pids),
                    "peak_rss": peak[0], "worker_private": own}
        finally:
            done.set()
            server.stop()


def _batch(folder: Path, cache: Path, queries: int, python: list[str]) -> tuple[float, int, float]:
    """``vpcro batch FOLDER Q.csv --workers 1`` of ``queries`` random CV pairs (objective all,
    the default): wall time, peak RSS and CPU time."""
    import vpcro

    net = vpcro.load_network(folder)
    rng = np.random.default_rng(11)
    ids = net.node_ids
    csv = cache / f"{folder.stem}-batch.csv"
    rows = ["origin,destination,vehicle"] + [
        f"{ids[o]},{ids[d]},CV" for o, d in rng.integers(0, net.n_nodes, (queries, 2)).tolist()]
    csv.write_text("\n".join(rows) + "\n", encoding="utf-8")
    return _run_measured([*python, "-m", "vpcro", "batch", str(folder), str(csv), "--workers",
                          "1", "-o", str(cache / f"{folder.stem}-batch.jsonl")])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=2)
    parser.add_argument("--cols", type=int, default=2)
    parser.add_argument("--cache", type=Path, default=ROOT / "build" / "region")
    parser.add_argument("--queries", type=int, default=200)
    parser.add_argument("--skip-import", action="store_true",
                        help="reuse the imported folder when it is there")
    parser.add_argument("--serve-workers", type=int, default=2,
                        help="workers of the service whose memory is measured (0: not run)")
    parser.add_argument("--serve-requests", type=int, default=200)
    parser.add_argument("--batch", type=int, default=200,
                        help="CV queries of the vpcro batch step (0: not run)")
    parser.add_argument("--saved-order", action="store_true",
                        help="contract the order saved beside the folder by an earlier run "
                             "(the ordering then not timed)")
    parser.add_argument("--no-fail", action="store_true")
    args = parser.parse_args(argv)
    print("\n".join(machine_state()))
    copies = args.rows * args.cols
    scale = copies / FULL_COPIES
    args.cache.mkdir(parents=True, exist_ok=True)
    name = f"region-{args.rows}x{args.cols}"
    pbf, folder = args.cache / f"{name}.osm.pbf", args.cache / f"{name}.vpcro"
    env_python = [sys.executable]
    if not pbf.exists():
        build_s, _, build_cpu = _run_measured([*env_python, str(ROOT / "scripts" / "build_region.py"),
                                    "--rows", str(args.rows), "--cols", str(args.cols),
                                    "--out", str(pbf)])
        print(f"built {pbf} (SYNTHETIC: {copies} copies of Porto) in {build_s:.0f} s "
              f"({build_cpu:.0f} s of CPU)")
    print(f"region: {pbf.name}, {pbf.stat().st_size / 1e6:.0f} MB, {copies} copies")

    if args.skip_import and folder.exists():
        import_s = import_rss = import_cpu = float("nan")
        print("import: skipped (--skip-import), folder reused")
    else:
        import_s, import_rss, import_cpu = _run_measured([*env_python, "-m", "vpcro", "network",
                                              "import-osm", str(pbf), "--roads", "all",
                                              "-o", str(folder)])
    load = min((fresh(LOAD_SCRIPT, folder, timeout=None) for _ in range(3)), key=lambda r: r["load_s"])
    size, routing = _folder_bytes(folder)
    queries = fresh(_QUERIES, folder, args.queries, "saved" if args.saved_order else "order",
                    timeout=None)
    print(f"\nnetwork: {load['nodes']} nodes, {load['segments']} segments "
          f"({load['nodes'] / copies:.0f} nodes a copy)")
    print(f"import: {import_s:.1f} s ({import_cpu:.1f} s of CPU), peak RSS "
          f"{import_rss / 1e9:.2f} GB")
    print(f"load: {load['load_s']:.3f} s (fastest of 3 fresh processes), private memory added "
          f"{load['anon'] / 1e6:.0f} MB; folder {size / 1e9:.2f} GB, of which the routing "
          f"arrays {routing / 1e9:.2f} GB (the rest is read only for routes shown)")
    built = "contraction of the saved order" if queries["saved"] else "ordering and contraction"
    print(f"point queries: {built} {queries['order_s']:.1f} s "
          f"({queries['order_cpu']:.1f} s of CPU), one customization {queries['custom_s']:.2f} s "
          f"({queries['custom_cpu']:.2f} s of CPU), CV route p50 {queries['p50_ms']:.2f} ms "
          f"p99 {queries['p99_ms']:.2f} ms over {args.queries} random pairs; peak RSS "
          f"{queries['peak_rss'] / 1e9:.2f} GB; the hierarchy's arcs "
          f"{queries['arcs']:,} ({queries['arcs'] / load['nodes']:.2f} a node)")
    print(f"CV routes certified on the hierarchy: {queries['certified']} of {args.queries} "
          f"(searched exactly instead: {queries['exact']}; by a tree: {queries['trees']})")

    serve = _serve(folder, args.serve_workers, args.serve_requests) \
        if args.serve_workers > 0 else None
    if serve and serve["stopped"]:
        print(f"vpcro serve --workers {args.serve_workers}: STOPPED before it was ready, its "
              f"processes' RSS past {SERVE_STOP_BYTES / 1e9:.0f} GB (peak sampled "
              f"{serve['peak_rss'] / 1e9:.2f} GB)")
    elif serve:
        print(f"vpcro serve --workers {args.serve_workers}: ready in {serve['ready_s']:.0f} s "
              f"(the saved order, contraction and the library's metrics), "
              f"{serve['answered']} of {serve['sent']} route requests answered in "
              f"{serve['answer_s']:.1f} s on 4 connections; {serve['processes']} processes "
              f"together: RSS {serve['rss'] / 1e9:.2f} GB, PSS {serve['pss'] / 1e9:.2f} GB; "
              "each worker's private memory (USS: its own pages, and file pages no other "
              "process maps) "
              + ", ".join(f"{b / 1e9:.2f} GB" for b in serve["worker_private"]))
    batch = _batch(folder, args.cache, args.batch, env_python) if args.batch > 0 else None
    if batch:
        print(f"vpcro batch --workers 1, {args.batch} CV queries (objective all): "
              f"{batch[0]:.1f} s ({batch[2]:.1f} s of CPU), peak RSS {batch[1] / 1e9:.2f} GB")

    if copies == FULL_COPIES:
        cpu, rss, routing_full = import_cpu, import_rss, routing + load["anon"]
        note = ""
    else:
        # The full region's figures from this grid's and one copy's, measured in the same run:
        # linear in copies beyond the first (a process's own libraries are in the first).
        one_s, one_rss, one_cpu = _one_copy(args.cache, env_python)
        per = (copies - 1) or 1
        cpu = one_cpu + (import_cpu - one_cpu) / per * (FULL_COPIES - 1)
        rss = one_rss + (import_rss - one_rss) / per * (FULL_COPIES - 1)
        routing_full = routing / copies * FULL_COPIES + load["anon"]
        print(f"one copy (the same run): import {one_s:.1f} s ({one_cpu:.1f} s of CPU), peak "
              f"RSS {one_rss / 1e9:.2f} GB")
        note = f" (EXTRAPOLATED to {FULL_COPIES} copies from {copies} and 1)"
    rows = [
        ("import CPU time, user + system (the wall time on an idle core)" + note,
         f"{cpu:.0f} s", f"<= {TARGETS['import_s']:.0f} s", not cpu > TARGETS["import_s"]),
        ("import peak RSS" + note, f"{rss / 1e9:.2f} GB",
         f"<= {TARGETS['import_rss'] / 1e9:.0f} GB", not rss > TARGETS["import_rss"]),
        ("loaded network: routing arrays mapped + private memory" + note,
         f"{routing_full / 1e9:.2f} GB", f"<= {TARGETS['loaded_bytes'] / 1e9:.1f} GB",
         routing_full <= TARGETS["loaded_bytes"]),
        (f"load ({copies} copies, measured)", f"{load['load_s']:.3f} s",
         f"<= {TARGETS['load_s']:g} s", load["load_s"] <= TARGETS["load_s"]),
        (f"CV point query p50 ({copies} copies, measured)", f"{queries['p50_ms']:.2f} ms",
         f"<= {TARGETS['query_p50_ms']:g} ms", queries["p50_ms"] <= TARGETS["query_p50_ms"]),
        (f"CV routes certified on the hierarchy ({copies} copies, measured)",
         f"{queries['certified']} of {args.queries}", "all",
         queries["certified"] == args.queries),
    ]
    if serve and serve["stopped"]:
        rows.append((f"vpcro serve --workers {args.serve_workers}: memory in all "
                     f"({copies} copies; stopped before ready)",
                     f"> {SERVE_STOP_BYTES / 1e9:.0f} GB RSS",
                     f"<= {TARGETS['serve_bytes'] / 1e9:.0f} GB", False))
    elif serve:
        rows.append((f"vpcro serve --workers {args.serve_workers}: memory in all, PSS "
                     f"({copies} copies, measured; RSS {serve['rss'] / 1e9:.2f} GB)",
                     f"{serve['pss'] / 1e9:.2f} GB", f"<= {TARGETS['serve_bytes'] / 1e9:.0f} GB",
                     serve["pss"] <= TARGETS["serve_bytes"]))
    if batch:
        rows.append((f"vpcro batch --workers 1, peak RSS ({copies} copies, measured)",
                     f"{batch[1] / 1e9:.2f} GB", f"<= {TARGETS['batch_rss'] / 1e9:.0f} GB",
                     batch[1] <= TARGETS["batch_rss"]))
    if copies == FULL_COPIES:
        rows.insert(0, ("import wall time", f"{import_s:.0f} s",
                        f"<= {TARGETS['import_s']:.0f} s", not import_s > TARGETS["import_s"]))
    rows = [r for r in rows if not r[1].startswith("nan")]  # the import, when skipped
    return verdict(print_targets(rows), no_fail=args.no_fail)


if __name__ == "__main__":
    sys.exit(main())
