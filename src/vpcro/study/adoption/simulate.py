"""SUMO for the adoption study: routes along vpcro segments as SUMO edges, a run, its speeds.

A vpcro segment is the chain of SUMO edges between the junctions of its ``osm_node_ids``
(``formats.traffic_data.match_sumo_edges``). An adopter's route is its trip's first edge and the
rest of that edge's segment, every segment of its vpcro route, and its last segment up to its
trip's last edge: a ``<vehicle>`` with that ``<route edges>`` when the edges join up in the SUMO
network, else a ``<trip>`` through them (``via``), which SUMO joins up itself. The other trips
stay ``<trip>``s, routed by SUMO as the scenario's options say.

SUMO is the ``sumo`` binary of ``$SUMO_HOME``, else of the ``eclipse-sumo`` wheel
(``pip install 'vpcro[adoption]'``).
"""

from __future__ import annotations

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


@dataclass
class SumoNetwork:
    """A scenario's SUMO network matched to a vpcro network, to turn routes into SUMO edges
    and SUMO's edge data into segment speeds."""

    net: Network
    path: Path
    match: SumoMatch
    outgoing: dict[str, set[str]]
    #: Each SUMO edge's strongly connected component: one edge reaches another of its own.
    component: dict[str, int]
    chains: dict[int, list[str]] = field(init=False)
    whole: np.ndarray = field(init=False)  # each segment's chain covers it end to end

    def __post_init__(self) -> None:
        self.chains = self.match.segment_edges()
        self.whole = np.zeros(self.net.n_segments, dtype=bool)
        for s, chain in self.chains.items():
            n = len(self.net.segment_properties(s).get("osm_node_ids") or ())
            spans = [self.match.edges[e][2:] for e in chain]
            self.whole[s] = (spans[0][0] == 0 and spans[-1][1] == n - 1 and all(
                a[1] == b[0] for a, b in zip(spans, spans[1:])) and self._joined(chain))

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

    def route_edges(self, trip: Trip, path: Sequence[int]) -> tuple[list[str], bool]:
        """A trip's SUMO edges along a vpcro route between its ends (``ends``).

        Returns
        -------
        tuple of (list of str, bool)
            The edges, and whether they join up in the SUMO network (a whole route) or are
            only the edges to pass through (``via``).
        """
        first = self.match.edges[trip.origin_edge][0]
        last = self.match.edges[trip.destination_edge][0]
        head = self.chains[first]
        tail = self.chains[last]
        edges = head[head.index(trip.origin_edge):]
        for s in path:
            edges += self.chains.get(int(s), [])
        edges += tail[:tail.index(trip.destination_edge) + 1]
        whole = bool(np.all(self.whole[np.asarray(path, dtype=np.int64)])) if len(path) else True
        if whole and self._joined(edges):
            return edges, True
        # Where two edges do not join up (a U-turn SUMO's network has no turnaround for, a turn
        # it does not have), SUMO must find a way from one to the next, which it only surely
        # has when both are in one strongly connected component; else the trip is SUMO's own.
        comp = self.component
        if any(b not in self.outgoing.get(a, ()) and comp.get(a, -1) != comp.get(b, -2)
               for a, b in zip(edges, edges[1:])):
            return [trip.origin_edge, trip.destination_edge], False
        return edges, False


def sumo_network(path: str | Path, net: Network) -> SumoNetwork:
    """Read a SUMO network and match it to ``net`` (see ``SumoNetwork``).

    Raises
    ------
    VpcroError
        As ``formats.traffic_data.read_sumo_net`` and ``match_sumo_edges``.
    """
    snet = read_sumo_net(path)
    outgoing = {e.getID(): {o.getID() for o in e.getOutgoing()} for e in snet.getEdges()}
    return SumoNetwork(net, Path(path), match_sumo_edges(snet, net), outgoing,
                       edge_components(outgoing))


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
