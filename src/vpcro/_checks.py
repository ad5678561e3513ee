"""Checks on numbers read from files and arguments, shared by every loader."""

from __future__ import annotations

import math
from decimal import Decimal, InvalidOperation

import numpy as np

from ._errors import VpcroError


def is_finite_number(x: object) -> bool:
    """True for a finite int or float; False for bools, NaN, infinities, and integers too large
    for a float."""
    if not isinstance(x, (int, float)) or isinstance(x, bool):
        return False
    try:
        return math.isfinite(x)
    except OverflowError:
        return False


def is_positive(x: object) -> bool:
    """True for a finite number greater than zero."""
    return is_finite_number(x) and x > 0  # type: ignore[operator]


def shown(x: object, limit: int = 60) -> str:
    """``repr(x)`` cut to about ``limit`` characters, for a one-line message about a value from
    outside (a 5,000-digit node id, a megabyte name): never a long line, and never the
    ValueError that ``repr`` raises for an integer of more than 4,300 digits."""
    if isinstance(x, int) and x.bit_length() > 10_000:  # about 3,000 digits
        return f"an integer of about {int(x.bit_length() * math.log10(2)):,} digits"
    if isinstance(x, str) and len(x) > limit:
        return f"{x[:limit]!r}... ({len(x):,} characters)"
    text = repr(x)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text):,} characters)"


def _number(x: float) -> str:
    """A range's end for a person: whole numbers in full (``1000000``), others in six digits."""
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e9 else f"{x:g}"


class Range:
    """The documented physical range of one kind of number taken from outside (a file, a flag,
    a request, a log): every value is checked against it, so that every figure vpcro computes
    from such values is finite and positive. ``docs/limits.md`` lists them all.

    Parameters
    ----------
    name
        The field the numbers are given in, as messages name it.
    low, high
        The ends of the range.
    unit
        The unit, for messages (empty for a pure number).
    low_open, high_open
        Whether the end itself is left out.
    noun
        What a message calls a value: ``"a number"``, ``"a fraction"``.
    """

    def __init__(self, name: str, low: float, high: float, unit: str, *,
                 low_open: bool = False, high_open: bool = False, noun: str = "a number"):
        self.name, self.low, self.high, self.unit = name, low, high, unit
        self.low_open, self.high_open, self.noun = low_open, high_open, noun

    def __repr__(self) -> str:
        return f"Range({self.name!r}, {self.low:g}..{self.high:g} {self.unit})"

    def contains(self, x: object) -> bool:
        """True for a finite number inside the range."""
        if not is_finite_number(x):
            return False
        v = float(x)  # type: ignore[arg-type]
        return ((v > self.low if self.low_open else v >= self.low)
                and (v < self.high if self.high_open else v <= self.high))

    def describe(self) -> str:
        """The range in words, for a message: ``"a number in [0.1, 1000] mi/gal"``."""
        unit = f" {self.unit}" if self.unit else ""
        return f"{self.noun} in {self.interval()}{unit}"

    def interval(self) -> str:
        """The range as an interval, its ends bracketed as included or not: ``"[0, 1)"``."""
        return (f"{'(' if self.low_open else '['}{_number(self.low)}, {_number(self.high)}"
                f"{')' if self.high_open else ']'}")

    def check(self, x: object, where: str) -> float:
        """``x`` as a float, or ``VpcroError`` naming ``where``, the value and the range."""
        if not self.contains(x):
            raise VpcroError(f"{where} must be {self.describe()}, got {shown(x)}")
        return float(x)  # type: ignore[arg-type]

    def first_outside(self, values) -> int | None:
        """The index of the first of an array's values outside the range (NaN is outside), or
        None when all are inside: the check of a whole array at once."""
        arr = np.asarray(values, dtype=np.float64)
        inside = ((arr > self.low) if self.low_open else (arr >= self.low)) & (
            (arr < self.high) if self.high_open else (arr <= self.high))
        bad = np.flatnonzero(~inside)
        return int(bad[0]) if len(bad) else None

    def divided(self, by: float, name: str, unit: str) -> "Range":
        """The same range in a unit ``by`` times larger (metres to miles: ``by`` is the metres
        in a mile): its ends are ``low / by`` and ``high / by``, so a value converted as
        ``x / by`` is inside it exactly when ``x`` is inside this one (division rounds
        monotonically)."""
        return Range(name, self.low / by, self.high / by, unit, low_open=self.low_open,
                     high_open=self.high_open, noun=self.noun)


# The ranges are wide: every real vehicle, price and road is far inside them; what they keep out
# is what would make a cost infinite, zero or NaN (a factor of 5e-324, a price of 1e308), and
# what can only be a mistake of units or a typing slip. docs/limits.md says why each is where it
# is; keep the two together.
#: Charge-sustaining conversion factor: 0.1 mi/gal is a loaded heavy truck at a crawl, 1000
#: ten times any car's best.
MI_PER_GAL = Range("mi_per_gal", 0.1, 1000.0, "mi/gal")
#: Charge-depleting conversion factor: 0.01 mi/kWh is below any electric truck, 100 ten times
#: the most frugal car.
MI_PER_KWH = Range("mi_per_kwh", 0.01, 100.0, "mi/kWh")
#: Battery capacity: from a mild hybrid's pack (about 1 kWh) down a hundredfold, up to a large
#: electric truck's (about 1,000 kWh) doubled.
BATTERY_KWH = Range("battery_kwh", 0.01, 2000.0, "kWh")
#: Engine and motor power (descriptive): a moped to a large locomotive.
POWER_KW = Range("power", 0.1, 5000.0, "kW")
#: Vehicle mass (descriptive): a scooter to a road train.
MASS_KG = Range("mass_kg", 10.0, 100_000.0, "kg")
#: Electricity price: a hundredth of a cent to a thousand times a typical tariff.
ELECTRICITY_USD_PER_KWH = Range("electricity_usd_per_kwh", 1e-4, 100.0, "$/kWh")
#: Gasoline price: a tenth of a cent to hundreds of times any pump price.
GASOLINE_USD_PER_GAL = Range("gasoline_usd_per_gal", 1e-3, 1000.0, "$/gal")
#: Toll rate per mile of tolled road: 0 (no tolls, the paper's study) to 5 $/mi, about thirty
#: times Portugal's motorway tolls (about $0.17/mi) and above any urban toll road's per-mile rate.
TOLL_RATE_USD_PER_MI = Range("toll_rate_usd_per_mi", 0.0, 5.0, "$/mi")
#: A segment's own toll, in a network file: 0 to 1000 $, far above any single toll plaza's.
TOLL_USD = Range("toll_usd", 0.0, 1000.0, "$")
#: State of charge at the start of a trip.
SOC = Range("soc", 0.0, 1.0, "", noun="a fraction")
#: A value of time, money + this x hours (route, batch, service and study alike): 0 to 200 $/h,
#: beyond any driver's value of time in the studies the model cites (a few to tens of $/h).
VALUE_OF_TIME = Range("value_of_time", 0.0, 200.0, "$/h")
#: A time allowance over the fastest route: up to ten hours slower (beyond is a slip of units).
EXTRA_MINUTES = Range("max_extra_minutes", 0.0, 600.0, "min")
#: A time allowance over the fastest route in percent of its time: up to eleven times as long.
EXTRA_PERCENT = Range("max_extra_percent", 0.0, 1000.0, "%")
#: How a person may write a state of charge, in every message that asks for one.
SOC_SPELLINGS = "a fraction from 0 to 1 (0.9) or a percentage (90%)"


def soc_percent(soc: float) -> str:
    """A state of charge as a person reads it: ``0.9`` -> ``"90%"``, ``0.301`` -> ``"30.1%"``.

    Every printed line shows a state of charge so (files and the API keep the fraction).
    """
    return f"{soc:.0%}" if round(soc, 2) == soc else f"{100 * soc:.6g}%"


def parse_soc(text: object, where: str) -> float:
    """A state of charge as a person writes it, ``0.9`` or ``90%``, as the fraction it is.

    Parameters
    ----------
    text
        The text given (a number is taken as a fraction).
    where
        What to call it in the message (``--soc``, a column).

    Returns
    -------
    float
        In [0, 1].

    Raises
    ------
    VpcroError
        One line giving both spellings; for a number over 1 without ``%`` (``90``), also the
        percentage it may have meant.
    """
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        number, raw, percent = float(text), f"{text:g}", False
    else:
        raw = str(text).strip()
        percent = raw.endswith("%")
        digits = raw[:-1].strip() if percent else raw
        try:
            # Decimal, so that 30.1% is the very fraction 0.301 is.
            exact = Decimal(digits) / (100 if percent else 1)
            number = float(exact)
        except (InvalidOperation, ValueError, OverflowError):
            raise VpcroError(f"{where} {shown(raw)}: not a state of charge: give "
                             f"{SOC_SPELLINGS}") from None
    if not (math.isfinite(number) and 0.0 <= number <= 1.0):
        hint = (f"; for {raw} percent, write {raw}%"
                if not percent and math.isfinite(number) and 1 < number <= 100 else "")
        raise VpcroError(f"{where} {shown(raw) if len(raw) > 60 else raw}: a state of charge is "
                         f"{SOC_SPELLINGS}{hint}")
    return number


#: The state of charge below which the battery is not drawn on: below 1, or no charge would
#: ever be usable and the vehicle would not be the powertrain its kind says.
TARGET_SOC = Range("target_soc", 0.0, 1.0, "", high_open=True, noun="a fraction")
#: Segment length: 1 mm (the floor ``vpcro network import-osm`` writes for nodes at one place)
#: to 1,000 km (no road goes that far without a junction).
SEGMENT_LENGTH_M = Range("length_m", 0.001, 1_000_000.0, "m")
#: Free-flow road speeds (and OSM ``maxspeed``): a tenth of walking pace to beyond any car.
ROAD_SPEED_KPH = Range("speed_kph", 0.1, 400.0, "km/h")
#: Observed mean road speeds: from a standing queue (0: nobody moved all period) to beyond any
#: car. A jam is real data, not a slip.
OBSERVED_SPEED_KPH = Range("speed_kph", 0.0, 400.0, "km/h")
#: WGS84 longitude and latitude of nodes, positions and bounding boxes.
LONGITUDE_DEG = Range("lon", -180.0, 180.0, "degrees")
LATITUDE_DEG = Range("lat", -90.0, 90.0, "degrees")
#: How far a position may be snapped to its nearest node: up to half the equator, which is as
#: far as two places on the earth can be apart (so the largest value means "snap anywhere").
SNAP_DISTANCE_M = Range("max_snap_m", 0.0, 20_037_509.0, "m", low_open=True)

# OBD-II driving logs (vpcro.obd.log, docs/obd.md). A log value outside its range is an error
# naming the row: no car reports it, so the log's units or its reader are wrong, and skipping
# such rows would bias a factor silently. Where an OBD-II PID defines the reading (SAE J1979),
# the range is what the PID can send at all; the others are far beyond any road vehicle.
#: Time of a sample, from any origin: 1e10 s is 317 years (Unix time is 1.7e9 s), and a float
#: there still resolves microseconds, so time steps stay exact.
LOG_TIME_S = Range("time_s", -1e10, 1e10, "s")
#: A time step that is integrated: a longer one is a gap (the log is split there), a negative
#: one is time going backwards (an error). OBD readers poll every 0.1-2 s; 5 s allows a few
#: missed polls in a row.
LOG_TIME_STEP_S = Range("time step", 0.0, 5.0, "s")
#: Vehicle speed: PID 0x0D sends 0-255 km/h; other tools may log faster cars (none reaches 500).
VEHICLE_SPEED_KPH = Range("speed_kph", 0.0, 500.0, "km/h")
#: Engine fuel rate: PID 0x5E's range.
FUEL_RATE_LPH = Range("fuel_rate_lph", 0.0, 3276.75, "L/h")
#: Mass air flow: PID 0x66's range (PID 0x10 sends up to 655.35 g/s).
MAF_GPS = Range("maf_gps", 0.0, 2047.97, "g/s")
#: Traction battery power, positive = discharge: as POWER_KW, either way.
BATTERY_POWER_KW = Range("battery_power_kw", -5000.0, 5000.0, "kW")
#: Traction battery voltage (800 V cars, 1500 V trucks) and current (positive = discharge).
BATTERY_VOLTAGE_V = Range("battery_voltage_v", 0.0, 2000.0, "V")
BATTERY_CURRENT_A = Range("battery_current_a", -10000.0, 10000.0, "A")
