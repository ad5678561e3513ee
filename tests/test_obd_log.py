"""Reading OBD-II driving logs: columns, units, dropouts, gaps, and one-line errors for bad logs
that name the log, the data row (with its line) and the column."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vpcro import VpcroError
from vpcro.obd.log import (
    AFR_STOICH,
    GASOLINE_DENSITY_G_PER_L,
    MAX_STEP_S,
    maf_to_lph,
    read_log,
)

GOOD = """time_s,speed_kph,fuel_rate_lph,rpm
0,0,0.8,800
1,10,2.0,1500
2,20,3.0,1800
3,30,3.5,2000
"""


def error(text: str, name: str = "drive.csv") -> str:
    with pytest.raises(VpcroError) as exc:
        read_log(text=text, name=name)
    message = str(exc.value)
    assert "\n" not in message
    assert message.startswith(f"{name}: ")
    return message


def test_reads_columns_as_arrays_and_ignores_other_columns():
    log = read_log(text=GOOD, name="drive.csv")
    assert log.name == "drive.csv"
    samples = log.read_samples()
    np.testing.assert_array_equal(samples.time_s, [0, 1, 2, 3])
    np.testing.assert_array_equal(samples.speed_kph, [0, 10, 20, 30])
    np.testing.assert_array_equal(samples.fuel_lph, [0.8, 2.0, 3.0, 3.5])
    assert log.fuel_column == "fuel_rate_lph" and samples.battery_kw is None
    assert log.battery_column is None
    assert log.rows == 4 and log.samples == 4 and log.dropouts == 0 and log.gaps == 0
    assert (log.start_s, log.end_s) == (0.0, 3.0)


def test_a_log_prints_as_one_short_line_not_its_arrays():
    text = "time_s,speed_kph,fuel_rate_lph\n" + "".join(f"{t},30,2.0\n" for t in range(5000))
    shown = repr(read_log(text=text, name="drive.csv"))
    assert shown == ("DriveLog('drive.csv', 5000 samples over 83.3 min, fuel='fuel_rate_lph', "
                     "battery=None, dropouts=0, gaps=0)")


def test_reads_a_file_with_a_byte_order_mark_and_spaced_mixed_case_header(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("\ufeff Time_s , SPEED_KPH ,fuel_rate_lph\n0,0,1\n1,5,1\n", encoding="utf-8")
    log = read_log(path)
    assert log.name == str(path)
    np.testing.assert_array_equal(log.read_samples().speed_kph, [0, 5])


def test_maf_is_converted_with_the_stoichiometric_ratio_and_gasoline_density():
    # 14.7 g of air burns 1 g of gasoline; 745 g of gasoline is a litre.
    grams_air_per_s = AFR_STOICH * GASOLINE_DENSITY_G_PER_L / 3600.0  # 1 L/h of fuel
    assert AFR_STOICH == 14.7 and GASOLINE_DENSITY_G_PER_L == 745.0
    assert maf_to_lph(np.array([grams_air_per_s]))[0] == pytest.approx(1.0)
    log = read_log(text=f"time_s,speed_kph,maf_gps\n0,0,{grams_air_per_s}\n1,5,"
                        f"{2 * grams_air_per_s}\n")
    assert log.fuel_column == "maf_gps"
    np.testing.assert_allclose(log.read_samples().fuel_lph, [1.0, 2.0])


def test_fuel_rate_is_preferred_to_maf_unless_it_is_all_empty():
    both = read_log(text="time_s,speed_kph,fuel_rate_lph,maf_gps\n0,0,1,99\n1,5,1,99\n")
    assert both.fuel_column == "fuel_rate_lph"
    empty_rate = read_log(text="time_s,speed_kph,fuel_rate_lph,maf_gps\n0,0,,5\n1,5,,5\n")
    assert empty_rate.fuel_column == "maf_gps" and empty_rate.dropouts == 0


def test_battery_power_from_voltage_times_current_positive_is_discharge():
    log = read_log(text="time_s,speed_kph,battery_voltage_v,battery_current_a\n"
                        "0,0,350,20\n1,10,340,-30\n")
    assert log.battery_column == "battery_voltage_v*battery_current_a"
    samples = log.read_samples()
    np.testing.assert_allclose(samples.battery_kw, [7.0, -10.2])  # regeneration is negative
    assert samples.fuel_lph is None and log.fuel_column is None


def test_battery_power_column_may_be_negative():
    log = read_log(text="time_s,speed_kph,battery_power_kw\n0,0,1.5\n1,10,-12\n")
    np.testing.assert_array_equal(log.read_samples().battery_kw, [1.5, -12])


def test_dropouts_are_skipped_and_counted():
    text = ("time_s,speed_kph,fuel_rate_lph,rpm\n0,0,1,800\n1,,1,800\n2,20,,800\n"
            "3,30,3,\n4,40\n5,50,4,900\n")
    log = read_log(text=text)
    # Rows 2 and 3 lack a used cell, row 5 is cut short; row 4 lacks only the ignored rpm.
    assert log.dropouts == 3 and log.rows == 6
    np.testing.assert_array_equal(log.read_samples().time_s, [0, 3, 5])
    assert log.samples == 3


def test_a_long_time_step_is_a_gap_that_splits_the_log():
    log = read_log(text=f"time_s,speed_kph,fuel_rate_lph\n0,10,1\n1,10,1\n{1 + MAX_STEP_S + 0.5},"
                        f"10,1\n{2 + MAX_STEP_S + 0.5},10,1\n")
    assert log.gaps == 1
    assert log.gap_s == pytest.approx(MAX_STEP_S + 0.5)
    assert log.summary()["gaps"] == 1
    # A step of exactly the limit is not a gap.
    ok = read_log(text=f"time_s,speed_kph,fuel_rate_lph\n0,10,1\n{MAX_STEP_S},10,1\n")
    assert ok.gaps == 0


@pytest.mark.parametrize("text, expected", [
    ("time_s,speed_kph,fuel_rate_lph\n0,0,1\n1,abc,1\n",
     "drive.csv: data row 2 (line 3), column speed_kph: 'abc' is not a number"),
    ("time_s,speed_kph,fuel_rate_lph\n0,0,1\n1,5,1\n2,5,nan\n",
     "drive.csv: data row 3 (line 4), column fuel_rate_lph: 'nan' is not a number"),
    ("time_s,speed_kph,fuel_rate_lph\n0,0,1\n1,5,1\n2,5,1\n1.5,5,1\n",
     "drive.csv: data row 4 (line 5), column time_s: time goes backwards (1.5 s after 2 s)"),
    ("time_s,speed_kph,fuel_rate_lph\n0,0,1\n1,-3,1\n",
     "drive.csv: data row 2 (line 3), column speed_kph: '-3' is not a number in [0, 500] km/h"),
    ("time_s,speed_kph,fuel_rate_lph\n0,0,1\n1,5,1\n2,5,-0.2\n",
     "drive.csv: data row 3 (line 4), column fuel_rate_lph: '-0.2' is not a number in "
     "[0, 3276.75] L/h"),
    ("time_s,speed_kph,maf_gps\n0,0,1\n1,5,-1\n",
     "drive.csv: data row 2 (line 3), column maf_gps: '-1' is not a number in [0, 2047.97] g/s"),
    ("time_s,speed_kph,battery_voltage_v,battery_current_a\n0,0,350,1\n1,5,-350,1\n",
     "drive.csv: data row 2 (line 3), column battery_voltage_v: '-350' is not a number in "
     "[0, 2000] V"),
    # Line numbers count the header and skipped blank lines; data rows count the data only.
    ("time_s,speed_kph,fuel_rate_lph\n0,0,1\n\n1,x,1\n",
     "drive.csv: data row 2 (line 4), column speed_kph: 'x' is not a number"),
    # A dropout row before the bad one still counts as a data row.
    ("time_s,speed_kph,fuel_rate_lph\n0,0,1\n1,,1\n2,5,1\n3,5,1e\n",
     "drive.csv: data row 4 (line 5), column fuel_rate_lph: '1e' is not a number"),
    ("time_s,speed_kph,fuel_rate_lph\n0,0,1\n1,5,1,7\n",
     "drive.csv: data row 2 (line 3): 4 cells, but the header has 3 columns"),
])
def test_bad_values_name_row_line_and_column(text, expected):
    assert error(text) == expected


@pytest.mark.parametrize("text, expected", [
    ("", "drive.csv: empty log: expected a header row with time_s, speed_kph and a fuel or "
         "battery column"),
    ("time_s,fuel_rate_lph\n0,1\n", "drive.csv: missing column speed_kph (found: time_s, "
                                    "fuel_rate_lph)"),
    ("t,speed_kph,fuel_rate_lph\n0,0,1\n", "drive.csv: missing column time_s (found: t, "
                                           "speed_kph, fuel_rate_lph)"),
    ("time_s,speed_kph,rpm,fuel\n0,0,800,1\n",
     "drive.csv: no fuel or battery column: need fuel_rate_lph or maf_gps, or battery_power_kw, "
     "or battery_voltage_v with battery_current_a (found: time_s, speed_kph, rpm, fuel)"),
    ("time_s,speed_kph,battery_voltage_v\n0,0,350\n",
     "drive.csv: no fuel or battery column: need fuel_rate_lph or maf_gps, or battery_power_kw, "
     "or battery_voltage_v with battery_current_a (found: time_s, speed_kph, battery_voltage_v)"),
    ("time_s,speed_kph,speed_kph,maf_gps\n0,0,0,1\n",
     "drive.csv: column speed_kph appears 2 times"),
    ("time_s,speed_kph,fuel_rate_lph\n0,0,1\n",
     "drive.csv: too short: 1 usable rows of 1 (0 with an empty cell); at least 2 are needed"),
    ("time_s,speed_kph,fuel_rate_lph\n0,0,1\n1,,1\n2,3,\n",
     "drive.csv: too short: 1 usable rows of 3 (2 with an empty cell); at least 2 are needed"),
])
def test_bad_logs_name_what_is_missing_and_what_was_found(text, expected):
    assert error(text) == expected


def test_unreadable_file_is_one_line(tmp_path):
    missing = tmp_path / "nope.csv"
    with pytest.raises(VpcroError, match=r"nope\.csv: cannot read log: No such file"):
        read_log(missing)
    binary = tmp_path / "bin.csv"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(VpcroError, match=r"^[^\n]*bin\.csv: not a text CSV \(not UTF-8\): "):
        read_log(binary)


def test_needs_exactly_one_of_path_and_text():
    with pytest.raises(VpcroError):
        read_log()
    with pytest.raises(VpcroError):
        read_log("a.csv", text=GOOD)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.lists(st.one_of(st.sampled_from(["time_s", "speed_kph", "fuel_rate_lph",
                                                    "maf_gps", "battery_power_kw", "", "nan",
                                                    "inf", "-1", "1e400", "\x00", '"']),
                                   st.floats(allow_nan=True).map(str), st.text(max_size=5)),
                         max_size=5), max_size=8))
def test_any_text_is_a_log_or_one_clear_error(rows):
    text = "\n".join(",".join(r) for r in rows)
    try:
        read_log(text=text, name="fuzz.csv")
    except VpcroError as exc:
        assert str(exc).startswith("fuzz.csv") and "\n" not in str(exc), str(exc)
