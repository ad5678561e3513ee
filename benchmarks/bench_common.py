"""What benchmark scripts share: the machine's state, commands run with their memory sampled, and
the table and verdict of their targets."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import threading
import time

import numpy as np
import scipy

import vpcro


def machine_state() -> list[str]:
    """Interpreter, cores, load average and library versions, one fact a line."""
    load = os.getloadavg() if hasattr(os, "getloadavg") else ("n/a",) * 3
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return [
        f"python {platform.python_version()} on {platform.machine()} ({platform.system()} "
        f"{platform.release()}), os.cpu_count() = {os.cpu_count()} (usable {cpus})",
        f"load average (1/5/15 min) = {' / '.join(f'{x:.2f}' for x in load)}",
        f"numpy {np.__version__}, scipy {scipy.__version__}, vpcro {vpcro.__version__}",
        "OPENBLAS_CORETYPE = " + (repr(os.environ["OPENBLAS_CORETYPE"])
                                  if "OPENBLAS_CORETYPE" in os.environ else "not set"),
    ]


def verdict(failures: list[str], *, no_fail: bool) -> int:
    """Print the missed targets (or that all were met); the exit status: 2 when one was missed,
    unless ``no_fail``."""
    if failures:
        print("\nMISSED TARGETS:\n  " + "\n  ".join(failures))
        return 0 if no_fail else 2
    print("\nall targets met")
    return 0


def process_rss(pid: int) -> dict[int, int]:
    """Resident bytes of a process and of each of its descendants, by pid, from /proc."""
    found, todo = {}, [pid]
    while todo:
        p = todo.pop()
        try:
            with open(f"/proc/{p}/status") as fh:
                for line in fh:
                    if line.startswith("VmRSS:"):
                        found[p] = int(line.split()[1]) * 1024
            for task in os.listdir(f"/proc/{p}/task"):
                with open(f"/proc/{p}/task/{task}/children") as fh:
                    todo += [int(c) for c in fh.read().split()]
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            continue
    return found


def run_sampled(cmd: list[str]) -> tuple[float, int, int, list[int], str]:
    """Run a command, sampling the resident memory of it and its descendants every 50 ms: its
    wall seconds, the peak of their sum, the command's own peak, each descendant's peak and its
    stdout; exits naming the command when it fails."""
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    peaks: dict[int, int] = {}
    totals = [0]

    def sample() -> None:
        while proc.poll() is None:
            now = process_rss(proc.pid)
            for pid, rss in now.items():
                peaks[pid] = max(peaks.get(pid, 0), rss)
            totals[0] = max(totals[0], sum(now.values()))
            time.sleep(0.05)

    watcher = threading.Thread(target=sample, daemon=True)
    watcher.start()
    out, err = proc.communicate()
    wall = time.perf_counter() - start
    watcher.join()
    if proc.returncode:
        sys.exit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{err}")
    own = peaks.pop(proc.pid, 0)
    return wall, totals[0], own, list(peaks.values()), out


def print_targets(rows: list[tuple[str, str, str, bool]]) -> list[str]:
    """Print (target, measured, goal, met) rows as a Markdown table; the missed ones, as
    ``verdict`` takes them."""
    print("\n| target | measured | goal | verdict |\n|---|---|---|---|")
    failures = []
    for name, got, goal, ok in rows:
        print(f"| {name} | {got} | {goal} | {'PASS' if ok else 'missed'} |")
        if not ok:
            failures.append(f"{name}: {got} (goal {goal})")
    return failures


#: Run in a fresh interpreter (``fresh``) with a network's path: how long the load takes, the
#: anonymous and resident memory it adds, and the network's size.
LOAD_SCRIPT = r"""
import json, sys, time
def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key + ":"):
            return int(line.split()[1]) * 1024
    return 0
import vpcro
anon, rss = status("RssAnon"), status("VmRSS")
start = time.perf_counter()
net = vpcro.load_network(sys.argv[1])
load = time.perf_counter() - start
print(json.dumps({"load_s": load, "anon": status("RssAnon") - anon,
                  "rss": status("VmRSS") - rss, "nodes": net.n_nodes,
                  "segments": net.n_segments}))
"""


def fresh(code: str, *args: object, timeout: float | None = 900) -> dict:
    """What ``code`` prints as JSON (its last line), run in a fresh interpreter with ``args``."""
    out = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True,
                         text=True, check=True, timeout=timeout)
    return json.loads(out.stdout.strip().splitlines()[-1])
