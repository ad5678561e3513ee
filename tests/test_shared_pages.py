"""A loaded network is arrays that every worker process shares: a mapped network pickles as its
folder's path (checked against the folder's manifest on the other side), a network read from
GeoJSON reaches workers as one private folder they all map, and a process that maps a network
holds its arrays in the page cache, not in memory of its own."""

from __future__ import annotations

import dataclasses
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_binary_network import assert_same_network, grid_document, hand_made
from test_study_scale import assert_same_study

import vpcro
from vpcro._errors import VpcroError
from vpcro.formats.binary import load_binary_network, write_binary_network
from vpcro.formats.geojson import load_network_document, network_from_geojson
from vpcro.formats.network_files import load_network
from vpcro.study import make_cases, pick_origins, run_study
from vpcro.study.run import StudyJob, shared_jobs

#: The arrays of a network searches read (``Network.for_search`` keeps them all).
ARRAYS = ("lon", "lat", "indptr", "tail", "head", "length_mi", "traffic", "time_h", "feature",
          "reversed", "toll", "toll_usd", "csr_indices", "csr_indptr")


def saved(doc: dict, folder: Path):
    write_binary_network(doc, network_from_geojson(doc, source="x"), folder)
    return folder


def cases_of(names: list[str], socs: list[float]):
    library = vpcro.load_vehicles()
    return make_cases([library[v] for v in names], socs)


def assert_same_arrays(a, b) -> None:
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), name
    assert tuple(a.node_ids) == tuple(b.node_ids)
    assert a.metadata == b.metadata and a.source == b.source


def test_a_mapped_network_pickles_as_its_path_and_unpickles_equal(tmp_path):
    doc = grid_document(60)  # 3,600 nodes, 14,160 segments: 1 MB of arrays
    folder = saved(doc, tmp_path / "grid.vpcro")
    net = load_network(folder)
    arrays = sum(getattr(net, a).nbytes for a in ARRAYS)
    for period_net in (net, net.for_search()):
        sent = pickle.dumps(period_net)
        assert len(sent) < 1000 < arrays / 100  # the path and a checksum, not the arrays
        back = pickle.loads(sent)
        assert back.is_mapped and back.source == net.source
        assert_same_arrays(back, net)
    assert_same_network(pickle.loads(pickle.dumps(net)), net)  # properties, coordinates too
    assert not pickle.loads(pickle.dumps(net.for_search())).properties
    # For a process on another machine: the arrays themselves.
    assert len(pickle.dumps(net.in_memory())) > arrays


def test_a_mapped_network_with_other_arrays_pickles_as_its_arrays(tmp_path):
    net = load_network(saved(hand_made(), tmp_path / "h.vpcro"))
    traffic = np.zeros_like(net.traffic)
    changed = dataclasses.replace(net, traffic=traffic)
    back = pickle.loads(pickle.dumps(changed))
    assert not back.is_mapped and np.array_equal(back.traffic, traffic)


def test_a_folder_written_again_since_is_refused_in_one_line(tmp_path):
    doc = hand_made()
    folder = saved(doc, tmp_path / "h.vpcro")
    sent = pickle.dumps(load_network(folder, period="pm"))
    doc["features"][-1]["properties"]["length_m"] += 1.0
    saved(doc, folder)
    with pytest.raises(VpcroError) as err:
        pickle.loads(sent)
    text = str(err.value)
    assert "\n" not in text and "network.json" in text and "changed" in text


def test_a_geojson_network_reaches_workers_as_one_private_folder_they_map():
    doc, net = load_network_document("porto")
    cases = cases_of(["CV", "PHEV20"], [0.5])
    job = StudyJob(net, cases)
    with shared_jobs([job, dataclasses.replace(job, cases=cases[:1])]) as sent:
        paths = [Path(j.net._mapped[1][0]) for j in sent]
        folder = paths[0].parent
        assert folder.is_dir() and paths[0] == paths[1]  # one copy for both studies
        wire = pickle.dumps(sent[0].net)
        assert len(wire) < 20_000 < net.length_mi.nbytes
        back = pickle.loads(wire)
        assert_same_arrays(back, net)
        assert back.source == net.source and not back.properties
    assert not folder.exists()  # removed with the pool
    with shared_jobs([job], by_path=False) as remote:  # a scheduler's workers: the arrays
        assert len(pickle.dumps(remote[0].net)) > net.length_mi.nbytes


@pytest.mark.parametrize("source", ["geojson", "folder"])
def test_a_pool_of_workers_mapping_the_network_gives_the_serial_study(tmp_path, source):
    doc, net = load_network_document("porto")
    if source == "folder":
        write_binary_network(doc, net, tmp_path / "porto.vpcro")
        net = load_network(tmp_path / "porto.vpcro")
    cases = cases_of(["CV", "PHEV20"], [0.3, 0.9])
    origins = pick_origins(net, 30, 1)
    one = run_study(net, cases, origins=origins, seed=1, samples=False, pairs_per_chunk=20_000)
    two = run_study(net, cases, origins=origins, seed=1, samples=False, pairs_per_chunk=20_000,
                    workers=2)
    assert_same_study(one, two)


_MAPS = r"""
import pickle, sys
def private():
    with open("/proc/self/smaps_rollup") as fh:
        return sum(int(line.split()[1]) * 1024 for line in fh
                   if line.startswith(("Private_Clean:", "Private_Dirty:")))
with open(sys.argv[1], "rb") as fh:
    sent = fh.read()
import vpcro.formats.binary  # what unpickling imports, before the measurement
before = private()
net = pickle.loads(sent)
touched = sum(float(getattr(net, a).sum()) for a in sys.argv[2:])
print(private() - before)
"""


@pytest.mark.skipif(not Path("/proc/self/smaps_rollup").exists(),
                    reason="reads /proc/self/smaps_rollup (Linux)")
def test_a_second_process_that_maps_the_network_holds_little_of_its_own(tmp_path):
    doc = grid_document(150)  # 22,500 nodes, 89,400 segments
    folder = saved(doc, tmp_path / "grid.vpcro")
    net = load_network(folder)
    names = ["lon", "lat", "indptr", "tail", "head", "length_mi", "time_h", "feature",
             "toll_usd"]
    arrays = sum(getattr(net, a).nbytes for a in names)
    (tmp_path / "net.pickle").write_bytes(pickle.dumps(net.for_search()))
    out = subprocess.run([sys.executable, "-c", _MAPS, str(tmp_path / "net.pickle"), *names],
                         capture_output=True, text=True, check=True, timeout=120)
    private = int(out.stdout)
    # Every array was read (its pages are the page cache's, one copy for every process); a
    # copy of them would add their 4.6 MB. The bound leaves room for the interpreter's own.
    assert private < 0.3 * arrays, (private, arrays)


def test_a_folder_is_mapped_once_by_a_process_given_it_many_times(tmp_path):
    net = load_network(saved(hand_made(), tmp_path / "h.vpcro"))
    sent = pickle.dumps(net.for_search())
    assert pickle.loads(sent) is pickle.loads(sent)
    assert load_binary_network(tmp_path / "h.vpcro") is not net


_KILLED = r"""
import os, signal, sys
from vpcro.formats.geojson import load_network_document
from vpcro.study import make_cases
from vpcro.study.run import StudyJob, shared_jobs
import vpcro
doc, net = load_network_document("porto")
job = StudyJob(net, make_cases([vpcro.load_vehicles()["CV"]], [0.5]))
with shared_jobs([job]) as sent:
    print(os.path.dirname(sent[0].net._mapped[1][0]), flush=True)
    os.kill(os.getpid(), signal.SIGKILL)
"""


def _dead_pid() -> int:
    proc = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    return int(proc.stdout)


def test_a_folder_a_killed_study_left_for_its_workers_is_removed_by_the_next(
        tmp_path, monkeypatch):
    import json
    import os
    import tempfile

    from vpcro._io import MARKER

    env = {**os.environ, "TMPDIR": str(tmp_path)}
    killed = subprocess.run([sys.executable, "-c", _KILLED], capture_output=True, text=True,
                            env=env, timeout=120)
    assert killed.returncode == -9, killed.stderr
    left = Path(killed.stdout.strip())
    assert left.parent == tmp_path and left.is_dir()  # SIGKILL: nothing could remove it
    # Beside it, what must stay: a live process's folder, a folder of the same name but no
    # marker of vpcro's (someone's), one whose marker names another process, and another kind.
    dead = _dead_pid()
    keep = {
        "live": (f"vpcro-shared-{os.getpid()}-abc", {"pid": os.getpid()}),
        "unmarked": (f"vpcro-shared-{dead}-def", None),
        "other pid": (f"vpcro-shared-{dead}-ghi", {"pid": dead + 1}),
        "other kind": (f"vpcro-cache-{dead}-jkl", {"pid": dead}),
    }
    for name, marker in keep.values():
        (tmp_path / name).mkdir()
        (tmp_path / name / "network.json").write_text("{}")
        if marker is not None:
            kind = "private-cache" if "cache" in name else "private-shared"
            (tmp_path / name / MARKER).write_text(
                json.dumps({"written_by": "vpcro", "kind": kind, **marker}))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    doc, net = load_network_document("porto")
    job = StudyJob(net, cases_of(["CV"], [0.5]))
    with shared_jobs([job]) as sent:
        mine = Path(sent[0].net._mapped[1][0]).parent
        assert not left.exists()  # the killed run's, removed before this one's is made
        assert mine.parent == tmp_path and str(os.getpid()) in mine.name
    assert not mine.exists()
    for what, (name, _) in keep.items():
        assert (tmp_path / name / "network.json").exists(), what


def test_a_live_pid_that_is_another_process_now_does_not_keep_a_stale_folder(tmp_path):
    import json
    import os

    from vpcro._io import MARKER, _started, remove_stale_private

    started = _started(os.getpid())
    if started is None:
        pytest.skip("no /proc/PID/stat here: a reused pid cannot be told apart")
    folder = tmp_path / f"vpcro-shared-{os.getppid()}-x1"
    folder.mkdir()
    # Its marker says the process with this (live) pid started at another time: a reused pid.
    (folder / MARKER).write_text(json.dumps({"written_by": "vpcro", "kind": "private-shared",
                                             "pid": os.getppid(),
                                             "started": str(int(started) + 12345)}))
    same = tmp_path / f"vpcro-shared-{os.getppid()}-x2"
    same.mkdir()
    (same / MARKER).write_text(json.dumps({"written_by": "vpcro", "kind": "private-shared",
                                           "pid": os.getppid(),
                                           "started": _started(os.getppid())}))
    assert remove_stale_private("shared", tmp_path) == [folder]
    assert same.is_dir()
