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

from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from .._errors import VpcroError
from ..core.network import Network
from ..core.routes import price_route, price_trees, tree_sums
from ..core.search import Trees, trees
from ..core.traffic import CLASSES
from ..core.vehicles import Prices, Vehicle, check_soc
from .results import PAPER, STRATEGIES, Case, Sample, StudyResult

DEFAULT_VEHICLES = ("CV", "HEV", "PHEV20", "PHEV40", "PHEV60", "BEV100")
DEFAULT_SOCS = (0.9, 0.6, 0.4)
DEFAULT_SOC_VEHICLES = ("PHEV20",)
REL_TOL = 1e-9

DEFINITIONS = {
    "changed": "the least-cost route is strictly cheaper for the vehicle than the other "
               "strategy's route (cost_least < cost_other * (1 - 1e-9)); ties never count",
    "saving": "(cost_other - cost_least) / cost_other, in percent; averages and maxima are over "
              "changed pairs only, as in the paper",
    "pairs": "every ordered origin-destination pair of distinct nodes (origins sampled with a "
             "seed when --origins is given); every pair is routed by all three strategies",
    "traffic_shares": "the mean route's composition: mean miles (hours) in each traffic class "
                      "over mean miles (hours), per strategy",
    "soc_changed": "the route that is least cost at the highest SOC costs strictly more at the "
                   "lower SOC than the lower SOC's least-cost route",
    "cost": "electricity and gasoline at the given prices, by the model of docs/model.md "
            "(plug-in hybrids use the battery first; battery electric routes beyond the usable "
            "energy are priced and counted as infeasible)",
}


def make_cases(vehicles: Sequence[Vehicle], socs: Sequence[float] = DEFAULT_SOCS,
               soc_vehicles: Iterable[str] = DEFAULT_SOC_VEHICLES) -> list[Case]:
    """The study's cases: each vehicle at the highest SOC, the SOC vehicles at every SOC."""
    socs = [check_soc(s, where="--socs") for s in socs]
    if not socs:
        raise VpcroError("--socs needs at least one state of charge")
    if len(set(socs)) != len(socs):
        raise VpcroError(f"--socs has a repeated value: {socs}")
    names = {v.name.lower() for v in vehicles}
    if len(names) != len(vehicles):
        raise VpcroError(f"--vehicles names a vehicle twice: {[v.name for v in vehicles]}")
    wanted = {s.lower() for s in soc_vehicles}
    missing = sorted(wanted - names)
    if missing:
        raise VpcroError(f"--soc-vehicles names {missing[0]!r}, which is not among the study's "
                         f"vehicles")
    top = max(socs)
    cases = []
    for v in vehicles:
        for soc in (sorted(socs, reverse=True) if v.name.lower() in wanted else [top]):
            cases.append(Case(v, soc))
    labels = [c.label for c in cases]
    if len(set(labels)) != len(labels):  # the label is a case's name in the pairs file
        raise VpcroError(f"--socs {socs} are too close to tell apart in the case labels")
    return cases


def pick_origins(net: Network, count: int | None, seed: int | None) -> np.ndarray:
    """All node indices, or ``count`` of them drawn without replacement with ``seed``."""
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
    """Route every pair from ``origins`` (all nodes by default) for every case and strategy."""
    origins = np.arange(net.n_nodes) if origins is None else np.asarray(origins)
    k, n = len(origins), net.n_nodes
    static = {s: trees(net, origins, s) for s in ("distance", "time")}
    common = {s: tree_sums(t) for s, t in static.items()}
    pair = (np.arange(n)[None, :] != origins[:, None]) & np.isfinite(static["distance"].value)
    rows, dests = np.nonzero(pair)
    flat = np.flatnonzero(pair)  # rows * n + dests, the pairs' places in the (k, n) arrays
    m, q = len(rows), len(cases)

    # Each vehicle's reference case for the SOC study: its highest SOC, wherever it is listed.
    top: dict[str, int] = {}
    for i, case in enumerate(cases):
        j = top.get(case.vehicle.name)
        if j is None or case.soc > cases[j].soc:
            top[case.vehicle.name] = i
    several = {c.vehicle.name for i, c in enumerate(cases) if top[c.vehicle.name] != i}
    cost_trees: list[Trees | None] = [None] * q
    top_priced: dict[int, dict[str, np.ndarray]] = {}

    def least(i: int) -> Trees:
        if cost_trees[i] is None:
            c = cases[i]
            cost_trees[i] = trees(net, origins, "cost", c.vehicle, c.soc, prices)
        return cost_trees[i]

    # Tree sums (distances, times) of the cost trees priced so far, by predecessor array: a
    # vehicle's trees are often the same at several SOCs (all-electric routes).
    tree_sums_by_pred: list[tuple[np.ndarray, dict[str, np.ndarray]]] = []

    def priced_least(i: int) -> dict[str, np.ndarray]:
        if i in top_priced:
            return top_priced[i]
        c, t = cases[i], least(i)
        same = next((s for p, s in tree_sums_by_pred if np.array_equal(p, t.pred)), None)
        out = price_trees(t, c.vehicle, c.soc, prices, common=same)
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
    for other in ("distance", "time"):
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
        priced = {s: price_trees(static[s], v, soc, prices, common=common[s]) for s in static}
        priced["cost"] = priced_least(i)
        for col, s, key in names:
            gather(priced[s][key], columns[col][block])
        del priced
        best = columns["cost_cost_usd"][block]
        for other in ("distance", "time"):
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
            at_this_soc = price_trees(least(ref), v, soc, prices,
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
                         pairs=pairs, summary=summary)
    result.samples.update(_samples(result, static, [least(i) for i in range(q)], rows, dests))
    return result


def _soc_key(soc: float) -> str:
    """A SOC as a summary key: ``0.9`` -> ``"0.9"``, and never two SOCs under one key."""
    short = f"{soc:g}"
    return short if float(short) == soc else repr(float(soc))


def _case_rows(labels: np.ndarray,
               cases: Sequence[Case]) -> list[tuple[slice | np.ndarray, int]]:
    """Each case's rows of the pairs (by its label) and their number: a slice (a view, no
    copies) when they are one run, as ``run_study`` writes them, else their indices."""
    labels = np.asarray(labels)
    starts = (np.flatnonzero(np.concatenate(([True], labels[1:] != labels[:-1])))
              if len(labels) else np.zeros(0, dtype=np.int64))
    ends = np.append(starts[1:], len(labels))
    runs: dict[Any, list[tuple[int, int]]] = {}
    for s, e in zip(starts.tolist(), ends.tolist()):
        runs.setdefault(labels[s], []).append((s, e))
    out: list[tuple[slice | np.ndarray, int]] = []
    for case in cases:
        mine = runs.get(case.label, [])
        if len(mine) == 1:
            out.append((slice(*mine[0]), mine[0][1] - mine[0][0]))
        else:
            idx = np.concatenate([np.arange(s, e) for s, e in mine] or [np.zeros(0, int)])
            out.append((idx, len(idx)))
    return out


def _mean(values: np.ndarray) -> float:
    return float(values.mean()) if len(values) else 0.0


def _metrics(pairs: dict[str, np.ndarray], rows: slice | np.ndarray, count: int,
             label: str) -> dict[str, Any]:
    out: dict[str, Any] = {"label": label, "pairs": count}
    for other, key in (("distance", "vs_shortest_distance"), ("time", "vs_shortest_time")):
        changed = pairs[f"changed_vs_{other}"][rows]
        saving = pairs[f"saving_vs_{other}_pct"][rows][changed]
        out[key] = {"changed_pct": 100.0 * _mean(changed),
                    "changed_pairs": int(changed.sum()),
                    "avg_saving_pct": _mean(saving),
                    "max_saving_pct": float(saving.max()) if len(saving) else 0.0}
    shares: dict[str, dict[str, dict[str, float]]] = {"distance": {}, "time": {}}
    for s in STRATEGIES:
        for dim, unit in (("distance", "mi"), ("time", "h")):
            total = _mean(pairs[f"{s}_{'distance_mi' if unit == 'mi' else 'time_h'}"][rows])
            shares[dim][s] = {c: _mean(pairs[f"{s}_{c}_{unit}"][rows]) / total
                              if total else 0.0 for c in CLASSES}
    out["traffic_shares"] = shares
    for key, col in (("mean_distance_mi", "distance_mi"), ("mean_time_h", "time_h"),
                     ("mean_cost_usd", "cost_usd")):
        out[key] = {s: _mean(pairs[f"{s}_{col}"][rows]) for s in STRATEGIES}
    out["infeasible_pct"] = {s: 100.0 * _mean(~pairs[f"{s}_feasible"][rows])
                             for s in STRATEGIES}
    return out


def summarize(pairs: dict[str, np.ndarray], cases: Sequence[Case], *, net: Network,
              prices: Prices, origins: int, sampled: bool, seed: int | None) -> dict[str, Any]:
    """``summary.json``: every figure of the study, recomputable from ``pairs``."""
    meta = net.metadata
    vehicles: dict[str, Any] = {}
    soc_study: dict[str, Any] = {}
    selected = _case_rows(pairs["case"], cases)  # per case: its rows and their number
    for case, (rows, count) in zip(cases, selected):
        entry = vehicles.setdefault(case.vehicle.name, {"soc": {}})
        entry["soc"][_soc_key(case.soc)] = _metrics(pairs, rows, count, case.label)
    for name in vehicles:
        mine = sorted((i for i, c in enumerate(cases) if c.vehicle.name == name),
                      key=lambda i: -cases[i].soc)
        if len(mine) > 1:
            soc_study[name] = {"reference_soc": cases[mine[0]].soc, "changed_pct": {
                _soc_key(cases[i].soc): 100.0 * _mean(pairs["changed_vs_top_soc"][selected[i][0]])
                for i in mine[1:]}}
    return {
        "network": {"name": meta.get("name", Path(net.source).name),
                    "file": Path(net.source).name, "source": meta.get("source", net.source),
                    "nodes": net.n_nodes, "segments": net.n_segments,
                    "road_mi": float(net.length_mi.sum()),
                    **{k: meta[k] for k in ("attribution", "licence", "traffic") if k in meta}},
        "prices": {"electricity_usd_per_kwh": prices.electricity_usd_per_kwh,
                   "gasoline_usd_per_gal": prices.gasoline_usd_per_gal},
        "origins": origins,
        "pairs": selected[0][1] if cases else 0,
        "sampled": sampled, "seed": seed,
        "definitions": DEFINITIONS,
        "vehicles": vehicles,
        "soc_study": soc_study,
        "paper": PAPER,
    }


def _path(t: Trees, row: int, dest: int) -> tuple[int, ...]:
    return tuple(t.tree(row).path(dest).tolist())


def _samples(result: StudyResult, static: dict[str, Trees], cost_trees: list[Trees],
             rows: np.ndarray, dests: np.ndarray) -> dict[str, Sample]:
    """Trips for the maps: one where CV, HEV and the shortest route differ; one where the first
    SOC vehicle's least-cost route differs between its highest and lowest SOC."""
    net, cases, pairs = result.net, result.cases, result.pairs
    m = len(rows)
    out: dict[str, Sample] = {}
    by_name = {c.vehicle.name: i for i, c in reversed(list(enumerate(cases)))}
    cv, hev = by_name.get("CV"), by_name.get("HEV")
    if cv is not None and hev is not None:
        block = slice(cv * m, (cv + 1) * m)
        saving = np.where(pairs["changed_vs_distance"][block],
                          pairs["saving_vs_distance_pct"][block], -1.0)
        for j in np.argsort(-saving, kind="stable")[:200]:
            if saving[j] <= 0:
                break
            r, d = int(rows[j]), int(dests[j])
            sd, p_cv, p_hev = (_path(static["distance"], r, d), _path(cost_trees[cv], r, d),
                               _path(cost_trees[hev], r, d))
            if len({sd, p_cv, p_hev}) == 3:
                o_id, d_id = net.node_ids[int(result.origins[r])], net.node_ids[d]
                v_cv, v_hev = cases[cv], cases[hev]
                out["cv_hev"] = Sample(
                    f"A trip where CV, HEV and the shortest route differ ({o_id} to {d_id})",
                    o_id, d_id, {
                        "shortest distance": price_route(net, sd, v_cv.vehicle, v_cv.soc,
                                                         result.prices, objective="distance"),
                        "CV least cost": price_route(net, p_cv, v_cv.vehicle, v_cv.soc,
                                                     result.prices),
                        "HEV least cost": price_route(net, p_hev, v_hev.vehicle, v_hev.soc,
                                                      result.prices)})
                break
    for name in result.summary["soc_study"]:
        socs = sorted((c.soc for c in cases if c.vehicle.name == name), reverse=True)
        hi, lo = (next(i for i, c in enumerate(cases) if c.vehicle.name == name and c.soc == s)
                  for s in (socs[0], socs[-1]))
        candidates = np.flatnonzero(pairs["changed_vs_top_soc"][lo * m:(lo + 1) * m])
        if len(candidates):
            j = int(candidates[0])
            r, d = int(rows[j]), int(dests[j])
            o_id, d_id = net.node_ids[int(result.origins[r])], net.node_ids[d]
            c_hi, c_lo = cases[hi], cases[lo]
            out["phev_soc"] = Sample(
                f"A trip where {name}'s least-cost route changes with SOC ({o_id} to {d_id})",
                o_id, d_id, {
                    c_hi.label: price_route(net, _path(cost_trees[hi], r, d), c_hi.vehicle,
                                            c_hi.soc, result.prices),
                    c_lo.label: price_route(net, _path(cost_trees[lo], r, d), c_lo.vehicle,
                                            c_lo.soc, result.prices)})
        break  # one SOC vehicle's sample is enough for the report
    return out
