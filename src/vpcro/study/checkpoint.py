"""A study's checkpoint: the chunks a run has finished, so that a killed run resumes.

A study is written in its work folder (``_io.work_folder``), which a killed or failed run leaves
as it is. The folder's ``.checkpoint/`` holds:

- ``manifest.json``: the run's key, a sha256 of everything that decides what its chunks hold
  (the version of vpcro, every study's network, cases, prices and origins, the chunk size);
- one record per finished chunk, ``job-J-chunk-NNNNN.json``: the chunk's tally
  (``stats.Tally.to_dict``, exact) and the seconds its parts took to write. A record is written
  (atomically) once the chunk's parts are in place, so a record names a finished chunk.

The next run with the same key takes the recorded tallies and computes only the other chunks;
since tallies merge exactly in any order and each chunk's parts depend only on the chunk, it
ends with the summary and dataset an uninterrupted run writes. A run with another key starts
over: the folder is vpcro's, and what it holds belongs to inputs no longer asked for.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path
from typing import Sequence

import numpy as np

from .._io import MARKER, atomic_write_text
from .._version import __version__
from ..core.network import Network
from .stats import Tally

#: The checkpoint's folder inside a study's work folder; removed before the study takes its
#: place.
CHECKPOINT = ".checkpoint"
MANIFEST = "manifest.json"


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
         "seed": j.seed, "pairs": j.sink is not None} for j in jobs]}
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

    def finished(self, job: int, number: int) -> tuple[Tally, float] | None:
        """A finished chunk's tally and the seconds its parts took, or None."""
        try:
            doc = json.loads(self._record(job, number).read_text(encoding="utf-8"))
            return Tally.from_dict(doc["tally"]), float(doc["seconds"])
        except (OSError, ValueError, KeyError, TypeError):
            return None  # not finished (or not readable: computed again)

    def record(self, job: int, number: int, tally: Tally, seconds: float | None) -> None:
        """Record a chunk as finished (its parts must be in place)."""
        atomic_write_text(self._record(job, number), [json.dumps(
            {"tally": tally.to_dict(), "seconds": seconds or 0.0}, allow_nan=False)])

    def count(self) -> int:
        """How many chunks are recorded."""
        return sum(1 for _ in self.path.glob("job-*-chunk-*.json"))

    def remove(self) -> None:
        """Remove the checkpoint (the study is complete)."""
        shutil.rmtree(self.path, ignore_errors=True)
