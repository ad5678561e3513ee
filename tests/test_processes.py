"""Worker pools that outlive a dead worker (``_processes.WorkerPool``, ``ordered_map``)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import vpcro
from vpcro._processes import MAX_RESTARTS, WorkerPool, ordered_map


def _die_once(arg: tuple[str, int]) -> int:
    """The square of ``x``, but the first call for 3 kills its own process."""
    marker, x = arg
    if x == 3:
        try:
            fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            pass
        else:
            os.close(fd)
            os._exit(9)
    return x * x


def _die(_: object) -> int:
    os._exit(3)


def test_a_worker_that_dies_has_its_items_computed_again_in_order(tmp_path, capfd):
    marker = str(tmp_path / "died")
    got = list(ordered_map(_die_once, [(marker, x) for x in range(20)], 2, what="a test worker"))
    assert got == [x * x for x in range(20)]
    assert Path(marker).exists()  # it did die
    err = capfd.readouterr().err
    assert err.count("vpcro: a test worker process died (killed, or out of memory); computing "
                     "its work again in new processes") == 1, err


def test_a_pool_computes_the_tasks_of_a_dead_worker_again(tmp_path, capfd):
    marker = str(tmp_path / "died")
    with WorkerPool(2, what="a test worker") as pool:
        got = dict(pool.as_completed({x: (_die_once, ((marker, x),)) for x in range(10)}))
    assert got == {x: x * x for x in range(10)} and Path(marker).exists()
    assert "a test worker process died" in capfd.readouterr().err


def test_workers_that_die_every_time_end_in_one_error():
    with pytest.raises(vpcro.VpcroError,
                       match=f"a test worker process died {MAX_RESTARTS + 1} times in a row"):
        list(ordered_map(_die, range(4), 2, what="a test worker"))
    with WorkerPool(2, what="a test worker") as pool, pytest.raises(vpcro.VpcroError):
        dict(pool.as_completed({x: (_die, (x,)) for x in range(4)}))


_ORPHAN = """
import os, signal, sys, time
from pathlib import Path
from vpcro import _processes
if sys.argv[1] == "watch":  # as where the system cannot signal a parent's end
    _processes._signal_on_parent_death = lambda: False

def nap(x):
    time.sleep(60)
    return x

def vanish(*_):
    tasks = Path("/proc/self/task").glob("*")
    kids = [c for t in tasks for c in (t / "children").read_text().split()]
    Path(sys.argv[2]).write_text(" ".join(kids))
    os._exit(0)  # dies without a word to its workers, as kill -9 would

if __name__ == "__main__":
    signal.signal(signal.SIGALRM, vanish)
    signal.alarm(2)
    list(_processes.ordered_map(nap, range(2), 2))
"""


def _running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads processes from /proc")
@pytest.mark.parametrize("how", ["signal", "watch"])
def test_a_worker_ends_with_its_parent(tmp_path, how):
    import subprocess
    import sys
    import time

    script = tmp_path / "orphan.py"
    script.write_text(_ORPHAN, encoding="utf-8")
    # Its workers' output is not piped here: a worker left alive would hold the pipe open.
    listed = tmp_path / "workers"
    subprocess.run([sys.executable, str(script), how, str(listed)], timeout=60,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   env={**os.environ, "PYTHONPATH": os.pathsep.join(
                       [str(Path(vpcro.__file__).parents[1]), os.environ.get("PYTHONPATH", "")])})
    workers = [int(c) for c in listed.read_text().split()]
    assert len(workers) == 2, workers
    deadline = time.monotonic() + 5
    while any(map(_running, workers)) and time.monotonic() < deadline:
        time.sleep(0.05)
    alive = [w for w in workers if _running(w)]
    for w in alive:
        os.kill(w, 9)
    assert not alive, f"workers outlived their parent ({how}): {alive}"
