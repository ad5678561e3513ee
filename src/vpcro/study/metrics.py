"""The study's figures, computed from its pairs alone: the summary and each battery's reach."""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from ..core.network import Network
from ..core.traffic import CLASSES
from ..core.vehicles import Prices
from .cases import BASELINES, STRATEGIES, Case, case_rows, reference_cases
from .results import BatteryReach
from .summary import (
    DEFINITIONS,
    CaseSummary,
    ChangedRoutes,
    NetworkInfo,
    SocStudy,
    Summary,
)


def _mean(values: np.ndarray) -> float:
    return float(values.mean()) if len(values) else 0.0


def _case_summary(pairs: Mapping[str, np.ndarray], rows: slice | np.ndarray, count: int,
                  label: str) -> CaseSummary:
    versus = {}
    for other in BASELINES:
        changed = pairs[f"changed_vs_{other}"][rows]
        saving = pairs[f"saving_vs_{other}_pct"][rows][changed]
        versus[other] = ChangedRoutes(
            changed_pct=100.0 * _mean(changed), changed_pairs=int(changed.sum()),
            avg_saving_pct=_mean(saving),
            max_saving_pct=float(saving.max()) if len(saving) else 0.0)
    shares: dict[str, dict[str, dict[str, float]]] = {"distance": {}, "time": {}}
    for s in STRATEGIES:
        for dim, total_col, unit in (("distance", "distance_mi", "mi"), ("time", "time_h", "h")):
            total = _mean(pairs[f"{s}_{total_col}"][rows])
            shares[dim][s] = {c: _mean(pairs[f"{s}_{c}_{unit}"][rows]) / total
                              if total else 0.0 for c in CLASSES}

    def means(col: str) -> dict[str, float]:
        return {s: _mean(pairs[f"{s}_{col}"][rows]) for s in STRATEGIES}

    return CaseSummary(
        label=label, pairs=count, vs_shortest_distance=versus["distance"],
        vs_shortest_time=versus["time"], traffic_shares=shares,
        mean_distance_mi=means("distance_mi"), mean_time_h=means("time_h"),
        mean_cost_usd=means("cost_usd"),
        infeasible_pct={s: 100.0 * _mean(~pairs[f"{s}_feasible"][rows]) for s in STRATEGIES})


def summarize(pairs: Mapping[str, np.ndarray], cases: Sequence[Case], *, net: Network,
              prices: Prices, origins: int, sampled: bool, seed: int | None) -> Summary:
    """Every figure of the study, computed from ``pairs``.

    Parameters
    ----------
    pairs : mapping of str to numpy.ndarray
        The pairs' columns, as ``run_study`` writes them.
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
    selected = case_rows(pairs, cases)
    for case, (rows, count) in zip(cases, selected):
        vehicles.setdefault(case.vehicle.name, {})[case.soc] = _case_summary(
            pairs, rows, count, case.label)
    soc_study: dict[str, SocStudy] = {}
    for name, ref in reference_cases(cases).items():
        lower = sorted((i for i, c in enumerate(cases) if c.vehicle.name == name and i != ref),
                       key=lambda i: -cases[i].soc)
        if lower:
            soc_study[name] = SocStudy(reference_soc=cases[ref].soc, changed_pct={
                cases[i].soc: 100.0 * _mean(pairs["changed_vs_top_soc"][selected[i][0]])
                for i in lower})
    return Summary(network=NetworkInfo.from_network(net), prices=prices, origins=origins,
                   pairs=selected[0][1] if cases else 0, sampled=sampled, seed=seed,
                   definitions=dict(DEFINITIONS), vehicles=vehicles, soc_study=soc_study)


def battery_reach(pairs: Mapping[str, np.ndarray],
                  cases: Sequence[Case]) -> tuple[BatteryReach, ...]:
    """How far each plug-in case's battery reaches, below its vehicle's highest SOC.

    Parameters
    ----------
    pairs : mapping of str to numpy.ndarray
        The pairs' columns, as ``run_study`` writes them.
    cases : sequence of Case
        The study's cases.

    Returns
    -------
    tuple of BatteryReach
        In the cases' order; none for a reference case or a vehicle without a battery to use.
    """
    refs = set(reference_cases(cases).values())
    out = []
    for i, (case, (rows, count)) in enumerate(zip(cases, case_rows(pairs, cases))):
        v = case.vehicle
        if not v.uses_battery or i in refs or v.mi_per_kwh is None:
            continue
        usable = v.usable_energy_kwh(case.soc)
        reach = (usable * float(np.min(v.mi_per_kwh)), usable * float(np.max(v.mi_per_kwh)))
        if not count:
            out.append(BatteryReach(case, usable, reach))
            continue
        trips = pairs["cost_distance_mi"][rows].astype(float)
        out.append(BatteryReach(
            case, usable, reach, mean_trip_mi=float(np.mean(trips)),
            longest_trip_mi=float(np.max(trips)),
            gasoline_pct=100.0 * float(np.mean(pairs["cost_gal"][rows].astype(float) > 0))))
    return tuple(out)
