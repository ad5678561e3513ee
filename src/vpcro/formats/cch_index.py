"""A network's point-query index saved next to it: the order of its contraction hierarchy.

Ordering the nodes (``cch.Hierarchy.build``) is the hierarchy's slow part: seconds on a
metropolitan network, where contracting them in that order and customizing a metric take a
fraction of a second. ``save_index`` writes the order to ``NAME.cch.npz`` beside ``NAME.geojson``
with a checksum of what the order depends on (the nodes, their coordinates and the segments'
ends) and a seal, the sha256 of that checksum and the order itself; ``load_index`` gives it
back only for the same network, and only as it was written.

A file is read member by member, each ``.npy`` header first: an array whose dtype or shape is
not the one this network's index has (a header claiming 10^12 nodes) is refused before anything
is allocated. The seal is what ties the order to ``vpcro network index``: a permutation put in by
hand (any permutation is a valid order, but a random one makes contraction and every query
thousands of times slower) is refused rather than used. An index from before the seal is refused
too, with the command that writes it again: ordering a network takes seconds, and nothing in an
old file tells a good order from a tampered one.
"""

from __future__ import annotations

import hashlib
import io
import zipfile
from pathlib import Path
from typing import IO, Iterable, NamedTuple

import numpy as np

from .._errors import VpcroError
from .._io import atomic_write_bytes
from ..core.network import Network
from ..core.vehicles import Prices, Vehicle

#: What an index file holds besides the order, so that vpcro knows its own files.
KIND = "vpcro contraction order"
SUFFIX = ".cch.npz"
#: The members of an index (``.npy`` in the zip); ``seal`` is missing from older files.
_MEMBERS = ("kind", "fingerprint", "order", "seal")
#: The longest text member (the kind, a hex digest), in characters.
_TEXT = 64


def index_path(net: Network) -> Path:
    """Where the network's index goes: beside its file, ``NAME.cch.npz``."""
    if not net.source:
        raise VpcroError("this network was not read from a file: give the index a path")
    source = Path(net.source)
    return source.with_name(source.stem + SUFFIX)


def fingerprint(net: Network) -> str:
    """The sha256 of what a contraction order depends on: the node count, the segments' ends
    and the nodes' coordinates."""
    h = hashlib.sha256(np.int64(net.n_nodes).tobytes())
    for a, dtype in ((net.tail, np.int64), (net.head, np.int64), (net.lat, np.float64),
                     (net.lon, np.float64)):
        h.update(np.ascontiguousarray(a, dtype=dtype).tobytes())
    return h.hexdigest()


def save_index(net: Network, order: np.ndarray, path: str | Path | None = None) -> Path:
    """Write a contraction order for ``net`` (atomically), refusing to replace a file that is
    not a vpcro index.

    Returns
    -------
    Path
        The file written.
    """
    path = Path(path) if path is not None else index_path(net)
    if path.exists() and _read(path, net) is None:
        raise VpcroError(f"{path}: exists and is not a vpcro index; refusing to replace it")
    order = np.asarray(order, dtype=np.int32)
    stamp = fingerprint(net)
    buffer = io.BytesIO()
    # Uncompressed: the file's size then bounds what reading it can allocate.
    np.savez(buffer, kind=np.array(KIND), fingerprint=np.array(stamp), order=order,
             seal=np.array(seal(stamp, order)))
    atomic_write_bytes(path, buffer.getvalue())
    return path


def load_index(net: Network, path: str | Path | None = None) -> np.ndarray | None:
    """The saved contraction order of ``net``, or None when there is no index file.

    Raises
    ------
    VpcroError
        When the file is not a vpcro index, was made for another network, or its order does
        not check out (an array of another shape or dtype, checked from its header before it is
        read; no seal, as in an index of an older vpcro; a seal that does not match; not a
        permutation): one line naming the file and the command that writes it again.
    """
    path = Path(path) if path is not None else index_path(net)
    if not path.exists():
        return None
    found = _read(path, net)
    if found is None:
        raise VpcroError(f"{path}: is not a vpcro index (vpcro network index writes them)")
    again = f"write it again with: vpcro network index {net.source}"
    if found.fingerprint != fingerprint(net):
        raise VpcroError(f"{path}: was made for another network than {net.source} (its "
                         f"checksum differs); {again}")
    if found.problem is not None:
        raise VpcroError(f"{path}: {found.problem}; {again}")
    return found.order


def seal(stamp: str, order: np.ndarray) -> str:
    """The sha256 that ties an order to the network it was made for (its ``fingerprint``):
    of the fingerprint and the order's int32s."""
    h = hashlib.sha256(stamp.encode())
    h.update(np.ascontiguousarray(order, dtype="<i4").tobytes())
    return h.hexdigest()


def _limit(net: Network) -> int:
    return 8 * net.n_nodes + (1 << 16)  # the order's int32s, the checksums and zip headers


class _Found(NamedTuple):
    fingerprint: str
    order: np.ndarray | None  # None where ``problem`` says why it cannot be used
    problem: str | None


def _header(f: IO[bytes]) -> tuple[tuple[int, ...], bool, np.dtype]:
    """A ``.npy`` member's shape, order and dtype, from its header alone."""
    version = np.lib.format.read_magic(f)
    if version == (1, 0):
        return np.lib.format.read_array_header_1_0(f)
    if version == (2, 0):
        return np.lib.format.read_array_header_2_0(f)
    raise ValueError(f"unknown .npy version {version}")


def _member(zf: zipfile.ZipFile, name: str, shape: tuple[int, ...], kind: str,
            itemsize: int | None = None) -> np.ndarray | None:
    """A member read only if its header says ``shape`` and a dtype of ``kind`` (and, when
    given, ``itemsize``; else at most ``_TEXT`` characters); None otherwise."""
    with zf.open(f"{name}.npy") as f:
        got, fortran, dtype = _header(f)
        if (tuple(got) != shape or dtype.kind != kind or dtype.hasobject
                or (itemsize is not None and dtype.itemsize != itemsize)
                or (itemsize is None and dtype.itemsize > 4 * _TEXT)):
            return None
        size = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
        data = f.read(size)
        if len(data) != size:
            return None
        return np.frombuffer(data, dtype=dtype).reshape(shape, order="F" if fortran else "C")


def _read(path: Path, net: Network) -> _Found | None:
    """The index at ``path`` (None when it is not a vpcro index), with what keeps its order
    from being used for ``net``, if anything."""
    n = net.n_nodes
    try:
        if not path.is_file() or path.stat().st_size > _limit(net):
            return None  # larger than any order of this network
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            members = {m for m in _MEMBERS if f"{m}.npy" in names}
            if names != {f"{m}.npy" for m in members} \
                    or not {"kind", "fingerprint", "order"} <= members:
                return None
            kind = _member(zf, "kind", (), "U")
            stamp = _member(zf, "fingerprint", (), "U")
            if kind is None or stamp is None or str(kind) != KIND:
                return None
            order = _member(zf, "order", (n,), "i", 4)
            if order is None:
                return _Found(str(stamp), None, f"its order is not an array of the network's "
                                                f"{n} nodes (int32)")
            if "seal" not in members:
                return _Found(str(stamp), None, "it was written by an older vpcro, without the "
                                                "checksum of its order")
            sealed = _member(zf, "seal", (), "U")
            if sealed is None:
                return _Found(str(stamp), None, "its order's checksum is not a checksum")
            if str(sealed) != seal(str(stamp), order):
                return _Found(str(stamp), None, "its order is not the one vpcro wrote (its "
                                                "checksum differs)")
            order = order.astype(np.int64)
            if not np.array_equal(np.sort(order), np.arange(n)):
                return _Found(str(stamp), None, "its order is not a permutation of the "
                                                "network's nodes")
            return _Found(str(stamp), order, None)
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, NotImplementedError):
        return None


def prepare(net: Network, *, saved: bool = True, vehicles: Iterable[Vehicle] = (),
            prices: Prices | None = None):
    """Build the network's contraction hierarchy now, so that point queries (``vpcro.route``,
    ``vpcro.compare``, batches, the service) use it from the first: from the order saved
    beside the network's file when there is one (``saved``), else ordering the nodes. With
    ``vehicles``, also the metrics of their costs and of distance and time (about 50 ms each
    on Porto all-roads); any other vehicle's queries are answered with trees until those have
    cost what customizing its metric would.

    Returns
    -------
    cch.Hierarchy

    Raises
    ------
    VpcroError
        When the saved index is not a vpcro index or was made for another network.
    """
    from ..core import point

    order = load_index(net) if saved and net.source else None
    return point.prepare(net, order, vehicles, prices)
