"""Killed processes, as a user or the system kills them: a worker of ``vpcro study``, ``vpcro
batch`` and ``vpcro serve`` with ``kill -9``, and the command itself, at seeded random moments.

After each: no traceback on stderr, no process of the command's process group alive 5 s later,
and no damaged output (the output is absent or complete, and a run again completes it). A dead
worker is one line on stderr and its work is done again; the run still ends as an
uninterrupted one does. The small Helsinki network keeps each run to a few seconds.
"""

from __future__ import annotations

import json
import os
import random
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

import vpcro

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(),
                                reason="reads processes from /proc")

#: The seed of the moments the kills land at (another seed tries other moments).
SEED = int(os.environ.get("VPCRO_KILL_SEED", "25"))
#: How long a process of a killed command may outlive it, in seconds.
ORPHAN_GRACE_S = 5.0
STUDY = ("study", "helsinki", "--workers", "2", "--no-figures")


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("VPCRO_")}
    src = str(Path(vpcro.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join([src, env.get("PYTHONPATH", "")])
    return env


class Command:
    """``vpcro ARGS`` in its own session (so its process group is its own), output to files."""

    def __init__(self, args: list[str], cwd: Path, name: str = "run"):
        self.out = cwd / f"{name}.stdout"
        self.err = cwd / f"{name}.stderr"
        with open(self.out, "wb") as out, open(self.err, "wb") as err:
            self.proc = subprocess.Popen([sys.executable, "-m", "vpcro", *args], cwd=cwd,
                                         env=_env(), stdout=out, stderr=err,
                                         start_new_session=True)
        self.pid = self.proc.pid

    def wait(self, timeout: float = 120) -> int:
        return self.proc.wait(timeout=timeout)

    def stderr(self) -> str:
        return self.err.read_text(encoding="utf-8", errors="replace")

    def workers(self) -> list[int]:
        """Its worker processes (its children, but for multiprocessing's resource tracker)."""
        found = []
        for task in Path(f"/proc/{self.pid}/task").glob("*"):
            try:
                found += [int(c) for c in (task / "children").read_text().split()]
            except OSError:
                continue
        return [c for c in found if "resource_tracker" not in _cmdline(c)]

    def wait_for_workers(self, count: int, timeout: float = 60) -> list[int]:
        deadline = time.monotonic() + timeout
        while len(now := self.workers()) < count:
            assert self.proc.poll() is None, f"ended before its workers: {self.stderr()}"
            assert time.monotonic() < deadline, f"no {count} workers: {now}"
            time.sleep(0.02)
        return now

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
        self.proc.wait()

    def group(self) -> list[int]:
        """The live processes of its process group (its workers keep it when it dies)."""
        return _group(self.pid)

    def assert_no_orphans(self) -> None:
        deadline = time.monotonic() + ORPHAN_GRACE_S
        while (left := self.group()) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not left, f"alive {ORPHAN_GRACE_S:g} s after their command: " + "; ".join(
            f"{p} {_cmdline(p)[:80]}" for p in left)

    def assert_clean_stderr(self) -> None:
        err = self.stderr()
        assert "Traceback" not in err and "Error:" not in err, err


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def _group(pgid: int) -> list[int]:
    alive = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        # pid (comm) state ppid pgrp ...: comm may hold spaces and parentheses
        state, _, group = stat.rpartition(")")[2].split()[:3]
        if int(group) == pgid and state not in ("Z", "X"):
            alive.append(int(entry.name))
    return alive


def _moment(rng: random.Random, low: float, high: float) -> float:
    return rng.uniform(low, high)


def _sleep_until(start: float, seconds: float) -> None:
    time.sleep(max(0.0, start + seconds - time.monotonic()))


def _read_dataset(folder: Path) -> int:
    """The pairs dataset's rows (it must read whole)."""
    import pyarrow.dataset as ds

    return ds.dataset(folder / "routes", format="parquet").to_table().num_rows


# --- study --------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def study_reference(tmp_path_factory) -> tuple[bytes, int, float]:
    """An uninterrupted study's summary, dataset rows and seconds."""
    folder = tmp_path_factory.mktemp("study-reference")
    begun = time.monotonic()
    run = Command([*STUDY, "--out", "out"], folder)
    assert run.wait() == 0, run.stderr()
    return ((folder / "out" / "summary.json").read_bytes(), _read_dataset(folder / "out"),
            time.monotonic() - begun)


def test_a_killed_study_worker_is_one_line_and_its_chunks_are_computed_again(
        tmp_path, study_reference):
    summary, rows, seconds = study_reference
    rng = random.Random(SEED)
    run = Command([*STUDY, "--out", "out"], tmp_path)
    run.wait_for_workers(1)
    time.sleep(_moment(rng, 0.0, 0.3) * seconds)
    os.kill(run.wait_for_workers(1)[0], signal.SIGKILL)
    assert run.wait() == 0, run.stderr()
    run.assert_clean_stderr()
    assert run.stderr().count("vpcro: a study worker process died (killed, or out of memory); "
                              "computing its work again in new processes") == 1, run.stderr()
    assert (tmp_path / "out" / "summary.json").read_bytes() == summary
    assert _read_dataset(tmp_path / "out") == rows
    run.assert_no_orphans()


def test_a_killed_study_leaves_no_process_and_a_run_again_completes(tmp_path, study_reference):
    summary, rows, seconds = study_reference
    rng = random.Random(SEED + 1)
    run = Command([*STUDY, "--out", "out"], tmp_path)
    run.wait_for_workers(1)
    begun = time.monotonic()
    _sleep_until(begun, _moment(rng, 0.1, 0.6) * seconds)
    run.kill()
    run.assert_no_orphans()
    out = tmp_path / "out"
    assert not out.exists() or (out / "summary.json").read_bytes() == summary
    again = Command([*STUDY, "--out", "out"], tmp_path, "again")
    assert again.wait() == 0, again.stderr()
    again.assert_clean_stderr()
    assert (out / "summary.json").read_bytes() == summary
    assert _read_dataset(out) == rows
    assert not list(tmp_path.glob(".out.vpcro-*")), list(tmp_path.iterdir())


# --- batch --------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def batch_reference(tmp_path_factory) -> tuple[Path, bytes]:
    """A query file big enough for two workers, and its uninterrupted answer."""
    folder = tmp_path_factory.mktemp("batch-reference")
    net = vpcro.load_network("helsinki")
    rng = random.Random(SEED)
    ids = [str(i) for i in net.node_ids]
    lines = ["origin,destination,vehicle"] + [
        f"{rng.choice(ids)},{rng.choice(ids)},{rng.choice(['CV', 'PHEV20', 'BEV100'])}"
        for _ in range(16_000)]
    queries = folder / "queries.csv"
    queries.write_text("\n".join(lines) + "\n", encoding="utf-8")
    run = Command(["batch", "helsinki", str(queries), "--workers", "1", "-o", "out.jsonl"],
                  folder)
    assert run.wait() == 0, run.stderr()
    return queries, (folder / "out.jsonl").read_bytes()


def test_a_killed_batch_worker_is_one_line_and_its_blocks_are_answered_again(
        tmp_path, batch_reference):
    queries, answer = batch_reference
    rng = random.Random(SEED + 2)
    run = Command(["batch", "helsinki", str(queries), "--workers", "2", "-o", "out.jsonl"],
                  tmp_path)
    workers = run.wait_for_workers(2)
    time.sleep(_moment(rng, 0.0, 0.3))  # the workers answer 8 blocks: a second or more
    os.kill(workers[0], signal.SIGKILL)
    assert run.wait() == 0, run.stderr()
    run.assert_clean_stderr()
    assert run.stderr().count("vpcro: a batch worker process died") == 1, run.stderr()
    assert (tmp_path / "out.jsonl").read_bytes() == answer
    run.assert_no_orphans()


def test_a_killed_batch_leaves_no_process_and_a_run_again_tidies_its_leftovers(
        tmp_path, batch_reference):
    queries, answer = batch_reference
    rng = random.Random(SEED + 3)
    run = Command(["batch", "helsinki", str(queries), "--workers", "2", "-o", "out.jsonl"],
                  tmp_path)
    run.wait_for_workers(2)
    time.sleep(_moment(rng, 0.0, 0.3))  # the workers answer 8 blocks: a second or more
    run.kill()
    run.assert_no_orphans()
    out = tmp_path / "out.jsonl"
    assert not out.exists() or out.read_bytes() == answer
    again = Command(["batch", "helsinki", str(queries), "--workers", "2", "-o", "out.jsonl"],
                    tmp_path, "again")
    assert again.wait() == 0, again.stderr()
    again.assert_clean_stderr()
    assert out.read_bytes() == answer
    assert not list(tmp_path.glob(".out.jsonl.vpcro-tmp-*")), list(tmp_path.iterdir())


def test_a_killed_runs_partial_file_is_tidied_by_the_next_write_in_its_folder(tmp_path):
    from vpcro._io import atomic_write_text

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()
    partial = tmp_path / f".answers.jsonl.vpcro-tmp-{dead}-k1ll3d.tmp"  # a killed batch's
    partial.write_text('{"origin": ')
    aside = tmp_path / f".study.vpcro-tmp-{dead}-aside"  # another output's old folder
    aside.mkdir()
    live = tmp_path / f".other.jsonl.vpcro-tmp-{os.getpid()}-busy.tmp"  # being written
    live.write_text("")
    atomic_write_text(tmp_path / "again.jsonl", ["{}\n"])
    assert not partial.exists()
    assert aside.is_dir() and live.exists()
    assert (tmp_path / "again.jsonl").read_text() == "{}\n"


# --- serve --------------------------------------------------------------------------------

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _healthy(port: int) -> bool:
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=5) as resp:
            return resp.status == 200 and json.loads(resp.read()) is not None
    except OSError:
        return False


def _serve(tmp_path: Path) -> tuple[Command, int]:
    port = _free_port()
    return Command(["serve", "helsinki", "--workers", "2", "--port", str(port)], tmp_path), port


def test_a_serve_worker_killed_as_it_starts_is_started_again_and_a_killed_server_leaves_none(
        tmp_path):
    rng = random.Random(SEED + 4)
    run, port = _serve(tmp_path)
    try:
        workers = run.wait_for_workers(2)
        time.sleep(_moment(rng, 0.0, 1.0))  # within its first seconds: still loading
        os.kill(workers[0], signal.SIGKILL)
        deadline = time.monotonic() + 60
        while not (len(now := run.workers()) == 2 and workers[0] not in now
                   and _healthy(port)):
            assert run.proc.poll() is None, run.stderr()
            assert time.monotonic() < deadline, f"not serving again: {now}"
            time.sleep(0.1)
        assert all(_healthy(port) for _ in range(10))
        assert run.proc.poll() is None
        time.sleep(_moment(rng, 0.0, 1.0))
    finally:
        run.kill()
    run.assert_clean_stderr()
    assert "vpcro: a worker exited with code -9 as it started; starting another in 0.5 s" \
        in run.stderr(), run.stderr()
    run.assert_no_orphans()
