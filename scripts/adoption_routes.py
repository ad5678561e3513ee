#!/usr/bin/env python
"""How the adoption study's adopters' routes reach SUMO: the split into fixed routes, trips
through their edges (``via``) and SUMO's own trips, on the adopters of one level's first
iteration (their least-cost routes on the shipped classes).

Run from the repository root (needs the ``adoption`` extra)::

    python scripts/adoption_routes.py [--level 100] [--scenario DIR] [--network FILE]
                                      [--routes OUT/levels/100/iter-3] [--osm FILE.osm.pbf]
                                      [--as-before]

``--routes`` reads the adopters' routes from a study's checkpoint of that level (read only)
instead of routing them on the shipped classes.

Prints the split, how many fixed routes needed a way round a turn SUMO forbids or departed on
their street's other direction, and why the rest could not be fixed routes: a turn SUMO's
network forbids with no way round within ``simulate.MAX_DETOUR_M`` (with ``--osm``, the
extract the networks were built from: how many of these turns are OpenStreetMap turn
restrictions), or a road SUMO's network does not have. ``--as-before`` also prints the split
as routes were written before (edges on parallel roads matched as ``vpcro traffic apply``
matches them, no turning on the first street, no way round, every vehicle class's turns).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from vpcro.formats.traffic_data import match_sumo_edges, read_sumo_net  # noqa: E402
from vpcro.study.adoption import (  # noqa: E402
    DEFAULT_SCENARIO,
    AdoptionOptions,
    default_fleet,
    open_study,
)
from vpcro.study.adoption import simulate  # noqa: E402
from vpcro.study.adoption.loop import prepare_study, route_trips  # noqa: E402


def before(study, snet, rows, routes) -> list[str]:
    """Each route's kind as routes were written before (see the module docstring)."""
    net = study.net
    outgoing = {e.getID(): {o.getID() for o in e.getOutgoing()} for e in snet.getEdges()}
    match = match_sumo_edges(snet, net)
    chains = match.segment_edges()
    comp = simulate.edge_components(outgoing)
    whole = np.zeros(net.n_segments, dtype=bool)
    for s, chain in chains.items():
        n = len(net.segment_properties(s).get("osm_node_ids") or ())
        spans = [match.edges[e][2:] for e in chain]
        whole[s] = (spans[0][0] == 0 and spans[-1][1] == n - 1
                    and all(a[1] == b[0] for a, b in zip(spans, spans[1:]))
                    and all(b in outgoing[a] for a, b in zip(chain, chain[1:])))

    def kind(trip, path) -> str:
        head = chains[match.edges[trip.origin_edge][0]]
        tail = chains[match.edges[trip.destination_edge][0]]
        edges = head[head.index(trip.origin_edge):]
        for s in path:
            edges += chains.get(int(s), [])
        edges += tail[:tail.index(trip.destination_edge) + 1]
        apart = [(a, b) for a, b in zip(edges, edges[1:]) if b not in outgoing.get(a, ())]
        if not apart and whole[np.asarray(path, dtype=np.int64)].all():
            return "fixed"
        return "own" if any(comp.get(a, -1) != comp.get(b, -2) for a, b in apart) else "via"
    return [kind(study.trips[int(i)], p) for i, p in zip(rows, routes)]


def restrictions(osm: Path) -> set[tuple[str, str]]:
    """The (from way, via node) of every turn restriction in an OpenStreetMap extract."""
    import osmium

    found: set[tuple[str, str]] = set()

    class Handler(osmium.SimpleHandler):
        def relation(self, r):
            if r.tags.get("type") != "restriction":
                return
            ways = [str(m.ref) for m in r.members if m.role == "from" and m.type == "w"]
            nodes = [str(m.ref) for m in r.members if m.role == "via" and m.type == "n"]
            found.update((w, n) for w in ways for n in nodes)
    Handler().apply_file(str(osm))
    return found


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--level", type=float, default=100.0)
    ap.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO)
    ap.add_argument("--network", type=Path)
    ap.add_argument("--routes", type=Path)
    ap.add_argument("--osm", type=Path)
    ap.add_argument("--as-before", action="store_true")
    args = ap.parse_args()
    t0 = time.perf_counter()
    opts = AdoptionOptions(fleet=default_fleet())
    scenario, net_path, net = open_study(args.scenario, args.network, opts)
    study = prepare_study(net, net_path, scenario, opts)
    rows = study.adopters(args.level)
    if args.routes:
        starts = np.load(args.routes / "route_starts.npy", allow_pickle=False)
        segs = np.load(args.routes / "route_segments.npy", allow_pickle=False)
        if len(starts) != len(rows) + 1:
            sys.exit(f"{args.routes}: {len(starts) - 1} routes, the level has {len(rows)} "
                     f"adopters (another level, seed or fleet?)")
        routes = [segs[a:b] for a, b in zip(starts[:-1], starts[1:])]
        what = f"the routes of {args.routes}"
    else:
        routes = route_trips(study, net, rows, "cost")
        what = "iteration 0 (least-cost routes on the shipped classes)"
    sumo = study.sumo
    made = [sumo.route(study.trips[int(i)], p) for i, p in zip(rows, routes)]
    n = len(made)
    print(f"# Adopters' routes in SUMO: {scenario.name}, level {args.level:g}%, {what}: "
          f"{n} adopters\n")

    def split(kinds) -> str:
        c = Counter(kinds)
        return ", ".join(f"{k} {c[k]} ({100 * c[k] / max(n, 1):.1f}%)"
                         for k in ("fixed", "via", "own"))
    print(f"now:    {split(r.kind for r in made)}")
    fixed = [r for r in made if r.whole]
    print(f"        fixed routes with a way round a turn SUMO forbids: "
          f"{sum(r.detours > 0 for r in fixed)}; departing or arriving on their street's "
          f"other direction: {sum(r.turned > 0 for r in fixed)}")
    if args.as_before:
        print(f"before: {split(before(study, read_sumo_net(scenario.sumo_net), rows, routes))}")
    # Why the rest are not fixed: each joint SUMO does not make, once per route.
    banned = restrictions(args.osm) if args.osm else None
    why: Counter = Counter()
    for r in made:
        if r.kind == "own":
            why["SUMO has no way at all between two of its edges (SUMO's own trip)"] += 1
        if r.kind != "via":
            continue
        reasons = set()
        for a, b in zip(r.edges, r.edges[1:]):
            if b in sumo.outgoing.get(a, ()):
                continue
            ja, jb = sumo.junctions[a], sumo.junctions[b]
            if ja[1] != jb[0]:
                reasons.add("a road SUMO's network does not have (its edges do not meet)")
            else:
                reason = (f"a turn SUMO forbids, no way round within "
                          f"{simulate.MAX_DETOUR_M:g} m")
                if banned is not None:
                    way = a.lstrip("-").split("#")[0]
                    reason += (" (an OpenStreetMap turn restriction)"
                               if (way, ja[1]) in banned
                               else " (no turn restriction in OpenStreetMap)")
                reasons.add(reason)
        why.update(reasons)
    for reason, k in why.most_common():
        print(f"  not fixed: {reason}: {k} routes")
    print(f"\n({time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
