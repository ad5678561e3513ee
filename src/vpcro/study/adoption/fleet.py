"""The adoption study's fleet mix, and the seeded draw of each trip's vehicle and adoption.

A fleet is a list of shares: a vehicle (by name, from the shipped library or a vehicle file), the
share of the simulated trips it drives, and its state of charge at the start (plug-in hybrids and
battery electric vehicles only). A fleet file is CSV (``vehicle,share,soc``) or TOML::

    vehicle_file = "my-vehicles.toml"   # optional, beside the fleet file
    [[fleet]]
    vehicle = "CV"
    share = 0.6
    [[fleet]]
    vehicle = "PHEV20"
    share = 0.4
    soc = 0.9

Shares are each in [0, 1] and sum to 1 within 1e-6; a battery vehicle without a SOC starts at
``DEFAULT_FLEET_SOC``; a SOC on a vehicle without a battery is refused.

The draw (:func:`draw`) gives every trip its vehicle and a rank in the order of adoption from one
``numpy.random.default_rng(seed)``, whatever the level: the adopters at a level are the trips of
the lowest ranks, so the adopters at 10% are among those at 25% (nested sets).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..._checks import parse_soc, shown
from ..._errors import VpcroError
from ..._io import read_csv, read_text
from ...core.vehicles import Vehicle, VehicleLibrary, load_vehicles

#: The state of charge a battery vehicle of the fleet starts at when the fleet does not say.
DEFAULT_FLEET_SOC = 0.9
#: The default mix (assumed, not measured): the paper's six vehicles.
DEFAULT_MIX: tuple[tuple[str, float, float | None], ...] = (
    ("CV", 0.60, None), ("HEV", 0.20, None), ("PHEV20", 0.05, 0.9), ("PHEV40", 0.05, 0.9),
    ("PHEV60", 0.05, 0.9), ("BEV100", 0.05, 0.9))
DEFAULT_SOURCE = "default (assumed)"
#: How far the shares may sum from 1.
SHARE_TOLERANCE = 1e-6
#: The most entries a fleet may have.
MAX_ENTRIES = 100


@dataclass(frozen=True)
class FleetShare:
    """One entry of a fleet: a vehicle, its share of the trips, its SOC (None without a
    battery)."""

    vehicle: Vehicle
    share: float
    soc: float | None

    @property
    def label(self) -> str:
        """The entry's name in the summary: the vehicle's name."""
        return self.vehicle.name

    def to_dict(self) -> dict[str, Any]:
        """The entry as the summary lists it."""
        return {"vehicle": self.vehicle.name, "share": self.share, "soc": self.soc}


@dataclass(frozen=True)
class Fleet:
    """A fleet mix and where it came from (``DEFAULT_SOURCE`` or the file's name)."""

    shares: tuple[FleetShare, ...]
    source: str

    def key(self) -> list[Any]:
        """What identifies the fleet's figures: each vehicle's fields, share and SOC."""
        return [[s.vehicle.name, repr(s.vehicle.key), s.share, s.soc] for s in self.shares]


def default_fleet(library: VehicleLibrary | None = None) -> Fleet:
    """The default fleet (``DEFAULT_MIX``), its vehicles from ``library`` (the shipped one by
    default)."""
    library = library or load_vehicles()
    return Fleet(tuple(FleetShare(library[n], share, soc) for n, share, soc in DEFAULT_MIX),
                 DEFAULT_SOURCE)


def _entry(library: VehicleLibrary, where: str, name: Any, share: Any, soc: Any) -> FleetShare:
    if not isinstance(name, str) or not name.strip():
        raise VpcroError(f"{where}: vehicle must be a vehicle's name, got {shown(name)}")
    try:
        vehicle = library[name.strip()]
    except VpcroError as exc:
        raise VpcroError(f"{where}: vehicle: {exc}") from None
    try:
        number = float(share) if not isinstance(share, bool) else math.nan
    except (TypeError, ValueError):
        number = math.nan
    if not 0 <= number <= 1:
        raise VpcroError(f"{where}: share must be a fraction from 0 to 1, got {shown(share)}")
    if soc is None or (isinstance(soc, str) and not soc.strip()):
        value = DEFAULT_FLEET_SOC if vehicle.uses_battery else None
    elif not vehicle.uses_battery:
        raise VpcroError(f"{where}: {vehicle.name} has no battery: leave its soc empty")
    else:
        value = parse_soc(soc, f"{where}: soc")
    return FleetShare(vehicle, number, value)


def load_fleet(path: str | Path, vehicle_file: str | Path | None = None) -> Fleet:
    """Read a fleet file (CSV or TOML; see the module docstring).

    Parameters
    ----------
    path
        The fleet file; ``.toml`` is read as TOML, anything else as CSV.
    vehicle_file
        A vehicle TOML file whose vehicles the fleet may name (beside the shipped library).

    Returns
    -------
    Fleet

    Raises
    ------
    VpcroError
        One line naming the file, the row or entry and the field: an unknown vehicle, a share
        or SOC out of range, a vehicle twice at one SOC, shares that do not sum to 1.
    """
    path = Path(path)
    library = load_vehicles(vehicle_file)
    rows: list[tuple[str, Any, Any, Any]] = []
    if path.suffix.lower() == ".toml":
        text = read_text(path, "fleet")
        try:
            doc = tomllib.loads(text)
        except (ValueError, RecursionError) as exc:
            raise VpcroError(f"{path}: not valid TOML: {exc}") from None
        own = doc.get("vehicle_file")
        if own is not None:
            if not isinstance(own, str):
                raise VpcroError(f"{path}: vehicle_file must be a file name, got {shown(own)}")
            library = load_vehicles(path.parent / own)
        entries = doc.get("fleet")
        if not isinstance(entries, list) or not entries:
            raise VpcroError(f"{path}: expected one or more [[fleet]] tables")
        for i, e in enumerate(entries, start=1):
            if not isinstance(e, dict):
                raise VpcroError(f"{path}: fleet entry {i}: must be a table")
            extra = sorted(set(e) - {"vehicle", "share", "soc"})
            if extra:
                raise VpcroError(f"{path}: fleet entry {i}: unknown field {extra[0]!r} (fields: "
                                 f"vehicle, share, soc)")
            rows.append((f"{path}: fleet entry {i}", e.get("vehicle"), e.get("share"),
                         e.get("soc")))
    else:
        header, records = read_csv(path, "fleet")
        missing = [c for c in ("vehicle", "share") if c not in header]
        if missing:
            raise VpcroError(f"{path}: the header needs columns vehicle,share (and soc), has "
                             f"{','.join(header) or 'none'}")
        for line, r in enumerate(records, start=2):
            rows.append((f"{path}: row {line}", r.get("vehicle"), r.get("share"), r.get("soc")))
    if not rows:
        raise VpcroError(f"{path}: no fleet entries")
    if len(rows) > MAX_ENTRIES:
        raise VpcroError(f"{path}: at most {MAX_ENTRIES} fleet entries, got {len(rows)}")
    shares = []
    seen: dict[tuple[str, float | None], str] = {}
    for where, name, share, soc in rows:
        entry = _entry(library, where, name, share, soc)
        key = (entry.vehicle.name, entry.soc)
        if key in seen:
            raise VpcroError(f"{where}: {entry.vehicle.name} at this SOC is already in "
                             f"{seen[key].split(': ', 1)[1]}")
        seen[key] = where
        shares.append(entry)
    total = math.fsum(s.share for s in shares)
    if abs(total - 1) > SHARE_TOLERANCE:
        raise VpcroError(f"{path}: the shares must sum to 1, they sum to {total:.6g}")
    return Fleet(tuple(shares), path.name)


@dataclass(frozen=True)
class Draw:
    """Every trip's fleet entry and rank in the order of adoption."""

    entry: np.ndarray  # index into the fleet, per trip
    rank: np.ndarray  # 0 adopts first, per trip (a permutation of the trips)

    def adopters(self, level: float, eligible: np.ndarray) -> np.ndarray:
        """Whether each trip adopts at ``level`` percent of the eligible trips.

        Parameters
        ----------
        level
            Percent, 0 to 100.
        eligible
            Whether each trip can adopt (its ends are on the network and joined by it).

        Returns
        -------
        numpy.ndarray of bool
            The eligible trips of the lowest ranks, ``round(level% x eligible)`` of them.
        """
        count = int(round(level / 100 * int(eligible.sum())))
        order = np.argsort(np.where(eligible, self.rank, len(self.rank) + self.rank),
                           kind="stable")
        chosen = np.zeros(len(self.rank), dtype=bool)
        chosen[order[:count]] = True
        return chosen


def draw(n_trips: int, fleet: Fleet, seed: int) -> Draw:
    """The seeded draw: each trip's fleet entry (by the shares) and its rank of adoption.

    Parameters
    ----------
    n_trips
        The scenario's trips.
    fleet
        The mix.
    seed
        The seed of ``numpy.random.default_rng``.

    Returns
    -------
    Draw
    """
    rng = np.random.default_rng(seed)
    p = np.array([s.share for s in fleet.shares], dtype=np.float64)
    entry = rng.choice(len(p), size=n_trips, p=p / p.sum())
    rank = np.empty(n_trips, dtype=np.int64)
    rank[rng.permutation(n_trips)] = np.arange(n_trips)
    return Draw(entry.astype(np.int64), rank)
