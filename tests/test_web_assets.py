"""The front-end libraries the package serves are exactly the npm packages the lock file pins."""

from __future__ import annotations

import json
import os

import pytest
from repo import ROOT, load_script

vendor = load_script("vendor_web_assets")


def test_every_vendored_file_is_packaged_with_its_licence():
    files = vendor.planned()
    assert all(dest.exists() for dest in files), [d for d in files if not d.exists()]
    for folder in ("leaflet", "swagger-ui"):
        assert (vendor.VENDOR / folder / "LICENSE").exists()
    recorded = json.loads((vendor.VENDOR / "PROVENANCE.json").read_text())
    lock = json.loads((ROOT / "package-lock.json").read_text())
    for package, entry in recorded.items():
        assert entry["version"] == lock["packages"][f"node_modules/{package}"]["version"]
        assert entry["integrity"] == lock["packages"][f"node_modules/{package}"]["integrity"]
        assert entry["license"]


def test_vendored_files_equal_the_installed_npm_packages():
    if not (ROOT / "node_modules" / "leaflet").exists():
        if os.environ.get("VPCRO_REQUIRE_BROWSER"):
            pytest.fail("node_modules is missing: run `npm ci` (CI does)")
        pytest.skip("npm packages not installed (npm ci)")
    assert vendor.check() == []
