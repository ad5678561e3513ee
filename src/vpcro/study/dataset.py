"""The study's pairs dataset: Parquet files, normalized, one part per chunk of origins.

A study folder holds two datasets:

- ``routes/part-NNNNN.parquet``: the routes that do not depend on the vehicle, once per pair:
  ``origin``, ``destination`` and, for the shortest-distance and shortest-time strategies,
  ``{strategy}_mi``, ``_h``, ``_average_mi``, ``_heavy_mi``, ``_average_h`` and ``_heavy_h``
  (low traffic is the rest: ``mi - average_mi - heavy_mi``);
- ``cases/vehicle=NAME/soc=SOC/part-NNNNN.parquet`` (Hive partitions): per case and pair,
  ``cost_route`` (``distance`` or ``time`` where the least-cost route is that strategy's very
  route, else ``own``), the least-cost route's own sums where it is ``own`` (``cost_mi``,
  ``cost_h``, ``cost_average_mi``, ... ; null elsewhere: they are the route's in ``routes``),
  what each strategy's route costs the vehicle (``distance_usd``, ``time_usd``, ``cost_usd``),
  the least-cost route's ``cost_kwh`` and ``cost_gal``, each strategy's ``_feasible`` and the
  ``changed_vs_distance``, ``changed_vs_time`` and ``changed_vs_top_soc`` flags.

Numbers are float32 (7 significant digits: far finer than any figure of the study, which is
computed in float64 before anything is written, and than the data's own precision); flags are
booleans. Each part is written to a temporary name and renamed, so a part is whole or absent;
its size and BLAKE2b hash, taken from the bytes as they are written, go to the study's
checkpoint (``study.checkpoint``), which takes a part on resume only if it still has both.

Read the columns and cases needed: ``pyarrow.dataset.dataset("vpcro-study/cases",
partitioning="hive").to_table(columns=[...], filter=...)`` (the partition columns ``vehicle``
and ``soc`` are strings; a large study read whole needs gigabytes), or with DuckDB,
``SELECT * FROM
read_parquet('vpcro-study/cases/*/*/*.parquet', hive_partitioning = true)``; join ``routes`` on
``origin, destination``.
"""

from __future__ import annotations

import hashlib
import os
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Sequence
from urllib.parse import quote

import numpy as np

from .._io import fsync_file
from ..core.network import Network
from .pricing import SUM_NAMES
from .cases import BASELINES, STRATEGIES, Case
from .checkpoint import Written
from .chunks import Chunk
from .summary import soc_key

ROUTES = "routes"
CASES = "cases"

#: The routes dataset's name for each of ``SUM_NAMES`` after the strategy's prefix.
_SHORT = {"distance_mi": "mi", "time_h": "h"}
#: The sums written: the low-traffic miles and hours are the rest (``mi - average_mi -
#: heavy_mi``), so they are not.
KEPT_SUMS = tuple(n for n in SUM_NAMES if not n.startswith("low_"))
#: ``cost_route``'s values: the least-cost route is the shortest-distance route, the
#: shortest-time route, or neither.
COST_ROUTES = ("distance", "time", "own")
_DICTIONARY = ("origin", "destination", "cost_route")
#: A part is written as ``.NAME.tmp-PID`` and renamed: a killed writer leaves only that.
_TMP = ".tmp-"


def part_digest(data) -> str:
    """The hash a part is recorded with: BLAKE2b (32 bytes) of its bytes, in hexadecimal."""
    return hashlib.blake2b(data, digest_size=32).hexdigest()


def file_digest(path: Path) -> str:
    """``part_digest`` of a file's bytes, read in blocks."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, lambda: hashlib.blake2b(digest_size=32)).hexdigest()


def _short(name: str) -> str:
    return _SHORT.get(name, name)


def part_name(number: int) -> str:
    """The file name of chunk ``number``'s part."""
    return f"part-{number:05d}.parquet"


def case_folder(case: Case) -> str:
    """A case's partition folder, relative to ``cases/``: ``vehicle=CV/soc=0.9``."""
    # Hive partition values are percent-encoded (pyarrow and DuckDB decode them).
    return f"vehicle={quote(case.vehicle.name, safe='')}/soc={soc_key(case.soc)}"


def _ids(net: Network) -> np.ndarray:
    if all(isinstance(x, (int, np.integer)) and not isinstance(x, bool) for x in net.node_ids):
        return np.asarray(net.node_ids, dtype=np.int64)
    return np.asarray([str(x) for x in net.node_ids], dtype=object)


def _f32(values: np.ndarray) -> np.ndarray:
    return np.asarray(values, dtype=np.float32)


class PairsWriter:
    """Writes each chunk of a study into the pairs dataset of ``folder`` (a ``run_study`` sink).

    Called with a chunk, it writes the chunk's parts and returns the seconds that took.
    """

    def __init__(self, folder: str | Path, net: Network, cases: Sequence[Case]):
        self.folder = Path(folder)
        self.cases = list(cases)
        self._ids = _ids(net)
        self._flusher: ThreadPoolExecutor | None = None

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_flusher": None}  # each process flushes its own parts

    def _flush(self, path: Path) -> None:
        # The study's folder is synced to the disk before it takes its place; a part handed to
        # a thread of its own as soon as it is written is mostly there by then, and the thread
        # waits on the disk while this one computes.
        if self._flusher is None:
            self._flusher = ThreadPoolExecutor(1, thread_name_prefix="vpcro-flush")
        self._flusher.submit(fsync_file, path)

    def _write(self, columns: dict[str, Any], path: Path) -> tuple[int, str]:
        """Write one part (through a temporary name); its size and ``part_digest``."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}{_TMP}{os.getpid()}")
        table = pa.table({k: (pa.array(v.tolist(), type=pa.string())
                              if isinstance(v, np.ndarray) and v.dtype == object else v)
                          for k, v in columns.items()})
        # Dictionaries only where values repeat: on unique floats they cost time and space.
        # Statistics (min and max per row group) where a reader filters: the pair's ends.
        # Into memory first, so that the hash is of the very bytes written (a part is a few
        # MB: hashing it costs a millisecond or two, against the chunk's seconds).
        buffer = pa.BufferOutputStream()
        pq.write_table(table, buffer, compression="zstd", row_group_size=1 << 20,
                       use_dictionary=[k for k in _DICTIONARY if k in columns],
                       write_statistics=["origin", "destination"])
        data = memoryview(buffer.getvalue())
        with open(tmp, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
        self._flush(path)
        return len(data), part_digest(data)

    def __call__(self, number: int, chunk: Chunk) -> Written:
        import pyarrow as pa

        start = time.perf_counter()
        ends = {"origin": self._ids[chunk.origin], "destination": self._ids[chunk.destination]}
        routes = dict(ends)
        for s in BASELINES:
            routes.update({f"{s}_{_short(n)}": _f32(chunk.routes[f"{s}_{n}"])
                           for n in KEPT_SUMS})
        paths = self.parts(number)
        files = {self._name(paths[0]): self._write(routes, paths[0])}
        for case, cols, path in zip(self.cases, chunk.cases, paths[1:]):
            table = dict(ends)
            same = {s: cols[f"cost_is_{s}"] for s in BASELINES}
            code = np.where(same["distance"], 0, np.where(same["time"], 1, 2)).astype(np.int8)
            table["cost_route"] = pa.DictionaryArray.from_arrays(
                code, pa.array(COST_ROUTES, type=pa.string()))
            # Where the least-cost route is a baseline's, its sums are that route's, in routes/:
            # null here, by one validity bitmap for all of them.
            own = code == 2
            valid = pa.array(own).buffers()[1]
            nulls = len(own) - int(np.count_nonzero(own))
            table.update({f"cost_{_short(n)}": pa.Array.from_buffers(
                pa.float32(), len(own), [valid, pa.py_buffer(_f32(cols[f"cost_{n}"]))], nulls)
                for n in KEPT_SUMS})
            table.update({f"{s}_usd": _f32(cols[f"{s}_cost_usd"]) for s in STRATEGIES})
            table["cost_kwh"], table["cost_gal"] = _f32(cols["cost_kwh"]), _f32(cols["cost_gal"])
            table.update({f"{s}_feasible": cols[f"{s}_feasible"] for s in STRATEGIES})
            table.update({f"changed_vs_{o}": cols[f"changed_vs_{o}"] for o in BASELINES})
            table["changed_vs_top_soc"] = cols["changed_vs_top_soc"]
            files[self._name(path)] = self._write(table, path)
        return Written(time.perf_counter() - start, files)

    def _name(self, path: Path) -> str:
        return path.relative_to(self.folder).as_posix()

    def parts(self, number: int) -> list[Path]:
        """The files of chunk ``number``: its routes part, then one part per case."""
        return [self.folder / ROUTES / part_name(number),
                *(self.folder / CASES / case_folder(c) / part_name(number) for c in self.cases)]

    def complete(self, number: int, pairs: int) -> bool:
        """Whether chunk ``number``'s parts are all in place and whole, ``pairs`` rows each (a
        checkpoint's chunk is taken only then)."""
        import pyarrow as pa
        import pyarrow.parquet as pq
        try:
            return all(pq.read_metadata(p).num_rows == pairs for p in self.parts(number))
        except (OSError, pa.ArrowException):
            return False

    def check(self, number: int, parts: dict[str, tuple[int, str]]) -> str | None:
        """Why chunk ``number``'s parts are not those a checkpoint recorded (``parts``, as
        ``Written.parts``), or None when every one is in place with its size and hash."""
        names = [self._name(p) for p in self.parts(number)]
        if sorted(parts) != sorted(names):
            return "its record names other parts than the chunk's"
        for name in names:
            path = self.folder / name
            size, digest = parts[name]
            try:
                if path.stat().st_size != size:
                    return "a part is not the size its record says"
                if file_digest(path) != digest:
                    return "a part's bytes are not those recorded (its hash differs)"
            except OSError:
                return "a part is missing or cannot be read"
        return None

    def tidy(self) -> None:
        """Remove the temporary parts that killed writers left (their chunks were written
        again)."""
        for name in (ROUTES, CASES):
            for leftover in (self.folder / name).rglob(f".part-*{_TMP}*"):
                leftover.unlink(missing_ok=True)


def dataset_bytes(folder: str | Path) -> int:
    """The size of a study folder's pairs datasets, in bytes."""
    folder = Path(folder)
    return sum(p.stat().st_size for name in (ROUTES, CASES)
               for p in (folder / name).rglob("*.parquet"))
