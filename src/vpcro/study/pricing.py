"""Pricing every route of some trees at once, as ``core.pricing.price_route`` prices one: the
vehicle-independent sums along the trees' paths and each path's energy, cost and feasibility,
summed level by level (``core.levels``). The study's chunks price their trees with these."""

from __future__ import annotations

import numpy as np

from ..core.costs import (
    charge_depleting_kwh,
    network_energy,
    segment_energy,
    segment_toll_usd,
    tolls_apply,
    within_charge,
)
from ..core.levels import Levels
from ..core.network import Network
from ..core.search import Trees
from ..core.traffic import CLASSES
from ..core.vehicles import DEFAULT_SOC, Prices, Vehicle


#: The vehicle-independent sums along a route, in ``segment_layers`` order.
SUM_NAMES: tuple[str, ...] = ("distance_mi", "time_h", *(f"{c}_mi" for c in CLASSES),
                              *(f"{c}_h" for c in CLASSES))


def segment_layers(net: Network) -> np.ndarray:
    """Each segment's vehicle-independent values, the addends of ``SUM_NAMES``.

    Parameters
    ----------
    net
        The network.

    Returns
    -------
    numpy.ndarray
        ``(segments, len(SUM_NAMES))``: miles, hours, then miles and hours in each traffic
        class (0 outside it).
    """
    d, t = net.length_mi, net.time_h
    in_class = [net.traffic == c for c in range(len(CLASSES))]
    return np.ascontiguousarray(np.column_stack(
        [d, t, *(np.where(m, d, 0.0) for m in in_class),
         *(np.where(m, t, 0.0) for m in in_class)]))


def tree_sums(trees: Trees) -> dict[str, np.ndarray]:
    """The vehicle-independent sums along every route of some trees.

    Parameters
    ----------
    trees
        The trees.

    Returns
    -------
    dict
        ``distance_mi``, ``time_h`` and per class ``{class}_mi``, ``{class}_h``: ``(origins,
        nodes)`` arrays, 0 at the origin and NaN where a node is unreachable.
    """
    lv = trees.levels
    grid = lv.to_grid(lv.segment_sums(segment_layers(trees.net)))
    return dict(zip(SUM_NAMES, grid))


def level_energy(levels: Levels, net: Network, vehicle: Vehicle,
                 usable_kwh: float) -> tuple[np.ndarray, np.ndarray]:
    """The electricity and gasoline along every path of some trees, as ``price_route`` prices
    them one by one.

    Parameters
    ----------
    levels
        The trees' ``Levels``.
    net
        The network.
    vehicle
        The vehicle.
    usable_kwh
        The battery energy usable at the start.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        kWh and US gallons by position of ``levels``.
    """
    if vehicle.switches_to_gasoline:
        seg = levels.seg
        need_seg = charge_depleting_kwh(vehicle, net.length_mi, net.traffic)
        need = need_seg[seg]
        to_here = levels.sums(need)
        kwh, gal = segment_energy(vehicle, net.length_mi[seg], net.traffic[seg],
                                  energy_left=usable_kwh - (to_here - need), kwh_needed=need)
        if np.array_equal(kwh, need):  # every route all-electric: the sums are those of need
            return to_here, np.zeros_like(to_here)
        both = levels.sums(np.column_stack([kwh, gal]))
        return both[:, 0], both[:, 1]
    # A segment takes the same whatever charge is left: price the network's segments once, and
    # sum along the paths only the energy the powertrain uses.
    per_kwh, per_gal = network_energy(net, vehicle)
    zero = np.zeros(len(levels))
    return (levels.segment_sums(per_kwh) if per_kwh.any() else zero,
            levels.segment_sums(per_gal) if per_gal.any() else zero)


def price_trees(trees: Trees, vehicle: Vehicle, *, soc: float = DEFAULT_SOC,
                prices: Prices = Prices(),
                common: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Price every route of some trees for a vehicle, as ``price_route`` would one by one.

    Parameters
    ----------
    trees
        The trees (of any objective).
    vehicle, soc, prices
        As for ``price_route``.
    common
        The trees' ``tree_sums``, when the caller has them already.

    Returns
    -------
    dict
        The ``tree_sums`` plus ``cost_usd`` (tolls included), ``toll_usd``,
        ``electricity_kwh``, ``gasoline_gal`` and ``feasible``: ``(origins, nodes)`` arrays
        (NaN, and not feasible, where a node is unreachable).

    Raises
    ------
    VpcroError
        For an invalid ``soc``.
    """
    usable = vehicle.usable_energy_kwh(soc)
    lv = trees.levels
    kwh, gal = level_energy(lv, trees.net, vehicle, usable)
    total_kwh, total_gal = lv.to_grid(kwh), lv.to_grid(gal)
    unreachable = ~np.isfinite(trees.value)
    out = dict(common if common is not None else tree_sums(trees))
    out.update(energy_figures(vehicle, usable, total_kwh, total_gal, prices))
    out["feasible"] &= ~unreachable
    # The tolls beside the energy's cost (``Prices.cost``), the same for every vehicle.
    out["toll_usd"] = (lv.to_grid(lv.segment_sums(segment_toll_usd(trees.net, prices)))
                       if tolls_apply(trees.net, prices) else np.where(unreachable, np.nan, 0.0))
    out["cost_usd"] = out["cost_usd"] + out["toll_usd"]
    return out


def energy_figures(vehicle: Vehicle, usable_kwh: float, kwh: np.ndarray, gal: np.ndarray,
                   prices: Prices) -> dict[str, np.ndarray]:
    """What routes of known energy cost and whether they are within the charge.

    Parameters
    ----------
    vehicle
        The vehicle.
    usable_kwh
        The battery energy usable at the start.
    kwh, gal
        Each route's electricity and gasoline (``level_energy``).
    prices
        Energy prices.

    Returns
    -------
    dict
        ``electricity_kwh`` and ``gasoline_gal`` (``kwh`` and ``gal``), ``cost_usd`` and
        ``feasible``, shaped as ``kwh``.
    """
    return {"electricity_kwh": kwh, "gasoline_gal": gal,
            "cost_usd": prices.cost(kwh, gal),
            "feasible": np.asarray(within_charge(vehicle, kwh, usable_kwh))}
