"""The study's figures, computed from its merged tally alone: the summary and each battery's
reach."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..core.network import Network
from ..core.traffic import CLASSES
from ..core.vehicles import Prices
from .cases import BASELINES, STRATEGIES, Case, reference_cases
from .results import BatteryReach
from .stats import CaseTally, Tally, from_fixed
from .timevalue import bin_quantile, level_share, levels_of
from .summary import (
    DEFINITIONS,
    CaseSummary,
    ChangedRoutes,
    NetworkInfo,
    SocStudy,
    Summary,
)


def _case_summary(t: CaseTally, label: str) -> CaseSummary:
    versus = {}
    for other in BASELINES:
        moved = t.counts[f"changed_vs_{other}"]
        versus[other] = ChangedRoutes(
            changed_pct=t.pct(f"changed_vs_{other}"), changed_pairs=moved,
            avg_saving_pct=from_fixed(t.sums[f"saving_vs_{other}_pct"]) / moved if moved else 0.0,
            max_saving_pct=t.maxima[f"saving_vs_{other}_pct"])
    shares: dict[str, dict[str, dict[str, float]]] = {"distance": {}, "time": {}}
    for s in STRATEGIES:
        for dim, total_key, unit in (("distance", "distance_mi", "mi"), ("time", "time_h", "h")):
            total = t.sums[f"{s}_{total_key}"]
            shares[dim][s] = {c: t.sums[f"{s}_{c}_{unit}"] / total if total else 0.0
                              for c in CLASSES}
    return CaseSummary(
        label=label, pairs=t.pairs, vs_shortest_distance=versus["distance"],
        vs_shortest_time=versus["time"], traffic_shares=shares,
        mean_distance_mi={s: t.mean(f"{s}_distance_mi") for s in STRATEGIES},
        mean_time_h={s: t.mean(f"{s}_time_h") for s in STRATEGIES},
        mean_cost_usd={s: t.mean(f"{s}_cost_usd") for s in STRATEGIES},
        infeasible_pct={s: t.pct(f"infeasible_{s}") for s in STRATEGIES},
        minutes_per_usd_saved={"pairs": int(t.minutes.sum()),
                               **{k: bin_quantile(t.minutes, q) for k, q in
                                  (("p25", 0.25), ("median", 0.5), ("p75", 0.75))}},
        value_of_time={f"{v:g}": level_share(t.counts, t.pairs, v) for v in levels_of(t.counts)})


def summarize(tally: Tally, cases: Sequence[Case], *, net: Network, prices: Prices,
              origins: int, sampled: bool, seed: int | None) -> Summary:
    """Every figure of the study, computed from its merged tally.

    Parameters
    ----------
    tally : Tally
        The tallies of all the study's chunks, merged.
    cases : sequence of Case
        The study's cases.
    net : Network
        The study's network.
    prices : Prices
        The energy prices the routes were priced at.
    origins : int
        How many origins were studied.
    sampled : bool
        Whether they are a sample of the nodes.
    seed : int or None
        The sample's seed.

    Returns
    -------
    Summary
        ``summary.json``'s content (``Summary.to_dict``).
    """
    vehicles: dict[str, dict[float, CaseSummary]] = {}
    for case, t in zip(cases, tally.cases):
        vehicles.setdefault(case.vehicle.name, {})[case.soc] = _case_summary(t, case.label)
    soc_study: dict[str, SocStudy] = {}
    for name, ref in reference_cases(cases).items():
        lower = sorted((i for i, c in enumerate(cases) if c.vehicle.name == name and i != ref),
                       key=lambda i: -cases[i].soc)
        if lower:
            soc_study[name] = SocStudy(reference_soc=cases[ref].soc, changed_pct={
                cases[i].soc: tally.cases[i].pct("changed_vs_top_soc") for i in lower})
    return Summary(network=NetworkInfo.from_network(net), prices=prices, origins=origins,
                   pairs=tally.cases[0].pairs if cases else 0, sampled=sampled, seed=seed,
                   definitions=dict(DEFINITIONS), vehicles=vehicles, soc_study=soc_study,
                   values_of_time=levels_of(tally.cases[0].counts) if cases else ())


def battery_reach(tally: Tally, cases: Sequence[Case]) -> tuple[BatteryReach, ...]:
    """How far each plug-in case's battery reaches, below its vehicle's highest SOC.

    Parameters
    ----------
    tally : Tally
        The study's merged tally.
    cases : sequence of Case
        The study's cases.

    Returns
    -------
    tuple of BatteryReach
        In the cases' order; none for a reference case or a vehicle without a battery to use.
    """
    refs = set(reference_cases(cases).values())
    out = []
    for i, (case, t) in enumerate(zip(cases, tally.cases)):
        v = case.vehicle
        if not v.uses_battery or i in refs or v.mi_per_kwh is None:
            continue
        usable = v.usable_energy_kwh(case.soc)
        reach = (usable * float(np.min(v.mi_per_kwh)), usable * float(np.max(v.mi_per_kwh)))
        if not t.pairs:
            out.append(BatteryReach(case, usable, reach))
            continue
        out.append(BatteryReach(
            case, usable, reach, mean_trip_mi=t.mean("cost_distance_mi"),
            longest_trip_mi=t.maxima["cost_distance_mi"], gasoline_pct=t.pct("gasoline")))
    return tuple(out)
