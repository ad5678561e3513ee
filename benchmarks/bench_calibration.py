#!/usr/bin/env python
"""Benchmark OBD-II calibration on long logs: rows per second, and peak memory that does not grow
with the log's length.

Run from the repository root::

    python benchmarks/bench_calibration.py [--sizes 100000,1000000,3000000] [--repeat 1] [--no-fail]

Each log is a modelled drive (``vpcro.obd.modelled``: 25 miles of each traffic class, as
micro-trips with the statistics of HWFET, UDDS and NYCC, through simulated sensors with noise and
dropouts) repeated end to end with its clock carried on, to the number of rows asked for, and
written to a temporary CSV file. Each run is a fresh Python process (``--worker``) that times
``calibrate(read_log(path), CV)`` and reports its peak resident set: ``VmHWM`` from
``/proc/self/status`` where the system has it (the high-water mark of this process image alone),
else ``resource.getrusage`` ``ru_maxrss`` (both read as ``bench_osm_import`` reads them). A child's ``ru_maxrss`` starts at its parent's RSS,
so the logs are written by another child and this driver imports nothing heavy. One more child
reads a 100-row log, for the memory that importing vpcro and numpy takes before any row.

Targets: the largest log's peak RSS within ``RSS_RATIO`` (1.5) times the smallest's (reading
streams, so memory is bounded by a chunk of rows and the windows, not by the log's length), and
every log calibrating to the factors it was modelled with (within 5%). Exit status: 0 when every
target is met, 2 when one is missed (0 with ``--no-fail``). The figures depend on the machine;
the script is not a test and pytest does not collect it.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: The largest log's peak RSS may be at most this many times the smallest's.
RSS_RATIO = 1.5
#: The modelled car's mi/gal per traffic class (low, average, heavy).
MI_PER_GAL = (50.0, 30.0, 12.0)
COLUMNS = ("time_s", "speed_kph", "fuel_rate_lph", "rpm")


def _peak_rss_mib() -> float:
    # The readings bench_osm_import takes (its imports are the standard library's alone).
    from bench_osm_import import _maxrss_mb, _vm_hwm_mb

    hwm = _vm_hwm_mb()
    return hwm if hwm is not None else _maxrss_mb()


# --- the children -------------------------------------------------------------------------------

def generate(rows: int, path: Path) -> None:
    """Write a log of ``rows`` rows: the modelled drive repeated, its clock carried on."""
    from vpcro.obd.modelled import Block, log_text

    text, _ = log_text([Block(c, 25.0, "fuel", mpg) for c, mpg in enumerate(MI_PER_GAL)],
                       COLUMNS, seed=3, dropouts=5)
    header, *body = text.splitlines()
    split = [line.split(",", 1) for line in body]
    times = [float(t) for t, _ in split]
    period = times[-1] - times[0] + 1.0
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(header + "\n")
        written, k = 0, 0
        while written < rows:
            part = [f"{t + k * period:.3f},{rest}\n"
                    for t, (_, rest) in zip(times[: rows - written], split)]
            fh.writelines(part)
            written += len(part)
            k += 1


def work(path: Path) -> dict:
    """Calibrate a CV from the log at ``path``: the time it takes and the peak RSS."""
    import vpcro

    base = vpcro.load_vehicles()["CV"]
    before = _peak_rss_mib()
    start = time.perf_counter()
    log = vpcro.read_log(path)
    try:
        cal = vpcro.calibrate(log, base)
    except vpcro.VpcroError:  # the tiny log of the floor: too short to measure
        cal = None
    seconds = time.perf_counter() - start
    return {"rows": log.rows, "seconds": seconds, "windows": log.windows.miles.size,
            "rss_before_mib": before, "peak_rss_mib": _peak_rss_mib(),
            "factors": [f.value for f in cal.factors] if cal else [],
            "measured": [not f.kept_from_base for f in cal.factors] if cal else []}


def _child(*args: str) -> str:
    proc = subprocess.run([sys.executable, __file__, *args], capture_output=True, text=True)
    if proc.returncode:
        raise SystemExit(f"child {args} failed:\n{proc.stderr}")
    return proc.stdout


# --- the driver ---------------------------------------------------------------------------------

def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="100000,1000000,3000000",
                    help="log lengths in rows, comma-separated (default: %(default)s)")
    ap.add_argument("--repeat", type=int, default=1, help="runs per log (the fastest is shown)")
    ap.add_argument("--no-fail", action="store_true", help="exit 0 even when a target is missed")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--generate", nargs=2, metavar=("ROWS", "PATH"), help=argparse.SUPPRESS)
    ap.add_argument("--machine", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.machine:
        print("\n".join(machine_state()))
        return 0
    if args.generate:
        generate(int(args.generate[0]), Path(args.generate[1]))
        return 0
    if args.worker:
        print(json.dumps(work(Path(args.worker))))
        return 0

    sizes = sorted(int(x) for x in args.sizes.split(","))
    print(_child("--machine"), end="")
    failures: list[str] = []
    with tempfile.TemporaryDirectory(prefix="vpcro-bench-calibration-") as folder:
        tiny = Path(folder) / "tiny.csv"
        _child("--generate", "100", str(tiny))
        floor = json.loads(_child("--worker", str(tiny)))["peak_rss_mib"]
        print(f"\nimports and a 100-row log: peak RSS {floor:.0f} MiB\n")
        print(f"{'rows':>10}  {'file MB':>8}  {'seconds':>8}  {'rows/s':>10}  "
              f"{'peak RSS MiB':>12}  {'above imports':>13}  {'windows':>7}  mi/gal (low, average, heavy)")
        results = []
        for rows in sizes:
            path = Path(folder) / f"log-{rows}.csv"
            _child("--generate", str(rows), str(path))
            runs = [json.loads(_child("--worker", str(path))) for _ in range(args.repeat)]
            best = min(runs, key=lambda r: r["seconds"])
            best["peak_rss_mib"] = max(r["peak_rss_mib"] for r in runs)
            results.append(best)
            mb = path.stat().st_size / 1e6
            mpg = ", ".join(f"{x:.2f}" for x in best["factors"])
            print(f"{best['rows']:>10,}  {mb:>8.1f}  {best['seconds']:>8.2f}  "
                  f"{best['rows'] / best['seconds']:>10,.0f}  {best['peak_rss_mib']:>12.0f}  "
                  f"{best['peak_rss_mib'] - floor:>13.0f}  {best['windows']:>7}  {mpg}")
            path.unlink()
            off = [f"{x:.2f} vs {want:g}" for x, want in zip(best["factors"], MI_PER_GAL)
                   if abs(x / want - 1) > 0.05]
            if off or not best["measured"] or not all(best["measured"]):
                failures.append(f"{rows:,} rows: factors {mpg} are not the modelled "
                                f"{MI_PER_GAL} within 5%")
    small, large = results[0], results[-1]
    ratio = large["peak_rss_mib"] / small["peak_rss_mib"]
    said = "independent of" if ratio <= RSS_RATIO else "GROWS with"
    print(f"\npeak RSS is {said} the log's length: {large['peak_rss_mib']:.0f} MiB at "
          f"{large['rows']:,} rows against {small['peak_rss_mib']:.0f} MiB at "
          f"{small['rows']:,} ({ratio:.2f}x for {large['rows'] / small['rows']:.0f}x the rows; "
          f"target at most {RSS_RATIO:g}x)")
    if ratio > RSS_RATIO:
        failures.append(f"peak RSS {ratio:.2f}x from {small['rows']:,} to {large['rows']:,} "
                        f"rows (target {RSS_RATIO:g}x)")
    return verdict(failures, no_fail=args.no_fail)


def machine_state() -> list[str]:
    """``bench_common.machine_state``, imported here: it imports numpy, scipy and vpcro."""
    from bench_common import machine_state as state

    return state()


def verdict(failures: list[str], *, no_fail: bool) -> int:
    """``bench_common.verdict`` (imported once the children are done)."""
    from bench_common import verdict as common

    return common(failures, no_fail=no_fail)


if __name__ == "__main__":
    sys.exit(main())
