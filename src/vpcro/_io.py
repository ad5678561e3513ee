"""Reading inputs within a size limit, and writing outputs whole or not at all.

Every file or folder vpcro writes goes through here, so that three promises hold everywhere:

- An output appears whole or not at all: it is written under a temporary name beside its place
  and renamed over it at the end, so that a crash, an interrupt or a SIGKILL at any instant
  leaves either the old output or the new one, never a part of one.
- Nothing a user owns is destroyed: an output is refused when it is one of the command's inputs,
  and a folder is replaced only when vpcro wrote it (a marker file inside says so).
- What a killed run left behind (its temporary files and folders, named with its process id) is
  removed by the next run that writes beside it.
"""

from __future__ import annotations

import csv
import ctypes
import errno
import gc
import hashlib
import io
import json
import os
import re
import shutil
import stat
import tempfile
import threading
from contextlib import contextmanager
from functools import cache
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

from ._errors import VpcroError

#: The file inside every folder vpcro writes; a folder without it is never replaced.
MARKER = ".vpcro-output"
#: Temporary names carry this and the writer's process id, so a later run can tell a dead
#: run's leftovers (safe to remove) from a live one's.
_TEMP_TAG = "vpcro-tmp"
#: The end of a temporary file's name (``atomic_write_text``).
_TEMP_SUFFIX = ".tmp"
#: The name of a resumable output's work folder (``work_folder``) carries this instead.
_WORK_TAG = "vpcro-work"
_LEFTOVER = re.compile(rf"^\.(?P<name>.+)\.{_TEMP_TAG}-(?P<pid>[0-9]+)-")

#: The largest input file of each kind read whole into memory, in bytes.
MAX_TEXT_BYTES = 64 << 20


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def give_normal_mode(path: str | Path, *, folder: bool = False) -> None:
    """Give a file (or folder) made by ``tempfile``, which makes them private, the mode a plain
    ``open`` (``mkdir``) would have given it under the process's umask."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, (0o777 if folder else 0o666) & ~umask)


def _temp_prefix(path: Path) -> str:
    return f".{path.name}.{_TEMP_TAG}-{os.getpid()}-"


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True  # someone else's live process (or a pid we cannot ask about): keep
    try:  # a zombie (killed, not yet reaped by its new parent) writes nothing any more
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def remove_leftovers(path: str | Path) -> list[Path]:
    """Remove the temporary files and folders that dead vpcro runs left beside ``path``.

    Parameters
    ----------
    path
        An output path. Removed are the leftovers, in its folder, whose writing process is no
        longer running: of an output of the same name, its temporary files and folders; of
        any other output, its temporary files (a killed run's partial output, which a run
        written under another name would otherwise never tidy). Another output's folders are
        left to it: one may be its old folder, set aside, that its next run puts back.

    Returns
    -------
    list of Path
        What was removed.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        m = _LEFTOVER.match(entry.name)
        if not m or _alive(int(m["pid"])):
            continue
        if m["name"] != path.name and not (entry.name.endswith(_TEMP_SUFFIX)
                                           and entry.is_file(follow_symlinks=False)):
            continue
        target = Path(entry.path)
        try:
            if entry.is_dir(follow_symlinks=False):
                if (target / MARKER).is_file() or not any(target.iterdir()):
                    shutil.rmtree(target)
                else:
                    continue  # not what vpcro writes: leave it
            else:
                target.unlink()
        except OSError:
            continue
        removed.append(target)
    return removed


#: A private temporary folder's name (``private_folder``): its kind, its process's id.
_PRIVATE = re.compile(r"^vpcro-(?P<kind>[a-z]+)-(?P<pid>[0-9]+)-[A-Za-z0-9_]+$")


def _started(pid: int) -> str | None:
    """When process ``pid`` started, in clock ticks since boot (``/proc/PID/stat``'s 22nd
    field), or None where the system does not say: with its pid, it names one process even
    after the pid is reused."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            stat_line = fh.read()
    except OSError:
        return None
    # The command's name, in parentheses, may hold spaces and parentheses: count after it.
    fields = stat_line[stat_line.rfind(b")") + 2:].split()
    return fields[19].decode() if len(fields) > 19 else None


def _stale_private(entry: os.DirEntry, kind: str) -> bool:
    """Whether ``entry`` is a private folder of ``kind`` that vpcro made (its name and its
    marker say so, and this user owns it) for a process that has ended."""
    m = _PRIVATE.match(entry.name)
    if not m or m["kind"] != kind or not entry.is_dir(follow_symlinks=False):
        return False
    try:
        if entry.stat(follow_symlinks=False).st_uid != os.getuid():
            return False
    except OSError:
        return False
    doc = _marker(Path(entry.path))
    pid = int(m["pid"])
    if not doc or doc.get("written_by") != "vpcro" or doc.get("kind") != f"private-{kind}" \
            or doc.get("pid") != pid:
        return False
    if not _alive(pid):
        return True
    # A live process with that pid is another one when it started at another time.
    started = doc.get("started")
    return started is not None and _started(pid) not in (None, started)


def remove_stale_private(kind: str, folder: str | Path | None = None) -> list[Path]:
    """Remove the private folders of ``kind`` (``private_folder``) that vpcro runs killed
    outright left in the system's temporary folder (or ``folder``).

    Only a folder whose name and marker say vpcro made it for a process, owned by this user,
    whose process is no longer running (its pid is free, or now another process's) is removed.

    Returns
    -------
    list of Path
        What was removed.
    """
    where = Path(folder) if folder is not None else Path(tempfile.gettempdir())
    removed = []
    try:
        entries = list(os.scandir(where))
    except OSError:
        return removed
    for entry in entries:
        if _stale_private(entry, kind):
            try:
                shutil.rmtree(entry.path)
            except OSError:
                continue
            removed.append(Path(entry.path))
    return removed


@contextmanager
def private_folder(kind: str) -> Iterator[Path]:
    """A new folder of this process's in the system's temporary folder, removed when the block
    ends.

    A process killed outright (SIGKILL, a power cut) cannot remove it: its name and a marker
    inside name the process, so that the next run of any vpcro command that makes one of the
    same ``kind`` removes it (``remove_stale_private``) once that process has ended.

    Parameters
    ----------
    kind
        Lower-case letters: what the folder is for ("shared").

    Yields
    ------
    Path
    """
    remove_stale_private(kind)
    path = Path(tempfile.mkdtemp(prefix=f"vpcro-{kind}-{os.getpid()}-"))
    try:
        doc = {"written_by": "vpcro", "kind": f"private-{kind}", "pid": os.getpid(),
               "started": _started(os.getpid())}
        (path / MARKER).write_text(json.dumps(doc) + "\n", encoding="utf-8")
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)


#: What vpcro's temporary names add to an output's name at most (``.NAME.vpcro-tmp-PID-XXXXXXXX
#: .tmp``, with a pid of up to 7 digits), which the file system must allow too.
_TEMP_NAME_EXTRA = len(f"..{_TEMP_TAG}-1234567-12345678.tmp")
#: The longest path Linux takes (``PATH_MAX``), with its final NUL.
_PATH_MAX = 4096


def _name_max(path: Path) -> int:
    """The longest file name the file system holding ``path`` (or its nearest existing parent)
    allows."""
    for folder in (path, *path.parents):
        try:
            return os.pathconf(folder, "PC_NAME_MAX")
        except (OSError, ValueError, AttributeError):
            continue
    return 255


def check_output_name(output: str | Path) -> None:
    """Refuse an output path the file system cannot hold, before any work: a name longer than
    it allows (less what vpcro's temporary name beside it adds), or a path longer than the
    system's limit.

    Raises
    ------
    VpcroError
        Naming the output, the name that is too long and the limit.
    """
    path = Path(os.path.abspath(output))
    limit = _name_max(path.parent)
    parts = path.parts[1:]
    for i, part in enumerate(parts):
        allowed = limit - (_TEMP_NAME_EXTRA if i == len(parts) - 1 else 0)
        if len(os.fsencode(part)) > allowed:
            raise VpcroError(f"{_short_path(output)}: the name {_short_path(part)} is "
                             f"{len(os.fsencode(part))} bytes long; this file system allows "
                             f"{allowed} for an output (vpcro writes it under a longer "
                             f"temporary name first): give a shorter name")
    size = len(os.fsencode(str(path)))
    if size + _TEMP_NAME_EXTRA >= _PATH_MAX:
        raise VpcroError(f"{_short_path(output)}: the path is {size} bytes long; the system "
                         f"allows less than {_PATH_MAX - _TEMP_NAME_EXTRA} for an output: give "
                         f"a shorter path")


def _short_path(text: str | Path, keep: int = 40) -> str:
    """A long path or name as its start and end, so that an error about it stays one line."""
    text = str(text)
    return text if len(text) <= 2 * keep else f"{text[:keep]}...{text[-keep:]}"


def refuse_overwriting_inputs(output: str | Path | None, inputs: Iterable[str | Path | None]
                              ) -> None:
    """Raise ``VpcroError`` when ``output`` is one of ``inputs`` (the same file, also through
    another name or a hard link), so a command never writes over what it reads; or when the
    file system cannot hold its name (``check_output_name``). Every command that writes a file
    calls it before the work."""
    if output is None:
        return
    check_output_name(output)
    for given in inputs:
        if given is None:
            continue
        try:
            same = os.path.samefile(output, given)
        except (OSError, ValueError):
            continue  # one of them does not exist (yet): nothing to overwrite
        if same:
            raise VpcroError(f"{output}: is also an input ({given}); choose another output")


def atomic_write_text(path: str | Path, chunks: Iterable[str]) -> None:
    """Write ``chunks`` to ``path`` through a temporary file in the same folder, renamed at the
    end, so an interrupted or failed write never leaves a partial file at ``path``.

    Raises
    ------
    VpcroError
        When the file cannot be written (naming it and the reason: no space, too large, no
        permission...); ``path`` is then as it was.
    """
    _atomic_write(path, lambda fd: os.fdopen(fd, "w", encoding="utf-8", newline=""), chunks)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """``atomic_write_text`` for bytes."""
    _atomic_write(path, lambda fd: os.fdopen(fd, "wb"), [data])


def _atomic_write(path: str | Path, open_fd: Callable[[int], Any], chunks: Iterable) -> None:
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    check_output_name(path)
    if path.is_dir():
        raise VpcroError(f"{path}: is a folder; give a file name")
    remove_leftovers(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=_temp_prefix(path), suffix=_TEMP_SUFFIX, dir=folder)
    except OSError as exc:
        raise VpcroError(f"{path}: cannot write: {_reason(exc)}") from None
    try:
        with open_fd(fd) as fh:
            for chunk in chunks:
                fh.write(chunk)
            fh.flush()
            os.fsync(fh.fileno())
        give_normal_mode(tmp)
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise VpcroError(f"{path}: cannot write: {_reason(exc)}") from None
        raise


# --- folders ---------------------------------------------------------------------------------

_RENAME_EXCHANGE = 2  # linux/fs.h


@cache
def _renameat2() -> Callable[..., int] | None:
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


def exchange(a: str | Path, b: str | Path) -> bool:
    """Swap two paths in one step (Linux ``renameat2(RENAME_EXCHANGE)``); False where the system
    or the file system cannot, and the caller falls back to two renames."""
    fn = _renameat2()
    if fn is None:
        return False
    at_cwd = -100  # AT_FDCWD
    if fn(at_cwd, os.fsencode(a), at_cwd, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _marker(folder: Path) -> dict[str, Any] | None:
    """What vpcro's marker in ``folder`` says (an empty dict for an unreadable one), or None
    when there is no marker."""
    try:
        doc = json.loads((folder / MARKER).read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError, RecursionError):
        return {}
    return doc if isinstance(doc, dict) else {}


def _listing(folder: Path) -> list[str]:
    """Every file and folder below ``folder`` but the marker, as sorted relative POSIX paths
    (a folder's with a final ``/``: an empty one someone made counts too)."""
    out = []
    for root, dirs, files in os.walk(folder):
        for name in dirs:
            out.append(Path(root, name).relative_to(folder).as_posix() + "/")
        for name in files:
            rel = Path(root, name).relative_to(folder).as_posix()
            if rel != MARKER:
                out.append(rel)
    return sorted(out)


def _write_marker(folder: Path, kind: str, identity: dict[str, str] | None,
                  files: list[str] | None = None) -> None:
    doc: dict[str, Any] = {"written_by": "vpcro", "kind": kind}
    if identity:
        doc["identity"] = identity
    if files is not None:
        doc["files"] = files  # what vpcro wrote: anything else in the folder is someone's
    (folder / MARKER).write_text(json.dumps(doc) + "\n", encoding="utf-8")


def check_output_folder(out: str | Path, *, kind: str,
                        inputs: Iterable[str | Path | None] = (),
                        identity: dict[str, str] | None = None, force: bool = False) -> Path:
    """Refuse an output folder that vpcro must not replace, with a one-line reason.

    A folder may be written when it does not exist, is empty, or holds vpcro's marker (vpcro
    wrote it). The file system root, the home folder, the current folder and its parents are
    always refused, as is a folder holding one of ``inputs``, and a name the file system cannot
    hold (``check_output_name``). Unless ``force``, a folder vpcro wrote is refused too when it
    holds a file vpcro did not write there, or an output of another ``identity``.

    A symbolic link is followed: the folder it names is the one written (the link stays).

    Parameters
    ----------
    identity : dict of str to str, optional
        ``{"key": ..., "about": ...}``: what the new output is an output of (``key``), and how
        to name it to a person (``about``); a folder whose marker names another key is refused.
    force : bool
        Replace a folder vpcro wrote even when it holds files of someone else or another
        identity.

    Returns
    -------
    Path
        ``out``, resolved (links followed).
    """
    given = Path(out)
    check_output_name(given)
    path = Path(os.path.realpath(given))
    here = Path(os.path.realpath(os.getcwd()))
    home = Path(os.path.realpath(os.path.expanduser("~")))
    if path == Path(path.anchor) or path == home or path == here or path in here.parents:
        raise VpcroError(f"{given}: refusing to replace this folder (the root, your home, the "
                         f"current folder or one of its parents); give a new folder for the {kind}")
    if os.path.lexists(path) and not path.is_dir():
        raise VpcroError(f"{given}: exists and is not a folder; give a folder for the {kind}")
    for given_input in inputs:
        if given_input is None:
            continue
        inp = Path(os.path.realpath(given_input))
        if path == inp or path in inp.parents:
            raise VpcroError(f"{given}: holds the input {given_input}; give another folder")
    if not path.is_dir():
        return path
    marker = _marker(path)
    if marker is None:
        try:
            empty = not any(path.iterdir())
        except OSError as exc:
            raise VpcroError(f"{given}: cannot read: {_reason(exc)}") from None
        if not empty:
            raise VpcroError(f"{given}: is a folder vpcro did not write (no {MARKER} in it); "
                             f"refusing to replace it: give a new or empty folder")
        return path
    if force:
        return path
    old = marker.get("identity")
    if identity and isinstance(old, dict) and old.get("key") != identity.get("key"):
        raise VpcroError(f"{given}: holds a {kind} of other inputs ({old.get('about', '?')}), "
                         f"not of {identity.get('about', 'these')}; give --force to replace it, "
                         f"or another folder")
    listed = marker.get("files")
    if isinstance(listed, list):
        ours = set(listed)
        try:
            extra = next((f for f in _listing(path) if f not in ours), None)
        except OSError as exc:
            raise VpcroError(f"{given}: cannot read: {_reason(exc)}") from None
        if extra is not None:
            raise VpcroError(f"{given}: holds {extra}, which vpcro did not write; refusing to "
                             f"replace the folder: move the file away, or give --force to "
                             f"replace it anyway")
    return path


def open_output_folder(out: str | Path, *, kind: str, inputs: Iterable[str | Path | None] = (),
                       identity: dict[str, str] | None = None, force: bool = False) -> Path:
    """Make, or take up again, an output folder written in place a piece at a time (each piece
    whole, by ``atomic_write_text`` or ``write_folder``): a resumable output whose finished
    pieces a rerun finds where they are.

    The folder is checked as ``check_output_folder`` checks it, made if new, and marked as
    vpcro's (with ``identity``) before anything is written in it; ``close_output_folder``
    records what it holds at the end.

    Returns
    -------
    Path
        The folder, resolved.
    """
    path = check_output_folder(out, kind=kind, inputs=inputs, identity=identity, force=force)
    try:
        path.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path / MARKER, [json.dumps(
            {"written_by": "vpcro", "kind": kind, **({"identity": identity} if identity else {})})
            + "\n"])
    except OSError as exc:
        raise VpcroError(f"{out}: cannot write the {kind}: {_reason(exc)}") from None
    return path


def close_output_folder(path: str | Path, *, kind: str,
                        identity: dict[str, str] | None = None) -> None:
    """Record in the marker of a folder made by ``open_output_folder`` every file it now holds
    (anything added later is someone else's)."""
    path = Path(path)
    doc: dict[str, Any] = {"written_by": "vpcro", "kind": kind}
    if identity:
        doc["identity"] = identity
    doc["files"] = [f for f in _listing(path) if not _LEFTOVER.match(Path(f).name)]
    atomic_write_text(path / MARKER, [json.dumps(doc) + "\n"])


def work_folder(out: str | Path) -> Path:
    """The folder a resumable output is written in (``write_folder(..., resumable=True)``):
    beside ``out``, hidden, and the same on every run, so that a killed run's work is found."""
    path = Path(os.path.realpath(out))  # a link's target is the folder written
    return path.with_name(f".{path.name}.{_WORK_TAG}")


def write_folder(out: str | Path, fill: Callable[[Path], None], *, kind: str,
                 inputs: Iterable[str | Path | None] = (), resumable: bool = False,
                 identity: dict[str, str] | None = None, force: bool = False) -> Path:
    """Write a folder whole: ``fill`` writes into a temporary folder beside ``out``, which then
    takes ``out``'s place in one step.

    At every instant ``out`` is the complete old folder or the complete new one (an exchange of
    the two where the system has it; elsewhere two renames, and a run killed between them is
    put right by the next). The old folder is removed only once it has been moved aside.

    A ``resumable`` folder is written in ``work_folder(out)``, which a failed, interrupted or
    killed run leaves as it was, so that ``fill`` finds there what the earlier run finished; it
    is locked while a run writes it, so that two runs never write one folder.

    Parameters
    ----------
    out
        The folder to write; checked with ``check_output_folder``.
    fill
        Writes the folder's content into the folder it is given.
    kind
        What the folder holds, for messages and the marker ("study").
    inputs
        The command's input files, which ``out`` must not hold.
    identity, force
        As for ``check_output_folder``; the marker of the new folder records ``identity`` and
        every file ``fill`` wrote.

    Raises
    ------
    VpcroError
        For a refused folder or a failed write, naming the folder and the reason; ``out`` is
        then as it was.
    """
    path = check_output_folder(out, kind=kind, inputs=inputs, identity=identity, force=force)
    parent = path.parent
    _restore_aside(path)
    remove_leftovers(path)
    lock = None
    try:
        parent.mkdir(parents=True, exist_ok=True)
        if resumable:
            tmp, lock = _open_work_folder(path, kind)
        else:
            tmp = Path(tempfile.mkdtemp(prefix=_temp_prefix(path), dir=parent))
            give_normal_mode(tmp, folder=True)
    except OSError as exc:
        raise VpcroError(f"{out}: cannot write the {kind}: {_reason(exc)}") from None
    try:
        return _fill_and_swap(path, tmp, fill, out=out, kind=kind, inputs=inputs,
                              keep=resumable, identity=identity, force=force)
    finally:
        if lock is not None:
            os.close(lock)


def _fill_and_swap(path: Path, tmp: Path | None, fill: Callable[[Path], None], *,
                   out: str | Path, kind: str, inputs: Iterable[str | Path | None],
                   keep: bool, identity: dict[str, str] | None = None,
                   force: bool = False) -> Path:
    try:
        # The marker first: a run killed while filling leaves a folder known to be vpcro's.
        _write_marker(tmp, kind, identity)
        fill(tmp)
        _write_marker(tmp, kind, identity, _listing(tmp))
        _fsync_tree(tmp)
        if os.path.lexists(path):
            # Still ours after the work.
            check_output_folder(out, kind=kind, inputs=inputs, identity=identity, force=force)
            if not exchange(tmp, path):
                aside = _aside(path)
                os.rename(path, aside)
                os.rename(tmp, path)
                tmp = aside
        else:
            os.rename(tmp, path)
            tmp = None
    except OSError as exc:
        if tmp is not None and not keep:
            shutil.rmtree(tmp, ignore_errors=True)
        raise VpcroError(f"{out}: cannot write the {kind}: {_reason(exc)}") from None
    except BaseException:
        if tmp is not None and not keep:
            shutil.rmtree(tmp, ignore_errors=True)
        raise
    if tmp is not None:  # now the old folder
        shutil.rmtree(tmp, ignore_errors=True)
    return path


def _open_work_folder(path: Path, kind: str) -> tuple[Path, int | None]:
    """``work_folder(path)``, made or found again, and locked (the lock's descriptor)."""
    work = work_folder(path)
    if os.path.lexists(work):
        # Empty: a run killed before it wrote the marker made it.
        if work.is_symlink() or not work.is_dir() or not (
                (work / MARKER).is_file() or not any(work.iterdir())):
            raise VpcroError(f"{work}: is not the unfinished {kind} vpcro writes there (no "
                             f"{MARKER} in it); move it away")
    else:
        work.mkdir(exist_ok=True)
    try:
        import fcntl
    except ImportError:  # not on a POSIX system: no lock
        return work, None
    fd = os.open(work, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise VpcroError(f"{path}: another vpcro run is writing this {kind} (it holds the lock "
                         f"of {work}); wait for it to end") from None
    return work, fd


def _aside(path: Path) -> Path:
    return path.with_name(f".{path.name}.{_TEMP_TAG}-{os.getpid()}-aside")


def _restore_aside(path: Path) -> None:
    """Put back a folder that a run killed between its two renames left aside."""
    if os.path.lexists(path):
        return
    for entry in path.parent.glob(f".{path.name}.{_TEMP_TAG}-*-aside"):
        m = _LEFTOVER.match(entry.name)
        if m and not _alive(int(m["pid"])) and (entry / MARKER).is_file():
            os.rename(entry, path)
            return


def fsync_file(path: str | Path) -> None:
    """Wait until ``path``'s content is on the disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_tree(folder: Path) -> None:
    # So that after a power cut the renamed folder holds what was written, not empty files.
    for root, _, files in os.walk(folder):
        for name in files:
            fsync_file(os.path.join(root, name))


# --- reading ---------------------------------------------------------------------------------

def keep_loaded() -> None:
    """Take everything alive now out of the cyclic collector's scans (``gc.freeze``), for a
    process that goes on to serve what it has loaded.

    A loaded network is a million objects that live as long as the process; every full
    collection would scan them all again (0.6 s on Porto all-roads, with every request of the
    process waiting), and in a forked worker it would write to the pages it shares with its
    parent. Objects made later are collected as ever.
    """
    gc.collect()
    gc.freeze()


#: ``madvise``'s advice to drop a range's pages from the process (``MADV_DONTNEED``, Linux).
_MADV_DONTNEED = 4


def release_mapped_pages() -> int:
    """Drop from this process the resident pages of its shared read-only file mappings (a
    network folder's arrays, customized metrics' files), and say how many bytes they were.

    The pages stay in the page cache, and a process that reads one again has it back at once
    (a minor fault); a process that will read few of them (a service's supervisor, which
    loaded and warmed the app that its workers serve) then holds none of those it read only
    while warming, and a worker forked from it counts only the pages it reads itself (on a
    region of 12.5 million segments, 2 GB of the network folder's pages that the warm-ups
    read). Only mappings both shared and read-only are dropped: their pages are the file's,
    so nothing written is lost. Does nothing (0) where ``/proc/self/maps`` or ``madvise``
    is missing.
    """
    try:
        with open("/proc/self/maps") as fh:
            lines = fh.read().splitlines()
        madvise = ctypes.CDLL(None, use_errno=True).madvise
    except (OSError, AttributeError):
        return 0
    madvise.argtypes = (ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int)
    released = 0
    for line in lines:
        fields = line.split()
        if len(fields) < 6 or fields[1] != "r--s" or not fields[5].startswith("/"):
            continue
        start, end = (int(x, 16) for x in fields[0].split("-"))
        if madvise(start, end - start, _MADV_DONTNEED) == 0:
            released += end - start
    return released


def release_free_heap() -> bool:
    """Give the C heap's free memory back to the system (glibc's ``malloc_trim``), so that
    what a start-up freed (the contraction's temporary lists: half a gigabyte on a region of
    5 million nodes) is not resident in a service's supervisor and every worker forked from
    it. Whether it could be asked (False where the C library has no ``malloc_trim``)."""
    try:
        trim = ctypes.CDLL(None).malloc_trim
    except (OSError, AttributeError):
        return False
    trim.argtypes = (ctypes.c_size_t,)
    trim(0)
    return True


@contextmanager
def paused_gc() -> Iterator[None]:
    """Run a block with the cyclic garbage collector paused (it is restored after).

    Parsing a large document makes millions of objects that all live on; the collector would
    scan them again and again and free nothing (Porto all-roads parses in 1.5 s instead of
    3.5 s). Any cycles the block makes are collected once the collector runs again.
    """
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of a file's bytes (hexadecimal), read in blocks of 1 MiB."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_bytes(path: str | Path, what: str, *, max_bytes: int = MAX_TEXT_BYTES) -> bytes:
    """The bytes of ``path``, refused when it is not a regular file or is larger than
    ``max_bytes`` (so ``/dev/zero`` or a huge file is an error, not a memory exhaustion).

    Raises
    ------
    VpcroError
        Naming the file, what it should hold (``what``) and what is wrong.
    """
    path = Path(path)
    try:
        # Non-blocking, so that opening a FIFO nobody writes to does not hang; the type check
        # then refuses it.
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with open(fd, "rb", closefd=True) as fh:
            mode = os.fstat(fh.fileno()).st_mode
            if not stat.S_ISREG(mode):
                kind = "a folder" if stat.S_ISDIR(mode) else "not a regular file"
                raise VpcroError(f"{path}: cannot read {what}: {kind}")
            data = fh.read(max_bytes + 1)
    except IsADirectoryError:
        raise VpcroError(f"{path}: cannot read {what}: a folder") from None
    except OSError as exc:
        raise VpcroError(f"{path}: cannot read {what}: {_reason(exc)}") from None
    if len(data) > max_bytes:
        raise VpcroError(f"{path}: {what} larger than {max_bytes >> 20} MiB; refusing to read it")
    return data


def read_text(path: str | Path, what: str, *, max_bytes: int = MAX_TEXT_BYTES) -> str:
    """The text of the UTF-8 file ``path`` (a leading byte-order mark dropped), within
    ``max_bytes``; see ``read_bytes``."""
    try:
        # utf-8-sig: spreadsheets save "CSV UTF-8" with a byte-order mark before the header.
        return read_bytes(path, what, max_bytes=max_bytes).decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise VpcroError(f"{path}: not UTF-8 text ({what}): {exc}") from None


def check_document(doc: Any, where: str | Path, what: str, format: str,
                   version: int) -> dict[str, Any]:
    """``doc`` when it is a JSON object whose ``format`` is ``format`` and ``version`` is
    ``version``: vpcro's versioned documents (a binary network's metadata, a SUMO scenario, an
    adoption study's summary) are checked alike.

    Parameters
    ----------
    doc
        The parsed document.
    where
        The file it came from, to name in the message.
    what
        What it should be, after "not": ``"a vpcro SUMO scenario"``.
    format, version
        The format it must say it is, and the one version of it this vpcro reads.

    Raises
    ------
    VpcroError
        One line: not an object, another format (or none), another version.
    """
    if not isinstance(doc, dict):
        raise VpcroError(f"{where}: not {what} (a JSON object expected)")
    if doc.get("format") != format:
        said = f"its format is {doc['format']!r}" if "format" in doc else "it has no format"
        raise VpcroError(f"{where}: not {what} ({said}, not {format!r})")
    if doc.get("version") != version:
        raise VpcroError(f"{where}: version {doc.get('version')!r} of {format} is not "
                         f"supported (this vpcro reads version {version})")
    return doc


def read_document(path: str | Path, what: str, format: str, version: int, *,
                  max_bytes: int = MAX_TEXT_BYTES) -> tuple[dict[str, Any], bytes]:
    """A versioned JSON document read whole (within ``max_bytes``, as ``read_bytes``) and
    checked (``check_document``); and its bytes, for a digest of them.

    Raises
    ------
    VpcroError
        One line: unreadable, too large, not JSON, or not the document (``check_document``).
    """
    data = read_bytes(path, what, max_bytes=max_bytes)
    try:
        doc = json.loads(data)
    except (ValueError, RecursionError) as exc:
        raise VpcroError(f"{path}: not valid JSON: {exc}") from None
    return check_document(doc, path, what, format, version), data


def read_csv(path: str | Path, what: str, *, max_bytes: int = MAX_TEXT_BYTES,
             any_field_size: bool = False) -> tuple[list[str], list[dict[str, str]]]:
    """The header and rows of a CSV file, names and values stripped of spaces; ``what`` names
    the file's content in the error for an unreadable file. ``any_field_size`` reads a field
    of any length (the file's size is bounded already), so that a long one is its row's
    error, not the file's."""
    path = Path(path)
    data = read_bytes(path, what, max_bytes=max_bytes)
    try:
        text = data.decode("utf-8-sig")
        with _csv_fields_up_to(max_bytes + 1 if any_field_size else None):
            reader = csv.DictReader(io.StringIO(text, newline=""))
            header = [h.strip() for h in (reader.fieldnames or [])]
            reader.fieldnames = header
            rows = [{k: (v or "").strip() for k, v in row.items() if k is not None}
                    for row in reader]
    except (UnicodeDecodeError, csv.Error) as exc:
        raise VpcroError(f"{path}: not a readable CSV: {exc}") from None
    return header, rows


#: csv's field size limit is the process's: raised for one read at a time, then restored.
_FIELD_LIMIT_LOCK = threading.Lock()


@contextmanager
def _csv_fields_up_to(limit: int | None) -> Iterator[None]:
    """csv's per-field limit (128 KiB) raised to ``limit`` while one file is read (None: as
    it is)."""
    if limit is None:
        yield
        return
    with _FIELD_LIMIT_LOCK:
        before = csv.field_size_limit()
        csv.field_size_limit(max(before, limit))
        try:
            yield
        finally:
            csv.field_size_limit(before)
