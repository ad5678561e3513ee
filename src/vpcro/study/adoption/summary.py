"""The adoption study's figures per level, as ``summary.json`` holds them.

Every trip that can adopt is priced with the cost model on the level's final classes (money in
US dollars, time in hours at the model's speed per class): an adopter on its least-cost route
(the one it drove in the last iteration), any other trip on its fastest route on those classes,
the route SUMO's own routing stands for. The adopters are also priced on their fastest routes
(their savings), and on the shipped classes (level 0's: traffic that does not answer to them),
whose savings are the one-driver study's; ``survives_pct`` is the first over the second. A group
without trips has ``trips: 0`` and null figures; every figure is finite.

Beside the figures, a level says how many adopters it had (``adopters_count``; ``adopters`` is
their group of figures, as ``fleet`` and ``others`` are) and how many of their SUMO routes had to
be given as edges to pass through (``via_routes``, summed over the iterations: where the edges
of consecutive segments do not join up in the SUMO network, e.g. a U-turn SUMO does not allow).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..._errors import VpcroError
from ...core.traffic import CLASSES, METRES_PER_MILE
from .loop import (
    CRITERION,
    DAMPING,
    NOISE_FLOOR,
    Callbacks,
    Iteration,
    NoiseRun,
    Study,
    classes_of,
    pivot,
    price_trips,
    route_trips,
    with_classes,
)

FORMAT = "vpcro-adoption-study"
VERSION = 2


def _price(study: Study, net, rows: np.ndarray, routes: Sequence[np.ndarray]
           ) -> tuple[np.ndarray, np.ndarray]:
    """Money (USD) and time (h) of each trip's route, each priced for the trip's vehicle."""
    return price_trips(study, net, rows, routes)


def level_value(level: float) -> int | float:
    """A level as the summary writes it: ``10``, ``12.5``."""
    return int(level) if float(level).is_integer() else float(level)


def group(money: np.ndarray, hours: np.ndarray) -> dict[str, Any]:
    """A group's totals and means (null figures without trips)."""
    n = len(money)
    if n == 0:
        return {"trips": 0, "money_usd": None, "time_h": None, "mean_money_usd": None,
                "mean_time_min": None}
    total, h = math.fsum(money.tolist()), math.fsum(hours.tolist())
    return {"trips": n, "money_usd": total, "time_h": h, "mean_money_usd": total / n,
            "mean_time_min": 60 * h / n}


def _pct(part: float, whole: float) -> float | None:
    return 100 * part / whole if whole else None


def powertrain_labels(study: Study) -> list[str]:
    """Each fleet entry's name in ``by_powertrain``: its vehicle's, with its SOC where the
    vehicle is in the fleet at more than one."""
    names = [s.vehicle.name for s in study.options.fleet.shares]
    return [n if names.count(n) == 1 else f"{n} at SOC {s.soc:g}"
            for n, s in zip(names, study.options.fleet.shares)]


def level_summary(study: Study, level: float, its: list[Iteration], base: Iteration,
                  shipped: tuple[list[np.ndarray], np.ndarray, np.ndarray]) -> dict[str, Any]:
    """One level's entry of ``per_level`` (see the module docstring); ``shipped`` is every
    eligible trip's fastest route on the shipped classes, and its money and time
    (``fastest_on``), the same for every level."""
    t0 = time.perf_counter()
    final = its[-1]
    net = study.net
    codes = classes_of(final.ratios, study.thresholds)
    base_codes = classes_of(base.ratios, study.thresholds)
    net_l = with_classes(net, codes)
    rows = np.flatnonzero(study.eligible)
    adopters = study.adopters(level)
    is_adopter = np.isin(rows, adopters)
    _, fast_money_all, fast_hours_all = shipped if net_l is net else fastest_on(study, net_l)
    least_money, least_hours = _price(study, net_l, adopters, final.routes)
    money, hours = fast_money_all.copy(), fast_hours_all.copy()
    money[is_adopter], hours[is_adopter] = least_money, least_hours
    fast_money = fast_money_all[is_adopter]
    # On fixed traffic (the shipped classes): the adopters' routes of iteration 0, which were
    # found on them, against their fastest routes there.
    fixed_least, _ = _price(study, net, adopters, its[0].routes)
    fixed_fast = shipped[1][is_adopter]

    labels = powertrain_labels(study)
    entry = study.draw.entry[rows]
    by_powertrain = {}
    for e, label in enumerate(labels):
        m = entry == e
        by_powertrain[label] = {
            "fleet": group(money[m], hours[m]),
            "adopters": group(money[m & is_adopter], hours[m & is_adopter]),
            "others": group(money[m & ~is_adopter], hours[m & ~is_adopter])}
    saved = math.fsum((fast_money - money[is_adopter]).tolist())
    fixed_saved = math.fsum((fixed_fast - fixed_least).tolist())
    savings = {"usd": None, "pct": None, "fixed_traffic_usd": None, "fixed_traffic_pct": None,
               "survives_pct": None}
    if len(adopters):
        savings = {"usd": saved, "pct": _pct(saved, math.fsum(fast_money.tolist())),
                   "fixed_traffic_usd": fixed_saved,
                   "fixed_traffic_pct": _pct(fixed_saved, math.fsum(fixed_fast.tolist())),
                   "survives_pct": _pct(saved, fixed_saved)}
    km = net.length_mi * METRES_PER_MILE / 1000
    changed = np.flatnonzero(codes != base_codes)
    routing = sum(it.seconds["routing"] for it in its) + time.perf_counter() - t0
    # "adopters" is the adopters' group (its "trips" is their count), as for "fleet" and
    # "others"; "adopters_count" says the count on its own.
    return {
        "level": level_value(level), "adopters_count": int(len(adopters)), "trips": int(len(rows)),
        "iterations": len(its) - 1, "residual": its[-1].residual,
        "converged": bool(its[-1].residual <= study.options.tolerance),
        "history": [{"iteration": it.iteration, "relative_gap": it.residual,
                     "best_route_changed": it.best_changed, "moved": it.moved}
                    for it in its[1:]],
        "fleet": group(money, hours),
        "adopters": group(money[is_adopter], hours[is_adopter]),
        "others": group(money[~is_adopter], hours[~is_adopter]),
        "by_powertrain": by_powertrain, "adopter_savings": savings,
        "classes": {c: math.fsum(km[codes == i].tolist()) for i, c in enumerate(CLASSES)},
        "changed_segments": [{"segment": int(s), "from": CLASSES[int(base_codes[s])],
                              "to": CLASSES[int(codes[s])],
                              "length_m": float(net.length_mi[s] * METRES_PER_MILE)}
                             for s in changed],
        "via_routes": sum(it.via_routes for it in its),
        "seconds": {"simulation": sum(it.seconds["simulation"] for it in its),
                    "routing": routing},
    }


def fastest_on(study: Study, net) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Every eligible trip's fastest route on ``net``, priced for its vehicle: the routes,
    their money and their time."""
    rows = np.flatnonzero(study.eligible)
    routes = route_trips(study, net, rows, "time")
    return (routes, *_price(study, net, rows, routes))


def noise_floor(study: Study, base: Iteration, noise: NoiseRun,
                shipped: tuple[list[np.ndarray], np.ndarray, np.ndarray]) -> dict[str, Any]:
    """The summary's ``noise_floor``: level 0's demand simulated with another seed, pivoted on
    level 0's run like any level, its segments re-classed and every trip priced on its fastest
    route on those classes, against level 0's figures."""
    ratios = pivot(study.shipped_ratio, base.speeds, noise.speeds, study.free_kph)
    codes = classes_of(ratios, study.thresholds)
    base_codes = classes_of(base.ratios, study.thresholds)
    net_n = with_classes(study.net, codes)
    _, money, hours = shipped if net_n is study.net else fastest_on(study, net_n)
    now, before = group(money, hours), group(shipped[1], shipped[2])
    changed = codes != base_codes
    km = study.net.length_mi * METRES_PER_MILE / 1000
    out: dict[str, Any] = {
        "what": NOISE_FLOOR, "seed": noise.seed,
        "changed_segments": int(changed.sum()),
        "changed_km": math.fsum(km[changed].tolist()),
        "fleet": now}
    for key in ("mean_time_min", "mean_money_usd"):
        if now[key] is None:
            out[f"{key}_change"] = out[f"{key}_change_pct"] = None
            continue
        out[f"{key}_change"] = now[key] - before[key]
        out[f"{key}_change_pct"] = _pct(now[key] - before[key], before[key])
    return out


def build_summary(study: Study, results: dict[float, list[Iteration]], callbacks: Callbacks,
                  t_start: float, noise: NoiseRun) -> dict[str, Any]:
    """``summary.json``'s document (the format of docs/adoption.md)."""
    zero = results[0.0]
    per_level = []
    shipped = fastest_on(study, study.net)
    for level, its in results.items():
        callbacks.step(level, len(its) - 1, "pricing")
        per_level.append(level_summary(study, level, its, zero[-1], shipped))
    net, s = study.net, study.scenario
    meta = net.metadata or {}
    doc = {
        "format": FORMAT, "version": VERSION,
        "network": {"name": meta.get("name") or Path(net.source).stem,
                    "source": Path(net.source).name,
                    "sha256": s.network_sha256},
        "scenario": s.to_summary(len(study.trips)),
        "period": study.period, "seed": study.options.seed,
        "levels": [level_value(lv) for lv in results],
        "fleet": [x.to_dict() for x in study.options.fleet.shares],
        "fleet_source": study.options.fleet.source,
        "convergence": {"criterion": CRITERION, "tolerance": study.options.tolerance,
                        "max_iterations": study.options.max_iterations, "damping": DAMPING},
        "noise_floor": noise_floor(study, zero[-1], noise, shipped),
        "per_level": per_level,
        "seconds": {"total": time.perf_counter() - t_start},
    }
    check_finite(doc)
    return doc


def check_finite(doc: Any, where: str = "summary") -> None:
    """Refuse a summary holding a NaN or an infinity (a bug, never an output)."""
    if isinstance(doc, float) and not math.isfinite(doc):
        raise VpcroError(f"{where}: not a finite number")
    if isinstance(doc, dict):
        for k, v in doc.items():
            check_finite(v, f"{where}.{k}")
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            check_finite(v, f"{where}[{i}]")


