"""Customizable contraction hierarchies (RoutingKit's, through ``routingkit_cch``) on a network,
with certified point queries.

A ``Hierarchy`` is the metric-independent part: a nested-dissection order of the nodes (inertial
flow on the coordinates) and the contraction it gives, built once per network. A ``Metric``
customizes it for one weight per segment (miles, hours, kWh or gallons of a vehicle) in a
fraction of a second.

RoutingKit's weights are 32-bit integers. A metric rounds each weight *down* to whole units of
``1 / scale``, so the integer length of every path is at most its exact length times ``scale``:
the integer distance a query returns, over ``scale``, is a lower bound of the exact optimum. The
route it returns is then repriced exactly, in floating point; where that exact length is within
``GAP`` (relative) of the lower bound, the route is certified within ``GAP`` of the optimum.
Where it is not (a very short trip, whose few units round coarsely), or where the integer
distance nears RoutingKit's infinity, ``Metric.path`` says so and the caller searches exactly.

``scale`` is chosen so that the longest shortest path fits in ``2**30`` units, half of
RoutingKit's infinity: on a strongly connected network (as vpcro imports them) one node ``r``'s
forward and backward trees bound every distance, ``d(a, b) <= d(a, r) + d(r, b)``; elsewhere the
``n - 1`` heaviest segments bound every simple path. A query whose integer distance still nears
the infinity is not certified, never wrong.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from .._errors import VpcroError
from .network import Network
from .search import _graph

#: The largest relative difference between a certified route's exact length and the optimum.
GAP = 1e-6
#: The integer distances a metric aims to keep within (RoutingKit's infinity is 2**31 - 1).
_SPAN = float(2 ** 30)
#: A query whose integer distance is above this is not trusted (near RoutingKit's infinity).
_TRUSTED = 2 ** 31 - 2 ** 24


def certified(length: float, bound: float) -> bool:
    """Whether a route's exact ``length`` is within ``GAP`` (relative) of ``bound``, a lower
    bound of the optimum: the route is then certified."""
    return length - bound <= GAP * bound


def available() -> bool:
    """Whether RoutingKit's bindings (``routingkit-cch``) are installed."""
    try:
        import routingkit_cch  # noqa: F401
    except ImportError:
        return False
    return True


def _rk():
    try:
        import routingkit_cch
    except ImportError:
        raise VpcroError("point queries on a contraction hierarchy need routingkit-cch, a "
                         "dependency of vpcro: pip install routingkit-cch") from None
    return routingkit_cch


@dataclass(eq=False)
class Hierarchy:
    """The metric-independent contraction of a network (one per network).

    Attributes
    ----------
    net : Network
    order : numpy.ndarray
        The nodes in contraction order (inertial nested dissection on the coordinates).
    """

    net: Network
    order: np.ndarray
    _cch: object = field(repr=False, default=None)

    @classmethod
    def build(cls, net: Network, order: np.ndarray | None = None) -> Hierarchy:
        """Order the network's nodes (unless ``order`` is given, from a saved index) and
        contract them.

        Parameters
        ----------
        net : Network
        order : numpy.ndarray, optional
            A permutation of the node indices.

        Returns
        -------
        Hierarchy

        Raises
        ------
        VpcroError
            When ``order`` is not a permutation of the nodes, or routingkit-cch is missing.
        """
        rk = _rk()
        tail, head = net.tail.tolist(), net.head.tolist()
        if order is None:
            order = np.asarray(rk.compute_order_inertial(
                net.n_nodes, tail, head, net.lat.tolist(), net.lon.tolist()), dtype=np.int64)
        else:
            order = np.asarray(order, dtype=np.int64)
            if (order.shape != (net.n_nodes,)
                    or not np.array_equal(np.sort(order), np.arange(net.n_nodes))):
                raise VpcroError("the saved node order is not a permutation of the network's "
                                 "nodes")
        order.flags.writeable = False
        return cls(net, order, rk.CCH(order.tolist(), tail, head, False))

    @cached_property
    def rank(self) -> np.ndarray:
        """Each node's place in ``order``."""
        rank = np.empty(len(self.order), dtype=np.int64)
        rank[self.order] = np.arange(len(self.order))
        rank.flags.writeable = False
        return rank

    def metric(self, weights: np.ndarray) -> Metric:
        """Customize the hierarchy for a weight per segment (non-negative, finite)."""
        return Metric.customize(self, weights)


@dataclass(eq=False)
class Weights:
    """One weight per segment as scipy's CSR graph, for the exact searches beside the queries:
    what a metric is without (or before) its customization.

    Attributes
    ----------
    net : Network
    weights : numpy.ndarray
        The exact weight of each segment.
    graph : scipy.sparse.csr_matrix
        The weights as scipy's CSR graph.
    """

    net: Network
    weights: np.ndarray
    graph: csr_matrix = field(repr=False, default=None)

    @classmethod
    def of(cls, net: Network, weights: np.ndarray) -> Weights:
        """The weights (non-negative, finite) with their graph."""
        weights = np.asarray(weights, dtype=float)
        return cls(net, weights, _graph(net, weights))

    def segments(self, nodes: np.ndarray) -> np.ndarray:
        """The segments joining consecutive ``nodes``: of parallel segments the lightest (the
        first on a tie), as the trees take."""
        nodes = np.asarray(nodes, dtype=np.int64)
        keys, order = self.net.pair_order
        want = nodes[:-1] * self.net.n_nodes + nodes[1:]
        first = np.searchsorted(keys, want)
        segs = order[first]
        if self.net.has_parallel:  # only the route's own pairs are resolved, not the network's
            for i in np.flatnonzero(self.net.pair_shared[first]).tolist():
                end = np.searchsorted(keys, want[i], side="right")
                among = order[first[i]:end]  # ascending: argmin takes the first on a tie
                segs[i] = among[np.argmin(self.weights[among])]
        return segs


@dataclass(eq=False)
class Metric(Weights):
    """A hierarchy customized for one weight per segment, in integer units of ``1 / scale``.

    Attributes
    ----------
    hierarchy : Hierarchy
    scale : float
        Integer units per unit of weight.
    """

    hierarchy: Hierarchy = field(repr=False, default=None)
    scale: float = 1.0
    _metric: object = field(repr=False, default=None)
    _local: threading.local = field(repr=False, default_factory=threading.local)

    @classmethod
    def customize(cls, hierarchy: Hierarchy, weights: np.ndarray) -> Metric:
        """The metric of ``weights`` on ``hierarchy`` (see the module docstring for the
        scale)."""
        net = hierarchy.net
        weights = np.asarray(weights, dtype=float)
        graph = _graph(net, weights)
        root = int(np.argmax(np.diff(net.indptr))) if net.n_nodes else 0
        out = dijkstra(graph, indices=root)
        back = dijkstra(graph.T.tocsr(), indices=root)
        if np.isfinite(out).all() and np.isfinite(back).all():  # strongly connected
            reach = float(out.max() + back.max())
        else:  # a shortest path is simple: at most the n - 1 heaviest segments
            k = min(len(weights), max(net.n_nodes - 1, 1))
            reach = float(np.partition(weights, len(weights) - k)[len(weights) - k:].sum()) \
                if len(weights) else 0.0
        scale = _SPAN / max(reach, float(weights.max(initial=0.0)), 1e-300)
        units = np.floor(weights * scale).astype(np.int64)
        return cls(net, weights, graph, hierarchy, scale,
                   _rk().CCHMetric(hierarchy._cch, units.tolist()))

    def _query(self):
        # A RoutingKit query object holds per-search state: one per thread.
        q = getattr(self._local, "query", None)
        if q is None:
            q = self._local.query = _rk().CCHQuery(self._metric)
        return q

    def path(self, source: int | np.ndarray, target: int, initial: np.ndarray | None = None,
             *, limit: float | None = None) -> tuple[np.ndarray, int, float, float] | None:
        """The lightest path to ``target`` from ``source``, or from any of several sources,
        each with its ``initial`` weight.

        Returns
        -------
        (segments, source, bound, length) or None
            The path's segments in driving order, the source node it starts from, a lower
            bound of the optimum (initial weight included) and the path's exact length from
            that source (without the initial weight); None when RoutingKit finds no path or
            its integer distance is out of the trusted range (the caller then searches
            exactly), and when the lower bound is above ``limit`` (the path is then not
            unpacked: a plug-in hybrid's trip beyond its battery needs no all-electric route).
        """
        q = self._query()
        if initial is None:
            result = q.run(int(source), int(target))
        else:
            units = np.floor(np.asarray(initial, dtype=float) * self.scale).astype(np.int64)
            result = q.run_multi(list(zip(np.asarray(source).tolist(), units.tolist())),
                                 [(int(target), 0)])
        distance = result.distance
        if distance is None or distance > _TRUSTED or (
                limit is not None and distance / self.scale > limit):
            del result
            return None
        segs = np.asarray(result.arc_path, dtype=np.int64)
        start = int(self.net.tail[segs[0]]) if len(segs) else int(
            result.node_path[0])
        del result  # RoutingKit's query is reusable only once its result is gone
        return segs, start, distance / self.scale, float(self.weights[segs].sum())
