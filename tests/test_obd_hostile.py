"""Hostile logs: every number is checked against its physical range, the work is bounded by the
log's rows (never its values), memory by its windows (never its length), and what calibration
gives always loads back as a vehicle with finite factors in the ranges vehicles allow."""

from __future__ import annotations

import json
import math
import os
import tempfile
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import vpcro
from vpcro import VpcroError
from vpcro._checks import (
    BATTERY_KWH,
    BATTERY_POWER_KW,
    MI_PER_GAL,
    MI_PER_KWH,
    VEHICLE_SPEED_KPH,
)
from vpcro.core.traffic import METRES_PER_MILE
from vpcro.core.vehicles import vehicle_from_dict
from vpcro.obd import log as obd_log
from vpcro.obd.calibration import (
    FACTOR_RANGES,
    SIGNIFICANT_DIGITS,
    Calibration,
    _rounded,
    calibrate,
)
from vpcro.obd.log import (
    MAX_LINE_CHARS,
    MAX_STEP_S,
    RANGES,
    STOP_KPH,
    read_log,
    windows,
)
from vpcro.obd.modelled import Block, log_text

LIBRARY = vpcro.load_vehicles()
HEADERS = [
    "time_s,speed_kph,fuel_rate_lph",
    "time_s,speed_kph,maf_gps",
    "time_s,speed_kph,battery_power_kw",
    "time_s,speed_kph,battery_voltage_v,battery_current_a",
    "time_s,speed_kph,fuel_rate_lph,battery_power_kw",
]
#: Cells a hostile run tries: out of every range, at its edges, not numbers at all.
HOSTILE = ["1e9", "1e11", "1e12", "1e300", "1e308", "1.8e308", "-1e300", "5e-324", "1e-300",
           "-0", "-1", "inf", "-inf", "nan", "NaN", "", " ", "x", "1e", "0x10", "1_000",
           "255", "500", "500.0001", "3276.75", "2047.97", "5000", "-5000", "2000", "10000"]


def loads_back(cal: Calibration) -> vpcro.Vehicle:
    """The vehicle of ``cal.to_toml()``, read by the library's loader from a file."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "v.toml"
        path.write_text(cal.to_toml(), encoding="utf-8")
        return vpcro.load_vehicles(path)[cal.vehicle.name]


def assert_sound(cal: Calibration) -> None:
    """What calibration gives: finite factors in range, a file that loads back as exactly that
    vehicle, JSON without NaN or infinity."""
    v = cal.vehicle
    for factor, arr in (("mi_per_gal", v.mi_per_gal), ("mi_per_kwh", v.mi_per_kwh)):
        if arr is not None:
            assert all(FACTOR_RANGES[factor].contains(float(x)) for x in arr), (factor, arr)
    back = loads_back(cal)
    for factor in ("mi_per_gal", "mi_per_kwh"):
        a, b = getattr(v, factor), getattr(back, factor)
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_array_equal(a, b)
    json.dumps(cal.to_dict(), allow_nan=False)
    for f in cal.factors:
        assert all(math.isfinite(x) for x in (f.miles, f.minutes, f.energy, f.value))


def one_line_error(exc: VpcroError, name: str) -> None:
    message = str(exc)
    assert message.startswith(f"{name}: ") and "\n" not in message, message


# --- ranges --------------------------------------------------------------------------------


@pytest.mark.parametrize("row, column, message", [
    ("0,1e11,1", "speed_kph", "'1e11' is not a number in [0, 500] km/h"),
    ("0,1e300,1", "speed_kph", "'1e300' is not a number in [0, 500] km/h"),
    ("0,inf,1", "speed_kph", "'inf' is not a number in [0, 500] km/h"),
    ("0,-inf,1", "speed_kph", "'-inf' is not a number in [0, 500] km/h"),
    ("0,10,3276.76", "fuel_rate_lph", "'3276.76' is not a number in [0, 3276.75] L/h"),
    ("0,10,1e308", "fuel_rate_lph", "'1e308' is not a number in [0, 3276.75] L/h"),
    ("1e300,10,1", "time_s", "'1e300' is not a number in [-1e+10, 1e+10] s"),
    ("-1.8e308,10,1", "time_s", "'-1.8e308' is not a number in [-1e+10, 1e+10] s"),
])
def test_values_outside_their_range_are_errors_naming_row_and_column(row, column, message):
    text = f"time_s,speed_kph,fuel_rate_lph\n0,0,1\n{row}\n"
    with pytest.raises(VpcroError) as exc:
        read_log(text=text, name="h.csv")
    assert str(exc.value) == f"h.csv: data row 2 (line 3), column {column}: {message}"


def test_battery_power_from_voltage_and_current_is_checked_too():
    # Each in range, their product (20 MW) is not.
    text = "time_s,speed_kph,battery_voltage_v,battery_current_a\n0,0,350,1\n1,5,2000,10000\n"
    with pytest.raises(VpcroError) as exc:
        read_log(text=text, name="h.csv")
    assert str(exc.value) == ("h.csv: data row 2 (line 3), columns battery_voltage_v * "
                              "battery_current_a: 20000 kW is not a number in [-5000, 5000] kW")


def test_the_edges_of_the_ranges_are_values_a_log_may_hold():
    text = (f"time_s,speed_kph,fuel_rate_lph\n-1e10,0,0\n-1e10,{VEHICLE_SPEED_KPH.high:g},"
            f"3276.75\n-9999999999,500,0\n")
    log = read_log(text=text)
    assert log.samples == 3 and log.gaps == 0
    bat = read_log(text=f"time_s,speed_kph,battery_power_kw\n0,0,{BATTERY_POWER_KW.low:g}\n"
                        f"1,0,{BATTERY_POWER_KW.high:g}\n")
    assert bat.samples == 2


def test_the_first_bad_row_is_named_whatever_the_column():
    text = "time_s,speed_kph,fuel_rate_lph\n0,0,1\n1,5,1e9\n2,1e9,1\n"
    with pytest.raises(VpcroError, match=r"data row 2 \(line 3\), column fuel_rate_lph"):
        read_log(text=text)


# --- files that are not logs ---------------------------------------------------------------


def test_a_file_that_is_not_regular_is_refused(tmp_path):
    with pytest.raises(VpcroError, match=r"^/dev/zero: cannot read log: not a regular file$"):
        read_log("/dev/zero")
    with pytest.raises(VpcroError, match=r"cannot read log: a folder$"):
        read_log(tmp_path)
    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)  # no writer: opening it for reading would wait for one
    with pytest.raises(VpcroError, match=r"fifo\.csv: cannot read log: not a regular file$"):
        read_log(fifo)


def test_an_endless_line_is_refused_without_reading_it_whole(tmp_path):
    path = tmp_path / "zeros.csv"
    path.write_bytes(b"time_s,speed_kph,fuel_rate_lph\n" + b"0" * (4 * MAX_LINE_CHARS))
    with pytest.raises(VpcroError) as exc:
        read_log(path)
    assert str(exc.value) == (f"{path}: line 2: longer than {MAX_LINE_CHARS} characters; "
                              f"not a driving log")


def test_a_quote_left_open_is_refused():
    # One row chained over many lines by quoted cells: refused before it grows.
    text = "time_s,speed_kph,fuel_rate_lph\n" + '0,"\n",' * 5000 + "\n"
    with pytest.raises(VpcroError) as exc:
        read_log(text=text, name="q.csv")
    one_line_error(exc.value, "q.csv")


def test_invalid_utf8_after_the_first_block_is_one_line(tmp_path):
    path = tmp_path / "bad.csv"
    good = "".join(f"{t},10,1\n" for t in range(40_000))
    path.write_bytes(b"time_s,speed_kph,fuel_rate_lph\n" + good.encode() + b"1,\xff\xfe,1\n")
    with pytest.raises(VpcroError, match=r"bad\.csv: not a text CSV \(not UTF-8 after line "
                                         r"\d+\): invalid start byte$"):
        read_log(path)


@pytest.mark.parametrize("block_chars", [5, 64, 1 << 18])
@pytest.mark.parametrize("newline", ["\n", "\r\n", "\r"])
def test_lines_are_counted_alike_however_the_blocks_fall(monkeypatch, block_chars, newline):
    # Blank lines by the thousand (more than a row may run over) and line breaks of every
    # kind, split anywhere by the blocks: the bad cell is still named on its own line.
    monkeypatch.setattr(obd_log, "_BLOCK_CHARS", block_chars)
    rows = ["time_s,speed_kph,fuel_rate_lph", "0,0,1", *[""] * 3000, "1,5,1", "2,x,1"]
    with pytest.raises(VpcroError) as exc:
        read_log(text=newline.join(rows) + newline, name="nl.csv")
    assert str(exc.value) == "nl.csv: data row 3 (line 3004), column speed_kph: 'x' is not a number"
    log = read_log(text=newline.join(rows[:-1]), name="nl.csv")
    assert (log.rows, log.samples, log.end_s) == (2, 2, 1.0)


# --- streaming: the same windows, whatever the chunks --------------------------------------


def reference_windows(s: obd_log.Samples, window_mi: float) -> dict[str, np.ndarray]:
    """Windows computed in memory from all the samples at once (the earlier algorithm)."""
    t, v = s.time_s, s.speed_kph
    dt = np.diff(t)
    ok = dt <= MAX_STEP_S
    miles = (v[:-1] + v[1:]) / 2 * dt * (1000.0 / METRES_PER_MILE / 3600.0)
    stopped = v < STOP_KPH
    fuel = (s.fuel_lph[:-1] + s.fuel_lph[1:]) / 2 * dt / 3600.0 / obd_log.LITRES_PER_GALLON
    stretch = np.cumsum(~ok)[ok]
    steps = np.flatnonzero(ok)
    m = miles[steps]
    length = np.bincount(stretch, weights=m)
    before = np.cumsum(m) - m - np.concatenate([[0.0], np.cumsum(length)])[stretch]
    count = np.rint(length / window_mi).astype(np.int64)
    keep = count[stretch] >= 1
    local = np.minimum((before / window_mi).astype(np.int64), count[stretch] - 1)
    offsets = np.concatenate([[0], np.cumsum(count)])
    wid = (offsets[stretch] + local)[keep]

    def total(x: np.ndarray) -> np.ndarray:
        return np.bincount(wid, weights=x[steps[keep]], minlength=int(offsets[-1]))

    return {"miles": total(miles), "seconds": total(dt), "fuel_gal": total(fuel),
            "stops": total((~stopped[:-1] & stopped[1:]).astype(float)),
            "idle_s": total(np.where(stopped[:-1] & stopped[1:], dt, 0.0))}


@pytest.fixture(scope="module")
def paused_drive() -> str:
    """Three classes twice over, with dropouts and pauses (gaps) at random places."""
    text, _ = log_text([Block(c, 4.0, "fuel", 30.0) for c in (0, 1, 2, 1, 0, 2)],
                       ("time_s", "speed_kph", "fuel_rate_lph"), seed=2, dropouts=30)
    rng = np.random.default_rng(0)
    lines = text.splitlines()
    out, shift = [lines[0]], 0.0
    for line in lines[1:]:
        if rng.random() < 0.002:
            shift += rng.uniform(MAX_STEP_S + 1, 100)
        t, rest = line.split(",", 1)
        out.append(f"{float(t) + shift:.3f},{rest}")
    return "\n".join(out) + "\n"


@pytest.mark.parametrize("chunk_rows", [2, 7, 1000])
@pytest.mark.parametrize("window_mi", [0.3, 1.0, 2.5])
def test_streamed_windows_are_those_of_the_whole_log_in_memory(monkeypatch, paused_drive,
                                                                chunk_rows, window_mi):
    monkeypatch.setattr(obd_log, "CHUNK_ROWS", chunk_rows)
    log = read_log(text=paused_drive, window_mi=window_mi)
    assert log.gaps > 5 and log.dropouts == 30
    want = reference_windows(log.read_samples(), window_mi)
    got = log.windows
    assert got.miles.size == want["miles"].size
    for key, arr in want.items():
        np.testing.assert_allclose(getattr(got, key), arr, rtol=1e-9, atol=1e-12, err_msg=key)
    assert got.miles.min() >= window_mi / 2


def test_another_window_length_reads_the_log_again(paused_drive, tmp_path):
    path = tmp_path / "drive.csv"
    path.write_text(paused_drive, encoding="utf-8")
    log = read_log(path)
    assert windows(log) is log.windows
    half = windows(log, window_mi=0.5)
    assert half.window_mi == 0.5 and half.miles.size > 1.8 * log.windows.miles.size
    # The same driving, only cut finer (and fewer short stretches left out).
    whole = log.windows
    assert half.miles.sum() + half.dropped_mi == pytest.approx(
        whole.miles.sum() + whole.dropped_mi)
    assert half.dropped_mi < whole.dropped_mi
    with pytest.raises(VpcroError, match="window_mi must be a number in"):
        windows(log, window_mi=0.0)


def test_work_and_memory_do_not_grow_with_the_values(tmp_path):
    # Every value at the top of its range takes what a log of zeros takes: an allocation sized
    # by a value (a bincount up to the speed, say) shows as a peak far above the zeros' one.
    rows = 20_000
    fast = "".join(f"{5 * t},500,3276.75\n" for t in range(rows))
    slow = "".join(f"{5 * t},0,0\n" for t in range(rows))
    peak = {}
    for what, body in (("fast", fast), ("slow", slow)):
        path = tmp_path / f"{what}.csv"
        path.write_text("time_s,speed_kph,fuel_rate_lph\n" + body, encoding="utf-8")
        peak[what] = peak_bytes(path)
        assert read_log(path).samples == rows
    assert peak["fast"] < 1.5 * peak["slow"] + (1 << 20), peak
    assert read_log(tmp_path / "slow.csv").windows.miles.size == 0


def peak_bytes(path: Path) -> int:
    tracemalloc.start()
    try:
        read_log(path)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_memory_is_bounded_by_the_chunk_not_the_log(monkeypatch, tmp_path):
    # Small chunks and blocks, so that both logs are many of them.
    monkeypatch.setattr(obd_log, "CHUNK_ROWS", 1024)
    monkeypatch.setattr(obd_log, "_BLOCK_CHARS", 1 << 14)
    # A city crawl: a window about every 180 rows, so the windows weigh little beside a chunk.
    body = "".join(f"{t},{(t % 60) * 0.5:g},1.5\n" for t in range(80_000))
    small, large = tmp_path / "small.csv", tmp_path / "large.csv"
    header = "time_s,speed_kph,fuel_rate_lph\n"
    small.write_text(header + body[: body.index(f"\n{10_000},") + 1], encoding="utf-8")
    large.write_text(header + body, encoding="utf-8")
    a, b = peak_bytes(small), peak_bytes(large)
    assert b < 1.5 * a, (a, b)


# --- what calibration gives always loads and routes ----------------------------------------


@settings(max_examples=200, deadline=None)
@given(st.floats(min_value=MI_PER_GAL.low, max_value=MI_PER_GAL.high),
       st.floats(min_value=MI_PER_KWH.low, max_value=MI_PER_KWH.high))
def test_rounding_keeps_every_factor_in_range(mpg, mpk):
    for x, rng in ((mpg, MI_PER_GAL), (mpk, MI_PER_KWH)):
        r = _rounded(x)
        assert rng.contains(r) and r == pytest.approx(x, rel=10.0 ** (1 - SIGNIFICANT_DIGITS))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.floats(min_value=MI_PER_GAL.low, max_value=MI_PER_GAL.high),
                min_size=3, max_size=3),
       st.lists(st.floats(min_value=MI_PER_KWH.low, max_value=MI_PER_KWH.high),
                min_size=3, max_size=3),
       st.floats(min_value=BATTERY_KWH.low, max_value=BATTERY_KWH.high))
def test_every_factor_in_range_survives_the_vehicle_file(mpg, mpk, battery):
    # The library PHEV20's file, with any factors in range (0.1, not 0.0; 1000, not 1000.0001).
    base = LIBRARY["PHEV20"]
    raw = {**vpcro.core.vehicles.vehicle_fields(base), "battery_kwh": battery,
           "mi_per_gal": dict(zip(("low", "average", "heavy"), mpg)),
           "mi_per_kwh": dict(zip(("low", "average", "heavy"), mpk))}
    vehicle = vehicle_from_dict("X", raw)
    cal = Calibration(vehicle=vehicle, base=base, log={"log": "l", "rows": 2, "dropouts": 0,
                                                       "gaps": 0}, factors=(), windows=0,
                      window_mi=1.0, min_class_mi=2.0)
    back = loads_back(cal)
    np.testing.assert_array_equal(back.mi_per_gal, vehicle.mi_per_gal)
    np.testing.assert_array_equal(back.mi_per_kwh, vehicle.mi_per_kwh)
    assert back.battery_kwh == battery


def drive_with(fuel_lph: float, speed_kph: float = 60.0, seconds: int = 600) -> str:
    return "time_s,speed_kph,fuel_rate_lph\n" + "".join(
        f"{t},{speed_kph:g},{fuel_lph!r}\n" for t in range(seconds))


def test_a_factor_outside_the_vehicle_range_keeps_the_base_with_a_reason():
    # 10 min at 60 km/h (6.2 mi, all low traffic) on almost no fuel: 1.4e11 mi/gal measured.
    with pytest.raises(VpcroError) as exc:
        calibrate(read_log(text=drive_with(1e-9), name="odd.csv"), LIBRARY["CV"])
    assert str(exc.value) == (
        "odd.csv: no plausible figure to calibrate CV: low 6.20 mi, average 0.00 mi, heavy 0.00 "
        "mi (a class needs at least 2 mi); mi_per_gal.low: the measured 1.411e+11 mi/gal is not "
        "a number in [0.1, 1000] mi/gal, the range of a vehicle: check the log's units")
    # With a class measured properly beside it, the implausible one keeps the base's factor.
    # A steady 12 km/h crawl is average traffic: 28 mi/gal on 1 L/h (the window where the
    # traffic changes, which burned almost nothing, adds a little).
    text = drive_with(1e-9) + "".join(f"{600 + t},12,1\n" for t in range(1, 1200))
    cal = calibrate(read_log(text=text), LIBRARY["CV"])
    low, average, _ = cal.factors
    assert average.measured == pytest.approx(12 / 1.609344 * 3.785411784, rel=0.1)
    assert low.kept_from_base and low.value == LIBRARY["CV"].mi_per_gal[0]
    assert low.reason.startswith("the measured ") and "check the log's units" in low.reason
    assert_sound(cal)


def test_a_tiny_factor_is_kept_out_and_nothing_rounds_to_zero():
    # The most fuel PID 0x5E can report, at walking pace: 0.0036 mi/gal, below the range.
    with pytest.raises(VpcroError, match=r"measured 0\.003589 mi/gal is not a number in \[0\.1"):
        calibrate(read_log(text=drive_with(3276.75, speed_kph=5.0, seconds=4000)),
                  LIBRARY["CV"])
    # Just inside the range, it is measured, and written so that it loads back as it is.
    cal = calibrate(read_log(text=drive_with(100.0, speed_kph=5.0, seconds=4000)),
                    LIBRARY["CV"], min_class_mi=1.0)
    measured = [f for f in cal.factors if not f.kept_from_base]
    assert measured and all(f.value < 1.0 for f in measured)
    assert_sound(cal)


#: The library vehicles each header can calibrate.
BASES = {HEADERS[0]: ["CV", "HEV"], HEADERS[1]: ["CV", "HEV"], HEADERS[2]: ["BEV100"],
         HEADERS[3]: ["BEV100"], HEADERS[4]: ["PHEV20", "PHEV40", "PHEV60", "HEV"]}


def cells(column: str, hostile: bool) -> st.SearchStrategy[str]:
    """A column's cells: anywhere in its range, its edges and the smallest floats included; for a
    hostile log, also (one time in five) out of range or not numbers at all."""
    rng = RANGES[column]
    edges = [x for x in (rng.low, rng.high, 0.0, 5e-324, 1e-300, -1e-300) if rng.contains(x)]
    inside = st.one_of(st.floats(rng.low, rng.high), st.sampled_from(edges)).map(repr)
    if not hostile:
        return inside
    return st.one_of(inside, inside, inside, inside, st.sampled_from(HOSTILE),
                     st.floats(allow_nan=True, allow_infinity=True).map(repr))


def logs(hostile: bool) -> st.SearchStrategy[tuple[str, str]]:
    """(header, log text): a steady start of one row repeated, 1 s apart (so that logs drive far
    enough to be measured, on energy readings as odd as its values), then rows of any values,
    time steps within the step limit or (hostile) beyond it and back."""
    steps = st.floats(0.0, MAX_STEP_S)
    if hostile:
        steps = st.one_of(steps, st.sampled_from([0.0, MAX_STEP_S, 5.0001, 60.0, -1.0]))

    def text(header: str, steady: tuple[int, tuple[str, ...]], rows: list[tuple]) -> str:
        t, lines = 0.0, []
        for _ in range(steady[0]):
            t += 1.0
            lines.append(",".join([repr(t), *steady[1]]))
        for step, *rest in rows:
            t += step
            lines.append(",".join([repr(t), *rest]))
        return "\n".join([header, *lines]) + "\n"

    def for_header(header: str) -> st.SearchStrategy[tuple[str, str]]:
        columns = header.split(",")[1:]
        row = st.tuples(*(cells(c, False) for c in columns))
        steady = st.tuples(st.integers(0, 400), row)
        rows = st.lists(st.tuples(steps, *(cells(c, hostile) for c in columns)), max_size=60)
        return st.tuples(st.just(header), st.builds(text, st.just(header), steady, rows))

    return st.sampled_from(HEADERS).flatmap(for_header)


def calibrated_or_one_clear_error(header: str, text: str, base: str, window_mi: float,
                                  min_class_mi: float) -> Calibration | None:
    try:
        cal = calibrate(read_log(text=text, name="hostile.csv", window_mi=window_mi),
                        LIBRARY[base], min_class_mi=min_class_mi)
    except VpcroError as exc:
        one_line_error(exc, "hostile.csv")
        return None
    assert_sound(cal)
    return cal


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(logs(hostile=False), st.data(), st.sampled_from([0.01, 0.1, 1.0]),
       st.sampled_from([0.0, 0.05, 2.0]))
def test_any_values_in_range_give_a_vehicle_that_loads_back_or_one_clear_error(
        log, data, window_mi, min_class_mi):
    header, text = log
    base = data.draw(st.sampled_from(BASES[header]))
    calibrated_or_one_clear_error(header, text, base, window_mi, min_class_mi)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(logs(hostile=True), st.sampled_from(list(LIBRARY)), st.sampled_from([0.01, 0.1, 1.0]),
       st.sampled_from([0.0, 0.05, 2.0]))
def test_hostile_logs_give_one_clear_error_or_a_vehicle_that_loads_back(
        log, base, window_mi, min_class_mi):
    calibrated_or_one_clear_error(*log, base, window_mi, min_class_mi)
