"""One chunk of the study: some origins to every destination, for every case and strategy.

The study is a sequence of chunks of origins, each computed on its own (in this process, or on a
worker), so that memory is bounded by the chunk and not by the network's pairs. A chunk's trees
are priced by ``study.pricing``, as ``price_trees`` prices them, on ``core.levels``: one
breadth-first pass per tree and set of sums, all values of a pair side by side
(position-major), then put in the chunk's pair order, origin by origin and destination by
destination, as in the pairs dataset.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator, Sequence

import numpy as np

from ..core.costs import segment_toll_usd, tolls_apply
from ..core.levels import Levels
from ..core.network import Network
from ..core.search import Trees, trees
from ..core.traffic import CLASSES
from ..core.vehicles import Prices
from .cases import BASELINES, STRATEGIES, TOLERANCE, Case, reference_cases
from .pricing import SUM_NAMES, energy_figures, level_energy, segment_layers
from .timevalue import MINUTES_COLUMN, LevelSearch, minutes_per_usd

#: About this many pairs per chunk: big enough that the per-chunk steps (a few per tree level)
#: cost little, small enough that a chunk's columns stay in a few hundred MB.
PAIRS_PER_CHUNK = 250_000


def chunk_origins(origins: np.ndarray, n_nodes: int,
                  pairs_per_chunk: int = PAIRS_PER_CHUNK) -> list[np.ndarray]:
    """The study's origins cut into chunks of about ``pairs_per_chunk`` pairs, in order.

    Parameters
    ----------
    origins : numpy.ndarray
        Node indices, ascending.
    n_nodes : int
        The network's nodes (each origin's pairs at most).
    pairs_per_chunk : int
        The target size.

    Returns
    -------
    list of numpy.ndarray
        Consecutive runs of ``origins``; their concatenation is ``origins``.
    """
    per = max(1, pairs_per_chunk // max(1, n_nodes))
    return [origins[i:i + per] for i in range(0, len(origins), per)]


def changed(least: np.ndarray, other: np.ndarray) -> np.ndarray:
    """Whether the least-cost route is strictly cheaper than the other one beyond
    ``cases.TOLERANCE``."""
    return least < other * (1.0 - TOLERANCE)


@dataclass(frozen=True)
class Chunk:
    """What one chunk of origins computed, pair by pair.

    Attributes
    ----------
    origins : numpy.ndarray
        The chunk's origins (node indices).
    origin, destination : numpy.ndarray
        Each pair's nodes (indices), origin by origin, destination by destination; the pairs
        are those of distinct nodes joined by a route.
    routes : dict of str to numpy.ndarray
        The vehicle-independent sums of the shortest-distance and shortest-time routes:
        ``{strategy}_{name}`` for ``name`` in ``pricing.SUM_NAMES``.
    cases : list of dict of str to numpy.ndarray
        Per case (in the study's order): the least-cost route's sums ``cost_{name}`` and
        whether it is the very route of a baseline strategy, ``cost_is_{baseline}``; per
        strategy the route's ``{strategy}_cost_usd``, ``_kwh``, ``_gal`` and ``_feasible`` for
        the case's vehicle; ``changed_vs_{baseline}`` and ``saving_vs_{baseline}_pct``; and
        ``changed_vs_top_soc``; ``timevalue.MINUTES_COLUMN`` and the value-of-time levels'
        columns (``timevalue.LevelSearch.columns``).
    tree_case : list of int
        Per case, the first case with the same least-cost routes (itself, mostly).
    """

    origins: np.ndarray
    origin: np.ndarray
    destination: np.ndarray
    routes: dict[str, np.ndarray]
    cases: list[dict[str, np.ndarray]]
    tree_case: list[int]

    def __len__(self) -> int:
        return len(self.origin)


def same_route(t: Trees, other: Trees) -> np.ndarray:
    """Whether each route of ``t`` is the very route of ``other`` (the same segments), by
    position of ``t.levels``: no node on the way is reached by another segment."""
    lv = t.levels
    differs = lv.seg != other.pred.reshape(-1)[lv.flat]
    return lv.sums(differs.astype(float)) == 0


def route_chunk(net: Network, cases: Sequence[Case], origins: np.ndarray, *,
                prices: Prices = Prices(), values_of_time: Sequence[float] = ()) -> Chunk:
    """Route and price every pair from ``origins`` for every case and strategy.

    Parameters
    ----------
    net : Network
    cases : sequence of Case
    origins : numpy.ndarray
        Node indices.
    prices : Prices
    values_of_time : sequence of float
        Checked value-of-time levels ($/h, ``timevalue.check_values_of_time``): each case's
        columns then also hold ``timevalue.changed_key(v)`` and ``searched_key(v)``.

    Returns
    -------
    Chunk
    """
    (chunk,) = route_chunk_parts(net, cases, origins, prices=prices,
                                 values_of_time=values_of_time)
    return chunk


def route_chunk_parts(net: Network, cases: Sequence[Case], origins: np.ndarray, *,
                      prices: Prices = Prices(), values_of_time: Sequence[float] = (),
                      pairs_per_part: int | None = None) -> Iterator[Chunk]:
    """``route_chunk``'s pairs in consecutive parts of at most ``pairs_per_part`` pairs (one
    part for None), each a ``Chunk`` of the same origins: the chunk's trees are searched and
    priced once, and only a part's columns are made at a time. On a region one origin has
    millions of pairs, and a chunk's columns (about 1.5 kB a pair for the default cases) would
    not fit in memory: its parts, tallied one by one, do.

    Yields
    ------
    Chunk
        The parts in pair order; their concatenation is ``route_chunk``'s chunk.
    """
    origins = np.asarray(origins, dtype=np.int64)
    k, n = len(origins), net.n_nodes
    layers = segment_layers(net)
    static = {s: trees(net, origins, s) for s in BASELINES}
    every_pair = np.sort(static["distance"].levels.flat)
    place = np.empty(k * n, dtype=np.int64)
    place[every_pair] = np.arange(len(every_pair))
    part = [slice(None)]
    size = len(every_pair) if pairs_per_part is None else max(1, int(pairs_per_part))
    whole = size >= len(every_pair)

    gathers: dict[int, np.ndarray] = {}

    def on_pairs(lv: Levels, values: np.ndarray) -> np.ndarray:
        # Every tree of the chunk reaches the same nodes (they search the same graph): each
        # pair's position in the tree's order, once per tree, then a gather of the part's rows
        # per use.
        if id(lv) not in gathers:
            # Each pair's own position (a plug-in hybrid's routes with tolls may pass a node
            # by another route than its own: ``Levels.shown``).
            own = np.arange(len(lv)) if lv.shown is None else np.flatnonzero(lv.shown)
            at = np.empty(len(every_pair), dtype=np.int64)
            at[place[lv.flat[own]]] = own
            gathers[id(lv)] = at
        return np.take(values, gathers[id(lv)][part[0]], axis=0)

    def keep(lv: Levels, values: np.ndarray) -> tuple[Levels, np.ndarray]:
        """What a tree gives, kept for the chunk's parts: by position of its levels, each part
        gathering its pairs (``read``); in one part, its pairs' values (no second copy)."""
        return lv, (on_pairs(lv, values) if whole else values)

    def read(kept: tuple[Levels, np.ndarray]) -> np.ndarray:
        lv, values = kept
        return values if whole else on_pairs(lv, values)

    static_sums = {s: keep(t.levels, t.levels.segment_sums(layers)) for s, t in static.items()}
    top = reference_cases(cases)
    cost_trees: dict[int, Trees] = {}
    same_as: dict[int, int] = {}  # case -> the earlier case with the same least-cost trees

    def least(i: int) -> Trees:
        if i not in cost_trees:
            c = cases[i]
            t = trees(net, origins, "cost", vehicle=c.vehicle, soc=c.soc, prices=prices)
            twin = next((j for j, u in cost_trees.items() if np.array_equal(u.pred, t.pred)
                         and u.labels is None and t.labels is None), None)
            if twin is not None:  # a vehicle's trees are often the same at several SOCs
                same_as[i] = twin
                t = cost_trees[twin]
            cost_trees[i] = t
        return cost_trees[i]

    least_sums: dict[int, tuple[tuple, dict[str, tuple]]] = {}
    energy: dict[tuple, tuple[tuple, tuple]] = {}
    toll = segment_toll_usd(net, prices) if tolls_apply(net, prices) else None
    tolls: dict[int, tuple] = {}

    def tolled(t: Trees) -> np.ndarray | float:
        """The tolls along a tree's routes, on the part's pairs (0 without tolls)."""
        if toll is None:
            return 0.0
        if id(t) not in tolls:
            tolls[id(t)] = keep(t.levels, t.levels.segment_sums(toll))
        return read(tolls[id(t)])

    def priced(i: int, strategy: str, tree_case: int | None = None) -> tuple[np.ndarray, ...]:
        """kWh and gallons of ``strategy``'s routes (a case's least-cost routes when
        ``tree_case`` is given) for case ``i``'s vehicle and SOC, on the part's pairs."""
        c = cases[i]
        v = c.vehicle
        # A powertrain that never switches takes the same energy at any SOC.
        soc_key = c.soc if v.switches_to_gasoline else None
        tree_key = id(least(tree_case)) if tree_case is not None else strategy
        key = (tree_key, v.name, id(v), soc_key)
        if key not in energy:
            t = least(tree_case) if tree_case is not None else static[strategy]
            kwh, gal = level_energy(t.levels, net, v, v.usable_energy_kwh(c.soc))
            energy[key] = (keep(t.levels, kwh), keep(t.levels, gal))
        return read(energy[key][0]), read(energy[key][1])

    level_trees: dict = {}  # the value-of-time levels' trees, shared by the parts
    for start in range(0, len(every_pair), size) if len(every_pair) else [0]:
        part[0] = slice(start, start + size)
        pair_flat = every_pair[part[0]]
        routes: dict[str, np.ndarray] = {}
        for s, t in static.items():
            sums = read(static_sums[s])
            routes.update({f"{s}_{name}": sums[:, j] for j, name in enumerate(SUM_NAMES)})
        levels = LevelSearch(net, origins, prices, on_pairs, pair_flat, routes["time_time_h"],
                             trees=level_trees)
        out_cases: list[dict[str, np.ndarray]] = []
        for i, case in enumerate(cases):
            v = case.vehicle
            usable = v.usable_energy_kwh(case.soc)
            t = least(i)
            j = same_as.get(i, i)
            if j not in least_sums:
                least_sums[j] = (keep(t.levels, t.levels.segment_sums(layers)),
                                 {s: keep(t.levels, same_route(t, static[s]))
                                  for s in BASELINES})
            sums = read(least_sums[j][0])
            same = {s: read(x) for s, x in least_sums[j][1].items()}
            cols: dict[str, np.ndarray] = {f"cost_{name}": sums[:, c] for c, name in
                                           enumerate(SUM_NAMES)}
            cols.update({f"cost_is_{s}": same[s] for s in BASELINES})
            for s in STRATEGIES:
                kwh, gal = priced(i, s, i if s == "cost" else None)
                figures = energy_figures(v, usable, kwh, gal, prices)
                # The energy's cost, then the tolls of the routes beside it (as price_routes
                # adds them), the same for every vehicle.
                cols[f"{s}_cost_usd"] = figures["cost_usd"] + tolled(t if s == "cost"
                                                                     else static[s])
                cols[f"{s}_kwh"], cols[f"{s}_gal"] = kwh, gal
                cols[f"{s}_feasible"] = figures["feasible"]
            best = cols["cost_cost_usd"]
            for other in BASELINES:
                theirs = cols[f"{other}_cost_usd"]
                moved = changed(best, theirs)
                cols[f"changed_vs_{other}"] = moved
                cols[f"saving_vs_{other}_pct"] = np.where(moved,
                                                          100.0 * (theirs - best) / theirs, 0.0)
            ref = top[v.name]
            soc_changed = np.zeros(len(best), dtype=bool)
            if ref != i and cases[ref].soc > case.soc and least(ref) is not t:
                # The reference case's routes priced at this SOC: where they are this case's
                # own routes, none has changed.
                kwh, gal = priced(i, "cost", ref)
                soc_changed = changed(best, prices.cost(kwh, gal) + tolled(least(ref)))
            cols["changed_vs_top_soc"] = soc_changed
            cols[MINUTES_COLUMN] = minutes_per_usd(cols, routes["time_time_h"])
            cols.update(levels.columns(case, cols, values_of_time))
            out_cases.append(cols)
        rows, dests = np.divmod(pair_flat, n)
        yield Chunk(origins, origins[rows], dests, routes, out_cases,
                    [same_as.get(i, i) for i in range(len(cases))])


def wide_pairs(net: Network, cases: Sequence[Case], chunks: Sequence[Chunk]
               ) -> dict[str, np.ndarray]:
    """The pairs of some chunks as one table, one row per pair and case (case by case).

    Parameters
    ----------
    net : Network
    cases : sequence of Case
    chunks : sequence of Chunk
        In origin order.

    Returns
    -------
    dict of str to numpy.ndarray
        ``origin``, ``destination`` (node ids), ``vehicle``, ``soc``, ``case``, then per strategy
        ``{strategy}_distance_mi``, ``_time_h``, ``_cost_usd``, ``_kwh``, ``_gal``,
        ``_feasible``, ``_{class}_mi``, ``_{class}_h``; ``changed_vs_{baseline}``,
        ``saving_vs_{baseline}_pct`` and ``changed_vs_top_soc``.
    """
    ids = np.asarray(net.node_ids, dtype=object)
    if all(isinstance(x, int) for x in net.node_ids):
        ids = np.asarray(net.node_ids, dtype=np.int64)
    origin = np.concatenate([c.origin for c in chunks]) if chunks else np.zeros(0, np.int64)
    dest = np.concatenate([c.destination for c in chunks]) if chunks else np.zeros(0, np.int64)
    m, q = len(origin), len(cases)
    names = [f"{s}_{col}" for s in STRATEGIES
             for col in ("distance_mi", "time_h", "cost_usd", "kwh", "gal", "feasible",
                         *(f"{c}_{u}" for c in CLASSES for u in ("mi", "h")))]
    names += [f"{k}_vs_{o}" + ("_pct" if k == "saving" else "")
              for o in BASELINES for k in ("changed", "saving")] + ["changed_vs_top_soc"]

    def column(name: str, i: int) -> np.ndarray:
        parts = [c.cases[i].get(name, c.routes.get(name)) for c in chunks]
        return np.concatenate(parts) if parts else np.zeros(0)

    pairs: dict[str, np.ndarray] = {
        "origin": np.tile(ids[origin], q), "destination": np.tile(ids[dest], q),
        "vehicle": np.repeat(np.array([c.vehicle.name for c in cases], dtype=object), m),
        "soc": np.repeat(np.array([c.soc for c in cases], dtype=float), m),
        "case": np.repeat(np.array([c.label for c in cases], dtype=object), m),
    }
    for name in names:
        pairs[name] = (np.concatenate([column(name, i) for i in range(q)]) if q
                       else np.zeros(0))
    return pairs
