"""OBD-II driving logs: reading and validating the CSV that ``vpcro obd record`` writes.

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

Bad logs raise a one-line :class:`~vpcro.VpcroError` naming the log, the data row (1-based,
header not counted) with its line number in the file, and the column. A row with an empty cell
in a column the log uses is a *dropout* (an OBD reader writes one when a PID does not answer in
time): it is skipped and counted. A time step longer than ``MAX_STEP_S`` is a *gap* (the
logger paused, or the car was parked): the log is split there, and nothing is integrated over
the gap.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._errors import VpcroError

TIME = "time_s"
SPEED = "speed_kph"
FUEL_RATE = "fuel_rate_lph"
MAF = "maf_gps"
BATTERY_POWER = "battery_power_kw"
BATTERY_VOLTAGE = "battery_voltage_v"
BATTERY_CURRENT = "battery_current_a"
COLUMNS: tuple[str, ...] = (TIME, SPEED, FUEL_RATE, MAF, BATTERY_POWER, BATTERY_VOLTAGE,
                            BATTERY_CURRENT)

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
#: Longest time step, in seconds, that is integrated; a longer one is a gap and splits the log.
#: OBD readers poll every 0.1-2 s; 5 s allows for a few missed polls in a row.
MAX_STEP_S = 5.0


@dataclass(frozen=True)
class DriveLog:
    """A validated driving log: samples as numpy arrays, in time order.

    ``fuel_lph`` is the fuel rate in L/h (from ``fuel_column``), ``battery_kw`` the traction
    battery power in kW, positive = discharge (from ``battery_column``); either is ``None``
    where the log has no such column. ``dropouts`` counts the rows skipped for an empty cell.
    """

    name: str
    time_s: np.ndarray
    speed_kph: np.ndarray
    fuel_lph: np.ndarray | None
    battery_kw: np.ndarray | None
    fuel_column: str | None
    battery_column: str | None
    columns: tuple[str, ...]
    rows: int
    dropouts: int

    def __repr__(self) -> str:
        minutes = float(self.time_s[-1] - self.time_s[0]) / 60.0 if self.time_s.size else 0.0
        return (f"DriveLog({self.name!r}, {self.time_s.size} samples over {minutes:.1f} min, "
                f"fuel={self.fuel_column!r}, battery={self.battery_column!r}, "
                f"dropouts={self.dropouts}, gaps={self.gaps.size})")

    @property
    def gaps(self) -> np.ndarray:
        """Indices ``i`` of the time steps ``i -> i + 1`` longer than ``MAX_STEP_S``."""
        return np.flatnonzero(np.diff(self.time_s) > MAX_STEP_S)

    @property
    def gap_s(self) -> float:
        """Time spent in gaps, in seconds."""
        steps = np.diff(self.time_s)
        return float(steps[steps > MAX_STEP_S].sum())

    def summary(self) -> dict[str, object]:
        """JSON-ready facts about the log."""
        return {"log": self.name, "rows": self.rows, "samples": int(self.time_s.size),
                "dropouts": self.dropouts, "gaps": int(self.gaps.size),
                "gap_minutes": self.gap_s / 60.0,
                "duration_minutes": float(self.time_s[-1] - self.time_s[0]) / 60.0,
                "fuel_column": self.fuel_column, "battery_column": self.battery_column}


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
             name: str | None = None) -> DriveLog:
    """Read and validate an OBD-II driving log.

    Parameters
    ----------
    path
        The CSV file; or leave it out and give ``text``.
    text
        The CSV as text (e.g. an upload).
    name
        What messages call the log (default: ``path``, or ``"log"`` for text).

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
        name = name or str(path)
        try:
            # utf-8-sig: spreadsheets save "CSV UTF-8" with a byte-order mark before the header.
            text = Path(path).read_text(encoding="utf-8-sig")
        except OSError as exc:
            raise VpcroError(f"{name}: cannot read log: {exc.strerror or exc}") from None
        except UnicodeDecodeError as exc:
            raise VpcroError(f"{name}: not a text CSV: {exc}") from None
    else:
        name = name or "log"
        text = text.removeprefix("\ufeff")
    return _parse(text, name)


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


def _parse(text: str, name: str) -> DriveLog:
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        header = next(reader, None)
        if header is None:
            raise VpcroError(f"{name}: empty log: expected a header row with "
                             f"{TIME}, {SPEED} and a fuel or battery column")
        header = [h.strip().lower() for h in header]
        records: list[list[str]] = []
        lines: list[int] = []
        for record in reader:
            if not any(cell.strip() for cell in record):
                continue  # a blank line, e.g. at the end of a file
            records.append(record)
            lines.append(reader.line_num)
    except csv.Error as exc:
        raise VpcroError(f"{name}: line {reader.line_num}: not a readable CSV: {exc}") from None
    found = column_list(header)
    for col in (TIME, SPEED):
        if col not in header:
            raise VpcroError(f"{name}: missing column {col} (found: {found})")
    for col in COLUMNS:
        if header.count(col) > 1:
            raise VpcroError(f"{name}: column {col} appears {header.count(col)} times")
    width = len(header)
    for i, record in enumerate(records):
        if len(record) > width:
            raise VpcroError(f"{name}: data row {i + 1} (line {lines[i]}): {len(record)} cells, "
                             f"but the header has {width} columns")
    # A short row (a logger cut off mid-line) reads as empty cells, i.e. a dropout.
    at = {col: header.index(col) for col in COLUMNS if col in header}
    cells = {col: [r[j].strip() if j < len(r) else "" for r in records] for col, j in at.items()}
    present = {col for col, values in cells.items() if any(values)}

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
    used = [TIME, SPEED, *([fuel_column] if fuel_column else []), *battery_cols]

    empty = np.zeros(len(records), dtype=bool)
    for col in used:
        empty |= np.array([not v for v in cells[col]], dtype=bool)
    keep = ~empty
    kept_lines = np.asarray(lines, dtype=np.int64)[keep]
    kept_rows = np.flatnonzero(keep) + 1
    values = {col: _numbers(cells[col], keep, name, col, kept_rows, kept_lines) for col in used}
    if int(keep.sum()) < 2:
        raise VpcroError(f"{name}: too short: {int(keep.sum())} usable rows of {len(records)} "
                         f"({int(empty.sum())} with an empty cell); at least 2 are needed")

    def where(k: int, col: str) -> str:
        return f"{name}: data row {kept_rows[k]} (line {kept_lines[k]}), column {col}"

    t, v = values[TIME], values[SPEED]
    back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        k = back[0] + 1
        raise VpcroError(f"{where(k, TIME)}: time goes backwards ({t[k]:g} s after {t[k - 1]:g} s)")
    for col in (SPEED, fuel_column, BATTERY_VOLTAGE if BATTERY_VOLTAGE in battery_cols else None):
        if col is None:
            continue
        neg = np.flatnonzero(values[col] < 0)
        if neg.size:
            k = neg[0]
            raise VpcroError(f"{where(k, col)}: negative value {values[col][k]:g}")

    fuel = None
    if fuel_column == FUEL_RATE:
        fuel = values[FUEL_RATE]
    elif fuel_column == MAF:
        fuel = maf_to_lph(values[MAF])
    battery = None
    battery_column = None
    if battery_cols == (BATTERY_POWER,):
        battery, battery_column = values[BATTERY_POWER], BATTERY_POWER
    elif battery_cols:
        battery = values[BATTERY_VOLTAGE] * values[BATTERY_CURRENT] / 1000.0
        battery_column = f"{BATTERY_VOLTAGE}*{BATTERY_CURRENT}"
    arrays = [t, v, fuel, battery]
    for arr in arrays:
        if arr is not None:
            arr.setflags(write=False)
    return DriveLog(name=name, time_s=t, speed_kph=v, fuel_lph=fuel, battery_kw=battery,
                    fuel_column=fuel_column, battery_column=battery_column,
                    columns=tuple(header), rows=len(records), dropouts=int(empty.sum()))


def _numbers(raw: list[str], keep: np.ndarray, name: str, col: str, rows: np.ndarray,
             lines: np.ndarray) -> np.ndarray:
    """The kept cells of one column as floats; the first bad cell raises, named by row."""
    kept = [s for s, k in zip(raw, keep) if k]
    try:
        arr = np.array(kept, dtype=float)
    except ValueError:
        arr = None
    if arr is not None and np.isfinite(arr).all():
        return arr
    for k, s in enumerate(kept):
        try:
            ok = math.isfinite(float(s))
        except ValueError:
            ok = False
        if not ok:
            raise VpcroError(f"{name}: data row {rows[k]} (line {lines[k]}), column {col}: "
                             f"{s!r} is not a number")
    raise AssertionError("unreachable: a column failed to convert but every cell is a number")
