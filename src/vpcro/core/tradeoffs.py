"""A trip's money-against-time answers as every front end gives them (``vpcro route``,
``vpcro batch``, ``POST /v1/route``): one Pareto search (``pareto.pareto_routes``), the least
generalized-cost route and the cheapest route within a time allowance picked from it, and each
Pareto route's figures against the fastest.

A value of time of 0 asks for no route (the least-cost route is that one); a set whose label cap
cut it (``ParetoSet.truncated``) may miss points, so the two single routes then come from their
own exact searches (which say so when they need a higher cap).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Any, Callable, Hashable, Mapping, Sequence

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


#: How many more digits a label may be given, past its own, to tell it from another.
MORE_DIGITS = 3


def minutes_and_money_text(extra_minutes: float, saving_usd: float, more: int = 0) -> str:
    """A Pareto route's short label against the fastest: ``"+4 min, -$0.31"``.

    Minutes are whole from 1 up and to a tenth from 0.1 up; below that the label gives seconds
    (``"+4 s"``), so that no label reads as no difference. Dollars are to the cent from half a
    cent up, else to a hundredth of a cent, as the command's tables give them. ``more`` gives
    both figures that many more digits (``minutes_and_money_labels`` asks for them).

    >>> minutes_and_money_text(4.2, 0.314), minutes_and_money_text(0.03, 0.0004)
    ('+4 min, -$0.31', '+2 s, -$0.0004')
    >>> minutes_and_money_text(8.64, 0.0312, more=1)
    '+8.6 min, -$0.031'
    """
    if extra_minutes >= 0.95:
        time = f"{extra_minutes:.{more}f} min"
    elif extra_minutes >= 0.095:
        time = f"{extra_minutes:.{1 + more}f} min"
    elif more:
        time = f"{60.0 * extra_minutes:.{more}f} s"
    else:
        time = f"{max(1, round(60.0 * extra_minutes))} s"
    money = (f"{saving_usd:.{2 + more}f}" if saving_usd >= 0.005
             else f"{saving_usd:.{4 + more}f}")
    return f"+{time}, -${money}"


def distinct_texts(text: Callable[[int, int], str], n: int) -> list[str]:
    """``n`` texts, each ``text(k, more)`` with ``more`` digits past its own, raised (up to
    ``MORE_DIGITS``) for the texts that would read alike until none do; texts alike even so
    (equal figures) are told apart by their order: ``"... (2)"`` for the second.

    >>> distinct_texts(lambda k, more: f"{[8.64, 9.21][k]:.{more}f} min", 2)
    ['8.6 min', '9.2 min']
    """
    more = [0] * n
    while True:  # each round raises some ``more``, each at most to MORE_DIGITS
        texts = [text(k, more[k]) for k in range(n)]
        alike = Counter(texts)
        raise_ = [k for k, t in enumerate(texts) if alike[t] > 1 and more[k] < MORE_DIGITS]
        if not raise_:
            break
        for k in raise_:
            more[k] += 1
    seen: Counter[str] = Counter()
    out = []
    for t in texts:
        seen[t] += 1
        out.append(t if seen[t] == 1 else f"{t} ({seen[t]})")
    return out


def minutes_and_money_labels(figures: Sequence[tuple[float, float]]) -> list[str]:
    """The labels of routes (``(extra_minutes, saving_usd)`` each, against the fastest), each
    ``minutes_and_money_text`` and no two alike (``distinct_texts``): ``"+8.6 min, -$0.031"``
    and ``"+9.2 min, -$0.028"`` where both would be ``"+9 min, -$0.03"``.

    >>> minutes_and_money_labels([(8.64, 0.0312), (9.21, 0.0284), (2.0, 0.01)])
    ['+8.6 min, -$0.031', '+9.2 min, -$0.028', '+2 min, -$0.01']
    """
    return distinct_texts(lambda k, more: minutes_and_money_text(*figures[k], more=more),
                          len(figures))


def versus_fastest(s: ParetoSet) -> list[dict[str, Any]]:
    """Each route of the set (cheapest first) against the fastest: ``extra_minutes``,
    ``saving_usd`` (money), whether it is the ``cheapest`` or the ``fastest``, and its
    ``label`` (``minutes_and_money_labels``, no two alike; ``"fastest"`` for the fastest)."""
    fastest = s.fastest
    last = len(s.routes) - 1
    figures = [(60.0 * (r.time_h - fastest.time_h), fastest.cost_usd - r.cost_usd)
               for r in s.routes]
    labels = [*minutes_and_money_labels(figures[:last]), "fastest"]
    return [{"extra_minutes": extra, "saving_usd": saving, "cheapest": k == 0,
             "fastest": k == last, "label": label}
            for k, ((extra, saving), label) in enumerate(zip(figures, labels))]
