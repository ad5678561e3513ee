"""Copy the web page's front-end libraries from npm into the package, with their provenance.

The routing service serves Leaflet (the map) and Swagger UI (``/docs``) itself, because the
machines it runs on may have no route to a CDN. The versions are pinned in ``package.json`` and
``package-lock.json``; this script installs exactly those (``npm ci``) and copies the files the
page uses, with each library's licence, into ``src/vpcro/service/web/vendor/``, and records name,
version, licence and the lock file's integrity hash in ``vendor/PROVENANCE.json``.

    python scripts/vendor_web_assets.py            # npm ci, then copy
    python scripts/vendor_web_assets.py --check    # exit 1 if the copies differ from node_modules
"""

from __future__ import annotations

import argparse
import filecmp
import json
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VENDOR = ROOT / "src" / "vpcro" / "service" / "web" / "vendor"

#: package -> (destination folder, files taken from the package, relative to its root)
ASSETS = {
    "leaflet": ("leaflet", ["dist/leaflet.js", "dist/leaflet.css", "dist/images/layers.png",
                            "dist/images/layers-2x.png", "dist/images/marker-icon.png",
                            "dist/images/marker-icon-2x.png", "dist/images/marker-shadow.png",
                            "LICENSE"]),
    "swagger-ui-dist": ("swagger-ui", ["swagger-ui-bundle.js", "swagger-ui.css", "LICENSE",
                                       "NOTICE"]),
}


def planned() -> dict[Path, Path]:
    """Each vendored file and the node_modules file it is a copy of."""
    out = {}
    for package, (folder, files) in ASSETS.items():
        for rel in files:
            dest = VENDOR / folder / rel.removeprefix("dist/")
            out[dest] = ROOT / "node_modules" / package / rel
    return out


def provenance() -> dict:
    lock = json.loads((ROOT / "package-lock.json").read_text())
    out = {}
    for package in ASSETS:
        entry = lock["packages"][f"node_modules/{package}"]
        meta = json.loads((ROOT / "node_modules" / package / "package.json").read_text())
        out[package] = {"version": entry["version"], "integrity": entry["integrity"],
                        "license": meta.get("license"), "source": "npm registry",
                        "folder": ASSETS[package][0],
                        "rebuilt_by": "scripts/vendor_web_assets.py"}
    return out


def check() -> list[str]:
    """What differs between the vendored copies and node_modules (empty when they agree)."""
    problems = [f"{d.relative_to(ROOT)} differs from {s.relative_to(ROOT)}"
                for d, s in planned().items()
                if not d.exists() or not s.exists() or not filecmp.cmp(d, s, shallow=False)]
    recorded = json.loads((VENDOR / "PROVENANCE.json").read_text())
    if recorded != provenance():
        problems.append("vendor/PROVENANCE.json does not match package-lock.json")
    return problems


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare only; copy nothing")
    args = parser.parse_args()
    if args.check:
        problems = check()
        for p in problems:
            print(p, file=sys.stderr)
        return 1 if problems else 0
    subprocess.run(["npm", "ci", "--ignore-scripts", "--no-audit", "--no-fund"], cwd=ROOT,
                   check=True)
    for dest, src in planned().items():
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, dest)
    (VENDOR / "PROVENANCE.json").write_text(json.dumps(provenance(), indent=2) + "\n")
    print(f"vendored {len(planned())} files into {VENDOR.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
