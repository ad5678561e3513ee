"""Customized metrics in files of a folder that several processes share (a service's workers):
each metric is customized once, straight into a file's mapped pages, and mapped read-only by
every process that needs it, so that its pages are in memory once (the page cache's) whatever
the number of workers, and a metric dropped from one process's cache is mapped again, not
customized again.

A file is ``KEY.metric`` (``KEY``: the sha256 of the metric's key), written under a temporary
name and renamed when whole: a header of ``HEADER_BYTES`` (JSON: the kind, the hierarchy's
identity, the key, the sizes, and each array's place, length and CRC-32), then the weights
per segment and the arcs' arrays (``cch.ARCS``), each from a page boundary. A file is mapped
only once everything in its header is checked against the hierarchy asking for it and every
array's CRC-32 against its bytes: a damaged file (a stray write, a truncation) or one made for
another hierarchy is refused, and customized again in its place, never read (a shortcut's
middle node out of range would be read out of bounds by the compiled queries). The folder is
the service's own (``_io.private_folder``): the check is against damage, not tampering.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import mmap
import os
import tempfile
import weakref
import zlib
from pathlib import Path
from typing import Callable

import numpy as np

from .._errors import VpcroError
from .._io import _TEMP_SUFFIX, _temp_prefix
from ..core import cch

KIND = "vpcro customized metric"
SUFFIX = ".metric"
#: The header's bytes, before the first array (a page, so that the arrays are page-aligned).
HEADER_BYTES = mmap.PAGESIZE if mmap.PAGESIZE >= 4096 else 4096
#: CRC-32 over at most this many bytes at a time (the check reads a metric's pages once).
_CHUNK = 64 << 20

_IDENTITIES: weakref.WeakKeyDictionary[cch.Hierarchy, str] = weakref.WeakKeyDictionary()


def identity(hierarchy: cch.Hierarchy) -> str:
    """The sha256 of what a metric's arrays depend on besides its weights: the node order and
    each segment's arc, with the sizes (computed once per hierarchy)."""
    found = _IDENTITIES.get(hierarchy)
    if found is None:
        h = hashlib.sha256(np.array([hierarchy.net.n_nodes, len(hierarchy.seg_arc),
                                     hierarchy.n_arcs], dtype="<i8").tobytes())
        for a in (hierarchy.order, hierarchy.seg_arc, hierarchy.seg_up):
            h.update(np.ascontiguousarray(a).tobytes())
        found = _IDENTITIES[hierarchy] = h.hexdigest()
    return found


def _layout(n_segments: int, n_arcs: int) -> tuple[list[tuple[str, np.dtype, int, int]], int]:
    """Each array's name, dtype, length and offset, and the file's size."""
    arrays, offset = [], HEADER_BYTES
    for name, dtype, length in (("weights", np.dtype("<f8"), n_segments),
                                *((n, np.dtype(d).newbyteorder("<"), n_arcs)
                                  for n, d in cch.ARCS)):
        arrays.append((name, dtype, length, offset))
        offset += -(-length * dtype.itemsize // HEADER_BYTES) * HEADER_BYTES
    return arrays, offset


def _crc(a: np.ndarray) -> int:
    raw = a.reshape(-1).view(np.uint8)
    crc = 0
    for start in range(0, len(raw), _CHUNK):
        crc = zlib.crc32(raw[start:start + _CHUNK], crc)
    return crc


class MetricFiles:
    """The customized metrics of a folder (``PointEngine.store``).

    Parameters
    ----------
    folder
        An existing folder of this process's (and its workers'), where metric files are
        written and read.
    max_bytes
        The most bytes of metric files the folder keeps (None: no bound): past it, writing one
        removes those least recently written or read (a process that still maps one keeps
        its pages until it drops it), so that a service's one-off vehicles cannot fill the
        disk.
    """

    def __init__(self, folder: str | Path, max_bytes: int | None = None):
        self.folder = Path(folder)
        self.max_bytes = max_bytes
        #: Files refused (damaged, or of another hierarchy) and customized again.
        self.refused = 0

    def path(self, key: tuple) -> Path:
        """The file of the metric ``key``."""
        return self.folder / (hashlib.sha256(repr(key).encode()).hexdigest()[:32] + SUFFIX)

    def metric(self, key: tuple, hierarchy: cch.Hierarchy,
               weights: Callable[[], np.ndarray]) -> tuple[cch.Metric, bool]:
        """The metric ``key`` of ``hierarchy``: mapped from its file when that checks out,
        else customized (``weights()``) into a new file, then mapped; and whether it was
        customized. Processes asking for the same metric at once wait for the one customizing
        it (a lock beside the file).

        Raises
        ------
        VpcroError
            When the folder cannot be written (naming it and the reason).
        """
        path = self.path(key)
        found = self.read(key, hierarchy, path)
        if found is not None:
            return found, False
        try:
            with open(path.with_suffix(".lock"), "a") as lock:
                fcntl.flock(lock, fcntl.LOCK_EX)
                found = self.read(key, hierarchy, path)  # written meanwhile by another process
                if found is not None:
                    return found, False
                return self._write(key, hierarchy, np.asarray(weights(), dtype=float),
                                   path), True
        except OSError as exc:
            raise VpcroError(f"{self.folder}: cannot write a customized metric: "
                             f"{exc.strerror or exc}") from None

    def read(self, key: tuple, hierarchy: cch.Hierarchy,
             path: Path | None = None) -> cch.Metric | None:
        """The metric ``key`` mapped from its file, or None where there is none, or where it
        does not check out (counted in ``refused``; it is then written again)."""
        path = self.path(key) if path is None else path
        try:
            with open(path, "rb") as fh:
                head = fh.read(HEADER_BYTES)
                size = os.fstat(fh.fileno()).st_size
        except FileNotFoundError:
            return None
        except OSError:
            self.refused += 1
            return None
        arrays, total = _layout(len(hierarchy.seg_arc), hierarchy.n_arcs)
        try:
            doc = json.loads(head.rstrip(b" \n\0"))
            ok = (isinstance(doc, dict) and doc.get("kind") == KIND
                  and doc.get("identity") == identity(hierarchy) and doc.get("key") == repr(key)
                  and size == total and len(head) == HEADER_BYTES
                  and doc.get("arrays") == [[n, d.str, length, offset]
                                            for n, d, length, offset in arrays]
                  and isinstance(doc.get("crc32"), list) and len(doc["crc32"]) == len(arrays))
        except (ValueError, UnicodeDecodeError):
            ok = False
        if not ok:
            self.refused += 1
            return None
        try:
            mapped = [np.asarray(np.memmap(path, dtype=d, mode="r", offset=offset,
                                           shape=(length,)))
                      for _, d, length, offset in arrays]
        except (OSError, ValueError):
            self.refused += 1
            return None
        if [_crc(a) for a in mapped] != doc["crc32"]:
            self.refused += 1
            return None
        try:
            os.utime(path)  # read: the last to be removed (``max_bytes``)
        except OSError:
            pass
        return cch.Metric.of_arrays(hierarchy, mapped[0], tuple(mapped[1:]))

    def _write(self, key: tuple, hierarchy: cch.Hierarchy, weights: np.ndarray,
               path: Path) -> cch.Metric:
        arrays, total = _layout(len(hierarchy.seg_arc), hierarchy.n_arcs)
        if weights.shape != (len(hierarchy.seg_arc),):
            raise ValueError("one weight per segment")
        fd, tmp = tempfile.mkstemp(prefix=_temp_prefix(path), suffix=_TEMP_SUFFIX,
                                   dir=self.folder)
        try:
            os.ftruncate(fd, total)
            out = [np.memmap(tmp, dtype=d, mode="r+", offset=offset, shape=(length,))
                   for _, d, length, offset in arrays]
            out[0][:] = weights
            cch.Metric.customize(hierarchy, out[0], out=tuple(np.asarray(a) for a in out[1:]))
            doc = {"kind": KIND, "identity": identity(hierarchy), "key": repr(key),
                   "arrays": [[n, d.str, length, offset] for n, d, length, offset in arrays],
                   "crc32": [_crc(np.asarray(a)) for a in out]}
            del out
            head = json.dumps(doc).encode()
            if len(head) >= HEADER_BYTES:
                raise ValueError("a metric's key too long for its file's header")
            os.pwrite(fd, head.ljust(HEADER_BYTES - 1) + b"\n", 0)
            os.close(fd)
            fd = -1
            os.replace(tmp, path)
        except BaseException:
            if fd >= 0:
                os.close(fd)
            try:
                os.unlink(tmp)
            except OSError:
                pass
            raise
        self._trim(path)
        # Mapped again read-only: what every process reads is the file, as it was renamed.
        mapped = [np.asarray(np.memmap(path, dtype=d, mode="r", offset=offset, shape=(length,)))
                  for _, d, length, offset in arrays]
        return cch.Metric.of_arrays(hierarchy, mapped[0], tuple(mapped[1:]))

    def _trim(self, keep: Path) -> None:
        """Remove the metric files least recently written or read until ``max_bytes`` holds
        (``keep``, the one just written, stays)."""
        if self.max_bytes is None:
            return
        found = []
        for entry in os.scandir(self.folder):
            if entry.name.endswith(SUFFIX) and entry.is_file(follow_symlinks=False):
                try:
                    st = entry.stat(follow_symlinks=False)
                except OSError:
                    continue
                found.append((st.st_mtime_ns, st.st_size, Path(entry.path)))
        total = sum(size for _, size, _ in found)
        for _, size, path in sorted(found):
            if total <= self.max_bytes:
                break
            if path != keep:
                try:
                    path.unlink()
                    path.with_suffix(".lock").unlink(missing_ok=True)
                except OSError:
                    continue
                total -= size
