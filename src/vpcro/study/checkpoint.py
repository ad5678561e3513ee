"""A study's checkpoint: the chunks a run has finished, so that a killed run resumes.

A study is written in its work folder (``_io.work_folder``), which a killed or failed run leaves
as it is. The folder's ``.checkpoint/`` holds:

- ``manifest.json``: the run's key, a sha256 of everything that decides what its chunks hold
  (the version of vpcro, every study's network, cases, prices and origins, the chunk size);
- one record per finished chunk, ``job-J-chunk-NNNNN.json``: the chunk's tally
  (``stats.Tally.to_dict``, exact), the seconds its parts took to write, and each part's path,
  size and BLAKE2b hash (``Written``, computed from the bytes as they were written), under a
  sha256 of the record's own content. A record is written (atomically) once the chunk's parts
  are in place, so a record names a finished chunk.

The next run with the same key takes the recorded tallies and computes only the other chunks;
since tallies merge exactly in any order and each chunk's parts depend only on the chunk, it
ends with the summary and dataset an uninterrupted run writes. A record is taken only when its
checksum holds and every part it names is there with its size and hash (``PairsWriter.check``);
any other record (damaged, edited, too large, or a part overwritten or swapped) is a chunk to
compute again, with the reason (``Checkpoint.resume``). A run with another key starts over: the
folder is vpcro's, and what it holds belongs to inputs no longer asked for.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .._io import MARKER, atomic_write_text
from .._version import __version__
from ..core.network import Network
from .stats import Tally

#: The checkpoint's folder inside a study's work folder; removed before the study takes its
#: place.
CHECKPOINT = ".checkpoint"
MANIFEST = "manifest.json"
#: The largest record read, in bytes: Porto's 8 cases make 112 kB; anything far larger is not a
#: record vpcro wrote, and is not parsed.
RECORD_LIMIT = 1 << 24


@dataclass(frozen=True)
class Written:
    """What a sink wrote for one chunk: the seconds it took and each file it wrote.

    Attributes
    ----------
    seconds : float
    parts : dict of str to (int, str)
        Path relative to the sink's folder (``/``-separated) -> (bytes, BLAKE2b hex digest).
    """

    seconds: float = 0.0
    parts: Mapping[str, tuple[int, str]] = field(default_factory=dict)


def sink_seconds(written: Written | float | None) -> float:
    """The seconds a sink's answer says it took (a ``Written``, a number, or None)."""
    if isinstance(written, Written):
        return written.seconds
    return float(written or 0.0)


@dataclass(frozen=True)
class Record:
    """A finished chunk as its checkpoint record holds it."""

    tally: Tally
    written: Written


def _body_digest(body: Any) -> str:
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":"),
                                     allow_nan=False).encode()).hexdigest()


def network_digest(net: Network) -> str:
    """The sha256 of a network's nodes, segments and traffic (what a study's numbers depend
    on)."""
    h = hashlib.sha256(repr(net.node_ids).encode())
    for a in (net.lon, net.lat, net.tail, net.head, net.length_mi, net.time_h, net.traffic):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def run_key(jobs: Sequence, pairs_per_chunk: int) -> str:
    """The key of a run of ``run.run_studies(jobs)``: equal keys, equal chunks (whether the
    report's map trips are picked, which happens after the chunks, does not count).

    Parameters
    ----------
    jobs : sequence of run.StudyJob
    pairs_per_chunk : int

    Returns
    -------
    str
        A sha256, in hexadecimal.
    """
    doc = {"vpcro": __version__, "pairs_per_chunk": pairs_per_chunk, "jobs": [
        {"network": network_digest(j.net),
         "cases": [{"vehicle": c.vehicle.to_dict(), "soc": c.soc} for c in j.cases],
         "prices": j.prices.to_dict(),
         "origins": hashlib.sha256(np.asarray(
             np.arange(j.net.n_nodes) if j.origins is None else j.origins,
             dtype=np.int64).tobytes()).hexdigest(),
         "seed": j.seed, "pairs": j.sink is not None,
         # Only when asked for, so that the key of a study without them is as it was.
         **({"values_of_time": list(j.values_of_time)} if j.values_of_time else {})}
        for j in jobs]}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


class Checkpoint:
    """The finished chunks of a run, in a work folder (see the module docstring).

    Attributes
    ----------
    folder : Path
        The work folder.
    """

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)

    @property
    def path(self) -> Path:
        """The checkpoint's own folder, inside the work folder."""
        return self.folder / CHECKPOINT

    @staticmethod
    def matches(folder: str | Path, key: str) -> bool:
        """Whether ``folder`` holds a checkpoint of the run ``key``."""
        try:
            doc = json.loads((Path(folder) / CHECKPOINT / MANIFEST).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return False
        return isinstance(doc, dict) and doc.get("key") == key

    @classmethod
    def open(cls, folder: str | Path, key: str, *, fresh: bool = False) -> Checkpoint:
        """The checkpoint of the run ``key`` in ``folder``: the one there (unless ``fresh``),
        or a new one after emptying the folder of the work of another run (all but vpcro's
        marker)."""
        folder = Path(folder)
        manifest = folder / CHECKPOINT / MANIFEST
        if not fresh and cls.matches(folder, key):
            return cls(folder)
        for entry in folder.iterdir():
            if entry.name == MARKER:
                continue
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
        (folder / CHECKPOINT).mkdir()
        atomic_write_text(manifest, [json.dumps({"written_by": "vpcro", "key": key}) + "\n"])
        return cls(folder)

    def _record(self, job: int, number: int) -> Path:
        return self.path / f"job-{job}-chunk-{number:05d}.json"

    def read(self, job: int, number: int) -> tuple[Record | None, str | None]:
        """Chunk ``number`` of job ``job`` as recorded: (the record, None); (None, None) when
        there is no record; (None, why) when there is one that does not check out."""
        path = self._record(job, number)
        try:
            with open(path, "rb") as f:
                raw = f.read(RECORD_LIMIT + 1)
        except FileNotFoundError:
            return None, None
        except OSError:
            return None, "its record cannot be read"
        if len(raw) > RECORD_LIMIT:
            return None, "its record is too large"
        try:
            doc = json.loads(raw.decode("utf-8"))
            body = doc["record"]
            if doc.get("sha256") != _body_digest(body):
                return None, "its record's checksum does not match"
            if (body["job"], body["chunk"]) != (job, number):
                return None, "its record is another chunk's"
            parts = {str(k): (int(size), str(h)) for k, (size, h) in body["parts"].items()}
            return Record(Tally.from_dict(body["tally"]),
                          Written(float(body["seconds"]), parts)), None
        except Exception:
            # Anything unreadable (malformed JSON, nesting deep enough for a RecursionError,
            # fields of the wrong kind, a record of an older vpcro) is a damaged record: the
            # chunk is computed again, never a traceback.
            return None, "its record is damaged"

    def resume(self, job: int, number: int, sink: Any) -> tuple[Record | None, str | None]:
        """A finished chunk to take instead of computing it: as ``read``, and only if ``sink``
        (when it can, ``check(number, parts)``) finds every part the record names in place,
        with its size and hash; otherwise (None, why)."""
        found, why = self.read(job, number)
        if found is None or sink is None:
            return found, why
        check = getattr(sink, "check", None)
        if check is not None:
            why = check(number, found.written.parts)
        else:
            complete = getattr(sink, "complete", None)
            if complete is not None and not complete(number, found.tally.pairs):
                why = "its parts are not whole"
        return (found, None) if why is None else (None, why)

    def finished(self, job: int, number: int) -> tuple[Tally, float] | None:
        """A finished chunk's tally and the seconds its parts took, or None (no record, or
        one that does not check out)."""
        found, _ = self.read(job, number)
        return None if found is None else (found.tally, found.written.seconds)

    def record(self, job: int, number: int, tally: Tally,
               written: Written | float | None) -> None:
        """Record a chunk as finished (its parts must be in place): ``written`` is what the
        sink said it wrote (or only its seconds)."""
        parts = written.parts if isinstance(written, Written) else {}
        body = {"job": job, "chunk": number, "tally": tally.to_dict(),
                "seconds": sink_seconds(written),
                "parts": {k: [size, h] for k, (size, h) in sorted(parts.items())}}
        atomic_write_text(self._record(job, number), [json.dumps(
            {"sha256": _body_digest(body), "record": body}, allow_nan=False)])

    def count(self) -> int:
        """How many chunks are recorded."""
        return sum(1 for _ in self.path.glob("job-*-chunk-*.json"))

    def remove(self) -> None:
        """Remove the checkpoint (the study is complete)."""
        shutil.rmtree(self.path, ignore_errors=True)
