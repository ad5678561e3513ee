"""Synthetic (modelled, not measured) OBD-II driving logs with known conversion factors.

They test calibration, whose answer is then known, and let a user try the whole loop (calibrate,
route) without a car: ``scripts/build_example_drive.py`` makes ``examples/synthetic-drive.csv``
with them.

A traffic class is driven as micro-trips (idle, accelerate, cruise, decelerate to a stop) whose
mean length, duration and idle time give the class's drive cycle its published average speed,
stops per mile and idle share (``vpcro.obd.calibration.CYCLES``); lengths vary from trip to trip.
Fuel and battery power follow the speed trace in a plausible shape (idle burn, load rising with
speed, acceleration; regenerative braking when slowing) and are scaled so that each block of a
class uses exactly ``miles / factor``. Then the sensors: speed rounded to whole km/h as PID 0x0D
sends it, multiplicative noise on fuel and battery readings, PID resolutions, clock jitter, and
a few dropouts (empty cells).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.traffic import METRES_PER_MILE
from .calibration import CYCLES
from .log import AFR_STOICH, GASOLINE_DENSITY_G_PER_L, LITRES_PER_GALLON

ACCEL = {0: 0.5, 1: 1.0, 2: 1.2}  # m/s2, per class: gentle on the highway, brisk in the city


def micro_trips(code: int, miles: float, rng: np.random.Generator) -> np.ndarray:
    """A speed trace driven as the micro-trips of a traffic class.

    Parameters
    ----------
    code
        The traffic class code (``CLASSES`` order): 0 low, 1 average, 2 heavy.
    miles
        How far to drive; the trace ends with the first trip that reaches it.
    rng
        The random generator trip lengths are drawn from.

    Returns
    -------
    numpy.ndarray
        Speed in m/s at 1 Hz.
    """
    c = CYCLES[code]
    mean_m = METRES_PER_MILE / c.stops_per_mi
    parts = []
    driven = 0.0
    while driven < miles * METRES_PER_MILE:
        d = mean_m * rng.lognormal(-0.045, 0.3)  # mean 1: the cycle's mean trip length
        total_s = d / (c.average_mph * METRES_PER_MILE / 3600.0)
        idle_s = c.idle_share * total_s
        move_s = total_s - idle_s
        a = max(ACCEL[code], 1.1 * 4 * d / move_s ** 2)  # a short trip needs a brisk start
        cruise = (a * move_s - np.sqrt(a * a * move_s ** 2 - 4 * a * d)) / 2
        t = np.arange(int(round(idle_s + move_s)))
        tm = t - idle_s
        v = np.where(tm <= 0, 0.0, np.minimum.reduce([a * tm, np.full_like(tm, cruise),
                                                       a * (move_s - tm)]))
        parts.append(np.maximum(v, 0.0))
        driven += d
    return np.concatenate(parts)


@dataclass
class Block:
    """A stretch of driving in one traffic class at a known conversion factor.

    Attributes
    ----------
    code
        The traffic class code (``CLASSES`` order).
    miles
        Its length.
    mode
        ``"fuel"`` (conventional, or charge sustaining) or ``"electric"`` (charge depleting).
    factor
        mi/gal for ``"fuel"``, mi/kWh for ``"electric"``: what the block uses exactly.
    """

    code: int
    miles: float
    mode: str
    factor: float


def drive(blocks: list[Block], *, seed: int = 0, dt: float = 1.0) -> dict[str, np.ndarray]:
    """The true signals of a drive through ``blocks``, one after another.

    Parameters
    ----------
    blocks
        What to drive, in order.
    seed
        Seed of the trip lengths.
    dt
        Seconds per sample.

    Returns
    -------
    dict of str to numpy.ndarray
        ``time_s``, ``speed_ms``, ``fuel_lph`` and ``battery_kw`` (positive = discharge).
    """
    rng = np.random.default_rng(seed)
    speeds, fuel, power = [], [], []
    for b in blocks:
        v = micro_trips(b.code, b.miles, rng)
        acc = np.gradient(v)
        miles = np.sum((v[:-1] + v[1:]) / 2) / METRES_PER_MILE  # as the log integrates it
        # Road load and acceleration power (kW) of a 1500 kg car.
        load = (1500 * 9.81 * 0.01 * v + 0.5 * 1.2 * 0.65 * v ** 3 + 1500 * acc * v) / 1000.0
        if b.mode == "fuel":
            f = 0.8 + 0.3 * np.maximum(load, 0.0)  # idle burn, plus load
            f = f * (miles / b.factor * LITRES_PER_GALLON) / (np.sum((f[:-1] + f[1:]) / 2) / 3600)
            p = 0.15 * load * (np.abs(acc) > 0.05)  # charge-sustaining assist and regeneration
            p = p - np.mean(p)
        else:
            f = np.zeros_like(v)
            p = np.where(load > 0, load / 0.9, load * 0.6) + 0.5  # motor losses, regen, aux
            p = p * (miles / b.factor) / (np.sum((p[:-1] + p[1:]) / 2) / 3600)
        speeds.append(v)
        fuel.append(f)
        power.append(p)
    v = np.concatenate(speeds)
    n = v.size
    return {"time_s": np.arange(n) * dt, "speed_ms": v, "fuel_lph": np.concatenate(fuel),
            "battery_kw": np.concatenate(power)}


def sensors(true: dict[str, np.ndarray], *, columns: tuple[str, ...], seed: int = 1,
            noise: float = 0.015, dropouts: int = 5) -> tuple[str, int]:
    """The CSV an OBD reader would write from the true signals of a drive.

    Parameters
    ----------
    true
        Signals from :func:`drive`.
    columns
        The log's columns, in order: any of ``vpcro.obd.log.COLUMNS`` and ``rpm`` (a column
        calibration ignores).
    seed
        Seed of the noise, jitter and dropouts.
    noise
        Relative standard deviation of fuel and battery readings.
    dropouts
        How many cells to leave empty.

    Returns
    -------
    tuple of (str, int)
        The CSV text and the number of dropouts in it.
    """
    rng = np.random.default_rng(seed)
    n = true["time_s"].size
    jitter = rng.uniform(-0.05, 0.05, n)
    jitter[0] = 0.0
    noisy = lambda x: x * (1 + noise * rng.standard_normal(n))  # noqa: E731
    fuel = np.maximum(noisy(true["fuel_lph"]), 0.0)
    out = {
        "time_s": np.round(1000.0 + true["time_s"] + jitter, 3),
        "speed_kph": np.round(true["speed_ms"] * 3.6),  # PID 0x0D: whole km/h
        "fuel_rate_lph": np.round(fuel / 0.05) * 0.05,  # PID 0x5E resolution
        "maf_gps": np.round(fuel * AFR_STOICH * GASOLINE_DENSITY_G_PER_L / 3600 / 0.01) * 0.01,
        "battery_power_kw": np.round(noisy(true["battery_kw"]), 2),
    }
    volts = 360.0 - 0.08 * true["battery_kw"] + rng.normal(0, 0.5, n)
    out["battery_voltage_v"] = np.round(volts, 1)
    out["battery_current_a"] = np.round(noisy(true["battery_kw"]) * 1000.0 / volts, 1)
    out["rpm"] = np.round(800 + 30 * true["speed_ms"])  # a column calibration ignores
    cells = {c: [f"{x:.10g}" for x in out[c]] for c in columns}
    lost = rng.choice(np.arange(1, n - 1), size=dropouts, replace=False)
    measured = [c for c in columns if c not in ("time_s", "rpm")]
    for i in lost:
        cells[measured[int(rng.integers(len(measured)))]][i] = ""
    lines = [",".join(columns)]
    lines += [",".join(cells[c][i] for c in columns) for i in range(n)]
    return "\n".join(lines) + "\n", dropouts


def log_text(blocks: list[Block], columns: tuple[str, ...], *, seed: int = 0,
             dropouts: int = 5) -> tuple[str, int]:
    """A synthetic log: :func:`drive` through :func:`sensors`.

    Parameters
    ----------
    blocks, seed
        As for :func:`drive`; the sensors are seeded with ``seed + 100``.
    columns, dropouts
        As for :func:`sensors`.

    Returns
    -------
    tuple of (str, int)
        As :func:`sensors`: the CSV text and its number of dropouts.
    """
    return sensors(drive(blocks, seed=seed), columns=columns, seed=seed + 100, dropouts=dropouts)
