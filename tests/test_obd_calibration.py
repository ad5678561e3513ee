"""Calibration: logs synthesised from known conversion factors give those factors back.

Each log drives the three traffic classes as micro-trips with the statistics of HWFET, UDDS and
NYCC, burns fuel (or battery energy) at a known mi/gal (mi/kWh) per class, and goes through
realistic sensors: speed in whole km/h, 1.5% noise, PID resolutions, clock jitter, dropouts.
The classes follow one another in one drive, so the windows at the changes of traffic mix two
classes, as on a real drive.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

import vpcro
from vpcro import VpcroError
from vpcro.core.traffic import CLASSES, METRES_PER_MILE
from vpcro.obd.calibration import (
    CYCLES,
    INDEX_CUTS,
    MIN_CLASS_MI,
    calibrate,
    classify,
    traffic_index,
    windows,
)
from vpcro.obd.log import MAX_STEP_S, read_log

sys.path.insert(0, str(Path(__file__).parent))
from test_cli import GRID, assert_one_line_error, run, run_many  # noqa: E402

from vpcro.obd.modelled import Block, log_text, micro_trips  # noqa: E402

TOLERANCE = 0.03
MILES = 25.0  # per class: enough that the windows where traffic changes weigh little
FUEL = ("time_s", "speed_kph", "fuel_rate_lph", "rpm")


def gasoline(v: vpcro.Vehicle, miles: float = MILES) -> list[Block]:
    return [Block(code, miles, "fuel", float(v.mi_per_gal[code])) for code in range(3)]


def electric(v: vpcro.Vehicle, miles: float = MILES) -> list[Block]:
    return [Block(code, miles, "electric", float(v.mi_per_kwh[code])) for code in range(3)]


def scaled(v: vpcro.Vehicle, factor: str, by: tuple[float, float, float]) -> np.ndarray:
    """A car that differs from the library's: the library factors times ``by``."""
    return getattr(v, factor) * np.asarray(by)


def assert_recovers(cal, factor: str, truth: np.ndarray) -> None:
    got = {f.traffic: f for f in cal.factors if f.factor == factor}
    for code, traffic in enumerate(CLASSES):
        f = got[traffic]
        assert not f.kept_from_base, f"{factor}.{traffic}: {f.reason}"
        assert f.measured == pytest.approx(truth[code], rel=TOLERANCE), (factor, traffic)
        assert f.miles >= MIN_CLASS_MI and f.windows >= 2 and f.minutes > 0


def test_generated_traffic_has_the_drive_cycles_statistics():
    rng = np.random.default_rng(7)
    for code, cycle in enumerate(CYCLES):
        v = micro_trips(code, 40.0, rng)  # m/s at 1 Hz
        miles = v.sum() / METRES_PER_MILE
        hours = v.size / 3600.0
        moving = v > 0.1
        stops = np.sum(moving[:-1] & ~moving[1:])
        assert miles / hours == pytest.approx(cycle.average_mph, rel=0.02)
        assert stops / miles == pytest.approx(cycle.stops_per_mi, rel=0.25, abs=0.05)
        assert np.mean(~moving) == pytest.approx(cycle.idle_share, rel=0.1, abs=0.005)


def test_drive_cycles_class_as_their_own_class_and_cuts_fall_halfway():
    stats = np.array([[c.average_mph, c.stops_per_mi, c.idle_share] for c in CYCLES])
    index = traffic_index(stats[:, 0], stats[:, 1], stats[:, 2])
    np.testing.assert_allclose(index, [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(classify(index), [0, 1, 2])
    # Halfway between two cycles on every scale (geometric mean speed, log(1 + stops/mi),
    # idle share) is exactly on the cut between their classes.
    for k, cut in enumerate(INDEX_CUTS):
        a, b = stats[k], stats[k + 1]
        mid = (np.array([np.sqrt(a[0] * b[0])]), np.array([np.expm1((np.log1p(a[1])
                                                                     + np.log1p(b[1])) / 2)]),
               np.array([(a[2] + b[2]) / 2]))
        assert traffic_index(*mid)[0] == pytest.approx(cut)
    assert list(classify(np.array([0.49, 0.5, 1.49, 1.5]))) == [0, 1, 1, 2]
    # Beyond the cycles the scales are clipped: a motorway at 70 mph is as low as HWFET.
    assert traffic_index(np.array([70.0]), np.array([0.0]), np.array([0.0]))[0] == 0.0


def test_stop_and_go_crawl_is_not_classed_as_highway_for_its_lack_of_stops():
    # 7 mph without stopping: speed says heavy, stops and idle say low; speed counts double.
    assert classify(traffic_index(np.array([7.0]), np.array([0.0]), np.array([0.0])))[0] == 1


def test_conventional_car_recovers_its_factors(library):
    cv = library["CV"]
    truth = scaled(cv, "mi_per_gal", (0.93, 1.08, 0.9))
    blocks = [Block(c, MILES, "fuel", float(truth[c])) for c in range(3)]
    text, dropouts = log_text(blocks, FUEL, seed=1)
    cal = calibrate(read_log(text=text, name="cv.csv"), cv, name="MYCV")
    assert_recovers(cal, "mi_per_gal", truth)
    assert cal.vehicle.name == "MYCV" and cal.vehicle.kind == "conventional"
    np.testing.assert_allclose(cal.vehicle.mi_per_gal, [f.measured for f in cal.factors])
    assert cal.vehicle.mi_per_kwh is None and cal.dropouts == dropouts > 0
    doc = cal.to_dict()
    json.dumps(doc, allow_nan=False)
    assert doc["log"]["dropouts"] == dropouts
    assert [f["kept_from_base"] for f in doc["factors"]] == [False] * 3
    assert {f["traffic"] for f in doc["factors"]} == set(CLASSES)
    assert repr(cal) == (f"Calibration('MYCV' from 'CV', log 'cv.csv', {cal.windows} windows, "
                         f"3 of 3 factors measured)")


def test_maf_instead_of_fuel_rate_gives_the_same_factors(library):
    hev = library["HEV"]
    truth = scaled(hev, "mi_per_gal", (1.05, 0.95, 1.1))
    blocks = [Block(c, MILES, "fuel", float(truth[c])) for c in range(3)]
    # A hybrid's battery column is there but ignored: it is charge sustaining.
    text, _ = log_text(blocks, ("time_s", "speed_kph", "maf_gps", "battery_power_kw"), seed=2)
    log = read_log(text=text, name="hev.csv")
    assert log.fuel_column == "maf_gps"
    cal = calibrate(log, hev)
    assert_recovers(cal, "mi_per_gal", truth)
    assert cal.vehicle.name == "HEV-obd" and cal.vehicle.kind == "hybrid"
    assert cal.vehicle.mi_per_kwh is None


def test_battery_electric_from_voltage_and_current_counts_regeneration(library):
    bev = library["BEV100"]
    truth = scaled(bev, "mi_per_kwh", (0.9, 1.1, 0.95))
    blocks = [Block(c, MILES, "electric", float(truth[c])) for c in range(3)]
    text, _ = log_text(blocks, ("time_s", "speed_kph", "battery_voltage_v",
                                "battery_current_a"), seed=3)
    log = read_log(text=text, name="bev.csv")
    battery_kw = log.read_samples().battery_kw
    assert (battery_kw < 0).any()  # regenerative braking is in the log
    cal = calibrate(log, bev)
    assert_recovers(cal, "mi_per_kwh", truth)
    # Counting only discharge would overstate the energy used, so understate mi/kWh.
    discharge_only = battery_kw.clip(min=0)
    assert discharge_only.sum() > battery_kw.sum() * 1.05
    assert cal.vehicle.mi_per_gal is None and cal.vehicle.battery_kwh == bev.battery_kwh


@pytest.mark.parametrize("name", ["PHEV20", "PHEV60"])
def test_plug_in_hybrid_gets_both_modes_from_one_drive(library, name):
    phev = library[name]
    cd = scaled(phev, "mi_per_kwh", (0.95, 1.05, 0.9))
    cs = scaled(phev, "mi_per_gal", (1.04, 0.96, 1.02))
    blocks = ([Block(c, MILES, "electric", float(cd[c])) for c in range(3)]
              + [Block(c, MILES, "fuel", float(cs[c])) for c in range(3)])
    text, _ = log_text(blocks, ("time_s", "speed_kph", "fuel_rate_lph", "battery_power_kw"),
                       seed=4)
    cal = calibrate(read_log(text=text, name="phev.csv"), phev)
    assert_recovers(cal, "mi_per_kwh", cd)
    assert_recovers(cal, "mi_per_gal", cs)
    assert cal.vehicle.battery_kwh == phev.battery_kwh
    assert cal.vehicle.target_soc == phev.target_soc


def test_a_class_with_too_little_data_keeps_the_base_factor(library, tmp_path):
    cv = library["CV"]
    truth = scaled(cv, "mi_per_gal", (0.95, 0.95, 0.95))
    blocks = [Block(0, MILES, "fuel", float(truth[0])), Block(1, MILES, "fuel", float(truth[1])),
              Block(2, 1.2, "fuel", float(truth[2]))]
    text, _ = log_text(blocks, FUEL, seed=5)
    cal = calibrate(read_log(text=text, name="short-heavy.csv"), cv, name="MYCAR")
    low, avg, heavy = cal.factors
    assert low.measured == pytest.approx(truth[0], rel=TOLERANCE)
    assert avg.measured == pytest.approx(truth[1], rel=TOLERANCE)
    assert heavy.kept_from_base and heavy.value == cv.mi_per_gal[2]
    assert heavy.miles < MIN_CLASS_MI
    assert heavy.reason == (f"only {heavy.miles:.2f} mi of heavy traffic "
                            f"(at least {MIN_CLASS_MI:g} mi needed)")
    assert cal.vehicle.mi_per_gal[2] == cv.mi_per_gal[2]
    entry = cal.to_dict()["factors"][2]
    assert entry["kept_from_base"] is True and entry["reason"] == heavy.reason
    toml = cal.to_toml()
    assert f"mi_per_gal.heavy (NYCC) = 16.4: kept from CV: {heavy.reason}" in toml
    assert "mi_per_gal.low (HWFET)" in toml and "measured from" in toml
    # The file is a vehicle file: the library loads it, with the factors calibrated.
    path = tmp_path / "my.toml"
    path.write_text(toml, encoding="utf-8")
    loaded = vpcro.load_vehicles(path)["MYCAR"]
    np.testing.assert_allclose(loaded.mi_per_gal, cal.vehicle.mi_per_gal, rtol=1e-4)
    assert loaded.kind == "conventional"


def test_plug_in_hybrid_without_charge_sustaining_driving_keeps_its_mi_per_gal(library):
    phev = library["PHEV40"]
    cd = scaled(phev, "mi_per_kwh", (1.0, 1.0, 1.0))
    blocks = [Block(c, MILES / 2, "electric", float(cd[c])) for c in range(3)]
    text, _ = log_text(blocks, ("time_s", "speed_kph", "fuel_rate_lph", "battery_power_kw"),
                       seed=6)
    cal = calibrate(read_log(text=text, name="cd.csv"), phev)
    gal = [f for f in cal.factors if f.factor == "mi_per_gal"]
    assert all(f.kept_from_base for f in gal)
    assert gal[0].reason == "no low traffic in charge-sustaining driving in the log"
    np.testing.assert_array_equal(cal.vehicle.mi_per_gal, phev.mi_per_gal)
    assert all(not f.kept_from_base for f in cal.factors if f.factor == "mi_per_kwh")


def test_gaps_split_the_log_and_are_not_driven(library):
    cv = library["CV"]
    truth = cv.mi_per_gal
    text, _ = log_text(gasoline(cv, 12.0), ("time_s", "speed_kph", "fuel_rate_lph"), seed=8,
                       dropouts=0)
    lines = text.splitlines()
    # The logger pauses for ten minutes in the middle of the average-traffic block, and again
    # in the heavy block, with the car moving at both ends of each pause.
    header, rows = lines[0], lines[1:]
    speeds = np.array([float(r.split(",")[1]) for r in rows])
    moving = np.flatnonzero(speeds > 20)
    cuts = [moving[len(moving) // 2], moving[-len(moving) // 10]]
    shifted = []
    for i, row in enumerate(rows):
        t, rest = row.split(",", 1)
        shifted.append(f"{float(t) + 600.0 * sum(i >= c for c in cuts):.3f},{rest}")
    log = read_log(text="\n".join([header, *shifted]) + "\n", name="paused.csv")
    assert log.gaps == 2 and log.gap_s > 1200 - 2 * MAX_STEP_S
    cal = calibrate(log, cv)
    assert cal.log["gaps"] == 2 and "2 gaps split" in cal.summary_line()
    # Integrated across the pauses, each would add ~10 minutes of driving at speed.
    w = windows(log)
    assert w.seconds.sum() == pytest.approx(log.end_s - log.start_s - log.gap_s)
    for f, mu in zip(cal.factors, truth):
        assert f.measured == pytest.approx(mu, rel=TOLERANCE)


def test_windows_are_about_a_mile_and_never_span_a_gap(library):
    text, _ = log_text(gasoline(library["CV"], 6.0), FUEL, seed=9)
    w = windows(read_log(text=text))
    assert w.miles.min() >= 0.5 and w.miles.max() < 1.5
    assert np.median(w.miles) == pytest.approx(1.0, abs=0.02)


def test_kind_needs_its_energy_column(library):
    fuel_only = read_log(text="time_s,speed_kph,fuel_rate_lph,rpm\n0,0,1,800\n1,5,1,800\n",
                         name="fuel.csv")
    battery_only = read_log(text="time_s,speed_kph,battery_power_kw\n0,0,1\n1,5,1\n",
                            name="ev.csv")
    with pytest.raises(VpcroError) as exc:
        calibrate(fuel_only, library["BEV100"])
    assert str(exc.value) == (
        "fuel.csv: a battery electric vehicle (BEV100) needs a battery column "
        "(battery_power_kw, or battery_voltage_v with battery_current_a); the log has none "
        "(found: time_s, speed_kph, fuel_rate_lph, rpm)")
    with pytest.raises(VpcroError) as exc:
        calibrate(battery_only, library["CV"])
    assert str(exc.value) == (
        "ev.csv: a conventional vehicle (CV) needs a fuel column (fuel_rate_lph or maf_gps); "
        "the log has none (found: time_s, speed_kph, battery_power_kw)")
    with pytest.raises(VpcroError) as exc:
        calibrate(fuel_only, library["PHEV20"])
    assert "a plug-in hybrid vehicle (PHEV20) needs a battery column" in str(exc.value)
    assert "to tell charge-depleting from charge-sustaining driving" in str(exc.value)


def test_a_log_too_short_to_calibrate_is_an_error(library):
    short = read_log(text="time_s,speed_kph,fuel_rate_lph\n0,0,1\n1,30,2\n2,30,2\n",
                     name="short.csv")
    with pytest.raises(VpcroError, match=r"^short\.csv: too short to calibrate: 0\.01 mi driven"):
        calibrate(short, library["CV"])
    text, _ = log_text([Block(1, 1.0, "fuel", 30.0), Block(2, 1.0, "fuel", 15.0)], FUEL)
    with pytest.raises(VpcroError, match=r"too little data to calibrate CV: low [\d.]+ mi, "
                                         r"average [\d.]+ mi, heavy [\d.]+ mi"):
        calibrate(read_log(text=text), library["CV"])


def test_vehicle_name_must_be_one_line(library):
    text, _ = log_text(gasoline(library["CV"], 3.0), FUEL)
    log = read_log(text=text)
    for bad in ("", "  ", "a\nb"):
        with pytest.raises(VpcroError, match="vehicle name"):
            calibrate(log, library["CV"], name=bad)
    cal = calibrate(log, library["CV"], name="My car (2015)")
    assert '[vehicles."My car (2015)"]' in cal.to_toml()
    assert "My car (2015)" in tomllib.loads(cal.to_toml())["vehicles"]


def test_far_off_factors_get_a_note(library):
    # A log whose fuel is ten times too small (e.g. mL/h) makes a CV do 500 mi/gal.
    text, _ = log_text([Block(c, 3.0, "fuel", 10 * float(library["CV"].mi_per_gal[c]))
                        for c in range(3)], FUEL)
    cal = calibrate(read_log(text=text), library["CV"])
    assert any("check the log's units" in n for n in cal.notes)
    assert "# note:" in cal.to_toml()


# --- the command ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def phev_log(tmp_path_factory) -> Path:
    lib = vpcro.load_vehicles()
    phev = lib["PHEV20"]
    # A thrifty car in city traffic, a thirsty one on the highway, heavy traffic too short.
    cd = scaled(phev, "mi_per_kwh", (0.8, 1.3, 1.0))
    cs = scaled(phev, "mi_per_gal", (0.8, 1.2, 1.0))
    blocks = ([Block(0, MILES, "electric", float(cd[0])), Block(1, MILES, "electric", float(cd[1]))]
              + [Block(0, MILES, "fuel", float(cs[0])), Block(1, MILES, "fuel", float(cs[1]))]
              + [Block(2, 1.0, "fuel", float(cs[2]))])
    text, _ = log_text(blocks, ("time_s", "speed_kph", "fuel_rate_lph", "battery_power_kw"),
                       seed=11)
    path = tmp_path_factory.mktemp("obd") / "phev.csv"
    path.write_text(text, encoding="utf-8")
    return path


def test_command_writes_a_vehicle_file_that_routes(phev_log, tmp_path):
    out = tmp_path / "my.toml"
    r = run("obd", "calibrate", phev_log, "--base", "PHEV20", "--name", "MYCAR", "-o", out)
    assert r.returncode == 0, r.stderr
    assert f"wrote {out}: vehicle MYCAR (plug-in hybrid)" in r.stdout
    assert "kept: no heavy traffic in" in r.stdout and "measured" in r.stdout
    assert ("mi_per_kwh.heavy (NYCC) = 4.2: kept from PHEV20: no heavy traffic in "
            "charge-depleting driving in the log") in out.read_text(encoding="utf-8")
    doc = tomllib.loads(out.read_text(encoding="utf-8"))
    mine = doc["vehicles"]["MYCAR"]
    assert mine["kind"] == "plug-in hybrid" and mine["battery_kwh"] == 9.9
    assert mine["mi_per_kwh"]["heavy"] == 4.2  # kept from PHEV20
    assert mine["mi_per_kwh"]["average"] == pytest.approx(6.2 * 1.3, rel=TOLERANCE)

    # vpcro vehicles and vpcro route accept it; priced with the calibrated factors.
    listing = run("vehicles", "--vehicle-file", out, "--format", "json")
    assert listing.returncode == 0, listing.stderr
    assert "MYCAR" in [v["name"] for v in json.loads(listing.stdout)]
    routes = {}
    for name in ("PHEV20", "MYCAR"):
        r = run("route", "--vehicle-file", out, "--vehicle", name, "--from", "A1", "--to", "H8",
                "--soc", "0.9", "--format", "json")
        assert r.returncode == 0, r.stderr
        routes[name] = json.loads(r.stdout)
    net = vpcro.load_network(GRID)
    lib = vpcro.load_vehicles(out)
    for name, doc in routes.items():
        cost = doc["routes"]["cost"]
        same = vpcro.route(net, "A1", "H8", lib[name], soc=0.9)
        assert cost["nodes"] == list(same.nodes)
        assert cost["cost_usd"] == pytest.approx(same.cost_usd)
        assert cost["electricity_kwh"] == pytest.approx(same.electricity_kwh)
    # Its mi/kWh differ from the library PHEV20's, so the same trip costs a different amount.
    assert routes["MYCAR"]["routes"]["cost"]["electricity_kwh"] != pytest.approx(
        routes["PHEV20"]["routes"]["cost"]["electricity_kwh"])


def test_command_json_output(phev_log, tmp_path):
    out = tmp_path / "my.toml"
    r = run("obd", "calibrate", phev_log, "--base", "phev20", "-o", out, "--format", "json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["vehicle"]["name"] == "PHEV20-obd" and doc["output"] == str(out)
    assert doc["log"]["dropouts"] == 5
    kept = [(f["factor"], f["traffic"]) for f in doc["factors"] if f["kept_from_base"]]
    assert ("mi_per_kwh", "heavy") in kept and ("mi_per_gal", "heavy") in kept


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("text, expected", [
    ("time_s,speed_kph,fuel_rate_lph\n0,0,1\n1,abc,1\n",
     "data row 2 (line 3), column speed_kph: 'abc' is not a number"),
    ("time_s,speed_kph,fuel_rate_lph\n0,0,1\n2,5,1\n1,5,1\n",
     "data row 3 (line 4), column time_s: time goes backwards (1 s after 2 s)"),
    ("time_s,speed_kph,fuel_rate_lph\n0,0,1\n1,5,-1\n",
     "data row 2 (line 3), column fuel_rate_lph: '-1' is not a number in [0, 3276.75] L/h"),
    ("time_s,speed_kph,battery_power_kw\n0,0,1\n1,5,1\n",
     "a conventional vehicle (CV) needs a fuel column (fuel_rate_lph or maf_gps); the log has "
     "none (found: time_s, speed_kph, battery_power_kw)"),
    ("time_s,speed\n0,0\n", "missing column speed_kph (found: time_s, speed)"),
    ("time_s,speed_kph,fuel_rate_lph\n0,0,1\n1,30,2\n",
     "too short to calibrate: 0.00 mi driven"),
])
def test_command_bad_log_is_one_line_exit_2_and_writes_nothing(tmp_path, text, expected):
    log = write(tmp_path, "bad.csv", text)
    out = tmp_path / "out.toml"
    r = run("obd", "calibrate", log, "--base", "CV", "-o", out)
    assert r.returncode == 2
    assert r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"vpcro: error: {log}: {expected}")
    assert not out.exists() and list(tmp_path.iterdir()) == [log]


def test_command_unknown_base_vehicle(tmp_path, phev_log):
    out = tmp_path / "out.toml"
    r = run("obd", "calibrate", phev_log, "--base", "PHEV21", "-o", out)
    assert r.returncode == 2 and not out.exists()
    assert r.stderr.strip() == ("vpcro: error: unknown vehicle 'PHEV21'; did you mean 'PHEV20'? "
                                "(known: CV, HEV, PHEV20, PHEV40, PHEV60, BEV100)")


def test_command_base_from_a_vehicle_file(tmp_path, phev_log):
    mine = write(tmp_path, "mine.toml",
                 '[vehicles.OLDPHEV]\nbase = "PHEV20"\nbattery_kwh = 8.0\n')
    out = tmp_path / "new.toml"
    r = run("obd", "calibrate", phev_log, "--base", "OLDPHEV", "--vehicle-file", mine, "-o", out)
    assert r.returncode == 0, r.stderr
    # The written file stands alone: it loads without the file its base came from.
    v = vpcro.load_vehicles(out)["OLDPHEV-obd"]
    assert v.battery_kwh == 8.0 and v.kind == "plug-in hybrid"


def test_no_output_file_when_the_output_folder_is_missing(tmp_path, phev_log):
    out = tmp_path / "missing" / "out.toml"
    r = subprocess.run([sys.executable, "-m", "vpcro", "obd", "calibrate", str(phev_log),
                        "--base", "PHEV20", "-o", str(out)], capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "cannot write" in r.stderr and not out.exists()


def test_the_example_log_is_what_its_script_builds_and_calibrates():
    from repo import ROOT as root
    from repo import load_script

    script = load_script("build_example_drive")
    shipped = (root / "examples" / "synthetic-drive.csv").read_text()
    assert script.build() == shipped
    cal = calibrate(read_log(root / "examples" / "synthetic-drive.csv"),
                    vpcro.load_vehicles()["CV"], name="MYCAR")
    truth = np.array([script.MI_PER_GAL[c] for c in range(3)])
    np.testing.assert_allclose(cal.vehicle.mi_per_gal, truth, rtol=0.08)  # as the README says


def test_command_refuses_what_is_not_a_log_in_one_line(tmp_path):
    zeros = write(tmp_path, "zeros.csv", "time_s,speed_kph,fuel_rate_lph\n" + "0" * 300_000)
    huge = write(tmp_path, "huge.csv", "time_s,speed_kph,fuel_rate_lph\n0,1e300,1\n1,1,1\n")
    out = tmp_path / "x.toml"
    want = {"/dev/zero": "vpcro: error: /dev/zero: cannot read log: not a regular file",
            zeros: f"vpcro: error: {zeros}: line 2: longer than 65536 characters; not a "
                   f"driving log",
            huge: f"vpcro: error: {huge}: data row 1 (line 2), column speed_kph: '1e300' is not "
                  f"a number in [0, 500] km/h"}
    procs = run_many(*(("obd", "calibrate", log, "--base", "CV", "-o", out) for log in want))
    for r, line in zip(procs, want.values()):
        assert_one_line_error(r, 2)
        assert r.stderr.strip() == line
    assert not out.exists()


def test_command_never_writes_over_its_inputs(phev_log, tmp_path):
    log = tmp_path / "phev.csv"
    log.write_bytes(phev_log.read_bytes())
    (tmp_path / "link.csv").hardlink_to(log)
    mine = write(tmp_path, "mine.toml", '[vehicles.OLD]\nbase = "PHEV20"\n')
    before = {p: p.read_bytes() for p in (log, mine)}
    argvs = [("obd", "calibrate", log, "--base", "PHEV20", "-o", log),
             ("obd", "calibrate", log, "--base", "PHEV20", "-o", tmp_path / "link.csv"),
             ("obd", "calibrate", log, "--base", "OLD", "--vehicle-file", mine, "-o", mine)]
    for argv, r in zip(argvs, run_many(*argvs)):
        message = assert_one_line_error(r, 2)
        assert "is also an input" in message and "choose another output" in message, message
    assert {p: p.read_bytes() for p in before} == before
