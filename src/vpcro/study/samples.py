"""The report's map trips: chosen from a study's trees and pairs, each route priced for every
vehicle state of its trip."""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from ..core.routes import Route, price_route
from ..core.search import Trees
from ..core.vocabulary import STRATEGY_LABELS
from .cases import Case
from .results import Sample, StudyResult

#: How many of the CV's largest savings are tried for a trip where its route, the HEV's and the
#: shortest one all differ.
CANDIDATES = 200


def make_sample(title: str, routes: Mapping[str, Route], *, origin: Any,
                destination: Any) -> Sample:
    """A map trip, with each route also priced for every other route's vehicle state.

    Parameters
    ----------
    title : str
        The map's title.
    routes : mapping of str to Route
        Legend label -> route, each priced for its own vehicle and SOC.
    origin, destination : Any
        The trip's node ids.

    Returns
    -------
    Sample
        With ``states`` and ``repriced`` filled when the routes are priced for more than one
        vehicle state (a vehicle without a battery has one state at any SOC).
    """
    states: list[Case] = []
    seen: set[tuple[str, float]] = set()
    for r in routes.values():
        key = (r.vehicle.name, r.soc if r.vehicle.uses_battery else 0.0)
        if key not in seen:
            seen.add(key)
            states.append(Case(r.vehicle, r.soc))
    if len(states) < 2:
        return Sample(title, origin, destination, dict(routes))
    repriced = {label: tuple(price_route(r.net, r.segments, s.vehicle, soc=s.soc,
                                         prices=r.prices, objective=r.objective,
                                         origin=r.origin)
                             for s in states)
                for label, r in routes.items()}
    return Sample(title, origin, destination, dict(routes), tuple(states), repriced)


def _path(t: Trees, row: int, dest: int) -> tuple[int, ...]:
    return tuple(t.tree(row).path(dest).tolist())


def pick_samples(result: StudyResult, static: Mapping[str, Trees], cost_trees: list[Trees], *,
                 rows: np.ndarray, dests: np.ndarray) -> dict[str, Sample]:
    """The report's map trips.

    One where the CV's least-cost route, the HEV's and the shortest route all differ (among the
    CV's largest savings), and one where the first SOC vehicle's least-cost route differs
    between its highest and lowest SOC.

    Parameters
    ----------
    result : StudyResult
        The study so far (its pairs and summary).
    static : mapping of str to Trees
        The shortest-distance and shortest-time trees.
    cost_trees : list of Trees
        Each case's least-cost trees.
    rows, dests : numpy.ndarray
        Each pair's tree row and destination node, in the pairs' order.

    Returns
    -------
    dict of str to Sample
        ``"cv_hev"`` and ``"phev_soc"``, those that exist on this network.
    """
    net, cases, pairs, prices = result.net, result.cases, result.pairs, result.prices
    m = len(rows)
    out: dict[str, Sample] = {}

    def ends(j: int) -> tuple[int, int, Any, Any]:
        r, d = int(rows[j]), int(dests[j])
        return r, d, net.node_ids[int(result.origins[r])], net.node_ids[d]

    by_name = {c.vehicle.name: i for i, c in reversed(list(enumerate(cases)))}
    cv, hev = by_name.get("CV"), by_name.get("HEV")
    if cv is not None and hev is not None:
        block = slice(cv * m, (cv + 1) * m)
        saving = np.where(pairs["changed_vs_distance"][block],
                          pairs["saving_vs_distance_pct"][block], -1.0)
        for j in np.argsort(-saving, kind="stable")[:CANDIDATES]:
            if saving[j] <= 0:
                break
            r, d, o_id, d_id = ends(j)
            sd, p_cv, p_hev = (_path(static["distance"], r, d), _path(cost_trees[cv], r, d),
                               _path(cost_trees[hev], r, d))
            if len({sd, p_cv, p_hev}) == 3:
                v_cv, v_hev = cases[cv], cases[hev]
                out["cv_hev"] = make_sample(
                    f"A trip where CV, HEV and the shortest route differ ({o_id} to {d_id})", {
                        STRATEGY_LABELS["distance"]: price_route(
                            net, sd, v_cv.vehicle, soc=v_cv.soc, prices=prices,
                            objective="distance"),
                        f"CV {STRATEGY_LABELS['cost']}": price_route(
                            net, p_cv, v_cv.vehicle, soc=v_cv.soc, prices=prices),
                        f"HEV {STRATEGY_LABELS['cost']}": price_route(
                            net, p_hev, v_hev.vehicle, soc=v_hev.soc, prices=prices)},
                    origin=o_id, destination=d_id)
                break
    for name in result.summary.soc_study:
        socs = sorted((c.soc for c in cases if c.vehicle.name == name), reverse=True)
        hi, lo = (next(i for i, c in enumerate(cases) if c.vehicle.name == name and c.soc == s)
                  for s in (socs[0], socs[-1]))
        candidates = np.flatnonzero(pairs["changed_vs_top_soc"][lo * m:(lo + 1) * m])
        if len(candidates):
            r, d, o_id, d_id = ends(int(candidates[0]))
            c_hi, c_lo = cases[hi], cases[lo]
            out["phev_soc"] = make_sample(
                f"A trip where {name}'s least-cost route changes with SOC ({o_id} to {d_id})", {
                    c_hi.label: price_route(net, _path(cost_trees[hi], r, d), c_hi.vehicle,
                                            soc=c_hi.soc, prices=prices),
                    c_lo.label: price_route(net, _path(cost_trees[lo], r, d), c_lo.vehicle,
                                            soc=c_lo.soc, prices=prices)},
                origin=o_id, destination=d_id)
        break  # one SOC vehicle's sample is enough for the report
    return out
