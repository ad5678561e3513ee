"""A SUMO scenario tied to a vpcro network: its description, checked, and its trips.

A scenario folder holds ``scenario.json`` (``format: vpcro-sumo-scenario``, version 1), the SUMO
network and the trips (``<routes>`` of ``<trip id depart from to>``, sorted by ``depart``),
plain or gzipped XML. ``network`` names the vpcro network it was built for and
``network_sha256`` that file's SHA-256: a study refuses a network of another content.
"""

from __future__ import annotations

import gzip
import hashlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..._checks import shown
from ..._errors import VpcroError
from ..._io import file_sha256, read_bytes, read_document
from ...formats.traffic_data import PERIOD_NAME, parse_clock

FORMAT = "vpcro-sumo-scenario"
VERSION = 1
#: The most trips a scenario may hold (the study's work grows with them).
MAX_TRIPS = 2_000_000
#: The largest trips file read, in bytes (gzipped or not).
MAX_TRIPS_BYTES = 512 << 20
#: SUMO options the engine sets itself, which a scenario may not give.
ENGINE_OPTIONS = ("--net-file", "-n", "--route-files", "-r", "--additional-files", "-a",
                  "--begin", "-b", "--end", "-e", "--seed", "--configuration-file", "-c",
                  "--output-prefix")
REQUIRED = {"format": str, "version": int, "name": str, "network": str, "network_sha256": str,
            "sumo_net": str, "trips": str, "begin": str, "end": str, "period": str,
            "bin_minutes": int, "seed": int, "sumo_options": list}


@dataclass(frozen=True)
class Trip:
    """One simulated trip: its id, departure (seconds), SUMO edges and other attributes."""

    id: str
    depart: float
    origin_edge: str
    destination_edge: str
    attributes: tuple[tuple[str, str], ...]  # the rest of the <trip>'s attributes, in order


@dataclass(frozen=True)
class Scenario:
    """A checked scenario folder (see the module docstring).

    ``begin`` and ``end`` are seconds since midnight; ``sumo_options`` SUMO's command-line
    options beyond those the engine sets (``ENGINE_OPTIONS``).
    """

    folder: Path
    name: str
    network: str
    network_sha256: str
    sumo_net: Path
    trips: Path
    begin: int
    end: int
    period: str
    bin_minutes: int
    seed: int
    sumo_version: str
    sumo_options: tuple[str, ...]
    trips_count: int | None
    modelled: bool
    provenance: dict[str, Any]
    digest: str  # SHA-256 of scenario.json

    def to_summary(self, trips: int) -> dict[str, Any]:
        """The scenario as ``summary.json`` names it."""
        return {"name": self.name, "trips": trips, "sumo_version": self.sumo_version,
                "sumo_options": list(self.sumo_options), "begin": _clock(self.begin),
                "end": _clock(self.end)}


def _clock(seconds: int) -> str:
    return f"{seconds // 3600:02d}:{seconds % 3600 // 60:02d}"


def load_scenario(folder: str | Path) -> Scenario:
    """Read and check a scenario folder.

    Parameters
    ----------
    folder
        The folder holding ``scenario.json``.

    Returns
    -------
    Scenario

    Raises
    ------
    VpcroError
        One line for a missing folder or file, a ``scenario.json`` of another format or
        version, a field missing or of the wrong type, times out of order, a bin that does not
        divide the span, or SUMO options the engine sets itself.
    """
    folder = Path(folder)
    where = folder / "scenario.json"
    if not folder.is_dir():
        raise VpcroError(f"{folder}: no such scenario folder")
    if not where.is_file():
        raise VpcroError(f"{folder}: not a SUMO scenario (no scenario.json in it)")
    doc, data = read_document(where, "a vpcro SUMO scenario", FORMAT, VERSION)
    for key, kind in REQUIRED.items():
        value = doc.get(key)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise VpcroError(f"{where}: {key} is missing or not a {kind.__name__}")
    begin = parse_clock(doc["begin"], f"{where}: begin")
    end = parse_clock(doc["end"], f"{where}: end")
    if end <= begin:
        raise VpcroError(f"{where}: end must be after begin")
    if not 1 <= doc["bin_minutes"] <= 1440 or (end - begin) % (60 * doc["bin_minutes"]):
        raise VpcroError(f"{where}: bin_minutes must be 1 to 1440 minutes and divide the span "
                         f"{doc['begin']}-{doc['end']}, got {doc['bin_minutes']}")
    if not PERIOD_NAME.match(doc["period"]):
        raise VpcroError(f"{where}: period must be a period's name, got {shown(doc['period'])}")
    if not 0 <= doc["seed"] < 2 ** 31:
        raise VpcroError(f"{where}: seed must be 0 to 2^31-1, got {doc['seed']}")
    if len(doc["network_sha256"]) != 64:
        raise VpcroError(f"{where}: network_sha256 must be a SHA-256 in hex")
    options = doc["sumo_options"]
    if not all(isinstance(o, str) for o in options):
        raise VpcroError(f"{where}: sumo_options must be a list of strings")
    taken = next((o for o in options if o.split("=")[0] in ENGINE_OPTIONS), None)
    if taken is not None:
        raise VpcroError(f"{where}: sumo_options may not give {taken} (the study sets it)")
    paths = {}
    for key in ("sumo_net", "trips"):
        p = folder / doc[key]
        if Path(doc[key]).is_absolute() or ".." in Path(doc[key]).parts or not p.is_file():
            raise VpcroError(f"{where}: {key} {shown(doc[key])}: no such file in the folder")
        paths[key] = p
    count = doc.get("trips_count")
    if count is not None and (not isinstance(count, int) or isinstance(count, bool)
                              or not 0 < count <= MAX_TRIPS):
        raise VpcroError(f"{where}: trips_count must be 1 to {MAX_TRIPS}, got {shown(count)}")
    return Scenario(
        folder=folder, name=doc["name"], network=doc["network"],
        network_sha256=doc["network_sha256"].lower(), sumo_net=paths["sumo_net"],
        trips=paths["trips"], begin=begin, end=end, period=doc["period"],
        bin_minutes=doc["bin_minutes"], seed=doc["seed"],
        sumo_version=str(doc.get("sumo_version", "")), sumo_options=tuple(options),
        trips_count=count, modelled=bool(doc.get("modelled", True)),
        provenance=doc.get("provenance") if isinstance(doc.get("provenance"), dict) else {},
        digest=hashlib.sha256(data).hexdigest())


def scenario_network(scenario: Scenario, network: str | Path | None = None) -> Path:
    """The network file a scenario is tied to, checked by its SHA-256.

    Parameters
    ----------
    scenario
        The scenario.
    network
        The network given by the user; None for the scenario's own (``network``, looked for in
        the scenario folder, beside it, and among the shipped networks).

    Returns
    -------
    Path

    Raises
    ------
    VpcroError
        When the network is not found, or its SHA-256 is not the scenario's.
    """
    from ...formats.geojson import resolve_network_path

    if network is None:
        candidates = [scenario.folder / scenario.network, scenario.folder.parent / scenario.network]
        found = next((p for p in candidates if p.is_file()), None)
        path = found if found is not None else Path(resolve_network_path(scenario.network))
    else:
        path = Path(resolve_network_path(network))
    if not path.is_file():
        raise VpcroError(f"{path}: no such network file (the scenario {scenario.folder} is tied "
                         f"to {scenario.network})")
    digest = file_sha256(path)
    if digest != scenario.network_sha256:
        raise VpcroError(f"{path}: is not the network the scenario {scenario.folder} was built "
                         f"for (its SHA-256 differs from the scenario's network_sha256)")
    return path


def read_trips(scenario: Scenario) -> tuple[list[Trip], list[ET.Element]]:
    """The scenario's trips, in file order, and the other elements of its route file (vehicle
    types), which the study's route files repeat.

    Raises
    ------
    VpcroError
        For an unreadable file, a trip without id, depart, from or to, a depart outside the
        span, trips out of departure order or too many of them.
    """
    path = scenario.trips
    raw = read_bytes(path, "trips", max_bytes=MAX_TRIPS_BYTES)
    try:
        if raw[:2] == b"\x1f\x8b":
            raw = gzip.decompress(raw)
        root = ET.fromstring(raw)
    except (OSError, EOFError, ET.ParseError) as exc:
        raise VpcroError(f"{path}: not readable trips XML: {exc}") from None
    trips: list[Trip] = []
    others: list[ET.Element] = []
    last = -1.0
    for el in root:
        if el.tag != "trip":
            if el.tag in ("vehicle", "flow", "person", "route"):
                raise VpcroError(f"{path}: a scenario's demand is <trip> elements only, found "
                                 f"<{el.tag}>")
            others.append(el)
            continue
        a = el.attrib
        what = f"{path}: trip {shown(a.get('id', len(trips) + 1))}"
        if not all(a.get(k) for k in ("id", "depart", "from", "to")):
            raise VpcroError(f"{what}: needs id, depart, from and to")
        try:
            depart = float(a["depart"])
        except ValueError:
            raise VpcroError(f"{what}: depart must be seconds, got {shown(a['depart'])}") from None
        if not scenario.begin <= depart < scenario.end:
            raise VpcroError(f"{what}: departs at {depart:g} s, outside the scenario's span")
        if depart < last:
            raise VpcroError(f"{what}: trips must be sorted by depart")
        last = depart
        rest = tuple((k, v) for k, v in a.items() if k not in ("id", "depart", "from", "to"))
        trips.append(Trip(a["id"], depart, a["from"], a["to"], rest))
        if len(trips) > MAX_TRIPS:
            raise VpcroError(f"{path}: more than {MAX_TRIPS} trips")
    if not trips:
        raise VpcroError(f"{path}: no trips")
    if scenario.trips_count is not None and scenario.trips_count != len(trips):
        raise VpcroError(f"{path}: holds {len(trips)} trips, scenario.json says "
                         f"{scenario.trips_count} (a damaged folder)")
    return trips, others
