"""Outputs are whole or absent, never destroy what a user owns, and a dead run's leftovers go.

The kill tests run a writer in a child process that SIGKILLs itself at its k-th step (every
rename, exchange, removal and file write), for every k, and then look at what is on disk.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from vpcro._errors import VpcroError
from vpcro._io import (
    MARKER,
    atomic_write_text,
    check_output_folder,
    read_bytes,
    read_csv,
    refuse_overwriting_inputs,
    remove_leftovers,
    write_folder,
)


def _fill(label: str, files: int = 3):
    def fill(folder: Path) -> None:
        for i in range(files):
            (folder / f"part{i}.txt").write_text(f"{label} {i}\n")
    return fill


def _content(folder: Path) -> dict[str, str]:
    return {p.name: p.read_text() for p in sorted(folder.iterdir()) if p.name != MARKER}


def test_a_new_folder_is_written_with_the_marker(tmp_path):
    out = write_folder(tmp_path / "study", _fill("new"), kind="study")
    assert _content(out) == {f"part{i}.txt": f"new {i}\n" for i in range(3)}
    assert (out / MARKER).is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study"]


def test_a_folder_vpcro_wrote_is_replaced_whole(tmp_path):
    write_folder(tmp_path / "study", _fill("old", 5), kind="study")
    write_folder(tmp_path / "study", _fill("new", 2), kind="study")
    assert _content(tmp_path / "study") == {"part0.txt": "new 0\n", "part1.txt": "new 1\n"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study"]


def test_an_empty_folder_may_be_written(tmp_path):
    (tmp_path / "study").mkdir()
    write_folder(tmp_path / "study", _fill("new"), kind="study")
    assert len(_content(tmp_path / "study")) == 3


def test_a_users_folder_is_never_replaced(tmp_path):
    mine = tmp_path / "thesis"
    mine.mkdir()
    (mine / "thesis.docx").write_bytes(b"years of work")
    with pytest.raises(VpcroError, match=r"thesis: is a folder vpcro did not write"):
        write_folder(mine, _fill("new"), kind="study")
    assert (mine / "thesis.docx").read_bytes() == b"years of work"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["thesis"]


@pytest.mark.parametrize("where", [".", "..", "/", "~", "cwd-absolute"])
def test_the_root_home_and_current_folders_are_refused(tmp_path, monkeypatch, where):
    here = tmp_path / "a" / "b"
    here.mkdir(parents=True)
    monkeypatch.chdir(here)
    monkeypatch.setenv("HOME", str(tmp_path / "a"))
    target = {"~": str(tmp_path / "a"), "cwd-absolute": str(here)}.get(where, where)
    with pytest.raises(VpcroError, match="refusing to replace this folder"):
        check_output_folder(target, kind="study")


def test_a_file_is_not_a_folder_and_a_folder_holding_an_input_is_refused(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(VpcroError, match="exists and is not a folder"):
        check_output_folder(tmp_path / "f", kind="study")
    write_folder(tmp_path / "study", _fill("old"), kind="study")
    net = tmp_path / "study" / "net.geojson"
    net.write_text("{}")
    with pytest.raises(VpcroError, match="holds the input"):
        check_output_folder(tmp_path / "study", kind="study", inputs=[net])


def test_an_output_that_is_an_input_is_refused(tmp_path):
    src = tmp_path / "log.csv"
    src.write_text("data")
    os.link(src, tmp_path / "hard.csv")
    for output in (src, tmp_path / "hard.csv", tmp_path / "." / "log.csv"):
        with pytest.raises(VpcroError, match="is also an input"):
            refuse_overwriting_inputs(output, [src])
    refuse_overwriting_inputs(tmp_path / "new.csv", [src])  # does not exist yet: fine
    assert src.read_text() == "data"


def test_a_failed_write_names_the_file_and_leaves_the_old_one(tmp_path):
    out = tmp_path / "out.txt"
    out.write_text("old")

    def chunks():
        yield "half"
        raise OSError(28, "No space left on device")

    with pytest.raises(VpcroError, match=r"out\.txt: cannot write: No space left on device"):
        atomic_write_text(out, chunks())
    assert out.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


def test_dead_runs_leftovers_are_removed_and_live_ones_kept(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    stale_file = tmp_path / f".out.jsonl.vpcro-tmp-{dead}-abc.tmp"
    stale_dir = tmp_path / f".study.vpcro-tmp-{dead}-xyz"
    live_file = tmp_path / f".out.jsonl.vpcro-tmp-{os.getpid()}-abc.tmp"
    not_ours = tmp_path / f".study.vpcro-tmp-{dead}-mine"
    stale_file.write_text("partial")
    stale_dir.mkdir()
    (stale_dir / MARKER).write_text("{}")
    (stale_dir / "routes").mkdir()  # a killed study's half-written pairs dataset
    (stale_dir / "routes" / "part-00000.parquet").write_bytes(b"199 MB")
    live_file.write_text("being written")
    not_ours.mkdir()
    (not_ours / "thesis.docx").write_text("mine")
    remove_leftovers(tmp_path / "out.jsonl")
    remove_leftovers(tmp_path / "study")
    assert not stale_file.exists() and not stale_dir.exists()
    assert live_file.exists() and (not_ours / "thesis.docx").exists()


def test_reading_refuses_devices_and_oversized_files(tmp_path):
    with pytest.raises(VpcroError, match="not a regular file"):
        read_bytes("/dev/zero", "vehicle file")
    big = tmp_path / "big.csv"
    big.write_bytes(b"a,b\n" + b"1,2\n" * 1000)
    with pytest.raises(VpcroError, match=r"big\.csv: queries larger than"):
        read_csv(big, "queries", max_bytes=1000)
    with pytest.raises(VpcroError, match="a folder"):
        read_bytes(tmp_path, "queries")
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(VpcroError, match="not a regular file"):  # and does not hang
        read_bytes(fifo, "vehicle file")


# --- SIGKILL at every step ----------------------------------------------------------------------

_CHILD = textwrap.dedent("""
    import os, shutil, signal, sys
    from pathlib import Path
    import vpcro._io as io_

    out, label, kill_at, mode = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3]), sys.argv[4]
    steps = [0]

    def step():
        steps[0] += 1
        if steps[0] == kill_at:
            os.kill(os.getpid(), signal.SIGKILL)

    def counted(real):
        def f(*a, **kw):
            step()
            result = real(*a, **kw)
            step()
            return result
        return f

    if mode == "renames":
        io_._renameat2 = lambda: None  # a system without the exchange: two renames
    io_.exchange = counted(io_.exchange)
    io_.os.rename = counted(os.rename)
    io_.shutil.rmtree = counted(shutil.rmtree)

    def fill(folder):
        for i in range(3):
            step()
            with open(folder / f"part{i}.txt", "w") as fh:
                fh.write(label + " ")
                step()
                fh.write(str(i) + chr(10))
    io_.write_folder(out, fill, kind="study")
    print("steps", steps[0])
""")


def _run_child(out: Path, label: str, kill_at: int, mode: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", _CHILD, str(out), label, str(kill_at), mode],
                          capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("mode", ["exchange", "renames"])
def test_a_kill_at_any_step_leaves_the_old_or_the_new_folder(tmp_path, mode, monkeypatch):
    old = {f"part{i}.txt": f"old {i}\n" for i in range(3)}
    new = {f"part{i}.txt": f"new {i}\n" for i in range(3)}
    if mode == "renames":
        monkeypatch.setattr("vpcro._io._renameat2", lambda: None)
    write_folder(tmp_path / "probe", _fill("old"), kind="study")
    probe = _run_child(tmp_path / "probe", "new", 0, mode)  # a replace, to count its steps
    assert probe.returncode == 0, probe.stderr
    total = int(probe.stdout.split()[-1])
    seen_new = seen_old = 0
    for k in range(1, total + 1):
        case = tmp_path / f"k{k}"
        case.mkdir()
        out = case / "study"
        write_folder(out, _fill("old"), kind="study")
        killed = _run_child(out, "new", k, mode)
        assert killed.returncode == -9, (k, killed.stderr)
        found = _content(out) if out.is_dir() else None
        if found is None:
            # Only the two-rename fallback can be caught between its renames; the next write
            # of the folder puts the old one back first.
            assert mode == "renames", k
            check_output_folder(out, kind="study")
            write_folder(out, _fill("again"), kind="study")
            assert _content(out) == {f"part{i}.txt": f"again {i}\n" for i in range(3)}
        else:
            assert found in (old, new), (k, found)
            seen_new += found == new
            seen_old += found == old
        # A later complete run removes everything the dead run left.
        write_folder(out, _fill("final"), kind="study")
        assert sorted(p.name for p in case.iterdir()) == ["study"], k
    assert seen_old and seen_new
