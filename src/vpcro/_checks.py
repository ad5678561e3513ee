"""Checks on numbers read from files and arguments, shared by every loader."""

from __future__ import annotations

import math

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


class Range:
    """The documented physical range of one kind of number taken from outside (a file, a flag,
    a request, a log): every value is checked against it, so that every figure vpcro computes
    from such values is finite and positive. ``docs/limits.md`` lists them all."""

    def __init__(self, name: str, low: float, high: float, unit: str, *,
                 low_open: bool = False):
        self.name, self.low, self.high, self.unit, self.low_open = name, low, high, unit, low_open

    def __repr__(self) -> str:
        return f"Range({self.name!r}, {self.low:g}..{self.high:g} {self.unit})"

    def contains(self, x: object) -> bool:
        """True for a finite number inside the range."""
        if not is_finite_number(x):
            return False
        v = float(x)  # type: ignore[arg-type]
        return (v > self.low if self.low_open else v >= self.low) and v <= self.high

    def describe(self) -> str:
        """The range in words, for a message: ``"a number in [0.1, 1000] mi/gal"``."""
        bracket = "(" if self.low_open else "["
        unit = f" {self.unit}" if self.unit else ""
        return f"a number in {bracket}{self.low:g}, {self.high:g}]{unit}"

    def check(self, x: object, where: str) -> float:
        """``x`` as a float, or ``VpcroError`` naming ``where``, the value and the range."""
        if not self.contains(x):
            raise VpcroError(f"{where} must be {self.describe()}, got {x!r}")
        return float(x)  # type: ignore[arg-type]


# The ranges are wide: every real vehicle, price and road is far inside them; what they keep out
# is what would make a cost infinite, zero or NaN (a factor of 5e-324, a price of 1e308).
MI_PER_GAL = Range("mi_per_gal", 0.1, 1000.0, "mi/gal")
MI_PER_KWH = Range("mi_per_kwh", 0.01, 100.0, "mi/kWh")
BATTERY_KWH = Range("battery_kwh", 0.01, 2000.0, "kWh")
POWER_KW = Range("power", 0.1, 5000.0, "kW")
MASS_KG = Range("mass_kg", 10.0, 100_000.0, "kg")
ELECTRICITY_USD_PER_KWH = Range("electricity_usd_per_kwh", 1e-4, 100.0, "$/kWh")
GASOLINE_USD_PER_GAL = Range("gasoline_usd_per_gal", 1e-3, 1000.0, "$/gal")
SOC = Range("soc", 0.0, 1.0, "")
SEGMENT_LENGTH_M = Range("length_m", 0.01, 1_000_000.0, "m")
ROAD_SPEED_KPH = Range("speed_kph", 0.1, 400.0, "km/h")
