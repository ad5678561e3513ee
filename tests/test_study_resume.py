"""The study beyond one process (``study.checkpoint``, ``study.cluster``) specified as tests.

* A tally written to a checkpoint and read back merges to the very same tally.
* A study that is interrupted, or killed with SIGKILL, resumes: the same call computes only the
  chunks the run did not finish (counted) and writes the very folder an uninterrupted run
  writes, byte for byte; a run with other inputs starts over.
* On a Dask ``LocalCluster`` of worker processes talking over TCP, the study, its dataset and its
  figures are those of the in-process run; a worker killed in the middle of a chunk is replaced,
  its chunk computed again, and the run completes with the same study.
* Two runs never write one folder; a bad ``--cluster`` or a ``--resume`` with nothing to resume
  is one line.
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import zlib
from pathlib import Path

import numpy as np
import pytest
from clirun import run_cli

import vpcro
from vpcro._errors import VpcroError
from vpcro._io import work_folder
from vpcro.study import make_cases, pick_origins, run_study
from vpcro.study.checkpoint import CHECKPOINT, Checkpoint
from vpcro.study.dataset import PairsWriter
from vpcro.study.output import StudyCallbacks, StudyOptions, run_and_write_study
from vpcro.study.run import StudyJob, run_studies
from vpcro.study.stats import Tally

CHUNK = 600  # pairs per chunk
CHUNKS = 10  # Helsinki's 30 origins make so many chunks of CHUNK pairs


@pytest.fixture(scope="module")
def helsinki():
    return vpcro.load_network("helsinki")


@pytest.fixture(scope="module")
def cases(library):
    return make_cases([library[v] for v in ("CV", "HEV", "PHEV20", "BEV100")], [0.9, 0.3],
                      ["PHEV20"])


@pytest.fixture(scope="module")
def origins(helsinki):
    return pick_origins(helsinki, 30, 3)


def digests(folder: Path) -> dict[str, str]:
    """Every file of a folder, by relative path: its sha256."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def uninterrupted(helsinki, cases, origins, tmp_path_factory):
    out = tmp_path_factory.mktemp("whole") / "study"
    result = run_and_write_study(helsinki, cases, out, StudyOptions(
        origins=origins, seed=3, pairs_per_chunk=CHUNK)).result
    assert result.chunks_computed == CHUNKS and result.chunks_resumed == 0
    return out, result


def interrupted(net, cases, out, origins, after: int, **kwargs) -> None:
    """Run the study and interrupt it (Ctrl-C) once ``after`` chunks are done."""
    def stop(done, total):
        if done == after:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_and_write_study(net, cases, out, StudyOptions(
            origins=origins, seed=3, pairs_per_chunk=CHUNK, **kwargs),
            callbacks=StudyCallbacks(routing=stop))


def test_a_tally_reads_back_from_its_checkpoint_record_bit_for_bit(helsinki, cases, origins,
                                                                  tmp_path):
    from vpcro.study.chunks import route_chunk

    chunk = route_chunk(helsinki, cases, origins[:4])
    tally = Tally.of(chunk, cases)
    mark = Checkpoint.open(tmp_path, "key")
    mark.record(0, 7, tally, 1.25)
    back, seconds = mark.finished(0, 7)
    assert seconds == 1.25 and mark.finished(0, 6) is None and mark.count() == 1
    assert back.to_dict() == tally.to_dict()
    other = Tally.of(route_chunk(helsinki, cases, origins[4:9]), cases)
    assert back.merge(other).to_dict() == tally.merge(other).to_dict()
    assert back.candidates.cv.shape == tally.candidates.cv.shape
    assert back.cases[0].sums == tally.cases[0].sums  # integers, not rounded floats
    for was, now in zip(tally.cases, back.cases):
        for k in was.savings:
            assert now.savings[k].dtype == np.int64
            np.testing.assert_array_equal(now.savings[k], was.savings[k])
    # A record whose histograms are plain lists (as vpcro wrote them before) reads the same.
    doc = tally.to_dict()
    for case_doc, case in zip(doc["cases"], tally.cases):
        case_doc["savings"] = {k: v.tolist() for k, v in case.savings.items()}
    assert Tally.from_dict(doc).to_dict() == tally.to_dict()
    # A histogram that does not inflate to its bins is refused (the chunk is computed again).
    doc = tally.to_dict()
    key = next(iter(doc["cases"][0]["savings"]))
    for bad in (base64.b64encode(zlib.compress(b"\0" * 80)).decode(),
                base64.b64encode(zlib.compress(b"\0" * 10**7)).decode(), "not base64!"):
        doc["cases"][0]["savings"][key] = bad
        with pytest.raises(ValueError):
            Tally.from_dict(doc)


def test_an_interrupted_study_resumes_where_it_stopped(helsinki, cases, origins, tmp_path,
                                                       uninterrupted):
    out = tmp_path / "study"

    interrupted(helsinki, cases, out, origins, 3)
    assert not out.exists()  # the folder appears whole, or not at all
    assert Checkpoint(work_folder(out)).count() == 3
    result = run_and_write_study(helsinki, cases, out, StudyOptions(
        origins=origins, seed=3, pairs_per_chunk=CHUNK)).result
    assert (result.chunks_resumed, result.chunks_computed) == (3, CHUNKS - 3)
    assert result.summary.to_dict() == uninterrupted[1].summary.to_dict()
    assert digests(out) == digests(uninterrupted[0])  # dataset, summary, figures, report
    assert not work_folder(out).exists() and not (out / CHECKPOINT).exists()


def test_a_chunk_whose_parts_are_damaged_is_computed_again(helsinki, cases, origins, tmp_path,
                                                           uninterrupted):
    out = tmp_path / "study"

    interrupted(helsinki, cases, out, origins, 4, figures=False)
    work = work_folder(out)
    victim = sorted((work / "cases").rglob("part-*.parquet"))[0]
    victim.write_bytes(victim.read_bytes()[:100])  # as a crash of the system might leave it
    result = run_and_write_study(helsinki, cases, out, StudyOptions(
        origins=origins, seed=3, figures=False, pairs_per_chunk=CHUNK)).result
    assert (result.chunks_resumed, result.chunks_computed) == (3, CHUNKS - 3)
    whole = {k: v for k, v in digests(uninterrupted[0]).items()
             if k.startswith(("routes/", "cases/")) or k == "summary.json"}
    assert {k: v for k, v in digests(out).items() if k in whole} == whole


def _tamper(work: Path) -> None:
    """Damage an interrupted run's work folder (4 chunks done) as the hostile cases did: chunk
    0's routes part overwritten in the middle (its size and footer intact), two cases' parts of
    chunk 1 swapped, a count edited in chunk 2's record; chunk 3 is left as it was."""
    routes = work / "routes" / "part-00000.parquet"
    data = bytearray(routes.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 256] = np.random.default_rng(0).bytes(256)
    routes.write_bytes(bytes(data))
    one, two = sorted((work / "cases").rglob("part-00001.parquet"))[:2]
    a, b = one.read_bytes(), two.read_bytes()
    assert a != b
    one.write_bytes(b)
    two.write_bytes(a)
    record = work / CHECKPOINT / "job-0-chunk-00002.json"
    doc = json.loads(record.read_text())
    tally = doc.get("record", doc)["tally"]
    tally["cases"][0]["counts"]["changed_vs_distance"] += 7
    record.write_text(json.dumps(doc))


def test_a_part_or_record_that_does_not_check_out_is_computed_again(
        helsinki, cases, origins, tmp_path, uninterrupted):
    from vpcro.cli.study import _study_text

    out = tmp_path / "study"
    interrupted(helsinki, cases, out, origins, 4, figures=False)
    _tamper(work_folder(out))
    written = run_and_write_study(helsinki, cases, out, StudyOptions(
        origins=origins, seed=3, figures=False, pairs_per_chunk=CHUNK))
    result = written.result
    assert (result.chunks_resumed, result.chunks_computed) == (1, CHUNKS - 1)
    assert sum(result.chunks_redone.values()) == 3
    assert any("hash" in why for why in result.chunks_redone)
    assert any("checksum" in why for why in result.chunks_redone)
    whole = {k: v for k, v in digests(uninterrupted[0]).items()
             if k.startswith(("routes/", "cases/")) or k == "summary.json"}
    assert {k: v for k, v in digests(out).items() if k in whole} == whole
    # The run says so, in one line: how many chunks, and why.
    said = [line for line in _study_text(written).splitlines()
            if "did not check out" in line]
    assert len(said) == 1 and said[0].strip().startswith("3 recorded chunks")


def test_a_record_too_deep_too_large_or_not_json_is_a_chunk_computed_again(
        helsinki, cases, origins, tmp_path, uninterrupted):
    out = tmp_path / "study"
    interrupted(helsinki, cases, out, origins, 4, figures=False)
    marks = work_folder(out) / CHECKPOINT
    (marks / "job-0-chunk-00000.json").write_text("[" * 100000 + "]" * 100000)
    (marks / "job-0-chunk-00001.json").write_text(" " * (1 << 25) + "{}")
    (marks / "job-0-chunk-00002.json").write_bytes(b"\xff\xfe{")
    mark = Checkpoint(work_folder(out))
    assert [mark.finished(0, n) for n in (0, 1, 2, 9)] == [None] * 4  # never a traceback
    assert mark.read(0, 0) == (None, "its record is damaged")
    assert mark.read(0, 1) == (None, "its record is too large")
    result = run_and_write_study(helsinki, cases, out, StudyOptions(
        origins=origins, seed=3, figures=False, pairs_per_chunk=CHUNK)).result
    assert (result.chunks_resumed, result.chunks_computed) == (1, CHUNKS - 1)
    assert result.chunks_redone == {"its record is damaged": 2, "its record is too large": 1}
    assert (out / "summary.json").read_bytes() == (uninterrupted[0] / "summary.json").read_bytes()


def test_a_part_is_recorded_with_the_size_and_hash_of_its_bytes(helsinki, cases, origins,
                                                                 tmp_path):
    from vpcro.study.chunks import route_chunk
    from vpcro.study.dataset import file_digest

    writer = PairsWriter(tmp_path, helsinki, cases)
    written = writer(3, route_chunk(helsinki, cases, origins[:2]))
    names = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*.parquet"))
    assert sorted(written.parts) == names and len(names) == 1 + len(cases)
    for name, (size, digest) in written.parts.items():
        path = tmp_path / name
        assert size == path.stat().st_size and digest == file_digest(path)
        assert digest == hashlib.blake2b(path.read_bytes(), digest_size=32).hexdigest()
    assert writer.check(3, written.parts) is None
    assert writer.check(2, written.parts) is not None  # another chunk's parts


def test_the_figures_are_not_an_input_of_the_chunks(helsinki, cases, origins, tmp_path):
    """A study killed while it would have drawn figures resumes without them, and back."""
    out = tmp_path / "study"
    interrupted(helsinki, cases, out, origins, 3)
    result = run_and_write_study(helsinki, cases, out, StudyOptions(
        origins=origins, seed=3, figures=False, pairs_per_chunk=CHUNK)).result
    assert (result.chunks_resumed, result.chunks_computed) == (3, CHUNKS - 3)
    assert not result.samples  # the map trips are for the figures only


def test_other_inputs_start_over_and_resume_or_restart_say_so(helsinki, cases, origins,
                                                              tmp_path):
    out = tmp_path / "study"

    interrupted(helsinki, cases, out, origins, 2, figures=False)
    with pytest.raises(VpcroError, match="no unfinished run of this study to resume"):
        run_and_write_study(helsinki, cases, out, StudyOptions(
            origins=origins[:-1], seed=3, figures=False, pairs_per_chunk=CHUNK,
            resume="require"))
    restarted = run_and_write_study(helsinki, cases, out, StudyOptions(
        origins=origins, seed=3, figures=False, pairs_per_chunk=CHUNK, resume="never")).result
    assert (restarted.chunks_resumed, restarted.chunks_computed) == (0, CHUNKS)
    interrupted(helsinki, cases, out, origins, 2, figures=False)
    notes = []
    # The finished study at ``out`` is of other prices: replaced only when forced.
    other = run_and_write_study(helsinki, cases, out, StudyOptions(
        origins=origins, prices=vpcro.Prices(gasoline_usd_per_gal=2.5), seed=3,
        figures=False, pairs_per_chunk=CHUNK, force=True),
        callbacks=StudyCallbacks(note=notes.append)).result
    assert (other.chunks_resumed, other.chunks_computed) == (0, CHUNKS)
    assert len(notes) == 1 and "unfinished run of other inputs" in notes[0]
    assert "starting over" in notes[0]
    assert other.summary.to_dict() == run_study(
        helsinki, cases, origins=origins, seed=3,
        prices=vpcro.Prices(gasoline_usd_per_gal=2.5)).summary.to_dict()


_CHILD = textwrap.dedent("""
    import sys, time
    import vpcro
    from vpcro.study import make_cases, pick_origins
    from vpcro.study.output import StudyCallbacks, StudyOptions, run_and_write_study
    net = vpcro.load_network("helsinki")
    lib = vpcro.load_vehicles()
    cases = make_cases([lib[v] for v in ("CV", "HEV", "PHEV20", "BEV100")], [0.9, 0.3],
                       ["PHEV20"])
    def slow(done, total):
        time.sleep(float(sys.argv[2]))
    run_and_write_study(net, cases, sys.argv[1], StudyOptions(
        origins=pick_origins(net, 30, 3), seed=3, pairs_per_chunk=%d),
        callbacks=StudyCallbacks(routing=slow))
""" % CHUNK)


def test_a_study_killed_with_sigkill_resumes_to_the_same_folder(helsinki, cases, origins,
                                                                tmp_path, uninterrupted):
    out = tmp_path / "study"
    child = subprocess.Popen([sys.executable, "-c", _CHILD, str(out), "0.4"])
    marks = work_folder(out) / CHECKPOINT
    deadline = time.monotonic() + 120
    while len(list(marks.glob("job-*.json"))) < 4 and time.monotonic() < deadline:
        assert child.poll() is None, "the run ended before it was killed"
        time.sleep(0.02)
    child.send_signal(signal.SIGKILL)
    child.wait()
    finished = len(list(marks.glob("job-*.json")))
    assert 4 <= finished < CHUNKS and not out.exists()
    result = run_and_write_study(helsinki, cases, out, StudyOptions(
        origins=origins, seed=3, pairs_per_chunk=CHUNK)).result
    assert (result.chunks_resumed, result.chunks_computed) == (finished, CHUNKS - finished)
    assert digests(out) == digests(uninterrupted[0])


def test_two_runs_never_write_one_folder(helsinki, cases, origins, tmp_path):
    import fcntl

    out = tmp_path / "study"
    work = work_folder(out)
    work.mkdir()
    fd = os.open(work, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)  # as a live run holds it
        with pytest.raises(VpcroError, match="another vpcro run is writing this study"):
            run_and_write_study(helsinki, cases, out, StudyOptions(origins=origins[:2],
                                                                   figures=False))
    finally:
        os.close(fd)
    assert not out.exists()


def test_a_folder_vpcro_did_not_make_is_never_taken_as_its_work(helsinki, cases, tmp_path):
    out = tmp_path / "study"
    work = work_folder(out)
    work.mkdir()
    (work / "mine.txt").write_text("a user's file")
    with pytest.raises(VpcroError, match="is not the unfinished study vpcro writes there"):
        run_and_write_study(helsinki, cases, out, StudyOptions(origins=np.arange(2),
                                                               figures=False))
    assert (work / "mine.txt").read_text() == "a user's file"


# ---------------------------------------------------------------------------------------------
# On a Dask cluster
# ---------------------------------------------------------------------------------------------

def test_a_local_dask_cluster_gives_the_in_process_study(helsinki, cases, origins, tmp_path,
                                                         uninterrupted):
    pytest.importorskip("distributed")
    out = tmp_path / "study"
    seen = []
    result = run_and_write_study(helsinki, cases, out, StudyOptions(
        origins=origins, seed=3, pairs_per_chunk=CHUNK, cluster="local:2"),
        callbacks=StudyCallbacks(routing=lambda d, t: seen.append((d, t)))).result
    assert result.chunks_computed == CHUNKS and seen[-1] == (CHUNKS, CHUNKS)
    assert result.summary.to_dict() == uninterrupted[1].summary.to_dict()
    assert digests(out) == digests(uninterrupted[0])  # figures drawn on the workers too


class KillOnce:
    """A sink that kills its worker process in the middle of chunk ``number`` before handing
    the chunk to the dataset's writer: once (``flag``, a file, says it happened), or on every
    try (no ``flag``)."""

    def __init__(self, writer: PairsWriter, number: int, flag: Path | None):
        self.writer, self.number, self.flag = writer, number, flag

    def __call__(self, number, chunk):
        if number == self.number and not (self.flag and self.flag.exists()):
            if self.flag:
                self.flag.write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
        return self.writer(number, chunk)

    def complete(self, number, pairs):
        return self.writer.complete(number, pairs)


def _parts_folder(tmp_path: Path) -> Path:
    from vpcro._io import MARKER

    folder = tmp_path / "parts"
    folder.mkdir()
    (folder / MARKER).write_text("{}")  # the workers check that they see the study's folder
    return folder


def test_a_killed_dask_worker_is_replaced_and_the_study_completes(helsinki, cases, origins,
                                                                  tmp_path, uninterrupted):
    """On a cluster of worker processes that talk over TCP, as a real one does."""
    distributed = pytest.importorskip("distributed")
    from vpcro.study.cluster import cluster_pool

    folder = _parts_folder(tmp_path)
    flag = tmp_path / "killed"
    writer = PairsWriter(folder, helsinki, cases)
    job = StudyJob(helsinki, cases, origins=origins, seed=3, sink=KillOnce(writer, 2, flag))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://")
        with cluster_pool(cluster.scheduler_address, [job], folder=folder) as pool:
            got = run_studies([job], pool=pool, pairs_per_chunk=CHUNK)[0]
    assert flag.exists()  # a worker died in chunk 2
    assert got.summary.to_dict() == uninterrupted[1].summary.to_dict()
    writer.tidy()
    mine = {k: v for k, v in digests(folder).items() if k.startswith(("routes/", "cases/"))}
    theirs = {k: v for k, v in digests(uninterrupted[0]).items()
              if k.startswith(("routes/", "cases/"))}
    assert mine == theirs


def test_a_chunk_that_kills_every_worker_is_one_line(helsinki, cases, origins, tmp_path):
    distributed = pytest.importorskip("distributed")
    import dask

    from vpcro.study.cluster import cluster_pool

    folder = _parts_folder(tmp_path)
    always = KillOnce(PairsWriter(folder, helsinki, cases), 1, None)
    job = StudyJob(helsinki, cases, origins=origins, seed=3, sink=always)
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), \
            distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                     dashboard_address=None) as cluster:
        with cluster_pool(cluster.scheduler_address, [job], folder=folder) as pool:
            with pytest.raises(VpcroError, match=r"Dask gave up on chunk \d+: the workers it was "
                                                 r"given to died each time"):
                run_studies([job], pool=pool, pairs_per_chunk=CHUNK)


def test_cluster_and_resume_mistakes_are_one_line(capsys, tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    from vpcro.study import cluster

    code, out, err = run_cli(capsys, "study", "helsinki", "--out", tmp_path / "s",
                             "--cluster", "lokal:2")
    assert code != 0 and "--cluster 'lokal:2': give local, local:N" in err
    assert len(err.strip().splitlines()) == 1
    code, out, err = run_cli(capsys, "study", "helsinki", "--out", tmp_path / "s",
                             "--cluster", "local:2", "--workers", "2")
    assert code == 2 and "--workers or --cluster, not both" in err
    code, out, err = run_cli(capsys, "study", "helsinki", "--out", tmp_path / "s",
                             "--resume", "--no-figures")
    assert code != 0 and "no unfinished run of this study to resume" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "s").exists()
    assert not work_folder(tmp_path / "s").exists()  # nothing made for nothing to resume
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 1)
    code, out, err = run_cli(capsys, "study", "helsinki", "--out", tmp_path / "s",
                             "--origins", "3", "--no-figures", "--cluster",
                             "tcp://127.0.0.1:9")
    assert code != 0 and "cannot reach the Dask scheduler" in err
    assert len(err.strip().splitlines()) == 1


def test_a_cluster_without_dask_fails_before_any_work(helsinki, cases, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if it were not installed
    out = tmp_path / "study"
    with pytest.raises(VpcroError, match=r"pip install 'vpcro\[cluster\]'"):
        run_and_write_study(helsinki, cases, out, StudyOptions(origins=np.arange(2),
                                                               cluster="local:2"))
    assert not out.exists() and not work_folder(out).exists()


class _OtherProtocol:
    """A server on 127.0.0.1 that speaks something other than Dask: it sends ``greeting`` to
    each connection (or nothing) and keeps it open, as sshd and an HTTP server do."""

    def __init__(self, greeting: bytes):
        import socket
        import threading

        self.greeting = greeting
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.port = self.sock.getsockname()[1]
        self.held: list = []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.held.append(conn)
            if self.greeting:
                conn.sendall(self.greeting)

    def close(self) -> None:
        self.sock.close()
        for conn in self.held:
            conn.close()


@pytest.mark.parametrize("greeting, says", [
    (b"SSH-2.0-OpenSSH_9.6p1 Ubuntu-3ubuntu13\r\n", "not a Dask scheduler (it began with 'SSH-2.0-"),
    (b"", "sent nothing in 1 s, where a Dask scheduler greets at once"),
])
def test_a_port_of_another_protocol_is_one_line_within_the_timeout(capsys, tmp_path,
                                                                   monkeypatch, greeting, says):
    """An sshd-like banner was read as a 2.82 EiB frame; an HTTP port (which waits for a
    request) hung for minutes."""
    pytest.importorskip("distributed")
    from vpcro.study import cluster

    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 1)
    monkeypatch.setattr(cluster, "GREETING_TIMEOUT_S", 1)
    server = _OtherProtocol(greeting)
    try:
        start = time.monotonic()
        code, out, err = run_cli(capsys, "study", "helsinki", "--out", tmp_path / "s",
                                 "--origins", "3", "--no-figures", "--cluster",
                                 f"tcp://127.0.0.1:{server.port}")
        took = time.monotonic() - start
    finally:
        server.close()
    assert code != 0 and says in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert took < 30


@pytest.mark.parametrize("address, says", [
    ("tcp://[::1", "not an address (Invalid IPv6 URL)"),
    ("tcp://127.0.0.1:99999", "not an address (Port out of range"),
    ("tcp://127.0.0.1:eighty", "not an address (Port could not be cast"),
    ("tcp://:8786", "not an address of the form tcp://HOST:PORT"),
    ("tcp://host:8786/path", "not an address of the form tcp://HOST:PORT"),
    ("http://127.0.0.1:8787", "give local, local:N"),
])
def test_a_malformed_cluster_address_is_one_line_before_any_work(capsys, tmp_path, address,
                                                                 says):
    pytest.importorskip("distributed")
    code, out, err = run_cli(capsys, "study", "helsinki", "--out", tmp_path / "s",
                             "--cluster", address)
    assert code != 0 and f"--cluster {address!r}: {says}" in err, err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "s").exists()
