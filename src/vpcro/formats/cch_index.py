"""A network's point-query index saved next to it: the order of its contraction hierarchy.

Ordering the nodes (``cch.Hierarchy.build``) is the hierarchy's slow part: seconds on a
metropolitan network, where contracting them in that order and customizing a metric take a
fraction of a second. ``save_index`` writes the order to ``NAME.cch.npz`` beside ``NAME.geojson``
with a checksum of what the order depends on (the nodes, their coordinates and the segments'
ends); ``load_index`` gives it back only for the same network.
"""

from __future__ import annotations

import hashlib
import io
import zipfile
from pathlib import Path
from typing import Iterable

import numpy as np

from .._errors import VpcroError
from .._io import atomic_write_bytes
from ..core.network import Network
from ..core.vehicles import Vehicle

#: What an index file holds besides the order, so that vpcro knows its own files.
KIND = "vpcro contraction order"
SUFFIX = ".cch.npz"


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
    if path.exists() and _read(path, _limit(net)) is None:
        raise VpcroError(f"{path}: exists and is not a vpcro index; refusing to replace it")
    buffer = io.BytesIO()
    # Uncompressed: the file's size then bounds what reading it can allocate.
    np.savez(buffer, kind=np.array(KIND), fingerprint=np.array(fingerprint(net)),
                        order=np.asarray(order, dtype=np.int32))
    atomic_write_bytes(path, buffer.getvalue())
    return path


def load_index(net: Network, path: str | Path | None = None) -> np.ndarray | None:
    """The saved contraction order of ``net``, or None when there is no index file.

    Raises
    ------
    VpcroError
        When the file is not a vpcro index, or was made for another network.
    """
    path = Path(path) if path is not None else index_path(net)
    if not path.exists():
        return None
    found = _read(path, _limit(net))
    if found is None:
        raise VpcroError(f"{path}: is not a vpcro index (vpcro network index writes them)")
    stamp, order = found
    if stamp != fingerprint(net):
        raise VpcroError(f"{path}: was made for another network than {net.source} (its "
                         f"checksum differs); write it again with: vpcro network index "
                         f"{net.source}")
    return order


def _limit(net: Network) -> int:
    return 8 * net.n_nodes + (1 << 16)  # the order's int32s, the checksum and zip headers


def _read(path: Path, limit: int) -> tuple[str, np.ndarray] | None:
    try:
        if not path.is_file() or path.stat().st_size > limit:
            return None  # larger than any order of this network
        with np.load(path, allow_pickle=False) as doc:
            if set(doc.files) != {"kind", "fingerprint", "order"} or str(doc["kind"]) != KIND:
                return None
            return str(doc["fingerprint"]), np.asarray(doc["order"], dtype=np.int64)
    except (OSError, ValueError, zipfile.BadZipFile, EOFError):
        return None


def prepare(net: Network, *, saved: bool = True, vehicles: Iterable[Vehicle] = ()):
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
    return point.prepare(net, order, vehicles)
