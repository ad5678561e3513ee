"""Recording a driving log live from an ELM327 OBD-II adapter, with python-OBD.

The recorder polls vehicle speed (PID 0x0D), engine fuel rate (0x5E) and mass air flow (0x10)
at a steady rate and writes the log of ``vpcro.obd.log`` as it goes: the header first, then one
row per poll, flushed at once, so a lost connection keeps every row read so far. A PID the car
does not support is skipped (and said so); recording fails only when speed, or every fuel PID,
is unsupported. A PID that misses one poll leaves an empty cell, which calibration counts as a
dropout. Standard OBD-II has no PID for traction battery power, so electric energy is not
recorded here; a log from a tool that reads the maker's PIDs can be calibrated instead.

python-OBD is an optional dependency: ``pip install 'vpcro[obd]'``.
"""

from __future__ import annotations

import logging
import os
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

from .._errors import VpcroError
from .log import FUEL_RATE, MAF, SPEED, TIME

#: (log column, python-OBD command name, PID, unit to convert to, what it is).
PIDS: tuple[tuple[str, str, int, str, str], ...] = (
    (SPEED, "SPEED", 0x0D, "kph", "vehicle speed"),
    (FUEL_RATE, "FUEL_RATE", 0x5E, "liter / hour", "engine fuel rate"),
    (MAF, "MAF", 0x10, "gram / second", "mass air flow"),
)
#: Stop when the car has answered nothing for this long (seconds).
SILENCE_S = 10.0


@dataclass
class Recording:
    """What :func:`record` wrote: the log's path and columns, its rows and empty cells, the
    columns skipped, and whether it stopped at ``duration`` or was interrupted."""

    path: Path
    columns: tuple[str, ...]
    rows: int = 0
    dropouts: int = 0  # empty cells: a PID that did not answer in time
    skipped: tuple[str, ...] = ()  # columns whose PID the car does not support
    stopped: str = "duration"  # duration | interrupted


def _import_obd() -> Any:
    try:
        import obd  # noqa: PLC0415 - optional dependency
    except ImportError:
        raise VpcroError("recording needs python-OBD, which is not installed: "
                         "pip install 'vpcro[obd]'") from None
    return obd


class _Capture(logging.Handler):
    """Keeps python-OBD's errors, to quote in our one-line errors instead of printing them."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        if record.levelno >= logging.ERROR:
            self.messages.append(record.getMessage())


@contextmanager
def _quiet_obd() -> Iterator[_Capture]:
    logger = logging.getLogger("obd")
    saved = logger.handlers[:], logger.propagate
    capture = _Capture()
    logger.handlers[:] = [capture]
    logger.propagate = False
    try:
        yield capture
    finally:
        logger.handlers[:], logger.propagate = saved


def _connect(obd: Any, port: str, baudrate: int | None, capture: _Capture) -> Any:
    if os.sep in port and not port.startswith(("socket://", "rfc2217://")) and not os.path.exists(port):
        raise VpcroError(f"{port}: no such port: is the OBD-II adapter plugged in?")
    conn = obd.OBD(port, baudrate=baudrate, fast=False)
    status = conn.status()
    detail = f" ({capture.messages[-1]})" if capture.messages else ""
    if status == obd.OBDStatus.NOT_CONNECTED:
        raise VpcroError(f"{port}: no ELM327 adapter answered: cannot open the port, or what is "
                         f"on it is not an ELM327{detail}")
    if status == obd.OBDStatus.ELM_CONNECTED:
        conn.close()
        raise VpcroError(f"{port}: the adapter answered but the car did not: is the adapter "
                         f"in the car's OBD-II socket?{detail}")
    if status == obd.OBDStatus.OBD_CONNECTED:
        conn.close()
        raise VpcroError(f"{port}: the adapter is in the car but the car does not answer: "
                         f"is the ignition on?{detail}")
    return conn


def choose_pids(supported: Callable[[str], bool], port: str) -> tuple[list[tuple], list[str]]:
    """Choose the PIDs to poll from those the car supports.

    Parameters
    ----------
    supported
        ``supported(command_name)``: whether the car answers the python-OBD command.
    port
        The adapter's port, for messages.

    Returns
    -------
    tuple of (list, list of str)
        The rows of ``PIDS`` to poll, and a description of each column skipped.

    Raises
    ------
    VpcroError
        When the car does not report speed, or reports neither fuel rate nor mass air flow.
    """
    chosen = [p for p in PIDS if supported(p[1])]
    skipped = [p for p in PIDS if p not in chosen]
    if PIDS[0] not in chosen:
        raise VpcroError(f"{port}: the car does not report vehicle speed (PID 0x0D), which a "
                         "log needs")
    if len(chosen) == 1:
        raise VpcroError(f"{port}: the car reports neither engine fuel rate (PID 0x5E) nor mass "
                         "air flow (PID 0x10); standard OBD-II has no PID for battery power, "
                         "so there is nothing to measure energy with")
    return chosen, [f"{p[0]} (PID 0x{p[2]:02X}, {p[4]})" for p in skipped]


def record(port: str, output: str | Path, *, duration_s: float | None = None,
           interval_s: float = 1.0, baudrate: int | None = None,
           notify: Callable[[str], None] | None = None) -> Recording:
    """Record a driving log from the ELM327 adapter on ``port`` into ``output``.

    Parameters
    ----------
    port
        Serial port of the adapter (``/dev/ttyUSB0``, ``/dev/rfcomm0``, ``COM3``), or a pyserial
        URL (``socket://host:35000`` for a Wi-Fi adapter).
    output
        The CSV log to write (replaced).
    duration_s
        Stop after this many seconds; ``None`` records until interrupted (Ctrl-C).
    interval_s
        Time between polls, in seconds.
    baudrate
        The adapter's baud rate (default: python-OBD tries the usual ones).
    notify
        Called with a line of progress or warning text (unsupported PIDs, the stop).

    Returns
    -------
    Recording

    Raises
    ------
    VpcroError
        When python-OBD is missing, the port or adapter does not answer, the car does not (or
        lacks the PIDs a log needs), the log cannot be written, or the connection is lost or
        silent during recording (the rows read so far are kept).
    """
    if not interval_s > 0:
        raise VpcroError(f"--interval must be a positive number of seconds, got {interval_s!r}")
    if duration_s is not None and not duration_s > 0:
        raise VpcroError(f"--duration must be a positive number of seconds, got {duration_s!r}")
    say = notify or (lambda _line: None)
    obd = _import_obd()
    with _quiet_obd() as capture:
        conn = _connect(obd, port, baudrate, capture)
        try:
            return _record(obd, conn, port, Path(output), duration_s, interval_s, say)
        finally:
            conn.close()


def _record(obd: Any, conn: Any, port: str, path: Path, duration_s: float | None,
            interval_s: float, say: Callable[[str], None]) -> Recording:
    chosen, skipped = choose_pids(lambda name: conn.supports(obd.commands[name]), port)
    for what in skipped:
        say(f"skipping {what}: not supported by this car")
    columns = (TIME, *(p[0] for p in chosen))
    result = Recording(path=path, columns=columns, skipped=tuple(skipped))
    try:
        fh = open(path, "w", encoding="utf-8", newline="")
    except OSError as exc:
        raise VpcroError(f"{path}: cannot write: {exc.strerror or exc}") from None
    silent_rows = max(5, int(SILENCE_S / interval_s))
    quiet = 0
    with fh:
        fh.write(",".join(columns) + "\n")
        fh.flush()
        say(f"recording {', '.join(columns[1:])} every {interval_s:g} s to {path}"
            + ("" if duration_s else " (Ctrl-C to stop)"))
        t0 = time.monotonic()
        tick = 0
        try:
            while True:
                now = time.monotonic() - t0
                cells = [f"{now:.3f}"]
                for column, name, _pid, unit, _what in chosen:
                    r = conn.query(obd.commands[name])
                    cells.append("" if r.is_null() else f"{r.value.to(unit).magnitude:.6g}")
                empty = sum(1 for c in cells[1:] if not c)
                result.dropouts += empty
                fh.write(",".join(cells) + "\n")
                fh.flush()
                result.rows += 1
                if conn.status() == obd.OBDStatus.NOT_CONNECTED:
                    raise VpcroError(f"{port}: connection to the adapter lost after "
                                     f"{result.rows} rows (kept in {path})")
                quiet = quiet + 1 if empty == len(chosen) else 0
                if quiet >= silent_rows:
                    raise VpcroError(f"{port}: the car stopped answering ({quiet} polls without "
                                     f"data); {result.rows} rows kept in {path}")
                # Steady rate: the next tick on the fixed grid, skipping any a slow poll missed.
                tick = max(tick + 1, int((time.monotonic() - t0) / interval_s) + 1)
                if duration_s is not None and tick * interval_s >= duration_s:
                    break
                time.sleep(max(0.0, t0 + tick * interval_s - time.monotonic()))
        except KeyboardInterrupt:
            result.stopped = "interrupted"
    say(f"wrote {result.rows} rows to {path} ({result.dropouts} empty cells)")
    return result
