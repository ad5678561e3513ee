"""OBD-II driving logs: reading and validating the CSV that ``vpcro obd record`` writes, in one
streaming pass that cuts the driving into windows.

A log is a CSV file with a header row and one row per sample. Columns, by name (case and
surrounding spaces ignored; any other column is ignored):

- ``time_s`` (s): time of the sample, from any origin; must not go backwards.
- ``speed_kph`` (km/h): vehicle speed, PID 0x0D (the car sends whole km/h).
- ``fuel_rate_lph`` (L/h): engine fuel rate, PID 0x5E.
- ``maf_gps`` (g/s): mass air flow, PID 0x10; fuel is derived from it (below).
- ``battery_power_kw`` (kW): traction battery power, positive = discharge (driving),
  negative = charge (regenerative braking).
- ``battery_voltage_v`` (V) with ``battery_current_a`` (A, positive = discharge): the same
  power as ``V * A / 1000``.

Fuel comes from ``fuel_rate_lph`` where the log has it (a direct reading), else from
``maf_gps``: an engine running at the stoichiometric air-fuel ratio burns
``maf / AFR_STOICH`` grams of gasoline per second, converted to litres with
``GASOLINE_DENSITY_G_PER_L``. Battery power comes from ``battery_power_kw``, else from
voltage times current. A column whose cells are all empty counts as absent. Standard OBD-II has
no PID for traction battery power: such columns come from the maker's own (mode 22) PIDs,
read with a tool that knows them.

Every value is checked against its physical range (``vpcro._checks``: ``LOG_TIME_S``,
``VEHICLE_SPEED_KPH``, ``FUEL_RATE_LPH``, ``MAF_GPS``, ``BATTERY_POWER_KW`` (also for voltage
times current), ``BATTERY_VOLTAGE_V``, ``BATTERY_CURRENT_A``), so every figure computed from a
log is finite. Bad logs raise a one-line :class:`~vpcro.VpcroError` naming the log, the data
row (1-based, header not counted) with its line number in the file, and the column: a value
that is not a number or is outside its range, time going backwards, a row wider than the
header. A row with an empty cell in a column the log uses is a *dropout* (an OBD reader writes
one when a PID does not answer in time): it is skipped and counted. A time step longer than
``MAX_STEP_S`` is a *gap* (the logger paused, or the car was parked): the log is split there,
and nothing is integrated over the gap.

**Streaming.** A log is read once, row by row (the csv module over the file, a block at a
time), and validated and integrated ``CHUNK_ROWS`` rows at a time: each time step is added to
the running sums of the window of driving it falls in (:class:`Windows`, step 1 of
``vpcro.obd.calibration``), and only finished windows are kept. Memory is bounded by a chunk
and the windows (about one a mile), never by the log's length; the work per row does not depend
on its values. So a :class:`DriveLog` holds the log's facts and windows, not its samples;
:meth:`DriveLog.read_samples` reads the samples again, as arrays, for a caller that wants them
(its memory then grows with the log). A line longer than ``MAX_LINE_CHARS``, or a quoted row
over more than ``MAX_RECORD_LINES`` lines, is an error, so no row can exhaust memory either.
Before that pass, a first one reads only as far as it takes to see a value in every energy
column of the header (one row, for most logs), to choose the columns.
"""

from __future__ import annotations

import array
import csv
import io
import itertools
import operator
import os
import stat
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator, TextIO

import numpy as np

from .._checks import (
    BATTERY_CURRENT_A,
    BATTERY_POWER_KW,
    BATTERY_VOLTAGE_V,
    FUEL_RATE_LPH,
    LOG_TIME_S,
    LOG_TIME_STEP_S,
    MAF_GPS,
    VEHICLE_SPEED_KPH,
    Range,
)
from .._errors import VpcroError
from ..core.traffic import METRES_PER_MILE

TIME = "time_s"
SPEED = "speed_kph"
FUEL_RATE = "fuel_rate_lph"
MAF = "maf_gps"
BATTERY_POWER = "battery_power_kw"
BATTERY_VOLTAGE = "battery_voltage_v"
BATTERY_CURRENT = "battery_current_a"
COLUMNS: tuple[str, ...] = (TIME, SPEED, FUEL_RATE, MAF, BATTERY_POWER, BATTERY_VOLTAGE,
                            BATTERY_CURRENT)
#: The physical range of each column's values (``vpcro._checks``).
RANGES: dict[str, Range] = {
    TIME: LOG_TIME_S, SPEED: VEHICLE_SPEED_KPH, FUEL_RATE: FUEL_RATE_LPH, MAF: MAF_GPS,
    BATTERY_POWER: BATTERY_POWER_KW, BATTERY_VOLTAGE: BATTERY_VOLTAGE_V,
    BATTERY_CURRENT: BATTERY_CURRENT_A,
}

#: Stoichiometric air-fuel mass ratio of gasoline: 14.7 (Heywood, *Internal Combustion Engine
#: Fundamentals*, McGraw-Hill 1988, sec. 3.3, about 14.6 for a typical gasoline; 14.7 is the
#: figure engine control and OBD software use; E10 blends are nearer 14.1). A warm engine runs
#: at it in closed loop; enrichment at full load and fuel cut on overrun make MAF-derived fuel
#: approximate there, so the fuel-rate PID is preferred where the car has it.
AFR_STOICH = 14.7
#: Density of gasoline in g/L: the middle of EN 228's 720-775 kg/m3 at 15 C (US summer and
#: winter blends sit in the same band).
GASOLINE_DENSITY_G_PER_L = 745.0
LITRES_PER_GALLON = 3.785411784  # US gallon
#: Longest time step, in seconds, that is integrated; a longer one is a gap and splits the log
#: (``vpcro._checks.LOG_TIME_STEP_S``).
MAX_STEP_S = LOG_TIME_STEP_S.high
#: Length of a window, in miles of driving (why a mile: ``vpcro.obd.calibration``).
WINDOW_MI = 1.0
#: The window lengths :func:`read_log` and :func:`windows` take.
WINDOW_MI_RANGE = Range("window_mi", 0.01, 100.0, "mi")
#: Below this speed (km/h) the car is stopped: OBD-II reports whole km/h, so this is a 0.
STOP_KPH = 1.0

#: Rows validated and integrated at a time: large enough that numpy's per-call cost is small
#: beside the rows', small enough that a chunk's cells take a few MB.
CHUNK_ROWS = 1 << 15
#: The longest line of a log, in characters (a real row is under 100).
MAX_LINE_CHARS = 1 << 16
#: The most lines one row may run over (a quoted cell can hold line breaks).
MAX_RECORD_LINES = 100
_BLOCK_CHARS = 1 << 18
_MI_PER_KPH_S = 1000.0 / METRES_PER_MILE / 3600.0


@dataclass(frozen=True)
class Windows:
    """Per-window totals of a log, as arrays (one entry per window, in driving order).

    Attributes
    ----------
    miles, seconds
        What each window drove, and in how long.
    fuel_gal, battery_kwh
        The fuel it burned and the net energy out of the battery; ``None`` where the log has
        no such column.
    stops, idle_s
        Its changes from moving to stopped, and its time spent stopped.
    dropped_mi
        Miles in gap-free stretches shorter than half a window, which no window holds.
    window_mi
        The window length the log was cut at.
    """

    miles: np.ndarray
    seconds: np.ndarray
    fuel_gal: np.ndarray | None
    battery_kwh: np.ndarray | None
    stops: np.ndarray
    idle_s: np.ndarray
    dropped_mi: float
    window_mi: float = WINDOW_MI

    def __repr__(self) -> str:
        return (f"Windows({self.miles.size} windows of {self.window_mi:g} mi, "
                f"{float(self.miles.sum()):.2f} mi, dropped_mi={self.dropped_mi:.2f})")

    @property
    def average_mph(self) -> np.ndarray:
        """Each window's average speed, idle included."""
        return self.miles / (self.seconds / 3600.0)

    @property
    def stops_per_mi(self) -> np.ndarray:
        """Each window's stops per mile."""
        return self.stops / self.miles

    @property
    def idle_share(self) -> np.ndarray:
        """The share of each window's time spent stopped."""
        return self.idle_s / self.seconds


@dataclass(frozen=True)
class Samples:
    """A log's usable samples as arrays, in time order (:meth:`DriveLog.read_samples`).

    ``fuel_lph`` is the fuel rate in L/h, ``battery_kw`` the traction battery power in kW,
    positive = discharge; either is ``None`` where the log has no such column.
    """

    time_s: np.ndarray
    speed_kph: np.ndarray
    fuel_lph: np.ndarray | None
    battery_kw: np.ndarray | None

    def __repr__(self) -> str:
        return f"Samples({self.time_s.size} samples)"


@dataclass(frozen=True)
class _Source:
    """Where a log's text comes from: a file (read again for each pass) or a string."""

    name: str
    path: Path | None = None
    text: str | None = None

    @contextmanager
    def open(self) -> Iterator[TextIO]:
        if self.text is not None:
            yield _TextBlocks(self.text)  # type: ignore[misc]
            return
        if self.path is None:  # a DriveLog built by hand, not read
            raise VpcroError(f"{self.name}: no file or text to read the log from")
        try:
            # O_NONBLOCK: opening a FIFO would otherwise wait for a writer, for ever.
            fd = os.open(self.path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        except OSError as exc:
            raise VpcroError(f"{self.name}: cannot read log: {exc.strerror or exc}") from None
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            os.close(fd)
            # /dev/zero, a FIFO, a terminal: endless or read-once, never a log to read twice.
            kind = "a folder" if stat.S_ISDIR(mode) else "not a regular file"
            raise VpcroError(f"{self.name}: cannot read log: {kind}")
        with open(fd, "rb") as raw:
            # utf-8-sig: spreadsheets save "CSV UTF-8" with a byte-order mark before the header.
            yield io.TextIOWrapper(raw, encoding="utf-8-sig", newline="")


class _TextBlocks:
    """``read(n)`` over a string by slices: a StringIO would copy the whole text first (at up
    to four bytes a character)."""

    def __init__(self, text: str):
        self._text, self._at = text, 0

    def read(self, n: int) -> str:
        block = self._text[self._at:self._at + n]
        self._at += len(block)
        return block


class _Records:
    """The csv records of one pass over a log, each line and row within the length limits."""

    def __init__(self, fh: TextIO, name: str):
        self.name = name
        self._fh = fh
        #: The line the last whole row ended on, set by the reading loop.
        self.row_line = 0
        self.csv = csv.reader(itertools.chain.from_iterable(self._blocks()))

    def __iter__(self) -> Iterator[list[str]]:
        return self.csv

    @property
    def line(self) -> int:
        """The line the reader has read up to."""
        return self.csv.line_num

    def _blocks(self) -> Iterator[list[str]]:
        # Lines a block at a time: a file's own line iterator would read a line of any length
        # (/dev/zero's copy on disk) into memory whole.
        carry = ""
        while True:
            # chain asks for a block once csv has taken every line of the last one.
            if self.csv.line_num - self.row_line > MAX_RECORD_LINES:
                raise VpcroError(f"{self.name}: line {self.row_line + 1}: a row runs over more "
                                 f"than {MAX_RECORD_LINES} lines (a quote left open?)")
            try:
                block = self._fh.read(_BLOCK_CHARS)
            except UnicodeDecodeError as exc:
                after = f" after line {self.csv.line_num}" if self.csv.line_num else ""
                raise VpcroError(f"{self.name}: not a text CSV (not UTF-8{after}): "
                                 f"{exc.reason}") from None
            if not block:
                if carry:
                    yield [carry]
                return
            # newline="" splits at \n, \r and \r\n and keeps them, as csv wants its lines. A
            # last line ending in \r is carried too: its \n may start the next block.
            lines = io.StringIO(carry + block, newline="").readlines()
            carry = "" if lines[-1].endswith("\n") else lines.pop()
            if len(carry) > MAX_LINE_CHARS:
                raise VpcroError(f"{self.name}: line {self.csv.line_num + len(lines) + 1}: "
                                 f"longer than {MAX_LINE_CHARS} characters; not a driving log")
            yield lines


@dataclass(frozen=True)
class _Layout:
    """Which columns of a log are read, where they are, and what they give."""

    header: tuple[str, ...]
    used: tuple[str, ...]
    at: tuple[int, ...]
    fuel_column: str | None
    battery_column: str | None


@contextmanager
def _records(source: _Source) -> Iterator[_Records]:
    with source.open() as fh:
        records = _Records(fh, source.name)
        try:
            yield records
        except csv.Error as exc:
            raise VpcroError(f"{source.name}: line {records.line}: not a readable CSV: "
                             f"{exc}") from None


def _layout(source: _Source) -> _Layout:
    """The header, and the columns to use: a first pass that stops as soon as every energy
    column in the header has shown a value (a column all empty counts as absent)."""
    name = source.name
    with _records(source) as records:
        first = next(iter(records), None)
        if first is None:
            raise VpcroError(f"{name}: empty log: expected a header row with "
                             f"{TIME}, {SPEED} and a fuel or battery column")
        header = tuple(h.strip().lower() for h in first)
        found = column_list(header)
        for col in (TIME, SPEED):
            if col not in header:
                raise VpcroError(f"{name}: missing column {col} (found: {found})")
        for col in COLUMNS:
            if header.count(col) > 1:
                raise VpcroError(f"{name}: column {col} appears {header.count(col)} times")
        unseen = {header.index(c): c for c in COLUMNS[2:] if c in header}
        present = set()
        for record in records:
            records.row_line = records.line
            for j in [j for j in unseen if j < len(record) and record[j].strip()]:
                present.add(unseen.pop(j))
            if not unseen:
                break

    fuel_column = FUEL_RATE if FUEL_RATE in present else MAF if MAF in present else None
    if BATTERY_POWER in present:
        battery_cols: tuple[str, ...] = (BATTERY_POWER,)
    elif BATTERY_VOLTAGE in present and BATTERY_CURRENT in present:
        battery_cols = (BATTERY_VOLTAGE, BATTERY_CURRENT)
    else:
        battery_cols = ()
    if fuel_column is None and not battery_cols:
        raise VpcroError(f"{name}: no fuel or battery column: need {FUEL_RATE} or {MAF}, or "
                         f"{BATTERY_POWER}, or {BATTERY_VOLTAGE} with {BATTERY_CURRENT} "
                         f"(found: {found})")
    used = (TIME, SPEED, *([fuel_column] if fuel_column else []), *battery_cols)
    battery_column = "*".join(battery_cols) or None
    return _Layout(header=header, used=used, at=tuple(header.index(c) for c in used),
                   fuel_column=fuel_column, battery_column=battery_column)


@dataclass
class _Counts:
    rows: int = 0
    samples: int = 0
    dropouts: int = 0
    start_s: float = 0.0
    end_s: float = 0.0


#: What a pass hands each chunk's usable samples to: time, speed, fuel (L/h), battery (kW).
_Sink = Callable[[np.ndarray, np.ndarray, "np.ndarray | None", "np.ndarray | None"], None]


def _scan(source: _Source, layout: _Layout, sink: _Sink) -> _Counts:
    """One pass over the log's rows: each chunk validated, its usable samples to ``sink``."""
    counts = _Counts()
    chunk = _Chunk(source.name, layout)
    width = len(layout.header)
    get = operator.itemgetter(*layout.at)
    with _records(source) as records:
        next(iter(records), None)  # the header, read by _layout
        cells: list[tuple[str, ...]] = []
        lines: list[int] = []
        reader, size = records.csv, CHUNK_ROWS
        # The one loop that runs per row: plain operations only (a row costs about 1 us).
        for record in reader:
            line = records.row_line = reader.line_num
            n = len(record)
            if n != width:
                if not any(record):
                    continue  # a blank line, e.g. at the end of a file
                if n > width:
                    raise VpcroError(f"{source.name}: data row {counts.rows + len(cells) + 1} "
                                     f"(line {line}): {n} cells, but the header has "
                                     f"{width} columns")
                # A short row (a logger cut off mid-line) reads as empty cells: a dropout.
                record = record + [""] * (width - n)
            row = get(record)
            if "" in row and not any(c.strip() for c in record):
                continue  # a line of commas and spaces
            cells.append(row)
            lines.append(line)
            if len(cells) == size:
                chunk.take(cells, lines, counts, sink)
                cells, lines = [], []
        if cells:
            chunk.take(cells, lines, counts, sink)
    if counts.samples < 2:
        raise VpcroError(f"{source.name}: too short: {counts.samples} usable rows of "
                         f"{counts.rows} ({counts.dropouts} with an empty cell); at least 2 "
                         f"are needed")
    return counts


def _shown(cell: str) -> str:
    """A cell for a message: quoted, and cut short if long."""
    cell = cell.strip()
    return repr(cell) if len(cell) <= 40 else repr(cell[:37]) + "..."


def _floats(cells: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray | None]:
    """A column's cells as floats (NaN where one is not a number) and, where some do not
    convert, which of them are empty."""
    try:
        return np.fromiter(map(float, cells), dtype=np.float64, count=len(cells)), None
    except ValueError:
        pass  # an empty cell (a dropout) or text: sort them out cell by cell
    values = np.empty(len(cells))
    empty = np.zeros(len(cells), dtype=bool)
    for k, cell in enumerate(cells):
        try:
            values[k] = float(cell)
        except ValueError:
            values[k] = np.nan
            empty[k] = not cell.strip()
    return values, empty


class _Chunk:
    """Validates a chunk of rows and hands on its usable samples, carrying the last sample's
    time across chunks so that time going backwards is caught at a chunk's first row too."""

    def __init__(self, name: str, layout: _Layout):
        self.name = name
        self.layout = layout
        self.last_t: float | None = None

    def take(self, cells: list[tuple[str, ...]], lines: list[int], counts: _Counts,
             sink: _Sink) -> None:
        used = self.layout.used
        columns = list(zip(*cells))
        values, empty = {}, np.zeros(len(cells), dtype=bool)
        for col, col_cells in zip(used, columns):
            values[col], e = _floats(col_cells)
            if e is not None:
                empty |= e
        first_row = counts.rows + 1
        counts.rows += len(cells)
        counts.dropouts += int(empty.sum())
        kept = np.flatnonzero(~empty)
        problem = self._first_problem(values, columns, kept, lines, first_row)
        if problem:
            raise VpcroError(problem)
        if not kept.size:
            return
        x = {col: v[kept] for col, v in values.items()}
        t = x[TIME]
        if self.last_t is None:
            counts.start_s = float(t[0])
        self.last_t = counts.end_s = float(t[-1])
        counts.samples += kept.size
        fuel = None
        if self.layout.fuel_column == FUEL_RATE:
            fuel = x[FUEL_RATE]
        elif self.layout.fuel_column == MAF:
            fuel = maf_to_lph(x[MAF])
        battery = None
        if BATTERY_POWER in x:
            battery = x[BATTERY_POWER]
        elif BATTERY_VOLTAGE in x:
            battery = _battery_kw(x[BATTERY_VOLTAGE], x[BATTERY_CURRENT])
        sink(t, x[SPEED], fuel, battery)

    def _first_problem(self, values: dict[str, np.ndarray], columns: list[tuple[str, ...]],
                       kept: np.ndarray, lines: list[int], first_row: int) -> str:
        """The message for the first usable row with a bad value, or ``""``: a row's cells in
        column order, then its battery power, then its time step."""
        def where(k: int) -> str:
            return f"{self.name}: data row {first_row + k} (line {lines[k]})"

        found: list[tuple[int, int, str]] = []  # (row in chunk, order in row, message)
        for order, (col, col_cells) in enumerate(zip(self.layout.used, columns)):
            v = values[col][kept]
            rng = RANGES[col]
            bad = np.flatnonzero(~((v >= rng.low) & (v <= rng.high)))
            if bad.size:
                k = int(kept[bad[0]])
                what = "a number" if np.isnan(values[col][k]) else rng.describe()
                found.append((k, order, f"{where(k)}, column {col}: "
                                        f"{_shown(col_cells[k])} is not {what}"))
        if BATTERY_VOLTAGE in values:
            with np.errstate(invalid="ignore", over="ignore"):  # bad cells are named above
                kw = _battery_kw(values[BATTERY_VOLTAGE][kept], values[BATTERY_CURRENT][kept])
            bad = np.flatnonzero(np.abs(kw) > BATTERY_POWER_KW.high)
            if bad.size:
                k = int(kept[bad[0]])
                found.append((k, len(columns), (
                    f"{where(k)}, columns {BATTERY_VOLTAGE} * {BATTERY_CURRENT}: "
                    f"{kw[bad[0]]:g} kW is not {BATTERY_POWER_KW.describe()}")))
        t = values[TIME][kept]
        if t.size:
            before = np.concatenate([[np.nan if self.last_t is None else self.last_t], t[:-1]])
            back = np.flatnonzero(t < before)
            if back.size:
                k = int(kept[back[0]])
                found.append((k, len(columns) + 1, (
                    f"{where(k)}, column {TIME}: time goes backwards "
                    f"({t[back[0]]:g} s after {before[back[0]]:g} s)")))
        return min(found)[2] if found else ""


def _battery_kw(volts: np.ndarray, amps: np.ndarray) -> np.ndarray:
    return volts * amps / 1000.0


class _Windower:
    """Cuts time steps into windows of driving as they stream past (step 1 of
    ``vpcro.obd.calibration``), keeping only the running sums of the open window, the finished
    window before it (which a short remainder at the end of a stretch joins) and the finished
    windows' totals: memory grows with the windows, never with the rows.

    A step goes to the window its stretch had driven ``floor(miles before / window_mi)`` of;
    at a gap or the log's end, the stretch's last window stays one if it has at least half a
    window's miles, else joins the window before it, else (the whole stretch is that short) is
    dropped and its miles counted.
    """

    #: The sums of a window: miles, seconds, fuel gal, battery kWh, stops, idle seconds.
    _SUMS = 6

    def __init__(self, window_mi: float, fuel: bool, battery: bool):
        self.window_mi = window_mi
        self.fuel, self.battery = fuel, battery
        self.prev: tuple[float, float, float, float] | None = None  # t, v, fuel, battery
        self.before = 0.0  # miles driven in the open stretch
        self.open: list[float] | None = None  # [index in stretch, *sums]
        self.pending: list[float] | None = None
        # Finished windows' sums as C doubles: 48 bytes a window, not 6 Python floats' 192.
        self.done = [array.array("d") for _ in range(self._SUMS)]
        self.dropped_mi = 0.0
        self.gaps = 0
        self.gap_s = 0.0

    def feed(self, t: np.ndarray, v: np.ndarray, fuel: np.ndarray | None,
             battery: np.ndarray | None) -> None:
        """Add a chunk of samples (the steps from the last sample of the chunk before on)."""
        zero = np.zeros_like(t)
        f = zero if fuel is None else fuel
        p = zero if battery is None else battery
        if self.prev is not None:
            t0, v0, f0, p0 = self.prev
            t, v, f, p = (np.concatenate([[a], b]) for a, b in ((t0, t), (v0, v), (f0, f),
                                                                   (p0, p)))
        self.prev = (float(t[-1]), float(v[-1]), float(f[-1]), float(p[-1]))
        if t.size < 2:
            return
        dt = np.diff(t)
        gap = dt > MAX_STEP_S
        self.gaps += int(gap.sum())
        self.gap_s += float(dt[gap].sum())
        stopped = v < STOP_KPH
        # Trapezoids: each time step gets the mean of its two samples.
        miles = np.where(gap, 0.0, (v[:-1] + v[1:]) * 0.5 * dt * _MI_PER_KPH_S)
        sums = np.stack([
            miles, dt,
            (f[:-1] + f[1:]) * 0.5 * dt / 3600.0 / LITRES_PER_GALLON,
            (p[:-1] + p[1:]) * 0.5 * dt / 3600.0,
            (~stopped[:-1] & stopped[1:]).astype(float),
            np.where(stopped[:-1] & stopped[1:], dt, 0.0)])
        # Stretch 0 continues the open one; each gap step starts the next.
        stretch = np.cumsum(gap)
        cum = np.cumsum(miles)
        # Miles before each step, from the chunk's start: the shifted sum, not cum - miles,
        # which rounding can make go back by a hair (and so back into the window before).
        before = np.concatenate([[0.0], cum[:-1]])
        starts = np.concatenate([[0.0], before[gap]])
        before = before - starts[stretch] + np.where(stretch == 0, self.before, 0.0)
        index = np.floor(before / self.window_mi)
        steps = np.flatnonzero(~gap)
        # Runs of steps in one window of one stretch: their sums go to the window in one go.
        s, i = stretch[steps], index[steps]
        first = np.flatnonzero(np.concatenate([[steps.size > 0],
                                               (s[1:] != s[:-1]) | (i[1:] != i[:-1])]))
        totals = (np.add.reduceat(sums[:, steps], first, axis=1) if steps.size
                  else np.zeros((self._SUMS, 0)))
        at = 0
        for k in range(first.size):
            if s[first[k]] != at:
                self._end_stretch()
                at = int(s[first[k]])
            self._add(float(i[first[k]]), totals[:, k])
        if stretch[-1] != at:
            self._end_stretch()
        last = int(stretch[-1])
        self.before = float(cum[-1] - starts[last]) + (self.before if last == 0 else 0.0)

    def _add(self, index: float, sums: np.ndarray) -> None:
        if self.open is not None and index <= self.open[0]:
            for j in range(self._SUMS):
                self.open[j + 1] += float(sums[j])
            return
        if self.pending is not None:
            self._emit(self.pending)
        self.pending = self.open
        self.open = [index, *(float(x) for x in sums)]

    def _emit(self, window: list[float]) -> None:
        for j in range(self._SUMS):
            self.done[j].append(window[j + 1])

    def _end_stretch(self) -> None:
        last, before = self.open, self.pending
        self.open = self.pending = None
        self.before = 0.0
        if last is None:
            return
        if last[1] >= self.window_mi / 2:
            if before is not None:
                self._emit(before)
            self._emit(last)
        elif before is not None:
            self._emit([before[0], *(a + b for a, b in zip(before[1:], last[1:]))])
        else:
            self.dropped_mi += last[1]

    def finish(self) -> Windows:
        """The windows, once the last chunk is in."""
        self._end_stretch()
        miles, seconds, fuel, kwh, stops, idle = (np.array(x, dtype=float) for x in self.done)
        return Windows(miles=miles, seconds=seconds, fuel_gal=fuel if self.fuel else None,
                       battery_kwh=kwh if self.battery else None, stops=stops, idle_s=idle,
                       dropped_mi=self.dropped_mi, window_mi=self.window_mi)


@dataclass(frozen=True)
class DriveLog:
    """A validated driving log: its facts and its driving cut into windows.

    Attributes
    ----------
    name
        What messages call the log.
    columns
        The header's column names (stripped, lower case).
    fuel_column, battery_column
        Where fuel and battery power come from (``battery_voltage_v*battery_current_a`` for
        the product), ``None`` where the log has none.
    rows, samples, dropouts
        Data rows (blank lines not counted), the usable ones, and those skipped for an empty
        cell.
    gaps, gap_s
        Time steps longer than ``MAX_STEP_S``, and the time in them.
    start_s, end_s
        The first and last usable sample's time.
    windows
        The driving cut into windows of ``WINDOW_MI`` (or the ``window_mi`` read with).

    The samples themselves are not kept (memory would grow with the log): see
    :meth:`read_samples`.
    """

    name: str
    columns: tuple[str, ...]
    fuel_column: str | None
    battery_column: str | None
    rows: int
    samples: int
    dropouts: int
    gaps: int
    gap_s: float
    start_s: float
    end_s: float
    windows: Windows
    _source: _Source = field(repr=False, compare=False, default=_Source(""))

    def __repr__(self) -> str:
        return (f"DriveLog({self.name!r}, {self.samples} samples over "
                f"{self.duration_s / 60.0:.1f} min, fuel={self.fuel_column!r}, "
                f"battery={self.battery_column!r}, dropouts={self.dropouts}, gaps={self.gaps})")

    @property
    def duration_s(self) -> float:
        """Time from the first usable sample to the last, gaps included."""
        return self.end_s - self.start_s

    def summary(self) -> dict[str, object]:
        """JSON-ready facts about the log."""
        return {"log": self.name, "rows": self.rows, "samples": self.samples,
                "dropouts": self.dropouts, "gaps": self.gaps, "gap_minutes": self.gap_s / 60.0,
                "duration_minutes": self.duration_s / 60.0,
                "fuel_column": self.fuel_column, "battery_column": self.battery_column}

    def read_samples(self) -> Samples:
        """The log's usable samples as arrays, read (and validated) again from its file or text.

        Returns
        -------
        Samples

        Raises
        ------
        VpcroError
            When the file can no longer be read or has become invalid since.
        """
        parts: list[tuple[np.ndarray, ...]] = []
        none = np.zeros(0)

        def keep(t: np.ndarray, v: np.ndarray, f: np.ndarray | None,
                 p: np.ndarray | None) -> None:
            parts.append((t, v, none if f is None else f, none if p is None else p))

        layout = _layout(self._source)
        _scan(self._source, layout, keep)
        t, v, f, p = (np.concatenate(x) for x in zip(*parts))
        return Samples(time_s=t, speed_kph=v, fuel_lph=f if layout.fuel_column else None,
                       battery_kw=p if layout.battery_column else None)


def maf_to_lph(maf_gps: np.ndarray) -> np.ndarray:
    """The fuel rate of a gasoline engine at the stoichiometric air-fuel ratio.

    Parameters
    ----------
    maf_gps
        Mass air flow, g/s.

    Returns
    -------
    numpy.ndarray
        Fuel rate, L/h (``maf / AFR_STOICH / GASOLINE_DENSITY_G_PER_L * 3600``).
    """
    return np.asarray(maf_gps, dtype=float) / AFR_STOICH / GASOLINE_DENSITY_G_PER_L * 3600.0


def read_log(path: str | Path | None = None, *, text: str | None = None,
             name: str | None = None, window_mi: float = WINDOW_MI) -> DriveLog:
    """Read and validate an OBD-II driving log, cutting its driving into windows as it goes.

    Parameters
    ----------
    path
        The CSV file (a regular file: it is read in two passes, see the module docstring); or
        leave it out and give ``text``.
    text
        The CSV as text (e.g. an upload).
    name
        What messages call the log (default: ``path``, or ``"log"`` for text).
    window_mi
        Length of the windows (``WINDOW_MI_RANGE``).

    Returns
    -------
    DriveLog

    Raises
    ------
    VpcroError
        For a log that cannot be read or is not valid (see the module docstring): one line
        naming the log, the data row with its line in the file, and the column.
    """
    if (path is None) == (text is None):
        raise VpcroError("read_log needs a path or text, not both")
    if text is None:
        source = _Source(name or str(path), path=Path(path))  # type: ignore[arg-type]
    else:
        source = _Source(name or "log", text=text.removeprefix("\ufeff"))
    return _read(source, WINDOW_MI_RANGE.check(window_mi, "window_mi"))


def _read(source: _Source, window_mi: float) -> DriveLog:
    layout = _layout(source)
    cutter = _Windower(window_mi, fuel=layout.fuel_column is not None,
                       battery=layout.battery_column is not None)
    counts = _scan(source, layout, cutter.feed)
    return DriveLog(name=source.name, columns=layout.header, fuel_column=layout.fuel_column,
                    battery_column=layout.battery_column, rows=counts.rows,
                    samples=counts.samples, dropouts=counts.dropouts, gaps=cutter.gaps,
                    gap_s=cutter.gap_s, start_s=counts.start_s, end_s=counts.end_s,
                    windows=cutter.finish(), _source=source)


def windows(log: DriveLog, *, window_mi: float = WINDOW_MI) -> Windows:
    """A log's driving in windows (step 1 of ``vpcro.obd.calibration``).

    Parameters
    ----------
    log
        The driving log.
    window_mi
        Window length in miles (``WINDOW_MI_RANGE``); the last window of each gap-free stretch
        takes its remainder.

    Returns
    -------
    Windows
        Per-window miles, seconds, energy, stops and idle time; no window spans a gap. The
        log's own windows where it was read with this length, else the log read again.
    """
    window_mi = WINDOW_MI_RANGE.check(window_mi, "window_mi")
    if window_mi == log.windows.window_mi:
        return log.windows
    return _read(log._source, window_mi).windows


def column_list(columns: list[str] | tuple[str, ...]) -> str:
    """Column names for a one-line message.

    Parameters
    ----------
    columns
        The names, as read from a header.

    Returns
    -------
    str
        The non-empty names joined by commas, a name with a line break or control character in
        it (a quoted CSV header can have one) shown escaped; ``"none"`` if there are none.
    """
    return ", ".join(c if c.isprintable() else repr(c) for c in columns if c) or "none"
