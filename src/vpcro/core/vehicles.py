"""Powertrains, the vehicle library (``data/vehicles.toml``), energy prices, and the vehicle a
query names (``resolve_vehicle``).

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
from functools import cached_property, lru_cache
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .._checks import (
    BATTERY_KWH,
    ELECTRICITY_USD_PER_KWH,
    GASOLINE_USD_PER_GAL,
    MASS_KG,
    MI_PER_GAL,
    MI_PER_KWH,
    POWER_KW,
    SOC,
    TARGET_SOC,
    TOLL_RATE_USD_PER_MI,
    Range,
    shown,
)
from .._errors import InvalidVehicleError, UnknownVehicleError, VpcroError
from .._io import read_text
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
#: The descriptive figures a vehicle may carry in ``specs``, and their ranges.
_SPEC_RANGES: dict[str, Range] = {"engine_kw": POWER_KW, "motor_kw": POWER_KW,
                                  "mass_kg": MASS_KG}
_NUMBER_FIELDS = ("battery_kwh", *_SPEC_RANGES)
#: The largest vehicle file read, in bytes: a library of thousands of vehicles is far smaller,
#: and a file that is not a vehicle file (``/dev/zero``, a disk image) is refused at once.
MAX_VEHICLE_FILE_BYTES = 1 << 20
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
    toll_rate_usd_per_mi
        The toll per mile of every segment a network flags as tolled (where the segment gives
        no toll of its own): 0 by default, as in the paper's study, which has no tolls.

    Raises
    ------
    VpcroError
        When a price is outside its range (``_checks.ELECTRICITY_USD_PER_KWH``,
        ``GASOLINE_USD_PER_GAL``; docs/limits.md), naming it.
    """

    electricity_usd_per_kwh: float = 0.114
    gasoline_usd_per_gal: float = 2.75
    toll_rate_usd_per_mi: float = 0.0

    def __post_init__(self) -> None:
        for name, valid in (("electricity_usd_per_kwh", ELECTRICITY_USD_PER_KWH),
                            ("gasoline_usd_per_gal", GASOLINE_USD_PER_GAL),
                            ("toll_rate_usd_per_mi", TOLL_RATE_USD_PER_MI)):
            # As floats: prices given as integers still print and compare as the same prices.
            object.__setattr__(self, name, valid.check(getattr(self, name), f"price {name}"))

    def cost(self, kwh: Any, gal: Any) -> Any:
        """What energy costs at these prices, ``p_e * kwh + p_g * gal``: the cost model's one
        statement of it, so that every figure adds the same terms in the same order.

        Parameters
        ----------
        kwh
            Electricity in kWh: a number or an array.
        gal
            Gasoline in US gallons, shaped as ``kwh`` (or broadcasting with it).

        Returns
        -------
        float or numpy.ndarray
            US dollars, shaped as ``kwh * gal``.
        """
        return self.electricity_usd_per_kwh * kwh + self.gasoline_usd_per_gal * gal

    def to_dict(self) -> dict[str, float]:
        """The prices as JSON-ready values, under their field names.

        Returns
        -------
        dict
            ``{"electricity_usd_per_kwh": ..., "gasoline_usd_per_gal": ...,
            "toll_rate_usd_per_mi": ...}``.
        """
        return {"electricity_usd_per_kwh": self.electricity_usd_per_kwh,
                "gasoline_usd_per_gal": self.gasoline_usd_per_gal,
                "toll_rate_usd_per_mi": self.toll_rate_usd_per_mi}


@dataclass(frozen=True, eq=False)
class Vehicle:
    """A powertrain and its conversion factors per traffic class.

    What each kind does with its energy is said once, by the properties ``uses_battery``,
    ``switches_to_gasoline`` and ``limited_by_charge``; ``costs.segment_energy`` applies them.

    Two vehicles are equal, and hash alike, when every field is (``key``: the factor arrays
    by their values), so a vehicle can key a dict or be compared with a copy of itself.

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
        Descriptive figures (``engine_kw``, ``motor_kw``, ``mass_kg``, ``source``) that no cost
        depends on.

    Raises
    ------
    VpcroError
        For a field outside its range (``_checks``; docs/limits.md) or a kind without the
        fields it needs, naming the vehicle and the field: a vehicle that exists prices every
        route at a finite, positive cost, however it was made.
    """

    name: str
    kind: str
    mi_per_gal: np.ndarray | None
    mi_per_kwh: np.ndarray | None
    battery_kwh: float = 0.0
    target_soc: float = DEFAULT_TARGET_SOC
    description: str = ""
    specs: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        try:
            _check_fields(self)
        except VpcroError as exc:
            raise _FieldError(f"vehicle {shown(self.name)}: {exc}", str(exc)) from None

    @cached_property
    def key(self) -> tuple:
        """Every field, the factor arrays as bytes: what ``==`` and ``hash`` compare."""
        return (self.name, *self.energy_key, self.battery_kwh, self.target_soc,
                self.description, tuple(sorted(self.specs.items())))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Vehicle):
            return NotImplemented
        return self is other or self.key == other.key

    def __hash__(self) -> int:
        return hash(self.key)

    @cached_property
    def energy_key(self) -> tuple[str, bytes | None, bytes | None]:
        """What the energy a segment takes depends on: the kind and both factor arrays (as
        bytes), a key for caches of per-segment weights."""
        return (self.kind, _key(self.mi_per_gal), _key(self.mi_per_kwh))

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


class _FieldError(VpcroError):
    """A vehicle field out of its range; ``problem`` says which and why without naming the
    vehicle, so ``vehicle_from_dict`` can name it its own way (file, table)."""

    def __init__(self, message: str, problem: str):
        super().__init__(message)
        self.problem = problem


def _key(factors: np.ndarray | None) -> bytes | None:
    return None if factors is None else np.asarray(factors, dtype=float).tobytes()


def _check_fields(v: Vehicle) -> None:
    """Check a vehicle's fields against their ranges and its kind, and freeze its factors as
    float arrays; a ``VpcroError`` names the field."""
    if v.kind not in KINDS:
        raise VpcroError(f"unknown kind {shown(v.kind)} (expected one of {', '.join(KINDS)})")
    # 0 is the dataclass's "no battery"; a kind that draws on one needs its capacity.
    if v.uses_battery and v.battery_kwh == 0:
        raise VpcroError(f"missing field 'battery_kwh' for a {v.kind} vehicle")
    if v.uses_battery or v.battery_kwh != 0:
        object.__setattr__(v, "battery_kwh", BATTERY_KWH.check(v.battery_kwh, "battery_kwh"))
    for key, arr, valid, needed in (("mi_per_gal", v.mi_per_gal, MI_PER_GAL, v.kind in _NEEDS_GAS),
                                    ("mi_per_kwh", v.mi_per_kwh, MI_PER_KWH,
                                     v.kind in _NEEDS_ELECTRIC)):
        if arr is None:
            if needed:
                raise VpcroError(f"missing conversion factors {key} for a {v.kind} vehicle")
            continue
        if not needed:
            raise VpcroError(f"{key} is not used by a {v.kind} vehicle")
        try:
            values = np.asarray(arr, dtype=object).reshape(-1).tolist()
        except (ValueError, TypeError):  # ragged: refused as not one factor per class
            values = []
        if len(values) != len(CLASSES):
            raise VpcroError(f"{key} needs one factor per traffic class ({', '.join(CLASSES)})")
        frozen = np.array([valid.check(x.item() if isinstance(x, np.generic) else x,
                                       f"{key}.{cls}") for cls, x in zip(CLASSES, values)])
        frozen.setflags(write=False)
        object.__setattr__(v, key, frozen)
    object.__setattr__(v, "target_soc", TARGET_SOC.check(v.target_soc, "target_soc"))
    specs: dict[str, Any] = {}
    for key, value in v.specs.items():
        if key in _SPEC_RANGES:
            specs[key] = _SPEC_RANGES[key].check(value, key)
        elif key == "source":
            specs[key] = str(value)
        else:
            raise VpcroError(f"unknown field {shown(key)} in specs (expected "
                             f"{', '.join(_SPEC_RANGES)} or source)")
    object.__setattr__(v, "specs", specs)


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
        Unless ``soc`` is a fraction in [0, 1] (``_checks.SOC``).
    """
    return SOC.check(soc, where)


def _factors(raw: object, where: str, key: str) -> list[Any]:
    """A factor table's values in ``CLASSES`` order (their ranges are the vehicle's check)."""
    if not isinstance(raw, Mapping):
        raise VpcroError(f"{where}: {key} must be a table {{low, average, heavy}}")
    unknown = set(raw) - set(CLASSES)
    if unknown:
        raise VpcroError(f"{where}: {key} has unknown traffic class {shown(sorted(unknown)[0])} "
                         f"(expected {', '.join(CLASSES)})")
    for cls in CLASSES:
        if cls not in raw:
            raise VpcroError(f"{where}: missing conversion factor {key}.{cls}")
    return [raw[cls] for cls in CLASSES]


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
        For a missing, unknown or invalid field, naming it (the ranges are ``Vehicle``'s).
    """
    where = where or f"vehicle {shown(name)}"
    unknown = set(raw) - _FIELDS
    if unknown:
        raise VpcroError(f"{where}: unknown field {shown(sorted(unknown, key=str)[0])}")
    kind = raw.get("kind")
    if kind is None:
        raise VpcroError(f"{where}: missing field 'kind' (one of {', '.join(KINDS)})")
    norm = (kind.strip().lower().replace("_", " ").replace("-", " ").replace("plug in", "plug-in")
            if isinstance(kind, str) else kind)
    if norm not in KINDS:
        raise VpcroError(f"{where}: unknown kind {shown(kind)} (expected one of "
                         f"{', '.join(KINDS)})")
    if "battery_kwh" in raw:  # given, so 0 is a bad capacity, not "no battery"
        BATTERY_KWH.check(raw["battery_kwh"], f"{where}: battery_kwh")
    specs: dict[str, Any] = {key: raw[key] for key in _SPEC_RANGES if key in raw}
    if "source" in raw:
        specs["source"] = str(raw["source"])
    try:
        return Vehicle(
            name=name, kind=norm,
            mi_per_gal=_factors(raw["mi_per_gal"], where, "mi_per_gal") if "mi_per_gal" in raw
            else None,
            mi_per_kwh=_factors(raw["mi_per_kwh"], where, "mi_per_kwh") if "mi_per_kwh" in raw
            else None,
            battery_kwh=raw.get("battery_kwh", 0.0),
            target_soc=raw.get("target_soc", DEFAULT_TARGET_SOC),
            description=str(raw.get("description", "")), specs=specs)
    except _FieldError as exc:
        raise VpcroError(f"{where}: {exc.problem}") from None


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
        key = name.lower() if isinstance(name, str) else None
        if key in self._by_key:
            return self._by_key[key]
        # Look-ups ignore case, so the hint does too; a name far longer than any is no typo.
        names = {k.lower(): k for k in self._by_name}
        close = (difflib.get_close_matches(key, list(names), n=1)
                 if key is not None and len(key) <= 100 else [])
        hint = f"; did you mean {names[close[0]]!r}?" if close else ""
        raise UnknownVehicleError(
            f"unknown vehicle {shown(name)}{hint} (known: {', '.join(self._by_name)})")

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
            spot = f"{where}: vehicle {shown(name)}"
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
    except ValueError as exc:
        # TOMLDecodeError, and the plain ValueError of an integer of over 4,300 digits.
        raise VpcroError(f"{where}: not valid TOML: {exc}") from None
    except RecursionError:
        raise VpcroError(f"{where}: not valid TOML: arrays or tables nested too deeply"
                         ) from None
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
    return load_vehicle_file(path)[0]


def load_vehicle_file(path: str | Path | None) -> tuple[VehicleLibrary, list[str]]:
    """``load_vehicles(path)``, and the names of the vehicles the file defines, in its order.

    Parameters
    ----------
    path
        A vehicle TOML file, or None for the shipped library alone (and no names).

    Returns
    -------
    tuple of VehicleLibrary and list of str

    Raises
    ------
    VpcroError
        As ``load_vehicles``.
    """
    text = resources.files("vpcro").joinpath("data/vehicles.toml").read_text(encoding="utf-8")
    library = VehicleLibrary({}).merged(_read_toml(text, "vehicles.toml"), where="vehicles.toml")
    if path is None:
        return library, []
    text = read_text(path, "vehicle file", max_bytes=MAX_VEHICLE_FILE_BYTES)
    tables = _read_toml(text, str(path))
    return library.merged(tables, where=str(path)), list(tables)


#: The name of a vehicle given by its fields without one.
INLINE_VEHICLE_NAME = "custom"


@lru_cache(maxsize=1)
def default_vehicles() -> VehicleLibrary:
    """The shipped vehicle library, read once.

    Returns
    -------
    VehicleLibrary
    """
    return load_vehicles()


def resolve_vehicle(vehicle: Vehicle | str | Mapping[str, Any],
                    vehicles: VehicleLibrary | None = None) -> Vehicle:
    """The vehicle a query names.

    Parameters
    ----------
    vehicle
        A ``Vehicle``; a library name; or a vehicle's fields in the vehicle file's schema, with
        its ``name`` (default ``INLINE_VEHICLE_NAME``) and optionally a library ``base``.
    vehicles
        The library (the shipped one by default).

    Returns
    -------
    Vehicle

    Raises
    ------
    UnknownVehicleError
        For a name the library does not have.
    InvalidVehicleError
        For fields that do not make a valid vehicle.
    """
    if isinstance(vehicle, Vehicle):
        return vehicle
    library = vehicles if vehicles is not None else default_vehicles()
    if not isinstance(vehicle, Mapping):
        return library[vehicle]
    fields = dict(vehicle)
    name = str(fields.pop("name", INLINE_VEHICLE_NAME))
    try:
        return library.merged({name: fields}, where="vehicle")[name]
    except VpcroError as exc:
        raise InvalidVehicleError(str(exc)) from None
