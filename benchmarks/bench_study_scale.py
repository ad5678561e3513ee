#!/usr/bin/env python
"""Benchmark the default study at metropolitan scale: ``vpcro study`` on Porto, every pair.

Run from the repository root (needs networkx, the ``bench`` extra)::

    python benchmarks/bench_study_scale.py [--network porto] [--nx-origins 4] [--no-fail]

It runs the README's command, ``vpcro study NETWORK --out TMP`` (load, every ordered pair of
every case and strategy, summary, figures, report, the pairs dataset, and the comparison at the
network's other periods), as a subprocess, and measures:

* **wall time** of the whole command, and its **peak memory**: the largest sum of the resident
  set sizes of the command and its worker processes, sampled from ``/proc`` every 50 ms;
* the **pairs dataset**: its size on disk, rows, bytes per row, and the seconds the workers spent
  writing it (the command prints them);
* **per pair against networkx**: the same study written plainly with networkx
  (``bench_study.nx_study``: Dijkstra per origin, the plug-in hybrids' label-setting search,
  every route priced segment by segment in Python) on ``--nx-origins`` seeded origins to every
  destination, checked row by row against vpcro's pairs for the same origins
  (``run_study(..., keep_pairs=True)``; ``CORRECTNESS FAILURE`` and exit 1 on any difference),
  its time per pair set against the whole command's time per pair;
* **path sums**: one chunk's trees summed along their paths level by level (``core.levels``),
  against the same sums by pointer jumping (``log2(depth)`` passes over every node), in the same
  run, to show the sums are O(nodes) and not the bottleneck.

Targets (issue "a metropolitan default"): whole command <= 60 s wall and <= 4 GB peak memory;
>= 50x networkx per pair. A missed target exits 2 (0 with ``--no-fail``).
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_common import machine_state, print_targets, run_sampled, verdict  # noqa: E402

import vpcro  # noqa: E402
from vpcro.study.pricing import segment_layers  # noqa: E402
from vpcro.core.search import trees  # noqa: E402
from vpcro.study import make_cases, pick_origins, run_study  # noqa: E402
from vpcro.study.cases import DEFAULT_SOC_VEHICLES, DEFAULT_SOCS, DEFAULT_VEHICLES  # noqa: E402
from vpcro.study.chunks import chunk_origins  # noqa: E402

MAX_WALL_S = 60.0
MAX_RSS_GB = 4.0
MIN_SPEEDUP = 50.0


def pointer_jumping_sums(t, values: np.ndarray) -> np.ndarray:
    """The old way: sums along every path by pointer jumping (for the comparison only)."""
    k, n = t.pred.shape
    has = t.pred >= 0
    parent = np.where(has, t.net.tail[np.maximum(t.pred, 0)], np.arange(n))
    jump = (parent + np.arange(k)[:, None] * n).reshape(-1)
    sums = np.where(has.reshape(-1)[:, None], values, 0.0)
    while True:
        nxt = jump[jump]
        sums = sums + sums[jump]
        if np.array_equal(nxt, jump):
            break
        jump = nxt
    return sums


def path_sum_comparison(net) -> tuple[float, float, int, int]:
    """Seconds for one chunk's distance-tree sums (8 layers): levels, pointer jumping."""
    part = chunk_origins(np.arange(net.n_nodes), net.n_nodes)[0]
    t = trees(net, part, "time")
    layers = segment_layers(net)
    lv = t.levels
    best_lv = best_pj = float("inf")
    per_node = layers[np.maximum(t.pred, 0).reshape(-1)]
    for _ in range(3):
        s = time.perf_counter()
        a = type(lv).of(t.pred, net.tail, t.origins).segment_sums(layers)
        best_lv = min(best_lv, time.perf_counter() - s)
        s = time.perf_counter()
        b = pointer_jumping_sums(t, per_node)
        best_pj = min(best_pj, time.perf_counter() - s)
    if not np.allclose(b[lv.flat], a, rtol=1e-12, atol=1e-12):
        print("CORRECTNESS FAILURE: level sums differ from pointer jumping")
        sys.exit(1)
    return best_lv, best_pj, len(lv), lv.depth


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--network", default="porto")
    parser.add_argument("--nx-origins", type=int, default=4)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--no-fail", action="store_true")
    args = parser.parse_args(argv)
    print("\n".join(machine_state()))

    net = vpcro.load_network(args.network)
    print(f"\n{args.network}: {net.n_nodes} nodes, {net.n_segments} segments")
    failures: list[str] = []
    with tempfile.TemporaryDirectory(prefix="bench-scale-") as tmp:
        out = Path(tmp) / "study"
        vpcro_cmd = [str(Path(sys.executable).with_name("vpcro")), "study", args.network,
                     "--out", str(out)]
        wall, rss, _, _, text = run_sampled(vpcro_cmd)
        summary_line = text.splitlines()[0]
        pairs = int(re.search(r"(\d+) pairs per case", summary_line).group(1))
        cases = int(re.search(r"(\d+) cases", summary_line).group(1))
        m = re.search(r"pairs dataset: ([\d.]+) MB .* written in ([\d.]+) s", text)
        size_mb, write_s = float(m.group(1)), float(m.group(2))
        print(f"\n$ vpcro study {args.network}\n{text}")

    library = vpcro.load_vehicles()
    study_cases = make_cases([library[v] for v in DEFAULT_VEHICLES], DEFAULT_SOCS,
                             DEFAULT_SOC_VEHICLES)
    from bench_study import check_against, nx_study, to_networkx

    origins = pick_origins(net, args.nx_origins, args.seed)
    mine = run_study(net, study_cases, origins=origins, keep_pairs=True)
    g = to_networkx(net, [c.vehicle for c in study_cases])
    s = time.perf_counter()
    ref = nx_study(g, net, origins.tolist(), study_cases)
    nx_s = time.perf_counter() - s
    checked, worst = check_against(mine, ref, net)
    nx_pair = nx_s / (checked // len(study_cases))
    vp_pair = wall / pairs
    speedup = nx_pair / vp_pair
    lv_s, pj_s, positions, depth = path_sum_comparison(net)

    rows = [("whole command wall", f"{wall:.1f} s", f"<= {MAX_WALL_S:g} s", wall <= MAX_WALL_S),
            ("peak memory (command + workers)", f"{rss / 1e9:.2f} GB", f"<= {MAX_RSS_GB:g} GB",
             rss / 1e9 <= MAX_RSS_GB),
            ("per pair vs networkx", f"{speedup:.0f}x ({1e6 * vp_pair:.1f} us vs "
             f"{1e6 * nx_pair:.0f} us per pair, all cases)", f">= {MIN_SPEEDUP:g}x",
             speedup >= MIN_SPEEDUP)]
    print(f"machine after: {machine_state()[1]}")
    print(f"\n{pairs} pairs per case x {cases} cases = {pairs * cases} rows")
    print(f"networkx: {len(origins)} origins, {checked} rows equal vpcro's (largest relative "
          f"difference {worst:.1e}) in {nx_s:.1f} s")
    print(f"pairs dataset: {size_mb:.0f} MB, {1e6 * size_mb / (pairs * cases):.1f} B per row, "
          f"written in {write_s:.1f} s of worker time")
    print(f"path sums of one chunk ({positions} nodes, depth {depth}, 8 layers): by level "
          f"{1e3 * lv_s:.1f} ms, by pointer jumping {1e3 * pj_s:.1f} ms "
          f"({pj_s / lv_s:.1f}x)")
    failures += print_targets(rows)
    return verdict(failures, no_fail=args.no_fail)


if __name__ == "__main__":
    sys.exit(main())
