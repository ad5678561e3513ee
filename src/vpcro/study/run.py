"""The VPCRO study (the paper's Section 4) on any network: every origin-destination pair, every
vehicle and strategy, from one-to-all trees priced with vectorised code.

Definitions (also written into the summary and the report):

- A pair's least-cost route is *changed* against another strategy's route when it is strictly
  cheaper for the vehicle: ``cost_least < cost_other * (1 - 1e-9)``; ties never count.
- The *saving* is ``(cost_other - cost_least) / cost_other``; averages and maxima are over the
  changed pairs, as in the paper.
- Traffic shares are those of the mean route: the mean miles (hours) per class over the mean
  miles (hours), per strategy.
- SOC study: a pair's least-cost route *changes* at a lower SOC when the route that is least
  cost at the highest SOC costs strictly more at the lower SOC than that SOC's least-cost route.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from .._errors import VpcroError
from ..core.network import Network
from ..core.routes import price_trees, tree_sums
from ..core.search import Trees, trees
from ..core.traffic import CLASSES
from ..core.vehicles import Prices
from .cases import BASELINES, STRATEGIES, Case, reference_cases
from .metrics import battery_reach, summarize
from .results import StudyResult
from .samples import pick_samples

REL_TOL = 1e-9


def pick_origins(net: Network, count: int | None, seed: int | None) -> np.ndarray:
    """The study's origins: every node, or a seeded sample of them.

    Parameters
    ----------
    net : Network
        The study's network.
    count : int or None
        How many origins to draw without replacement; None for every node.
    seed : int or None
        The seed of the draw.

    Returns
    -------
    numpy.ndarray
        Node indices, ascending.

    Raises
    ------
    VpcroError
        When ``count`` is below 1 or above the number of nodes, or ``seed`` is negative.
    """
    if seed is not None and seed < 0:  # numpy's seeds are non-negative
        raise VpcroError(f"--seed must be a whole number of 0 or more, got {seed}")
    if count is None:
        return np.arange(net.n_nodes)
    if count < 1:
        raise VpcroError(f"--origins must be at least 1, got {count}")
    if count > net.n_nodes:
        raise VpcroError(f"--origins {count} is more than the network's {net.n_nodes} nodes")
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(net.n_nodes, size=count, replace=False))


def _changed(least: np.ndarray, other: np.ndarray) -> np.ndarray:
    return least < other * (1.0 - REL_TOL)


def run_study(net: Network, cases: Sequence[Case], *, prices: Prices = Prices(),
              origins: np.ndarray | None = None, seed: int | None = None,
              progress: Callable[[str], None] | None = None) -> StudyResult:
    """Route every pair from ``origins`` for every case and strategy, and sum it all up.

    Parameters
    ----------
    net : Network
        The network.
    cases : sequence of Case
        The vehicles and states of charge (``make_cases``).
    prices : Prices
        Energy prices.
    origins : numpy.ndarray, optional
        Node indices of the origins (``pick_origins``); every node by default.
    seed : int, optional
        The seed ``origins`` were drawn with, recorded in the summary when they are a sample.
    progress : callable, optional
        Called with each case's label before it is routed.

    Returns
    -------
    StudyResult
        The pairs (one row per pair of distinct nodes with a route, per case), the summary,
        each plug-in case's battery reach and the report's map trips.
    """
    origins = np.arange(net.n_nodes) if origins is None else np.asarray(origins)
    k, n = len(origins), net.n_nodes
    static = {s: trees(net, origins, s) for s in BASELINES}
    common = {s: tree_sums(t) for s, t in static.items()}
    pair = (np.arange(n)[None, :] != origins[:, None]) & np.isfinite(static["distance"].value)
    rows, dests = np.nonzero(pair)
    flat = np.flatnonzero(pair)  # rows * n + dests, the pairs' places in the (k, n) arrays
    m, q = len(rows), len(cases)

    top = reference_cases(cases)
    several = {c.vehicle.name for i, c in enumerate(cases) if top[c.vehicle.name] != i}
    cost_trees: list[Trees | None] = [None] * q
    top_priced: dict[int, dict[str, np.ndarray]] = {}

    def least(i: int) -> Trees:
        if cost_trees[i] is None:
            c = cases[i]
            cost_trees[i] = trees(net, origins, "cost", vehicle=c.vehicle, soc=c.soc,
                                  prices=prices)
        return cost_trees[i]

    # Tree sums (distances, times) of the cost trees priced so far, by predecessor array: a
    # vehicle's trees are often the same at several SOCs (all-electric routes).
    tree_sums_by_pred: list[tuple[np.ndarray, dict[str, np.ndarray]]] = []

    def priced_least(i: int) -> dict[str, np.ndarray]:
        if i in top_priced:
            return top_priced[i]
        c, t = cases[i], least(i)
        same = next((s for p, s in tree_sums_by_pred if np.array_equal(p, t.pred)), None)
        out = price_trees(t, c.vehicle, soc=c.soc, prices=prices, common=same)
        if same is None:
            tree_sums_by_pred.append((t.pred, {key: out[key] for key in common["distance"]}))
        if c.vehicle.name in several and top[c.vehicle.name] == i:
            top_priced[i] = out  # kept for re-pricing its routes at the vehicle's other SOCs
        return out

    # The pair columns, filled case by case (block i holds case i's m pairs).
    names: list[tuple[str, str, str]] = []  # (column, strategy, key in the priced arrays)
    for s in STRATEGIES:
        names += [(f"{s}_{col}", s, key) for col, key in (
            ("distance_mi", "distance_mi"), ("time_h", "time_h"), ("cost_usd", "cost_usd"),
            ("kwh", "electricity_kwh"), ("gal", "gasoline_gal"), ("feasible", "feasible"))]
        for c in CLASSES:
            names += [(f"{s}_{c}_mi", s, f"{c}_mi"), (f"{s}_{c}_h", s, f"{c}_h")]
    columns = {col: np.empty(q * m, dtype=bool if key == "feasible" else float)
               for col, _, key in names}
    for other in BASELINES:
        columns[f"changed_vs_{other}"] = np.empty(q * m, dtype=bool)
        columns[f"saving_vs_{other}_pct"] = np.empty(q * m)
    columns["changed_vs_top_soc"] = np.zeros(q * m, dtype=bool)

    def gather(values: np.ndarray, out: np.ndarray) -> None:
        np.take(values.reshape(-1), flat, out=out, mode="clip")  # every index is valid

    for i, case in enumerate(cases):
        if progress:
            progress(case.label)
        v, soc = case.vehicle, case.soc
        block = slice(i * m, (i + 1) * m)
        priced = {s: price_trees(static[s], v, soc=soc, prices=prices, common=common[s])
                  for s in static}
        priced["cost"] = priced_least(i)
        for col, s, key in names:
            gather(priced[s][key], columns[col][block])
        del priced
        best = columns["cost_cost_usd"][block]
        for other in BASELINES:
            theirs = columns[f"{other}_cost_usd"][block]
            changed = _changed(best, theirs)
            columns[f"changed_vs_{other}"][block] = changed
            columns[f"saving_vs_{other}_pct"][block] = np.where(
                changed, 100.0 * (theirs - best) / theirs, 0.0)
        ref = top[v.name]
        if ref != i and not np.array_equal(least(ref).pred, least(i).pred):
            # The reference case's routes, priced at this SOC (their distances and times are
            # the same at every SOC, so the reference's sums are reused). Where the routes are
            # the reference's own, none has changed and the column stays False.
            at_this_soc = price_trees(least(ref), v, soc=soc, prices=prices,
                                      common=priced_least(ref))["cost_usd"]
            theirs = np.empty(m)
            gather(at_this_soc, theirs)
            columns["changed_vs_top_soc"][block] = _changed(best, theirs) & (
                soc < cases[ref].soc)

    ids = np.asarray(net.node_ids, dtype=object)
    if all(isinstance(x, int) for x in net.node_ids):
        ids = np.asarray(net.node_ids, dtype=np.int64)
    pairs: dict[str, np.ndarray] = {
        "origin": np.tile(ids[origins[rows]], q),
        "destination": np.tile(ids[dests], q),
        "vehicle": np.repeat(np.array([c.vehicle.name for c in cases], dtype=object), m),
        "soc": np.repeat(np.array([c.soc for c in cases]), m),
        "case": np.repeat(np.array([c.label for c in cases], dtype=object), m),
    }
    pairs.update(columns)
    summary = summarize(pairs, cases, net=net, prices=prices, origins=k, sampled=k < n,
                        seed=seed if k < n else None)
    result = StudyResult(net=net, cases=list(cases), prices=prices, origins=origins,
                         pairs=pairs, summary=summary, reach=battery_reach(pairs, cases))
    result.samples.update(pick_samples(result, static, [least(i) for i in range(q)],
                                       rows=rows, dests=dests))
    return result
