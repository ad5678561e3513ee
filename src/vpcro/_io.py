"""Writing output files whole or not at all."""

from __future__ import annotations

import csv
import os
import tempfile
from pathlib import Path
from typing import Iterable

from ._errors import VpcroError


def give_normal_mode(path: str | Path, *, folder: bool = False) -> None:
    """Give a file (or folder) made by ``tempfile``, which makes them private, the mode a plain
    ``open`` (``mkdir``) would have given it under the process's umask."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, (0o777 if folder else 0o666) & ~umask)


def atomic_write_text(path: str | Path, chunks: Iterable[str]) -> None:
    """Write ``chunks`` to ``path`` through a temporary file in the same folder, renamed at the
    end, so an interrupted or failed write never leaves a partial file at ``path``."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise VpcroError(f"{path}: cannot write: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            for chunk in chunks:
                fh.write(chunk)
        give_normal_mode(tmp)
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise VpcroError(f"{path}: cannot write: {exc.strerror or exc}") from None
        raise


def read_csv(path: str | Path, what: str) -> tuple[list[str], list[dict[str, str]]]:
    """The header and rows of a CSV file, names and values stripped of spaces; ``what`` names
    the file's content in the error for an unreadable file."""
    path = Path(path)
    try:
        # utf-8-sig: spreadsheets save "CSV UTF-8" with a byte-order mark before the header.
        with open(path, newline="", encoding="utf-8-sig") as fh:
            reader = csv.DictReader(fh)
            header = [h.strip() for h in (reader.fieldnames or [])]
            reader.fieldnames = header
            rows = [{k: (v or "").strip() for k, v in row.items() if k is not None}
                    for row in reader]
    except OSError as exc:
        raise VpcroError(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise VpcroError(f"{path}: not a readable CSV: {exc}") from None
    return header, rows
