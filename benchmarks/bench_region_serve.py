#!/usr/bin/env python
"""Benchmark ``vpcro serve --workers N`` on a network folder (a region), memory first.

Run from the repository root::

    python benchmarks/bench_region_serve.py FOLDER [WORKERS] [REQUESTS] [-- SERVE OPTIONS...]
    nice -n 5 python benchmarks/bench_region_serve.py build/region/region-10x10.vpcro 2 200

It starts the server (``bench_service.Server``), then, once it is ready: 48 warm-up requests
(each library vehicle 8 times, so that every metric of the library is used), ``REQUESTS``
requests of ``bench_service.py``'s mix on 4 connections, and 200 CV route requests one at a
time over HTTP (p50, p90). It prints the memory of the server and its workers at ready and
after all that, from ``/proc/PID/smaps_rollup`` and ``smaps``: in all (PSS, the target's
figure: each resident page counted once, split among the processes mapping it; RSS; private,
USS), per process, and per kind of mapping (anonymous, the metric files, the network folder,
other files); the metric files' bytes on disk and in the page cache (``fincore``); and the
machine's ``MemAvailable`` delta (other work included). Target (the 10 x 10 region): PSS in
all <= 12 GB after the mix. Linux only. A missed target exits 2.
"""
import http.client, json, os, subprocess, sys, tempfile, time
from pathlib import Path
import numpy as np
sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_service
import vpcro

args = sys.argv[1:]
extra = tuple(args[args.index("--") + 1:]) if "--" in args else ()
args = args[:args.index("--")] if "--" in args else args
if not args:
    raise SystemExit(__doc__)
folder = args[0]
workers = int(args[1]) if len(args) > 1 else 2
n_mix = int(args[2]) if len(args) > 2 else 200
TARGET_PSS = 12e9

def smaps(pid):
    d = {}
    try:
        for l in open(f"/proc/{pid}/smaps_rollup"):
            p = l.split()
            if len(p) >= 2 and p[0].endswith(":") and p[1].isdigit():
                d[p[0][:-1]] = int(p[1]) * 1024
    except OSError:
        pass
    return d

def tree(root):
    out, todo = [], [root]
    while todo:
        p = todo.pop(); out.append(p)
        try:
            kids = open(f"/proc/{p}/task/{p}/children").read().split()
        except OSError:
            kids = []
        todo += [int(k) for k in kids]
    return out

def meminfo():
    d = {}
    for l in open("/proc/meminfo"):
        k, v = l.split(":"); d[k] = int(v.split()[0]) * 1024
    return d

def breakdown(pid):
    cats = {}
    cat = None
    try:
        fh = open(f"/proc/{pid}/smaps")
    except OSError:
        return cats
    for line in fh:
        f = line.split()
        if "-" in f[0] and not f[0].endswith(":"):
            path = f[5] if len(f) > 5 else ""
            cat = ("metric files" if path.endswith(".metric") else
                   "network folder" if ".vpcro/" in path else
                   "anonymous" if not path.startswith("/") else "other files")
            cats.setdefault(cat, [0, 0])
        elif f[0] == "Pss:":
            cats[cat][0] += int(f[1]) * 1024
        elif f[0] in ("Private_Clean:", "Private_Dirty:"):
            cats[cat][1] += int(f[1]) * 1024
    return cats

def report(label, root):
    pids = tree(root)
    rows = {p: smaps(p) for p in pids}
    tot = {k: sum(r.get(k, 0) for r in rows.values()) for k in ("Rss", "Pss", "Private_Clean", "Private_Dirty", "Shared_Clean", "Shared_Dirty", "Anonymous")}
    print(f"[{label}] processes {len(pids)}: PSS {tot['Pss']/1e9:.2f} GB, RSS {tot['Rss']/1e9:.2f} GB, "
          f"private (USS) {(tot['Private_Clean']+tot['Private_Dirty'])/1e9:.2f} GB, anon {tot['Anonymous']/1e9:.2f} GB", flush=True)
    for p, r in rows.items():
        role = "server" if p == root else "worker"
        print(f"    {role} {p}: Rss {r.get('Rss',0)/1e9:.2f} Pss {r.get('Pss',0)/1e9:.2f} "
              f"private {(r.get('Private_Clean',0)+r.get('Private_Dirty',0))/1e9:.2f} "
              f"(anon {r.get('Anonymous',0)/1e9:.2f}) shared {(r.get('Shared_Clean',0)+r.get('Shared_Dirty',0))/1e9:.2f} GB", flush=True)
        print("      " + "; ".join(f"{k}: Pss {v[0]/1e9:.2f} private {v[1]/1e9:.2f}" for k, v in sorted(breakdown(p).items())), flush=True)
    return tot, rows

net = vpcro.load_network(folder)
lib = vpcro.load_vehicles()
bodies = bench_service.make_bodies(net, lib, n_mix, 1)[0]
rng = np.random.default_rng(5)
ids = net.node_ids
cv = [json.dumps({"origin": bench_service._plain(ids[o]), "destination": bench_service._plain(ids[d]), "vehicle": "CV"})
      for o, d in rng.integers(0, net.n_nodes, (200, 2)).tolist() if o != d]
warm = [json.dumps({"origin": bench_service._plain(ids[o]), "destination": bench_service._plain(ids[d]), "vehicle": v})
        for v in ("CV", "HEV", "PHEV20", "PHEV40", "PHEV60", "BEV100") for o, d in rng.integers(0, net.n_nodes, (8, 2)).tolist()]
del net
base = meminfo()
print(f"before start: MemAvailable {base['MemAvailable']/1e9:.2f} GB, Cached {base['Cached']/1e9:.2f} GB", flush=True)
met = False
with tempfile.TemporaryDirectory(prefix="serve-region-") as logs:
    server = bench_service.Server(workers, Path(logs), network=folder, extra_args=extra)
    try:
        ready = server.start(timeout_s=3000)
        print(f"ready in {ready:.0f} s", flush=True)
        report("ready", server.proc.pid)
        metric_dirs = [p for p in Path(tempfile.gettempdir()).glob(f"vpcro-metrics-{server.proc.pid}-*")]
        t = time.perf_counter()
        ok = bench_service.precheck(server.url, warm, 4)[0]
        print(f"warm-up: {len(ok)} of {len(warm)} answered (each library vehicle, 8 pairs, on 4 connections) in {time.perf_counter()-t:.0f} s", flush=True)
        t = time.perf_counter()
        ok = bench_service.precheck(server.url, bodies, 4)[0]
        print(f"mix: {len(ok)} of {len(bodies)} answered on 4 connections in {time.perf_counter()-t:.0f} s", flush=True)
        host, port = server.url.removeprefix("http://").split(":")
        conn = http.client.HTTPConnection(host, int(port), timeout=60)
        times = []
        for b in cv:
            t = time.perf_counter()
            conn.request("POST", "/v1/route", b, {"Content-Type": "application/json"})
            r = conn.getresponse(); r.read()
            times.append(time.perf_counter() - t)
            assert r.status == 200, r.status
        print(f"CV route over HTTP (cost, distance, time routes), one connection, {len(times)} random pairs: "
              f"p50 {1e3*np.percentile(times,50):.1f} ms, p90 {1e3*np.percentile(times,90):.1f} ms", flush=True)
        tot, rows = report("after warm-up, mix and CV", server.proc.pid)
        now = meminfo()
        for d in metric_dirs:
            files = sorted(d.glob("*.metric"))
            size = sum(f.stat().st_size for f in files)
            fc = subprocess.run(["fincore", "-b", "-n", "-o", "RES", *map(str, files)], capture_output=True, text=True).stdout.split()
            res = sum(int(x) for x in fc) if fc else 0
            print(f"metric files: {len(files)} in {d}, {size/1e9:.2f} GB on disk, {res/1e9:.2f} GB in the page cache", flush=True)
        print(f"MemAvailable fell by {(base['MemAvailable']-now['MemAvailable'])/1e9:.2f} GB, Cached rose by {(now['Cached']-base['Cached'])/1e9:.2f} GB (machine-wide: other work included)", flush=True)
        print(json.dumps({"ready_s": ready, "pss": tot["Pss"], "rss": tot["Rss"], "p50_ms": 1e3*float(np.percentile(times,50))}))
        met = tot["Pss"] <= TARGET_PSS
        print(f"vpcro serve --workers {workers}: memory in all after the mix, PSS {tot['Pss']/1e9:.2f} GB, target <= {TARGET_PSS/1e9:.0f} GB (judged on the 10 x 10 region): {'met' if met else 'MISSED'}")
    finally:
        server.stop()
sys.exit(0 if met else 2)
