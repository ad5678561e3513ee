"""The study on a Dask cluster (``vpcro study --cluster``): its chunks of origins computed by
the workers of ``dask.distributed``, which schedules them, moves them off a lost worker and
retries them there.

``cluster_pool`` gives ``run.run_studies`` a ``run.StudyPool`` on a cluster: a
``distributed.LocalCluster`` of worker processes on this machine (``local`` or ``local:N``),
or the scheduler at an address (``tcp://HOST:8786``). The studies (networks, cases and the
dataset's writer) reach each worker once, in a worker plugin that Dask also hands to every
worker that joins later, a restarted one included; a task names only its chunk.

On a ``LocalCluster`` the networks travel as paths (``run.shared_jobs``): each worker maps the
folder a network was loaded from (or the private folder a GeoJSON network is written to once),
so that the workers share one copy of its arrays in the page cache and none unpickles its own.
The workers of a scheduler's address may be on other machines, which cannot map this one's
files: they are sent the arrays, as before (``Network.in_memory``).

Each worker writes its chunks' parts into the study's folder itself, so the folder must be on a
file system that every worker sees at the same path (on one machine it is; on a cluster, a
shared one such as NFS): ``cluster_pool`` checks that it is before the first chunk.
"""

from __future__ import annotations

import logging
import os
import re
import socket
import struct
import time
import uuid
from concurrent.futures import Future
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Sequence
from urllib.parse import urlsplit

from .._errors import VpcroError
from .run import StudyJob, StudyPool, default_workers, install_jobs, shared_jobs

#: The most worker processes ``local:N`` starts (more is a typo, not a machine).
MAX_LOCAL_WORKERS = 1024
#: Seconds to wait for a scheduler to answer.
CONNECT_TIMEOUT_S = 20
#: Seconds a scheduler may take to send its greeting once connected (it sends one at once).
GREETING_TIMEOUT_S = 10
#: The port a Dask scheduler listens on unless told otherwise.
DEFAULT_SCHEDULER_PORT = 8786
#: The largest greeting frame a scheduler sends (its handshake is a few hundred bytes).
_MAX_GREETING_BYTES = 1 << 20
_LOCAL = re.compile(r"^local(?::(?P<n>[0-9]+))?$")
_SCHEMES = ("tcp", "tls", "inproc", "ucx")
_ACCEPTED = "give local, local:N (N worker processes on this machine) or a scheduler's " \
            "address such as tcp://HOST:8786"


def parse_cluster(spec: str) -> tuple[str, int | str]:
    """What ``--cluster`` names: ``("local", workers)`` or ``("address", address)``.

    Raises
    ------
    VpcroError
        For anything else, saying what is accepted.
    """
    text = spec.strip()
    m = _LOCAL.match(text)
    if m:
        n = int(m["n"]) if m["n"] is not None else default_workers()
        if not 1 <= n <= MAX_LOCAL_WORKERS:
            raise VpcroError(f"--cluster {spec}: the number of local workers must be 1 to "
                             f"{MAX_LOCAL_WORKERS}")
        return "local", n
    if "://" in text:
        _host_port(spec, text)  # a malformed address fails here, not inside Dask
        return "address", text
    raise VpcroError(f"--cluster {spec!r}: {_ACCEPTED}")


def _host_port(spec: str, text: str) -> tuple[str, int] | None:
    """The host and port of a ``tcp://`` or ``tls://`` address (None for other schemes)."""
    try:
        parts = urlsplit(text)
        port = parts.port
        host = parts.hostname
    except ValueError as exc:  # "[::1" without its bracket, a port that is not a number
        raise VpcroError(f"--cluster {spec!r}: not an address ({exc}): {_ACCEPTED}") from None
    if parts.scheme not in _SCHEMES or any(c.isspace() for c in text):
        raise VpcroError(f"--cluster {spec!r}: {_ACCEPTED}")
    if parts.scheme not in ("tcp", "tls"):
        return None
    if not host or parts.path not in ("", "/") or parts.query or parts.fragment \
            or parts.username is not None:
        raise VpcroError(f"--cluster {spec!r}: not an address of the form "
                         f"{parts.scheme}://HOST:PORT: {_ACCEPTED}")
    return host, DEFAULT_SCHEDULER_PORT if port is None else port


def probe_scheduler(spec: str, host: str, port: int) -> None:
    """Check that a Dask scheduler listens at ``host:port`` before Dask's client connects.

    A scheduler greets a new connection at once with a frame whose first 8 bytes are its
    length; Dask's client believes any 8 bytes (an sshd banner reads as exabytes) and waits on
    a server that says nothing (an HTTP port) for minutes. Here both are one line within
    ``CONNECT_TIMEOUT_S`` and ``GREETING_TIMEOUT_S``.

    Raises
    ------
    VpcroError
        When nothing listens there, or what does is not a Dask scheduler.
    """
    where = f"--cluster {spec}"
    try:
        sock = socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S)
    except socket.timeout:
        raise VpcroError(f"{where}: cannot reach the Dask scheduler: no answer in "
                         f"{CONNECT_TIMEOUT_S} s") from None
    except OSError as exc:
        raise VpcroError(f"{where}: cannot reach the Dask scheduler: "
                         f"{exc.strerror or type(exc).__name__}") from None
    got = b""
    try:
        deadline = time.monotonic() + GREETING_TIMEOUT_S
        while len(got) < 8:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            sock.settimeout(left)
            try:
                more = sock.recv(8 - len(got))
            except socket.timeout:
                break
            except OSError:
                more = b""
            if not more:
                if not got:
                    raise VpcroError(f"{where}: the server there closed the connection "
                                     f"without a word: not a Dask scheduler (whose port is "
                                     f"usually {DEFAULT_SCHEDULER_PORT})")
                break
            got += more
    finally:
        sock.close()
    if not got:
        raise VpcroError(f"{where}: the server there sent nothing in {GREETING_TIMEOUT_S} s, "
                         f"where a Dask scheduler greets at once: not a Dask scheduler (a web "
                         f"server, such as the dashboard? the scheduler's port is usually "
                         f"{DEFAULT_SCHEDULER_PORT})")
    size = struct.unpack("Q", got)[0] if len(got) == 8 else None
    if size is None or not 0 < size <= _MAX_GREETING_BYTES:
        shown = got.decode("ascii", "replace").strip() or got.hex()
        raise VpcroError(f"{where}: the server there is not a Dask scheduler (it began with "
                         f"{shown[:40]!r}; the scheduler's port is usually "
                         f"{DEFAULT_SCHEDULER_PORT})")


def check_cluster(spec: str) -> tuple[str, int | str]:
    """``parse_cluster(spec)``, once Dask is known to be installed: before any work."""
    parsed = parse_cluster(spec)
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise VpcroError("--cluster needs Dask's distributed scheduler: pip install "
                         "'vpcro[cluster]'") from None
    return parsed


try:
    from distributed import WorkerPlugin as _WorkerPlugin
except ImportError:  # cluster_pool says what to install
    _WorkerPlugin = object


#: glibc's ``mallopt`` parameters, and the values its dynamic thresholds reach on 64-bit.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MMAP_THRESHOLD_MAX = 32 << 20


def keep_malloc_dynamic() -> bool:
    """Undo, in this process, what Dask's ``MALLOC_TRIM_THRESHOLD_`` does to a study.

    Dask starts its workers with that variable set (so that they give memory back to the
    system eagerly); glibc then also fixes its mmap threshold at 128 KiB, so that every array
    of a chunk (a few MB each) is mapped afresh and faults in page by page: a chunk took 2.5x
    its time in process. Setting the thresholds to where glibc's own dynamic ones end up gives
    the in-process speed back; memory is given back at the end of a chunk, not array by array.
    True when it was done (glibc, with the variable set).
    """
    if "MALLOC_TRIM_THRESHOLD_" not in os.environ:
        return False
    try:
        import ctypes

        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # not glibc
        return False
    return bool(mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_MAX)
                and mallopt(_M_TRIM_THRESHOLD, 2 * _MMAP_THRESHOLD_MAX))


class _StudyPlugin(_WorkerPlugin):
    """Holds a run's studies on every worker, those that join later included."""

    def __init__(self, token: str, jobs: Sequence[StudyJob]):
        self.token = token
        self.jobs = list(jobs)

    def setup(self, worker) -> None:
        keep_malloc_dynamic()
        install_jobs(self.token, self.jobs)

    def teardown(self, worker) -> None:
        install_jobs(self.token, None)


class _DaskPool(StudyPool):
    """A ``StudyPool`` on a Dask client, whose chunks fail in one line when the cluster does."""

    def __init__(self, client, token: str, spec: str):
        super().__init__(client.get_executor(pure=False), token)
        self.client = client
        self.spec = spec

    def share(self, value):
        return self.client.scatter(value, hash=False)

    def chunk(self, index: int, number: int, origins) -> Future:
        inner = super().chunk(index, number, origins)
        outer: Future = Future()

        def done(f: Future) -> None:
            try:
                outer.set_result(f.result())
            except BaseException as exc:  # a CancelledError too: the scheduler went away
                outer.set_exception(self._failure(exc, number))

        inner.add_done_callback(done)
        return outer

    def _failure(self, exc: BaseException, number: int) -> BaseException:
        name = type(exc).__name__
        if name == "KilledWorker":
            return VpcroError(f"--cluster {self.spec}: Dask gave up on chunk {number}: the "
                              f"workers it was given to died each time (out of memory? each "
                              f"worker needs about 2 GB); the finished chunks are kept: the "
                              f"same command resumes")
        if name in ("CancelledError", "CommClosedError", "FutureCancelledError"):
            return VpcroError(f"--cluster {self.spec}: lost the Dask scheduler; the finished "
                              f"chunks are kept: the same command resumes")
        return exc  # an error of the study itself: as it would be in process


def _sees(path: str, marker: str) -> bool:
    return os.path.isfile(os.path.join(path, marker))


@contextmanager
def cluster_pool(spec: str, jobs: Sequence[StudyJob], *, folder: str | Path | None = None
                 ) -> Iterator[StudyPool]:
    """A Dask cluster's workers, holding ``jobs``, as a ``run.StudyPool``.

    Parameters
    ----------
    spec : str
        ``local``, ``local:N`` or a scheduler's address (``parse_cluster``).
    jobs : sequence of StudyJob
        The studies the workers will compute chunks of.
    folder : str or Path, optional
        The folder the workers write into; each must see it (and the vpcro marker in it).

    Yields
    ------
    StudyPool

    Raises
    ------
    VpcroError
        When Dask is not installed, the scheduler cannot be reached, or a worker cannot see
        ``folder``.
    """
    kind, where = check_cluster(spec)
    import dask
    from distributed import Client, LocalCluster

    cluster = None
    try:
        if kind == "local":
            # Processes with one thread each: a chunk is numpy and scipy work that holds the GIL
            # for much of its time.
            # Without MALLOC_TRIM_THRESHOLD_ (see keep_malloc_dynamic), and without the
            # statistical profiler, which samples the task's stack every 10 ms (8% of a chunk).
            with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_":
                                  None, "distributed.worker.profile.enabled": False}):
                cluster = LocalCluster(n_workers=int(where), threads_per_worker=1,
                                       processes=True, dashboard_address=None,
                                       silence_logs=logging.ERROR)
            client = Client(cluster)
        else:
            address = _host_port(spec, str(where))
            if address is not None and str(where).startswith("tcp://"):
                probe_scheduler(spec, *address)
            client = Client(str(where), timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        if cluster is not None:
            cluster.close()
        raise VpcroError(f"--cluster {spec}: cannot reach the Dask scheduler: "
                         f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
                         ) from None
    token = uuid.uuid4().hex
    name = f"vpcro-study-{token}"
    try:
        if folder is not None and kind == "address":
            from .._io import MARKER
            seen = client.run(_sees, str(Path(folder).resolve()), MARKER)
            blind = sorted(w for w, ok in seen.items() if not ok)
            if blind:
                raise VpcroError(f"--cluster {spec}: {len(blind)} of {len(seen)} workers "
                                 f"(first {blind[0]}) cannot see {folder}: the study folder "
                                 f"must be on a file system every worker shares, at the same "
                                 f"path")
        # Local workers map the networks' files (``run.shared_jobs``); a scheduler's may be on
        # other machines, which cannot map this one's: they are sent the arrays.
        with shared_jobs(jobs, by_path=kind == "local") as sent:
            client.register_plugin(_StudyPlugin(token, sent), name=name)
            try:
                yield _DaskPool(client, token, spec)
            finally:
                try:
                    client.unregister_worker_plugin(name)
                except Exception:  # a cluster gone away has nothing left to drop
                    pass
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
