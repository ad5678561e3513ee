"""Build the Porto all-roads network and its point-query index, for the service and benchmarks
on a metropolitan network (not shipped in the package: 67 MB of GeoJSON).

    pip install -e '.[osm]'
    python scripts/build_porto_all.py [--output build/porto-all.geojson]

1. Roads: every drivable class of the committed extract ``data/osm/porto_portugal.osm.pbf``
   (provenance, sha256 and licence in ``data/osm/README.md``; © OpenStreetMap contributors,
   ODbL 1.0), with ``vpcro network import-osm --roads all``: about 52,000 nodes and 125,000
   directed segments in the largest strongly connected component. Free-flow speeds come from
   the road classes (the extract has few usable ``maxspeed`` tags), and traffic classes are
   the import's defaults by road class (low on motorways and trunk roads, average elsewhere):
   no traffic data is applied, as none covers the minor roads. Each segment has its street's
   ``name``, ``ref`` (the road's number, ``A 28``) and ``junction`` (roundabouts), for turn
   lists, and the network's ``units`` are Porto's (``build_porto_network.UNITS``: metric).
2. The index: ``vpcro network index``, which orders the nodes for the contraction hierarchy
   and saves the order beside the network (``porto-all.cch.npz``, tied to it by a checksum).

Then: ``vpcro serve build/porto-all.geojson``, ``vpcro batch build/porto-all.geojson Q.csv``.
Same vpcro version, same files.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXTRACT = ROOT / "data" / "osm" / "porto_portugal.osm.pbf"
#: Porto's units, as the main-road network's (``scripts/build_porto_network.py``).
UNITS = "metric"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=ROOT / "build" / "porto-all.geojson")
    args = parser.parse_args(argv)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    vpcro = [sys.executable, "-m", "vpcro"]
    subprocess.run([*vpcro, "network", "import-osm", str(EXTRACT), "--roads", "all",
                    "--units", UNITS, "-o", str(args.output)], check=True)
    subprocess.run([*vpcro, "network", "index", str(args.output)], check=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
