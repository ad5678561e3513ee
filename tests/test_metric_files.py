"""Customized metrics in files (``formats.metric_files``): written once, mapped by every process
that needs them (shared pages), and never read when damaged or made for another hierarchy."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import vpcro
from vpcro.core import cch, point
from vpcro.formats import metric_files
from vpcro.formats.metric_files import HEADER_BYTES, MetricFiles

pytestmark = pytest.mark.skipif(not cch.available(), reason="routingkit-cch not installed")

KEY = ("distance",)


@pytest.fixture(scope="module")
def porto():
    return vpcro.load_network("porto")


@pytest.fixture(scope="module")
def hierarchy(porto):
    return cch.Hierarchy.build(porto)


def _same(a: cch.Metric, b: cch.Metric) -> bool:
    return np.array_equal(a.weights, b.weights) and all(
        np.array_equal(x, y) for x, y in zip(a.arcs, b.arcs))


def test_a_metric_is_written_once_and_read_back_as_customized(tmp_path, porto, hierarchy):
    store = MetricFiles(tmp_path)
    made, customized = store.metric(KEY, hierarchy, lambda: porto.length_mi)
    assert customized and store.path(KEY).is_file()
    assert _same(made, hierarchy.metric(porto.length_mi))
    assert not made.arcs[0].flags.writeable  # mapped read-only
    again, customized = MetricFiles(tmp_path).metric(KEY, hierarchy, lambda: 1 / 0)
    assert not customized and _same(again, made)
    assert [p.name for p in tmp_path.iterdir() if p.suffix == ".tmp"] == []  # renamed whole
    o, d = 0, porto.n_nodes - 1
    assert np.array_equal(again.path(o, d)[0], hierarchy.metric(porto.length_mi).path(o, d)[0])


_CHILD = r"""
import json, sys
import numpy as np
import vpcro
from vpcro.core import cch
from vpcro.formats.metric_files import MetricFiles
net = vpcro.load_network("porto")
h = cch.Hierarchy.build(net, np.load(sys.argv[2]))
metric, customized = MetricFiles(sys.argv[1]).metric(("distance",), h, lambda: net.length_mi)
touched = float(metric.weights.sum()) + sum(float(a.sum()) for a in metric.arcs)  # every page
name = str(MetricFiles(sys.argv[1]).path(("distance",)))
rss = private = 0
inside = False
for line in open("/proc/self/smaps"):
    fields = line.split()
    if "-" in fields[0] and not line.endswith(":\n") and len(fields) >= 5:
        inside = line.rstrip("\n").endswith(name)
    elif inside and fields[0] == "Rss:":
        rss += int(fields[1]) * 1024
    elif inside and fields[0] in ("Private_Clean:", "Private_Dirty:"):
        private += int(fields[1]) * 1024
print(json.dumps({"customized": customized, "rss": rss, "private": private,
                  "nbytes": metric.nbytes}))
"""


@pytest.mark.skipif(not Path("/proc/self/smaps").exists(), reason="Linux's /proc needed")
def test_two_processes_share_one_metric_file_s_pages(tmp_path, porto, hierarchy):
    folder = tmp_path / "metrics"
    folder.mkdir()
    mine, _ = MetricFiles(folder).metric(KEY, hierarchy, lambda: porto.length_mi)
    float(mine.weights.sum()) + sum(float(a.sum()) for a in mine.arcs)  # this process's pages
    np.save(tmp_path / "order.npy", hierarchy.order)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    out = subprocess.run([sys.executable, "-c", _CHILD, str(folder), str(tmp_path / "order.npy")],
                         capture_output=True, text=True, env=env, check=True, timeout=300)
    child = json.loads(out.stdout.splitlines()[-1])
    # The second process maps the first one's file: not customized again, and the metric's
    # pages resident in it are the shared ones, none of them its own.
    assert not child["customized"]
    assert child["rss"] >= 0.9 * child["nbytes"]
    assert child["private"] == 0


def _damage(path: Path, offset: int, data: bytes) -> None:
    with open(path, "r+b") as fh:
        fh.seek(offset)
        fh.write(data)


@pytest.mark.parametrize("damage", ["an arc's weight", "a shortcut's node", "truncated",
                                    "header", "empty", "another hierarchy", "another key"])
def test_a_damaged_or_foreign_metric_file_is_refused_and_written_again(
        tmp_path, porto, hierarchy, damage):
    store = MetricFiles(tmp_path)
    made, _ = store.metric(KEY, hierarchy, lambda: porto.length_mi)
    path = store.path(KEY)
    size = path.stat().st_size
    doc = json.loads(path.read_bytes()[:HEADER_BYTES])
    offsets = {name: offset for name, _, _, offset in doc["arrays"]}
    if damage == "an arc's weight":
        _damage(path, offsets["up"] + 8, np.array([-1.0]).tobytes())
    elif damage == "a shortcut's node":
        _damage(path, offsets["up_via"], np.array([2 ** 30], dtype="<i4").tobytes())
    elif damage == "truncated":
        os.truncate(path, size - 4096)
    elif damage == "header":
        _damage(path, 0, b"\xff" * 64)
    elif damage == "empty":
        path.write_bytes(b"")
    elif damage == "another hierarchy":
        other = cch.Hierarchy.build(porto, hierarchy.order[::-1].copy())
        foreign = MetricFiles(tmp_path / "other")
        (tmp_path / "other").mkdir()
        foreign.metric(KEY, other, lambda: porto.length_mi)
        os.replace(foreign.path(KEY), path)
    else:  # another metric's file under this one's name
        store.metric(("time",), hierarchy, lambda: porto.time_h)
        os.replace(store.path(("time",)), path)
    fresh = MetricFiles(tmp_path)
    assert fresh.read(KEY, hierarchy) is None and fresh.refused == 1
    again, customized = fresh.metric(KEY, hierarchy, lambda: porto.length_mi)
    assert customized and _same(again, hierarchy.metric(porto.length_mi))
    assert MetricFiles(tmp_path).read(KEY, hierarchy) is not None  # written again, whole


def test_a_header_claiming_huge_arrays_is_refused_before_mapping(tmp_path, porto, hierarchy):
    store = MetricFiles(tmp_path)
    store.metric(KEY, hierarchy, lambda: porto.length_mi)
    path = store.path(KEY)
    doc = json.loads(path.read_bytes()[:HEADER_BYTES])
    doc["arrays"][1][2] = 10 ** 12  # a trillion arcs
    _damage(path, 0, json.dumps(doc).encode().ljust(HEADER_BYTES - 1) + b"\n")
    assert MetricFiles(tmp_path).read(KEY, hierarchy) is None


def test_the_engine_maps_a_dropped_metric_again_instead_of_customizing_it(
        tmp_path, porto, library, monkeypatch):
    eng = point.PointEngine(porto, customize_after=0.0, store=MetricFiles(tmp_path))
    plain = point.PointEngine(porto, customize_after=0.0)
    eng.prepare()
    plain.prepare(eng.hierarchy.order)
    eng.max_metric_bytes = 1  # one metric kept: each other one drops it
    calls = []
    real = cch.Metric.customize.__func__
    monkeypatch.setattr(cch.Metric, "customize",
                        classmethod(lambda cls, *a, **k: calls.append(1) or real(cls, *a, **k)))
    pairs = [(0, porto.n_nodes - 1), (5, 900), (1200, 17)]
    asked = ["distance", "time", "distance", "cost", "distance", "cost"]
    for objective in asked:
        for o, d in pairs:
            got = eng.path(o, d, objective, vehicle=library["CV"])
            want = plain.path(o, d, objective, vehicle=library["CV"])
            w = point._weights(porto, point._metric_keys(objective, library["CV"])[0],
                               library["CV"])
            assert float(w[got].sum()) == pytest.approx(float(w[want].sum()), rel=cch.GAP)
    # The plain engine customized too (counted): the store's engine customized each of its
    # three metrics once, then mapped them back as they were dropped and asked for again.
    assert len(eng._metrics) == 1
    assert sum(1 for p in tmp_path.iterdir() if p.suffix == metric_files.SUFFIX) == 3
    assert len(calls) == 3 + 3


def test_the_folder_keeps_its_budget_of_files_the_least_recently_used_removed(
        tmp_path, porto, hierarchy):
    one = MetricFiles(tmp_path).metric(KEY, hierarchy, lambda: porto.length_mi)[0]
    size = MetricFiles(tmp_path).path(KEY).stat().st_size
    store = MetricFiles(tmp_path, max_bytes=2 * size)
    os.utime(store.path(KEY), ns=(1, 1))  # the oldest
    store.metric(("time",), hierarchy, lambda: porto.time_h)
    store.metric(("m",), hierarchy, lambda: 2 * porto.length_mi)  # over the budget: one goes
    assert not store.path(KEY).exists()
    assert store.path(("time",)).exists() and store.path(("m",)).exists()
    assert float(one.arcs[0][-1]) >= 0  # a process that maps a removed file still reads it


def _file_rss() -> int:
    with open("/proc/self/status") as fh:
        return next(int(line.split()[1]) * 1024 for line in fh if line.startswith("RssFile:"))


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="Linux's /proc needed")
def test_a_supervisor_drops_the_mapped_pages_it_read_and_reads_them_back_the_same(
        tmp_path, porto, hierarchy):
    from vpcro._io import release_mapped_pages

    big = np.arange(8_000_000, dtype=np.float64)  # 64 MB, in a file mapped read-only
    np.save(tmp_path / "a.npy", big)
    mapped = np.load(tmp_path / "a.npy", mmap_mode="r")
    total = float(mapped.sum())  # every page resident
    before = _file_rss()
    assert release_mapped_pages() >= big.nbytes
    assert _file_rss() < before - big.nbytes // 2
    assert float(mapped.sum()) == total == float(big.sum())  # back from the page cache
