"""Money against time for one trip, exactly: the Pareto set of (money, time), the least
generalized cost (money + value of time x hours) and the cheapest route at most some minutes (or
percent) slower than the fastest (model.md, "Tolls, value of time and the money/time
trade-off").

The searches
------------
All are best-first label searches over the network's arrays, compiled (``kernels``), guided by
exact lower bounds to the destination (one reverse Dijkstra per bound: the time, and the money of
each segment's cheapest mode) and bounded by the fastest route, whose point no route beats in
time. A fixed-cost vehicle's two bounds (without tolls on a battery electric one) are each an A*
towards the origin on landmarks (``kernels.Bound``, guided): it settles only about the nodes a
route within the bound's limit can pass, and gives each the whole run's distance, to the bit:

- **Fixed-cost vehicles** (conventional, hybrid, battery electric): labels ``(money, time)``
  popped in lexicographic order of their bounds, a label dropped when its time is no less than
  that of the last label settled at its node or at the destination (bi-objective A*, Hernandez
  et al. 2020): every label popped at the destination is a new Pareto point. A battery electric
  vehicle's money is a price times its kWh, so a label that beats another in money has also
  used less energy, and when the fastest route is within the charge so is every route not
  beaten by it; when it is not, a label is also dropped when its kWh plus the least kWh to the
  destination exceed the usable energy, and a route counts only within it.
- **Battery electric vehicles where tolls cost something** (``costs.tolls_apply``): money is
  then a price times the kWh plus the tolls, so it no longer orders the energy, and the labels
  are ``(money, time, kWh used)``. A label is dropped at its node only when one settled there
  is no worse in all three (each segment adds the same money, time and kWh to both, so every
  continuation of the dropped one is matched by the same continuation of the other, in money
  and time, within the charge whenever it is; the rule is transitive, so a label dropped is
  covered by one kept), or when its bounds are no better than a point settled at the
  destination (a point within the charge: energy no longer matters there). Every label whose
  kWh plus the least kWh to the destination exceed the usable energy is dropped, so a route
  counts only within the charge; with none within it (the least kWh from the origin beyond
  it) the answer is the least-energy route, not feasible. The fastest route bounds the search
  only when it is within the charge; when it also costs less than the usable energy's worth
  (price x usable kWh), the search is the two-value one above without the energy: a route not
  beaten by the fastest costs less than that, so its kWh, at most its money over the price,
  are within the charge, and a label dropped for one no worse in money and time is matched by
  that one's continuations, each within the charge or beaten by the fastest route. The same
  holds label by label: a settled label of money ``c`` and ``k`` kWh with ``k + (c_f - c) /
  p_ele`` within the charge (``c_f`` the fastest route's money, within the charge) drops any
  label no better in money and time, whatever its kWh (a continuation that keeps the dropped
  one's route below ``c_f`` costs less than ``c_f - c``, so takes less than ``(c_f - c) /
  p_ele`` kWh).
- **Plug-in hybrids**: labels ``(money, time, energy left)``, a label dropped when another at its
  node makes it unnecessary by model.md's rule (``t1 <= t2`` and ``c1 + s_up max(0, E1 - E2) +
  s_down max(0, E2 - E1) <= c2``), which is transitive, so a label dropped is always covered by
  one kept.
- **Least generalized cost** ``money + v * hours``: for a fixed-cost vehicle the lightest
  route on ``money + v * time`` (``point.PointEngine.weighted_path``: a Dijkstra tree, or on a
  network whose hierarchy pays, that metric customized once it is asked for often enough,
  within ``cch.GAP`` as every point query); a battery electric route outside its
  charge then gives way to the least generalized cost over the Pareto set of routes within it
  (every such route is weakly beaten by one of them). For a plug-in hybrid, first the same
  query on the cheaper mode's money (``lower``) plus ``v * time``, a lower bound of its
  generalized cost on every path: when the battery covers the route it gives, all of it priced
  on electricity, that route is the answer (``_all_electric_route`` proves it; as exact as a
  least-cost point query, whose all-electric phase it mirrors). The query is skipped where
  landmark bounds on kWh say that no route is within the charge. Otherwise labels ``(generalized
  cost, energy left)`` with the same rule without its time condition, popped by A* on landmark
  bounds (``LANDMARKS`` nodes' distances on time and on each mode's money, once per network
  and vehicle, summed as ``money + v * time``: the reverse Dijkstra runs of exact bounds would
  cost as much as the search they would guide): the first label popped at the destination is
  the answer. Once the network's hierarchy has the two metrics ``lower + v * time`` and ``gas
  + v * time`` customized (``point.PointEngine.paid_metrics``: the rule every metric follows,
  the label searches done without them counted towards them), the bounds are instead each
  node's least weight to the destination on them, exactly (``kernels.hierarchy_bounds``):
  made only where the search reads them, each from its ancestors in the elimination tree
  (about 700 of Porto all roads' 52,035 nodes a trip, against a Dijkstra tree's whole
  network), they leave the search a hundred labels or so where the landmarks' left
  thousands. Both are lower bounds of the same two quantities (the rest of a route on
  ``lower`` plus time bounds its generalized cost for any charge; on ``gas`` plus time, less
  ``s_down`` times the charge left, by model.md's rule), consistent (a least weight to the
  destination changes along a segment by at most the segment's weight), scaled down by
  ``kernels.SHRINK`` (or less, on a network so large that a sum's rounding could pass it) so
  that rounding cannot lift them above a route's key as the search sums it, and 0 at the
  destination; so the first label popped there is an answer whichever guides the search.
- **The cheapest route at most X slower**: the Pareto search with every label whose time bound
  passes the limit dropped; the first label at the destination is the answer.

Tolls (``costs.segment_toll_usd``) are a fixed sum per segment, the same for every vehicle: a
conventional or hybrid vehicle's money per segment and a plug-in hybrid's on either mode include
the segment's toll, which leaves every argument above as it is (a plug-in hybrid's rule is the
one ``search.plug_in_hybrid_labels`` searches with tolls).

Every Pareto-optimal point is reached by a simple path (a cycle costs time and, in money, no
less than the energy it takes is worth later), so the sets match brute force over simple paths.
Each route is returned priced by ``pricing.price_routes`` (the search's sums are the same float
additions in the same order, so the figures agree to the last bit).

Ties: two routes whose money and time agree within a relative ``TIE`` are one point (the first
found is kept), and a route within ``TIE`` of another's money and slower, or of its time and
dearer, is not in the set.

Bounds on work and output: at most ``max_labels_per_node`` labels are settled at one node (the
set says ``truncated`` when a label was dropped for that, and the single-route answers raise),
so a search settles at most that many times the network's nodes whatever its values; at most
``max_routes`` routes are returned (``thin`` says how they are chosen).
"""

from __future__ import annotations

import math
from fractions import Fraction
import threading
import time
import weakref
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Hashable, Mapping, Sequence

import numpy as np

from .._errors import NoRouteError, VpcroError
from .._lru import LRU
from .costs import charge_depleting_kwh, segment_energy, segment_toll_usd, tolls_apply
from .network import Network
from .point import _own, engine
from .pricing import price_routes
from .results import Route
from .vehicles import DEFAULT_SOC, Prices, Vehicle, check_soc, resolve_vehicle

if TYPE_CHECKING:
    from . import kernels

#: Relative tolerance within which two routes' money (or time) count as equal.
TIE = 1e-9
#: Routes a Pareto set returns by default (the cheapest and the fastest always among them).
DEFAULT_MAX_ROUTES = 12
#: Labels settled at one node at most, by default: far above the Pareto sets of a city's trips
#: (tens of points), and what keeps a search within this many times the network's nodes.
DEFAULT_MAX_LABELS_PER_NODE = 256
#: The highest value of time accepted, in US dollars per hour.
MAX_VALUE_OF_TIME = 100_000.0
#: The objectives the routes of this module carry (``Route.objective``).
PARETO_OBJECTIVE = "pareto"
GENERALIZED_OBJECTIVE = "generalized"
WITHIN_OBJECTIVE = "within"

_INF = math.inf
_NONE = np.empty(0)  # an array a kernel is given where it reads none
_NO_MARKS = (np.empty((0, 0)),) * 6  # no landmarks: the bounds are given
#: No hierarchy's bounds (``kernels.hierarchy_bounds``'s arrays, empty, of their types).
_NO_TREE = (np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int32),
            np.empty(0, dtype=np.int32), np.empty(0, dtype=np.int64), *(np.empty(0),) * 6,
            np.empty(0, dtype=np.int64))


def _kernels():
    """``kernels``, imported on first use: importing numba takes most of a second, which a
    process that asks for no money-against-time search should not pay."""
    global _KERNELS
    if _KERNELS is None:  # the import statement costs microseconds even when done
        from . import kernels
        _KERNELS = kernels
    return _KERNELS


_KERNELS: Any = None


@dataclass(frozen=True, eq=False)
class ParetoSet:
    """The routes of one trip that no other route beats in both money and time.

    Attributes
    ----------
    routes
        Priced routes, cheapest first (so time falls along them): all the Pareto points, or
        ``max_routes`` of them chosen by ``thin``.
    size
        How many Pareto points the search found (``len(routes)`` unless thinned).
    truncated
        True when a node's label cap dropped a label: the set may then miss points (each route
        is still a real, priced route).
    feasible
        False for a battery electric vehicle that has no route within its charge: ``routes``
        then holds the least-energy route alone, not feasible (without tolls, the least-cost
        route ``vpcro.route`` returns).
    labels
        Labels the search settled (its work).
    points
        Every point found, cheapest first, as (money, time, segments): what
        ``for_value_of_time`` and ``within`` choose from, whatever was thinned (the money and
        time are the search's sums, those of the routes priced from them).
    """

    routes: tuple[Route, ...]
    size: int
    truncated: bool
    feasible: bool
    labels: int
    points: tuple[tuple[float, float, np.ndarray], ...] = field(repr=False, default=())
    _context: tuple = field(repr=False, default=())
    _kept: tuple[int, ...] = field(repr=False, default=())  # the points ``routes`` are

    @property
    def cheapest(self) -> Route:
        """The least-cost route (the least generalized cost at a value of time of 0)."""
        return self.routes[0]

    @property
    def fastest(self) -> Route:
        """The fastest route (the cheapest of the fastest)."""
        return self.routes[-1]

    @property
    def thinned(self) -> bool:
        """Whether ``routes`` holds fewer than all the points found."""
        return len(self.routes) < self.size

    def for_value_of_time(self, value_of_time: float) -> Route:
        """The route of least ``money + value_of_time * hours``, picked from the set without a
        new search (from every point found, not only those returned).

        Parameters
        ----------
        value_of_time
            US dollars per hour, ``>= 0``.

        Returns
        -------
        Route
            Of all the points found, the one of least generalized cost (the cheaper on a tie).
        """
        v = check_value_of_time(value_of_time)
        best = min(range(len(self.points)),
                   key=lambda k: (self.points[k][0] + v * self.points[k][1], k))
        return self._route_of(best, GENERALIZED_OBJECTIVE)

    def within(self, *, extra_minutes: float | None = None,
               extra_percent: float | None = None) -> Route:
        """The cheapest route at most ``extra_minutes`` (or ``extra_percent``) slower than the
        fastest, picked from every point found.

        Exact unless ``truncated``: the cheapest route within a time limit is the slowest
        Pareto point within it.

        Returns
        -------
        Route
        """
        limit = _time_limit(self.points[-1][1], extra_minutes, extra_percent)
        k = next(k for k, p in enumerate(self.points) if p[1] <= limit)
        return self._route_of(k, WITHIN_OBJECTIVE)

    def value_of_time_ranges(self) -> tuple[tuple[float, float | None, int], ...]:
        """Which of ``routes`` each value of time picks, as ``for_value_of_time`` does (over all
        the points found, a tie to the cheaper): ``(from, to, k)`` says that for every value
        of time ``v`` with ``from <= v < to`` (to None: no end), in $/h, the least generalized
        cost route is ``routes[k]``. The ends are the breakpoints of the points' lower convex
        hull (``lower_hull``), computed exactly and rounded once to floats; at an end itself
        the two routes' generalized costs are equal (``for_value_of_time`` then picks the
        cheaper).

        Every hull corner is among ``routes`` unless the hull has more than ``max_routes``
        corners (``thin``); a corner left out is then given as the returned route nearest to
        it in time, so a range may name a route that is not the exact answer.

        Returns
        -------
        tuple of (float, float or None, int)
            From 0 up, contiguous; consecutive ranges name different routes.
        """
        hull = lower_hull(self.points)
        ends = [0.0, *(float(b) for b in _breakpoints(self.points, hull)), None]
        kept = self._kept or tuple(range(len(self.routes)))
        out: list[tuple[float, float | None, int]] = []
        for i, h in enumerate(hull):
            k = kept.index(h) if h in kept else min(
                range(len(kept)), key=lambda j: (abs(self.points[kept[j]][1]
                                                     - self.points[h][1]), j))
            if out and out[-1][2] == k:
                out[-1] = (out[-1][0], ends[i + 1], k)
            else:
                out.append((ends[i], ends[i + 1], k))
        return tuple(out)

    def _route_of(self, k: int, objective: str) -> Route:
        if k in self._kept:
            return _retitled(self.routes[self._kept.index(k)], objective)
        net, vehicle, soc, prices, origin = self._context
        return price_routes(net, [self.points[k][2]], vehicle, soc=soc, prices=prices,
                            objective=objective, origins=[origin])[0]

    def to_dict(self, *, segments: bool = False) -> dict[str, Any]:
        """The set as JSON-ready values: its flags and each route's ``to_dict``."""
        return {"size": self.size, "thinned": self.thinned, "truncated": self.truncated,
                "feasible": self.feasible,
                "routes": [r.to_dict(segments=segments) for r in self.routes]}


def _retitled(r: Route, objective: str) -> Route:
    return r if r.objective == objective else replace(r, objective=objective)


def check_value_of_time(value: object, *, where: str = "value_of_time") -> float:
    """A value of time in US dollars per hour, checked.

    Raises
    ------
    VpcroError
        Unless a finite number from 0 to ``MAX_VALUE_OF_TIME``.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise VpcroError(f"{where} must be a number of US dollars per hour, got {value!r}")
    v = float(value)
    if not 0.0 <= v <= MAX_VALUE_OF_TIME:
        raise VpcroError(f"{where} must be from 0 to {MAX_VALUE_OF_TIME:g} $/h, got {value!r}")
    return v


def _time_limit(fastest_h: float, extra_minutes: float | None,
                extra_percent: float | None) -> float:
    """The latest arrival allowed, in hours, ``TIE`` included."""
    if (extra_minutes is None) == (extra_percent is None):
        raise VpcroError("give exactly one of extra_minutes and extra_percent")
    name, value = (("extra_minutes", extra_minutes) if extra_minutes is not None
                   else ("extra_percent", extra_percent))
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
            or not 0.0 <= float(value) < _INF:
        raise VpcroError(f"{name} must be a finite number >= 0, got {value!r}")
    limit = fastest_h + float(value) / 60.0 if extra_minutes is not None \
        else fastest_h * (1.0 + float(value) / 100.0)
    return limit * (1.0 + TIE)


def _check_count(value: object, name: str, least: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
        raise VpcroError(f"{name} must be an integer >= {least}, got {value!r}")
    return int(value)


# --- what a search reads: the network's arrays and a vehicle's weights --------------------------

@dataclass(frozen=True, eq=False)
class _Graph:
    """The network's CSR as the kernels read it (int64 and float64 arrays), and its reverse:
    for each node the tails of the segments into it and those segments' numbers, and
    ``rev_time`` their times in that order; ``seg`` numbers the segments (the forward CSR as a
    reverse one, for ``kernels.Bound``)."""

    indptr: np.ndarray
    head: np.ndarray
    time: np.ndarray
    rev_indptr: np.ndarray
    rev_tail: np.ndarray
    rev_seg: np.ndarray
    seg: np.ndarray
    rev_time: np.ndarray


@dataclass(frozen=True, eq=False)
class _Weights:
    """A vehicle's per-segment figures under some prices, by ``costs.segment_energy``.

    ``money`` is each segment's cost in the vehicle's first mode (for a plug-in hybrid, on
    electricity), ``gas`` a plug-in hybrid's on gasoline, ``kwh`` the electricity a segment
    takes on electricity alone (a battery electric vehicle's or a plug-in hybrid's); ``lower``
    a lower bound on a segment's money, the money itself for a fixed-cost vehicle. ``s_up``,
    ``s_down`` are the slopes of model.md's dominance rule, and ``length``, ``mi_per_kwh``,
    ``mi_per_gal``, ``toll`` each segment's, for a plug-in hybrid's split. Every money includes
    the segment's toll. ``rev_lower``, ``rev_kwh``, ``rev_gas``: ``lower``, ``kwh``, ``gas`` in
    the order of the reverse CSR (``_Graph.rev_seg``), as the bounds read them.
    """

    money: np.ndarray
    lower: np.ndarray
    kwh: np.ndarray | None = None
    gas: np.ndarray | None = None
    s_up: float = 0.0
    s_down: float = 0.0
    length: np.ndarray | None = None
    mi_per_kwh: np.ndarray | None = None
    mi_per_gal: np.ndarray | None = None
    toll: np.ndarray | None = None
    rev_lower: np.ndarray | None = None
    rev_kwh: np.ndarray | None = None
    rev_gas: np.ndarray | None = None


_KEPT: weakref.WeakKeyDictionary[Network, LRU] = weakref.WeakKeyDictionary()
_LOCK = threading.Lock()
#: Vehicles (with their prices) whose figures are kept per network, the least recently used
#: dropped first: 8 bytes a value, 1 MB an array on Porto all roads' 125,137 segments, a
#: plug-in hybrid's eleven arrays 11 MB, and a vehicle's landmark distances on money (and a
#: plug-in hybrid's on kWh too) (``LANDMARKS`` x 2 a node, twice: by landmark and by node)
#: 3.3 MB each on its 52,035 nodes.
_KEEP = 4


def _kept(net: Network, key: Hashable, make):
    with _LOCK:
        # Per vehicle its figures and three landmark tables; the graph, landmarks and their
        # times, and the hierarchy's arrays, once.
        held = _KEPT.setdefault(net, LRU(4 * _KEEP + 4))
        if key in held:
            return held.get(key)
    made = make()
    with _LOCK:
        held.put(key, made)
    return made


def _floats(x: np.ndarray) -> np.ndarray:
    return _own(x, np.float64)


def _graph(net: Network) -> _Graph:
    def make() -> _Graph:
        order = np.argsort(net.head, kind="stable")
        counts = np.bincount(net.head, minlength=net.n_nodes)
        rev_indptr = np.concatenate(([0], np.cumsum(counts))).astype(np.int64)
        time = _floats(net.time_h)
        return _Graph(_own(net.indptr, np.int64), _own(net.head, np.int64), time, rev_indptr,
                      _own(net.tail[order], np.int64), _own(order, np.int64),
                      np.arange(net.n_segments, dtype=np.int64), time[order])
    return _kept(net, "graph", make)


#: Landmarks of a plug-in hybrid's value-of-time bounds (ALT, Goldberg and Harrelson 2005):
#: each costs two Dijkstra runs on each of four metrics (time, each mode's money, kWh), once
#: per network and vehicle, and keeps eight floats a node.
LANDMARKS = 4


def _landmark_nodes(net: Network) -> np.ndarray:
    """``LANDMARKS`` nodes spread over the network: the node farthest from the centre, then
    each time the one farthest from those chosen (on a plane of longitude and latitude)."""
    lat = np.radians(np.asarray(net.lat, dtype=np.float64))
    x = np.radians(np.asarray(net.lon, dtype=np.float64)) * math.cos(float(lat.mean()))
    near = np.hypot(x - x.mean(), lat - lat.mean())
    chosen: list[int] = []
    for _ in range(min(LANDMARKS, net.n_nodes)):
        k = int(np.argmax(near))
        chosen.append(k)
        near = np.minimum(near, np.hypot(x - x[k], lat - lat[k]))
    return np.asarray(chosen, dtype=np.int64)


def _landmark_distances(net: Network, key: Hashable,
                        weights) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Every node's distance to each landmark and from it on ``weights()`` (rows by landmark),
    the same as ``kernels.landmark_table``, and the largest finite one (0 with none), kept
    per network under ``key``."""
    def make() -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        g, w = _graph(net), weights()
        marks = _kept(net, "landmarks", lambda: _landmark_nodes(net))
        k = _kernels()
        # The forward CSR is a reverse one in segment order (``_Graph.seg``).
        to = np.array([_bound(g, w, int(m)).finish()[0] for m in marks])
        frm = np.array([k.Bound(g.indptr, g.head, g.seg, w, int(m)).finish()[0]
                        for m in marks])
        finite = np.concatenate([to[np.isfinite(to)], frm[np.isfinite(frm)], [0.0]])
        return to, frm, k.landmark_table(to, frm), float(finite.max())
    return _kept(net, key, make)


def _weights(net: Network, vehicle: Vehicle, prices: Prices) -> _Weights:
    def make() -> _Weights:
        p_e, p_g = prices.electricity_usd_per_kwh, prices.gasoline_usd_per_gal
        d, cls = net.length_mi, net.traffic
        order = _graph(net).rev_seg
        # Each segment's toll, added to its energy's cost as ``pricing.price_routes`` adds it.
        toll = segment_toll_usd(net, prices)
        if not vehicle.switches_to_gasoline:
            kwh, gal = segment_energy(vehicle, d, cls)
            # The same expression as pricing.price_routes, so that the sums agree to the bit.
            money = _floats(prices.cost(kwh, gal) + toll)
            if not vehicle.limited_by_charge:
                return _Weights(money, money, rev_lower=money[order])
            kwh = _floats(kwh)
            return _Weights(money, money, kwh=kwh, rev_lower=money[order], rev_kwh=kwh[order])
        need = charge_depleting_kwh(vehicle, d, cls)
        e_kwh, e_gal = segment_energy(vehicle, d, cls, energy_left=np.inf, kwh_needed=need)
        g_kwh, g_gal = segment_energy(vehicle, d, cls, energy_left=0.0, kwh_needed=need)
        electric = _floats(prices.cost(e_kwh, e_gal) + toll)
        gas = _floats(prices.cost(g_kwh, g_gal) + toll)
        rho = vehicle.mi_per_kwh / vehicle.mi_per_gal  # gallons a kWh displaces, per class
        # A split segment costs between the two (its money is linear in the energy left).
        lower = np.minimum(electric, gas)
        return _Weights(
            electric, lower, kwh=_floats(need), gas=gas, rev_lower=lower[order],
            rev_gas=gas[order],
            s_up=max(0.0, float(np.max(p_e - p_g * rho))),
            s_down=max(0.0, float(np.max(p_g * rho - p_e))),
            length=_floats(d), mi_per_kwh=_floats(vehicle.mi_per_kwh[cls]),
            mi_per_gal=_floats(vehicle.mi_per_gal[cls]), toll=_floats(toll))
    return _kept(net, ("weights", vehicle.energy_key, prices), make)


def split_money(length_mi: float, mi_per_kwh: float, mi_per_gal: float, energy_left: float,
                prices: Prices) -> float:
    """A plug-in hybrid's money on a segment entered with ``0 < energy_left < e`` kWh.

    ``costs.split_segment``'s rule on one segment in plain floats, priced as
    ``pricing.price_routes`` prices it: the rule the search applies (``kernels.split_money``)
    to every label that runs out of charge on a segment; the tests hold it equal to
    ``split_segment`` to the bit.
    """
    return _kernels().split_money(float(length_mi), float(mi_per_kwh), float(mi_per_gal),
                               float(energy_left), float(prices.electricity_usd_per_kwh),
                               float(prices.gasoline_usd_per_gal))


def _bound(graph: _Graph, weights: np.ndarray, destination: int, *,
           rev: np.ndarray | None = None, guide: tuple | None = None) -> kernels.Bound:
    """The reverse Dijkstra of the least ``weights`` (by segment) from every node to
    ``destination`` (``kernels.Bound``: run as far as needed, then ``finish``ed); ``rev``:
    the same weights in the reverse CSR's order, where they are kept so; ``guide``: an A*
    towards an origin (``_guide``)."""
    return _kernels().Bound(graph.rev_indptr, graph.rev_tail, graph.rev_seg,
                            weights[graph.rev_seg] if rev is None else rev, destination,
                            guide)


def _guide(net: Network, key: Hashable, weights, origin: int) -> tuple:
    """A ``kernels.Bound``'s guide towards ``origin`` on ``weights()``: the landmark table
    kept under ``key`` (``_landmark_distances``), its largest entry, and ``origin``."""
    return (*_landmark_distances(net, key, weights)[2:], origin)


def _above(x: float) -> float:
    """A Dijkstra limit that keeps every node within ``x``, rounding included."""
    return x * (1.0 + 4 * TIE) + 1e-300


# --- the searches -----------------------------------------------------------------------------

@dataclass
class _Found:
    """A search's labels (each one's parent label and segment; label 0 is the origin) and the
    destination labels it kept, as (money, time, label) in the order found."""

    points: list
    par: np.ndarray
    seg: np.ndarray
    truncated: bool = False
    settled: int = 0

    @classmethod
    def of(cls, found: tuple) -> _Found:
        """A kernel's answer (``kernels.fixed_search``'s)."""
        par, seg, pts, labs, truncated, settled = found
        points = [(c, t, lab) for (c, t), lab in zip(pts.tolist(), labs.tolist())]
        return cls(points, par, seg, bool(truncated), int(settled))

    def path(self, label: int) -> np.ndarray:
        return _kernels().label_path(self.par, self.seg, int(label))

    def add(self, segs: np.ndarray, money: float, time_h: float) -> None:
        """Keep a route found otherwise (the fastest, which bounds the search and so may not be
        found again) as a point."""
        first = len(self.par)
        k = len(segs)
        self.par = np.concatenate([self.par, [0], np.arange(first, first + k - 1)])[:first + k]
        self.seg = np.concatenate([self.seg, segs])
        self.points.append((money, time_h, first + k - 1 if k else 0))


def _fixed_search(graph: _Graph, w: _Weights, o: int, d: int, hc, ht, *, budget: float,
                  hk, fast: tuple[float, float], time_limit: float, first_only: bool,
                  cap: int, three: bool = False, price: float = 0.0) -> _Found:
    """Bi-objective A* over (money, time) for a vehicle with one cost per segment; ``hk`` (the
    least kWh to the destination) and ``budget`` bound a battery electric vehicle's energy.

    Labels are popped in lexicographic order of (money bound, time bound, money, time, kWh);
    one is dropped when its time is no less than that of the last label settled at its node
    or its time bound no less than the last settled at the destination, and the search ends
    at the first label whose money bound reaches the fastest route's money (every label left
    is beaten by that route). With ``three`` (a battery electric vehicle where tolls cost
    something) a label is dropped at its node only when one settled there is no worse in
    money, time and kWh, a settled label whose charge left covers the kWh of any continuation
    cheaper than the fastest route (at most its money over ``price``) counting as no worse in
    kWh."""
    energy = hk is not None
    return _Found.of(_kernels().fixed_search(
        graph.indptr, graph.head, graph.time, w.money, w.kwh if energy else _NONE, hc, ht,
        hk if energy else _NONE, o, d, float(budget) if energy else _INF, float(fast[0]),
        float(fast[1]), float(time_limit), bool(first_only), int(cap), bool(three),
        float(price)))


def _plug_in_search(graph: _Graph, w: _Weights, prices: Prices, o: int, d: int,
                    usable: float, h_charged, h_depleted, ht, *, value_of_time: float | None,
                    fast: tuple[float, float], time_limit: float, first_only: bool,
                    cap: int, marks: tuple = _NO_MARKS, tree: tuple = _NO_TREE) -> _Found:
    """Labels (money, time, energy left) of a plug-in hybrid under model.md's dominance rule.

    With ``value_of_time`` None the search is over (money, time), the time condition in the
    rule, popped by (money bound, time bound); else over the generalized cost alone, popped by
    its bound (``h_*`` bound it, and ``fast`` is (a route's, 0)). ``h_charged``
    bounds the rest of any route from a node, ``h_depleted`` the rest of a route on gasoline;
    by the rule, ``E`` kWh left lower the latter by at most ``s_down * E``, so a label with
    ``E`` left is bounded by ``max(h_charged, h_depleted - s_down * E)`` (consistent, as both
    parts are). Labels without charge at a node share a bound, so they are popped in the order
    of their key and one settled earlier beats a later one as soon as it is no slower (in a
    value-of-time search, always).
    """
    pareto = value_of_time is None
    return _Found.of(_kernels().plug_in_search(
        graph.indptr, graph.head, graph.time, w.money, w.gas, w.kwh, w.length, w.mi_per_kwh,
        w.mi_per_gal, w.toll, float(prices.electricity_usd_per_kwh),
        float(prices.gasoline_usd_per_gal), float(w.s_up), float(w.s_down), float(usable),
        h_charged, h_depleted, ht, o, d, pareto, 0.0 if pareto else float(value_of_time),
        float(fast[0]), float(fast[1]), float(time_limit), bool(first_only), int(cap), marks,
        min(_kernels().SHRINK, 1.0 - 8.0 * len(graph.indptr) * 2.0 ** -53), tree))


# --- one trip ----------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class _Trip:
    net: Network
    vehicle: Vehicle
    soc: float
    prices: Prices
    o: int
    d: int
    usable: float
    graph: _Graph
    weights: _Weights
    tolled: bool = False  # a battery electric vehicle whose tolls cost something

    @property
    def origin_id(self) -> Hashable:
        return self.net.node_ids[self.o]

    def priced(self, paths: Sequence[np.ndarray], objective: str) -> list[Route]:
        return price_routes(self.net, list(paths), self.vehicle, soc=self.soc,
                            prices=self.prices, objective=objective,
                            origins=[self.origin_id] * len(paths))

    def no_route(self) -> NoRouteError:
        ids = self.net.node_ids
        return NoRouteError(f"no route from {ids[self.o]!r} to {ids[self.d]!r}: not connected "
                            f"by the network's directed segments")


def _trip(net: Network, origin: Hashable, destination: Hashable, vehicle: Vehicle | str,
          soc: float, prices: Prices, vehicles: Mapping[str, Vehicle] | None) -> _Trip:
    v = resolve_vehicle(vehicle, vehicles)
    soc = check_soc(soc)
    o, d = net.node_index(origin), net.node_index(destination)
    return _Trip(net, v, soc, prices, o, d, v.usable_energy_kwh(soc), _graph(net),
                 _weights(net, v, prices), v.limited_by_charge and tolls_apply(net, prices))


@dataclass
class _Outcome:
    """A Pareto search's result: what it found (None when no route is within a battery
    electric vehicle's charge; ``least_energy`` is then that vehicle's least-energy route)."""

    found: _Found | None
    fastest: Route | None = None
    least_energy: np.ndarray | None = None
    priced: tuple[Route, ...] = ()  # routes the search priced, which need not be again


def _search(trip: _Trip, *, extra: tuple[float | None, float | None] | None = None,
            first_only: bool = False, cap: int) -> _Outcome:
    """The Pareto search of a trip (``o != d``), the fastest route among its points; with
    ``extra`` (minutes, percent) only routes within that of the fastest."""
    w, graph, o, d = trip.weights, trip.graph, trip.o, trip.d
    if trip.vehicle.switches_to_gasoline:
        ht, nt = _bound(graph, graph.time, d, rev=graph.rev_time).finish()
        if not ht[o] < _INF:
            raise trip.no_route()
        (fast,) = trip.priced([_kernels().follow(nt, graph.head, o, d)], PARETO_OBJECTIVE)
        limit = _INF if extra is None else _time_limit(fast.time_h, *extra)
        # Beyond these limits a label cannot beat the fastest route (its charge included).
        hc, _ = _bound(graph, w.lower, d, rev=w.rev_lower).finish(limit=_above(fast.cost_usd))
        hg, _ = _bound(graph, w.gas, d, rev=w.rev_gas).finish(
            limit=_above(fast.cost_usd + w.s_down * trip.usable))
        found = _plug_in_search(graph, w, trip.prices, o, d, trip.usable, hc, hg, ht,
                                value_of_time=None, fast=(fast.cost_usd, fast.time_h),
                                time_limit=limit, first_only=first_only, cap=cap)
        found.add(fast.segments, fast.cost_usd, fast.time_h)
        return _Outcome(found, fast)
    if trip.tolled:
        return _tolled_search(trip, extra=extra, first_only=first_only, cap=cap)
    # The money bound is run until the origin is settled (which gives the cheapest route),
    # then as far as the fastest route's money: a label beyond that is beaten by the fastest
    # route whatever its bound, and is dropped or never popped (the search ends first).
    # Both bounds are guided towards the origin (an A* on landmarks): only the nodes a route
    # within their limits can pass are settled, with the distances a whole run gives them.
    ekey, net = trip.vehicle.energy_key, trip.net
    money = _bound(graph, w.lower, d, rev=w.rev_lower, guide=_guide(
        net, ("landmarks", "lower", ekey, trip.prices), lambda: w.lower, o))
    money.run(stop=o)
    if not money.dist[o] < _INF:
        raise trip.no_route()
    cheapest = _kernels().follow(money.nxt, graph.head, o, d)
    (cheap,) = trip.priced([cheapest], PARETO_OBJECTIVE)
    if not cheap.feasible:  # the least-cost route is the least-energy one: none is feasible
        return _Outcome(None, None, cheap.segments)
    ht, nt = _bound(graph, graph.time, d, rev=graph.rev_time, guide=_guide(
        net, ("landmarks", "time"), lambda: graph.time, o)).finish(limit=_above(cheap.time_h))
    (fast,) = _priced(trip, [_kernels().follow(nt, graph.head, o, d)], (cheap,))
    limit = _INF if extra is None else _time_limit(fast.time_h, *extra)
    hk, budget = None, _INF
    c_f, t_f = fast.cost_usd, fast.time_h
    if not fast.feasible:
        # Only then can a route the search reaches be beyond the charge: every label beaten by
        # a feasible fastest route is dropped, and one that is not costs less, so (its money
        # being a price times its kWh) takes less energy than that route.
        budget = trip.usable
        hk, _ = _bound(graph, w.kwh, d, rev=w.rev_kwh).finish(limit=_above(budget))
        c_f = t_f = _INF
    hc, _ = money.finish(limit=_above(c_f))
    found = _fixed_search(graph, w, o, d, hc, ht, budget=budget, hk=hk, fast=(c_f, t_f),
                          time_limit=limit, first_only=first_only, cap=cap)
    if fast.feasible:
        found.add(fast.segments, fast.cost_usd, fast.time_h)
    return _Outcome(found, fast if fast.feasible else None, priced=(cheap, fast))


def _tolled_search(trip: _Trip, *, extra: tuple[float | None, float | None] | None,
                   first_only: bool, cap: int) -> _Outcome:
    """``_search`` for a battery electric vehicle where tolls cost something: labels (money,
    time, kWh), pruned by the least kWh to the destination; with no route within the charge,
    the least-energy route. When the fastest route is within the charge and costs no more than
    the usable energy's worth, the search is on (money, time) alone: a route not beaten by
    the fastest costs less, so (its money being at least a price times its kWh) is within the
    charge, and so is every continuation of a label that beats another."""
    w, graph, o, d = trip.weights, trip.graph, trip.o, trip.d
    # No limit on the time bound: the cheapest route within the charge may be slower than the
    # cheapest route.
    ht, nt = _bound(graph, graph.time, d, rev=graph.rev_time).finish()
    if not ht[o] < _INF:
        raise trip.no_route()
    (fast,) = trip.priced([_kernels().follow(nt, graph.head, o, d)], PARETO_OBJECTIVE)
    limit = _INF if extra is None else _time_limit(fast.time_h, *extra)
    p_e = trip.prices.electricity_usd_per_kwh
    if fast.feasible and fast.cost_usd * (1.0 + 4 * TIE) < p_e * trip.usable:
        hc, _ = _bound(graph, w.lower, d, rev=w.rev_lower).finish(limit=_above(fast.cost_usd))
        found = _fixed_search(graph, w, o, d, hc, ht, budget=_INF, hk=None,
                              fast=(fast.cost_usd, fast.time_h), time_limit=limit,
                              first_only=first_only, cap=cap)
        found.add(fast.segments, fast.cost_usd, fast.time_h)
        return _Outcome(found, fast)
    energy = _bound(graph, w.kwh, d, rev=w.rev_kwh)
    energy.run(stop=o)
    (least,) = trip.priced([_kernels().follow(energy.nxt, graph.head, o, d)],
                           PARETO_OBJECTIVE)
    if not least.feasible:
        return _Outcome(None, None, least.segments)
    # A fastest route within the charge beats every label it is no better than; one beyond it
    # bounds nothing.
    c_f, t_f = (fast.cost_usd, fast.time_h) if fast.feasible else (_INF, _INF)
    hc, _ = _bound(graph, w.lower, d, rev=w.rev_lower).finish(limit=_above(c_f))
    hk, _ = energy.finish(limit=_above(trip.usable))
    found = _fixed_search(graph, w, o, d, hc, ht, budget=trip.usable, hk=hk, fast=(c_f, t_f),
                          time_limit=limit, first_only=first_only, cap=cap, three=True,
                          price=p_e)
    if fast.feasible:
        found.add(fast.segments, fast.cost_usd, fast.time_h)
    return _Outcome(found, fast if fast.feasible else None)


def _priced(trip: _Trip, paths: Sequence[np.ndarray], known: Sequence[Route]) -> list[Route]:
    """``trip.priced(paths, PARETO_OBJECTIVE)``, a path that is one of the ``known`` routes'
    (priced so) given as that route: a route's figures do not depend on what is priced with
    it (``pricing.price_routes``)."""
    out = [next((r for r in known if np.array_equal(r.segments, p)), None) for p in paths]
    todo = [k for k, r in enumerate(out) if r is None]
    if todo:
        for k, r in zip(todo, trip.priced([paths[k] for k in todo], PARETO_OBJECTIVE)):
            out[k] = r
    return out


def _front(points: list[tuple[float, float, int]]) -> list[tuple[float, float, int]]:
    """The points no other beats (``TIE`` counting as equal), cheapest first."""
    out: list[tuple[float, float, int]] = []
    for c, t, lab in sorted(points, key=lambda p: (p[0], p[1])):
        # ``out``'s times fall: its last is its fastest.
        if out and t >= out[-1][1] * (1.0 - TIE):
            continue  # no faster (within TIE) than a route no dearer
        while out and c <= out[-1][0] * (1.0 + TIE):
            out.pop()  # as cheap (within TIE) and slower
        out.append((c, t, lab))
    return out


def thin(points: Sequence[tuple[float, float]], max_routes: int | None) -> list[int]:
    """Which of a Pareto set's points (money, time; cheapest first) to return, at most
    ``max_routes``.

    The cheapest and the fastest always; then the corners of the set's lower convex hull (the
    routes a value of time can pick, so that a slider over the returned routes gives every
    answer it would over the whole set), evenly spread in time if they are too many; then the
    other points nearest to times evenly spread between the fastest and the cheapest. So
    every hull corner is returned whenever the hull fits in ``max_routes``; when it does not,
    some value of time picks a route that is not returned, and
    ``ParetoSet.value_of_time_ranges`` names the nearest one returned instead.

    Returns
    -------
    list of int
        Positions in ``points``, ascending.
    """
    n = len(points)
    if max_routes is None or n <= max_routes:
        return list(range(n))
    hull = lower_hull(points)
    chosen = {0, n - 1}
    _spread(points, [k for k in hull if k not in chosen], max_routes - 2, chosen)
    _spread(points, [k for k in range(n) if k not in chosen], max_routes - len(chosen), chosen)
    return sorted(chosen)


def lower_hull(points: Sequence[tuple[float, ...]]) -> list[int]:
    """The corners of a Pareto set's lower convex hull in (money, time), cheapest first: the
    points some value of time makes the least generalized cost (a point on a hull edge between
    two corners is never picked, a tie going to the cheaper). Exact: the turns are computed
    in rational arithmetic from the floats.

    Parameters
    ----------
    points
        (money, time, ...) of a Pareto set, cheapest first (so time falls along them).

    Returns
    -------
    list of int
        Positions in ``points``, ascending: the first and the last always among them.
    """
    hull: list[int] = []
    for k in range(len(points)):
        while len(hull) >= 2:
            if _turn(points[hull[-2]], points[hull[-1]], points[k]) <= 0:
                hull.pop()  # on or above the line from the corner before to this point
            else:
                break
        hull.append(k)
    return hull


#: Shewchuk's bound on the rounding of ``_turn``'s float determinant, relative to the sum of
#: its two products' magnitudes ((3 + 16 eps) eps, eps = 2**-53: "Adaptive Precision
#: Floating-Point Arithmetic and Fast Robust Geometric Predicates", 1997, orient2d).
_TURN_ERROR = (3.0 + 16.0 * 2.0 ** -53) * 2.0 ** -53


def _turn(p1: tuple[float, ...], p2: tuple[float, ...], p3: tuple[float, ...]) -> float:
    """A number of the sign of ``(x2 - x1)(y3 - y1) - (y2 - y1)(x3 - x1)``, the sign exact:
    the float determinant where its rounding cannot change the sign (``_TURN_ERROR``, the
    products far from underflow), else the sign in rational arithmetic."""
    left = (p2[0] - p1[0]) * (p3[1] - p1[1])
    right = (p2[1] - p1[1]) * (p3[0] - p1[0])
    size = abs(left) + abs(right)
    if abs(left - right) > _TURN_ERROR * size and size > 1e-250:
        return left - right
    (x1, y1), (x2, y2), (x3, y3) = ((Fraction(p[0]), Fraction(p[1])) for p in (p1, p2, p3))
    det = (x2 - x1) * (y3 - y1) - (y2 - y1) * (x3 - x1)
    return float((det > 0) - (det < 0))


def _breakpoints(points: Sequence[tuple[float, ...]], hull: Sequence[int]) -> list[Fraction]:
    """The values of time, in $/h, at which the least generalized cost passes from one hull
    corner to the next (increasing along the hull), exactly."""
    return [(Fraction(points[j][0]) - Fraction(points[i][0]))
            / (Fraction(points[i][1]) - Fraction(points[j][1]))
            for i, j in zip(hull, hull[1:])]


def _spread(points: Sequence[tuple[float, float]], pool: list[int], room: int,
            chosen: set[int]) -> None:
    """Add to ``chosen`` up to ``room`` of ``pool``, nearest to evenly spread times."""
    if room <= 0 or not pool:
        return
    if len(pool) <= room:
        chosen.update(pool)
        return
    t_fast, t_slow = points[-1][1], points[0][1]
    left = list(pool)
    for j in range(1, room + 1):
        target = t_fast + (t_slow - t_fast) * j / (room + 1)
        k = min(left, key=lambda k: (abs(points[k][1] - target), k))
        chosen.add(k)
        left.remove(k)


# --- the public queries ------------------------------------------------------------------------

def pareto_routes(net: Network, origin: Hashable, destination: Hashable,
                  vehicle: Vehicle | str, *, soc: float = DEFAULT_SOC, prices: Prices = Prices(),
                  max_routes: int | None = DEFAULT_MAX_ROUTES,
                  max_labels_per_node: int = DEFAULT_MAX_LABELS_PER_NODE,
                  vehicles: Mapping[str, Vehicle] | None = None) -> ParetoSet:
    """Every route of a trip that no other beats in both money and time, exactly.

    >>> import vpcro
    >>> net = vpcro.load_network()  # Porto's main roads
    >>> s = vpcro.pareto_routes(net, 1218949616, 26122781, "PHEV20", soc=0.35)
    >>> [(round(r.cost_usd, 3), round(60 * r.time_h, 1)) for r in s.routes]  # $, minutes
    [(0.581, 30.0), (0.67, 24.3), (0.672, 23.6)]
    >>> round(s.for_value_of_time(15.0).cost_usd, 3)  # a slider, without a new search
    0.672

    Parameters
    ----------
    net, origin, destination, vehicle, soc, prices, vehicles
        As for ``vpcro.route``.
    max_routes
        The most routes returned (at least 2; None for all): ``thin`` chooses them, the cheapest
        and the fastest always among them.
    max_labels_per_node
        The most labels settled at one node; beyond it the set says ``truncated``.

    Returns
    -------
    ParetoSet

    Raises
    ------
    NoRouteError
        When the destination cannot be reached.
    VpcroError
        For an unknown node or vehicle, or an invalid ``soc`` or count.
    """
    if max_routes is not None:
        max_routes = _check_count(max_routes, "max_routes", 2)
    cap = _check_count(max_labels_per_node, "max_labels_per_node", 1)
    trip = _trip(net, origin, destination, vehicle, soc, prices, vehicles)
    context = (net, trip.vehicle, trip.soc, prices, trip.origin_id)
    if trip.o == trip.d:
        return _single(trip, np.empty(0, dtype=np.int64), True, context)
    out = _search(trip, cap=cap)
    if out.found is None:
        return _single(trip, out.least_energy, False, context)
    found = out.found
    front = _front(found.points)
    points = tuple((c, t, found.path(lab)) for c, t, lab in front)
    keep = thin([(c, t) for c, t, _ in points], max_routes)
    routes = _priced(trip, [points[k][2] for k in keep], out.priced)
    return ParetoSet(tuple(routes), len(points), found.truncated, True, found.settled, points,
                     context, tuple(keep))


def _single(trip: _Trip, segs: np.ndarray, feasible: bool, context: tuple) -> ParetoSet:
    (r,) = trip.priced([segs], PARETO_OBJECTIVE)
    return ParetoSet((r,), 1, False, feasible, 0, ((r.cost_usd, r.time_h, r.segments),),
                     context, (0,))


def value_of_time_route(net: Network, origin: Hashable, destination: Hashable,
                        vehicle: Vehicle | str, *, value_of_time: float,
                        soc: float = DEFAULT_SOC, prices: Prices = Prices(),
                        max_labels_per_node: int = DEFAULT_MAX_LABELS_PER_NODE,
                        vehicles: Mapping[str, Vehicle] | None = None) -> Route:
    """The route of least generalized cost, money + ``value_of_time`` x hours, exactly.

    At a value of time of 0 it costs what ``vpcro.route(..., objective="cost")`` costs. A
    battery electric vehicle's route is the best within its charge; with none, the least-energy
    route, not feasible (as ``vpcro.route`` gives it).

    >>> import vpcro
    >>> net = vpcro.load_network()
    >>> r = vpcro.value_of_time_route(net, 1218949616, 26122781, "PHEV20", soc=0.35,
    ...                               value_of_time=15.0)
    >>> round(r.cost_usd + 15.0 * r.time_h, 3)  # money + 15 $/h x hours
    6.574

    Raises
    ------
    NoRouteError, VpcroError
        As ``pareto_routes``; also for a value of time outside 0 to ``MAX_VALUE_OF_TIME``, and
        when the search reaches ``max_labels_per_node`` at a node.
    """
    v = check_value_of_time(value_of_time)
    cap = _check_count(max_labels_per_node, "max_labels_per_node", 1)
    trip = _trip(net, origin, destination, vehicle, soc, prices, vehicles)
    if trip.o == trip.d:
        return trip.priced([np.empty(0, dtype=np.int64)], GENERALIZED_OBJECTIVE)[0]
    if not trip.vehicle.switches_to_gasoline:
        # ``lower`` is the segment's money here.
        (r,) = trip.priced([_generalized_lower(trip, v)], GENERALIZED_OBJECTIVE)
        if r.feasible:
            return r
        # Beyond the charge: the best within it is on the Pareto set of routes within it.
        pareto = pareto_routes(net, origin, destination, trip.vehicle, soc=trip.soc,
                               prices=prices, max_routes=2, max_labels_per_node=cap)
        if not pareto.feasible:
            return _retitled(pareto.routes[0], GENERALIZED_OBJECTIVE)
        _raise_if_truncated(pareto.truncated, cap)
        return pareto.for_value_of_time(v)
    electric = _all_electric_route(trip, v)
    if electric is not None:
        return electric
    metrics = _generalized_metrics(trip, v)
    if metrics is not None:
        return _plug_in_value_of_time(trip, v, cap, metrics)
    start = time.perf_counter()
    r = _plug_in_value_of_time(trip, v, cap)
    engine(net).spent(_generalized_keys(trip, v), time.perf_counter() - start)
    return r


def _generalized_lower(trip: _Trip, v: float) -> np.ndarray:
    """The lightest route on ``lower + v * hours`` per segment (``point.PointEngine.
    weighted_path``: a tree, or the metric customized once it pays, within ``cch.GAP``): for a
    fixed-cost vehicle its least generalized cost, for a plug-in hybrid a lower bound of it."""
    net, w = trip.net, trip.weights
    return engine(net).weighted_path(_generalized_keys(trip, v)[0],
                                     lambda: w.lower + v * net.time_h, trip.o, trip.d)


def _generalized_keys(trip: _Trip, v: float) -> tuple[tuple, tuple]:
    """The point engine's keys of the metrics ``lower + v * hours`` and ``gas + v * hours``
    of a trip's vehicle and prices (the first for a fixed-cost vehicle too)."""
    ekey, prices = trip.vehicle.energy_key, trip.prices
    return ((GENERALIZED_OBJECTIVE, ekey, prices, v),
            (GENERALIZED_OBJECTIVE, "gasoline", ekey, prices, v))


def _generalized_metrics(trip: _Trip, v: float) -> list | None:
    """A plug-in hybrid's metrics ``lower + v * hours`` and ``gas + v * hours`` customized on
    the network's hierarchy, once the label searches done without them (``point.PointEngine.
    spent``) have cost what customizing them would; None until then."""
    net, w = trip.net, trip.weights
    lower, gas = _generalized_keys(trip, v)
    return engine(net).paid_metrics([(lower, lambda: w.lower + v * net.time_h),
                                     (gas, lambda: w.gas + v * net.time_h)])


def _all_electric_route(trip: _Trip, v: float) -> Route | None:
    """A plug-in hybrid's least generalized cost route when it is found by one additive query,
    else None (the label search then answers).

    Let ``L(P) = sum over P of (lower + v * hours)``, ``lower`` each segment's money on the
    cheaper of its two modes (``_Weights``), and ``G(P)`` the plug-in hybrid's generalized cost
    (money by model.md's rules, plus ``v`` times the hours). On every path ``G(P) >= L(P)``:
    each segment costs its money on electricity, on gasoline, or (where the battery runs out
    on it) ``p_e E + p_g (d - mu_CD E) / mu_CS`` plus its toll, linear in the energy ``E`` left
    from ``E = 0`` (gasoline) to ``E = e`` (electricity), so between the two, and no less than
    ``lower``; the hours are the same. Let ``P*`` be the lightest path on ``L`` (within
    ``cch.GAP`` of it on the hierarchy, exactly on a tree). If the battery covers the whole of
    ``P*`` (no gasoline) and each of its segments' ``lower`` is its money on electricity (always,
    unless electricity is dearer per mile than gasoline on its traffic class), then ``G(P*) =
    L(P*) <= L(P) <= G(P)`` for every path ``P`` (``L(P*)`` within ``cch.GAP`` of the least,
    on the hierarchy): ``P*`` is the answer. Else nothing is known, and the answer is None.
    The battery then covers the trip on the route of least electric money plus time, the
    analogue of a least-cost query's all-electric first phase (``point``).
    """
    w, usable = trip.weights, trip.usable
    if not usable > 0.0 or _least_kwh_bound(trip) > usable:
        return None  # no route is all on electricity: the query would be in vain
    segs = _generalized_lower(trip, v)
    # Cheap tests first; the priced route's gallons decide whether the battery covers it.
    if float(w.kwh[segs].sum()) > usable * (1.0 + 1e-9) \
            or not np.array_equal(w.money[segs], w.lower[segs]):
        return None
    (r,) = trip.priced([segs], GENERALIZED_OBJECTIVE)
    return r if r.gasoline_gal == 0.0 else None


def _least_kwh_bound(trip: _Trip) -> float:
    """A lower bound of the least kWh from the trip's origin to its destination on electricity
    (``LANDMARKS`` nodes' distances on kWh, once per network and vehicle), for a quick no to a
    trip the battery cannot cover: it decides only which exact search answers."""
    to, frm = _landmark_distances(trip.net, ("landmarks", "kwh", trip.vehicle.energy_key[2]),
                                  lambda: trip.weights.kwh)[:2]
    return float(_kernels()._landmark_bound(to, frm, trip.o, trip.d))


def _plug_in_value_of_time(trip: _Trip, v: float, cap: int, metrics: list | None = None
                           ) -> Route:
    """A plug-in hybrid's least generalized cost route by the label search (``o != d``),
    guided by landmarks, or with ``metrics`` (``_generalized_metrics``) by the exact bounds
    they give."""
    net, w, graph, o, d, prices = trip.net, trip.weights, trip.graph, trip.o, trip.d, trip.prices
    if metrics is not None:
        guide = {"tree": _hierarchy_bounds(net, metrics, d)}
    else:
        # A* on the landmarks' bounds (reverse Dijkstra runs to the destination would cost as
        # much as the search they guide), on money and on time apart, so that they serve every
        # value of time: the first label settled at the destination is the answer.
        ekey = trip.vehicle.energy_key
        guide = {"marks": (
            *_landmark_distances(net, ("landmarks", "time"), lambda: graph.time)[:2],
            *_landmark_distances(net, ("landmarks", "lower", ekey, prices), lambda: w.lower)[:2],
            *_landmark_distances(net, ("landmarks", "gas", ekey, prices), lambda: w.gas)[:2])}
    unmade = np.full(net.n_nodes, np.nan)  # the kernel makes a node's bounds when it reads them
    found = _plug_in_search(graph, w, prices, o, d, trip.usable, unmade, unmade.copy(),
                            np.zeros(net.n_nodes), value_of_time=v, fast=(_INF, 0.0),
                            time_limit=_INF, first_only=True, cap=cap, **guide)
    _raise_if_truncated(found.truncated, cap)
    if not found.points:
        raise trip.no_route()
    return trip.priced([found.path(found.points[0][2])], GENERALIZED_OBJECTIVE)[0]


def _hierarchy_bounds(net: Network, metrics: list, d: int) -> tuple:
    """``kernels.hierarchy_bounds`` of two metrics customized on the network's hierarchy, to
    node ``d`` (the hierarchy's arrays as the kernel reads them, kept per network)."""
    h = metrics[0].hierarchy
    shape = _kept(net, ("hierarchy", h), lambda: (
        _own(h.first, np.int64), _own(h.head, np.int32), _own(h.parent, np.int32),
        _own(h.rank, np.int64)))
    return _kernels().hierarchy_bounds(*shape, *metrics[0].arc_weights,
                                       *metrics[1].arc_weights, d)


def _raise_if_truncated(truncated: bool, cap: int) -> None:
    if truncated:
        raise VpcroError(f"the search needed more than max_labels_per_node={cap} labels at a "
                         f"node: raise it for an exact answer")


def cheapest_within(net: Network, origin: Hashable, destination: Hashable,
                    vehicle: Vehicle | str, *, extra_minutes: float | None = None,
                    extra_percent: float | None = None, soc: float = DEFAULT_SOC,
                    prices: Prices = Prices(),
                    max_labels_per_node: int = DEFAULT_MAX_LABELS_PER_NODE,
                    vehicles: Mapping[str, Vehicle] | None = None) -> Route:
    """The cheapest route at most ``extra_minutes`` (or ``extra_percent``) slower than the
    fastest, exactly (the rule of consumer eco-routing). Give one of the two.

    A battery electric vehicle's fastest and cheapest are those within its charge; with no
    route within it, the answer is the least-energy route, not feasible.

    >>> import vpcro
    >>> net = vpcro.load_network()
    >>> r = vpcro.cheapest_within(net, 1218949616, 26122781, "PHEV20", soc=0.35,
    ...                           extra_minutes=5)
    >>> round(r.cost_usd, 3), round(60 * r.time_h, 1)  # the fastest takes 23.6 minutes
    (0.67, 24.3)

    Raises
    ------
    NoRouteError, VpcroError
        As ``pareto_routes``; also for a bad limit, and when the search reaches
        ``max_labels_per_node`` at a node.
    """
    cap = _check_count(max_labels_per_node, "max_labels_per_node", 1)
    _time_limit(0.0, extra_minutes, extra_percent)  # checks the limit before any search
    trip = _trip(net, origin, destination, vehicle, soc, prices, vehicles)
    if trip.o == trip.d:
        return trip.priced([np.empty(0, dtype=np.int64)], WITHIN_OBJECTIVE)[0]
    out = _search(trip, extra=(extra_minutes, extra_percent), first_only=True, cap=cap)
    if out.found is not None and out.fastest is None:
        # A battery electric vehicle whose fastest route is beyond its charge: the limit is
        # from the fastest within it, the last point of the whole set.
        pareto = pareto_routes(net, origin, destination, trip.vehicle, soc=trip.soc,
                               prices=prices, max_routes=2, max_labels_per_node=cap)
        _raise_if_truncated(pareto.truncated, cap)
        return pareto.within(extra_minutes=extra_minutes, extra_percent=extra_percent)
    if out.found is None:
        segs = out.least_energy
    else:
        _raise_if_truncated(out.found.truncated, cap)
        best = min(out.found.points, key=lambda p: (p[0], p[1]))
        segs = out.found.path(best[2])
    return trip.priced([segs], WITHIN_OBJECTIVE)[0]


def warm_up() -> None:
    """Compile the searches' kernels now rather than on a user's first request: every search
    of this module on a four-node network, for each kind of powertrain, with and without
    tolls, a plug-in hybrid's value-of-time search on a hierarchy's bounds, and a plug-in
    hybrid point query's search of its battery's reach. A long-running front end (the
    service) calls it once at start; the compiled code is also cached on disk (``kernels``),
    so that later processes only load it."""
    from .network import build_network

    # Two ways from 0 to 3: a short, slow one, and a longer, fast and tolled one.
    net = build_network([0, 1, 2, 3], [0.0, 0.01, 0.01, 0.02], [0.0, 0.01, -0.01, 0.0],
                        tail=[0, 1, 0, 2], head=[1, 3, 2, 3], length_mi=[1.0, 1.0, 1.5, 1.5],
                        traffic=[2, 2, 0, 0], toll=[False, False, True, True])
    for prices in (Prices(), Prices(toll_rate_usd_per_mi=0.1)):
        for name, soc in (("CV", DEFAULT_SOC), ("BEV100", DEFAULT_SOC), ("PHEV20", 0.4)):
            pareto_routes(net, 0, 3, name, soc=soc, prices=prices)
            value_of_time_route(net, 0, 3, name, soc=soc, prices=prices, value_of_time=10.0)
            cheapest_within(net, 0, 3, name, soc=soc, prices=prices, extra_minutes=1.0)
    # A plug-in hybrid's value-of-time search guided by a hierarchy's exact bounds (of the
    # four nodes in their order: no ordering library needed).
    from .cch import Hierarchy

    hierarchy = Hierarchy.build(net, np.arange(net.n_nodes))
    trip = _trip(net, 0, 3, "PHEV20", 0.4, Prices(), None)
    _plug_in_value_of_time(trip, 10.0, DEFAULT_MAX_LABELS_PER_NODE, [
        hierarchy.metric(x + 10.0 * net.time_h) for x in (trip.weights.lower, trip.weights.gas)])
    # A plug-in hybrid's battery reach in its point queries (``point.PointEngine.reach``),
    # stopped at the destination, and beyond it.
    for to in (3, -1):
        reach = engine(net).reach(np.ones(net.n_segments), 0, to, 1.5)
        reach.path(1)
    reach.crossing()
