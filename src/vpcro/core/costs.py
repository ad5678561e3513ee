"""Per-segment weights for each objective and vehicle: pure functions of a network and a vehicle.

Costs that depend on the battery's state along a route (the plug-in hybrid's switch from
electricity to gasoline, the battery electric vehicle's energy limit) are not per-segment weights;
they are applied by ``search`` (finding routes) and ``routes`` (pricing a route), both on top of
the arrays here.
"""

from __future__ import annotations

import numpy as np

from .._errors import VpcroError
from .network import Network
from .vehicles import Prices, Vehicle
from .vocabulary import OBJECTIVES, check_objective  # noqa: F401  (re-exported)


def electricity_kwh(net: Network, vehicle: Vehicle) -> np.ndarray:
    """kWh each segment takes in charge-depleting operation: ``d / mu_CD(class)``."""
    if vehicle.mi_per_kwh is None:
        raise VpcroError(f"vehicle {vehicle.name!r} ({vehicle.kind}) has no electric mode")
    return net.length_mi / np.take(vehicle.mi_per_kwh, net.traffic)


def gasoline_gal(net: Network, vehicle: Vehicle) -> np.ndarray:
    """Gallons each segment takes in charge-sustaining operation: ``d / mu_CS(class)``."""
    if vehicle.mi_per_gal is None:
        raise VpcroError(f"vehicle {vehicle.name!r} ({vehicle.kind}) has no gasoline mode")
    return net.length_mi / np.take(vehicle.mi_per_gal, net.traffic)


def static_weights(net: Network, objective: str) -> np.ndarray:
    """Segment weights of the vehicle-independent objectives: miles or hours."""
    if objective == "distance":
        return net.length_mi
    if objective == "time":
        return net.time_h
    raise VpcroError(f"objective {objective!r} has no vehicle-independent weights")


def first_mode_cost_usd(net: Network, vehicle: Vehicle, prices: Prices) -> np.ndarray:
    """Each segment's cost in the vehicle's first mode: electricity for plug-ins, else gasoline.

    This is the exact segment cost for conventional, hybrid and battery electric vehicles, and the
    plug-in hybrid's cost while its battery lasts.
    """
    if vehicle.uses_battery:
        return prices.electricity_usd_per_kwh * electricity_kwh(net, vehicle)
    return prices.gasoline_usd_per_gal * gasoline_gal(net, vehicle)


def split_segment(length_mi: np.ndarray, kwh_needed: np.ndarray, mi_per_kwh: np.ndarray,
                  mi_per_gal: np.ndarray, energy_left: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The plug-in hybrid's use of one segment entered with ``energy_left`` kWh.

    Returns ``(kwh, gal)``: the battery covers ``min(e, E_rem)`` kWh, which drive
    ``mu_CD * kwh`` miles; the rest of the segment runs on gasoline at ``mu_CS``. Search and route
    pricing both call this, so that a route's searched and priced costs agree to the last bit.
    """
    kwh = np.minimum(kwh_needed, np.maximum(energy_left, 0.0))
    gas_miles = np.where(kwh >= kwh_needed, 0.0, length_mi - mi_per_kwh * kwh)
    return kwh, np.maximum(gas_miles, 0.0) / mi_per_gal
