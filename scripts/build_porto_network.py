"""Build vpcro's Porto network, ``src/vpcro/data/porto.geojson``, in one command.

    pip install -e '.[osm,sumo]' eclipse-sumo==1.28.0 sumolib==1.28.0 osmium==4.3.2
    python scripts/build_porto_network.py [--workdir DIR] [--seed 42] [--peak-rate VPH]

1. Roads: the Porto metropolitan-area OpenStreetMap extract committed as
   ``data/osm/porto_portugal.osm.pbf`` (provenance, sha256 and licence in ``data/osm/README.md``;
   OSM data © OpenStreetMap contributors, ODbL 1.0), main roads only: ``MAIN_ROADS`` = motorway,
   trunk, primary and their links. With ``vpcro network import-osm --roads main`` when the
   installed vpcro has that option; otherwise the script first copies the main-road ways (and
   the nodes and turn restrictions they use) to OSM XML with ``sumo_peak.extract_osm_xml`` and
   imports that file with plain ``vpcro network import-osm``: the same roads, split at the same
   junctions (junctions with minor roads are not junctions of the main-road network). Either
   way the largest strongly connected component is kept.
2. Traffic: there is no measured traffic data offline, so SUMO simulates a weekday morning,
   06:00-10:30 (30 min warm-up from 05:30), on the same main-road classes
   (``scripts/sumo_peak.py``'s ``simulate_peak`` with ``road_types=MAIN_ROADS``), writing
   15-minute edge data. The demand (``PEAK_RATE_VPH``, ``PROFILE``, origin/destination shares,
   minimum trip length) and why: "Porto" in ``docs/traffic-simulation.md``.
3. ``vpcro traffic apply`` classes each segment, for each period of ``PERIODS``, by its simulated
   mean speed over the period's bins against its free-flow speed (ratio >= 0.75 low, >= 0.5
   average, else heavy, as for Helsinki); segments no simulated vehicle used in a period are
   free-flowing (``--default-class low``). With ``traffic apply --as-period NAME`` when the
   installed vpcro has it; otherwise once per period into temporary files, merged here. The
   result: ``metadata.traffic_periods`` (first = default), each segment's
   ``traffic_by_period`` = {period: class} and plain ``traffic`` = the default period's class.
4. The provenance (source, licence, versions, date, seed, demand, that the traffic is
   SIMULATED) goes into the file's ``metadata``; ``vpcro network info`` prints it.
   Coordinates are rounded to 6 decimals (about 0.1 m) and lengths to 0.1 m to keep the file
   small.

5. Tolls: the import flags the segments of ways tagged ``toll=yes`` (or ``toll:motorcar=yes``)
   as ``toll: true``, and the file's ``metadata.toll_rate`` is ``TOLL_RATE_USD_PER_MI``, the
   rate a driver's routes on Porto are priced at by default (its source: ``TOLL_RATE_SOURCE``).
6. Turn lists: each segment's ``ref`` (the road's number, ``A 28``, "" for none) and ``junction``
   (on roundabouts), and ``metadata.units`` = ``UNITS`` (Portugal signs kilometres).

``--traffic-from FILE`` (a file this script built) skips SUMO: the roads are imported again and
FILE's segments are kept as they are, in their order, with their geometry, traffic and every
other property; each only gains what the import has and FILE lacks (``ADDED``: ``ref``,
``junction``), from the import's segments along it (matched by OSM nodes), and the metadata
gains ``units``. Every segment must be made up of the import's segments with the same road
class, speed, direction, toll, ways, name and geometry, else the build stops. Where the import
splits one of FILE's segments (it has split at a change of name or ref since FILE was built,
when the names of one segment's ways were joined with "; "), the segment stays one and its
refs are joined the same way (each of a tag's own "IC 1;IC 23" once). So the segments'
indices stay those of the SUMO-simulated build, and the file differs from FILE only by the
added keys (``scripts/compare_networks.py`` prints the differences; the build checks them).
With ``--resegment`` the import's segments are taken instead, each with the traffic of the
segment of FILE it is part of: how the tolls were added to the shipped file.

SUMO is needed only here, never by vpcro at run time. Same versions and seed give the same file
apart from its ``built`` date. The build takes about two hours on 2 cores (almost all of it in
sumo, which slows down as the queues of the peak form).
"""

from __future__ import annotations

import argparse
import datetime as dt
import hashlib
import json
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))

import compare_networks  # noqa: E402  (sibling build modules)
import keep_segments  # noqa: E402
from build_tools import check_versions, vpcro  # noqa: E402
from sumo_peak import extract_osm_xml, simulate_peak  # noqa: E402

from vpcro.formats.osm import ATTRIBUTION, LICENCE  # noqa: E402
from vpcro.formats.traffic_data import DEFAULT_THRESHOLDS  # noqa: E402

PBF = REPO / "data" / "osm" / "porto_portugal.osm.pbf"
PBF_SHA256 = "b7837d7fc28e34e05bb1add10ccd9ef8e590049c01f9915bb4bcd3066311cd7f"
OUT = REPO / "src" / "vpcro" / "data" / "porto.geojson"
MAX_BYTES = 5_000_000
PINNED = {"eclipse-sumo": "1.28.0", "sumolib": "1.28.0", "osmium": "4.3.2"}

#: OSM ``highway`` classes kept, by the import and by the simulation alike.
MAIN_ROADS: tuple[str, ...] = ("motorway", "motorway_link", "trunk", "trunk_link",
                               "primary", "primary_link")

#: Simulated span (edge data), bin length and warm-up before ``BEGIN``.
BEGIN, END, BIN_MINUTES, WARMUP_MINUTES = "06:00", "10:30", 15, 30

#: Trips per hour at profile factor 1.0 (the one number calibrated, see the docs).
PEAK_RATE_VPH = 30000.0
#: Demand profile over the morning: (clock time, factor of the peak rate), linear in between.
PROFILE: tuple[tuple[str, float], ...] = (
    ("06:00", 0.35), ("06:30", 0.50), ("07:00", 0.65), ("07:30", 0.85), ("07:45", 0.95),
    ("08:00", 1.00), ("08:30", 1.00), ("08:45", 0.85), ("09:00", 0.70), ("09:30", 0.50),
    ("10:00", 0.40), ("10:30", 0.40))
ORIGIN_FRINGE_SHARE = 0.30        # trips entering where the extract cuts a main road
DESTINATION_FRINGE_SHARE = 0.15   # trips leaving the extract
MIN_DISTANCE_M = 2000.0           # shorter trips would hardly use the main roads
#: Share of vehicles rerouting on current travel times while driving. Helsinki uses 0.5; on
#: this network SUMO's periodic rerouting of thousands of long trips is most of the run time,
#: so vehicles keep the fastest route chosen when they depart.
REROUTING_PROBABILITY = 0.0

#: Porto's tolled motorways (A41, A7, A4, A3, A32, A42, A28, A1) are tolled by distance: a car
#: paid 22.15 EUR for Lisbon-Faro on the A2 in 2019 (ZDF), about 240 km, so 0.0923 EUR/km;
#: at the ECB's 2019 average reference rate, 1.1195 USD per EUR, that is 0.1033 $/km, 0.166 $/mi.
TOLL_RATE_USD_PER_MI = 0.166
TOLL_RATE_SOURCE = ("Portuguese motorway tolls for a car (class 1): Lisbon-Faro on the A2 cost "
                    "22.15 EUR in 2019 as ZDF reported, about 240 km (0.0923 EUR/km); at the "
                    "ECB's 2019 average of 1.1195 USD/EUR, 0.166 $/mi")

#: How the turn lists of Porto give distances unless asked otherwise, and why.
UNITS = "metric"
UNITS_SOURCE = "Portugal signs distances in kilometres and speeds in km/h"

#: Traffic periods (first = default); each is classed on the mean speed over its 15-min bins.
PERIODS: tuple[dict[str, str], ...] = (
    {"name": "am-peak", "begin": "07:45", "end": "08:45",
     "description": "weekday morning peak hour (simulated)"},
    {"name": "early-morning", "begin": "06:00", "end": "06:45",
     "description": "early weekday morning, before the commute builds up (simulated)"},
    {"name": "off-peak", "begin": "09:45", "end": "10:30",
     "description": "weekday late morning, after the peak (simulated)"},
)


def has_option(command: list[str], option: str) -> bool:
    """Whether ``vpcro COMMAND --help`` lists ``option``."""
    return option in vpcro(*command, "--help")


def import_main_roads(work: Path) -> tuple[Path, str]:
    """The main-road network of the extract; returns its path and how it was imported."""
    roads = work / "porto-roads.geojson"
    if has_option(["network", "import-osm"], "--roads"):
        units = (["--units", UNITS] if has_option(["network", "import-osm"], "--units")
                 else [])
        print(vpcro("network", "import-osm", str(PBF), "--roads", "main", *units,
                    "-o", str(roads)), end="")
        return roads, "vpcro network import-osm --roads main"
    # Fallback: the installed vpcro imports every drivable class; give it the main roads only.
    osm_xml = work / "porto-main-roads.osm"
    counts, _ = extract_osm_xml(PBF, osm_xml, bbox=None, road_types=MAIN_ROADS)
    print(f"main-road ways copied to {osm_xml.name}: {counts['ways']} ways, {counts['nodes']} "
          f"nodes, {counts['restrictions']} restrictions")
    print(vpcro("network", "import-osm", str(osm_xml), "-o", str(roads)), end="")
    return roads, ("vpcro network import-osm on the main-road ways of the extract (copied to OSM "
                   "XML with scripts/sumo_peak.py extract_osm_xml)")


def apply_periods(roads: Path, sim: dict, work: Path) -> tuple[dict, str]:
    """Class every segment for every period; returns the merged document and the method."""
    common = ["--sumo-net", str(sim["net"]), "--default-class", "low"]
    if has_option(["traffic", "apply"], "--as-period"):
        current = roads
        for k, p in enumerate(PERIODS):
            out = work / f"porto-traffic-{k}.geojson"
            print(vpcro("traffic", "apply", str(current), str(sim["edgedata"]), *common,
                        "--period", f"{p['begin']}-{p['end']}", "--as-period", p["name"],
                        "--period-description", p["description"], "-o", str(out)), end="")
            current = out
        doc = json.loads(current.read_text(encoding="utf-8"))
        method = "vpcro traffic apply --as-period, once per period"
    else:
        docs = []
        for k, p in enumerate(PERIODS):
            out = work / f"porto-traffic-{p['name']}.geojson"
            print(f"[{p['name']}] ", end="")
            print(vpcro("traffic", "apply", str(roads), str(sim["edgedata"]), *common,
                        "--period", f"{p['begin']}-{p['end']}", "-o", str(out)), end="")
            docs.append(json.loads(out.read_text(encoding="utf-8")))
        doc = merge_periods(docs)
        method = ("vpcro traffic apply once per period into separate files, classes merged by "
                  "scripts/build_porto_network.py")
    # The period list and the default class are set here in every case (the format).
    doc["metadata"]["traffic_periods"] = [dict(p) for p in PERIODS]
    default = PERIODS[0]["name"]
    for f in doc["features"]:
        props = f["properties"]
        if "from" in props and default in props.get("traffic_by_period", {}):
            props["traffic"] = props["traffic_by_period"][default]
    return doc, method


def merge_periods(docs: list[dict]) -> dict:
    """One document from the per-period ``traffic apply`` outputs (same input, same order)."""
    base = docs[0]
    for other in docs[1:]:
        if len(other["features"]) != len(base["features"]):
            sys.exit("traffic apply outputs differ in their features")
    for i, f in enumerate(base["features"]):
        props = f["properties"]
        if "from" not in props:
            continue
        by_class, by_speed = {}, {}
        for p, d in zip(PERIODS, docs):
            q = d["features"][i]["properties"]
            if (q["from"], q["to"], q["osm_node_ids"]) != (props["from"], props["to"],
                                                           props["osm_node_ids"]):
                sys.exit(f"feature {i} differs between the traffic apply outputs")
            by_class[p["name"]] = q["traffic"]
            speed = q.get("observed_speed_kph")
            by_speed[p["name"]] = round(speed, 1) if speed is not None else None
        props["traffic_by_period"] = by_class
        props["observed_kph_by_period"] = by_speed
    meta = base["metadata"]
    meta["traffic_data"] = {p["name"]: d["metadata"].get("traffic_data")
                            for p, d in zip(PERIODS, docs)}
    return base


def compact(doc: dict) -> None:
    """Round coordinates to 6 decimals, lengths to 0.1 m and speeds to 0.1 km/h in place."""
    for f in doc["features"]:
        g = f["geometry"]
        if g["type"] == "Point":
            g["coordinates"] = [round(c, 6) for c in g["coordinates"]]
        else:
            g["coordinates"] = [[round(x, 6), round(y, 6)] for x, y in g["coordinates"]]
        props = f["properties"]
        if "length_m" in props:
            props["length_m"] = max(round(props["length_m"], 1), 0.1)
        for key in ("observed_speed_kph",):
            if isinstance(props.get(key), float):
                props[key] = round(props[key], 1)
        if isinstance(props.get("speed_ratio"), float):
            props["speed_ratio"] = round(props["speed_ratio"], 3)
        if isinstance(props.get("observed_kph_by_bin"), dict):
            props["observed_kph_by_bin"] = {k: (round(v, 1) if isinstance(v, float) else v)
                                            for k, v in props["observed_kph_by_bin"].items()}


#: What the import writes of a segment: everything else is the traffic, carried over.
IMPORTED = ("from", "to", "length_m", "traffic", "oneway", "two_way_road", "highway", "name",
            "osm_way_ids", "osm_node_ids", "free_flow_kph", "free_flow_source", "toll")


def carry_traffic(doc: dict, built: dict) -> int:
    """Give each segment of ``doc`` (a fresh import) the traffic of the segment of ``built`` (a
    file this script built from the same extract) it is part of, matched by its first pair of
    consecutive OSM nodes; returns how many segments matched none (they keep the import's)."""
    by_pair = {}
    for f in built["features"]:
        props = f["properties"]
        if "from" in props:
            ids = props["osm_node_ids"]
            for pair in zip(ids[:-1], ids[1:]):
                by_pair[pair] = props
    missing = 0
    for f in doc["features"]:
        props = f["properties"]
        if "from" not in props:
            continue
        ids = props["osm_node_ids"]
        old = by_pair.get((ids[0], ids[1]))
        if old is None or any(by_pair.get(p) is not old for p in zip(ids[:-1], ids[1:])):
            missing += 1
            continue
        props.update({k: v for k, v in old.items() if k not in IMPORTED})
        props["traffic"] = old["traffic"]
    return missing


def shares_by_period(doc: dict) -> dict[str, dict[str, float]]:
    """Share of road length (directed segments) in each class, per period."""
    out = {}
    segs = [f["properties"] for f in doc["features"] if "from" in f["properties"]]
    total = sum(s["length_m"] for s in segs)
    for p in PERIODS:
        acc: Counter = Counter()
        for s in segs:
            acc[s.get("traffic_by_period", {}).get(p["name"], s["traffic"])] += s["length_m"]
        out[p["name"]] = {c: round(acc[c] / total, 3) for c in ("low", "average", "heavy")}
    return out


def add_toll_metadata(meta: dict) -> None:
    """Say where the tolls come from, and the rate a driver's routes are priced at."""
    meta["toll_rate"] = {"usd_per_mi": TOLL_RATE_USD_PER_MI, "source": TOLL_RATE_SOURCE}


def add_units_metadata(meta: dict) -> None:
    """The units of the network's turn lists, and why."""
    meta["units"] = UNITS
    meta["units_source"] = UNITS_SOURCE


def rebuild_roads(traffic_from: Path, output: Path, workdir: Path | None,
                  resegment: bool = False) -> None:
    """The roads imported again (``import_main_roads``) onto the segments of ``traffic_from``
    (``keep_segments.rebuild``), or with ``resegment`` the import's segments with the traffic
    of ``traffic_from`` carried over (``carry_traffic``); written to ``output``."""
    built = json.loads(traffic_from.read_text(encoding="utf-8"))
    with tempfile.TemporaryDirectory() as tmp:
        work = workdir or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        roads, _ = import_main_roads(work)
        doc = json.loads(roads.read_text(encoding="utf-8"))
    if not resegment:
        text = keep_segments.rebuild(built, doc, traffic_from, output,
                                     {"units": UNITS, "units_source": UNITS_SOURCE},
                                     "build it again with SUMO, or --resegment")
        doc = built
    else:
        missing = carry_traffic(doc, built)
        if missing:
            sys.exit(f"{missing} segments of the import are not part of one segment of "
                     f"{traffic_from}: build it again with SUMO")
        compact(doc)
        meta = dict(built["metadata"])
        fresh = doc["metadata"]
        meta["import_report"] = fresh["import_report"]
        meta["imported_with"] = fresh["imported_with"]
        meta["tolls"] = (f"{fresh['tolls']}; roads imported again with them and each segment's "
                         f"simulated traffic carried over from the previous build (built "
                         f"{built['metadata'].get('built', '?')}), matched by OSM nodes")
        meta["traffic_shares_by_period"] = shares_by_period(doc)
        add_toll_metadata(meta)
        add_units_metadata(meta)
        doc["metadata"] = meta
        doc["features"].sort(key=lambda f: "from" in f["properties"])  # nodes first, as built
        text = keep_segments.write_document(doc, output)
    segs = [f["properties"] for f in doc["features"] if "from" in f["properties"]]
    print(f"wrote {output} ({len(text.encode()) / 1e6:.2f} MB, sha256 "
          f"{hashlib.sha256(text.encode()).hexdigest()}): "
          f"{sum('id' in f['properties'] for f in doc['features'])} nodes, {len(segs)} segments, "
          f"{sum(1 for s in segs if s.get('toll'))} tolled, "
          f"{sum(1 for s in segs if s.get('ref'))} with a ref")
    print(vpcro("network", "info", str(output)), end="")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workdir", type=Path, default=None)
    parser.add_argument("--seed", type=int, default=42)
    parser.add_argument("--peak-rate", type=float, default=PEAK_RATE_VPH,
                        help="trips per hour at the peak (default: %(default)g)")
    parser.add_argument("--rerouting", type=float, default=REROUTING_PROBABILITY,
                        help="share of vehicles rerouting while driving (default: %(default)g)")
    parser.add_argument("-o", "--output", type=Path, default=OUT)
    parser.add_argument("--traffic-from", type=Path, default=None, metavar="FILE",
                        help="re-import the roads onto the segments of FILE, a network this "
                             "script built, instead of simulating the traffic again: FILE's "
                             "segments kept, with what the import adds (ref, junction)")
    parser.add_argument("--resegment", action="store_true",
                        help="with --traffic-from: the import's segments instead, each with "
                             "the traffic of the segment of FILE it is part of")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    digest = hashlib.sha256(PBF.read_bytes()).hexdigest()
    if digest != PBF_SHA256:
        sys.exit(f"{PBF}: sha256 {digest}, expected {PBF_SHA256} (see data/osm/README.md)")
    if args.traffic_from is not None:
        rebuild_roads(args.traffic_from, args.output, args.workdir, args.resegment)
        print(f"build took {time.perf_counter() - t0:.0f} s")
        return
    versions = check_versions(PINNED)

    with tempfile.TemporaryDirectory() as tmp:
        work = args.workdir or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        roads, import_method = import_main_roads(work)
        sim = simulate_peak(PBF, work / "sumo", seed=args.seed, begin=BEGIN, end=END,
                            bin_minutes=BIN_MINUTES, warmup_minutes=WARMUP_MINUTES,
                            peak_rate_vph=args.peak_rate, profile=PROFILE,
                            origin_fringe_share=ORIGIN_FRINGE_SHARE,
                            destination_fringe_share=DESTINATION_FRINGE_SHARE,
                            min_distance=MIN_DISTANCE_M, road_types=MAIN_ROADS,
                            rerouting_probability=args.rerouting)
        s = sim["stats"]
        print(f"sumo: {sim['demand']['trips']} trips, {s['inserted']} inserted, {s['arrived']} "
              f"arrived, {s['teleports']} teleports, {s['collisions']} collisions; "
              f"seconds {json.dumps(s['seconds'])}")
        for r in s["bins"]:
            print(f"  {r['begin']}-{r['end']} SUMO edges: low {r['low']:.1%} average "
                  f"{r['average']:.1%} heavy {r['heavy']:.1%} (unused {r['empty']:.1%})")
        doc, apply_method = apply_periods(roads, sim, work)
        sim_stats = {k: s[k] for k in ("inserted", "arrived", "running_at_end",
                                       "waiting_to_insert_at_end", "teleports", "collisions",
                                       "arrived_mean_route_m", "arrived_mean_speed_mps",
                                       "arrived_mean_time_loss_s")}
        sim_network = {k: v for k, v in s["network"].items() if k != "osm_xml"}

    compact(doc)
    shares = shares_by_period(doc)
    thresholds = (f">= {DEFAULT_THRESHOLDS[0]:g} low, >= {DEFAULT_THRESHOLDS[1]:g} average, "
                  "else heavy")
    meta = doc["metadata"]
    meta.update({
        "name": "Porto metropolitan area main roads (OpenStreetMap, simulated weekday morning "
                "traffic)",
        "description": "Motorway, trunk and primary roads (with their links) of the Porto "
                       "metropolitan area, Portugal, with traffic classes for several periods of "
                       f"a SUMO-simulated weekday morning ({BEGIN}-{END}); default period "
                       f"{PERIODS[0]['name']} {PERIODS[0]['begin']}-{PERIODS[0]['end']}.",
        "source": "OpenStreetMap extract porto_portugal.osm.pbf (about 2015) from the test "
                  "resources of conveyal/r5 (src/test/resources/porto_portugal.osm.pbf, commit "
                  "6f3554291d6eef41469610224b4f8a3ee36e7276), committed as "
                  f"data/osm/porto_portugal.osm.pbf, sha256 {PBF_SHA256}",
        "attribution": ATTRIBUTION,
        "licence": f"{LICENCE}; this file is a derived database under the same licence",
        "highway_filter": ", ".join(MAIN_ROADS),
        "derived": f"roads: {import_method}, largest strongly connected component; traffic: "
                   f"SUMO edge data classed with {apply_method}",
        "traffic": f"SIMULATED, not measured: modelled with SUMO {versions['eclipse-sumo']} "
                   f"(seed {args.seed}) on the same main roads, {BEGIN}-{END} in "
                   f"{BIN_MINUTES}-minute bins; for each period the mean speed over its bins is "
                   f"classed by its ratio to free-flow speed ({thresholds}); segments no "
                   "simulated vehicle used in a period are free-flowing (low). The demand is "
                   "synthetic (random commuter trips shaped by a morning profile), tuned to a "
                   "congestion target, not calibrated to traffic counts",
        "traffic_shares_by_period": shares,
        "traffic_demand": {k: v for k, v in sim["demand"].items()
                           if isinstance(v, (str, int, float)) or k in ("profile",)},
        "traffic_simulation": {"stats": sim_stats, "sumo_network": sim_network},
        "built_by": "scripts/build_porto_network.py",
        "built": dt.date.today().isoformat(),
        "versions": versions,
    })
    add_toll_metadata(meta)
    add_units_metadata(meta)
    text = json.dumps(doc, ensure_ascii=False, separators=(",", ":")) + "\n"
    if len(text.encode()) > MAX_BYTES:  # the per-bin speeds are the bulk: keep the periods' only
        for f in doc["features"]:
            f["properties"].pop("observed_kph_by_bin", None)
        meta["per_bin_speeds"] = (f"dropped to keep the file under {MAX_BYTES / 1e6:g} MB; "
                                  "rerun the build with --workdir to keep the SUMO edge data")
        text = json.dumps(doc, ensure_ascii=False, separators=(",", ":")) + "\n"
    args.output.write_text(text, encoding="utf-8")
    size = args.output.stat().st_size
    nodes = sum("id" in f["properties"] for f in doc["features"])
    segments = sum("from" in f["properties"] for f in doc["features"])
    print(f"wrote {args.output} ({size / 1e6:.2f} MB): {nodes} nodes, {segments} segments")
    print("share of road length by class (low / average / heavy):")
    for name, sh in shares.items():
        print(f"  {name:14} {sh['low']:6.1%} {sh['average']:6.1%} {sh['heavy']:6.1%}")
    print(vpcro("network", "info", str(args.output)), end="")
    print(f"build took {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
