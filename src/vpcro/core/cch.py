"""Customizable contraction hierarchies on a network, with certified point queries.

A ``Hierarchy`` is the metric-independent part: a nested-dissection order of the nodes
(RoutingKit's inertial flow on the coordinates, through ``routingkit_cch``) and the chordal
graph its contraction gives (``cch_kernels.contract``), built once per network. A ``Metric``
customizes it for one weight per segment (miles, hours, kWh or gallons of a vehicle) in a
fraction of a second on a metropolitan network.

A metric's weights are the segments' own, in double precision (``cch_kernels.customize``): no
rounding to integer units, whose error grows with a route's segments (RoutingKit's 32-bit
units could not certify routes of thousands of segments within ``GAP``). The distance a query
returns is a sum of at most ``n`` weights nested at most ``n`` deep (``n`` nodes), each
addition rounding by at most a relative ``2**-53``: the optimum is at least that distance times
``1 - n 2**-52``, the lower bound a route is certified against. The route is repriced exactly
(its segments' weights summed); where that is within ``GAP`` (relative) of the lower bound, the
route is certified within ``GAP`` of the optimum, as any route the hierarchy returns is (the
rounding's ``n 2**-52`` is 1.2e-9 on 5.2 million nodes, a thousandth of ``GAP``).
``Metric.path`` still reports the bound, and the caller still searches exactly where a route is
not certified: nothing is trusted unchecked.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.sparse import csr_matrix

from .._errors import VpcroError
from .network import Network
from .search import _graph

#: The largest relative difference between a certified route's exact length and the optimum.
GAP = 1e-6
#: A metric's arrays per arc (``Metric.customize``): the weight up and down, and the node each
#: one's shortcut passes through or the segment it is.
ARCS = (("up", np.float64), ("down", np.float64), ("up_via", np.int32), ("down_via", np.int32))
#: A double's relative rounding, twice over: each addition of non-negative weights rounds by
#: at most half of it.
_ROUNDING = 2.0 ** -52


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


def _kernels():
    # Imported on first use: importing numba takes most of a second, which a process that
    # never queries a hierarchy should not pay.
    from . import cch_kernels

    return cch_kernels


@dataclass(eq=False)
class Hierarchy:
    """The metric-independent contraction of a network (one per network).

    Attributes
    ----------
    net : Network
    order : numpy.ndarray
        The nodes in contraction order (inertial nested dissection on the coordinates).
    first, head, tail : numpy.ndarray
        The chordal graph in rank space: node ``x``'s arcs up to its upper neighbours are
        ``first[x]:first[x + 1]``, each from ``tail`` up to ``head`` (ascending per node).
    parent : numpy.ndarray
        Each rank's parent in the elimination tree (its lowest upper neighbour; ``-1``: none).
    seg_arc, seg_up : numpy.ndarray
        Each segment's arc (``-1``: a loop) and whether it drives up it.
    """

    net: Network
    order: np.ndarray
    first: np.ndarray = field(repr=False, default=None)
    head: np.ndarray = field(repr=False, default=None)
    tail: np.ndarray = field(repr=False, default=None)
    parent: np.ndarray = field(repr=False, default=None)
    seg_arc: np.ndarray = field(repr=False, default=None)
    seg_up: np.ndarray = field(repr=False, default=None)
    _local: threading.local = field(repr=False, default_factory=threading.local)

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
            When ``order`` is not a permutation of the nodes, or routingkit-cch is missing
            (needed to order them).
        """
        if order is None:
            order = np.asarray(_rk().compute_order_inertial(
                net.n_nodes, net.tail.tolist(), net.head.tolist(), net.lat.tolist(),
                net.lon.tolist()), dtype=np.int64)
        else:
            order = np.asarray(order, dtype=np.int64)
            if (order.shape != (net.n_nodes,)
                    or not np.array_equal(np.sort(order), np.arange(net.n_nodes))):
                raise VpcroError("the saved node order is not a permutation of the network's "
                                 "nodes")
        order.flags.writeable = False
        rank = np.empty(net.n_nodes, dtype=np.int64)
        rank[order] = np.arange(net.n_nodes)
        if len(net.tail) >= 2 ** 31 - 1:
            raise VpcroError("a contraction hierarchy holds at most 2**31 - 2 segments")
        k = _kernels()
        rt, rh = rank[np.asarray(net.tail)], rank[np.asarray(net.head)]
        edge = rt != rh
        first, head = k.contract(net.n_nodes, np.minimum(rt, rh)[edge], np.maximum(rt, rh)[edge])
        tail = np.repeat(np.arange(net.n_nodes, dtype=np.int32), np.diff(first))
        parent = np.full(net.n_nodes, -1, dtype=np.int32)
        has = np.diff(first) > 0
        parent[has] = head[first[:-1][has]]
        seg_arc, seg_up = k.arcs_of_segments(first, head, rt, rh)
        made = cls(net, order, first, head, tail, parent,
                   seg_arc.astype(np.int32), seg_up)
        made.__dict__["rank"] = rank  # the cached property, already computed
        rank.flags.writeable = False
        return made

    @cached_property
    def rank(self) -> np.ndarray:
        """Each node's place in ``order``."""
        rank = np.empty(len(self.order), dtype=np.int64)
        rank[self.order] = np.arange(len(self.order))
        rank.flags.writeable = False
        return rank

    @property
    def n_arcs(self) -> int:
        """The chordal graph's arcs (each with a weight either way in a metric)."""
        return len(self.head)

    def state(self) -> tuple[np.ndarray, ...]:
        """This thread's query state (distances, predecessors and marks per rank, set by each
        query on the ranks it reaches alone, so that only their pages are ever resident): one
        per thread, shared by the hierarchy's metrics."""
        found = getattr(self._local, "state", None)
        if found is None:
            n = self.net.n_nodes
            found = self._local.state = (
                np.empty(n), np.empty(n, dtype=np.int32), np.empty(n),
                np.empty(n, dtype=np.int32), np.zeros(n, dtype=bool),
                np.empty(2 * n, dtype=np.int32))
        return found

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
        The weights as scipy's CSR graph, made on first use (a metric whose queries are all
        certified never needs it: 12 bytes a segment).
    """

    net: Network
    weights: np.ndarray

    @cached_property
    def graph(self) -> csr_matrix:
        return _graph(self.net, self.weights)

    @classmethod
    def of(cls, net: Network, weights: np.ndarray) -> Weights:
        """The weights (non-negative, finite)."""
        return cls(net, np.asarray(weights, dtype=float))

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
    """A hierarchy customized for one weight per segment: each arc's weight either way, and
    the node its shortcut passes through or the segment it is (24 bytes an arc).

    Attributes
    ----------
    hierarchy : Hierarchy
    """

    hierarchy: Hierarchy = field(repr=False, default=None)
    _arcs: tuple = field(repr=False, default=())

    @classmethod
    def customize(cls, hierarchy: Hierarchy, weights: np.ndarray,
                  out: tuple[np.ndarray, ...] | None = None) -> Metric:
        """The metric of ``weights`` (non-negative, finite) on ``hierarchy``; into ``out``
        when given (``ARCS``' arrays, one entry an arc each: a file's mapped pages)."""
        weights = np.asarray(weights, dtype=float)
        k = _kernels()
        if out is None:
            arcs = k.customize(hierarchy.first, hierarchy.head, hierarchy.seg_arc,
                               hierarchy.seg_up, weights)
        else:
            k.customize_into(hierarchy.first, hierarchy.head, hierarchy.seg_arc,
                             hierarchy.seg_up, weights, *out)
            arcs = tuple(out)
        return cls(hierarchy.net, weights, hierarchy, arcs)

    @property
    def arc_weights(self) -> tuple[np.ndarray, np.ndarray]:
        """Each arc's weight driven up it and driven down it (``Hierarchy.first``/``head``'s
        order), for searches of the caller's on the hierarchy."""
        return self._arcs[0], self._arcs[1]

    @classmethod
    def of_arrays(cls, hierarchy: Hierarchy, weights: np.ndarray,
                  arcs: tuple[np.ndarray, ...]) -> Metric:
        """A metric customized before (``customize``'s arrays, read back from a file)."""
        return cls(hierarchy.net, weights, hierarchy, tuple(arcs))

    @property
    def arcs(self) -> tuple[np.ndarray, ...]:
        """The arrays ``ARCS`` names, one entry an arc each."""
        return self._arcs

    @property
    def nbytes(self) -> int:
        """The bytes of its arrays: the weights and the arcs' (what a cache of metrics counts;
        the exact searches' graph, where one is made, is not)."""
        return int(self.weights.nbytes) + sum(int(a.nbytes) for a in self._arcs)

    def path(self, source: int | np.ndarray, target: int, initial: np.ndarray | None = None,
             *, limit: float | None = None) -> tuple[np.ndarray, int, float, float] | None:
        """The lightest path to ``target`` from ``source``, or from any of several sources,
        each with its ``initial`` weight.

        Returns
        -------
        (segments, source, bound, length) or None
            The path's segments in driving order, the source node it starts from, a lower
            bound of the optimum (initial weight included: the query's distance less its
            rounding) and the path's exact length from that source (without the initial
            weight); None when there is no path, and when the lower bound is above ``limit``
            (the path is then not unpacked: a plug-in hybrid's trip beyond its battery needs
            no all-electric route).
        """
        h = self.hierarchy
        rank = h.rank
        if initial is None:
            sources = np.array([rank[int(source)]], dtype=np.int64)
            init = np.zeros(1)
        else:
            sources = rank[np.asarray(source, dtype=np.int64)]
            init = np.asarray(initial, dtype=float)
        net = self.net
        distance, segs, start = _kernels().query(
            h.first, h.head, h.tail, h.parent, *self._arcs, sources, init,
            np.array([rank[int(target)]], dtype=np.int64), np.zeros(1), *h.state())
        bound = distance * (1.0 - _ROUNDING * max(net.n_nodes, 1))
        if not np.isfinite(distance) or limit is not None and bound > limit:
            return None
        return segs, int(h.order[start]), bound, float(self.weights[segs].sum())
