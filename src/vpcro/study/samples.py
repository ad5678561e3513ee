"""The report's map trips: chosen from a study's candidate pairs, each route priced for every
vehicle state of its trip."""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from ..core.network import Network
from ..core.pricing import price_route
from ..core.results import Route
from ..core.search import tree, trees
from ..core.vehicles import Prices
from ..core.vocabulary import STRATEGY_LABELS
from .cases import Case, reference_cases
from .results import Sample
from .stats import Candidates, sample_cases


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


#: Candidates whose trees are searched together (one batched search per strategy).
_BATCH = 32


def _first_three_way(net: Network, rows: np.ndarray, c_cv: Case, c_hev: Case, prices: Prices
                     ) -> tuple[int, int, tuple, tuple, tuple] | None:
    """The first candidate (origin, destination) whose shortest route, CV least-cost route and
    HEV least-cost route all differ, with the three routes; None when none does."""
    pairs = rows[:, 1:].astype(np.int64).tolist() if len(rows) else []
    for start in range(0, len(pairs), _BATCH):
        block = pairs[start:start + _BATCH]
        origins = sorted({o for o, _ in block})
        row = {o: r for r, o in enumerate(origins)}
        found = [trees(net, origins, "distance"),
                 *(trees(net, origins, "cost", vehicle=c.vehicle, soc=c.soc, prices=prices)
                   for c in (c_cv, c_hev))]
        for o, d in block:
            paths = [tuple(t.tree(row[o]).path(d).tolist()) for t in found]
            if len(set(paths)) == 3:
                return (o, d, *paths)
    return None


def pick_samples(net: Network, cases: Sequence[Case], candidates: Candidates, *,
                 prices: Prices) -> dict[str, Sample]:
    """The report's map trips, from the study's merged candidates.

    One where the CV's least-cost route, the HEV's and the shortest route all differ (the
    first, by largest CV saving, of the candidates), and one where the first SOC vehicle's
    least-cost route differs between its highest and lowest SOC. Each candidate's routes are
    read off fresh one-origin trees (the same as the study's, which are gone by now).

    Parameters
    ----------
    net : Network
    cases : sequence of Case
    candidates : Candidates
        The study's merged ``stats.Candidates``.
    prices : Prices

    Returns
    -------
    dict of str to Sample
        ``"cv_hev"`` and ``"phev_soc"``, those that exist on this network.
    """
    out: dict[str, Sample] = {}
    cv, hev, low = sample_cases(cases)

    def path(o: int, d: int, objective: str, case: Case | None = None) -> tuple[int, ...]:
        kw = {} if case is None else {"vehicle": case.vehicle, "soc": case.soc,
                                      "prices": prices}
        return tuple(tree(net, o, objective, **kw).path(d).tolist())

    if cv is not None and hev is not None:
        c_cv, c_hev = cases[cv], cases[hev]
        found = _first_three_way(net, candidates.cv, c_cv, c_hev, prices)
        if found is not None:
            o, d, sd, p_cv, p_hev = found
            o_id, d_id = net.node_ids[o], net.node_ids[d]
            out["cv_hev"] = make_sample(
                f"A trip where CV, HEV and the shortest route differ ({o_id} to {d_id})", {
                    STRATEGY_LABELS["distance"]: price_route(
                        net, sd, c_cv.vehicle, soc=c_cv.soc, prices=prices,
                        objective="distance"),
                    f"CV {STRATEGY_LABELS['cost']}": price_route(
                        net, p_cv, c_cv.vehicle, soc=c_cv.soc, prices=prices),
                    f"HEV {STRATEGY_LABELS['cost']}": price_route(
                        net, p_hev, c_hev.vehicle, soc=c_hev.soc, prices=prices)},
                origin=o_id, destination=d_id)
    if low is not None and candidates.soc is not None:
        o, d = candidates.soc
        name = cases[low].vehicle.name
        hi = reference_cases(cases)[name]
        c_hi, c_lo = cases[hi], cases[low]
        o_id, d_id = net.node_ids[o], net.node_ids[d]
        out["phev_soc"] = make_sample(
            f"A trip where {name}'s least-cost route changes with SOC ({o_id} to {d_id})", {
                c_hi.label: price_route(net, path(o, d, "cost", c_hi), c_hi.vehicle,
                                        soc=c_hi.soc, prices=prices),
                c_lo.label: price_route(net, path(o, d, "cost", c_lo), c_lo.vehicle,
                                        soc=c_lo.soc, prices=prices)},
            origin=o_id, destination=d_id)
    return out
