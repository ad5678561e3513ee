"""Money against time in the study: what a saving costs in minutes, and the share of routes that
change against the fastest route as the value of time rises.

Minutes per dollar saved
------------------------
Over the pairs whose least-cost route is changed against the fastest route (``chunks.changed``),
the least-cost route's extra minutes over the fastest route's, per dollar it saves against it.
The values are counted in ``MINUTE_BINS`` fixed bins (``minute_bins``), so the tallies of any
chunking merge exactly and the quartiles (``bin_quantile``) do not depend on it.

Value-of-time levels
--------------------
At a value of time ``v`` ($/h) a pair's route is *changed* against the fastest route when the
route of least generalized cost ``money + v * hours`` is strictly below the fastest route's
generalized cost (``g_best < g_fast * (1 - TOLERANCE)``), or is within a battery electric
vehicle's charge where the fastest route is not. At ``v = 0`` that is the study's "changed vs
shortest time", which is taken as it is.

Every level is exact:

- A fixed-cost vehicle's (conventional, hybrid, battery electric) generalized cost is additive
  per segment: one tree per origin on ``cost + v * time`` (``search.weight_trees``) gives every
  pair's best route, priced as the study prices every route (``pricing.level_energy``). Where a
  battery electric route of that tree is beyond the charge, the best route within it lies
  between that tree's and the least-cost route's (and the fastest's, when within): the pairs
  those bounds do not decide are decided by the exact per-pair search
  (``pareto.value_of_time_route``), every one of them. Where tolls cost something the
  least-cost route is not the least-energy one, so one beyond the charge does not put every
  route beyond it: those pairs go to the exact search too (a route within the charge where the
  fastest is not is a change; with none within, the least-energy route is the answer).
- A plug-in hybrid's battery term is not additive. Each pair is decided by bounds when they
  suffice: the tree on each segment's cheaper mode plus ``v * time`` is a lower bound on every
  route's generalized cost (a segment costs at least its cheaper mode, a split one between the
  two), and that tree's routes, the least-cost routes and the fastest ones, each priced exactly,
  are upper bounds (another lower bound: the tree on gasoline plus ``v * time``, less the most
  the usable energy can save). A pair is changed when an upper bound is below the fastest
  route's threshold, unchanged when the lower bound is not. The pairs the bounds leave open
  (``open_at_vot:{v}``) are decided by the exact per-pair search on a sample of about 1 in
  ``SEARCH_EVERY`` of them, chosen by a hash of the pair (``searched_at_vot:{v}``): the share is
  then exact between two bounds (open pairs all unchanged, all changed) and estimated within
  them from the sample (``level_share``). With ``SEARCH_EVERY = 1`` it is exact.
"""

from __future__ import annotations

import math
from typing import Callable, Hashable, Iterable, Mapping, Sequence

import numpy as np

from .._checks import VALUE_OF_TIME
from .._errors import VpcroError
from ..core.costs import (
    first_mode_cost_usd,
    plug_in_weights,
    segment_toll_usd,
    tolls_apply,
    within_charge,
)
from ..core.levels import Levels
from ..core.network import Network
from ..core.pareto import value_of_time_route
from ..core.search import Trees, weight_trees
from ..core.vehicles import Prices, Vehicle
from .cases import TOLERANCE, Case
from .pricing import level_energy

#: The study's value-of-time levels by default, in US dollars per hour.
DEFAULT_VALUES_OF_TIME: tuple[float, ...] = (0.0, 5.0, 10.0, 20.0, 30.0)
#: The highest value of time a study takes, in US dollars per hour (any front end's).
MAX_STUDY_VALUE_OF_TIME = VALUE_OF_TIME.high

#: Minutes per dollar saved are counted in ``MINUTE_BINS`` bins: bin 0 holds values below
#: ``MINUTE_LOW`` (0 included: a cheaper route as fast as the fastest), then
#: ``MINUTE_BINS_PER_DECADE`` bins of equal ratio a decade up to ``MINUTE_HIGH``, the last bin
#: holding everything above. A quartile read off the bins is within 1.2 % of the value.
MINUTE_LOW = 0.01
MINUTE_HIGH = 1e7
MINUTE_BINS_PER_DECADE = 100
MINUTE_BINS = 2 + MINUTE_BINS_PER_DECADE * round(math.log10(MINUTE_HIGH / MINUTE_LOW))

#: The pairs a plug-in hybrid's bounds leave open are searched exactly on about 1 in this many
#: of them (``in_search_sample``); 1 searches every open pair (exact, and about 4 ms a pair on
#: the default network: a PHEV20 at SOC 0.4 leaves most of its pairs open).
SEARCH_EVERY = 1024

#: The column of a case's chunk that holds each changed pair's minutes per dollar saved.
MINUTES_COLUMN = "minutes_per_usd_saved"


def changed_key(v: float) -> str:
    """The count (and a chunk's column) of the pairs changed at value of time ``v``."""
    return f"changed_at_vot:{v:g}"


def open_key(v: float) -> str:
    """The count (and a chunk's column) of the pairs a plug-in hybrid's bounds leave open at
    ``v`` (a battery electric vehicle's beyond its charge)."""
    return f"open_at_vot:{v:g}"


def searched_key(v: float) -> str:
    """The count (and a chunk's column) of the open pairs the exact per-pair search decided at
    ``v`` (``in_search_sample``)."""
    return f"searched_at_vot:{v:g}"


def in_search_sample(pair_key: np.ndarray, every: int | None = None) -> np.ndarray:
    """Whether each pair is in the search's sample: about 1 in ``every`` (``SEARCH_EVERY``),
    by a hash of the pair alone (``origin * nodes + destination``, node indices), so that the
    sample does not depend on the chunking; every pair when ``every`` is 1."""
    every = SEARCH_EVERY if every is None else every
    if every <= 1:
        return np.ones(len(pair_key), dtype=bool)
    h = np.asarray(pair_key, dtype=np.uint64) * np.uint64(0x9E3779B97F4A7C15)  # wraps
    return (h >> np.uint64(32)) < np.uint64((1 << 32) // every)


def check_values_of_time(values: Iterable[object], *, where: str = "--values-of-time"
                         ) -> tuple[float, ...]:
    """The study's value-of-time levels, checked: each a finite number of US dollars per hour
    from 0 to ``MAX_STUDY_VALUE_OF_TIME``, none repeated; ascending.

    Raises
    ------
    VpcroError
        Naming the first bad value.
    """
    out: list[float] = []
    for raw in values:
        try:
            v = float(raw)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise VpcroError(f"{where}: {raw!r} is not a number of $/h") from None
        if not math.isfinite(v) or not 0.0 <= v <= MAX_STUDY_VALUE_OF_TIME:
            raise VpcroError(f"{where}: {raw!r} is outside 0 to {MAX_STUDY_VALUE_OF_TIME:g} $/h")
        if v in out:
            raise VpcroError(f"{where}: {v:g} $/h is given twice")
        out.append(v)
    return tuple(sorted(out))


def parse_values_of_time(text: str) -> tuple[float, ...]:
    """``--values-of-time`` as given (comma-separated $/h; empty for none), checked."""
    return check_values_of_time([x.strip() for x in text.split(",") if x.strip()])


def minute_bins(minutes_per_usd: np.ndarray) -> np.ndarray:
    """Each value's bin (``MINUTE_BINS``), from its own value alone."""
    x = np.asarray(minutes_per_usd, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        at = np.floor(np.log10(np.maximum(x, MINUTE_LOW * 1e-3) / MINUTE_LOW)
                      * MINUTE_BINS_PER_DECADE)
    return np.clip(np.where(x < MINUTE_LOW, -1, at) + 1, 0, MINUTE_BINS - 1).astype(np.int64)


def bin_edges(b: int) -> tuple[float, float]:
    """The values bin ``b`` holds, ``[low, high)``."""
    if b == 0:
        return 0.0, MINUTE_LOW
    low = MINUTE_LOW * 10 ** ((b - 1) / MINUTE_BINS_PER_DECADE)
    high = MINUTE_LOW * 10 ** (b / MINUTE_BINS_PER_DECADE) if b < MINUTE_BINS - 1 else math.inf
    return low, high


def bin_quantile(counts: np.ndarray, q: float) -> float | None:
    """The ``q`` quantile (0-1) of the values counted, as its bin's geometric middle (the
    lowest bin's: 0; the top bin's: its low edge); None with no value."""
    counts = np.asarray(counts)
    total = int(counts.sum())
    if not total:
        return None
    b = int(np.searchsorted(np.cumsum(counts), max(1, math.ceil(q * total))))
    low, high = bin_edges(b)
    if b == 0:
        return 0.0
    return low if math.isinf(high) else math.sqrt(low * high)


def minutes_per_usd(cols: Mapping[str, np.ndarray], fastest_time_h: np.ndarray) -> np.ndarray:
    """Each pair's least-cost route's extra minutes over the fastest route per dollar saved
    against it; NaN where the least-cost route is not changed against the fastest."""
    moved = cols["changed_vs_time"]
    saved = cols["time_cost_usd"] - cols["cost_cost_usd"]
    extra = 60.0 * np.maximum(cols["cost_time_h"] - fastest_time_h, 0.0)
    out = np.full(len(moved), np.nan)
    out[moved] = extra[moved] / saved[moved]
    return out


OnPairs = Callable[[Levels, np.ndarray], np.ndarray]


def _priced(t: Trees, net: Network, vehicle: Vehicle, usable: float, prices: Prices,
            on_pairs: OnPairs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Money (tolls included, as ``pricing.price_routes`` adds them), hours and kWh of every
    route of ``t`` on the chunk's pairs."""
    lv = t.levels
    kwh, gal = level_energy(lv, net, vehicle, usable)
    hours = lv.segment_sums(net.time_h)
    money = prices.cost(kwh, gal)
    if tolls_apply(net, prices):
        money = money + lv.segment_sums(segment_toll_usd(net, prices))
    return (on_pairs(lv, money), on_pairs(lv, hours), on_pairs(lv, kwh))


class LevelSearch:
    """The value-of-time levels of one chunk, its trees shared between the cases that can.

    Parameters
    ----------
    net, origins, prices
        As for ``chunks.route_chunk``.
    on_pairs : callable
        Puts values by position of a tree's levels in the chunk's pair order.
    pair_flat : numpy.ndarray
        The chunk's pairs as ``row * n + node``, ascending (the pair order).
    fastest_time_h : numpy.ndarray
        The fastest route's hours, per pair.
    trees : dict, optional
        Where the levels' trees are kept: given, they are shared with the other searches of
        the chunk's parts (``chunks.route_chunk_parts``), of the same origins.
    """

    def __init__(self, net: Network, origins: np.ndarray, prices: Prices, on_pairs: OnPairs,
                 pair_flat: np.ndarray, fastest_time_h: np.ndarray,
                 trees: dict[Hashable, Trees] | None = None):
        self.net, self.origins, self.prices = net, origins, prices
        self.on_pairs, self.pair_flat = on_pairs, pair_flat
        self.fastest_time_h = fastest_time_h
        rows, nodes = np.divmod(pair_flat, net.n_nodes)
        self.sampled = in_search_sample(origins[rows] * net.n_nodes + nodes)
        self._trees: dict[Hashable, Trees] = {} if trees is None else trees

    def _tree(self, key: Hashable, weights: Callable[[], np.ndarray]) -> Trees:
        if key not in self._trees:
            self._trees[key] = weight_trees(self.net, self.origins, weights(),
                                            objective="generalized")
        return self._trees[key]

    def _exact(self, case: Case, v: float, at: np.ndarray) -> np.ndarray:
        """The generalized cost of the best route of the pairs ``at``, one exact search each,
        and whether it is feasible."""
        n = self.net.n_nodes
        rows, dests = np.divmod(self.pair_flat[at], n)
        ids = self.net.node_ids
        g = np.empty(len(at))
        ok = np.empty(len(at), dtype=bool)
        for j, (r, d) in enumerate(zip(rows.tolist(), dests.tolist())):
            route = value_of_time_route(self.net, ids[int(self.origins[r])], ids[d],
                                        case.vehicle, value_of_time=v, soc=case.soc,
                                        prices=self.prices)
            g[j] = route.cost_usd + v * route.time_h
            ok[j] = route.feasible
        return g, ok

    def columns(self, case: Case, cols: Mapping[str, np.ndarray],
                values_of_time: Sequence[float]) -> dict[str, np.ndarray]:
        """A case's columns ``changed_key(v)``, ``open_key(v)`` and ``searched_key(v)`` for
        each level: changed where decided (by the tree or the bounds, or by the search).

        Parameters
        ----------
        case : Case
        cols : mapping
            The case's columns so far (``chunks.Chunk.cases``): its least-cost and fastest
            routes' cost, hours and feasibility.
        values_of_time : sequence of float
            Checked levels ($/h).
        """
        out: dict[str, np.ndarray] = {}
        vehicle, net, prices = case.vehicle, self.net, self.prices
        usable = vehicle.usable_energy_kwh(case.soc)
        fast_g0, fast_ok = cols["time_cost_usd"], cols["time_feasible"]
        for v in values_of_time:
            searched = np.zeros(len(fast_g0), dtype=bool)
            if v == 0.0:
                out[changed_key(v)] = cols["changed_vs_time"]
                out[open_key(v)] = out[searched_key(v)] = searched
                continue
            threshold = (fast_g0 + v * self.fastest_time_h) * (1.0 - TOLERANCE)
            if not vehicle.switches_to_gasoline:
                t = self._tree(("fixed", vehicle.energy_key, v), lambda: (
                    first_mode_cost_usd(net, vehicle, prices) + v * net.time_h))
                money, hours, kwh = _priced(t, net, vehicle, usable, prices, self.on_pairs)
                g = money + v * hours
                ok = np.asarray(within_charge(vehicle, kwh, usable))
                moved = (g < threshold) | (ok & ~fast_ok)
                # A battery electric route beyond the charge. With no route within it (the
                # least-energy route beyond it too) the answer is the least-energy route, not
                # feasible; else the best within it is feasible, below the least-cost route's
                # and the fastest's (when within) and above the tree's: the search only where
                # those bounds leave it open.
                beyond = ~ok & cols["cost_feasible"]
                least_g = cols["cost_cost_usd"] + v * cols["cost_time_h"]
                none_within = ~ok & ~cols["cost_feasible"]
                unsure = np.zeros_like(none_within)
                if tolls_apply(net, prices):
                    # With tolls the least-cost route is not the least-energy one: beyond the
                    # charge, it leaves open whether any route is within it.
                    unsure, none_within = none_within, unsure
                moved[none_within] = least_g[none_within] < threshold[none_within]
                moved[beyond & ~fast_ok] = True
                upper = np.minimum(least_g,
                                   np.where(fast_ok, threshold / (1.0 - TOLERANCE), np.inf))
                moved[beyond & fast_ok & (upper < threshold)] = True
                at = np.flatnonzero(beyond & fast_ok & (upper >= threshold)
                                    & (g * (1.0 - 1e-12) < threshold))
                if len(at):
                    best, _ = self._exact(case, v, at)
                    moved[at] = best < threshold[at]
                searched[at] = True
                # A fastest route within the charge whose generalized cost the tree's does not
                # beat: unchanged whatever the search finds; else the search decides.
                unsure &= ~(fast_ok & (g * (1.0 - 1e-12) >= threshold))
                at = np.flatnonzero(unsure)
                if len(at):
                    best, within = self._exact(case, v, at)
                    moved[at] = (best < threshold[at]) | (within & ~fast_ok[at])
                searched[at] = True
                is_open = searched
            else:
                kwh_seg, gal_seg = plug_in_weights(net, vehicle)
                # A segment's toll is the same in either mode.
                toll = segment_toll_usd(net, prices) if tolls_apply(net, prices) else 0.0
                e_money = prices.cost(kwh_seg, 0.0) + toll
                g_money = prices.cost(0.0, gal_seg) + toll
                cheaper = self._tree(("lower", vehicle.energy_key, v), lambda: (
                    np.minimum(e_money, g_money) + v * net.time_h))
                gas = self._tree(("gas", vehicle.energy_key, v), lambda: (
                    g_money + v * net.time_h))
                # A kWh the battery gives saves at most ``s_down`` dollars of gasoline.
                rho = vehicle.mi_per_kwh / vehicle.mi_per_gal
                s_down = max(0.0, float(np.max(prices.cost(0.0, rho) - prices.cost(1.0, 0.0))))
                # Below every route's generalized cost (kept a hair lower against rounding,
                # so that a pair at the threshold is searched rather than guessed).
                lower = np.maximum(cheaper.value.reshape(-1)[self.pair_flat],
                                   gas.value.reshape(-1)[self.pair_flat] - s_down * usable)
                lower *= 1.0 - 1e-12
                upper = cols["cost_cost_usd"] + v * cols["cost_time_h"]
                for t in (cheaper, gas):
                    money, hours, _ = _priced(t, net, vehicle, usable, prices, self.on_pairs)
                    upper = np.minimum(upper, money + v * hours)
                moved = upper < threshold
                is_open = ~moved & (lower < threshold)
                open_ = np.flatnonzero(is_open & self.sampled)
                if len(open_):
                    g, _ = self._exact(case, v, open_)
                    moved[open_] = g < threshold[open_]
                searched[open_] = True
            # An open pair outside the sample is neither changed nor searched: it is counted
            # open, and the share estimated from the searched ones (``level_share``).
            out[changed_key(v)] = moved
            out[open_key(v)] = is_open
            out[searched_key(v)] = searched
        return out


def level_share(counts: Mapping[str, int], pairs: int, v: float) -> dict[str, float | int | bool]:
    """The share of a case's pairs changed at value of time ``v``, from its merged counts.

    Returns
    -------
    dict
        ``changed_pct`` (the estimate: the decided pairs, plus the open ones at the searched
        ones' rate), ``low_pct`` and ``high_pct`` (exact bounds: no open pair changed, every one
        changed), ``open_pairs``, ``searched_pairs`` and ``exact`` (every open pair searched).
    """
    opened, searched = counts[open_key(v)], counts[searched_key(v)]
    changed = counts[changed_key(v)]  # the decided ones and the searched ones that changed
    hit = counts[f"{changed_key(v)}:searched"]
    decided = changed - hit
    rate = hit / searched if searched else 0.5
    pct = (lambda x: 100.0 * x / pairs if pairs else 0.0)
    return {"changed_pct": pct(decided + rate * opened), "low_pct": pct(decided),
            "high_pct": pct(decided + opened), "open_pairs": opened, "searched_pairs": searched,
            "exact": searched == opened}


def tally_counts(cols: Mapping[str, np.ndarray]) -> dict[str, int]:
    """The value-of-time counts of one case's chunk columns (none without levels)."""
    out: dict[str, int] = {}
    for name, col in cols.items():
        if name.startswith(("changed_at_vot:", "open_at_vot:", "searched_at_vot:")):
            out[name] = int(np.count_nonzero(col))
            if name.startswith("changed_at_vot:"):
                v = name.split(":", 1)[1]
                out[f"{name}:searched"] = int(np.count_nonzero(col & cols[f"searched_at_vot:{v}"]))
    return out


def levels_of(counts: Mapping[str, int]) -> tuple[float, ...]:
    """The value-of-time levels a case's counts hold, ascending."""
    return tuple(sorted(float(k.split(":", 1)[1]) for k in counts
                        if k.startswith("changed_at_vot:") and k.count(":") == 1))
