"""Point queries: the route between two nodes, on a contraction hierarchy where it pays.

Where segments cost tolls (``costs.tolls_apply``), a vehicle with one fixed cost per segment is
queried on a metric of its money (energy priced, plus tolls: ``costs.first_mode_cost_usd``),
one per vehicle and prices; a plug-in hybrid's least-cost query is answered by the exact tree
search (labels: ``search.plug_in_hybrid_labels``), as its two phases below assume no tolls.

A one-to-all tree (``search``) answers a point query exactly but pays for the whole network. On a
network's ``cch.Hierarchy`` a query costs a small fraction of that, once the hierarchy is built
(seconds on a metropolitan network) and customized for the query's metric (a fraction of a
second, then cached). ``PointEngine`` answers with trees until the trees it has searched have
cost about what building the hierarchy would (the ski-rental rule: never more than twice the
better of the two choices made in hindsight), then builds it and answers on it; ``prepare``
builds it at once (a service, a batch), from a saved order when there is one.

So which of several routes of equal cost (to within ``cch.GAP``) a query returns may depend on the
queries asked before it in the process: a tree and the hierarchy settle a tie differently, and
which one answers depends on what the engine has searched so far. The cost does not.

Every answer is the tree search's to within ``cch.GAP`` (relative), for every powertrain:

- **Distance, time, and vehicles with one fixed cost per segment** (conventional, hybrid,
  battery electric): a certified query on that metric (``cch.Metric.path``); the metric is the
  vehicle's gallons or kWh per segment, as the cost is a price times them. Where the query is not
  certified, or the metric not yet customized, the route is searched exactly within the length
  of one the hierarchy gives (``within``).
- **The plug-in hybrid**, by the two phases of ``search``'s module docstring, as a point query.
  Let ``E`` be the usable energy and ``A`` the nodes within ``E`` of the origin on electricity.

  1. A query on the electricity metric (while that is not customized, a user's own battery at
     first, the shortest route priced in kWh): if its route reaches the destination within
     ``E`` and is certified, it is the answer (for ``t`` in ``A`` the least-cost route is the
     least-electricity one). If it reaches it within ``E`` uncertified, the destination is in
     ``A``: its least-electricity route is searched exactly within that route's kWh.
  2. Otherwise ``A`` is found exactly (a Dijkstra limited to ``E``, compiled, on arrays kept
     per thread: ``PointEngine.reach``). If the destination is in ``A``, its
     least-electricity route is read off that search.
  3. Otherwise the least cost is ``p_e E`` plus the least gasoline cost of a continuation from
     the segments on which the battery runs out (``(u, v)``, ``u`` in ``A``, ``v`` not): a
     multi-source query on the gasoline metric from each such ``v``, with the gallons of the
     split segment as its initial distance. The tree search restricts the continuation to
     segments outside ``A``; the query may use any segment, and finds the same least cost: a
     continuation that comes back into ``A`` has a last node ``w`` in ``A``, and leaving ``w``
     on a segment split with the energy left at ``w`` (``E - Emin(w) >= 0``) costs no more than
     on gasoline (an extra kWh can only displace gasoline), so starting the continuation at
     ``w``'s crossing segment is no worse and stays outside ``A``. The route found is priced
     exactly and certified against the query's lower bound, ``p_e E + p_g bound``; where it is
     not certified, the tree search answers. Where most continuations are not certified (after
     ``JUDGE_AFTER``), trees answer the plug-in hybrid's queries from the start.
"""

from __future__ import annotations

import threading
import time
import weakref
from typing import Callable, Iterable, Sequence

import numpy as np
from scipy.sparse.csgraph import dijkstra

from .._errors import VpcroError, raised
from .._lru import LRU
from . import cch
from .costs import (
    electricity_kwh,
    first_mode_cost_usd,
    gasoline_gal,
    segment_energy,
    static_weights,
    tolls_apply,
)
from .network import Network
from .search import Tree, TreeCache, lightest_per_key, tree, weight_trees
from .vehicles import DEFAULT_SOC, Prices, Vehicle

#: Seconds to order and contract a network, per node (measured on Porto all roads, then of
#: 51,095 nodes: 2.3-3.2 s), for the rule that decides when a hierarchy pays.
ORDER_SECONDS_PER_NODE = 60e-6
#: Seconds of one tree search, per node (Porto all roads' 52,035 nodes: 5-15 ms a tree), for the same rule.
TREE_SECONDS_PER_NODE = 0.25e-6
#: Below this many nodes a tree is as quick as a query: no hierarchy is built unless asked for.
MIN_NODES = 2_000
#: Memory the customized metrics of one network may take at least, the least recently used
#: dropped first: a service's users' own vehicles stay customized instead of being customized
#: again and again.
MAX_METRIC_BYTES = 1 << 30
#: What one customized metric takes, per segment: its weights (8 bytes) and its arcs' weights
#: either way with their shortcuts' middle nodes (24 bytes an arc, about 2 arcs a segment on
#: road networks), and the exact searches' graph where one is made.
METRIC_BYTES_PER_SEGMENT = 64
#: Metrics kept whatever the network's size: distance, time and the nine of the vehicle
#: library's costs (five in gallons, four in kWh: a plug-in hybrid needs both), and one more.
#: With fewer, a service of the library on a large network drops a metric its next requests
#: need and customizes it again, over and over.
MIN_METRICS = 12


def metric_budget(net: Network) -> int:
    """The bytes a network's customized metrics may take by default (``PointEngine``'s
    ``max_metric_bytes``): ``MAX_METRIC_BYTES``, or ``MIN_METRICS`` metrics of the network's
    size (``METRIC_BYTES_PER_SEGMENT``) where that is more (5 million nodes, 12.5 million
    segments: 9.6 GB, for 0.69 GB a metric)."""
    return max(MAX_METRIC_BYTES, MIN_METRICS * METRIC_BYTES_PER_SEGMENT * net.n_segments)


#: Seconds to customize a metric, per segment, until the engine has timed one (Porto all
#: roads' 125,137 segments: 45-70 ms, its scale included): the same rule decides when a metric pays.
CUSTOMIZE_SECONDS_PER_SEGMENT = 0.5e-6
#: Plug-in hybrid continuations tried before the engine judges whether the hierarchy certifies
#: them; where most are not (in double precision each is, to a price's rounding: the rule
#: stays as a guard), each attempt costs more than the tree that then answers, so trees answer.
JUDGE_AFTER = 50
#: The most segments a network may have for a plug-in hybrid's point query to count as quick
#: (``PointEngine.answers_quickly``): its search of the battery's reach settles at most the
#: whole network, 5-15 ms on Porto all roads' 125,137 segments; the service answers such a query on its
#: event loop, where handing it to a thread cost more (the GIL then shared with the loop) than
#: the search (measured on Porto all-roads: 6% fewer requests/s, a higher p99).
QUICK_REACH_SEGMENTS = 250_000
#: Weights of metrics not yet customized kept for the searches that use them plain (a plug-in
#: hybrid's reach on electricity): 2-3 MB each on Porto all roads' 125,137 segments.
MAX_UNCUSTOMIZED = 16
#: Metrics not yet customized whose tree seconds are counted (the least recently asked for
#: forgotten first): a service's one-off vehicles cannot grow the count without bound.
MAX_PENDING = 1024


class PointEngine:
    """Point queries on one network: trees at first, a contraction hierarchy once it pays.

    The same rule holds for each metric on the hierarchy: a metric not yet customized (a
    vehicle's first queries, a user's own vehicle sent inline) is customized once going without
    it has cost what customizing it would, so that a vehicle asked for once costs one search,
    not a customization (45-70 ms on Porto). Meanwhile its queries are searched exactly on its
    plain weights within the length of the shortest route (``within``: 3-8 ms on Porto, a
    tree's 5-15 ms at most); a plug-in hybrid's reach is searched so, and its continuation
    queried on the hierarchy where its gasoline metric is customized (a library vehicle's whose
    battery alone a user changed), else a tree answers. Several threads may share an engine
    (a service's); the hierarchy is built once.
    """

    def __init__(self, net: Network, *, max_metrics: int | None = None,
                 max_metric_bytes: int | None = None, customize_after: float | None = None,
                 store=None):
        self.net = net
        self.hierarchy: cch.Hierarchy | None = None
        self._metrics: LRU[tuple, cch.Metric] = LRU(
            max_metrics, max_bytes=metric_budget(net) if max_metric_bytes is None
            else max_metric_bytes, nbytes=lambda m: m.nbytes)
        #: Where customized metrics are kept beyond this process (None: in its memory alone):
        #: an object whose ``metric(key, hierarchy, weights)`` gives the metric ``key`` and
        #: whether it was customized (``weights()`` its weights) or read back
        #: (``formats.metric_files.MetricFiles``: files every worker of a service maps).
        self.store = store
        self._uncustomized: LRU[tuple, cch.Weights] = LRU(MAX_UNCUSTOMIZED)
        self._tree_seconds = 0.0
        self._pending: LRU[tuple, float] = LRU(MAX_PENDING)
        self._customize_seconds = CUSTOMIZE_SECONDS_PER_SEGMENT * net.n_segments
        #: Tree seconds after which a metric is customized (None: what customizing costs).
        self.customize_after = customize_after
        self._lock = threading.Lock()
        self._build_lock = threading.Lock()
        self._workspace = threading.local()  # ``reach``'s arrays, one set per thread
        self._csr: tuple[np.ndarray, ...] | None = None  # the network's CSR, for ``reach``
        #: Queries answered: on the hierarchy (``exact``: of those, searched exactly within a
        #: route's length, being uncertified or on a metric not customized), and by the tree
        #: search (before it pays, or where the hierarchy cannot answer).
        self.counts = {"hierarchy": 0, "tree": 0, "exact": 0}
        #: Plug-in hybrid continuations on the hierarchy: tried, and not certified.
        self.continuations = [0, 0]

    @property
    def max_metrics(self) -> int | None:
        """Customized metrics kept at most (None: as many as ``max_metric_bytes`` holds), the
        least recently used dropped first."""
        return self._metrics.max_items

    @max_metrics.setter
    def max_metrics(self, value: int | None) -> None:
        self._metrics.max_items = value

    @property
    def max_metric_bytes(self) -> int:
        """The bytes the customized metrics kept may take (``cch.Metric.nbytes``; by default
        ``metric_budget``), the least recently used dropped first (the last one is kept
        whatever its size)."""
        return self._metrics.max_bytes

    @max_metric_bytes.setter
    def max_metric_bytes(self, value: int) -> None:
        self._metrics.max_bytes = value

    def prepare(self, order: np.ndarray | None = None, vehicles: Iterable[Vehicle] = (),
                prices: Prices | None = None) -> cch.Hierarchy:
        """Build the hierarchy now (from ``order``, a saved node order, when given), and with
        ``vehicles`` the metrics of distance, time and each vehicle's cost (at ``prices``,
        where those make tolls cost something), so that their queries use it from the
        first."""
        with self._build_lock:
            if self.hierarchy is None:
                self.hierarchy = cch.Hierarchy.build(self.net, order)
        vehicles = list(vehicles)
        if vehicles:
            keys = {k: None for o in ("distance", "time") for k in _metric_keys(o, None)}
            tolled = self._tolled(prices or Prices())
            keys.update((k, v) for v in vehicles for k in _metric_keys("cost", v, tolled))
            for key, v in keys.items():
                self._metric_of(key, v)
        return self.hierarchy

    def expect(self, queries: int) -> None:
        """Build the hierarchy now if ``queries`` point queries to come would pay for it (a
        batch's): answering them with trees would cost more than building it."""
        if (self.hierarchy is None and self.net.n_nodes >= MIN_NODES and cch.available()
                and queries * TREE_SECONDS_PER_NODE >= ORDER_SECONDS_PER_NODE):
            self.prepare()

    def answers_quickly(self, objective: str, vehicle: Vehicle | None = None,
                        prices: Prices = Prices()) -> bool:
        """Whether a query of ``objective`` (for ``vehicle``) is answered now by point queries
        on metrics already customized, with no tree and no customization: a fraction of a
        millisecond on Porto all roads' 52,000 nodes; a plug-in hybrid's may also search its battery's
        reach, at most one limited search, so only on a network of at most
        ``QUICK_REACH_SEGMENTS``."""
        tolled = self._tolled(prices)
        if self.hierarchy is None or objective == "cost" and (
                vehicle is None or vehicle.switches_to_gasoline
                and (tolled is not None or self.net.n_segments > QUICK_REACH_SEGMENTS)):
            return False
        with self._lock:
            return all(k in self._metrics for k in _metric_keys(objective, vehicle, tolled))

    def _tolled(self, prices: Prices) -> Prices | None:
        """``prices`` where they make the network's tolls cost something, else None."""
        return prices if tolls_apply(self.net, prices) else None

    def _pays(self) -> bool:
        if self.hierarchy is not None:
            return True
        if self.net.n_nodes < MIN_NODES or not cch.available():
            return False
        return self._tree_seconds >= ORDER_SECONDS_PER_NODE * self.net.n_nodes

    def metric(self, key: tuple, weights: Callable[[], np.ndarray]) -> cch.Metric:
        """The customized metric of ``key`` (built from ``weights()`` on first use)."""
        with self._lock:
            found = self._metrics.get(key)
            if found is not None:
                return found
        hierarchy = self.prepare()  # built before the clock starts: only customizing counts
        start = time.perf_counter()
        if self.store is None:
            made, customized = hierarchy.metric(weights()), True
        else:
            made, customized = self.store.metric(key, hierarchy, weights)
        took = time.perf_counter() - start
        with self._lock:
            if customized:  # a metric read back says nothing of what customizing costs
                self._customize_seconds = took
            self._pending.pop(key, None)
            self._uncustomized.pop(key, None)
            self._metrics.put(key, made)
        return made

    def path(self, origin_index: int, destination_index: int, objective: str, *,
             vehicle: Vehicle | None = None, soc: float = DEFAULT_SOC,
             prices: Prices = Prices(), trees: Callable[..., Tree] | None = None
             ) -> np.ndarray:
        """The segments of the route ``tree(net, origin_index, objective, ...)`` gives
        to ``destination_index``, to within ``cch.GAP`` of its objective.

        Parameters
        ----------
        origin_index, destination_index : int
            Node indices (``Network.node_index``; ``compare`` takes node ids).
        objective, vehicle, soc, prices
            As for ``search.tree``.
        trees : callable, optional
            The tree search to use where a tree answers (called as ``search.tree``); a
            ``search.TreeCache`` also answers from a tree it already holds, which is cheaper
            than any query.

        Raises
        ------
        NoRouteError, VpcroError
            As ``search.tree`` and ``Tree.path``.
        """
        (found,) = self.paths([(origin_index, destination_index)], objective, vehicle=vehicle,
                              soc=soc, prices=prices, trees=trees)
        return raised(found)

    def paths(self, pairs: Iterable[tuple[int, int]], objective: str, *,
              vehicle: Vehicle | None = None, soc: float = DEFAULT_SOC,
              prices: Prices = Prices(), trees: Callable[..., Tree] | None = None
              ) -> list[np.ndarray | VpcroError]:
        """``path`` of each ``(origin, destination)`` pair, or the error it raised.

        Where one customized metric answers every pair (distance, time, a vehicle with a fixed
        cost per segment), it is looked up once for them all.
        """
        if vehicle is not None:
            vehicle.usable_energy_kwh(soc)  # validates soc, for all the pairs alike
        tolled = self._tolled(prices)
        if (objective == "cost" and tolled is not None and vehicle is not None
                and vehicle.switches_to_gasoline):
            # The two phases assume no tolls: a tree (of labels) answers.
            return [self._tree_path(o, d, objective, vehicle, soc, prices, trees)
                    for o, d in pairs]
        metric = self._fixed_metric(objective, vehicle, tolled)
        out: list[np.ndarray | VpcroError] = []
        on_metric = 0
        for o, d in pairs:
            try:
                asked = metric is not None and o != d
                segs = self._certified(metric, o, d) if asked else None
                if segs is None:  # the hierarchy, asked already, is not asked again
                    segs = self._path(o, d, objective, vehicle, soc, prices, trees,
                                      ask_hierarchy=not asked)
                else:
                    on_metric += 1
            except VpcroError as exc:
                segs = exc
            out.append(segs)
        if on_metric:
            with self._lock:
                self.counts["hierarchy"] += on_metric
        return out

    def weighted_path(self, key: tuple, weights: Callable[[], np.ndarray], origin: int,
                      destination: int) -> np.ndarray:
        """The lightest route on a metric of the caller's (a value of time's generalized cost),
        by the rule every metric follows: a tree until the trees of ``key`` have cost what
        customizing its metric would, then on the hierarchy (certified within ``cch.GAP``, or
        searched exactly), so that a metric asked for again and again (a study's, a
        service's value-of-time levels) costs what a least-cost query does.

        Parameters
        ----------
        key
            Names the metric among the engine's (include everything the weights depend on).
        weights
            Gives its positive weight per segment (called only when needed).
        origin, destination
            Node indices.

        Raises
        ------
        NoRouteError
            As ``search.Tree.path``.
        """
        if origin != destination and self._pays() and not self._unpaid((key,)):
            segs = self._certified(self.metric(key, weights), origin, destination)
            if segs is not None:
                with self._lock:
                    self.counts["hierarchy"] += 1
                return segs
        start = time.perf_counter()
        segs = weight_trees(self.net, [origin], weights(), objective="weighted"
                            ).tree(0).path(destination)
        took = time.perf_counter() - start
        with self._lock:
            self._tree_seconds += took
            self.counts["tree"] += 1
            self._pending.put(key, self._pending.pop(key, 0.0) + took)
        return segs

    def paid_metrics(self, wanted: Sequence[tuple[tuple, Callable[[], np.ndarray]]]
                     ) -> list[cch.Metric] | None:
        """The customized metrics of the caller's keys (each with its weights' maker, as
        ``weighted_path`` takes them), by the rule every metric follows: None until the
        searches done without them (``spent``) have cost what customizing them would."""
        keys = tuple(k for k, _ in wanted)
        if not self._pays() or self._unpaid(keys):
            return None
        return [self.metric(k, w) for k, w in wanted]

    def spent(self, keys: Iterable[tuple], seconds: float) -> None:
        """Count a search of ``seconds`` done without the metrics of ``keys`` towards them
        (``paid_metrics``) and, as a tree's, towards the hierarchy."""
        with self._lock:
            self._tree_seconds += seconds
            for key in keys:
                if key not in self._metrics:
                    self._pending.put(key, self._pending.pop(key, 0.0) + seconds)

    def _tree_path(self, o: int, d: int, objective: str, vehicle: Vehicle | None, soc: float,
                   prices: Prices, trees: Callable[..., Tree] | None
                   ) -> np.ndarray | VpcroError:
        """``_path`` answered by a tree alone (or the error it raised)."""
        try:
            return self._path(o, d, objective, vehicle, soc, prices, trees, ask_hierarchy=False)
        except VpcroError as exc:
            return exc

    def _fixed_metric(self, objective: str, vehicle: Vehicle | None,
                      tolled: Prices | None = None) -> cch.Metric | None:
        """The customized metric that answers every query of ``objective`` (for ``vehicle``)
        alone, once it pays; None for a plug-in hybrid's cost, which needs two."""
        keys = _metric_keys(objective, vehicle, tolled)
        if len(keys) != 1 or not self._pays() or self._unpaid(keys):
            return None
        return self._metric_of(keys[0], vehicle)

    def _path(self, origin: int, destination: int, objective: str, vehicle: Vehicle | None,
              soc: float, prices: Prices, trees: Callable[..., Tree] | None, *,
              ask_hierarchy: bool = True) -> np.ndarray:
        search = tree if trees is None else trees
        kept = trees.get(self.net, origin, objective, vehicle=vehicle, soc=soc, prices=prices) \
            if isinstance(trees, TreeCache) else None
        if kept is not None:
            return kept.path(destination)
        unpaid: list[tuple] = []
        if ask_hierarchy and self._pays() and origin != destination:
            unpaid = self._unpaid(_metric_keys(objective, vehicle, self._tolled(prices)))
            start = time.perf_counter()
            found = self._on_hierarchy(origin, destination, objective, vehicle, soc, prices,
                                       unpaid)
            if found is not None:
                took = time.perf_counter() - start
                with self._lock:
                    self.counts["hierarchy"] += 1
                    for key in unpaid:  # what going without the metric cost, towards it
                        self._pending.put(key, self._pending.pop(key, 0.0) + took)
                return found
        start = time.perf_counter()
        segs = search(self.net, origin, objective, vehicle=vehicle, soc=soc,
                      prices=prices).path(destination)
        took = time.perf_counter() - start
        with self._lock:
            self._tree_seconds += took
            self.counts["tree"] += 1
            for key in unpaid:
                self._pending.put(key, self._pending.pop(key, 0.0) + took)
        return segs

    def _unpaid(self, keys: tuple[tuple, ...]) -> list[tuple]:
        """Of the metrics a query needs, those not customized whose trees have not yet cost
        what customizing would: while there is one, the query is answered with a tree."""
        with self._lock:
            missing = [k for k in keys if k not in self._metrics]
            after = self._customize_seconds if self.customize_after is None \
                else self.customize_after
            if all(self._pending.peek(k, 0.0) >= after for k in missing):
                return []
            return missing

    def _metric_of(self, key: tuple, vehicle: Vehicle | None) -> cch.Metric:
        """``metric`` of a key of ``_metric_keys``, its weights made by ``_weights``."""
        return self.metric(key, lambda: _weights(self.net, key, vehicle))

    def _weights_of(self, key: tuple, vehicle: Vehicle | None) -> cch.Weights:
        """The weights of a key of ``_metric_keys``, customized or not (the latter kept, the
        least recently used dropped first, until the metric is customized)."""
        with self._lock:
            found = self._metrics.peek(key) or self._uncustomized.peek(key)
            if found is not None:
                return found
        made = cch.Weights.of(self.net, _weights(self.net, key, vehicle))
        with self._lock:
            self._uncustomized.put(key, made)
        return made

    def _on_hierarchy(self, o: int, d: int, objective: str, vehicle: Vehicle | None,
                      soc: float, prices: Prices, unpaid: list[tuple] = ()
                      ) -> np.ndarray | None:
        """The route on the hierarchy, or None where a tree must answer. Of the metrics
        ``_metric_keys`` names, those ``unpaid`` are not customized: the query is then searched
        exactly on their plain weights, within the length of a route the hierarchy gives
        (``_bounded``); a plug-in hybrid's continuation needs its gasoline metric."""
        if vehicle is None and objective == "cost":
            return None  # the tree search says what is wrong
        keys = _metric_keys(objective, vehicle, self._tolled(prices))
        if len(keys) == 1:
            if unpaid:
                return self._bounded(self._weights_of(keys[0], vehicle), keys[0][0], o, d)
            return self._certified(self._metric_of(keys[0], vehicle), o, d)
        budget = vehicle.usable_energy_kwh(soc)  # validates soc
        if _gal_key(vehicle) in unpaid:
            return None
        kwh = self._weights_of(_kwh_key(vehicle), vehicle) if unpaid else \
            self._metric_of(_kwh_key(vehicle), vehicle)
        return self._plug_in_hybrid(o, d, vehicle, budget, prices, kwh)

    def _bounded(self, weights: cch.Weights, kind: str, o: int, d: int) -> np.ndarray | None:
        """The lightest path on weights not customized (of ``kind``: a ``_metric_keys``
        key's first part), searched exactly within the length (in those weights) of a route a
        customized metric gives (``_proxy``); None without one."""
        found = self._proxy(o, d, weights, kind)
        if found is None:
            return None
        with self._lock:
            self.counts["exact"] += 1
        return within(weights, o, d, found[3])

    def _certified(self, metric: cch.Metric, o: int, d: int) -> np.ndarray | None:
        """The metric's lightest path from ``o`` to ``d``, certified within ``cch.GAP``, or
        exact.

        A path not certified (none in double precision, where a route's exact length differs
        from the query's distance by the rounding alone; kept as a guard) is found exactly
        instead, within the uncertified path's length (an upper bound of the optimum:
        ``within``), so the search settles only the trip's neighbourhood (counted as
        ``counts["exact"]``). None when the query finds no path (the tree search then says
        why).
        """
        found = metric.path(o, d)
        if found is None:
            return None
        segs, _, bound, length = found
        if cch.certified(length, bound):
            return segs
        with self._lock:
            self.counts["exact"] += 1
        return within(metric, o, d, length)

    def _plug_in_hybrid(self, o: int, d: int, vehicle: Vehicle, budget: float,
                        prices: Prices, kwh: cch.Weights) -> np.ndarray | None:
        net = self.net
        tried, failed = self.continuations
        if tried >= JUDGE_AFTER and 2 * failed > tried:
            return None  # the hierarchy does not certify this network's continuations
        first = kwh.path(o, d, limit=budget) if isinstance(kwh, cch.Metric) else \
            self._proxy(o, d, kwh, "kwh")
        if first is not None and first[3] <= budget:
            if cch.certified(first[3], first[2]):
                return first[0]  # 1. all-electric
            # A route within E reaches the destination, so it is in A: its least-electricity
            # route is within that route's kWh.
            found = within(kwh, o, d, first[3])
            if found is not None:
                return found
        # 2. A, exactly.
        reach = self.reach(kwh.weights, o, d, budget)
        emin = reach.dist
        if emin[d] <= budget:
            return reach.path(d)
        # 3. The continuation on gasoline from where the battery runs out.
        crossing = reach.crossing()  # the segments leaving A, ascending
        if not len(crossing):
            return None
        _, gal = segment_energy(vehicle, net.length_mi[crossing], net.traffic[crossing],
                                energy_left=budget - emin[net.tail[crossing]],
                                kwh_needed=kwh.weights[crossing])
        # One seed per head, in ascending order of head: its cheapest crossing segment (the
        # first on a tie).
        pick = lightest_per_key(net.head[crossing], gal, crossing)
        seed_seg, seed_gal = crossing[pick], gal[pick]
        gas = self._metric_of(_gal_key(vehicle), vehicle)
        found = gas.path(net.head[seed_seg], d, seed_gal)
        certified = found is not None
        if certified:
            segs, start, bound, length = found
            which = int(np.searchsorted(net.head[seed_seg], start))
            exact = prices.cost(budget, seed_gal[which] + length)
            lower = prices.cost(budget, bound)
            certified = cch.certified(exact, lower)
        with self._lock:
            self.continuations[0] += 1
            self.continuations[1] += not certified
        if not certified:
            return None
        u = int(net.tail[seed_seg[which]])
        return np.concatenate([reach.path(u), [seed_seg[which]], segs]).astype(np.int64)

    def reach(self, weights: np.ndarray, origin: int, destination: int,
              limit: float) -> Reach:
        """The nodes within ``limit`` of ``origin`` on ``weights`` (a plug-in hybrid's battery
        reach on its kWh), exactly, searched no farther than ``destination`` where that is
        within it (``kernels.reach``, compiled: on workspace arrays kept per thread, so that it
        costs the nodes it reaches; scipy's Dijkstra allocates and fills arrays of the whole
        network on every call besides)."""
        from . import kernels  # numba: imported by the first search that needs it

        ws = getattr(self._workspace, "arrays", None)
        if ws is None:
            net, n, m = self.net, self.net.n_nodes, self.net.n_segments
            with self._lock:
                if self._csr is None:  # read only: the network's own (mapped) arrays
                    self._csr = (_int64(net.indptr), _int64(net.head), _int64(net.tail))
            ws = self._workspace.arrays = _Workspace(
                *self._csr, np.full(n, np.inf), np.full(n, -1, dtype=np.int64),
                np.full(n, -1, dtype=np.int64), np.zeros(n, dtype=np.int64), np.zeros(n),
                np.zeros(max(n, m), dtype=np.int64))
        ws.reached = kernels.reach(ws.indptr, ws.head, _float64(weights), int(origin),
                                   int(destination), float(limit), ws.dist, ws.pred, ws.pos,
                                   ws.touched, ws.reached, ws.hd, ws.hn)
        return Reach(ws, int(origin), float(limit))


    def _proxy(self, o: int, d: int, weights: cch.Weights, kind: str) -> tuple | None:
        """A route from ``o`` to ``d`` as ``cch.Metric.path`` gives one, uncertified (bound
        0), with its length in ``weights``: on the customized metric of the same ``kind`` used
        last (another vehicle's gallons or kWh: its route is near the lightest, and the search
        within its length small), else the shortest or the fastest; None without any."""
        with self._lock:
            metric = (next((m for k, m in reversed(self._metrics.items()) if k[0] == kind), None)
                      or self._metrics.peek(("distance",)) or self._metrics.peek(("time",)))
        found = None if metric is None else metric.path(o, d)
        if found is None:
            return None
        return found[0], found[1], 0.0, float(weights.weights[found[0]].sum())


class _Workspace:
    """``PointEngine.reach``'s arrays (``kernels.reach``'s): the network's CSR as int64, per
    node its distance, segment in, place in the heap and the nodes the last search reached,
    and the heap (its nodes' array long enough for the crossing segments too)."""

    def __init__(self, indptr, head, tail, dist, pred, pos, touched, hd, hn):
        self.indptr, self.head, self.tail = indptr, head, tail
        self.dist, self.pred, self.pos, self.touched = dist, pred, pos, touched
        self.hd, self.hn = hd, hn
        self.reached = 0


class Reach:
    """A battery reach (``PointEngine.reach``), valid until the thread's next one.

    Attributes
    ----------
    dist
        Each node's least weight from the origin, inf beyond the limit (or where the search
        stopped at the destination, possibly beyond the destination's).
    """

    def __init__(self, ws: _Workspace, origin: int, limit: float):
        self._ws, self._origin, self._limit = ws, origin, limit
        self.dist = ws.dist

    def path(self, node: int) -> np.ndarray:
        """The segments of the lightest route from the origin to ``node`` (reached)."""
        from . import kernels
        return kernels.reach_path(self._ws.pred, self._ws.tail, self._origin, int(node))

    def crossing(self) -> np.ndarray:
        """The segments from a node within the limit to one beyond it, ascending (when the
        search was not stopped at its destination)."""
        from . import kernels
        ws = self._ws
        # The heap's room is free once the search is done.
        return kernels.reach_crossing(ws.indptr, ws.head, ws.dist, ws.touched, ws.reached,
                                      self._limit, ws.hn)


def _own(x: np.ndarray, dtype) -> np.ndarray:
    """``x`` as a contiguous writeable array of ``dtype`` (a copy where it is not: the kernels
    are compiled for writeable arrays)."""
    a = np.ascontiguousarray(x, dtype=dtype)
    return a if a.flags.writeable else a.copy()


def _int64(x: np.ndarray) -> np.ndarray:
    """``x`` as contiguous int64, read-only or not: no copy where it is one already (a mapped
    network's arrays, shared by a service's workers; a copy was 240 MB a worker on a region
    of 12.5 million segments)."""
    return np.ascontiguousarray(x, dtype=np.int64)


def _float64(x: np.ndarray) -> np.ndarray:
    """``_int64`` for weights (a metric's, mapped from its file: no copy of 100 MB a query)."""
    return np.ascontiguousarray(x, dtype=np.float64)


def _weights(net: Network, key: tuple, vehicle: Vehicle | None) -> np.ndarray:
    """The weights of the metric ``key`` names (``_metric_keys``)."""
    if key[0] == "kwh":
        return electricity_kwh(net, vehicle)
    if key[0] == "gal":
        return gasoline_gal(net, vehicle)
    if key[0] == "usd":
        return first_mode_cost_usd(net, vehicle, key[2])
    return static_weights(net, key[0])


def _kwh_key(vehicle: Vehicle) -> tuple:
    return ("kwh", vehicle.energy_key[2])  # the kWh metric depends on mi/kWh alone


def _gal_key(vehicle: Vehicle) -> tuple:
    return ("gal", vehicle.energy_key[1])


def _metric_keys(objective: str, vehicle: Vehicle | None,
                 tolled: Prices | None = None) -> tuple[tuple, ...]:
    """The keys of the metrics a query on the hierarchy needs (``PointEngine._on_hierarchy``
    asks for these); ``tolled``: the prices, where they make tolls cost something (a vehicle
    with one fixed cost per segment is then queried on its money)."""
    if objective != "cost":
        return ((objective,),)
    if vehicle is None:
        return ()
    if tolled is not None and not vehicle.switches_to_gasoline:
        return (("usd", vehicle.energy_key, tolled),)
    if vehicle.switches_to_gasoline:
        return _kwh_key(vehicle), _gal_key(vehicle)
    return (_kwh_key(vehicle),) if vehicle.uses_battery else (_gal_key(vehicle),)


def within(weights: cch.Weights, o: int, d: int, upper: float) -> np.ndarray | None:
    """The lightest path from ``o`` to ``d``, given ``upper``, the length of some path between
    them: a Dijkstra limited to ``upper`` settles ``d`` and only the trip's neighbourhood. (One
    from each end, each limited to half, settles 40% fewer nodes on Porto, but with the
    meeting of the two was measured only 6-8% quicker.) None when ``d`` is not within ``upper``.
    """
    dist, pnode = dijkstra(weights.graph, indices=o, return_predecessors=True,
                           limit=upper * (1 + 1e-12))
    return weights.segments(_chain(pnode, o, d)) if np.isfinite(dist[d]) else None


def _chain(pnode: np.ndarray, o: int, d: int) -> np.ndarray:
    """The nodes of scipy's predecessor chain from ``o`` to ``d``."""
    nodes = [d]
    while nodes[-1] != o:
        nodes.append(int(pnode[nodes[-1]]))
    return np.asarray(nodes[::-1], dtype=np.int64)


_ENGINES: weakref.WeakKeyDictionary[Network, PointEngine] = weakref.WeakKeyDictionary()
_ENGINES_LOCK = threading.Lock()


def engine(net: Network) -> PointEngine:
    """The network's point-query engine (one per network, made on first use)."""
    with _ENGINES_LOCK:
        found = _ENGINES.get(net)
        if found is None:
            found = _ENGINES[net] = PointEngine(net)
        return found


def prepare(net: Network, order: np.ndarray | None = None, vehicles: Iterable[Vehicle] = (),
            prices: Prices | None = None) -> cch.Hierarchy:
    """Build the network's contraction hierarchy now, so that point queries use it from the
    first (``order``: a saved node order), and the metrics of ``vehicles`` (at ``prices``)."""
    return engine(net).prepare(order, vehicles, prices)
