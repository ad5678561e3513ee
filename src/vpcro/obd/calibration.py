"""A vehicle's own conversion factors, measured from an OBD-II driving log.

The model (``docs/model.md``) gives a vehicle one conversion factor per traffic class, and each
class is a drive cycle: low = HWFET, average = UDDS, heavy = NYCC. Calibration measures those
factors on the road:

1. **Windows.** The log is cut into windows of ``WINDOW_MI`` (1 mile) of driving. Distance, not
   time, because a factor is miles per unit of energy: every mile then weighs the same, and a
   mile holds enough of any of the cycles to tell them apart (UDDS stops 2.3 times a mile, so
   a shorter window often holds no stop at all; NYCC's 15 stops a mile are a few minutes).
   Windows never span a gap in the log (``vpcro.obd.log.MAX_STEP_S``); the last window of each
   gap-free stretch takes its remainder, so windows are 0.5 to 1.5 miles, and a stretch shorter
   than half a window is left out. :func:`vpcro.obd.log.read_log` cuts the windows as it reads
   (:class:`vpcro.obd.log.Windows`), so a log of any length takes the memory of its windows.
2. **Classes.** Each window is placed on a *traffic index* from 0 (HWFET) through 1 (UDDS) to 2
   (NYCC) by three statistics, each interpolated linearly between the three cycles' values
   (``CYCLES``) and clipped to [0, 2]: average speed (on a log scale), stops per mile (on a
   log(1 + x) scale) and idle share. The index is their weighted mean, speed counting twice
   (it is what defines a class's travel time in the model; stops and idle tell congestion
   from a slow free-flowing road). Index < 0.5: low, < 1.5: average, else heavy; with speed
   alone those cuts fall at the geometric means of the cycles' speeds, 30.7 and 11.7 mph.
3. **Factors.** Per class, the factor is the class's miles over the energy its windows used:
   gallons for mi/gal, net kWh out of the battery for mi/kWh (regenerative braking gives
   energy back, so it counts against the energy used). A conventional car and a hybrid give
   mi/gal (a hybrid's battery is charge sustaining), a battery electric car mi/kWh. A plug-in
   hybrid's windows are sorted by the battery's share of the energy they used,
   ``kWh / (|kWh| + fuel gal * 33.7 kWh/gal)``: at least ``CD_MIN_SHARE`` (0.9) is charge
   depleting and gives mi/kWh; within ``CS_MAX_SHARE`` (0.1) of zero, with fuel burned, is
   charge sustaining and gives mi/gal; in between (blended operation) the window is left out
   and counted.
4. **Too little data, or a figure no vehicle has.** A class with less than ``MIN_CLASS_MI``
   (2 miles) of windows, or whose measured factor (rounded to ``SIGNIFICANT_DIGITS``) is outside
   the range vehicles are checked against (``vpcro._checks.MI_PER_GAL``, ``MI_PER_KWH``), keeps
   the base vehicle's factor, and the result says so and why. So the calibrated vehicle, the
   vehicle file written from it and the service's answer always load and route.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._checks import MI_PER_GAL as MI_PER_GAL_RANGE
from .._checks import MI_PER_KWH as MI_PER_KWH_RANGE
from .._checks import Range
from .._errors import VpcroError
from ..core.traffic import CLASSES, DRIVE_CYCLES, SPEED_MPH
from ..core.vehicles import (
    BATTERY_ELECTRIC,
    CONVENTIONAL,
    HYBRID,
    PLUG_IN_HYBRID,
    Vehicle,
    vehicle_fields,
    vehicle_from_dict,
)
from .log import (
    BATTERY_CURRENT,
    BATTERY_POWER,
    BATTERY_VOLTAGE,
    FUEL_RATE,
    MAF,
    WINDOW_MI,
    DriveLog,
    column_list,
    windows,
)

#: Least distance of a traffic class (per mode, for a plug-in hybrid) that is measured, miles.
MIN_CLASS_MI = 2.0
#: The values of ``min_class_mi`` that :func:`calibrate` takes.
MIN_CLASS_MI_RANGE = Range("min_class_mi", 0.0, 1e6, "mi")
#: A measured factor is rounded to this many significant digits (sensor noise is far larger),
#: so that the vehicle file shows it short; the rounded value is the one checked and used.
SIGNIFICANT_DIGITS = 6
#: Energy content of gasoline, kWh per US gallon (EPA's MPGe convention, 33.705).
GASOLINE_KWH_PER_GAL = 33.705
#: A plug-in hybrid's window is charge depleting when the battery's share of the energy it
#: used is at least this, and charge sustaining when the share is within this of zero.
CD_MIN_SHARE = 0.9
CS_MAX_SHARE = 0.1
#: Weights of average speed, stops per mile and idle share in the traffic index.
INDEX_WEIGHTS = (2.0, 1.0, 1.0)
#: Index cut points between low and average, and average and heavy.
INDEX_CUTS = (0.5, 1.5)

MI_PER_GAL = "mi_per_gal"
MI_PER_KWH = "mi_per_kwh"
_UNITS = {MI_PER_GAL: ("mi/gal", "gal"), MI_PER_KWH: ("mi/kWh", "kWh")}
#: The range each factor must be in: the one vehicle validation checks.
FACTOR_RANGES: dict[str, Range] = {MI_PER_GAL: MI_PER_GAL_RANGE, MI_PER_KWH: MI_PER_KWH_RANGE}


@dataclass(frozen=True)
class CycleStats:
    """Published statistics of a drive cycle: its name, duration (s), distance (mi), average
    speed (mph), stops (changes from moving to 0 mph) and idle time (s at 0 mph)."""

    name: str
    duration_s: float
    distance_mi: float
    average_mph: float
    stops: int
    idle_s: float

    @property
    def stops_per_mi(self) -> float:
        """Stops per mile."""
        return self.stops / self.distance_mi

    @property
    def idle_share(self) -> float:
        """The share of the cycle's time spent at 0 mph."""
        return self.idle_s / self.duration_s


#: The drive cycles that define the traffic classes, in class order (low, average, heavy).
#: Duration and distance: EPA, "Dynamometer Drive Schedules" (HWFET 765 s, 10.26 mi; UDDS
#: 1369 s, 7.45 mi; NYCC 598 s, 1.18 mi), from the speed-time traces of 40 CFR 86 App. I (UDDS),
#: 40 CFR 600 App. I (HWFET) and EPA's NYCC schedule. Average speed: Table 5 of Qiao and
#: Karabasoglu (the model's class speeds; EPA gives 48.3, 19.59 and 7.1 mph). Stops (changes
#: from moving to 0 mph) and idle (1-s samples at 0 mph) are counted on those traces: HWFET
#: stops once, at its end.
CYCLES: tuple[CycleStats, ...] = (
    CycleStats("HWFET", 765.0, 10.26, float(SPEED_MPH[0]), 1, 6.0),
    CycleStats("UDDS", 1369.0, 7.45, float(SPEED_MPH[1]), 17, 259.0),
    CycleStats("NYCC", 598.0, 1.18, float(SPEED_MPH[2]), 18, 210.0),
)
assert tuple(c.name for c in CYCLES) == DRIVE_CYCLES


def traffic_index(average_mph: np.ndarray, stops_per_mi: np.ndarray,
                  idle_share: np.ndarray) -> np.ndarray:
    """The traffic index of windows with these statistics (step 2 of the module docstring).

    Parameters
    ----------
    average_mph, stops_per_mi, idle_share
        Each window's average speed (idle included), stops per mile and share of time stopped.

    Returns
    -------
    numpy.ndarray
        0 at HWFET's statistics, 1 at UDDS's, 2 at NYCC's; in [0, 2].
    """
    # np.interp wants increasing x: list the cycles from NYCC (2) to HWFET (0) for speed.
    rev = CYCLES[::-1]
    speed = np.interp(np.log(np.maximum(average_mph, 1e-9)),
                      np.log([c.average_mph for c in rev]), [2.0, 1.0, 0.0])
    stops = np.interp(np.log1p(stops_per_mi), np.log1p([c.stops_per_mi for c in CYCLES]),
                      [0.0, 1.0, 2.0])
    idle = np.interp(idle_share, [c.idle_share for c in CYCLES], [0.0, 1.0, 2.0])
    w = INDEX_WEIGHTS
    return (w[0] * speed + w[1] * stops + w[2] * idle) / sum(w)


def classify(index: np.ndarray) -> np.ndarray:
    """The traffic classes of traffic indices.

    Parameters
    ----------
    index
        Traffic indices, from :func:`traffic_index`.

    Returns
    -------
    numpy.ndarray
        Class codes (``CLASSES`` order), cut at ``INDEX_CUTS``.
    """
    return np.searchsorted(np.asarray(INDEX_CUTS), np.asarray(index), side="right")


@dataclass(frozen=True)
class ClassFactor:
    """One conversion factor of the calibrated vehicle, with the data behind it.

    Attributes
    ----------
    factor, traffic
        Which factor (``mi_per_gal`` or ``mi_per_kwh``) for which traffic class.
    windows, miles, minutes, energy
        The windows of that class (and mode) and what they drove and used (gallons or kWh).
    measured
        ``miles / energy``, or ``None`` where the base's factor was kept.
    base
        The base vehicle's factor.
    reason
        Why the base's factor was kept; empty when measured.
    """

    factor: str  # mi_per_gal | mi_per_kwh
    traffic: str
    windows: int
    miles: float
    minutes: float
    energy: float  # gallons or kWh used by those windows
    measured: float | None
    base: float
    reason: str = ""

    @property
    def kept_from_base(self) -> bool:
        """Whether the base vehicle's factor is used (too little data to measure)."""
        return self.measured is None

    @property
    def value(self) -> float:
        """The factor the calibrated vehicle uses."""
        return self.base if self.measured is None else self.measured

    @property
    def unit(self) -> str:
        """The factor's unit: ``mi/gal`` or ``mi/kWh``."""
        return _UNITS[self.factor][0]

    @property
    def energy_unit(self) -> str:
        """The unit of ``energy``: ``gal`` or ``kWh``."""
        return _UNITS[self.factor][1]

    @property
    def cycle(self) -> str:
        """The drive cycle that stands for the traffic class."""
        return DRIVE_CYCLES[CLASSES.index(self.traffic)]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the factor, its unit and cycle, the value used, and its support."""
        return {"factor": self.factor, "traffic": self.traffic, "cycle": self.cycle,
                "unit": self.unit, "value": self.value, "measured": self.measured, "base": self.base,
                "kept_from_base": self.kept_from_base, "reason": self.reason or None,
                "windows": self.windows, "miles": self.miles, "minutes": self.minutes,
                f"energy_{self.energy_unit.lower()}": self.energy}

    def note(self, base_name: str) -> str:
        """One line for a person about the factor.

        Parameters
        ----------
        base_name
            What to call the base vehicle.

        Returns
        -------
        str
            What was measured from how much data, or why the base's factor was kept.
        """
        support = (f"{self.miles:.2f} mi in {self.windows} window{'s' * (self.windows != 1)}, "
                   f"{self.minutes:.1f} min, {self.energy:.4g} {self.energy_unit}")
        if self.kept_from_base:
            return f"kept from {base_name}: {self.reason}"
        return f"measured from {support}"


@dataclass(frozen=True)
class Calibration:
    """The result of :func:`calibrate`: the calibrated vehicle and how each factor was found.

    Attributes
    ----------
    vehicle, base
        The calibrated vehicle, and the vehicle it started from.
    log
        Facts about the log (:meth:`vpcro.obd.log.DriveLog.summary`).
    factors
        Every factor of the vehicle's kind, per traffic class, measured or kept.
    windows, window_mi, min_class_mi
        How many windows the log gave, their length, and the least miles a class needed.
    excluded
        Plug-in hybrid windows left out, by why (``blended``, ``no-energy``).
    dropped_mi
        Miles in gap-free stretches shorter than half a window.
    notes
        Warnings about measured factors far from the base's.
    """

    vehicle: Vehicle
    base: Vehicle
    log: dict[str, Any]
    factors: tuple[ClassFactor, ...]
    windows: int
    window_mi: float
    min_class_mi: float
    excluded: dict[str, int] = field(default_factory=dict)
    dropped_mi: float = 0.0
    notes: tuple[str, ...] = ()

    def __repr__(self) -> str:
        measured = sum(not f.kept_from_base for f in self.factors)
        return (f"Calibration({self.vehicle.name!r} from {self.base.name!r}, log "
                f"{self.log['log']!r}, {self.windows} windows, {measured} of "
                f"{len(self.factors)} factors measured)")

    @property
    def dropouts(self) -> int:
        """Rows of the log skipped for an empty cell."""
        return int(self.log["dropouts"])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the vehicle, each factor with its support, and facts about the log."""
        return {"vehicle": self.vehicle.to_dict(), "base": self.base.name,
                "log": dict(self.log), "window_mi": self.window_mi,
                "min_class_mi": self.min_class_mi, "windows": self.windows,
                "excluded_windows": dict(self.excluded), "dropped_mi": self.dropped_mi,
                "factors": [f.to_dict() for f in self.factors], "notes": list(self.notes)}

    def summary_line(self) -> str:
        """One line about the log and its windows."""
        log = self.log
        parts = [f"{log['log']}: {log['rows']} rows",
                 f"{log['dropouts']} dropout{'s' * (log['dropouts'] != 1)} skipped"]
        if log["gaps"]:
            parts.append(f"{log['gaps']} gap{'s' * (log['gaps'] != 1)} split "
                         f"({log['gap_minutes']:.1f} min not counted)")
        parts.append(f"{self.windows} windows of about {self.window_mi:g} mi")
        for what, k in self.excluded.items():
            parts.append(f"{k} {what} window{'s' * (k != 1)} left out")
        if self.dropped_mi > 0:
            parts.append(f"{self.dropped_mi:.2f} mi in short stretches left out")
        return ", ".join(parts)

    def to_toml(self) -> str:
        """A vehicle file (``[vehicles.NAME]``) that ``load_vehicles`` reads, with comments
        saying which factors were measured, from how much data, and which were kept and why."""
        v = self.vehicle
        lines = [f"# {v.name}: conversion factors calibrated by `vpcro obd calibrate` from the",
                 f"# OBD-II log {_comment(self.log['log'])}; base vehicle {_comment(self.base.name)} "
                 f"({self.base.kind}).",
                 f"# {_comment(self.summary_line())}.",
                 "# Windows are classed by how they drive (average speed, stops per mile, idle "
                 "share) against",
                 "# HWFET (low), UDDS (average) and NYCC (heavy); a class needs at least "
                 f"{self.min_class_mi:g} mi to be measured.",
                 "# Use it with: vpcro route --vehicle-file THIS_FILE "
                 f"--vehicle {_comment(v.name)} ..."]
        for f in self.factors:
            lines.append(f"#   {f.factor}.{f.traffic} ({f.cycle}) = {f.value:.4g}: "
                         f"{_comment(f.note(self.base.name))}")
        for note in self.notes:
            lines.append(f"# note: {_comment(note)}")
        lines.append("")
        key = v.name if re.fullmatch(r"[A-Za-z0-9_-]+", v.name) else json.dumps(v.name)
        lines.append(f"[vehicles.{key}]")
        for k, value in v.to_dict().items():
            if k == "name" or value in ("", None):
                continue
            lines.append(f"{k} = {_toml_value(value)}")
        return "\n".join(lines) + "\n"


def _comment(text: str) -> str:
    # A comment ends at a line break: keep file names with odd characters on one line.
    return re.sub(r"[\x00-\x1f\x7f]", "?", str(text))


def _toml_value(value: Any) -> str:
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in value.items()) + " }"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # a JSON string is a TOML basic string
    if isinstance(value, float):
        # repr is the shortest text that reads back as the same float, so the file loads as
        # exactly the vehicle calibrated (round(x, 4) made 0.0001 a 0.0, which does not load).
        return repr(value)
    return repr(value)


def _rounded(x: float) -> float:
    """``x`` to ``SIGNIFICANT_DIGITS`` significant digits (relative, so a small factor keeps
    its digits too)."""
    return float(f"{x:.{SIGNIFICANT_DIGITS}g}")


def _needs(log: DriveLog, base: Vehicle) -> None:
    missing = []
    if base.kind in (CONVENTIONAL, HYBRID, PLUG_IN_HYBRID) and log.fuel_column is None:
        missing.append(f"a fuel column ({FUEL_RATE} or {MAF})")
    if base.kind in (BATTERY_ELECTRIC, PLUG_IN_HYBRID) and log.battery_column is None:
        missing.append(f"a battery column ({BATTERY_POWER}, or {BATTERY_VOLTAGE} with "
                       f"{BATTERY_CURRENT})")
    if missing:
        why = (" to tell charge-depleting from charge-sustaining driving"
               if base.kind == PLUG_IN_HYBRID else "")
        found = column_list(log.columns)
        raise VpcroError(f"{log.name}: a {base.kind} vehicle ({base.name}) needs "
                         f"{' and '.join(missing)}{why}; the log has none (found: {found})")


def calibrate(log: DriveLog, base: Vehicle, *, name: str | None = None,
              window_mi: float = WINDOW_MI, min_class_mi: float = MIN_CLASS_MI) -> Calibration:
    """Measure a vehicle's conversion factors per traffic class from a driving log.

    Parameters
    ----------
    log
        A log from :func:`vpcro.obd.log.read_log`.
    base
        The vehicle whose kind, battery and specs the result takes, and whose factors it keeps
        for classes the log has too little of.
    name
        The calibrated vehicle's name (default: ``<base>-obd``).
    window_mi, min_class_mi
        Window length (``vpcro.obd.log.WINDOW_MI_RANGE``; a length other than the log was read
        with reads it again), and the least distance of a class that is measured, in miles.

    Returns
    -------
    Calibration

    Raises
    ------
    VpcroError
        For a bad name or window, a log without the columns the base's kind needs, and a log
        too short, or with too little of every class (or only implausible figures), to measure
        anything.
    """
    min_class_mi = MIN_CLASS_MI_RANGE.check(min_class_mi, "min_class_mi")
    name = (name if name is not None else f"{base.name}-obd").strip()
    if not name or re.search(r"[\x00-\x1f\x7f]", name):
        raise VpcroError(f"vehicle name must be a non-empty line of text, got {name!r}")
    _needs(log, base)
    w = windows(log, window_mi=window_mi)
    total_mi = float(w.miles.sum())
    if w.miles.size == 0:
        driven = total_mi + w.dropped_mi
        raise VpcroError(f"{log.name}: too short to calibrate: {driven:.2f} mi driven; a window "
                         f"is {window_mi:g} mi (at least {window_mi / 2:g} mi without a gap) and "
                         f"a traffic class needs {min_class_mi:g} mi")
    cls = classify(traffic_index(w.average_mph, w.stops_per_mi, w.idle_share))
    excluded: dict[str, int] = {}
    if base.kind in (CONVENTIONAL, HYBRID):
        groups = {MI_PER_GAL: np.ones(cls.size, dtype=bool)}
    elif base.kind == BATTERY_ELECTRIC:
        groups = {MI_PER_KWH: np.ones(cls.size, dtype=bool)}
    else:
        fuel_kwh = w.fuel_gal * GASOLINE_KWH_PER_GAL
        denom = np.abs(w.battery_kwh) + fuel_kwh
        with np.errstate(invalid="ignore", divide="ignore"):
            share = np.where(denom > 0, w.battery_kwh / denom, np.nan)
        cd = share >= CD_MIN_SHARE
        cs = (np.abs(share) <= CS_MAX_SHARE) & (w.fuel_gal > 0)
        blended = int((~cd & ~cs & np.isfinite(share)).sum())
        idle = int((~np.isfinite(share)).sum())
        if blended:
            excluded["blended"] = blended
        if idle:
            excluded["no-energy"] = idle
        groups = {MI_PER_GAL: cs, MI_PER_KWH: cd}

    factors = []
    implausible = []
    for factor, mask in groups.items():
        energy = w.fuel_gal if factor == MI_PER_GAL else w.battery_kwh
        base_arr = base.mi_per_gal if factor == MI_PER_GAL else base.mi_per_kwh
        mode = {MI_PER_GAL: " in charge-sustaining driving",
                MI_PER_KWH: " in charge-depleting driving"}[factor] if base.kind == PLUG_IN_HYBRID else ""
        for code, traffic in enumerate(CLASSES):
            sel = mask & (cls == code)
            miles, used = float(w.miles[sel].sum()), float(energy[sel].sum())
            reason = ""
            measured = _rounded(miles / used) if used > 0 else None
            if not sel.any():
                reason = f"no {traffic} traffic{mode} in the log"
            elif miles < min_class_mi:
                reason = (f"only {miles:.2f} mi of {traffic} traffic{mode} "
                          f"(at least {min_class_mi:g} mi needed)")
            elif measured is None:
                reason = (f"the {miles:.2f} mi of {traffic} traffic used no net "
                          f"{'fuel' if factor == MI_PER_GAL else 'battery energy'}")
            elif not FACTOR_RANGES[factor].contains(measured):
                # Kept out of the vehicle, which would not load (or route) with it.
                reason = (f"the measured {measured:.4g} {_UNITS[factor][0]} is not "
                          f"{FACTOR_RANGES[factor].describe()}, the range of a vehicle: check "
                          f"the log's units")
                implausible.append(f"{factor}.{traffic}: {reason}")
            factors.append(ClassFactor(
                factor=factor, traffic=traffic, windows=int(sel.sum()), miles=miles,
                minutes=float(w.seconds[sel].sum()) / 60.0, energy=used,
                measured=None if reason else measured, base=float(base_arr[code]),
                reason=reason))
    if all(f.kept_from_base for f in factors):
        by_class = ", ".join(f"{f.traffic} {f.miles:.2f} mi" for f in factors)
        what = "no plausible figure" if implausible else "too little data"
        raise VpcroError(f"{log.name}: {what} to calibrate {base.name}: {by_class} "
                         f"(a class needs at least {min_class_mi:g} mi)"
                         + "".join(f"; {x}" for x in implausible))
    notes = tuple(
        f"{f.factor}.{f.traffic} measured {f.measured:.3g} is {f.measured / f.base:.2f} times "
        f"{base.name}'s {f.base:g}: check the log's units, or that it is this kind of vehicle"
        for f in factors if f.measured is not None and not 0.5 <= f.measured / f.base <= 2.0)

    raw = vehicle_fields(base)
    for factor in groups:
        raw[factor] = {f.traffic: f.value for f in factors if f.factor == factor}
    measured = [f"{f.factor}.{f.traffic}" for f in factors if not f.kept_from_base]
    raw["description"] = f"{base.name} calibrated from OBD-II log {_comment(log.name)}"
    raw["source"] = (f"vpcro obd calibrate: measured {', '.join(measured)}; other factors "
                     f"from {base.name}")
    vehicle = vehicle_from_dict(name, raw, where=f"calibrated vehicle {name!r}")
    return Calibration(vehicle=vehicle, base=base, log=log.summary(), factors=tuple(factors),
                       windows=int(w.miles.size), window_mi=window_mi,
                       min_class_mi=min_class_mi, excluded=excluded, dropped_mi=w.dropped_mi,
                       notes=notes)
