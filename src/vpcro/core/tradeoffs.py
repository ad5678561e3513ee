"""A trip's money-against-time answers as every front end gives them (``vpcro route``,
``vpcro batch``, ``POST /v1/route``): one Pareto search (``pareto.pareto_routes``), the least
generalized-cost route and the cheapest route within a time allowance picked from it, and each
Pareto route's figures against the fastest.

A value of time of 0 asks for no route (the least-cost route is that one); a set whose label cap
cut it (``ParetoSet.truncated``) may miss points, so the two single routes then come from their
own exact searches (which say so when they need a higher cap).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Hashable, Mapping

from .network import Network
from .pareto import PARETO_OBJECTIVE, ParetoSet, cheapest_within, pareto_routes, value_of_time_route
from .results import Route
from .vehicles import Prices, Vehicle

#: The keys under which the two routes join a front end's strategies' routes.
VALUE_OF_TIME_KEY = "value_of_time"
WITHIN_KEY = "within"
#: Each money-against-time route's name as a strategy (``vocabulary.STRATEGY_LABELS``'s
#: companions), by its key.
STRATEGY_LABELS: Mapping[str, str] = {VALUE_OF_TIME_KEY: "least generalized cost",
                                      WITHIN_KEY: "cheapest within the time allowance",
                                      PARETO_OBJECTIVE: "Pareto, money against time"}


@dataclass(frozen=True, eq=False)
class Tradeoffs:
    """What a trip's money-against-time options asked for.

    Attributes
    ----------
    pareto
        The Pareto set searched.
    value_of_time
        The route of least money + value of time x hours, or None when the value was 0.
    within
        The cheapest route within the time allowance, or None when none was given.
    """

    pareto: ParetoSet
    value_of_time: Route | None = None
    within: Route | None = None

    def routes(self) -> dict[str, Route]:
        """The single routes asked for, by ``VALUE_OF_TIME_KEY`` and ``WITHIN_KEY``."""
        out = {VALUE_OF_TIME_KEY: self.value_of_time, WITHIN_KEY: self.within}
        return {k: r for k, r in out.items() if r is not None}


def asks_for_tradeoffs(value_of_time: float, extra_minutes: float | None,
                       extra_percent: float | None = None, pareto: bool = False) -> bool:
    """Whether any money-against-time answer is asked for (else no search is made)."""
    return bool(value_of_time) or extra_minutes is not None or extra_percent is not None \
        or pareto


def tradeoffs(net: Network, origin: Hashable, destination: Hashable, vehicle: Vehicle | str, *,
              soc: float, prices: Prices = Prices(), value_of_time: float = 0.0,
              extra_minutes: float | None = None, extra_percent: float | None = None,
              vehicles: Mapping[str, Vehicle] | None = None) -> Tradeoffs:
    """The Pareto set of a trip and the routes picked from it.

    Parameters
    ----------
    net, origin, destination, vehicle, soc, prices, vehicles
        As for ``pareto.pareto_routes`` (nodes already placed on the network).
    value_of_time
        US dollars per hour; above 0, the least generalized-cost route is added.
    extra_minutes, extra_percent
        At most one: the cheapest route at most this much slower than the fastest is added.

    Returns
    -------
    Tradeoffs

    Raises
    ------
    VpcroError
        As ``pareto.pareto_routes``, ``pareto.value_of_time_route`` and
        ``pareto.cheapest_within``.
    """
    trip = dict(soc=soc, prices=prices, vehicles=vehicles)
    s = pareto_routes(net, origin, destination, vehicle, **trip)
    vot = within = None
    if value_of_time:
        vot = (value_of_time_route(net, origin, destination, vehicle,
                                   value_of_time=value_of_time, **trip) if s.truncated
               else s.for_value_of_time(value_of_time))
    if extra_minutes is not None or extra_percent is not None:
        limit = dict(extra_minutes=extra_minutes, extra_percent=extra_percent)
        within = (cheapest_within(net, origin, destination, vehicle, **limit, **trip)
                  if s.truncated else s.within(**limit))
    return Tradeoffs(s, vot, within)


def minutes_and_money_text(extra_minutes: float, saving_usd: float) -> str:
    """A Pareto route's short label against the fastest: ``"+4 min, -$0.31"``.

    Minutes are whole from 1 up and to a tenth from 0.1 up; below that the label gives seconds
    (``"+4 s"``), so that no label reads as no difference. Dollars are to the cent from half a
    cent up, else to a hundredth of a cent, as the command's tables give them.

    >>> minutes_and_money_text(4.2, 0.314), minutes_and_money_text(0.03, 0.0004)
    ('+4 min, -$0.31', '+2 s, -$0.0004')
    """
    if extra_minutes >= 0.95:
        time = f"{extra_minutes:.0f} min"
    elif extra_minutes >= 0.095:
        time = f"{extra_minutes:.1f} min"
    else:
        time = f"{max(1, round(60.0 * extra_minutes))} s"
    money = f"{saving_usd:.2f}" if saving_usd >= 0.005 else f"{saving_usd:.4f}"
    return f"+{time}, -${money}"


def versus_fastest(s: ParetoSet) -> list[dict[str, Any]]:
    """Each route of the set (cheapest first) against the fastest: ``extra_minutes``,
    ``saving_usd`` (money), whether it is the ``cheapest`` or the ``fastest``, and its
    ``label`` (``minutes_and_money_text``; ``"fastest"`` for the fastest)."""
    fastest = s.fastest
    last = len(s.routes) - 1
    out = []
    for k, r in enumerate(s.routes):
        extra = 60.0 * (r.time_h - fastest.time_h)
        saving = fastest.cost_usd - r.cost_usd
        out.append({"extra_minutes": extra, "saving_usd": saving, "cheapest": k == 0,
                    "fastest": k == last,
                    "label": "fastest" if k == last else minutes_and_money_text(extra, saving)})
    return out
