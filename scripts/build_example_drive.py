"""Build ``examples/synthetic-drive.csv``: a modelled OBD-II log to try calibration without a car.

The car is a conventional one that does worse than the library's CV in stop-and-go traffic and
about the same elsewhere (mi/gal: low 50.0, average 30.0, heavy 11.0, against the CV's 52.8 /
32.1 / 16.4). Its 40-odd miles alternate the three traffic classes as a day of errands would,
each driven as micro-trips with the statistics of its drive cycle (HWFET, UDDS, NYCC), through
simulated sensors (speed in whole km/h, fuel rate at PID 0x5E's resolution, 1.5% noise, a few
dropouts). Everything comes from ``vpcro.obd.modelled`` with a fixed seed, so the file is rebuilt
byte for byte:

    python scripts/build_example_drive.py
"""

from __future__ import annotations

from pathlib import Path

from vpcro._io import atomic_write_text
from vpcro.obd.modelled import Block, log_text

OUT = Path(__file__).resolve().parents[1] / "examples" / "synthetic-drive.csv"
MI_PER_GAL = {0: 50.0, 1: 30.0, 2: 11.0}  # low, average, heavy
ROUTE = [(1, 3.0), (2, 2.5), (1, 2.0), (0, 9.0), (1, 3.5), (2, 3.0), (0, 4.0), (2, 3.5),
         (1, 4.0), (0, 3.0), (2, 2.0), (1, 2.5)]  # (traffic class, miles), in driving order
COLUMNS = ("time_s", "speed_kph", "fuel_rate_lph", "maf_gps", "rpm")


def build() -> str:
    """The example log's text."""
    text, _ = log_text([Block(code, miles, "fuel", MI_PER_GAL[code]) for code, miles in ROUTE],
                       COLUMNS, seed=7, dropouts=12)
    return text


def main() -> None:
    text = build()
    atomic_write_text(OUT, [text])
    print(f"wrote {OUT} ({text.count(chr(10)) - 1} rows)")


if __name__ == "__main__":
    main()
