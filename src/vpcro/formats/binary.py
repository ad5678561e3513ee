"""The binary network format: a folder of numpy ``.npy`` arrays, memory-mapped at load.

A network saved as ``NAME.vpcro/`` holds what ``core.network.Network`` holds, as typed arrays
(CSR offsets, heads and tails, lengths, traffic class and free-flow time per traffic period,
node ids and coordinates), and its GeoJSON document column by column (every feature's
positions in one coordinate buffer with offsets; each property key one column: strings and
other JSON values as indices into one string table, numbers, flags and lists of integers as
arrays), so that ``vpcro network convert`` goes back to GeoJSON without loss. ``network.json``
holds the document's top-level members (its ``metadata``: provenance, traffic periods), the
counts, and the manifest: each array's file, shape, dtype, size and sha256.

Why ``.npy`` and not Arrow or Parquet: an ``.npy`` file is a short header and the array's bytes,
so ``numpy.load(mmap_mode="r")`` maps it without copying or decoding, and every process that
maps it shares the same pages of the page cache; the core already holds numpy arrays, so the
mapped arrays are used as they are; and numpy is a dependency already (Parquet would need its
pages decoded into memory, Arrow an extra package, for no gain on plain typed arrays).

Reading checks, before mapping anything, that ``network.json`` is a vpcro network's, and that
every array's ``.npy`` header (dtype, shape, order) is the manifest's and the file's size is
the header's: a truncated, damaged or foreign file is refused in one line naming it, and no
header can make the reader allocate (the arrays are mapped, not read). Indices (CSR offsets,
heads, string and position offsets) are checked to be in range with whole-array operations, so
that no damaged array can make a query read outside another. The sha256 of every array is
checked by ``vpcro network check`` (:func:`check_binary_network`) and by ``vpcro network
convert`` reading the folder, not at every load: hashing reads every page, which a load of a
region of millions of nodes must not (a mapped network's pages are read when a query needs
them).

A network and the same network saved in this format have equal arrays, so the saved point-query
index's checksum (``formats.cch_index.fingerprint``) is the same for both: ``NAME.cch.npz``
beside the folder serves either.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
from collections.abc import Iterable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .._checks import LATITUDE_DEG, LONGITUDE_DEG, TOLL_USD, Range
from .._errors import VpcroError
from .._io import file_sha256, read_document
from .._lru import LRU
from ..core.network import (
    PERIOD_ARRAYS,
    SEGMENT_ARRAYS,
    SEGMENT_LENGTH_MI,
    Network,
    NodeIds,
    id_key,
)
from ..core.traffic import CLASSES, SPEED_MPH
from .geojson import _SEGMENT_KEYS, _chosen_period, period_metadata, traffic_periods

#: What ``network.json`` says a folder is, and the version of its layout.
FORMAT = "vpcro network"
VERSION = 1
#: The suffix that makes ``vpcro network convert`` and ``import-osm`` write this format.
SUFFIX = ".vpcro"
META = "network.json"
#: The largest ``network.json`` read: the metadata and the manifest, never the arrays.
MAX_META_BYTES = 64 << 20
#: The dtypes an array may have: plain numbers (never objects, which would need unpickling).
_DTYPES = ("<i8", "<i4", "|i1", "|u1", "<f8", "|b1")
_ABSENT = object()  # a feature without the key
#: The members of a feature and of its geometry that are not read as columns of their own.
_FEATURE_KEYS = ("type", "properties", "geometry")
_GEOMETRY_KEYS = ("type", "coordinates")
_KINDS = {0: "Point", 1: "LineString"}


def is_binary_network(path: str | Path) -> bool:
    """Whether a path is a network in this format (a folder; GeoJSON networks are files)."""
    return Path(path).is_dir()


# --- writing -----------------------------------------------------------------------------

class _Strings:
    """One table of distinct strings, each stored once."""

    def __init__(self) -> None:
        self.index: dict[str, int] = {}

    def add(self, text: str) -> int:
        k = self.index.get(text)
        if k is None:
            k = self.index[text] = len(self.index)
        return k

    def arrays(self) -> dict[str, np.ndarray]:
        encoded = [t.encode("utf-8") for t in self.index]
        offsets = np.zeros(len(encoded) + 1, dtype=np.int64)
        np.cumsum([len(b) for b in encoded], out=offsets[1:])
        data = np.frombuffer(b"".join(encoded), dtype=np.uint8)
        return {"strings.offsets": offsets, "strings.data": data}


def _json_text(value: Any) -> str:
    return json.dumps(value, ensure_ascii=False, allow_nan=False, separators=(",", ":"))


def _column_kind(values: list) -> str:
    present = [v for v in values if v is not _ABSENT]
    kinds = {type(v) for v in present}
    if kinds == {str}:
        return "str"
    if kinds == {bool}:
        return "bool"
    if kinds == {float}:
        return "float"
    if kinds == {int}:
        return "int"
    if kinds == {list} and all(type(x) is int for v in present for x in v):
        return "intlist"
    return "json"


def _encode_column(values: list, name: str, strings: _Strings) -> tuple[str, dict]:
    """A column's kind and arrays (named ``NAME.*``)."""
    kind = _column_kind(values)
    present = np.array([v is not _ABSENT for v in values], dtype=bool)
    if kind == "str":
        out = {"index": np.array([strings.add(v) if v is not _ABSENT else -1 for v in values],
                                 dtype=np.int32)}
    elif kind == "json":
        out = {"index": np.array([strings.add(_json_text(v)) if v is not _ABSENT else -1
                                  for v in values], dtype=np.int32)}
    elif kind == "bool":
        out = {"values": np.array([-1 if v is _ABSENT else int(v) for v in values],
                                  dtype=np.int8)}
    elif kind == "float":
        out = {"values": np.array([math.nan if v is _ABSENT else v for v in values],
                                  dtype=np.float64)}
    elif kind == "int":
        out = {"values": np.array([0 if v is _ABSENT else v for v in values], dtype=np.int64),
               "present": present}
    else:  # intlist
        lists = [v if v is not _ABSENT else () for v in values]
        offsets = np.zeros(len(values) + 1, dtype=np.int64)
        np.cumsum([len(v) for v in lists], out=offsets[1:])
        flat = np.fromiter((x for v in lists for x in v), dtype=np.int64, count=int(offsets[-1]))
        out = {"values": flat, "offsets": offsets, "present": present}
    return kind, {f"{name}.{part}": a for part, a in out.items()}


def _encode_columns(rows: list[Mapping[str, Any]], skip: tuple[str, ...], group: str,
                    strings: _Strings) -> tuple[list, dict]:
    """Every key of ``rows`` (but ``skip``) as a column, in the order the keys first appear."""
    columns: dict[str, list] = {}
    n = len(rows)
    for i, row in enumerate(rows):
        for key, value in row.items():
            if key in skip:
                continue
            col = columns.get(key)
            if col is None:
                col = columns[key] = [_ABSENT] * n
            col[i] = value
    specs, arrays = [], {}
    for k, (key, values) in enumerate(columns.items()):
        name = f"{group}{k}"
        kind, parts = _encode_column(values, name, strings)
        specs.append([key, kind, name])
        arrays.update(parts)
    return specs, arrays


def _document_arrays(doc: Mapping[str, Any]) -> tuple[dict, dict]:
    """The features of a (checked) network document as columns: the column specs and arrays."""
    features = doc["features"]
    kinds = np.array([0 if f["geometry"]["type"] == "Point" else 1 for f in features],
                     dtype=np.int8)
    lines = [[f["geometry"]["coordinates"]] if k == 0 else f["geometry"]["coordinates"]
             for f, k in zip(features, kinds.tolist())]
    offsets = np.zeros(len(features) + 1, dtype=np.int64)
    np.cumsum([len(line) for line in lines], out=offsets[1:])
    flat = [p for line in lines for p in line]
    width = 3 if any(len(p) == 3 for p in flat) else 2
    positions = np.full((len(flat), width), math.nan)
    if flat:
        positions[:, :2] = [p[:2] for p in flat]
        if width == 3:
            positions[:, 2] = [p[2] if len(p) == 3 else math.nan for p in flat]
    strings = _Strings()
    arrays = {"feature.kind": kinds, "positions": positions, "positions.offsets": offsets}
    specs = {}
    for group, rows, skip in (
            ("properties", [f["properties"] for f in features], ()),
            ("feature", features, _FEATURE_KEYS),
            ("geometry", [f["geometry"] for f in features], _GEOMETRY_KEYS)):
        specs[group], parts = _encode_columns(rows, skip, group[0], strings)
        arrays.update(parts)
    arrays.update(strings.arrays())
    return specs, arrays


def _period_classes(doc: Mapping[str, Any], periods: list[dict]) -> np.ndarray:
    """Each feature's traffic class code in each period (rows), -1 for nodes."""
    names = [p["name"] for p in periods] or [None]
    out = np.full((len(names), len(doc["features"])), -1, dtype=np.intp)
    for i, feat in enumerate(doc["features"]):
        props = feat["properties"]
        if feat["geometry"]["type"] != "LineString":
            continue
        by_period = props.get("traffic_by_period") or {}
        for k, name in enumerate(names):
            out[k, i] = CLASSES.index(by_period.get(name, props["traffic"]))
    return out


def write_binary_network(doc: Mapping[str, Any], net: Network, path: str | Path) -> Path:
    """Write a network document and the network built from it in this format, whole or not at
    all.

    Parameters
    ----------
    doc
        A checked network document (as ``geojson.load_network_document`` or ``osm.import_osm``
        give it).
    net
        The network built from ``doc`` in its default traffic period.
    path
        The folder to write: replaced if it is a network in this format; refused if it is
        anything else.

    Returns
    -------
    Path
        The folder written.

    Raises
    ------
    VpcroError
        When ``path`` exists and is not a vpcro network folder, or cannot be written.
    """
    path = Path(path)
    check_replaceable(path)
    periods = traffic_periods(doc.get("metadata") or {}, source=str(path))
    specs, arrays = _document_arrays(doc)
    classes = _period_classes(doc, periods)
    head = {k: v for k, v in doc.items() if k != "features"}
    return write_binary_arrays(path, head, specs, arrays, classes,
                               [p["name"] for p in periods], net, len(doc["features"]))


def check_replaceable(path: Path) -> None:
    """Refuse a folder to write that exists and is not a network in this format.

    Raises
    ------
    VpcroError
        Naming the path.
    """
    if path.exists() or path.is_symlink():
        if not (path.is_dir() and _is_ours(path)):
            raise VpcroError(f"{path}: exists and is not a vpcro network folder; refusing to "
                             f"replace it")


def write_binary_arrays(path: Path, head: Mapping[str, Any], specs: dict, arrays: dict,
                        classes: np.ndarray, periods: list, net: Network, features: int
                        ) -> Path:
    """Write a network folder from its document's columns already encoded (as
    ``_document_arrays`` encodes them: ``specs`` and ``arrays``), each feature's traffic class
    code in each period (rows; -1 for nodes) and the network.

    Parameters
    ----------
    path
        The folder (see :func:`write_binary_network`).
    head
        The document's members but its features.
    periods
        The names of the network's traffic periods (none, or one a row of ``classes``).
    features
        How many features the document has.

    Returns
    -------
    Path
        The folder written.

    Raises
    ------
    VpcroError
        As :func:`write_binary_network`.
    """
    with FolderWriter(path) as writer:
        for name, arr in arrays.items():
            writer.add(name, arr)
        writer.add_network(net, classes)
        writer.finish(head, specs, periods, net, features)
    return path


def write_search_copy(net: Network, path: str | Path) -> Network:
    """Write a network as searches need it (``Network.for_search``: no coordinates or
    properties of its features) to a new folder in this format, and map it: what worker
    processes are given of a network read from GeoJSON, so that they map one copy of its arrays
    instead of each unpickling its own.

    Parameters
    ----------
    net
        The network, at its traffic period (the copy holds that period only).
    path
        The folder to write, which must not exist (the caller's private folder).

    Returns
    -------
    Network
        The copy, mapped: it pickles as its path, and unpickles with ``net``'s source and
        metadata.

    Raises
    ------
    VpcroError
        When ``path`` exists or cannot be written.
    """
    path = Path(path)
    if path.exists() or path.is_symlink():
        raise VpcroError(f"{path}: exists; refusing to replace it")
    features = max(len(net.properties), len(net.geometries),
                   int(net.feature.max()) + 1 if net.n_segments else 0)
    # Features without positions or properties: the folder says what searches read, no more.
    arrays: dict[str, np.ndarray] = {
        "feature.kind": np.ones(features, dtype=np.int8), "positions": np.zeros((0, 2)),
        "positions.offsets": np.zeros(features + 1, dtype=np.int64),
        **_Strings().arrays()}
    with FolderWriter(path) as writer:
        for name, arr in arrays.items():
            writer.add(name, arr)
        writer.add_network(net, np.empty((0, features), dtype=np.int8))
        # The network's own period as it is (its times may not be its classes' speeds).
        writer.add("period0.traffic", net.traffic)
        writer.add("period0.time_h", net.time_h)
        writer.finish({"type": "FeatureCollection"},
                      {"properties": [], "feature": [], "geometry": []}, [], net, features)
    copy = load_binary_network(path)
    loader, (where, period, digest, _, _), _ = copy._mapped
    metadata = dict(net.metadata)
    return replace(copy.for_search(), source=net.source, metadata=metadata).mapped_as(
        loader, (where, period, digest, net.source, metadata))


class FolderWriter:
    """A network folder written array by array, each saved and hashed as it is given (so that
    the caller can let it go: a region's arrays need not all be in memory at once), into a
    temporary folder put in place whole by :meth:`finish`; removed if anything fails.

    Raises
    ------
    VpcroError
        When the folder exists and is not a network in this format, or cannot be written.
    """

    def __init__(self, path: Path) -> None:
        check_replaceable(path)
        self.path = path
        self.tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
        self.manifest: dict[str, dict] = {}
        self.node_ids, self.node_id_json = "int64", None
        shutil.rmtree(self.tmp, ignore_errors=True)
        self._io(lambda: self.tmp.mkdir(parents=True))

    def __enter__(self) -> FolderWriter:
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if kind is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)

    def _io(self, action):
        try:
            return action()
        except OSError as exc:
            shutil.rmtree(self.tmp, ignore_errors=True)
            raise VpcroError(f"{self.path}: cannot write: {exc.strerror or exc}") from None

    def add(self, name: str, arr: np.ndarray) -> None:
        """Save one array (as little-endian int64 where it is an 8-byte integer)."""
        arr = np.ascontiguousarray(arr)
        if arr.dtype == np.intp or arr.dtype.kind in "iu" and arr.dtype.itemsize == 8:
            arr = arr.astype("<i8", copy=False)
        file = f"{name}.npy"

        def save() -> None:
            with open(self.tmp / file, "wb") as fh:
                np.save(fh, arr, allow_pickle=False)
            self.manifest[name] = {"file": file, "dtype": arr.dtype.str,
                                   "shape": list(arr.shape),
                                   "bytes": (self.tmp / file).stat().st_size,
                                   "sha256": file_sha256(self.tmp / file)}
        self._io(save)

    def add_blocks(self, name: str, dtype: str, shape: tuple[int, ...],
                   blocks: Iterable[np.ndarray]) -> None:
        """Save an array given as consecutive blocks of its rows, never whole in memory (the
        same file as saving it whole)."""
        file = f"{name}.npy"

        def save() -> None:
            rows = 0
            with open(self.tmp / file, "wb") as fh:
                np.lib.format.write_array_header_1_0(fh, {
                    "descr": dtype, "fortran_order": False, "shape": tuple(shape)})
                for block in blocks:
                    block = np.ascontiguousarray(block, dtype=dtype)
                    fh.write(block.tobytes())
                    rows += len(block)
            if rows != shape[0]:
                raise ValueError(f"{name}: {rows} rows given for {shape[0]}")
            self.manifest[name] = {"file": file, "dtype": dtype, "shape": list(shape),
                                   "bytes": (self.tmp / file).stat().st_size,
                                   "sha256": file_sha256(self.tmp / file)}
        self._io(save)

    def add_network(self, net: Network, classes: np.ndarray) -> None:
        """Save the network's arrays, and its traffic per period (``classes``: each feature's
        class code in each period, a row a period)."""
        for name in SEGMENT_ARRAYS:
            self.add(f"segment.{name}", np.asarray(getattr(net, name)))
        for k in range(len(classes)):
            cls = classes[k][net.feature]
            self.add(f"period{k}.traffic", cls)
            self.add(f"period{k}.time_h", net.length_mi / SPEED_MPH[cls])
        for name, arr in (("node.lon", net.lon), ("node.lat", net.lat), ("indptr", net.indptr),
                          ("csr.indices", net.csr_indices), ("csr.indptr", net.csr_indptr)):
            self.add(name, arr)
        ids = net.node_id_array
        if ids.dtype == np.int64:
            self.add("node.id", ids)
            self.add("node.order", np.argsort(ids, kind="stable"))
        else:  # strings, or strings and integers: their JSON texts (rare, and small networks)
            self.node_ids, self.node_id_json = "json", [_json_text(i) for i in ids]

    def finish(self, head: Mapping[str, Any], specs: dict, periods: list, net: Network,
               features: int) -> None:
        """Write ``network.json`` (the manifest lists the arrays as they came) and put the
        folder in place."""
        meta = {"format": FORMAT, "version": VERSION, "document": dict(head),
                "counts": {"nodes": net.n_nodes, "segments": net.n_segments,
                           "features": features},
                "periods": list(periods), "has_parallel": net.has_parallel,
                "node_ids": self.node_ids, "columns": specs, "arrays": self.manifest}
        if self.node_id_json is not None:
            meta["node_id_json"] = self.node_id_json
        self._io(lambda: (self.tmp / META).write_text(_json_text(meta) + "\n",
                                                      encoding="utf-8"))
        self._io(lambda: _replace(self.tmp, self.path))


def _replace(tmp: Path, path: Path) -> None:
    """Put the finished folder in place; an old one of ours goes only once the new is in."""
    if not path.exists():
        os.replace(tmp, path)
        return
    old = path.with_name(f".{path.name}.old-{os.getpid()}")
    shutil.rmtree(old, ignore_errors=True)
    os.replace(path, old)
    os.replace(tmp, path)
    shutil.rmtree(old, ignore_errors=True)


def _is_ours(path: Path) -> bool:
    try:
        return _read_meta(path).get("format") == FORMAT
    except VpcroError:
        return False


# --- reading -----------------------------------------------------------------------------

def _read_meta(path: Path) -> dict:
    return _read_meta_digest(path)[0]


def _read_meta_digest(path: Path) -> tuple[dict, str]:
    """The folder's checked metadata, and the sha256 of ``network.json`` (which holds every
    array's sha256: it names the folder's contents)."""
    file = path / META
    if not file.exists():
        raise VpcroError(f"{path}: not a vpcro network folder (no {META})")
    meta, raw = read_document(file, "a vpcro network's metadata", FORMAT, VERSION,
                              max_bytes=MAX_META_BYTES)
    return meta, hashlib.sha256(raw).hexdigest()


class _Folder:
    """A network folder's checked metadata, and its arrays mapped one by one as asked for."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.meta, self.digest = _read_meta_digest(path)
        try:
            counts = self.meta["counts"]
            self.n, self.m, self.f = (int(counts["nodes"]), int(counts["segments"]),
                                      int(counts["features"]))
            self.manifest = dict(self.meta["arrays"])
            self.columns = {g: [tuple(c) for c in self.meta["columns"][g]]
                            for g in ("properties", "feature", "geometry")}
            self.periods = list(self.meta["periods"])
            self.document = dict(self.meta["document"])
            if not all(len(c) == 3 and all(isinstance(x, str) for x in c)
                       for g in self.columns.values() for c in g) or not isinstance(
                    self.document.get("metadata", {}), dict):
                raise ValueError
        except (KeyError, TypeError, ValueError):
            raise VpcroError(f"{path / META}: the metadata lacks its counts, columns or "
                             f"manifest") from None
        self.arrays: dict[str, np.ndarray] = {}

    def array(self, name: str, shape: tuple | None = None) -> np.ndarray:
        """An array, mapped read-only after its header is checked against the manifest (and
        against ``shape`` where the reader knows it; -1 for any length)."""
        if name in self.arrays:
            return self.arrays[name]
        entry = self.manifest.get(name)
        if not isinstance(entry, dict):
            raise VpcroError(f"{self.path / META}: the manifest has no array {name}")
        file = self.path / str(entry.get("file", ""))
        if file.parent != self.path:
            raise VpcroError(f"{self.path / META}: array {name} is not in the folder")
        want_shape, want_dtype = entry.get("shape"), entry.get("dtype")
        if not (isinstance(want_shape, list)
                and all(type(x) is int and x >= 0 for x in want_shape)):
            raise VpcroError(f"{self.path / META}: array {name} has no shape")
        want_shape = tuple(want_shape)
        if want_dtype not in _DTYPES or (shape is not None and (
                len(shape) != len(want_shape)
                or any(s not in (-1, w) for s, w in zip(shape, want_shape)))):
            raise VpcroError(f"{file}: the manifest gives it dtype {want_dtype} and shape "
                             f"{list(want_shape)}, not what a network has")
        try:
            with open(file, "rb") as fh:
                version = np.lib.format.read_magic(fh)
                read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                        else np.lib.format.read_array_header_2_0)
                got_shape, fortran, dtype = read(fh)
                offset = fh.tell()
            size = file.stat().st_size
        except FileNotFoundError:
            raise VpcroError(f"{file}: missing (the network's manifest names it)") from None
        except OSError as exc:
            raise VpcroError(f"{file}: cannot read: {exc.strerror or exc}") from None
        except (ValueError, SyntaxError, TypeError):
            raise VpcroError(f"{file}: not a .npy array (damaged header)") from None
        if tuple(got_shape) != want_shape or dtype.str != want_dtype or fortran:
            raise VpcroError(f"{file}: holds {dtype.str} {list(got_shape)}, and the manifest "
                             f"says {want_dtype} {list(want_shape)}")
        nbytes = math.prod(want_shape) * dtype.itemsize  # exact: no overflow to fool it
        if size != offset + nbytes or size != entry.get("bytes"):
            raise VpcroError(f"{file}: {size} bytes, and its header and the manifest say "
                             f"{offset + nbytes}: truncated or damaged")
        if nbytes == 0:
            arr = np.zeros(want_shape, dtype=dtype)
            arr.setflags(write=False)
        else:
            # A plain array on the mapped pages: numpy.memmap's subclass hooks would run on
            # every operation a search makes with it.
            arr = np.load(file, mmap_mode="r", allow_pickle=False).view(np.ndarray)
        self.arrays[name] = arr
        return arr

    def fail(self, name: str, what: str) -> VpcroError:
        entry = self.manifest.get(name) or {}
        return VpcroError(f"{self.path / str(entry.get('file', name))}: {what}: damaged")


def _offsets(folder: _Folder, name: str, count: int, total: int) -> np.ndarray:
    """An offsets array of ``count + 1`` entries from 0 to ``total``, never decreasing."""
    arr = folder.array(name, (count + 1,))
    if arr[0] != 0 or arr[-1] != total or (count and np.any(arr[1:] < arr[:-1])):
        raise folder.fail(name, f"offsets must rise from 0 to {total}")
    return arr


def _in_range(folder: _Folder, name: str, arr: np.ndarray, valid: Range) -> None:
    """Refuse an array with a value outside ``valid`` (NaN included)."""
    bad = valid.first_outside(arr)
    if bad is not None:
        raise folder.fail(name, f"values must be {valid.describe()}, got {float(arr[bad])!r} "
                                f"at {bad}")


def _within(folder: _Folder, name: str, arr: np.ndarray, low: int, high: int) -> None:
    """Refuse an index array with an entry outside ``low .. high - 1``."""
    if arr.size and (int(arr.min()) < low or int(arr.max()) >= high):
        raise folder.fail(name, f"entries must be from {low} to {high - 1}")


class _Column:
    """One column of feature values (see the module docstring), read one value at a time or
    all at once."""

    def __init__(self, folder: _Folder, kind: str, name: str, strings: _StringTable) -> None:
        f = folder.f
        self.kind, self.strings = kind, strings
        if kind in ("str", "json"):
            self.index = folder.array(f"{name}.index", (f,))
            _within(folder, f"{name}.index", self.index, -1, len(strings))
        elif kind in ("bool", "float"):
            self.values = folder.array(f"{name}.values", (f,))
            want = "|i1" if kind == "bool" else "<f8"
            if self.values.dtype.str != want:
                raise folder.fail(f"{name}.values", f"a {kind} column must be {want}")
        elif kind == "int":
            self.values = folder.array(f"{name}.values", (f,))
            self.present = folder.array(f"{name}.present", (f,))
        elif kind == "intlist":
            self.values = folder.array(f"{name}.values", (-1,))
            self.offsets = _offsets(folder, f"{name}.offsets", f, len(self.values))
            self.present = folder.array(f"{name}.present", (f,))
        else:
            raise VpcroError(f"{folder.path / META}: column {name} of unknown kind {kind!r}")

    def get(self, i: int) -> Any:
        """Feature ``i``'s value, or ``_ABSENT``."""
        kind = self.kind
        if kind in ("str", "json"):
            k = int(self.index[i])
            if k < 0:
                return _ABSENT
            text = self.strings[k]
            return text if kind == "str" else self._decode(text)
        if kind == "float":
            v = float(self.values[i])
            return _ABSENT if math.isnan(v) else v
        if kind == "bool":
            v = int(self.values[i])
            return _ABSENT if v < 0 else bool(v)
        if not self.present[i]:
            return _ABSENT
        if kind == "int":
            return int(self.values[i])
        return self.values[self.offsets[i]:self.offsets[i + 1]].tolist()

    def _decode(self, text: str) -> Any:
        try:
            return json.loads(text)
        except (ValueError, RecursionError):
            raise VpcroError(f"{self.strings.where}: a value is not valid JSON: damaged"
                             ) from None

    def all(self) -> list:
        """Every feature's value (``_ABSENT`` where it has none)."""
        kind = self.kind
        if kind in ("str", "json"):
            texts = self.strings.all()
            if kind == "str":
                return [texts[k] if k >= 0 else _ABSENT for k in self.index.tolist()]
            # Decoded for each feature: no two features share a mutable value.
            return [self._decode(texts[k]) if k >= 0 else _ABSENT for k in self.index.tolist()]
        if kind == "float":
            return [_ABSENT if v != v else v for v in self.values.tolist()]
        if kind == "bool":
            return [_ABSENT if v < 0 else bool(v) for v in self.values.tolist()]
        present = self.present.tolist()
        if kind == "int":
            return [v if p else _ABSENT for v, p in zip(self.values.tolist(), present)]
        flat, off = self.values.tolist(), self.offsets.tolist()
        return [flat[off[i]:off[i + 1]] if p else _ABSENT for i, p in enumerate(present)]


class _StringTable:
    """The folder's strings: one UTF-8 buffer and its offsets, decoded when read."""

    def __init__(self, folder: _Folder) -> None:
        self.data = folder.array("strings.data", (-1,))
        self.where = folder.path / "strings.data.npy"
        self.offsets = folder.array("strings.offsets", (-1,))
        _offsets(folder, "strings.offsets", len(self.offsets) - 1, len(self.data))
        self._all: list[str] | None = None

    def __len__(self) -> int:
        return len(self.offsets) - 1

    def __getitem__(self, k: int) -> str:
        a, b = int(self.offsets[k]), int(self.offsets[k + 1])
        return bytes(self.data[a:b]).decode("utf-8", errors="replace")

    def all(self) -> list[str]:
        if self._all is None:
            self._all = [self[k] for k in range(len(self))]
        return self._all


class FeatureProperties(Sequence):
    """A saved network's segment properties, by source feature, as ``Network.properties``
    holds them (the pass-through ones; none for nodes), read from the columns when asked."""

    def __init__(self, kinds: np.ndarray, columns: list[tuple[str, _Column]]) -> None:
        self.kinds = kinds
        self.columns = [(k, c) for k, c in columns if k not in _SEGMENT_KEYS]

    def __len__(self) -> int:
        return len(self.kinds)

    def column(self, key: str) -> list[Any] | None:
        """Every feature's value of ``key`` (None where a feature has none), or None when no
        column holds it: one column read whole."""
        col = dict(self.columns).get(key)
        if col is None:
            return None
        return [None if v is _ABSENT or k != 1 else v
                for v, k in zip(col.all(), self.kinds.tolist())]

    def __getitem__(self, i: int) -> dict[str, Any]:  # type: ignore[override]
        if self.kinds[i] != 1:
            return {}
        out = {}
        for key, col in self.columns:
            value = col.get(i)
            if value is not _ABSENT:
                out[key] = value
        return out


class FeatureGeometries(Sequence):
    """A saved network's feature coordinates, as ``Network.geometries`` holds them (a
    LineString's positions; None for nodes), read from the coordinate buffer when asked."""

    def __init__(self, kinds: np.ndarray, positions: np.ndarray, offsets: np.ndarray) -> None:
        self.kinds, self.positions, self.offsets = kinds, positions, offsets

    def __len__(self) -> int:
        return len(self.kinds)

    def __getitem__(self, i: int) -> list | None:  # type: ignore[override]
        if self.kinds[i] != 1:
            return None
        return _positions_list(self.positions[self.offsets[i]:self.offsets[i + 1]])


def _positions_list(block: np.ndarray) -> list[list[float]]:
    if block.shape[1] == 2:
        return block.tolist()
    return [p[:2] if math.isnan(p[2]) else p for p in block.tolist()]


def _open(path: Path) -> tuple[_Folder, _StringTable, np.ndarray, np.ndarray, np.ndarray]:
    folder = _Folder(path)
    strings = _StringTable(folder)
    kinds = folder.array("feature.kind", (folder.f,))
    _within(folder, "feature.kind", kinds, 0, 2)
    positions = folder.array("positions", (-1, -1))
    if positions.dtype.str != "<f8" or positions.shape[1] not in (2, 3):
        raise folder.fail("positions", "positions must be float64 [lon, lat(, altitude)]")
    offsets = _offsets(folder, "positions.offsets", folder.f, len(positions))
    return folder, strings, kinds, positions, offsets


def load_binary_network(path: str | Path, *, period: str | None = None) -> Network:
    """Map a network saved in this format.

    Parameters
    ----------
    path
        The network folder.
    period
        The traffic period whose classes to use, as for ``geojson.load_network``.

    Returns
    -------
    Network
        Its arrays mapped from the folder's files (read-only, shared with every process that
        maps them); node ids, segment properties and coordinates are read when asked for.

    Raises
    ------
    VpcroError
        For a folder that is not a vpcro network, an array whose header, size or indices do
        not check out (one line naming the file), or an unknown period.
    """
    path = Path(path)
    folder, strings, kinds, positions, offsets = _open(path)
    n, m = folder.n, folder.m
    source = str(path)
    metadata = folder.document.get("metadata") or {}
    periods = traffic_periods(metadata, source=source)
    if [p["name"] for p in periods] != folder.periods:
        raise VpcroError(f"{path / META}: its periods differ from its metadata's")
    chosen = _chosen_period(periods, period, source)
    k = periods.index(chosen) if chosen is not None else 0
    seg = {name: folder.array(f"segment.{name}", (m,)) for name in SEGMENT_ARRAYS}
    seg.update({name: folder.array(f"period{k}.{name}", (m,)) for name in PERIOD_ARRAYS})
    indptr = _offsets(folder, "indptr", n, m)
    for name in ("tail", "head"):
        _within(folder, f"segment.{name}", seg[name], 0, n)
    _within(folder, "segment.feature", seg["feature"], -1, folder.f)
    _within(folder, f"period{k}.traffic", seg["traffic"], 0, len(CLASSES))
    lon, lat = folder.array("node.lon", (n,)), folder.array("node.lat", (n,))
    # Numbers from outside, checked as a GeoJSON file's are (one pass over each array, no copy).
    for name, arr, valid in (("segment.length_mi", seg["length_mi"], SEGMENT_LENGTH_MI),
                             ("node.lon", lon, LONGITUDE_DEG), ("node.lat", lat, LATITUDE_DEG)):
        _in_range(folder, name, arr, valid)
    own = seg["toll_usd"]
    _in_range(folder, "segment.toll_usd", own[~np.isnan(own)], TOLL_USD)
    time = seg["time_h"]
    if time.size and not (np.isfinite(time).all() and float(time.min()) > 0):
        raise folder.fail(f"period{k}.time_h", "hours must be finite and positive")
    csr = (folder.array("csr.indices", (m,)), folder.array("csr.indptr", (n + 1,)))
    if not (np.array_equal(csr[0], seg["head"]) and np.array_equal(csr[1], indptr)):
        raise folder.fail("csr.indices", "the int32 CSR arrays differ from heads and offsets")
    if folder.meta.get("node_ids") == "int64":
        ids = folder.array("node.id", (n,))
        order = folder.array("node.order", (n,))
        _within(folder, "node.order", order, 0, n)
        if n > 1 and np.any(ids[order[1:]] <= ids[order[:-1]]):
            raise folder.fail("node.order", "ids must be unique and the order ascending")
        node_ids: Any = NodeIds(ids)
        index: dict = {}
    else:
        texts = folder.meta.get("node_id_json")
        if not isinstance(texts, list) or len(texts) != n:
            raise VpcroError(f"{path / META}: node ids missing or of the wrong count")
        node_ids = tuple(json.loads(t) for t in texts)
        index = {id_key(i): k for k, i in enumerate(node_ids)}
        order = None
    props = [(key, _Column(folder, kind, name, strings))
             for key, kind, name in folder.columns["properties"]]
    net = Network(
        node_ids=node_ids, lon=lon, lat=lat,
        indptr=indptr, **seg,
        geometries=FeatureGeometries(kinds, positions, offsets),
        properties=FeatureProperties(kinds, props),
        metadata=period_metadata(metadata, chosen), source=source, _index=index,
        has_parallel=bool(folder.meta.get("has_parallel")), _csr32=csr,
        _geometry_buffer=(positions, offsets), _id_order=order)
    return net.mapped_as(mapped_network, (str(path.resolve()), period, folder.digest, source,
                                          None))


#: The networks this process has mapped for ``mapped_network``: a worker given a network many
#: times (each chunk's task, each traffic period's job) maps its folder once.
_MAPPED: LRU[tuple, Network] = LRU(8)


def mapped_network(path: str, period: str | None, digest: str, source: str | None = None,
                   metadata: Mapping[str, Any] | None = None, search: bool = False) -> Network:
    """A mapped network as a pickled one is unpickled (``Network.__reduce_ex__``): its folder
    mapped again in this process, once it is known to hold what it held when the network was
    pickled.

    Parameters
    ----------
    path, period
        The folder (absolute) and the traffic period it was loaded with.
    digest
        The sha256 of its ``network.json`` then (whose manifest holds every array's sha256).
    source, metadata
        What the network said of itself, where not its folder's (a private copy of a network
        read from GeoJSON: ``shared_copy``); None for the folder's own.
    search
        Whether it was the network as searches need it (``Network.for_search``).

    Raises
    ------
    VpcroError
        When the folder cannot be mapped, or its manifest has changed since (the network was
        written again in between): one line naming it.
    """
    key = (path, period, digest, source, search)
    net = _MAPPED.get(key)
    if net is None:
        net = load_binary_network(path, period=period)
        if net._mapped[1][2] != digest:
            raise VpcroError(f"{Path(path) / META}: the network changed since it was sent to "
                             f"this process (its manifest's sha256 differs): start again")
        changes: dict[str, Any] = {}
        if source is not None:
            changes["source"] = source
        if metadata is not None:
            changes["metadata"] = dict(metadata)
        net = replace(net.for_search() if search else net, **changes).mapped_as(
            mapped_network, (path, period, digest, source, metadata))
        _MAPPED.put(key, net)
    return net


def binary_document(path: str | Path) -> dict[str, Any]:
    """The GeoJSON document a network folder was written from, rebuilt from its columns.

    Raises
    ------
    VpcroError
        As :func:`load_binary_network`.
    """
    path = Path(path)
    folder, strings, kinds, positions, offsets = _open(path)
    groups = {g: [(key, _Column(folder, kind, name, strings).all())
                  for key, kind, name in folder.columns[g]]
              for g in ("properties", "feature", "geometry")}
    off = offsets.tolist()
    width3 = positions.shape[1] == 3
    flat = positions.tolist() if not width3 else [
        p[:2] if p[2] != p[2] else p for p in positions.tolist()]
    features = []
    for i, kind in enumerate(kinds.tolist()):
        props = {}
        for key, values in groups["properties"]:
            if values[i] is not _ABSENT:
                props[key] = values[i]
        coords = flat[off[i]] if kind == 0 else flat[off[i]:off[i + 1]]
        geometry = {"type": _KINDS[kind], "coordinates": coords}
        for key, values in groups["geometry"]:
            if values[i] is not _ABSENT:
                geometry[key] = values[i]
        feature = {"type": "Feature", "properties": props, "geometry": geometry}
        for key, values in groups["feature"]:
            if values[i] is not _ABSENT:
                feature[key] = values[i]
        features.append(feature)
    return {**folder.document, "features": features}


def check_binary_network(path: str | Path) -> int:
    """Check every array of a network folder against the sha256 its manifest records.

    Returns
    -------
    int
        The number of arrays checked.

    Raises
    ------
    VpcroError
        For the first array whose header, size or hash does not check out, naming its file.
    """
    path = Path(path)
    folder = _Folder(path)
    for name, entry in folder.manifest.items():
        folder.array(name, None)
        file = path / entry["file"]
        if file_sha256(file) != entry.get("sha256"):
            raise VpcroError(f"{file}: its sha256 differs from the manifest's: damaged")
    load_binary_network(path)
    return len(folder.manifest)
