#!/usr/bin/env python
"""Benchmark the study on a Dask cluster: scale-out over worker processes, and resume after kill.

Run from the repository root, after ``python scripts/build_porto_all.py`` (needs the
``cluster`` extra)::

    python benchmarks/bench_study_cluster.py [--network build/porto-all.vpcro]
                                             [--origins 200] [--kills 0.3,0.6,0.9]
                                             [--repeat 2] [--no-fail]

On Porto's all-roads network, ``--origins`` seeded origins to every destination (200 x 52,034 =
10.4 million pairs per case), the default 8 cases, without figures (the figures are drawn once
at the end, whatever the number of workers), it runs ``vpcro study`` as a subprocess:

* **in process** (``--workers 1``), then on a Dask ``LocalCluster`` of **one** and of **two**
  worker processes (``--cluster local:1``, ``local:2``): the wall time of each whole command;
  the **parallel efficiency** ``T1 / (2 T2)``; the **peak resident memory of each worker
  process**, sampled from ``/proc`` every 50 ms; the **per-pair throughput** of one Dask worker
  against the in-process study on the same work. The one- and two-worker runs alternate
  ``--repeat`` times and the best of each counts (as ``timeit`` takes the best: on a shared
  machine a slow run measures the neighbours, not the code);
* **the machine's own ceiling**, in the same run: the efficiency of two processes that each
  run the study's kernel (scipy Dijkstra trees on this network) at once, against one alone,
  also best of ``--repeat``. No study can scale better than that; a machine whose ceiling is
  below the target cannot show it;
* **resume**: the two-worker run again, killed with SIGKILL (the whole process group: the
  command and its workers) once ``--kills`` of its chunks are recorded in its checkpoint, then
  started again, killed again at the next share, and so on to the end; the last run's summary
  and every file of its dataset must equal the uninterrupted two-worker run's (sha256); the last
  run must take exactly the chunks recorded before its kill from the checkpoint and compute the
  others (the command prints both counts), and no part of a chunk recorded before any of the
  kills may be written again by a later run (its inode and modification time are unchanged).

Targets (issue "the study beyond one machine"): parallel efficiency >= 85%; peak memory per
worker <= 2 GB; resumed folder identical, no finished chunk computed again. A missed target exits
2 (0 with ``--no-fail``).
"""

from __future__ import annotations

import argparse
import hashlib
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy.sparse.csgraph import dijkstra

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_common import machine_state, print_targets, run_sampled, verdict  # noqa: E402
from bench_network_format import PORTO_ALL, binary_beside  # noqa: E402

import vpcro  # noqa: E402
from vpcro._io import work_folder  # noqa: E402
from vpcro.core.search import _graph  # noqa: E402
from vpcro.study import pick_origins  # noqa: E402
from vpcro.study.checkpoint import CHECKPOINT  # noqa: E402
from vpcro.study.chunks import PAIRS_PER_CHUNK, chunk_origins  # noqa: E402

MIN_EFFICIENCY = 0.85
MAX_WORKER_GB = 2.0


def _kernel(graph, origins: np.ndarray) -> float:
    """Seconds for a scipy Dijkstra tree (with predecessors) from each origin."""
    start = time.perf_counter()
    for o in origins:
        dijkstra(graph, indices=int(o), return_predecessors=True)
    return time.perf_counter() - start


def machine_ceiling(graph, origins: np.ndarray, repeat: int) -> tuple[float, float, float]:
    """The machine's two-process efficiency on the study's kernel: (best seconds alone, best
    seconds of the slower of two at once, their ratio over 1), alternating ``repeat`` times."""
    alone, both = [], []
    with ProcessPoolExecutor(2) as pool:
        list(pool.map(_kernel, [graph] * 2, [origins[:2]] * 2))  # start both workers
        for _ in range(repeat):
            alone.append(pool.submit(_kernel, graph, origins).result())
            both.append(max(pool.map(_kernel, [graph] * 2, [origins] * 2)))
    return min(alone), min(both), min(alone) / min(both)


def run_study(cmd: list[str]) -> tuple[float, int, int, str]:
    """Run ``vpcro study``: its wall seconds, the command's peak RSS, the largest peak RSS of
    one of its worker processes (bytes; 0 with none) and its stdout."""
    wall, _, own, workers, out = run_sampled(cmd)
    return wall, own, max(workers, default=0), out


def killed_at(cmd: list[str], marks: Path, count: int) -> int:
    """Start ``cmd`` in a session of its own, SIGKILL the session once ``marks`` holds ``count``
    chunk records; how many it held then."""
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    while len(list(marks.glob("job-*-chunk-*.json"))) < count:
        if proc.poll() is not None:
            sys.exit(f"the run ended before it was killed ({proc.returncode}):\n"
                     f"{proc.stderr.read().decode()}")
        time.sleep(0.01)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    time.sleep(0.5)  # the session's processes are gone
    return len(list(marks.glob("job-*-chunk-*.json")))


def recorded_parts(work: Path) -> dict[str, tuple[int, int]]:
    """The parts of the chunks a work folder's checkpoint records, by path relative to it:
    (inode, modification time in ns), which a part written again would change."""
    numbers = {int(m.group(1)) for p in (work / CHECKPOINT).glob("job-0-chunk-*.json")
               if (m := re.search(r"chunk-(\d+)", p.name))}
    found = {}
    for p in work.rglob("part-*.parquet"):
        if int(p.stem.split("-")[1]) in numbers:
            st = p.stat()
            found[str(p.relative_to(work))] = (st.st_ino, st.st_mtime_ns)
    return found


def digests(folder: Path) -> dict[str, str]:
    """sha256 of every file of a study folder, by relative path."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--network", default=None,
                        help="default: build/porto-all.vpcro (mapped), written from "
                             "build/porto-all.geojson when missing")
    parser.add_argument("--origins", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--kills", default="0.3,0.6,0.9")
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--no-fail", action="store_true")
    args = parser.parse_args(argv)
    if args.network is None:
        if not PORTO_ALL.exists():
            sys.exit(f"{PORTO_ALL}: not found; build it with python scripts/build_porto_all.py")
        args.network = str(binary_beside(str(PORTO_ALL))[1].relative_to(Path.cwd()))
    if not Path(args.network).exists():
        sys.exit(f"{args.network}: not found; build it with python scripts/build_porto_all.py")
    print("\n".join(machine_state()))
    start = time.perf_counter()
    net = vpcro.load_network(args.network)
    print(f"\nloading {args.network} (what each command does before its first chunk): "
          f"{time.perf_counter() - start:.2f} s")
    origins = pick_origins(net, args.origins, args.seed)
    chunks = len(chunk_origins(origins, net.n_nodes, PAIRS_PER_CHUNK))
    print(f"\n{args.network}: {net.n_nodes} nodes, {net.n_segments} segments; "
          f"{args.origins} origins x {net.n_nodes - 1} destinations = "
          f"{args.origins * (net.n_nodes - 1)} pairs per case, in {chunks} chunks")
    vpcro_bin = str(Path(sys.executable).with_name("vpcro"))
    failures: list[str] = []
    with tempfile.TemporaryDirectory(prefix="bench-cluster-") as tmp:
        def study(out: str, *extra: str) -> list[str]:
            return [vpcro_bin, "study", args.network, "--origins", str(args.origins),
                    "--seed", str(args.seed), "--no-figures", "--compare-periods", "",
                    "--out", str(Path(tmp) / out), *extra]

        walls: dict[str, list[float]] = {}
        worker_peak: dict[str, int] = {}
        folders: dict[str, Path] = {}  # each label's best run's
        plan = [("in process", ("--workers", "1"))] + [
            (label, extra) for _ in range(max(args.repeat, 1))
            for label, extra in (("Dask, 1 worker", ("--cluster", "local:1")),
                                 ("Dask, 2 workers", ("--cluster", "local:2")))]
        for k, (label, extra) in enumerate(plan):
            out = Path(tmp) / f"run-{k}"
            wall, main_rss, worker_rss, text = run_study(study(out.name, *extra))
            pairs = int(re.search(r"(\d+) pairs per case", text).group(1))
            n_cases = int(re.search(r"(\d+) cases", text).group(1))
            print(f"\n{label}: {wall:.1f} s wall, {pairs * n_cases / wall / 1e6:.2f} M rows/s; "
                  f"peak RSS: command {main_rss / 1e9:.2f} GB"
                  + (f", largest worker {worker_rss / 1e9:.2f} GB" if worker_rss else ""))
            walls.setdefault(label, []).append(wall)
            worker_peak[label] = max(worker_peak.get(label, 0), worker_rss)
            if wall == min(walls[label]):
                folders[label] = out
        summaries = {str(p): (p / "summary.json").read_bytes()
                     for p in Path(tmp).iterdir() if (p / "summary.json").exists()}
        same = len(set(summaries.values())) == 1
        print(f"summary.json identical in the {len(summaries)} runs: {same}")
        t0, t1, t2 = (min(walls[k]) for k in ("in process", "Dask, 1 worker", "Dask, 2 workers"))
        efficiency = t1 / (2 * t2)
        worker_gb = max(worker_peak.values()) / 1e9
        alone, both, ceiling = machine_ceiling(_graph(net, net.length_mi), origins,
                                               max(args.repeat, 1))
        print(f"\nthe machine's ceiling: {len(origins)} trees in {alone:.2f} s alone, "
              f"{both:.2f} s each with two at once: {ceiling:.0%}")

        # Resume: killed at each share of the chunks, then started again (none: not measured).
        shares = [float(x) for x in args.kills.split(",") if x.strip()]
        if not shares:
            resume_rows: list = []
        else:
            resume_rows = resume(study, shares, chunks, Path(tmp), folders)
    print(f"machine after: {machine_state()[1]}")
    rows = [
        ("parallel efficiency T1 / (2 T2)", f"{efficiency:.0%} (best of {args.repeat}: T1 "
         f"{t1:.1f} s, T2 {t2:.1f} s)", f">= {MIN_EFFICIENCY:.0%}", efficiency >= MIN_EFFICIENCY),
        ("the machine's two-process ceiling, same run", f"{ceiling:.0%}; the study reaches "
         f"{efficiency / ceiling:.0%} of it", "report", True),
        ("peak memory per worker", f"{worker_gb:.2f} GB", f"<= {MAX_WORKER_GB:g} GB",
         worker_gb <= MAX_WORKER_GB),
        ("one Dask worker vs in process, per pair", f"{t0 / t1:.2f}x the throughput "
         f"({t1:.1f} s vs {t0:.1f} s)", "report", True),
        ("summary the same in process and on Dask", str(same), "True", same),
        *resume_rows,
    ]
    failures += print_targets(rows)
    return verdict(failures, no_fail=args.no_fail)


def resume(study, shares: list[float], chunks: int, tmp: Path, folders: dict[str, Path]
           ) -> list[tuple[str, str, str, bool]]:
    """The two-worker run killed at each of ``shares`` of its chunks and started again: its
    target rows."""
    cmd = study("resumed", "--cluster", "local:2")
    marks = work_folder(Path(tmp) / "resumed") / CHECKPOINT
    kills, untouched = [], {}
    for share in shares:
        held = killed_at(cmd, marks, max(1, math.ceil(share * chunks)))
        kills.append(held)
        # Every part of a chunk finished so far; none may be written again by a later run.
        untouched.update(recorded_parts(marks.parent))
    wall_r, _, _, text = run_study(cmd)
    print(f"\nresume: killed with {', '.join(map(str, kills))} of {chunks} chunks recorded "
          f"(at {', '.join(f'{s:.0%}' for s in shares)}); the last run {wall_r:.1f} s")
    print("\n".join(line for line in text.splitlines() if "resumed:" in line))
    m = re.search(r"resumed: (\d+) chunks .*?, (\d+) computed now", text)
    resumed, computed = (int(m.group(1)), int(m.group(2))) if m else (0, chunks)
    final = Path(tmp) / "resumed"
    rewritten = [k for k, v in untouched.items()
                 if not (final / k).exists()
                 or ((final / k).stat().st_ino, (final / k).stat().st_mtime_ns) != v]
    print(f"parts of chunks finished before a kill: {len(untouched)}, written again by a "
          f"later run: {len(rewritten)}")
    counts_ok = resumed == kills[-1] and computed == chunks - kills[-1] and not rewritten
    identical = digests(Path(tmp) / "resumed") == digests(folders["Dask, 2 workers"])
    print(f"every file of the resumed folder equals the uninterrupted run's: {identical}")
    return [
        ("resumed folder identical to uninterrupted", str(identical), "True", identical),
        ("finished chunks computed again", f"{len(rewritten)} parts rewritten of "
         f"{len(untouched)}; last run took {resumed}, computed {computed}", "0", counts_ok),
    ]


if __name__ == "__main__":
    sys.exit(main())
