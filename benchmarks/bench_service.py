#!/usr/bin/env python
"""Load benchmark of vpcro's routing service: wrk against a local ``vpcro serve``.

Run from the repository root (needs the ``serve`` extra and wrk: ``apt-get install wrk``)::

    python benchmarks/bench_service.py                 # 2 workers, 16 connections, 60 s
    python benchmarks/bench_service.py --quick         # a 10 s smoke run
    python benchmarks/bench_service.py --workers 1 --connections 8 --duration 30 --seed 2
    python benchmarks/bench_service.py --network build/porto-all.geojson --metro

It starts ``python -m vpcro serve --host 127.0.0.1 --port FREE --workers W`` on the shipped
default network (Porto's main roads; ``$VPCRO_NETWORK`` is removed from the server's
environment) or on ``--network`` (a file or a shipped name, e.g. ``helsinki``), waits
for ``/healthz``, and always stops the server at the end (also on Ctrl-C and errors). Then:

* **The mix.** ``--bodies`` distinct ``POST /v1/route`` bodies, generated from ``--seed``:
  origin and destination drawn from the network's nodes (never the same node, also after
  snapping), each end half the time a node id and half the time ``[lon, lat]`` a few metres off a
  node, as a phone's GPS would send it; vehicles CV 35%, HEV 20%, PHEV20/40/60 10% each, BEV100
  15%; a state of charge in [0.2, 1.0] (0.2 + 0.8 Beta(3, 1.6), mean ~0.72, to 0.01); 3% with an
  inline vehicle (``{"base": "PHEV20", "name": "mine", "mi_per_kwh": {...}}``) and custom prices,
  2% more with custom prices only. Objectives are left at the default, so every request asks for
  all three strategies: **one request = three routes**.
* **A pre-check.** Every body is sent once; a body answered 4xx (no route) is dropped and
  counted, so that an error during the load is a real error (a battery electric trip beyond its
  charge is answered 200, its routes marked not feasible, and stays). Any other failure stops
  the script. The pre-check also fills the workers' tree caches.
* **A warm-up** of ``--warmup`` seconds of the mix, not measured: a server's first seconds,
  in which its workers customize the metrics of the users' own vehicles that recur (each once
  its trees have cost a customization; ``core.point``).
* **The baseline.** ``wrk`` with the same threads and connections against ``GET /healthz`` for
  ``--baseline-duration`` seconds: the server's floor (uvicorn, FastAPI routing, one tiny JSON).
* **The load.** ``wrk -t1 -c<C> -d<D>s --latency -s benchmarks/service_mix.lua`` cycling through
  the bodies. It reports requests/s and routes/s (3 x requests/s), latency percentiles, non-2xx
  responses and socket errors, the CPU seconds of the server's processes and of wrk (they share
  the machine's cores), and the route load as a share of the healthz rate.
* **The paced load** (``--paced R``): the same mix offered at R requests/s (see below).
* **Slow clients** (``--slow-clients N``, e.g. 1000). N more connections to the server that
  never finish their request (a third stop mid-headers, a third mid-body, a third send
  nothing), held open during a second, shorter load; then a check that the server closed every
  one of them within its ``--header-timeout``/``--body-timeout`` (``SLOW_TIMEOUT_S`` here). The
  load beside them must see no errors.

Targets (the issue's): >= 500 routes/s, p99 <= 50 ms, 0 errors. With ``--network FILE`` the
server serves that file instead (``scripts/build_porto_all.py`` builds Porto's 52,035-node
all-roads network and its saved index); ``--metro`` sets the metropolitan targets of the point
query issue instead: >= 1,000 requests/s (three routes each), p99 <= 20 ms, 0 errors. wrk is
closed-loop: each connection sends its next request when the last is answered, so the latency it
measures at saturation is set by ``--connections`` (Little's law: mean latency = connections /
throughput; 16 connections at 1,000 requests/s make 16 ms whatever the server does). So the
throughput is read at saturation, and the latency at the load of the goal: **the paced load**
(``--paced R``, 1,000 with ``--metro``) offers R requests/s on ``--paced-connections``, each
request sent on schedule (``service_mix.lua``'s ``$SERVICE_MIX_RATE``) on whichever connection
is free, as many independent users would; its p99 is the one the goal is read against,
provided at least 98% of R was answered.
Exit status 2 when a target is missed (0 with ``--no-fail``), 1 when the run cannot be made.
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import re
import resource
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import vpcro

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from bench_common import machine_state, verdict  # noqa: E402  (sibling benchmark modules)

LUA = HERE / "service_mix.lua"
HOST = "127.0.0.1"
STRATEGIES = 3  # default objectives: distance, time, cost

#: Targets, in the issue's units: routes per second, milliseconds, errors.
MIN_ROUTES_PER_S = 500.0
MAX_P99_MS = 50.0
MAX_ERRORS = 0
#: ``--metro``: the point-query issue's targets on a metropolitan network, in requests/s.
METRO_MIN_REQUESTS_PER_S = 1000.0
METRO_MAX_P99_MS = 20.0
#: The share of the paced rate that must be answered for its latency to count (wrk rounds each
#: pause down to whole milliseconds, so a little more than the rate is offered, never less).
PACED_SHARE = 0.98
#: The header and body timeouts the server is started with when slow clients are held.
SLOW_TIMEOUT_S = 3.0

VEHICLE_MIX = {"CV": 0.35, "HEV": 0.20, "PHEV20": 0.10, "PHEV40": 0.10, "PHEV60": 0.10,
               "BEV100": 0.15}
INLINE_SHARE = 0.03        # inline vehicle (base PHEV20) with custom prices
PRICES_ONLY_SHARE = 0.02   # a library vehicle with custom prices
POINT_SHARE = 0.5          # ends given as [lon, lat] rather than a node id
GPS_SD_M = 4.0             # GPS jitter per axis (normal), clipped at GPS_MAX_M
GPS_MAX_M = 12.0
M_PER_DEG = 111_320.0


# --------------------------------------------------------------------------------------------
# The request mix
# --------------------------------------------------------------------------------------------

def make_bodies(net: vpcro.Network, library, n: int, seed: int) -> tuple[list[str], Counter]:
    """``n`` distinct JSON bodies for ``POST /v1/route`` (deterministic for ``seed``), and what
    was skipped while drawing them."""
    rng = np.random.default_rng(seed)
    names = [v for v in VEHICLE_MIX if v in library]
    if len(names) != len(VEHICLE_MIX):
        raise SystemExit(f"the vehicle library lacks {sorted(set(VEHICLE_MIX) - set(names))}")
    weights = np.array([VEHICLE_MIX[v] for v in names])
    weights /= weights.sum()
    ids, lon, lat = net.node_ids, np.asarray(net.lon), np.asarray(net.lat)
    base = library["PHEV20"].to_dict()
    bodies: list[str] = []
    seen: set[str] = set()
    skipped: Counter = Counter()
    while len(bodies) < n:
        if skipped["duplicate"] > 10 * n:
            raise SystemExit(f"cannot draw {n} distinct bodies on a {net.n_nodes}-node network")
        o, d = (int(x) for x in rng.choice(net.n_nodes, size=2, replace=False))
        ends, snapped = [], []
        for idx in (o, d):
            if rng.random() < POINT_SHARE:
                dx, dy = np.clip(rng.normal(0.0, GPS_SD_M, 2), -GPS_MAX_M, GPS_MAX_M)
                p_lat = float(lat[idx]) + dy / M_PER_DEG
                p_lon = float(lon[idx]) + dx / (M_PER_DEG * np.cos(np.radians(lat[idx])))
                p_lon, p_lat = round(p_lon, 6), round(p_lat, 6)
                ends.append([p_lon, p_lat])
                snapped.append(net.nearest_node(p_lon, p_lat)[0])
            else:
                ends.append(_plain(ids[idx]))
                snapped.append(idx)
        if snapped[0] == snapped[1]:
            skipped["same node after snapping"] += 1
            continue
        soc = round(float(np.clip(0.2 + 0.8 * rng.beta(3.0, 1.6), 0.2, 1.0)), 2)
        body: dict = {"origin": ends[0], "destination": ends[1]}
        u = rng.random()
        if u < INLINE_SHARE:
            f = round(float(rng.uniform(0.8, 1.1)), 2)
            body["vehicle"] = {"base": "PHEV20", "name": "mine",
                               "mi_per_kwh": {k: round(v * f, 2)
                                              for k, v in base["mi_per_kwh"].items()}}
        else:
            body["vehicle"] = str(rng.choice(names, p=weights))
        body["soc"] = soc
        if u < INLINE_SHARE + PRICES_ONLY_SHARE:
            body["prices"] = {"electricity_usd_per_kwh": round(float(rng.uniform(0.08, 0.40)), 3),
                              "gasoline_usd_per_gal": round(float(rng.uniform(2.5, 5.5)), 2)}
        text = json.dumps(body, separators=(",", ":"))
        if text in seen:
            skipped["duplicate"] += 1
            continue
        seen.add(text)
        bodies.append(text)
    return bodies, skipped


def _plain(node_id):
    return node_id.item() if hasattr(node_id, "item") else node_id


def describe_mix(bodies: list[str]) -> list[str]:
    docs = [json.loads(b) for b in bodies]
    vehicles = Counter(d["vehicle"] if isinstance(d["vehicle"], str) else "inline (PHEV20 base)"
                       for d in docs)
    points = sum(isinstance(d[k], list) for d in docs for k in ("origin", "destination"))
    prices = sum("prices" in d for d in docs)
    socs = np.array([d["soc"] for d in docs])
    quartiles = np.quantile(socs, [0.25, 0.5, 0.75])
    sizes = np.array([len(b) for b in bodies])
    n = len(docs)
    return [
        "vehicles: " + ", ".join(f"{k} {100 * v / n:.1f}%" for k, v in
                                 sorted(vehicles.items(), key=lambda kv: -kv[1])),
        (f"ends given as [lon, lat]: {100 * points / (2 * n):.1f}% (else node ids); custom "
         f"prices: {100 * prices / n:.1f}%"),
        (f"soc: mean {socs.mean():.2f}, quartiles {' / '.join(f'{q:.2f}' for q in quartiles)}, "
         f"min {socs.min():.2f}, max {socs.max():.2f}"),
        f"body size: mean {sizes.mean():.0f} B (min {sizes.min()}, max {sizes.max()})",
    ]


# --------------------------------------------------------------------------------------------
# The server
# --------------------------------------------------------------------------------------------

def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


@dataclass
class Server:
    workers: int
    log_dir: Path
    port: int = field(default_factory=free_port)
    proc: subprocess.Popen | None = None
    extra_args: tuple[str, ...] = ()
    network: str | None = None

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self.port}"

    def start(self, timeout_s: float = 90.0) -> float:
        env = {k: v for k, v in os.environ.items()
               if k not in ("VPCRO_NETWORK", "VPCRO_API_KEY", "VPCRO_SERVE_CONFIG")}
        self.log = open(self.log_dir / "server.log", "w+b")  # noqa: SIM115 (the server's life)
        cmd = [sys.executable, "-m", "vpcro", "serve", *([self.network] if self.network else []),
               "--host", HOST, "--port", str(self.port), "--workers", str(self.workers),
               *self.extra_args]
        t0 = time.perf_counter()
        # Its own session: Ctrl-C reaches this script, which then stops the whole group.
        self.proc = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=self.log,
                                     stderr=subprocess.STDOUT, start_new_session=True)
        while time.perf_counter() - t0 < timeout_s:
            if self.proc.poll() is not None:
                raise SystemExit(f"the server exited with status {self.proc.returncode}:\n"
                                 + self.log_tail())
            try:
                with urllib.request.urlopen(self.url + "/healthz", timeout=2) as r:
                    if r.status == 200:
                        # With several workers, one answering is not all of them ready: wait
                        # until every worker process has its app (its CPU time stops rising).
                        self._settle()
                        return time.perf_counter() - t0
            except OSError:
                pass
            time.sleep(0.2)
        raise SystemExit(f"the server did not answer /healthz within {timeout_s:.0f} s:\n"
                         + self.log_tail())

    def _settle(self, quiet_s: float = 0.6, limit_s: float = 30.0) -> None:
        t0 = time.perf_counter()
        last = cpu_seconds(self.proc.pid)
        while time.perf_counter() - t0 < limit_s:
            time.sleep(quiet_s)
            now = cpu_seconds(self.proc.pid)
            if (len(now) >= self.workers + (self.workers > 1)
                    and sum(now.values()) - sum(last.values()) < 0.05):
                return
            last = now

    def log_tail(self, lines: int = 15) -> str:
        self.log.flush()
        self.log.seek(0)
        text = self.log.read().decode(errors="replace").splitlines()
        return "\n".join("  | " + t for t in text[-lines:])

    def stop(self) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        try:
            os.killpg(self.proc.pid, signal.SIGTERM)  # uvicorn's graceful shutdown, workers too
            self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=5)
        except ProcessLookupError:
            pass
        finally:
            # A worker that outlived its supervisor still belongs to the group.
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass


TICK = os.sysconf("SC_CLK_TCK")
NCPU = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def _stat(pid: int) -> tuple[int, float] | None:
    """(parent pid, user + system CPU seconds) of a live process, from /proc/<pid>/stat."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    rest = text[text.rindex(")") + 2:].split()
    return int(rest[1]), (int(rest[11]) + int(rest[12])) / TICK


def cpu_seconds(root: int) -> dict[int, float]:
    """CPU seconds used so far by ``root`` and every live descendant, by pid (empty without
    /proc)."""
    parent, cpu = {}, {}
    for entry in os.listdir("/proc") if os.path.isdir("/proc") else ():
        if entry.isdigit():
            st = _stat(int(entry))
            if st:
                parent[int(entry)], cpu[int(entry)] = st
    out, todo = {}, [root]
    while todo:
        pid = todo.pop()
        if pid in cpu:
            out[pid] = cpu[pid]
            todo.extend(p for p, pp in parent.items() if pp == pid)
    return out


def machine_cpu() -> float:
    """CPU seconds all CPUs have been busy so far (everything but idle and iowait), from
    /proc/stat; NaN without it."""
    try:
        fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except OSError:
        return float("nan")
    return (sum(fields[:8]) - fields[3] - fields[4]) / TICK


def busy_before(seconds: float = 3.0) -> float:
    """How busy the machine is without this benchmark: the share of all cores over ``seconds``."""
    c0, t0 = machine_cpu(), time.perf_counter()
    time.sleep(seconds)
    return (machine_cpu() - c0) / ((time.perf_counter() - t0) * NCPU)


def connections_by_pid(pids, port: int) -> dict[int, int]:
    """Established TCP connections to ``port`` held by each of ``pids`` (from /proc/net/tcp and
    the processes' file descriptors; empty when unreadable)."""
    inodes = set()
    try:
        for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
            f = line.split()
            if f[3] == "01" and int(f[1].rsplit(":", 1)[1], 16) == port:
                inodes.add(f[9])
    except (OSError, IndexError, ValueError):
        return {}
    out = {}
    for pid in pids:
        try:
            fds = os.listdir(f"/proc/{pid}/fd")
        except OSError:
            continue
        n = 0
        for fd in fds:
            try:
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if link.startswith("socket:[") and link[8:-1] in inodes:
                n += 1
        if n:
            out[pid] = n
    return out


# --------------------------------------------------------------------------------------------
# Slow clients
# --------------------------------------------------------------------------------------------

#: What each kind of slow client sends, and then never more.
SLOW_REQUESTS = {
    "headers": b"GET /healthz HTTP/1.1\r\nHost: bench\r\nX-Slow: ",  # unfinished headers
    "body": (b"POST /v1/route HTTP/1.1\r\nHost: bench\r\nContent-Type: application/json\r\n"
             b"Content-Length: 400\r\n\r\n{\"origin\": "),  # an unfinished body
    "silent": b"",  # nothing at all
}


def hold_slow_clients(port: int, n: int) -> list[tuple[str, socket.socket]]:
    """``n`` connections to the server on 127.0.0.1 that never finish their request, each with
    its kind (``SLOW_REQUESTS``, in turn). Raises this process's open-files limit as needed."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft != resource.RLIM_INFINITY and soft < n + 256:
        want = n + 256 if hard == resource.RLIM_INFINITY else min(hard, n + 256)
        resource.setrlimit(resource.RLIMIT_NOFILE, (want, hard))
    kinds = list(SLOW_REQUESTS)
    socks: list[tuple[str, socket.socket]] = []
    try:
        for k in range(n):
            kind = kinds[k % len(kinds)]
            s = socket.create_connection((HOST, port), timeout=5)
            socks.append((kind, s))
            if SLOW_REQUESTS[kind]:
                s.sendall(SLOW_REQUESTS[kind])
    except BaseException:
        for _, s in socks:
            s.close()
        raise
    return socks


def read_until_closed(socks: list[tuple[str, socket.socket]], within_s: float
                      ) -> list[bytes | None]:
    """For each socket, what the server sent before it closed the connection (``b""``: closed
    without a word), or None when it was still open ``within_s`` seconds on."""
    import selectors

    sel = selectors.DefaultSelector()
    got: list[bytes | None] = [None] * len(socks)
    for k, (_, s) in enumerate(socks):
        s.setblocking(False)
        sel.register(s, selectors.EVENT_READ, k)
    received = [b""] * len(socks)
    deadline = time.monotonic() + within_s
    while sel.get_map() and time.monotonic() < deadline:
        for key, _ in sel.select(timeout=0.2):
            try:
                data = key.fileobj.recv(65536)
            except ConnectionError:
                data = b""
            if data:
                received[key.data] += data
            else:
                got[key.data] = received[key.data]
                sel.unregister(key.fileobj)
    sel.close()
    return got


# --------------------------------------------------------------------------------------------
# Pre-check
# --------------------------------------------------------------------------------------------

def precheck(url: str, bodies: list[str], threads: int) -> tuple[list[str], Counter, list[int]]:
    """Send every body once: the ones answered 200 with three routes, the dropped ones by
    reason, and the sizes of the answers. Any answer other than 200 or 4xx stops the script."""
    host, port = url.removeprefix("http://").split(":")
    chunks = [bodies[i::threads] for i in range(threads)]

    def run(chunk: list[str]):
        conn = http.client.HTTPConnection(host, int(port), timeout=30)
        ok, dropped, sizes, fatal = [], Counter(), [], []
        for body in chunk:
            conn.request("POST", "/v1/route", body, {"Content-Type": "application/json"})
            r = conn.getresponse()
            data = r.read()
            if r.status == 200:
                doc = json.loads(data)
                if len(doc.get("routes", {})) != STRATEGIES:
                    fatal.append(f"200 with routes {sorted(doc.get('routes', {}))}: {body}")
                    break
                ok.append(body)
                sizes.append(len(data))
            elif 400 <= r.status < 500:
                try:
                    code = json.loads(data).get("error", "?")
                except ValueError:
                    code = "?"
                dropped[f"{r.status} {code}"] += 1
            else:
                fatal.append(f"{r.status} {data[:200]!r} for {body}")
                break
        conn.close()
        return ok, dropped, sizes, fatal

    with ThreadPoolExecutor(threads) as pool:
        results = list(pool.map(run, chunks))
    fatal = [f for r in results for f in r[3]]
    if fatal:
        raise SystemExit("pre-check: the server failed a request: " + fatal[0])
    keep = {b for r in results for b in r[0]}
    dropped = sum((r[1] for r in results), Counter())
    sizes = [s for r in results for s in r[2]]
    return [b for b in bodies if b in keep], dropped, sizes


# --------------------------------------------------------------------------------------------
# wrk
# --------------------------------------------------------------------------------------------

_UNITS = {"us": 1e-3, "ms": 1.0, "s": 1e3, "m": 60e3, "h": 3600e3}


def _ms(text: str) -> float:
    m = re.fullmatch(r"([\d.]+)(us|ms|s|m|h)", text)
    if not m:
        raise ValueError(f"cannot read wrk's duration {text!r}")
    return float(m.group(1)) * _UNITS[m.group(2)]


@dataclass
class WrkResult:
    label: str
    raw: str
    requests: int
    duration_s: float
    rps: float
    percentiles_ms: dict[str, float]
    non_2xx: int
    socket_errors: dict[str, int]
    extra: dict
    wrk_cpu_s: float
    server_cpu_s: dict[int, float]
    #: Connections each server process held a few seconds into the load.
    conns: dict[int, int]
    machine_cpu_s: float

    @property
    def errors(self) -> int:
        return self.non_2xx + sum(self.socket_errors.values())

    @property
    def p50(self) -> float:
        return self.percentiles_ms["50%"]

    @property
    def p99(self) -> float:
        return self.percentiles_ms["99%"]


def parse_wrk(raw: str) -> dict:
    rps = re.search(r"Requests/sec:\s*([\d.]+)", raw)
    total = re.search(r"(\d+) requests in ([\d.]+\w+),", raw)
    if not rps or not total:
        raise SystemExit("cannot read wrk's output:\n" + raw)
    dist = dict(re.findall(r"^\s+(50|75|90|99)%\s+([\d.]+\w+)\s*$", raw, re.MULTILINE))
    if set(dist) != {"50", "75", "90", "99"}:
        raise SystemExit("wrk printed no latency distribution (--latency):\n" + raw)
    sock = re.search(r"Socket errors: connect (\d+), read (\d+), write (\d+), timeout (\d+)", raw)
    non2xx = re.search(r"Non-2xx or 3xx responses: (\d+)", raw)
    extra = re.search(r"^bench_service: (\{.*\})$", raw, re.MULTILINE)
    return {
        "requests": int(total.group(1)),
        "duration_s": _ms(total.group(2)) / 1e3,
        "rps": float(rps.group(1)),
        "percentiles_ms": {f"{k}%": _ms(dist[k]) for k in ("50", "75", "90", "99")},
        "non_2xx": int(non2xx.group(1)) if non2xx else 0,
        "socket_errors": dict(zip(("connect", "read", "write", "timeout"),
                                  (int(x) for x in sock.groups()))) if sock else {},
        "extra": json.loads(extra.group(1)) if extra else {},
    }


def run_wrk(label: str, server: Server, script_args: list[str], *, threads: int,
            connections: int, duration_s: int, timeout_s: float, rate: float = 0.0
            ) -> WrkResult:
    """wrk's load with ``service_mix.lua``; ``rate`` > 0 paces it (requests/s in all)."""
    cmd = ["wrk", f"-t{threads}", f"-c{connections}", f"-d{duration_s}s", "--latency",
           f"--timeout={timeout_s:g}s", "-s", str(LUA), server.url, "--", *script_args]
    cpu0 = cpu_seconds(server.proc.pid)
    busy0 = machine_cpu()
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    conns: dict[int, int] = {}

    def sample() -> None:
        time.sleep(min(3.0, duration_s / 3))
        conns.update(connections_by_pid(list(cpu0), server.port))

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    env = {k: v for k, v in os.environ.items() if k != "SERVICE_MIX_RATE"}
    if rate > 0:
        env["SERVICE_MIX_RATE"] = f"{rate / threads:g}"
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=duration_s + 60,
                         check=False, env=env)
    sampler.join()
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    busy1 = machine_cpu()
    cpu1 = cpu_seconds(server.proc.pid)
    if out.returncode != 0:
        raise SystemExit(f"wrk failed (status {out.returncode}): {' '.join(cmd)}\n"
                         + out.stdout + out.stderr)
    if server.proc.poll() is not None:
        raise SystemExit("the server died during the load:\n" + server.log_tail())
    parsed = parse_wrk(out.stdout + out.stderr)
    server_cpu = {pid: cpu1[pid] - cpu0.get(pid, 0.0) for pid in cpu1}
    wrk_cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
    return WrkResult(label, out.stdout, wrk_cpu_s=wrk_cpu, server_cpu_s=server_cpu,
                     machine_cpu_s=busy1 - busy0, conns=conns, **parsed)


def report(res: WrkResult, routes_per_request: int) -> None:
    print(f"\n--- {res.label} ---")
    for line in res.raw.rstrip().splitlines():
        print("  | " + line)
    pct = res.percentiles_ms
    rps = res.rps
    print(f"  requests/s {rps:,.1f}" + (f"  ->  routes/s {routes_per_request * rps:,.1f} "
                                       f"({routes_per_request} strategies a request)"
                                       if routes_per_request > 1 else ""))
    print("  latency ms: " + ", ".join(f"p{k.rstrip('%')} {v:.2f}" for k, v in pct.items())
          + (f", p99.9 {res.extra['p999_us'] / 1e3:.2f}, max {res.extra['max_us'] / 1e3:.2f}"
             if res.extra else ""))
    sock = ", ".join(f"{k} {v}" for k, v in res.socket_errors.items()) or "none"
    print(f"  errors: {res.errors} (non-2xx {res.non_2xx}; socket errors: {sock}) in "
          f"{res.requests:,} requests")
    wall = res.duration_s
    total = sum(res.server_cpu_s.values())
    if res.server_cpu_s:
        per = sorted(res.server_cpu_s.values(), reverse=True)
        other = res.machine_cpu_s - total - res.wrk_cpu_s
        print(f"  CPU seconds in {wall:.1f} s on {NCPU} cores: server {total:.1f} "
              f"({100 * total / wall:.0f}% of one core; by process "
              f"{', '.join(f'{c:.1f}' for c in per)}), wrk {res.wrk_cpu_s:.1f} "
              f"({100 * res.wrk_cpu_s / wall:.0f}%), the rest of the machine {other:.1f} "
              f"(kernel network stack, other work); machine "
              f"{100 * res.machine_cpu_s / (wall * NCPU):.0f}% busy")
        if res.conns:
            print("  connections by server process (a few s in): "
                  + ", ".join(f"pid {p}: {n}" for p, n in sorted(res.conns.items())))
        if len(per) > 1 and per[0] > 0.8 * total and total > 0.5 * wall:
            print(f"  NOTE: one server process did {100 * per[0] / total:.0f}% of the work: the "
                  f"workers share one listening socket, and one of them accepted (nearly) all "
                  f"of wrk's keep-alive connections")
        if rps > 0:
            print(f"  server CPU per request {1e3 * total / res.requests:.2f} ms")


# --------------------------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------------------------

def _interrupt(*_) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", type=int, default=2, help="server worker processes")
    parser.add_argument("--network", default=None, help="network file to serve (default: the "
                        "shipped default)")
    parser.add_argument("--metro", action="store_true",
                        help="the metropolitan targets: >= 1,000 requests/s, p99 <= 20 ms")
    parser.add_argument("--connections", type=int, default=16, help="wrk connections")
    parser.add_argument("--threads", type=int, default=1, help="wrk threads")
    parser.add_argument("--duration", type=int, default=60, help="route load, seconds")
    parser.add_argument("--baseline-duration", type=int, default=10,
                        help="GET /healthz load, seconds (0: skip)")
    parser.add_argument("--warmup", type=int, default=10,
                        help="seconds of the mix before the measured loads (0: none)")
    parser.add_argument("--quick", action="store_true",
                        help="a smoke run: 10 s load, 5 s baseline")
    parser.add_argument("--bodies", type=int, default=4000, help="distinct bodies to draw")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--timeout", type=float, default=2.0, help="wrk's request timeout, s")
    parser.add_argument("--keep", metavar="DIR", help="also write the bodies and logs to DIR")
    parser.add_argument("--no-fail", action="store_true", help="exit 0 when a target is missed")
    parser.add_argument("--paced", type=float, default=None, metavar="R",
                        help="also offer R requests/s, paced, and read the latency there "
                             "(--metro: 1,000; 0: skip)")
    parser.add_argument("--paced-connections", type=int, default=32,
                        help="wrk connections of the paced load (enough to stay free)")
    parser.add_argument("--slow-clients", type=int, default=0, metavar="N",
                        help="also hold N connections that never finish a request beside a "
                             "second load, and check that the server closes them (0: skip)")
    args = parser.parse_args(argv)
    if args.quick:
        args.duration, args.baseline_duration = 10, 5
    if args.paced is None:
        args.paced = METRO_MIN_REQUESTS_PER_S if args.metro else 0.0
    if min(args.workers, args.connections, args.threads, args.duration, args.bodies) < 1:
        parser.error("--workers, --connections, --threads, --duration, --bodies must be >= 1")
    if shutil.which("wrk") is None:
        print("bench_service.py needs wrk: install wrk: apt-get install wrk", file=sys.stderr)
        return 1
    # Ctrl-C arrives as KeyboardInterrupt; make a SIGTERM do the same, so the server is stopped.
    signal.signal(signal.SIGTERM, _interrupt)

    t_start = time.perf_counter()
    print("machine:")
    for line in machine_state():
        print("  " + line)
    wrk_version = subprocess.run(["wrk", "-v"], capture_output=True, text=True,
                                 check=False).stdout
    print("  " + (wrk_version.splitlines() or ["wrk (version unknown)"])[0].strip())
    print(f"  busy before the run (other work): {100 * busy_before():.0f}% of {NCPU} cores")

    env_net = os.environ.pop("VPCRO_NETWORK", None)  # the server's default network, ours too
    net = vpcro.load_network(args.network)
    library = vpcro.load_vehicles()
    print(f"\nnetwork: {net.metadata.get('name') or net.source} ({net.n_nodes} nodes, "
          f"{net.n_segments} segments)" + (" ($VPCRO_NETWORK ignored)" if env_net else ""))
    t0 = time.perf_counter()
    bodies, skipped = make_bodies(net, library, args.bodies, args.seed)
    print(f"mix: {len(bodies)} distinct bodies, seed {args.seed}, drawn in "
          f"{time.perf_counter() - t0:.1f} s (skipped while drawing: "
          f"{', '.join(f'{k} {v}' for k, v in skipped.items()) or 'none'})")

    tmp = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="vpcro-bench-"))
    tmp.mkdir(parents=True, exist_ok=True)
    timeouts = (("--header-timeout", str(SLOW_TIMEOUT_S), "--body-timeout", str(SLOW_TIMEOUT_S))
                if args.slow_clients else ())
    server = Server(args.workers, tmp, extra_args=timeouts, network=args.network)
    slow = None
    failures: list[str] = []
    try:
        startup = server.start()
        print(f"server: python -m vpcro serve --host {HOST} --port {server.port} --workers "
              f"{args.workers} (pid {server.proc.pid}), ready in {startup:.1f} s")

        t0 = time.perf_counter()
        kept, dropped, sizes = precheck(server.url, bodies, threads=max(2, args.workers))
        n_drop = sum(dropped.values())
        print(f"pre-check: {len(kept)} of {len(bodies)} bodies answered 200 with three routes in "
              f"{time.perf_counter() - t0:.1f} s; dropped {n_drop} "
              f"({100 * n_drop / len(bodies):.1f}%)"
              + (": " + ", ".join(f"{k} {v}" for k, v in dropped.most_common()) if n_drop else ""))
        if not kept:
            raise SystemExit("no body was answered 200")
        for line in describe_mix(kept):
            print("  " + line)
        print(f"  answer size: mean {np.mean(sizes) / 1024:.1f} KiB (max "
              f"{max(sizes) / 1024:.1f} KiB)")
        bodies_file = tmp / "bodies.jsonl"
        bodies_file.write_text("\n".join(kept) + "\n")

        wrk_opts = {"threads": args.threads, "connections": args.connections,
                    "timeout_s": args.timeout}
        if args.warmup > 0:
            warm = run_wrk(f"warm-up: POST /v1/route mix, {args.warmup} s (not measured)",
                           server, [str(bodies_file), "0"], duration_s=args.warmup, **wrk_opts)
            print(f"\n--- {warm.label} ---\n  requests/s {warm.rps:,.1f}, p99 {warm.p99:.2f} ms, "
                  f"errors {warm.errors}")
        base = None
        if args.baseline_duration > 0:
            base = run_wrk(f"baseline: GET /healthz, {args.baseline_duration} s", server,
                           ["GET:/healthz"], duration_s=args.baseline_duration, **wrk_opts)
            report(base, 1)
        load = run_wrk(f"load: POST /v1/route mix, {args.duration} s", server,
                       [str(bodies_file), "0"], duration_s=args.duration, **wrk_opts)
        report(load, STRATEGIES)
        paced = None
        if args.paced > 0:
            paced = run_wrk(f"paced: POST /v1/route mix offered at {args.paced:,.0f} requests/s, "
                            f"{args.duration} s", server,
                            [str(bodies_file), "0"], duration_s=args.duration,
                            threads=args.threads, connections=args.paced_connections,
                            timeout_s=args.timeout, rate=args.paced)
            report(paced, STRATEGIES)
        if args.slow_clients:
            socks = hold_slow_clients(server.port, args.slow_clients)
            try:
                seconds = min(args.duration, 10)
                slow = run_wrk(f"load beside {args.slow_clients} slow clients, {seconds} s",
                               server, [str(bodies_file), "0"], duration_s=seconds,
                               **wrk_opts)
                report(slow, STRATEGIES)
                got = read_until_closed(socks, within_s=SLOW_TIMEOUT_S + 5)
            finally:
                for _, s in socks:
                    s.close()
            still_open = got.count(None)
            answers = Counter(a.split(b"\r\n", 1)[0].decode(errors="replace") or "closed silently"
                              for a in got if a is not None)
            print(f"  slow clients: {args.slow_clients - still_open} of {args.slow_clients} "
                  f"closed by the server ({', '.join(f'{k}: {v}' for k, v in answers.items())})"
                  f"; {still_open} still open {SLOW_TIMEOUT_S + 5:g} s after the load")
            if still_open:
                failures.append(f"slow clients: {still_open} connections still open")
            if slow.errors > MAX_ERRORS:
                failures.append(f"errors beside slow clients: {slow.errors} > {MAX_ERRORS}")
    finally:
        server.stop()
        if not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)

    routes_s = STRATEGIES * load.rps
    print(f"\nsummary ({args.workers} worker{'s' * (args.workers > 1)}, wrk -t{args.threads} "
          f"-c{args.connections} -d{args.duration}s):")
    print(f"  requests/s {load.rps:,.1f} (each request: {STRATEGIES} strategies, so routes/s "
          f"{routes_s:,.1f}); p50 {load.p50:.2f} ms, p99 {load.p99:.2f} ms; errors {load.errors}")
    if base is not None:
        print(f"  healthz baseline: requests/s {base.rps:,.1f}, p50 {base.p50:.2f} ms, p99 "
              f"{base.p99:.2f} ms; route requests/s = {100 * load.rps / base.rps:.1f}% of it")
    if args.metro:
        print(f"  targets: >= {METRO_MIN_REQUESTS_PER_S:,.0f} requests/s at saturation, p99 <= "
              f"{METRO_MAX_P99_MS:g} ms at {args.paced:,.0f} requests/s offered, "
              f"{MAX_ERRORS} errors")
    else:
        print(f"  the target is in routes/s (>= {MIN_ROUTES_PER_S:g}); read as requests/s (three "
              f"routes each) it would be {'met' if load.rps >= MIN_ROUTES_PER_S else 'missed'} "
              f"({load.rps:,.1f} requests/s)")
    if paced is not None:
        print(f"  paced at {args.paced:,.0f} requests/s offered ({args.paced_connections} "
              f"connections): {paced.rps:,.1f} answered/s, p50 {paced.p50:.2f} ms, p99 "
              f"{paced.p99:.2f} ms; errors {paced.errors}")
    max_p99 = METRO_MAX_P99_MS if args.metro else MAX_P99_MS
    if args.metro:
        if load.rps < METRO_MIN_REQUESTS_PER_S:
            failures.append(f"throughput: {load.rps:,.1f} requests/s < "
                            f"{METRO_MIN_REQUESTS_PER_S:g}")
        # The latency goal is read at the goal's load: at saturation wrk's latency is its
        # connections over the throughput, whatever the server does.
        if paced is None or paced.rps < PACED_SHARE * args.paced:
            failures.append("latency at 1,000 requests/s: not measured (the paced load was "
                            "skipped or not sustained)")
        elif paced.p99 > max_p99:
            failures.append(f"latency at {args.paced:,.0f} requests/s: p99 {paced.p99:.2f} ms "
                            f"> {max_p99:g} ms")
    else:
        if routes_s < MIN_ROUTES_PER_S:
            failures.append(f"throughput: {routes_s:,.1f} routes/s < {MIN_ROUTES_PER_S:g}")
        if load.p99 > max_p99:
            failures.append(f"latency: p99 {load.p99:.2f} ms > {max_p99:g} ms")
    for res in (load, paced):
        if res is not None and res.errors > MAX_ERRORS:
            failures.append(f"errors ({res.label}): {res.errors} > {MAX_ERRORS}")

    print("\nmachine after the run:")
    for line in machine_state()[1:2]:
        print("  " + line)
    print(f"  busy after the run (other work): {100 * busy_before():.0f}% of {NCPU} cores")
    print(f"total run time {time.perf_counter() - t_start:.0f} s")
    return verdict(failures, no_fail=args.no_fail)


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:
        sys.exit("interrupted; the server was stopped")
