"""Build the SUMO scenario of the adoption study, ``src/vpcro/data/porto-sumo/``, in one command.

    pip install -e '.[osm,sumo]' eclipse-sumo==1.28.0 sumolib==1.28.0 osmium
    python scripts/build_porto_adoption.py [--workdir DIR [--reuse]] [--seed 42] [--scale F]
                                           [--out DIR] [--check]
    python scripts/build_porto_adoption.py --check-only [--out DIR]

The scenario is the shipped Porto traffic's own simulation, cut to the adoption study's span:

1. Net: the SUMO net the shipped traffic of ``src/vpcro/data/porto.geojson`` was simulated on,
   built again the same way (``scripts/sumo_peak.py``'s ``network_and_demand`` with the main
   roads, options and seed of ``scripts/build_porto_network.py``). The build refuses to write
   a scenario whose net or demand differ from the ones recorded in the network's metadata
   (edges, junctions, length, signals, fringe, trips).
2. Trips: the same seeded ``randomTrips.py`` demand (05:30-10:30, 95,072 trips), keeping the
   trips that depart in ``BEGIN``-``END`` (a warm-up before the am-peak period 07:45-08:45),
   sorted by departure; ``--scale F`` keeps a seeded share F of them instead, and divides the
   mesoscopic headways by F so that capacity shrinks with the demand (both stated in
   ``scenario.json``). ``--workdir DIR --reuse`` takes the net and trips a build with
   ``--workdir DIR`` left there (rebuilding them takes about half an hour on 2 cores).
3. ``scenario.json``: the format of ``vpcro.study.adoption.scenario``, with the SUMO options
   that run it mesoscopically (``SUMO_OPTIONS``, why: "How SUMO runs it" in
   ``docs/adoption.md``), the sha256 of ``porto.geojson`` and the provenance.

Files are gzipped (level 9, no time stamp), so the same inputs give the same bytes; the folder
is written whole or not at all (temporary folder, then renamed). ``--check`` (after a build) and
``--check-only`` run the scenario once with SUMO and print the wall and CPU time, the vehicles
inserted and arrived, the teleports, and the am-peak classes of ``porto.geojson``'s segments
from the simulated speeds, beside the shipped period's. SUMO is needed only here and by the
adoption study itself, never by the rest of vpcro.
"""

from __future__ import annotations

import argparse
import datetime as dt
import gzip
import hashlib
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))

import build_porto_network as porto  # noqa: E402  (sibling build modules)
from sumo_peak import (  # noqa: E402
    _binary,
    _env,
    class_shares,
    clock_seconds,
    edgedata_additional,
    network_and_demand,
    network_stats,
    read_statistics,
    versions,
)

from vpcro.core.network import KM_PER_MILE  # noqa: E402
from vpcro.formats.geojson import load_network_document  # noqa: E402
from vpcro.formats.osm import ATTRIBUTION, LICENCE  # noqa: E402
from vpcro.formats.traffic_data import apply_traffic, parse_period, read_sumo_edgedata  # noqa: E402

DATA = REPO / "src" / "vpcro" / "data"
OUT = DATA / "porto-sumo"
NETWORK = DATA / "porto.geojson"
NAME = "Porto main roads, simulated weekday morning"

#: Simulated clock span: a warm-up before the am-peak period, which ends the span.
BEGIN, END, PERIOD, BIN_MINUTES = "07:00", "08:45", "am-peak", 15

#: How SUMO runs the scenario (besides the net, trips, outputs, begin and end the study gives
#: it): mesoscopic queues per edge segment instead of car following, which is what makes five
#: adoption levels of several iterations fit in half an hour; CCH for the fastest routes SUMO
#: gives the trips when they depart (the same shortest paths as the default Dijkstra, about a
#: hundred times faster on this net). Why each: "How SUMO runs it" in docs/adoption.md. The
#: seed and the step log are the study's to set (``RUN_OPTIONS`` here).
SUMO_OPTIONS: tuple[str, ...] = (
    "--mesosim", "true",
    "--meso-junction-control", "true",            # right of way and signals at junctions
    "--routing-algorithm", "CCH",
    "--device.rerouting.adaptation-interval", "10",  # the default 180 s travel-time average,
    "--device.rerouting.adaptation-steps", "18",     # updated every 10 s instead of every 1 s
    "--time-to-teleport", "300",
    "--threads", "1",
    "--no-warnings", "true",
    "--duration-log.statistics", "true",
)
#: SUMO's default mesoscopic headways (s): free-free, free-jam, jam-free, jam-jam.
MESO_HEADWAYS = {"--meso-tauff": 1.13, "--meso-taufj": 1.13, "--meso-taujf": 1.73,
                 "--meso-taujj": 1.4}
#: The headways used are SUMO's times this factor (capacity divided by it): calibrated so that
#: the am-peak of the whole demand is about as congested as the shipped microscopic run's (with
#: SUMO's own headways the queue model hardly congests, docs/adoption.md).
HEADWAY_FACTOR = 3.0


#: What a run of ``--check`` adds, as the study does: its seed, and no step log.
RUN_OPTIONS = ("--no-step-log", "true")


def sumo_options(scale: float) -> list[str]:
    """``SUMO_OPTIONS`` with the headways: SUMO's times ``HEADWAY_FACTOR``, and for a demand
    scaled by ``scale`` < 1 divided by it too, so that each road's capacity shrinks with the
    demand (the usual scaled simulation: the same congestion from fewer vehicles)."""
    opts = list(SUMO_OPTIONS)
    for key, tau in MESO_HEADWAYS.items():
        opts += [key, f"{tau * HEADWAY_FACTOR / scale:.4g}"]
    return opts


#: What the rebuilt net and demand must be (``porto.geojson``'s ``metadata``).
NET_KEYS = ("edges", "junctions", "edge_km", "traffic_lights", "signalized_by_tls_set",
            "fringe_junctions")


def sha256(path: Path) -> str:
    """SHA-256 of a file, hex."""
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def shipped_metadata() -> dict[str, Any]:
    """``porto.geojson``'s metadata (its SUMO net's size, its demand, its period shares)."""
    return json.loads(NETWORK.read_text(encoding="utf-8"))["metadata"]


def same_as_shipped(stats: dict[str, Any], summary: dict[str, Any]) -> None:
    """Exit unless the net's size (``network_stats``) and the demand's counts
    (``trips_summary``) are what ``porto.geojson`` records of its traffic's simulation."""
    meta = shipped_metadata()
    want = meta["traffic_simulation"]["sumo_network"]
    diff = [f"{k} {stats[k]} (shipped {want[k]})" for k in NET_KEYS if stats[k] != want[k]]
    for key in ("trips", "from_fringe_share", "to_fringe_share", "through_share"):
        if summary[key] != meta["traffic_demand"][key]:
            diff.append(f"{key} {summary[key]} (shipped {meta['traffic_demand'][key]})")
    if diff:
        sys.exit("the rebuilt SUMO net or demand is not the shipped traffic's: " + "; ".join(diff))


def rebuild_simulation_inputs(work: Path, seed: int) -> dict[str, Any]:
    """The shipped traffic's SUMO net and validated trips, built again in ``work``; exits when
    they differ from what ``porto.geojson`` records of them."""
    prep = network_and_demand(
        porto.PBF, work, bbox=None, seed=seed, begin=porto.BEGIN, end=porto.END,
        bin_minutes=porto.BIN_MINUTES, peak_rate_vph=porto.PEAK_RATE_VPH, profile=porto.PROFILE,
        warmup_minutes=porto.WARMUP_MINUTES, origin_fringe_share=porto.ORIGIN_FRINGE_SHARE,
        destination_fringe_share=porto.DESTINATION_FRINGE_SHARE,
        min_distance=porto.MIN_DISTANCE_M, road_types=porto.MAIN_ROADS)
    got = network_stats(prep)
    if seed == shipped_metadata()["traffic_demand"]["seed"]:
        same_as_shipped(got, prep["summary"])
    prep["network_stats"] = got
    facts = {"network_stats": got, "summary": prep["summary"]}
    (work / "inputs.json").write_text(json.dumps(facts, indent=1, default=str) + "\n")
    return prep


def reuse_simulation_inputs(work: Path) -> dict[str, Any]:
    """The net and trips an earlier build left in ``work`` (``--workdir``), with the facts it
    checked (``inputs.json``), instead of building them again (about half an hour on 2 cores,
    most of it ``randomTrips.py --validate``)."""
    try:
        facts = json.loads((work / "inputs.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        sys.exit(f"{work}: no inputs.json of an earlier build ({exc})")
    for name in ("network.net.xml", "trips.xml"):
        if not (work / name).is_file():
            sys.exit(f"{work}: no {name} of an earlier build")
    same_as_shipped(facts["network_stats"], facts["summary"])
    return {"net": work / "network.net.xml", "trips": work / "trips.xml", **facts}


def span_trips(trips_xml: Path, begin_s: int, end_s: int, *, scale: float,
               seed: int) -> list[dict[str, str]]:
    """The trips of ``trips_xml`` departing in [begin_s, end_s), sorted by departure (then id);
    with ``scale`` < 1 a seeded share of them (each kept with that probability, in file order)."""
    import numpy as np

    # randomTrips' vehicle type is a passenger vClass and nothing else: SUMO's default car, so
    # the trips go without it (and the study's own route files need no vType).
    root = ET.parse(trips_xml).getroot()
    for vtype in root.iter("vType"):
        if {k: v for k, v in vtype.attrib.items() if k != "id"} != {"vClass": "passenger"}:
            sys.exit(f"{trips_xml}: vehicle type {vtype.attrib} is not a plain passenger car")
    trips = [{k: v for k, v in t.attrib.items() if k != "type"} for t in root.iter("trip")]
    keep = [t for t in trips if begin_s <= float(t["depart"]) < end_s]
    if scale < 1.0:
        draw = np.random.default_rng(seed).random(len(keep))
        keep = [t for t, u in zip(keep, draw) if u < scale]
    keep.sort(key=lambda t: (float(t["depart"]), t["id"]))
    return keep


def trips_document(trips: list[dict[str, str]]) -> bytes:
    """``<routes>`` of ``<trip>`` elements, one a line, attributes in a fixed order."""
    order = ("id", "depart", "from", "to")
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', "<routes>"]
    for t in trips:
        attrs = [k for k in order if k in t] + sorted(k for k in t if k not in order)
        lines.append("    <trip " + " ".join(f'{k}="{t[k]}"' for k in attrs) + "/>")
    lines.append("</routes>")
    return ("\n".join(lines) + "\n").encode()


def write_gzip(data: bytes, path: Path) -> None:
    """``data`` gzipped at level 9 with no name or time stamp (same data, same bytes)."""
    with open(path, "wb") as raw, gzip.GzipFile(filename="", mode="wb", compresslevel=9,
                                                fileobj=raw, mtime=0) as gz:
        gz.write(data)


def mapping_coverage(sumo_net: Path) -> dict[str, Any]:
    """How many SUMO edges match a segment of ``porto.geojson`` and how many segments get an
    edge, by ``read_sumo_edgedata``'s own matching (fed one bin in which every edge has data)."""
    import sumolib

    edges = [e.getID() for e in sumolib.net.readNet(str(sumo_net), withInternal=False).getEdges()]
    _, net = load_network_document(NETWORK)
    with tempfile.TemporaryDirectory() as tmp:
        probe = Path(tmp) / "every-edge.xml"
        probe.write_text('<meandata>\n<interval begin="0" end="900" id="probe">\n'
                         + "".join(f'<edge id="{e}" sampledSeconds="1" speed="10"/>\n'
                                   for e in edges)
                         + "</interval>\n</meandata>\n")
        obs = read_sumo_edgedata(probe, sumo_net, net)
    segments = len(obs.by_segment)
    seg_km = KM_PER_MILE * sum(float(net.length_mi[s]) for s in obs.by_segment)
    total_km = KM_PER_MILE * float(net.length_mi.sum())
    return {"sumo_edges": len(edges), "sumo_edges_matched": len(edges) - obs.unmatched,
            "segments": int(net.n_segments), "segments_matched": segments,
            "segment_km_matched": round(seg_km, 1), "segment_km": round(total_km, 1)}


def scenario_document(*, trips: int, seed: int, scale: float, sumo_version: str,
                      coverage: dict[str, Any], span_note: str) -> dict[str, Any]:
    """``scenario.json``: what the adoption study reads (see ``vpcro.study.adoption``)."""
    meta = shipped_metadata()
    demand = meta["traffic_demand"]
    scaled = "" if scale == 1.0 else (f"; scaled: a seeded {scale:g} of those trips kept "
                                      f"(--scale {scale:g})")
    return {
        "format": "vpcro-sumo-scenario", "version": 1, "name": NAME,
        "network": NETWORK.name, "network_sha256": sha256(NETWORK),
        "sumo_net": "net.xml.gz", "trips": "trips.xml.gz",
        "begin": BEGIN, "end": END, "period": PERIOD, "bin_minutes": BIN_MINUTES, "seed": seed,
        "sumo_version": sumo_version, "sumo_options": sumo_options(scale),
        "trips_count": trips, "scale": scale, "modelled": True,
        "provenance": {
            "source": meta["source"],
            "licence": f"{LICENCE}; {ATTRIBUTION}; the net and trips are derived databases "
                       "under the same licence",
            "derived": (
                "net: the SUMO net the shipped traffic of porto.geojson was simulated on, built "
                "again by scripts/sumo_peak.py network_and_demand with the main roads "
                f"({', '.join(porto.MAIN_ROADS)}) and seed {seed}: "
                f"{coverage['sumo_edges_matched']} of its {coverage['sumo_edges']} edges match "
                f"a segment of porto.geojson, {coverage['segments_matched']} of its "
                f"{coverage['segments']} segments have an edge; trips: SIMULATED demand, not "
                f"measured: the same seeded randomTrips.py demand ({demand['trips']} trips, "
                f"{demand['peak_rate_vph']:g} trips/h at the peak, {porto.WARMUP_MINUTES} min "
                f"warm-up before {porto.BEGIN}, to {porto.END}), {span_note}{scaled}"),
            "built_by": "scripts/build_porto_adoption.py",
            "built": dt.date.today().isoformat(),
        },
    }


def write_scenario(out: Path, files: dict[str, bytes | Path]) -> None:
    """Write the folder whole (a temporary folder beside it, then renamed); refuses to replace
    a folder that is not a scenario this script wrote."""
    if out.exists():
        old = out / "scenario.json"
        try:
            ok = json.loads(old.read_text(encoding="utf-8"))["format"] == "vpcro-sumo-scenario"
        except (OSError, ValueError, KeyError, TypeError):
            ok = False
        if not ok:
            sys.exit(f"{out}: exists and is not a vpcro SUMO scenario; not replacing it")
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        for name, data in files.items():
            if isinstance(data, Path):
                write_gzip(data.read_bytes(), tmp / name)
            elif name.endswith(".gz"):
                write_gzip(data, tmp / name)
            else:
                (tmp / name).write_bytes(data)
        tmp.chmod(0o755)
        if out.exists():
            old = out.with_name(f".{out.name}.old")
            shutil.rmtree(old, ignore_errors=True)
            out.replace(old)
            tmp.replace(out)
            shutil.rmtree(old)
        else:
            tmp.replace(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def build(args: argparse.Namespace) -> None:
    """Rebuild the net and demand, cut the trips to the span, write the folder."""
    found = versions(check=True)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        work = args.workdir or Path(tmp)
        prep = (reuse_simulation_inputs(args.workdir) if args.reuse
                else rebuild_simulation_inputs(work, args.seed))
        b, e = clock_seconds(BEGIN), clock_seconds(END)
        trips = span_trips(prep["trips"], b, e, scale=args.scale, seed=args.seed)
        print(f"net {json.dumps(prep['network_stats'])}")
        print(f"demand: {prep['summary']['trips']} trips; {len(trips)} depart in "
              f"{BEGIN}-{END}{'' if args.scale == 1 else f' (scale {args.scale:g})'}")
        coverage = mapping_coverage(prep["net"])
        print(f"mapping: {coverage['sumo_edges_matched']} of {coverage['sumo_edges']} SUMO edges "
              f"match a segment; {coverage['segments_matched']} of {coverage['segments']} "
              f"segments ({coverage['segment_km_matched']} of {coverage['segment_km']} km) have "
              "an edge")
        note = (f"the {len(trips)} trips departing {BEGIN}-{END} (each trip's departure, origin "
                "and destination edge as drawn), sorted by departure")
        doc = scenario_document(trips=len(trips), seed=args.seed, scale=args.scale,
                                sumo_version=found["sumo"], coverage=coverage, span_note=note)
        doc["provenance"]["mapping"] = coverage
        text = (json.dumps(doc, indent=1, ensure_ascii=False) + "\n").encode()
        write_scenario(args.out, {"scenario.json": text, "net.xml.gz": prep["net"],
                                  "trips.xml.gz": trips_document(trips)})
    size = sum(p.stat().st_size for p in args.out.iterdir())
    print(f"wrote {args.out} ({size / 1e6:.2f} MB: "
          + ", ".join(f"{p.name} {p.stat().st_size / 1e6:.2f} MB" for p in sorted(args.out.iterdir()))
          + f") in {time.perf_counter() - t0:.0f} s")


# --------------------------------------------------------------------------------------------
# --check: one simulation of the scenario


def sumo_run_command(folder: Path, scenario: dict[str, Any], work: Path, *,
                     options: list[str] | None = None) -> list[str]:
    """The sumo call for one run of the scenario in ``work`` (edge data per bin, statistics)."""
    b, e = clock_seconds(scenario["begin"]), clock_seconds(scenario["end"])
    add = work / "edgedata.add.xml"
    edgedata_additional(add, begin=b, end=e, bin_s=60 * scenario["bin_minutes"],
                        out="edgedata.xml")
    return [_binary("sumo"), "--net-file", str(folder / scenario["sumo_net"]),
            "--route-files", str(folder / scenario["trips"]),
            "--additional-files", add.name, "--begin", str(b), "--end", str(e),
            "--statistic-output", "statistics.xml", "--seed", str(scenario["seed"]),
            *RUN_OPTIONS, *(scenario["sumo_options"] if options is None else options)]


def run_once(folder: Path, work: Path, *, options: list[str] | None = None) -> dict[str, Any]:
    """Run the scenario once in ``work``; its wall and CPU seconds, statistics and edge data."""
    scenario = json.loads((folder / "scenario.json").read_text(encoding="utf-8"))
    work.mkdir(parents=True, exist_ok=True)
    cmd = sumo_run_command(folder, scenario, work, options=options)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    with open(work / "sumo.log", "w") as log:
        proc = subprocess.run(cmd, cwd=work, stdout=log, stderr=subprocess.STDOUT, env=_env())
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode:
        tail = (work / "sumo.log").read_text(errors="replace").splitlines()[-10:]
        sys.exit("sumo failed:\n" + "\n".join(tail))
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    stats = read_statistics(work / "statistics.xml")
    return {"scenario": scenario, "wall_s": round(wall, 1), "cpu_s": round(cpu, 1),
            "max_rss_mb": round(after.ru_maxrss / 1024), "stats": stats,
            "edgedata": work / "edgedata.xml", "command": cmd}


def period_shares(folder: Path, edgedata: Path, period: str) -> dict[str, dict[str, float]]:
    """Share of ``porto.geojson``'s road length by class in ``period``: classed from the run's
    edge data exactly as the shipped periods were (``traffic apply``: mean speed over the
    period's bins against free flow, unused segments low), beside the shipped shares."""
    scenario = json.loads((folder / "scenario.json").read_text(encoding="utf-8"))
    doc, net = load_network_document(NETWORK)
    spec = next(p for p in doc["metadata"]["traffic_periods"] if p["name"] == period)
    obs = read_sumo_edgedata(edgedata, folder / scenario["sumo_net"], net)
    new, _ = apply_traffic(doc, net, obs, period=parse_period(f"{spec['begin']}-{spec['end']}"),
                           default_class="low")
    return {"simulated": porto.shares_by_period(new)[period],
            "shipped": doc["metadata"]["traffic_shares_by_period"][period]}


def check(folder: Path, work: Path, options: list[str] | None = None) -> dict[str, Any]:
    """One run of the scenario, printed: time, vehicles, teleports, class shares."""
    run = run_once(folder, work, options=options)
    s, sc = run["stats"], run["scenario"]
    print(f"sumo {versions(check=False)['sumo']} (the scenario was built with "
          f"{sc['sumo_version']}): {' '.join(options or sc['sumo_options'])}")
    print(f"one simulation {sc['begin']}-{sc['end']} of {sc['trips_count']} trips: wall "
          f"{run['wall_s']:.1f} s, CPU {run['cpu_s']:.1f} s (load average "
          f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} cores), peak memory of sumo "
          f"{run['max_rss_mb']} MB")
    print(f"inserted {s['inserted']} of {s['loaded']}, arrived {s['arrived']}, running at end "
          f"{s['running_at_end']}, waiting to insert {s['waiting_to_insert_at_end']}, "
          f"teleports {s['teleports']} (jam {s['teleports_jam']}); arrived trips "
          f"{s['arrived_mean_route_m'] / 1000:.1f} km at {s['arrived_mean_speed_mps'] * 3.6:.0f}"
          f" km/h, time loss {s['arrived_mean_time_loss_s']:.0f} s")
    print("SUMO edge length by class (v / v_limit), per bin:")
    for r in class_shares(folder / sc["sumo_net"], run["edgedata"]):
        print(f"  {r['begin']}-{r['end']}  low {r['low']:6.1%}  average {r['average']:6.1%}  "
              f"heavy {r['heavy']:6.1%}")
    shares = period_shares(folder, run["edgedata"], sc["period"])
    print(f"{sc['period']} classes of the network's road length (low / average / heavy):")
    for k in ("simulated", "shipped"):
        v = shares[k]
        print(f"  {k:9}  {v['low']:6.1%} {v['average']:6.1%} {v['heavy']:6.1%}")
    run["shares"] = shares
    return run


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workdir", type=Path, default=None,
                        help="keep the intermediate files here")
    parser.add_argument("--seed", type=int, default=42)
    parser.add_argument("--scale", type=float, default=1.0,
                        help="share of the span's trips to keep, seeded (default: all)")
    parser.add_argument("--out", type=Path, default=OUT, help="scenario folder to write")
    parser.add_argument("--reuse", action="store_true",
                        help="take the net and trips an earlier build left in --workdir")
    parser.add_argument("--check", action="store_true",
                        help="after the build, run the scenario once with SUMO and report")
    parser.add_argument("--check-only", action="store_true",
                        help="run the existing scenario (--out) once and report; no build")
    args = parser.parse_args(argv)
    if args.reuse and args.workdir is None:
        parser.error("--reuse needs --workdir")
    if not 0 < args.scale <= 1:
        parser.error(f"--scale must be in (0, 1], got {args.scale:g}")
    if not args.check_only:
        digest = sha256(porto.PBF)
        if digest != porto.PBF_SHA256:
            sys.exit(f"{porto.PBF}: sha256 {digest}, expected {porto.PBF_SHA256}")
        build(args)
    if args.check or args.check_only:
        with tempfile.TemporaryDirectory() as tmp:
            check(args.out, (args.workdir or Path(tmp)) / "check")


if __name__ == "__main__":
    main()
