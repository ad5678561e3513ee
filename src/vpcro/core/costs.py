"""What each segment takes and costs a vehicle: pure functions of arrays, a vehicle and prices.

``segment_energy`` is the one statement of each powertrain's rule (model.md, "Segment costs");
search (finding routes) and routes (pricing them) both apply it, so that a route's searched and
priced costs agree to the last bit. The other functions give per-segment weight arrays over a
whole network (``network_energy`` and ``plug_in_weights`` keep those of the vehicles used
last, as every tree of a vehicle reads them again).
"""

from __future__ import annotations

import threading
import weakref
from typing import Callable, Hashable

import numpy as np

from .._errors import VpcroError
from .._lru import LRU
from .network import Network
from .vehicles import Prices, Vehicle


def _per_class(length_mi: np.ndarray, factors: np.ndarray, traffic: np.ndarray) -> np.ndarray:
    return length_mi / np.take(factors, traffic)


def electricity_kwh(net: Network, vehicle: Vehicle) -> np.ndarray:
    """kWh each segment of ``net`` takes in charge-depleting operation: ``d / mu_CD(class)``.

    Parameters
    ----------
    net
        The network.
    vehicle
        A vehicle with an electric mode.

    Returns
    -------
    numpy.ndarray
        One value per segment, in ``net``'s segment order.

    Raises
    ------
    VpcroError
        When the vehicle has no electric mode.
    """
    return _on_network(net, vehicle, vehicle.mi_per_kwh, "electric")


def gasoline_gal(net: Network, vehicle: Vehicle) -> np.ndarray:
    """Gallons each segment of ``net`` takes in charge-sustaining operation: ``d / mu_CS(class)``.

    Parameters
    ----------
    net
        The network.
    vehicle
        A vehicle with a gasoline mode.

    Returns
    -------
    numpy.ndarray
        One value per segment, in ``net``'s segment order.

    Raises
    ------
    VpcroError
        When the vehicle has no gasoline mode.
    """
    return _on_network(net, vehicle, vehicle.mi_per_gal, "gasoline")


def _on_network(net: Network, vehicle: Vehicle, factors: np.ndarray | None,
                mode: str) -> np.ndarray:
    if factors is None:
        raise VpcroError(f"vehicle {vehicle.name!r} ({vehicle.kind}) has no {mode} mode")
    return _per_class(net.length_mi, factors, net.traffic)


def static_weights(net: Network, objective: str) -> np.ndarray:
    """Segment weights of the vehicle-independent objectives.

    Parameters
    ----------
    net
        The network.
    objective
        ``"distance"`` or ``"time"``.

    Returns
    -------
    numpy.ndarray
        Miles or hours per segment.

    Raises
    ------
    VpcroError
        For any other objective.
    """
    if objective == "distance":
        return net.length_mi
    if objective == "time":
        return net.time_h
    raise VpcroError(f"objective {objective!r} has no vehicle-independent weights")


def first_mode_cost_usd(net: Network, vehicle: Vehicle, prices: Prices) -> np.ndarray:
    """Each segment's cost in the vehicle's first mode: electricity for plug-ins, else gasoline.

    This is the exact segment cost of every vehicle that does not ``switches_to_gasoline``, and
    the plug-in hybrid's cost while its battery lasts. (It is ``segment_energy`` priced with an
    unlimited battery, read off the vehicle's kept per-segment energy: search pays for this on
    every tree.)

    Parameters
    ----------
    net
        The network.
    vehicle
        The vehicle.
    prices
        Energy prices.

    Returns
    -------
    numpy.ndarray
        US dollars per segment, its toll included (``segment_toll_usd``).
    """
    # The energy is kept per vehicle: one product a tree.
    kwh, gal = network_energy(net, vehicle) if not vehicle.switches_to_gasoline else \
        plug_in_weights(net, vehicle)
    usd = prices.electricity_usd_per_kwh * kwh if vehicle.uses_battery else \
        prices.gasoline_usd_per_gal * gal
    return usd + segment_toll_usd(net, prices) if tolls_apply(net, prices) else usd


def segment_toll_usd(net: Network, prices: Prices,
                     segments: np.ndarray | None = None) -> np.ndarray:
    """The toll of each segment, the same for every vehicle (model.md, "Tolls"): its own
    ``toll_usd`` where the network gives one, else ``toll_rate_usd_per_mi * d`` on a tolled
    segment, 0 elsewhere.

    Parameters
    ----------
    net
        The network.
    prices
        The prices (their toll rate).
    segments
        The segments to price (default: every segment, in ``net``'s order).

    Returns
    -------
    numpy.ndarray
        US dollars per segment.
    """
    segs = slice(None) if segments is None else segments
    toll, own = net.toll[segs], net.toll_usd[segs]
    if not net.has_tolls:
        return np.zeros(len(toll))
    by_rate = prices.toll_rate_usd_per_mi * net.length_mi[segs]
    return np.where(toll, np.where(np.isnan(own), by_rate, own), 0.0)


def tolls_apply(net: Network, prices: Prices) -> bool:
    """Whether some segment of ``net`` costs a toll at these prices: where none does, every
    search and price is the paper's, tolls aside."""
    if not net.has_tolls:
        return False
    return bool(prices.toll_rate_usd_per_mi > 0 or net.has_own_tolls)


def charge_depleting_kwh(vehicle: Vehicle, length_mi: np.ndarray,
                         traffic: np.ndarray) -> np.ndarray:
    """kWh each segment would take on electricity: ``d / mu_CD(class)``.

    Parameters
    ----------
    vehicle
        The vehicle.
    length_mi, traffic
        The segments' lengths in miles and traffic class codes (arrays of one shape).

    Returns
    -------
    numpy.ndarray
        kWh per segment; zeros for a vehicle with no electric mode.
    """
    if vehicle.mi_per_kwh is None:
        return np.zeros(np.shape(length_mi))
    return _per_class(length_mi, vehicle.mi_per_kwh, traffic)


def segment_energy(vehicle: Vehicle, length_mi: np.ndarray, traffic: np.ndarray, *,
                   energy_left: np.ndarray | float | None = None,
                   kwh_needed: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """What each segment takes of electricity and gasoline, for any powertrain.

    Conventional and hybrid vehicles drive on gasoline, battery electric vehicles on electricity
    (whether the trip's total is within the battery is ``within_charge``'s question), plug-in
    hybrids on electricity while ``energy_left`` lasts and on gasoline after (``split_segment``).

    Parameters
    ----------
    vehicle
        The vehicle.
    length_mi, traffic
        The segments' lengths in miles and traffic class codes (arrays of one shape).
    energy_left
        Usable kWh left as the vehicle enters each segment (broadcast against ``length_mi``).
        Only a vehicle that ``switches_to_gasoline`` needs it: the others use a segment alike
        whatever charge is left.
    kwh_needed
        ``charge_depleting_kwh`` of these segments, when the caller has it already (the energy
        left is found from it), so that it is not computed again.

    Returns
    -------
    kwh, gal : numpy.ndarray
        Per segment, shaped as ``length_mi``.

    Raises
    ------
    VpcroError
        When a plug-in hybrid is given no ``energy_left``.
    """
    if vehicle.switches_to_gasoline:
        if energy_left is None:
            raise VpcroError(f"{vehicle.name}: a plug-in hybrid's use needs the energy left")
        mi_per_kwh = np.take(vehicle.mi_per_kwh, traffic)
        need = length_mi / mi_per_kwh if kwh_needed is None else kwh_needed
        return split_segment(length_mi, need, mi_per_kwh=mi_per_kwh,
                             mi_per_gal=np.take(vehicle.mi_per_gal, traffic),
                             energy_left=energy_left)
    if vehicle.uses_battery:
        kwh = _per_class(length_mi, vehicle.mi_per_kwh, traffic) if kwh_needed is None \
            else np.asarray(kwh_needed, dtype=float)
        return kwh, np.zeros(np.shape(length_mi))
    return np.zeros(np.shape(length_mi)), _per_class(length_mi, vehicle.mi_per_gal, traffic)


def split_segment(length_mi: np.ndarray, kwh_needed: np.ndarray, *, mi_per_kwh: np.ndarray,
                  mi_per_gal: np.ndarray, energy_left: np.ndarray | float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The plug-in hybrid's use of segments entered with ``energy_left`` kWh.

    The battery covers ``min(e, E_rem)`` kWh, which drive ``mu_CD * kwh`` miles; the rest of the
    segment runs on gasoline at ``mu_CS``.

    Parameters
    ----------
    length_mi
        The segments' lengths in miles.
    kwh_needed
        The kWh each would take on electricity alone (``e``).
    mi_per_kwh, mi_per_gal
        The conversion factors of each segment's traffic class (``mu_CD``, ``mu_CS``).
    energy_left
        Usable kWh left as the vehicle enters each segment (``E_rem``; negative counts as 0).

    Returns
    -------
    kwh, gal : numpy.ndarray
        Electricity and gasoline per segment.
    """
    kwh = np.minimum(kwh_needed, np.maximum(energy_left, 0.0))
    gas_miles = np.where(kwh >= kwh_needed, 0.0, length_mi - mi_per_kwh * kwh)
    return kwh, np.maximum(gas_miles, 0.0) / mi_per_gal


def within_charge(vehicle: Vehicle, kwh: np.ndarray | float,
                  usable_kwh: float) -> np.ndarray:
    """Whether trips that take ``kwh`` can be driven on the vehicle's usable energy.

    Only a vehicle ``limited_by_charge`` (battery electric) can fail; a plug-in hybrid goes on on
    gasoline.

    Parameters
    ----------
    vehicle
        The vehicle.
    kwh
        The trips' electricity (NaN for a trip that cannot be made counts as not feasible).
    usable_kwh
        The usable energy at the start.

    Returns
    -------
    numpy.ndarray
        Booleans shaped as ``kwh``.
    """
    if vehicle.limited_by_charge:
        return np.asarray(kwh) <= usable_kwh
    return np.ones(np.shape(kwh), dtype=bool)


#: What ``kept`` holds per network at most, in bytes, the least recently used dropped first: 32
#: vehicles' energy (2 arrays of 8 bytes a segment) on Porto all roads' 125,137 segments, a few on a
#: network of millions of segments, and always the last one made.
MAX_KEPT_BYTES = 64 << 20
_KEPT: weakref.WeakKeyDictionary[Network, LRU] = weakref.WeakKeyDictionary()
_KEPT_LOCK = threading.Lock()


def kept(net: Network, key: Hashable, make: Callable[[], tuple[np.ndarray, ...]]
         ) -> tuple[np.ndarray, ...]:
    """``make()``, per-segment arrays of ``net`` (made read-only), kept under ``key`` for the
    keys used most recently (``MAX_KEPT_BYTES``): what every tree of a vehicle reads again."""
    with _KEPT_LOCK:
        held = _KEPT.setdefault(net, LRU(nbytes=_nbytes, max_bytes=MAX_KEPT_BYTES))
        found = held.get(key)
        if found is not None:
            return found
    found = tuple(make())
    for a in found:
        a.flags.writeable = False
    with _KEPT_LOCK:
        held.max_bytes = MAX_KEPT_BYTES  # the bound as it is now, for every network's table
        held.put(key, found)
    return found


def _nbytes(arrays: tuple[np.ndarray, ...]) -> int:
    return sum(a.nbytes for a in arrays)


def network_energy(net: Network, vehicle: Vehicle) -> tuple[np.ndarray, np.ndarray]:
    """kWh and gallons each segment of ``net`` takes the vehicle (``segment_energy``), kept.

    Only for a vehicle that does not ``switch_to_gasoline``: what its segments take does not
    depend on the charge left.
    """
    return kept(net, ("energy", vehicle.energy_key),
                lambda: segment_energy(vehicle, net.length_mi, net.traffic))


def plug_in_weights(net: Network, vehicle: Vehicle) -> tuple[np.ndarray, np.ndarray]:
    """A plug-in hybrid's kWh per segment on electricity and gallons on gasoline
    (``electricity_kwh``, ``gasoline_gal``), kept: its trees search on both."""
    return kept(net, ("plug-in", vehicle.energy_key),
                lambda: (electricity_kwh(net, vehicle), gasoline_gal(net, vehicle)))
