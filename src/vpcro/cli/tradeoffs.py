"""``vpcro route``'s money-against-time options: a value of time, a time allowance and the
Pareto set, each from ``core.pareto`` (one search serves all three)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Hashable

import click

from .._checks import Range
from ..core.network import Network
from ..core.pareto import ParetoSet, cheapest_within, pareto_routes, value_of_time_route
from ..core.results import Route
from ..core.vehicles import Prices
from ..study.timevalue import MAX_STUDY_VALUE_OF_TIME
from .options import InRange

#: ``--value-of-time``: the study's range of values of time, so that a route and a study take
#: the same values.
VALUE_OF_TIME = Range("--value-of-time", 0.0, MAX_STUDY_VALUE_OF_TIME, "$/h")
#: ``--max-extra-minutes``: up to ten hours slower than the fastest (beyond is a typing slip).
EXTRA_MINUTES = Range("--max-extra-minutes", 0.0, 600.0, "min")

#: The keys of the extra routes in ``--format json``'s ``routes``.
VALUE_OF_TIME_KEY = "value_of_time"
WITHIN_KEY = "within"


def tradeoff_options(f):
    """Add ``--value-of-time``, ``--max-extra-minutes`` and ``--pareto`` to a command."""
    f = click.option("--pareto", "show_pareto", is_flag=True, default=False,
                     help="Also give the Pareto set of money against time: every route no "
                          "other is both cheaper and faster than.")(f)
    f = click.option("--max-extra-minutes", type=InRange(EXTRA_MINUTES), default=None,
                     help="Also give the cheapest route at most this many minutes slower than "
                          "the fastest.")(f)
    return click.option("--value-of-time", type=InRange(VALUE_OF_TIME), default=0.0,
                        show_default=True,
                        help="Also give the route of least money + this many $/h x hours "
                             "(0: none beside the least-cost route).")(f)


@dataclass(frozen=True)
class Tradeoffs:
    """What the options asked for: extra routes (key, label, route) and the Pareto set."""

    extra: tuple[tuple[str, str, Route], ...]
    pareto: ParetoSet | None


def tradeoffs(net: Network, origin: Hashable, destination: Hashable, route: Route, *,
              value_of_time: float, max_extra_minutes: float | None, show_pareto: bool,
              prices: Prices) -> Tradeoffs:
    """The routes the options ask for, on the trip (and vehicle, charge) of ``route``."""
    if not value_of_time and max_extra_minutes is None and not show_pareto:
        return Tradeoffs((), None)
    vehicle, soc = route.vehicle, route.soc
    s = pareto_routes(net, origin, destination, vehicle, soc=soc, prices=prices)
    extra: list[tuple[str, str, Route]] = []
    if value_of_time:
        # From the set's points without a new search, unless a label cap may have cut them:
        # the exact search then answers (or says it needs a higher cap).
        r = (value_of_time_route(net, origin, destination, vehicle, soc=soc, prices=prices,
                                 value_of_time=value_of_time) if s.truncated
             else s.for_value_of_time(value_of_time))
        extra.append((VALUE_OF_TIME_KEY, f"value of time ${value_of_time:g}/h", r))
    if max_extra_minutes is not None:
        r = (cheapest_within(net, origin, destination, vehicle, soc=soc, prices=prices,
                             extra_minutes=max_extra_minutes) if s.truncated
             else s.within(extra_minutes=max_extra_minutes))
        extra.append((WITHIN_KEY, f"within {max_extra_minutes:g} min", r))
    return Tradeoffs(tuple(extra), s if show_pareto else None)


def pareto_rows(s: ParetoSet) -> list[dict[str, Any]]:
    """Each route of the set (cheapest first) as JSON-ready figures, with its extra minutes
    and its saving against the fastest, and whether it is the cheapest or the fastest."""
    fastest = s.fastest
    last = len(s.routes) - 1
    return [{**r.to_dict(segments=False),
             "minutes": 60.0 * r.time_h,
             "extra_minutes": 60.0 * (r.time_h - fastest.time_h),
             "saving_usd": fastest.cost_usd - r.cost_usd,
             "cheapest": k == 0, "fastest": k == last}
            for k, r in enumerate(s.routes)]


def pareto_lines(s: ParetoSet) -> list[str]:
    """The set as text: a heading, then one line a route, cheapest first."""
    shown = (f"{len(s.routes)} routes" if not s.thinned
             else f"{len(s.routes)} of its {s.size} routes")
    head = f"Pareto set, money against time ({shown}" + (
        "; a label cap was reached: it may miss routes" if s.truncated else "") + "):"
    lines = [head]
    for row in pareto_rows(s):
        marks = [m for m in ("cheapest", "fastest") if row[m]]
        lines.append(f"  {row['minutes']:7.1f} min  ${row['cost_usd']:.4f}  "
                     f"+{row['extra_minutes']:.1f} min, -${row['saving_usd']:.4f}"
                     + (f"  ({', '.join(marks)})" if marks else ""))
    return lines
