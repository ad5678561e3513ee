#!/usr/bin/env python
"""Benchmark the adoption study on the shipped Porto scenario: time per simulation and per
routing pass, the whole study's time and memory against its targets.

Run from the repository root (needs the ``adoption`` extra: eclipse-sumo and sumolib)::

    python benchmarks/bench_adoption.py [--levels 0,10,25,50,100] [--jobs N] [--sumo-only]
                                        [--no-fail]

1. **Baseline, one SUMO run**: the shipped scenario (``vpcro/data/porto-sumo``) simulated once
   as it is, with its own ``sumo_options`` (``scripts/build_porto_adoption.py``'s ``run_once``,
   the same run as its ``--check``): wall and CPU seconds, vehicles, teleports.
2. **The study**: ``vpcro study adoption --levels LEVELS --jobs N --out TMP`` in a fresh
   process (``--jobs``: the study's default when not given), its
   resident memory (with SUMO's) sampled every 50 ms; then from ``TMP/summary.json`` each
   level's iterations and ``seconds`` (``simulation``, ``routing``): the time per simulation
   and per routing pass (a level's seconds over its iterations), and ``seconds.total``; the
   simulations' seconds over the wall time (how many ran at once, on average), and the noise
   floor's simulation.

Targets (issue: "the default adoption study on Porto main roads (5 levels) in <= 30 min on
this 2-core machine, <= 4 GB"): the study's wall time at most ``MAX_STUDY_S`` and its peak
memory at most ``MAX_RSS_BYTES``. The study's time is also printed as a ratio to the baseline
run (how many plain simulations it costs). A missed target exits 2 (0 with ``--no-fail``).
``--sumo-only`` runs part 1 alone (no engine needed).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "scripts"))

from bench_common import machine_state, print_targets, run_sampled, verdict  # noqa: E402

MAX_STUDY_S = 30 * 60
MAX_RSS_BYTES = 4 * 1024 ** 3
SCENARIO = HERE.parent / "src" / "vpcro" / "data" / "porto-sumo"


def baseline(work: Path) -> dict:
    """One plain run of the shipped scenario (part 1)."""
    from build_porto_adoption import run_once
    from sumo_peak import versions

    run = run_once(SCENARIO, work)
    s, sc = run["stats"], run["scenario"]
    print(f"\n## One SUMO run of the scenario ({sc['trips_count']} trips, {sc['begin']}-"
          f"{sc['end']}, sumo {versions(check=False)['sumo']}; built with "
          f"{sc['sumo_version']})\n")
    print(f"wall {run['wall_s']:.1f} s, CPU {run['cpu_s']:.1f} s, sumo peak memory "
          f"{run['max_rss_mb']} MB; inserted {s['inserted']}, arrived {s['arrived']}, "
          f"teleports {s['teleports']}")
    return run


def per_level_rows(summary: dict) -> list[dict]:
    """Each level's iterations and its time per simulation and per routing pass."""
    rows = []
    for lev in summary["per_level"]:
        n = max(int(lev.get("iterations") or 0), 1)
        sec = lev.get("seconds") or {}
        sim, route = float(sec.get("simulation") or 0.0), float(sec.get("routing") or 0.0)
        rows.append({"level": lev["level"], "iterations": lev.get("iterations"),
                     "converged": lev.get("converged"),
                     "residual": round(float(lev.get("residual") or 0.0), 5),
                     "simulation_s": sim, "routing_s": route,
                     "per_simulation_s": sim / n, "per_routing_pass_s": route / n})
    return rows


def study(levels: str, out: Path, jobs: int | None) -> tuple[float, int, dict]:
    """``vpcro study adoption`` in a fresh process: wall seconds, peak memory, summary."""
    cmd = [sys.executable, "-m", "vpcro", "study", "adoption", "--levels", levels,
           "--out", str(out), *(["--jobs", str(jobs)] if jobs else [])]
    print(f"\n## The study: {' '.join(cmd[1:])}\n")
    wall, total_rss, _, _, _ = run_sampled(cmd)
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    return wall, total_rss, summary


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", default="0,10,25,50,100")
    ap.add_argument("--jobs", type=int, default=None,
                    help="levels at once (the study's --jobs; default: its default)")
    ap.add_argument("--sumo-only", action="store_true", help="the baseline SUMO run alone")
    ap.add_argument("--out", type=Path, default=None,
                    help="the study's output folder (default: a temporary one; a rerun of a "
                         "kept folder resumes, and then times nothing)")
    ap.add_argument("--no-fail", action="store_true")
    args = ap.parse_args(argv)
    print("# Adoption study benchmark\n")
    for line in machine_state():
        print(f"- {line}")
    with tempfile.TemporaryDirectory() as tmp:
        base = baseline(Path(tmp) / "baseline")
        if args.sumo_only:
            return 0
        out = args.out or Path(tmp) / "study"
        wall, rss, summary = study(args.levels, out, args.jobs)
    rows = per_level_rows(summary)
    print("| level % | iterations | converged | relative gap | simulation s | per simulation s "
          "| routing s | per routing pass s |\n|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['level']} | {r['iterations']} | {r['converged']} | {r['residual']} | "
              f"{r['simulation_s']:.1f} | {r['per_simulation_s']:.1f} | {r['routing_s']:.1f} | "
              f"{r['per_routing_pass_s']:.1f} |")
    noise = summary.get("noise_floor") or {}
    if noise:
        print(f"\nnoise floor (level 0 with SUMO seed {noise['seed']}): "
              f"{noise['changed_segments']} segments changed class, fleet mean time "
              f"{noise['mean_time_min_change_pct']:+.2f}%, money "
              f"{noise['mean_money_usd_change_pct']:+.2f}%")
    sims = sum(r["simulation_s"] for r in rows)
    routing = sum(r["routing_s"] for r in rows)
    count = sum(max(int(r["iterations"] or 0), 1) for r in rows) + bool(noise)
    print(f"\n{count} simulations (the noise floor's included); the levels' simulation seconds "
          f"over the wall time: {sims / max(wall, 1e-9):.2f} (simulations at once, on average)")
    total = float(summary.get("seconds", {}).get("total") or wall)
    print(f"\nsummary.json seconds.total {total:.0f} s (simulation {sims:.0f} s, routing "
          f"{routing:.0f} s, other {max(total - sims - routing, 0):.0f} s); process wall "
          f"{wall:.0f} s = {wall / max(base['wall_s'], 1e-9):.1f} x one plain SUMO run "
          f"({base['wall_s']:.1f} s)")
    failures = print_targets([
        (f"study, {len(rows)} levels, wall", f"{wall / 60:.1f} min",
         f"<= {MAX_STUDY_S / 60:.0f} min", wall <= MAX_STUDY_S),
        ("study peak memory (with SUMO)", f"{rss / 1024 ** 3:.2f} GB",
         f"<= {MAX_RSS_BYTES / 1024 ** 3:.0f} GB", rss <= MAX_RSS_BYTES),
    ])
    return verdict(failures, no_fail=args.no_fail)


if __name__ == "__main__":
    sys.exit(main())
