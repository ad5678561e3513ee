"""``vpcro route``'s money-against-time options: a value of time, a time allowance and the
Pareto set, each from ``core.tradeoffs`` (one search serves all three); ``vpcro batch`` takes
the first two."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Hashable

import click

from .. import _checks
from .._checks import Range
from ..core import tradeoffs as core
from ..core.network import Network
from ..core.pareto import ParetoSet
from ..core.results import Route
from ..core.tradeoffs import VALUE_OF_TIME_KEY, WITHIN_KEY, distinct_texts, versus_fastest
from ..core.vehicles import Prices
from .options import InRange

#: ``--value-of-time``: the range of every front end's value of time (``_checks``), so that a
#: route, a batch, the service and a study take the same values.
VALUE_OF_TIME: Range = _checks.VALUE_OF_TIME
#: ``--max-extra-minutes``: up to ten hours slower than the fastest (beyond is a typing slip).
EXTRA_MINUTES: Range = _checks.EXTRA_MINUTES

def value_of_time_options(f):
    """Add ``--value-of-time`` and ``--max-extra-minutes`` to a command."""
    f = click.option("--max-extra-minutes", type=InRange(EXTRA_MINUTES), default=None,
                     help="Also give the cheapest route at most this many minutes slower than "
                          "the fastest.")(f)
    return click.option("--value-of-time", type=InRange(VALUE_OF_TIME), default=0.0,
                        show_default=True,
                        help="Also give the route of least money + this many $/h x hours "
                             "(0: none beside the least-cost route).")(f)


def tradeoff_options(f):
    """Add ``--value-of-time``, ``--max-extra-minutes`` and ``--pareto`` to a command."""
    f = click.option("--pareto", "show_pareto", is_flag=True, default=False,
                     help="Also give the Pareto set of money against time: every route no "
                          "other is both cheaper and faster than.")(f)
    return value_of_time_options(f)


@dataclass(frozen=True)
class Tradeoffs:
    """What the options asked for: extra routes (key, label, route) and the Pareto set."""

    extra: tuple[tuple[str, str, Route], ...]
    pareto: ParetoSet | None


def tradeoffs(net: Network, origin: Hashable, destination: Hashable, route: Route, *,
              value_of_time: float, max_extra_minutes: float | None, show_pareto: bool,
              prices: Prices) -> Tradeoffs:
    """The routes the options ask for, on the trip (and vehicle, charge) of ``route``."""
    if not core.asks_for_tradeoffs(value_of_time, max_extra_minutes, pareto=show_pareto):
        return Tradeoffs((), None)
    found = core.tradeoffs(net, origin, destination, route.vehicle, soc=route.soc,
                           prices=prices, value_of_time=value_of_time,
                           extra_minutes=max_extra_minutes)
    extra: list[tuple[str, str, Route]] = []
    if found.value_of_time is not None:
        extra.append((VALUE_OF_TIME_KEY, f"value of time ${value_of_time:g}/h",
                      found.value_of_time))
    if found.within is not None:
        extra.append((WITHIN_KEY, f"within {max_extra_minutes:g} min", found.within))
    return Tradeoffs(tuple(extra), found.pareto if show_pareto else None)


def pareto_rows(s: ParetoSet) -> list[dict[str, Any]]:
    """Each route of the set (cheapest first) as JSON-ready figures, with its extra minutes
    and its saving against the fastest, and whether it is the cheapest or the fastest
    (``core.tradeoffs.versus_fastest``)."""
    return [{**r.to_dict(segments=False), "minutes": 60.0 * r.time_h,
             **{k: v for k, v in row.items() if k != "label"}}
            for r, row in zip(s.routes, versus_fastest(s))]


def pareto_lines(s: ParetoSet) -> list[str]:
    """The set as text: a heading, then one line a route, cheapest first."""
    shown = (f"{len(s.routes)} routes" if not s.thinned
             else f"{len(s.routes)} of its {s.size} routes")
    head = f"Pareto set, money against time ({shown}" + (
        "; a label cap was reached: it may miss routes" if s.truncated else "") + "):"
    rows = pareto_rows(s)
    # The figures to a tenth of a minute and a hundredth of a cent, more where two read alike.
    said = distinct_texts(lambda k, more: (
        f"{rows[k]['minutes']:7.{1 + more}f} min  ${rows[k]['cost_usd']:.{4 + more}f}  "
        f"+{rows[k]['extra_minutes']:.{1 + more}f} min, -${rows[k]['saving_usd']:.{4 + more}f}"),
        len(rows))
    lines = [head]
    for row, text in zip(rows, said):
        marks = [m for m in ("cheapest", "fastest") if row[m]]
        lines.append(f"  {text}" + (f"  ({', '.join(marks)})" if marks else ""))
    return lines
