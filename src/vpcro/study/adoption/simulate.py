"""SUMO for the adoption study: routes along vpcro segments as SUMO edges, a run, its speeds.

A vpcro segment is the chain of SUMO edges between the junctions of its ``osm_node_ids``
(``formats.traffic_data.match_sumo_edges``, by OSM way where roads run side by side). An
adopter's route is its trip's first edge and the rest of that edge's segment, every segment of
its vpcro route, and its last segment up to its trip's last edge (turned onto the street's other
direction where the route runs back along it), with SUMO's shortest way round where SUMO's
network forbids a turn (``MAX_DETOUR_M``): a ``<vehicle>`` with that ``<route edges>`` when the
edges join up, else a ``<trip>`` through them (``via``), which SUMO joins up itself
(``SumoNetwork.route``). The other trips stay ``<trip>``s, routed by SUMO as the scenario's
options say.

SUMO is the ``sumo`` binary of ``$SUMO_HOME``, else of the ``eclipse-sumo`` wheel
(``pip install 'vpcro[adoption]'``).
"""

from __future__ import annotations

import heapq
import math
import os
import re
import subprocess
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence
from xml.sax.saxutils import quoteattr

import numpy as np

from ..._errors import VpcroError
from ..._processes import die_with_parent
from ...core.network import Network
from ...formats.traffic_data import (
    Bin,
    SumoMatch,
    match_sumo_edges,
    period_speed,
    read_sumo_edgedata,
    read_sumo_net,
)
from .scenario import Scenario, Trip

#: The file names of a run in its work folder.
ROUTES_FILE = "routes.xml"
ADDITIONAL_FILE = "edgedata.add.xml"
EDGEDATA_FILE = "edgedata.xml"
LOG_FILE = "sumo.log"
#: What a segment no vehicle used in the period is marked with in a run's speeds.
UNUSED = -1.0


def sumo_home() -> Path:
    """Where SUMO is installed: ``$SUMO_HOME`` when it has a ``bin`` folder, else the
    ``eclipse-sumo`` wheel's.

    Raises
    ------
    VpcroError
        When neither is there.
    """
    env = os.environ.get("SUMO_HOME")
    if env and (Path(env) / "bin").is_dir():
        return Path(env)
    try:
        import sumo  # the eclipse-sumo wheel
    except ImportError:
        raise VpcroError("the adoption study needs SUMO: pip install 'vpcro[adoption]' (or set "
                         "SUMO_HOME)") from None
    return Path(sumo.SUMO_HOME)


def sumo_binary(name: str = "sumo") -> str:
    """The path of a SUMO program (``sumo``, ``netconvert``)."""
    path = sumo_home() / "bin" / name
    if not path.exists():
        raise VpcroError(f"SUMO's {name} is not in {path.parent}: pip install "
                         f"'vpcro[adoption]' (or set SUMO_HOME)")
    return str(path)


def sumo_env() -> dict[str, str]:
    """The environment SUMO runs in: this one with ``SUMO_HOME`` set."""
    return {**os.environ, "SUMO_HOME": str(sumo_home())}


def installed_version() -> str:
    """The version ``sumo --version`` reports (empty when it says none)."""
    try:
        out = subprocess.run([sumo_binary(), "--version"], capture_output=True, text=True,
                             env=sumo_env(), timeout=60, check=False).stdout
    except (OSError, subprocess.TimeoutExpired):
        return ""
    m = re.search(r"Eclipse SUMO sumo (?:Version )?v?(\S+)", out)
    return m.group(1) if m else ""


#: The longest way round (metres of SUMO edges, both ends' edges not counted) put between two
#: edges of a route that SUMO's network does not join directly: a turn it forbids, a stretch of
#: road it split or joined differently. About a block: what a driver does at such a junction;
#: a longer one would be SUMO's route, not vpcro's, so the route goes as a trip through its
#: edges instead (``via``).
MAX_DETOUR_M = 400.0
#: The SUMO vehicle class adopters drive as (the scenario's trips are passenger cars).
VEHICLE_CLASS = "passenger"


@dataclass
class SumoRoute:
    """An adopter's route in SUMO's edges (``SumoNetwork.route``).

    Attributes
    ----------
    edges
        The edges to drive, in order.
    whole
        Whether they join up in SUMO's network (a fixed route); else they are only the edges
        to pass through (``via``), or, when SUMO may have no way between two of them, only the
        trip's own first and last edge (SUMO's own route).
    kind
        ``"fixed"``, ``"via"`` or ``"own"``.
    detours
        How many ways round (``MAX_DETOUR_M``) joined two of vpcro's edges.
    turned
        How many of the route's ends turn back on the trip's first or last edge's street: the
        vehicle departs (arrives) on its other direction instead of driving to the next
        junction and back.
    """

    edges: list[str]
    kind: str
    detours: int = 0
    turned: int = 0

    @property
    def whole(self) -> bool:
        return self.kind == "fixed"


@dataclass
class SumoNetwork:
    """A scenario's SUMO network matched to a vpcro network, to turn routes into SUMO edges
    and SUMO's edge data into segment speeds."""

    net: Network
    path: Path
    match: SumoMatch
    #: Each edge's successors a passenger car may turn to.
    outgoing: dict[str, set[str]]
    #: Each SUMO edge's strongly connected component: one edge reaches another of its own.
    component: dict[str, int]
    #: Each edge's length (m) and its from- and to-junction.
    length: dict[str, float] = field(default_factory=dict)
    junctions: dict[str, tuple[str, str]] = field(default_factory=dict)
    chains: dict[int, list[str]] = field(init=False)
    _detours: dict[tuple[str, str], list[str] | None] = field(init=False, repr=False)
    _reach: dict[str, frozenset[str]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.chains = self.match.segment_edges()
        self._detours, self._reach = {}, {}

    def _joined(self, edges: Sequence[str]) -> bool:
        return all(b in self.outgoing.get(a, ()) for a, b in zip(edges, edges[1:]))

    def ends(self, trip: Trip) -> tuple[int, int] | None:
        """The vpcro nodes a trip's route runs between: the end of its first edge's segment
        and the start of its last edge's; None when an edge is on no segment, or both are on
        one."""
        a = self.match.edges.get(trip.origin_edge)
        b = self.match.edges.get(trip.destination_edge)
        if a is None or b is None or a[0] == b[0]:
            return None
        return int(self.net.head[a[0]]), int(self.net.tail[b[0]])

    def detour(self, a: str, b: str) -> list[str] | None:
        """The shortest way from edge ``a`` to edge ``b`` in SUMO's network (the edges
        between, none when ``b`` follows ``a``), if it is at most ``MAX_DETOUR_M`` long;
        else None. Work is bounded by the edges within that distance of ``a``."""
        key = (a, b)
        if key not in self._detours:
            self._detours[key] = self._search(a, b)
        return self._detours[key]

    def _search(self, a: str, b: str) -> list[str] | None:
        if b in self.outgoing.get(a, ()):
            return []
        best = {a: 0.0}
        before: dict[str, str] = {}
        heap = [(0.0, a)]
        while heap:
            d, e = heapq.heappop(heap)
            if d > best.get(e, math.inf):
                continue
            if e != a and b in self.outgoing.get(e, ()):
                way = [e]
                while way[-1] in before:
                    way.append(before[way[-1]])
                return way[-2::-1]  # from a's successor to e (a itself left out)
            for f in sorted(self.outgoing.get(e, ())):
                df = d + self.length.get(f, math.inf)
                if df <= MAX_DETOUR_M and df < best.get(f, math.inf):
                    best[f], before[f] = df, e
                    heapq.heappush(heap, (df, f))
        return None

    def _reverse_in(self, edge: str, chain: Sequence[str]) -> int | None:
        """Where ``chain`` has the other direction of ``edge``'s street, if it does."""
        a, b = self.junctions.get(edge, ("", ""))
        return next((k for k, e in enumerate(chain) if self.junctions.get(e) == (b, a)), None)

    def route(self, trip: Trip, path: Sequence[int]) -> SumoRoute:
        """A trip's SUMO edges along a vpcro route between its ends (``ends``).

        The route is its first edge and the rest of that edge's segment, each segment's
        chain of edges, and its last segment up to its last edge; where the route's first
        segment runs back along the trip's first edge's street (the destination lies behind),
        the vehicle departs on that street's other direction instead (and arrives so at the
        other end). Where SUMO's network does not join two consecutive edges, the shortest
        way round within ``MAX_DETOUR_M`` joins them. When two are still not joined (a turn
        SUMO forbids with no way round near: mostly OpenStreetMap turn restrictions, which
        vpcro's network does not have) the route is a trip through its edges (``via``: SUMO
        finds its own way between those two), or SUMO's own trip when SUMO has no way from
        the one to the other at all.
        """
        first = self.match.edges[trip.origin_edge][0]
        last = self.match.edges[trip.destination_edge][0]
        head, tail = self.chains[first], self.chains[last]
        parts = [self.chains.get(int(s), []) for s in path]
        turned = 0
        begin = self._reverse_in(trip.origin_edge, parts[0]) if parts else None
        if begin is not None:
            parts[0], turned = parts[0][begin:], 1
        else:
            parts.insert(0, head[head.index(trip.origin_edge):])
        stop = self._reverse_in(trip.destination_edge, parts[-1]) if len(parts) > 1 else None
        if stop is not None:
            parts[-1], turned = parts[-1][:stop + 1], turned + 1
        else:
            parts.append(tail[:tail.index(trip.destination_edge) + 1])
        edges = [e for part in parts for e in part]
        joined, detours, missing = edges[:1], 0, []
        out = self.outgoing
        for a, b in zip(edges, edges[1:]):
            if b in out.get(a, ()):
                joined.append(b)
                continue
            way = self.detour(a, b)
            if way is None:
                missing.append((a, b))
            elif way:
                detours += 1
            joined += (way or []) + [b]
        if not missing:
            return SumoRoute(joined, "fixed", detours, turned)
        if not all(self.reaches(a, b) for a, b in missing):
            return SumoRoute([trip.origin_edge, trip.destination_edge], "own", detours, 0)
        return SumoRoute(joined, "via", detours, turned)

    def reaches(self, a: str, b: str) -> bool:
        """Whether SUMO's network has any way from edge ``a`` to edge ``b`` (at once when both
        are in one strongly connected component; else from the edges ``a`` reaches, found
        once per ``a``)."""
        if self.component.get(a, -1) == self.component.get(b, -2):
            return True
        if a not in self._reach:
            seen, todo = {a}, [a]
            while todo:
                for f in self.outgoing.get(todo.pop(), ()):
                    if f not in seen:
                        seen.add(f)
                        todo.append(f)
            self._reach[a] = frozenset(seen)
        return b in self._reach[a]

    def route_edges(self, trip: Trip, path: Sequence[int]) -> tuple[list[str], bool]:
        """``route``'s edges, and whether they are a whole (fixed) route."""
        r = self.route(trip, path)
        return r.edges, r.whole


def sumo_network(path: str | Path, net: Network) -> SumoNetwork:
    """Read a SUMO network and match it to ``net`` (see ``SumoNetwork``); edges are matched
    to segments by their OSM ways where roads run side by side
    (``match_sumo_edges(..., by_way=True)``).

    Raises
    ------
    VpcroError
        As ``formats.traffic_data.read_sumo_net`` and ``match_sumo_edges``.
    """
    snet = read_sumo_net(path)
    outgoing = {e.getID(): {o.getID() for o in e.getAllowedOutgoing(VEHICLE_CLASS)}
                for e in snet.getEdges()}
    return SumoNetwork(net, Path(path), match_sumo_edges(snet, net, by_way=True), outgoing,
                       edge_components(outgoing),
                       {e.getID(): e.getLength() for e in snet.getEdges()},
                       {e.getID(): (e.getFromNode().getID(), e.getToNode().getID())
                        for e in snet.getEdges()})


def edge_components(outgoing: dict[str, set[str]]) -> dict[str, int]:
    """Each edge's strongly connected component in the graph of edges (``outgoing``: an
    edge's successors)."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    index = {e: i for i, e in enumerate(outgoing)}
    rows = [index[a] for a, bs in outgoing.items() for b in bs if b in index]
    cols = [index[b] for bs in outgoing.values() for b in bs if b in index]
    n = len(index)
    graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    _, labels = connected_components(graph, directed=True, connection="strong")
    return {e: int(labels[i]) for e, i in index.items()}



def _attributes(pairs: Sequence[tuple[str, Any]]) -> str:
    return "".join(f" {k}={quoteattr(str(v))}" for k, v in pairs)


def write_routes(path: Path, trips: Sequence[Trip], others: Sequence[ET.Element],
                 routes: dict[int, tuple[list[str], bool]]) -> None:
    """Write a SUMO route file: the scenario's other elements (vehicle types), then every trip
    in order, an adopter (``routes``: trip index -> edges and whether they are whole) as a
    ``<vehicle>`` with its route or a ``<trip>`` through its edges.
    """
    with open(path, "w", encoding="utf-8") as fh:
        fh.write('<?xml version="1.0" encoding="UTF-8"?>\n<routes>\n')
        for el in others:
            fh.write(ET.tostring(el, encoding="unicode").strip() + "\n")
        for i, t in enumerate(trips):
            base = [("id", t.id), ("depart", f"{t.depart:.2f}")]
            fixed = routes.get(i)
            if fixed is None:
                attrs = base + [("from", t.origin_edge), ("to", t.destination_edge),
                                *t.attributes]
                fh.write(f"  <trip{_attributes(attrs)}/>\n")
                continue
            edges, whole = fixed
            rest = [(k, v) for k, v in t.attributes if k != "via"]
            if whole:
                fh.write(f"  <vehicle{_attributes(base + rest)}>"
                         f"<route edges={quoteattr(' '.join(edges))}/></vehicle>\n")
            else:
                attrs = base + [("from", edges[0]), ("to", edges[-1]),
                                ("via", " ".join(edges[1:-1])), *rest]
                fh.write(f"  <trip{_attributes([a for a in attrs if a[1] != ''])}/>\n")
        fh.write("</routes>\n")


def run_sumo(scenario: Scenario, workdir: Path, *, seed: int) -> Path:
    """Run SUMO on ``workdir/ROUTES_FILE`` over the scenario's span, writing its edge data
    (the mean speed per edge and bin) in ``workdir``.

    Returns
    -------
    Path
        The edge data file.

    Raises
    ------
    VpcroError
        When SUMO is missing or fails (its log's last line).
    """
    bin_s = 60 * scenario.bin_minutes
    (workdir / ADDITIONAL_FILE).write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n<additional>\n'
        f'  <edgeData id="adoption" period="{bin_s}" begin="{scenario.begin}" '
        f'end="{scenario.end}" file="{EDGEDATA_FILE}" excludeEmpty="true" '
        f'withInternal="false"/>\n</additional>\n', encoding="utf-8")
    cmd = [sumo_binary(), "--net-file", str(scenario.sumo_net.resolve()),
           "--route-files", ROUTES_FILE, "--additional-files", ADDITIONAL_FILE,
           "--begin", str(scenario.begin), "--end", str(scenario.end), "--seed", str(seed),
           "--no-step-log", "true", *scenario.sumo_options]
    with open(workdir / LOG_FILE, "w", encoding="utf-8") as log:
        # SUMO ends with the study: a killed run leaves no simulation running on.
        parent = os.getpid()
        proc = subprocess.run(cmd, cwd=workdir, stdout=log, stderr=subprocess.STDOUT,
                              env=sumo_env(), check=False,
                              preexec_fn=lambda: die_with_parent(parent))
    if proc.returncode != 0 or not (workdir / EDGEDATA_FILE).is_file():
        lines = [x for x in (workdir / LOG_FILE).read_text(errors="replace").splitlines()
                 if x.strip()]
        said = next((x for x in reversed(lines) if "Error" in x), lines[-1] if lines else "")
        raise VpcroError(f"SUMO failed on the scenario {scenario.folder} (exit "
                         f"{proc.returncode}): {said.strip()}")
    return workdir / EDGEDATA_FILE


def segment_speeds(edgedata: Path, sumo: SumoNetwork, period: Bin) -> np.ndarray:
    """Each segment's simulated speed in a period (km/h), as the shipped periods' are read:
    the mean of its bins' speeds weighted by sampled seconds; ``UNUSED`` where no vehicle was
    on it."""
    obs = read_sumo_edgedata(edgedata, sumo.path, sumo.net, match=sumo.match)
    speeds = np.full(sumo.net.n_segments, UNUSED)
    for s, entries in obs.by_segment.items():
        v = period_speed(entries, period)
        if v is not None:
            speeds[s] = v
    return speeds
