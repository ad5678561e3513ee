"""The headless Chromium the browser tests drive, and the rule for when they run.

A browser test module calls ``require_browser(...)`` at import: it is skipped when Playwright
(or another package it names) or /usr/bin/chromium is missing, unless
``VPCRO_REQUIRE_BROWSER=1`` (as in CI), which turns the skip into a failure.
"""

from __future__ import annotations

import importlib.util
import os

import pytest

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-quic", "--no-first-run", "--disable-component-update",
                 "--disable-sync"]


def _missing(modules: tuple[str, ...]) -> str | None:
    for module in ("playwright", *modules):
        if importlib.util.find_spec(module) is None:
            return f"the {module} package is not installed"
    if not os.access(CHROMIUM, os.X_OK):
        return f"{CHROMIUM} is missing"
    return None


def require_browser(*modules: str) -> None:
    """Skip the calling test module (or fail it under ``VPCRO_REQUIRE_BROWSER=1``) unless
    Playwright, ``modules`` and Chromium are all there."""
    reason = _missing(modules)
    if reason:
        if os.environ.get("VPCRO_REQUIRE_BROWSER") == "1":
            pytest.fail(f"VPCRO_REQUIRE_BROWSER=1 but {reason}", pytrace=False)
        pytest.skip(f"browser test needs Playwright and Chromium: {reason}",
                    allow_module_level=True)
