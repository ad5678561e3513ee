"""Every ``>>>`` example in vpcro's docstrings runs and prints what it shows."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import vpcro
from vpcro.formats.geojson import DEFAULT_NETWORK_ENV


def test_docstring_examples_run_as_shown(monkeypatch):
    # As a user's: the conftest's test network would hide an example written for another.
    monkeypatch.delenv(DEFAULT_NETWORK_ENV, raising=False)
    finder = doctest.DocTestFinder()
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    report: list[str] = []
    names = ["vpcro"] + [m.name for m in pkgutil.walk_packages(vpcro.__path__, "vpcro.")
                         if not m.name.endswith(".__main__")]  # runs the command on import
    for name in names:
        module = importlib.import_module(name)
        for test in finder.find(module, name):
            runner.run(test, out=report.append)
    results = runner.summarize(verbose=False)
    assert results.attempted >= 3, "the package's docstring examples were not found"
    assert not results.failed, "".join(report)
