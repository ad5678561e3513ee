"""Recording from an ELM327 adapter, against a real ELM327 protocol peer: ELM327-emulator serves
a simulated car on a pseudo-terminal, and python-OBD talks to it as to a USB adapter.

The emulator's default car reports speed (PID 0x0D, sweeping up in 4 km/h steps) and mass air
flow (0x10, a steady 13.11 g/s) but not the engine fuel rate (0x5E); its ``engineoff`` scenario
is an adapter in a car whose ignition is off.
"""

from __future__ import annotations

import csv
import logging
import os
import threading
import time

import numpy as np
import pytest

from vpcro import VpcroError
from vpcro.obd.log import read_log
from vpcro.obd.record import choose_pids, record

pytest.importorskip("obd")
elm = pytest.importorskip("elm")
from elm.obd_message import ST  # noqa: E402

pytestmark = pytest.mark.skipif(os.name == "nt", reason="the emulator needs a pseudo-terminal")

from test_cli import run  # noqa: E402


def _answering_at_once(messages: dict) -> dict:
    """The emulator's scenarios with its first protocol search ("SEARCHING...", 3 to 4.5 s)
    answered at once: python-OBD's own waits make connecting slow enough."""
    out = {scenario: dict(entries) for scenario, entries in messages.items()}
    default = dict(out["default"]["ELM_PIDS_A"])
    default.pop("ResponseHeader", None)
    out["default"]["ELM_PIDS_A"] = default
    off = dict(out["engineoff"]["ELM_PIDS_A"])
    off["ResponseHeader"] = lambda self, cmd, pid, uc_val: ST("UNABLE TO CONNECT")
    out["engineoff"]["ELM_PIDS_A"] = off
    return out


@pytest.fixture
def emulator(tmp_path_factory, monkeypatch):
    """An ELM327 adapter with a simulated car on a pseudo-terminal; yields (port, emulator)."""
    # The emulator writes its log file, elm.log, to the working directory.
    monkeypatch.chdir(tmp_path_factory.mktemp("emulator"))
    with elm.Elm() as emu:
        emu.ObdMessage = _answering_at_once(emu.ObdMessage)
        emu.set_sorted_obd_msg()
        for _ in range(200):
            if emu.slave_name:
                break
            time.sleep(0.01)
        assert emu.slave_name, "the emulator did not open a pseudo-terminal"
        logging.getLogger().setLevel(logging.WARNING)  # the emulator logs every request
        yield emu.slave_name, emu


def test_records_a_log_that_calibrate_reads(emulator, tmp_path):
    port, _ = emulator
    out = tmp_path / "drive.csv"
    interval = 0.25
    r = run("obd", "record", "--port", port, "--duration", "2", "--interval", interval, "-o", out)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"{out}: 8 rows of time_s, speed_kph, maf_gps"
    assert ("skipping fuel_rate_lph (PID 0x5E, engine fuel rate): not supported by this car"
            in r.stderr.splitlines())
    with open(out, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["time_s", "speed_kph", "maf_gps"]
    data = np.array(rows[1:], dtype=float)
    assert len(data) == 8
    t, speed, maf = data.T
    assert t[0] == pytest.approx(0.0, abs=0.1) and np.all(np.diff(t) > 0)
    # A steady rate: every poll on its tick of the grid.
    np.testing.assert_allclose(t, np.arange(len(t)) * interval, atol=interval / 2)
    assert np.all((speed >= 0) & (speed <= 255)) and np.all(speed == np.round(speed))
    assert len(set(speed)) > 1  # the simulated car is driving
    np.testing.assert_allclose(maf, 13.11)

    log = read_log(out)
    assert log.fuel_column == "maf_gps" and log.dropouts == 0 and log.rows == 8
    # Two seconds of driving are far too little to calibrate: a clean one-line refusal.
    r = run("obd", "calibrate", out, "--base", "CV", "-o", tmp_path / "car.toml")
    assert r.returncode == 2 and not (tmp_path / "car.toml").exists()
    assert r.stderr.startswith(f"vpcro: error: {out}: too short to calibrate: 0.0")
    assert len(r.stderr.strip().splitlines()) == 1


def test_car_with_ignition_off_is_one_line_and_writes_nothing(emulator, tmp_path):
    port, emu = emulator
    emu.set_sorted_obd_msg("engineoff")
    out = tmp_path / "off.csv"
    with pytest.raises(VpcroError) as exc:
        record(port, out, duration_s=1.0)
    assert str(exc.value).startswith(f"{port}: the adapter is in the car but the car does not "
                                     "answer: is the ignition on?")
    assert "\n" not in str(exc.value) and not out.exists()


def test_no_adapter_on_the_port(tmp_path):
    out = tmp_path / "none.csv"
    r = run("obd", "record", "--port", tmp_path / "ttyUSB9", "--duration", "1", "-o", out)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip() == (f"vpcro: error: {tmp_path / 'ttyUSB9'}: no such port: is the "
                                "OBD-II adapter plugged in?")
    assert not out.exists()
    # A port that opens but is no serial device, let alone an ELM327.
    with pytest.raises(VpcroError) as exc:
        record(os.devnull, out, duration_s=1.0)
    assert str(exc.value).startswith(f"{os.devnull}: no ELM327 adapter answered: cannot open "
                                     "the port, or what is on it is not an ELM327")
    assert "\n" not in str(exc.value) and not out.exists()


def test_bad_interval_and_duration(tmp_path):
    out = tmp_path / "x.csv"
    with pytest.raises(VpcroError, match=r"^--interval must be a positive number of seconds"):
        record(os.devnull, out, interval_s=0)
    with pytest.raises(VpcroError, match=r"^--duration must be a positive number of seconds"):
        record(os.devnull, out, duration_s=-1)
    assert not out.exists()


def test_unsupported_pids_are_skipped_until_nothing_is_left():
    def supports(*names):
        return lambda name: name in names

    chosen, skipped = choose_pids(supports("SPEED", "MAF"), "p")
    assert [c[0] for c in chosen] == ["speed_kph", "maf_gps"]
    assert skipped == ["fuel_rate_lph (PID 0x5E, engine fuel rate)"]
    chosen, skipped = choose_pids(supports("SPEED", "FUEL_RATE", "MAF"), "p")
    assert len(chosen) == 3 and skipped == []
    with pytest.raises(VpcroError, match=r"^p: the car does not report vehicle speed \(PID 0x0D\)"):
        choose_pids(supports("MAF", "FUEL_RATE"), "p")
    with pytest.raises(VpcroError, match=r"^p: the car reports neither engine fuel rate "
                                         r"\(PID 0x5E\) nor mass air flow \(PID 0x10\)"):
        choose_pids(supports("SPEED"), "p")


def test_lost_connection_keeps_the_rows_read(emulator, tmp_path):
    port, emu = emulator
    out = tmp_path / "lost.csv"

    def pull_the_adapter_out(line: str) -> None:
        if line.startswith("recording "):
            threading.Timer(0.6, emu.terminate).start()

    with pytest.raises(VpcroError) as exc:
        record(port, out, duration_s=20.0, interval_s=0.1, notify=pull_the_adapter_out)
    message = str(exc.value)
    assert message.startswith(f"{port}: ") and "\n" not in message
    assert f"kept in {out}" in message
    rows = out.read_text().splitlines()
    assert rows[0] == "time_s,speed_kph,maf_gps" and len(rows) > 3
    kept = read_log(out)  # every row written is whole
    assert kept.rows == len(rows) - 1
