"""Powertrains, the vehicle library (``data/vehicles.toml``) and energy prices.

A vehicle file is TOML with one table per vehicle under ``[vehicles.NAME]``::

    [vehicles.MYPHEV]
    base = "PHEV20"                      # optional: start from a library vehicle
    kind = "plug-in hybrid"              # conventional | hybrid | plug-in hybrid | battery electric
    battery_kwh = 9.9                    # plug-in hybrid and battery electric
    target_soc = 0.30                    # optional, default 0.30
    mi_per_gal = { low = 58.6, average = 69.4, heavy = 45.7 }   # not for battery electric
    mi_per_kwh = { low = 5.7, average = 6.2, heavy = 4.2 }      # plug-in hybrid, battery electric

A vehicle in a user's file replaces the library vehicle of the same name; with ``base`` it takes
every field of the base vehicle it does not set itself.
"""

from __future__ import annotations

import difflib
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .._checks import is_finite_number, is_positive
from .._errors import UnknownVehicleError, VpcroError
from .traffic import CLASSES

CONVENTIONAL = "conventional"
HYBRID = "hybrid"
PLUG_IN_HYBRID = "plug-in hybrid"
BATTERY_ELECTRIC = "battery electric"
KINDS: tuple[str, ...] = (CONVENTIONAL, HYBRID, PLUG_IN_HYBRID, BATTERY_ELECTRIC)

DEFAULT_TARGET_SOC = 0.30
#: The state of charge a trip starts with where none is given.
DEFAULT_SOC = 0.9

_NEEDS_GAS = {CONVENTIONAL, HYBRID, PLUG_IN_HYBRID}
_NEEDS_ELECTRIC = {PLUG_IN_HYBRID, BATTERY_ELECTRIC}
_NUMBER_FIELDS = ("battery_kwh", "engine_kw", "motor_kw", "mass_kg")
_FIELDS = {"base", "kind", "description", "target_soc", "mi_per_gal", "mi_per_kwh", "source",
           *_NUMBER_FIELDS}


@dataclass(frozen=True)
class Prices:
    """Energy prices (Table 4 by default); every default price in vpcro is read from here.

    Parameters
    ----------
    electricity_usd_per_kwh
        Electricity in US dollars per kWh.
    gasoline_usd_per_gal
        Gasoline in US dollars per US gallon.

    Raises
    ------
    VpcroError
        When a price is not a positive number.
    """

    electricity_usd_per_kwh: float = 0.114
    gasoline_usd_per_gal: float = 2.75

    def __post_init__(self) -> None:
        for name in ("electricity_usd_per_kwh", "gasoline_usd_per_gal"):
            value = getattr(self, name)
            if not is_positive(value):
                raise VpcroError(f"price {name} must be a positive number, got {value!r}")

    def to_dict(self) -> dict[str, float]:
        """The prices as JSON-ready values, under their field names.

        Returns
        -------
        dict
            ``{"electricity_usd_per_kwh": ..., "gasoline_usd_per_gal": ...}``.
        """
        return {"electricity_usd_per_kwh": self.electricity_usd_per_kwh,
                "gasoline_usd_per_gal": self.gasoline_usd_per_gal}


@dataclass(frozen=True)
class Vehicle:
    """A powertrain and its conversion factors per traffic class.

    What each kind does with its energy is said once, by the properties ``uses_battery``,
    ``switches_to_gasoline`` and ``limited_by_charge``; ``costs.segment_energy`` applies them.

    Parameters
    ----------
    name
        The vehicle's name in its library.
    kind
        One of ``KINDS``.
    mi_per_gal, mi_per_kwh
        Charge-sustaining miles per US gallon and charge-depleting miles per kWh, arrays indexed
        by traffic class code (``traffic.CLASSES``), or ``None`` where the powertrain has no such
        mode.
    battery_kwh
        Battery capacity (plug-in hybrids and battery electric vehicles).
    target_soc
        The state of charge below which the battery is not drawn on.
    description
        Free text.
    specs
        Descriptive figures (engine and motor power, mass, source) that no cost depends on.
    """

    name: str
    kind: str
    mi_per_gal: np.ndarray | None
    mi_per_kwh: np.ndarray | None
    battery_kwh: float = 0.0
    target_soc: float = DEFAULT_TARGET_SOC
    description: str = ""
    specs: Mapping[str, float] = field(default_factory=dict)

    @property
    def uses_battery(self) -> bool:
        """True for plug-in hybrids and battery electric vehicles, whose SOC changes the cost."""
        return self.kind in _NEEDS_ELECTRIC

    @property
    def switches_to_gasoline(self) -> bool:
        """True for plug-in hybrids: electricity until the usable energy is spent, then gasoline,
        so what a segment takes depends on the energy left as the vehicle enters it."""
        return self.kind == PLUG_IN_HYBRID

    @property
    def limited_by_charge(self) -> bool:
        """True for battery electric vehicles: a trip that needs more than the usable energy
        cannot be driven without charging."""
        return self.kind == BATTERY_ELECTRIC

    def usable_energy_kwh(self, soc: float) -> float:
        """Usable battery energy at the start of a trip: ``battery_kwh * max(0, soc - target)``.

        Parameters
        ----------
        soc
            The state of charge at the start, a fraction in [0, 1].

        Returns
        -------
        float
            kWh; 0 for a vehicle without a battery to draw on.

        Raises
        ------
        VpcroError
            When ``soc`` is not a fraction in [0, 1].
        """
        check_soc(soc)
        if not self.uses_battery:
            return 0.0
        return self.battery_kwh * max(0.0, soc - self.target_soc)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready description of the vehicle.

        Returns
        -------
        dict
            The vehicle in the vehicle file's field names, with its name.
        """
        out: dict[str, Any] = {"name": self.name, "kind": self.kind,
                               "description": self.description}
        if self.uses_battery or self.battery_kwh:
            out["battery_kwh"] = self.battery_kwh
        if self.uses_battery:
            out["target_soc"] = self.target_soc
        for key, arr in (("mi_per_gal", self.mi_per_gal), ("mi_per_kwh", self.mi_per_kwh)):
            if arr is not None:
                out[key] = dict(zip(CLASSES, (float(x) for x in arr)))
        out.update(self.specs)
        return out


def check_soc(soc: object, *, where: str = "soc") -> float:
    """Check a state of charge.

    Parameters
    ----------
    soc
        The value to check.
    where
        What to call it in the message.

    Returns
    -------
    float
        ``soc`` as a float.

    Raises
    ------
    VpcroError
        Unless ``soc`` is a fraction in [0, 1].
    """
    if not is_finite_number(soc) or not 0.0 <= float(soc) <= 1.0:  # type: ignore[arg-type]
        raise VpcroError(f"{where} must be a fraction in [0, 1], got {soc!r}")
    return float(soc)


def _factors(raw: object, where: str, key: str) -> np.ndarray:
    if not isinstance(raw, Mapping):
        raise VpcroError(f"{where}: {key} must be a table {{low, average, heavy}}")
    unknown = set(raw) - set(CLASSES)
    if unknown:
        raise VpcroError(f"{where}: {key} has unknown traffic class {sorted(unknown)[0]!r} "
                         f"(expected {', '.join(CLASSES)})")
    values = []
    for cls in CLASSES:
        if cls not in raw:
            raise VpcroError(f"{where}: missing conversion factor {key}.{cls}")
        value = raw[cls]
        if not is_positive(value):
            raise VpcroError(f"{where}: {key}.{cls} must be a positive number, got {value!r}")
        values.append(float(value))
    arr = np.array(values)
    arr.setflags(write=False)
    return arr


def vehicle_from_dict(name: str, raw: Mapping[str, Any], *, where: str = "") -> Vehicle:
    """Build and validate a vehicle from a mapping in the vehicle file's schema.

    Parameters
    ----------
    name
        The vehicle's name.
    raw
        Its fields, as in a ``[vehicles.NAME]`` table without ``base``.
    where
        What to call it in a message (default ``vehicle 'NAME'``).

    Returns
    -------
    Vehicle

    Raises
    ------
    VpcroError
        For a missing, unknown or invalid field, naming it.
    """
    where = where or f"vehicle {name!r}"
    unknown = set(raw) - _FIELDS
    if unknown:
        raise VpcroError(f"{where}: unknown field {sorted(unknown)[0]!r}")
    kind = raw.get("kind")
    if kind is None:
        raise VpcroError(f"{where}: missing field 'kind' (one of {', '.join(KINDS)})")
    norm = str(kind).strip().lower().replace("_", " ").replace("-", " ").replace("plug in", "plug-in")
    if norm not in KINDS:
        raise VpcroError(f"{where}: unknown kind {kind!r} (expected one of {', '.join(KINDS)})")
    specs: dict[str, float] = {}
    for key in _NUMBER_FIELDS:
        if key in raw:
            value = raw[key]
            if not is_positive(value):
                raise VpcroError(f"{where}: {key} must be a positive number, got {value!r}")
            specs[key] = float(value)
    battery = specs.pop("battery_kwh", 0.0)
    if norm in _NEEDS_ELECTRIC and not battery:
        raise VpcroError(f"{where}: missing field 'battery_kwh' for a {norm} vehicle")
    target = raw.get("target_soc", DEFAULT_TARGET_SOC)
    check_soc(target, where=f"{where}: target_soc")
    mpg = _factors(raw["mi_per_gal"], where, "mi_per_gal") if "mi_per_gal" in raw else None
    mpk = _factors(raw["mi_per_kwh"], where, "mi_per_kwh") if "mi_per_kwh" in raw else None
    if norm in _NEEDS_GAS and mpg is None:
        raise VpcroError(f"{where}: missing conversion factors mi_per_gal for a {norm} vehicle")
    if norm in _NEEDS_ELECTRIC and mpk is None:
        raise VpcroError(f"{where}: missing conversion factors mi_per_kwh for a {norm} vehicle")
    if norm not in _NEEDS_GAS and mpg is not None:
        raise VpcroError(f"{where}: mi_per_gal is not used by a {norm} vehicle")
    if norm not in _NEEDS_ELECTRIC and mpk is not None:
        raise VpcroError(f"{where}: mi_per_kwh is not used by a {norm} vehicle")
    if "source" in raw:
        specs["source"] = str(raw["source"])  # type: ignore[assignment]
    return Vehicle(name=name, kind=norm, mi_per_gal=mpg, mi_per_kwh=mpk, battery_kwh=battery,
                   target_soc=float(target), description=str(raw.get("description", "")),
                   specs=specs)


class VehicleLibrary(Mapping[str, Vehicle]):
    """Vehicles by name; look-ups ignore case and suggest the closest name on a miss.

    Parameters
    ----------
    vehicles
        The vehicles, by name.

    Raises
    ------
    UnknownVehicleError
        From a look-up of a name the library does not have.
    """

    def __init__(self, vehicles: Mapping[str, Vehicle]):
        self._by_name = dict(vehicles)
        self._by_key = {name.lower(): v for name, v in self._by_name.items()}

    def __getitem__(self, name: str) -> Vehicle:
        try:
            return self._by_key[str(name).lower()]
        except KeyError:
            # Look-ups ignore case, so the hint does too.
            names = {k.lower(): k for k in self._by_name}
            close = difflib.get_close_matches(str(name).lower(), list(names), n=1)
            hint = f"; did you mean {names[close[0]]!r}?" if close else ""
            raise UnknownVehicleError(
                f"unknown vehicle {name!r}{hint} (known: {', '.join(self._by_name)})") from None

    def __iter__(self):
        return iter(self._by_name)

    def __len__(self) -> int:
        return len(self._by_name)

    def merged(self, raw_tables: Mapping[str, Any], *, where: str) -> "VehicleLibrary":
        """A new library with the vehicles of ``raw_tables`` added or replacing these.

        Parameters
        ----------
        raw_tables
            Vehicle tables by name, in the vehicle file's schema (``base`` allowed).
        where
            What to call their source in a message (a file name).

        Returns
        -------
        VehicleLibrary

        Raises
        ------
        VpcroError
            For a table that is not a valid vehicle, or names an unknown ``base``.
        """
        out = dict(self._by_name)
        for name, raw in raw_tables.items():
            spot = f"{where}: vehicle {name!r}"
            if not isinstance(raw, Mapping):
                raise VpcroError(f"{spot} must be a table")
            raw = dict(raw)
            if "base" in raw:
                base_name = raw.pop("base")
                try:
                    base = VehicleLibrary(out)[base_name]
                except VpcroError as exc:
                    raise VpcroError(f"{spot}: base: {exc}") from None
                raw = {**vehicle_fields(base), **raw}
            # A user's vehicle replaces a library one of the same name, whatever its case.
            for existing in [k for k in out if k.lower() == name.lower()]:
                del out[existing]
            out[name] = vehicle_from_dict(name, raw, where=spot)
        return VehicleLibrary(out)


def vehicle_fields(v: Vehicle) -> dict[str, Any]:
    """The vehicle's fields in the vehicle file's schema, without its name.

    Parameters
    ----------
    v
        The vehicle.

    Returns
    -------
    dict
        ``v.to_dict()`` less ``name``: what ``vehicle_from_dict`` takes to rebuild it.
    """
    fields = v.to_dict()
    fields.pop("name")
    return fields


def _read_toml(text: str, where: str) -> dict[str, Any]:
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise VpcroError(f"{where}: not valid TOML: {exc}") from None
    tables = doc.get("vehicles")
    if not isinstance(tables, dict) or not tables:
        raise VpcroError(f"{where}: expected one or more [vehicles.NAME] tables")
    return tables


def load_vehicles(path: str | Path | None = None) -> VehicleLibrary:
    """The shipped vehicle library, with a user's vehicles added or replacing.

    Parameters
    ----------
    path
        A vehicle TOML file (see the module docstring), or None for the shipped library alone.

    Returns
    -------
    VehicleLibrary

    Raises
    ------
    VpcroError
        For a file that cannot be read or holds an invalid vehicle.
    """
    text = resources.files("vpcro").joinpath("data/vehicles.toml").read_text(encoding="utf-8")
    library = VehicleLibrary({}).merged(_read_toml(text, "vehicles.toml"), where="vehicles.toml")
    if path is None:
        return library
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise VpcroError(f"{path}: cannot read vehicle file: {getattr(exc, 'strerror', None) or exc}"
                         ) from None
    return library.merged(_read_toml(text, str(path)), where=str(path))
