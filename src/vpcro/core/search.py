"""Shortest-distance, shortest-time and least-cost trees on compiled Dijkstra (scipy.sparse.csgraph).

Every search returns a one-to-all ``Tree``: the objective's value at each node and the segment by
which each node is reached. A point-to-point route is a path read off the tree.

Least cost for each powertrain
------------------------------
Conventional and hybrid vehicles, and battery electric vehicles, have a fixed cost per segment
(gasoline, respectively electricity), so one Dijkstra on those costs is exact. A battery electric
route is feasible when its electricity is within the usable energy ``E``; since its cost is
proportional to its electricity, the least-cost route is also the least-energy one, so if it is
infeasible every route is, and it is returned with ``feasible: false`` by ``routes``.

The plug-in hybrid drives on electricity until the battery's usable energy ``E`` is spent, then on
gasoline (the crossing segment is split). Its least-cost tree is found with two static Dijkstra
runs and no per-state labels:

1. Dijkstra on the segments' electricity ``e`` gives ``Emin(v)``, the least electricity to reach
   ``v``. Nodes with ``Emin(v) <= E`` form the set ``A``; only they need to be settled
   (the run is limited to ``E``).
2. For ``t`` in ``A`` the least-cost route is the least-electricity route, cost ``p_e Emin(t)``:
   any route that is not all-electric spends all of ``E`` and buys gasoline, so costs more than
   ``p_e E >= p_e Emin(t)``.
3. For ``t`` outside ``A`` (set ``B``) every route spends ``E`` and buys gasoline. A route's
   prefix cost at a node ``x`` it reaches on electricity alone is ``p_e (E - E_rem)``; the rest of
   the route, ``f(E_rem)``, satisfies ``f(R + delta) - f(R) <= p_e delta`` (an extra kWh costs
   ``p_e`` and can only displace gasoline), so the cheaper of two labels at a node is never worse
   for any continuation, and a label reached on gasoline costs at least ``p_e E + f(0)``, no less
   than any electric label there. Hence some least-cost route to every node has, as its prefix to
   each node it passes, a least-cost route to that node (a tree). Along such a route the nodes of
   ``A`` come first (an ``A`` node's least-cost route is all-electric, so are its prefixes), each
   reached with ``Emin``; then one segment ``(u, v)``, ``u`` in ``A``, ``v`` in ``B``, on which the
   battery runs out (``Emin(u) <= E < Emin(u) + e(u, v)``, as ``v`` is not in ``A``); then only
   ``B`` nodes, on gasoline.
4. So the least cost to ``t`` in ``B`` is ``p_e E`` plus a multi-source Dijkstra on gasoline cost
   over the segments inside ``B``, from a virtual source joined to each ``v`` by every crossing
   segment ``(u, v)`` with the gasoline cost of its split (``costs.segment_energy`` entered
   with ``E - Emin(u)``). All weights are positive; the two runs settle ``A`` and ``B`` once
   each, so a plug-in hybrid tree costs about one full Dijkstra plus array work.

The argument holds for any positive prices, including electricity dearer per mile than gasoline.
Removing a cycle from a walk strictly lowers its cost (the cycle costs something and the rest of
the walk keeps at least as much energy, worth at most ``p_e`` a kWh), so the least-cost walk the
search finds is a simple path. Tests check all of this against brute-force enumeration of simple
paths on random networks.

Tolls
-----
A toll (``costs.segment_toll_usd``) is a fixed cost per segment, added to every search's weights:
for conventional, hybrid and battery electric vehicles the one Dijkstra stays exact. For the
plug-in hybrid it breaks step 3 (the cheaper label at a node may have less energy left, so it
is not better for every continuation), and ``plug_in_hybrid_labels`` searches labels of (cost,
energy left) instead, pruned by model.md's dominance rule; its routes need not form a tree
(``Tree.labels``).
"""

from __future__ import annotations

import heapq
import threading
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from .._errors import NoRouteError, VpcroError
from .._lru import LRU
from .costs import (
    first_mode_cost_usd,
    plug_in_weights,
    segment_energy,
    segment_toll_usd,
    static_weights,
    tolls_apply,
)
from .levels import Levels
from .network import Network
from .vehicles import DEFAULT_SOC, Prices, Vehicle
from .vocabulary import check_objective

_NONE = -1


@dataclass(frozen=True, eq=False)
class Tree:
    """A one-to-all tree from one origin.

    Attributes
    ----------
    net
        The network searched.
    origin
        The origin's node index.
    objective
        ``distance``, ``time`` or ``cost``.
    value
        The objective at each node (miles, hours or US dollars; ``inf`` where unreachable).
    pred
        The segment by which each node is reached (-1 at the origin and where unreachable).
    electric
        For a plug-in hybrid's cost tree, whether each node's route is all-electric; else None.
    labels
        Where the least-cost routes do not form a tree (a plug-in hybrid's with tolls:
        ``plug_in_hybrid_labels``), ``(segment, parent, best)``: each label's segment and
        parent label (-1 at the origin), and each node's best label (-1 where unreached);
        ``path`` follows them. Else None.
    """

    net: Network
    origin: int
    objective: str
    value: np.ndarray
    pred: np.ndarray
    electric: np.ndarray | None = None
    labels: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def __repr__(self) -> str:
        return f"Tree(origin={self.origin}, objective={self.objective!r}, {_reach(self.value)})"

    def reachable(self, node: int) -> bool:
        """Whether the tree reaches a node.

        Parameters
        ----------
        node
            A node index.

        Returns
        -------
        bool
        """
        return bool(np.isfinite(self.value[node]))

    def path(self, node: int) -> np.ndarray:
        """The tree's route from the origin to a node.

        Parameters
        ----------
        node
            A node index.

        Returns
        -------
        numpy.ndarray
            Segment indices in driving order (empty for the origin itself).

        Raises
        ------
        NoRouteError
            When the tree does not reach ``node``.
        """
        if not self.reachable(node):
            raise NoRouteError(f"no route from {self.net.node_ids[self.origin]!r} to "
                               f"{self.net.node_ids[node]!r}: not connected by the network's "
                               f"directed segments")
        segs = []
        if self.labels is not None:
            seg, parent, best = self.labels
            k = int(best[node])
            while k >= 0 and seg[k] >= 0:
                segs.append(int(seg[k]))
                k = int(parent[k])
            return np.array(segs[::-1], dtype=np.int64)
        pred = self.pred
        tail = self.net.tail
        while node != self.origin:
            s = int(pred[node])
            segs.append(s)
            node = int(tail[s])
        return np.array(segs[::-1], dtype=np.int64)


@dataclass(frozen=True, eq=False)
class Trees:
    """One-to-all trees from several origins at once.

    Attributes
    ----------
    net
        The network searched.
    origins
        The origins' node indices; row ``r`` is the tree from ``origins[r]``.
    objective
        ``distance``, ``time`` or ``cost``.
    value, pred, electric
        ``(len(origins), n_nodes)`` arrays, each row as in ``Tree``.
    labels
        Per row, ``Tree.labels``, where some row's routes form no tree; else None.
    """

    net: Network
    origins: np.ndarray
    objective: str
    value: np.ndarray
    pred: np.ndarray
    electric: np.ndarray | None = None
    labels: tuple | None = None

    def __repr__(self) -> str:
        return (f"Trees(origins={len(self.origins)}, objective={self.objective!r}, "
                f"{_reach(self.value)})")

    def tree(self, row: int) -> Tree:
        """One row as a ``Tree``.

        Parameters
        ----------
        row
            A row index (not a node index).

        Returns
        -------
        Tree
        """
        return Tree(self.net, int(self.origins[row]), self.objective, self.value[row],
                    self.pred[row], None if self.electric is None else self.electric[row],
                    None if self.labels is None else self.labels[row])

    @cached_property
    def levels(self) -> Levels:
        """The trees' reached nodes in breadth-first levels (``core.levels``), along whose paths
        ``study.pricing.tree_sums`` and ``price_trees`` sum (over ``labels`` where the routes
        form no tree: ``Levels.of_labels``)."""
        if self.labels is not None:
            return Levels.of_labels(self.labels, self.net.head, self.origins, self.net.n_nodes)
        return Levels.of(self.pred, self.net.tail, self.origins)


def _reach(value: np.ndarray) -> str:
    """How many of the (origin, node) pairs a tree's values reach, for a repr."""
    return f"reachable={int(np.isfinite(value).sum())}/{value.size}"


def _graph(net: Network, weights: np.ndarray) -> csr_matrix:
    n = net.n_nodes
    return csr_matrix((weights, net.csr_indices, net.csr_indptr), shape=(n, n))


def _check_origins(net: Network, origins) -> np.ndarray:
    arr = np.asarray(origins, dtype=np.int64).reshape(-1)
    if len(arr) and (arr.min() < 0 or arr.max() >= net.n_nodes):
        bad = arr[(arr < 0) | (arr >= net.n_nodes)][0]
        raise VpcroError(f"origin index {bad} is outside the network's {net.n_nodes} nodes")
    return arr


def _set_preds(net: Network, pred: np.ndarray, rows: np.ndarray, segs: np.ndarray,
               weight: np.ndarray, *, repeats: bool) -> None:
    """Record segments ``segs`` as the predecessors of their heads in tree rows ``rows``
    (``weight`` aligned with them); where ``repeats`` allows several per node, the lightest wins
    (the first on a tie).

    Dijkstra reports predecessor nodes; between two nodes with parallel segments the lightest is
    the one the distance came from.
    """
    key = net.head[segs] if pred.shape[0] == 1 else rows * net.n_nodes + net.head[segs]
    flat = pred.reshape(-1)
    if not repeats:
        flat[key] = segs
        return
    pick = lightest_per_key(key, weight, segs)
    flat[key[pick]] = segs[pick]


def lightest_per_key(key: np.ndarray, weight: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """For each distinct ``key``, the position of its lightest ``weight`` (the smallest ``segs``
    on a tie), in ascending order of key."""
    order = np.lexsort((segs, weight, key))
    sorted_key = key[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = sorted_key[1:] != sorted_key[:-1]
    return order[first]


def _cols(a: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``a[:, idx]``, quicker for the common single row."""
    return a[0][idx][None] if a.shape[0] == 1 else np.take(a, idx, axis=1)


def _row_segment(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.nonzero`` of a ``(rows, segments)`` mask (quicker through the flat index)."""
    flat = np.flatnonzero(mask)
    if mask.shape[0] == 1:
        return np.zeros(len(flat), dtype=np.int64), flat
    return np.divmod(flat, mask.shape[1])


def _preds_from_nodes(net: Network, pnode: np.ndarray, offset: np.ndarray | int = 0,
                      weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The (row, segment) pairs whose segment joins a node's Dijkstra predecessor to it.
    ``pnode`` holds scipy's predecessors (negative for none), numbered ``offset`` + node index
    in each row; of parallel segments only the lightest by ``weights`` (the first on a tie)
    counts (as ``cch.Weights.segments`` chooses between two nodes), so that each node has
    one."""
    target = net.tail if isinstance(offset, int) and offset == 0 else net.tail + offset
    match = _cols(pnode, net.head) == target
    if net.has_parallel and weights is not None:
        # Every segment is matched and the parallel ones not the lightest are then dropped
        # (only those are sorted: a few hundred on a city): quicker than gathering the ends of
        # the segments kept.
        segs, group = net.parallel_groups
        drop = np.ones(len(segs), dtype=bool)
        drop[lightest_per_key(group, weights[segs], segs)] = False
        match[:, segs[drop]] = False
    return _row_segment(match)


def weight_trees(net: Network, origin_indices, weights: np.ndarray, *, objective: str) -> Trees:
    """Dijkstra trees on fixed segment weights from every origin, in one call.

    Parameters
    ----------
    net
        The network.
    origin_indices
        The origins' node indices (``Network.node_index``).
    weights
        A positive weight per segment.
    objective
        The name the trees carry.

    Returns
    -------
    Trees

    Raises
    ------
    VpcroError
        For an origin that is not a node index.
    """
    origins = _check_origins(net, origin_indices)
    k = len(origins)
    dist, pnode = dijkstra(_graph(net, weights), indices=origins, return_predecessors=True)
    dist, pnode = dist.reshape(k, -1), pnode.reshape(k, -1)
    pred = np.full(dist.shape, _NONE, dtype=np.int64)
    rows, segs = _preds_from_nodes(net, pnode, weights=weights)
    _set_preds(net, pred, rows, segs, weights[segs], repeats=False)
    return Trees(net, origins, objective, dist, pred)


def trees(net: Network, origin_indices, objective: str, *, vehicle: Vehicle | None = None,
          soc: float = DEFAULT_SOC, prices: Prices = Prices()) -> Trees:
    """The trees of an objective from several origins, in a few compiled Dijkstra runs whatever
    the number of origins.

    Parameters
    ----------
    net
        The network.
    origin_indices
        The origins' node indices (``Network.node_index``).
    objective
        ``distance``, ``time`` or ``cost``.
    vehicle
        The vehicle (the cost objective needs one).
    soc
        The state of charge at the start.
    prices
        Energy prices.

    Returns
    -------
    Trees

    Raises
    ------
    VpcroError
        For an unknown objective, a cost objective without a vehicle, an invalid ``soc`` or an
        origin that is not a node index.
    """
    if check_objective(objective) != "cost":
        return weight_trees(net, origin_indices, static_weights(net, objective),
                            objective=objective)
    if vehicle is None:
        raise VpcroError("the cost objective needs a vehicle")
    budget = vehicle.usable_energy_kwh(soc)  # validates soc for every powertrain
    if not vehicle.switches_to_gasoline:  # then every segment has one fixed cost
        return weight_trees(net, origin_indices, first_mode_cost_usd(net, vehicle, prices),
                            objective="cost")
    if tolls_apply(net, prices):  # the two phases' argument needs no tolls: labels
        return plug_in_hybrid_labels(net, _check_origins(net, origin_indices), vehicle, budget,
                                     prices)
    return _plug_in_hybrid_trees(net, _check_origins(net, origin_indices), vehicle, budget,
                                 prices)


def _plug_in_hybrid_trees(net: Network, origins: np.ndarray, vehicle: Vehicle, budget: float,
                          prices: Prices) -> Trees:
    """The two-phase search of the module docstring for every origin at once: phase 1 is one
    multi-origin Dijkstra limited to the battery; phase 2 is one Dijkstra on a graph holding one
    copy of each origin's B set, all joined to a single virtual source (the copies share no
    segment, so their distances do not interact)."""
    k, n, m = len(origins), net.n_nodes, net.n_segments
    p_e, p_g = prices.electricity_usd_per_kwh, prices.gasoline_usd_per_gal
    kwh, gal_per_seg = plug_in_weights(net, vehicle)
    tail, head = net.tail, net.head
    emin, pnode = dijkstra(_graph(net, kwh), indices=origins, return_predecessors=True,
                           limit=budget)
    emin, pnode = emin.reshape(k, n), pnode.reshape(k, n)
    in_a = emin <= budget
    value = np.where(in_a, p_e * emin, np.inf)
    pred = np.full((k, n), _NONE, dtype=np.int64)
    tail_a, head_a = _cols(in_a, tail), _cols(in_a, head)  # (origins, segments)
    # scipy leaves nodes beyond the limit without predecessor, so these are A's segments.
    rows, segs = _preds_from_nodes(net, pnode, weights=kwh)
    _set_preds(net, pred, rows, segs, kwh[segs], repeats=False)

    rows, crossing = _row_segment(tail_a & ~head_a)
    if len(rows):
        _, gal = segment_energy(vehicle, net.length_mi[crossing], net.traffic[crossing],
                                energy_left=budget - emin[rows, tail[crossing]],
                                kwh_needed=kwh[crossing])
        crossing_usd = p_g * gal
        gas_usd = p_g * gal_per_seg
        inside = ~(tail_a | head_a)
        # Copy r of node u is node r * n + u; copies keep B's segments in CSR order, and the
        # virtual source (the last node) has one edge per crossing segment.
        source = k * n
        kept = np.zeros(k * m + 1, dtype=np.int32)
        np.cumsum(inside.reshape(-1), out=kept[1:])
        indptr = np.empty(source + 2, dtype=np.int32)
        starts = net.indptr[:n] if k == 1 else (np.arange(k)[:, None] * m + net.indptr[:n])
        indptr[:source] = kept[starts.reshape(-1)]
        indptr[source] = kept[-1]
        indptr[source + 1] = kept[-1] + len(rows)
        b_rows, b_segs = _row_segment(inside)
        head32 = net.csr_indices
        graph_b = csr_matrix(
            (np.concatenate([gas_usd[b_segs], crossing_usd]),
             np.concatenate([head32[b_segs] + (b_rows * n if k > 1 else 0),
                             head32[crossing] + (rows * n if k > 1 else 0)]).astype(
                                 np.int32, copy=False),
             indptr), shape=(source + 1, source + 1))
        gdist, gpred = dijkstra(graph_b, indices=source, return_predecessors=True)
        gdist, gpred = gdist[:source].reshape(k, n), gpred[:source].reshape(k, n)
        in_b = ~in_a
        value[in_b] = p_e * budget + gdist[in_b]
        # Copy predecessors are numbered r * n + u; the source and "none" match no segment.
        inner_rows, inner_segs = _preds_from_nodes(
            net, gpred, 0 if k == 1 else np.arange(k)[:, None] * n,
            weights=gas_usd)
        _set_preds(net, pred, inner_rows, inner_segs, gas_usd[inner_segs], repeats=False)
        # Nodes reached from the virtual source: the lightest crossing segment into each.
        seeded = gpred[rows, head[crossing]] == source
        _set_preds(net, pred, rows[seeded], crossing[seeded], crossing_usd[seeded], repeats=True)
    pred[np.arange(k), origins] = _NONE
    return Trees(net, origins, "cost", value, pred, electric=in_a)


def energy_slopes(vehicle: Vehicle, prices: Prices) -> tuple[float, float]:
    """``(s_up, s_down)`` of model.md's dominance rule for a plug-in hybrid's labels: the most
    a kWh more left can add to the rest of a route's money, and the most it can save."""
    rho = vehicle.mi_per_kwh / vehicle.mi_per_gal  # gallons one kWh displaces, by class
    change = prices.electricity_usd_per_kwh - prices.gasoline_usd_per_gal * rho
    return max(0.0, float(change.max())), max(0.0, float(-change.min()))


def plug_in_hybrid_labels(net: Network, origins: np.ndarray, vehicle: Vehicle, budget: float,
                          prices: Prices) -> Trees:
    """A plug-in hybrid's least-cost trees where segments cost tolls, by labels.

    With tolls the cheaper way to a node need not leave more energy, so the two phases of the
    module docstring do not hold. Each label is a route's (cost, energy left) at a node; labels
    are settled in order of cost (every segment costs something) and one is dropped when a
    settled label at its node makes it unnecessary by model.md's rule, ``c1 + s_up * max(0,
    E1 - E2) + s_down * max(0, E2 - E1) <= c2`` (``energy_slopes``): for any continuation,
    the settled one's total is then no more. Hence each node's first settled label is its
    least cost, and its route (followed through the labels) a simple path, as a cycle costs
    something and gives back at most what its energy is worth. Routes that do not extend one
    another's are kept as labels (``Tree.labels``).
    """
    k, n = len(origins), net.n_nodes
    energy_cost = prices.cost  # the cost model's one statement of energy's cost
    kwh_seg, _ = plug_in_weights(net, vehicle)
    toll = segment_toll_usd(net, prices).tolist()
    mu_cd = np.take(vehicle.mi_per_kwh, net.traffic)
    mu_cs = np.take(vehicle.mi_per_gal, net.traffic)
    d_l, e_l, cd_l, cs_l = (a.tolist() for a in (net.length_mi, kwh_seg, mu_cd, mu_cs))
    head, indptr = net.head.tolist(), net.indptr.tolist()
    s_up, s_down = energy_slopes(vehicle, prices)
    value = np.full((k, n), np.inf)
    pred = np.full((k, n), _NONE, dtype=np.int64)
    electric = np.zeros((k, n), dtype=bool)
    rows: list = []
    push, pop = heapq.heappush, heapq.heappop

    def dominated(here: list[tuple[float, float]], c: float, e: float) -> bool:
        return any(c1 + s_up * max(0.0, e1 - e) + s_down * max(0.0, e - e1) <= c
                   for c1, e1 in here)

    for r, origin in enumerate(origins.tolist()):
        lab_seg, lab_parent = [-1], [-1]
        kept: list[list[tuple[float, float]]] = [[] for _ in range(n)]
        best = [-1] * n
        heap = [(0.0, -budget, 0, origin, True)]  # (cost, -energy left, label, node, electric)
        while heap:
            c, neg_e, lab, u, elec = pop(heap)
            e = -neg_e
            here = kept[u]
            if here and dominated(here, c, e):
                continue
            here.append((c, e))
            if best[u] < 0:
                best[u] = lab
                value[r, u] = c
                electric[r, u] = elec
                pred[r, u] = lab_seg[lab]
            for s in range(indptr[u], indptr[u + 1]):
                need = e_l[s]
                if e >= need:
                    kwh, gal, left = need, 0.0, e - need
                else:  # costs.split_segment's arithmetic, on one segment
                    kwh, left = max(e, 0.0), 0.0
                    gal = max(d_l[s] - cd_l[s] * kwh, 0.0) / cs_l[s]
                cost = c + energy_cost(kwh, gal) + toll[s]
                v = head[s]
                if kept[v] and dominated(kept[v], cost, left):  # settled labels are final
                    continue
                lab_seg.append(s)
                lab_parent.append(lab)
                push(heap, (cost, -left, len(lab_seg) - 1, v, elec and gal == 0.0))
        seg_a, parent_a, best_a = (np.asarray(x, dtype=np.int64)
                                   for x in (lab_seg, lab_parent, best))
        # Where every best route extends the best route to the node before it, the routes form
        # a tree and ``pred`` alone holds them.
        reached = np.flatnonzero(best_a >= 0)
        reached = reached[seg_a[best_a[reached]] >= 0]
        tail_best = best_a[net.tail[seg_a[best_a[reached]]]]
        is_tree = bool(np.array_equal(parent_a[best_a[reached]], tail_best))
        rows.append(((seg_a, parent_a, best_a), is_tree))
    return Trees(net, origins, "cost", value, pred, electric=electric,
                 labels=None if all(t for _, t in rows) else tuple(x for x, _ in rows))


def tree(net: Network, origin_index: int, objective: str, *, vehicle: Vehicle | None = None,
         soc: float = DEFAULT_SOC, prices: Prices = Prices()) -> Tree:
    """The one-to-all tree of an objective from one origin.

    Parameters
    ----------
    net
        The network.
    origin_index
        The origin's node index (``Network.node_index``; ``compare`` and ``route`` take
        node ids).
    objective
        ``distance``, ``time`` or ``cost``.
    vehicle, soc, prices
        As for ``trees``.

    Returns
    -------
    Tree

    Raises
    ------
    VpcroError
        As ``trees``.
    """
    return trees(net, [origin_index], objective, vehicle=vehicle, soc=soc,
                 prices=prices).tree(0)


def shortest_tree(net: Network, origin_index: int, objective: str) -> Tree:
    """The shortest-distance (miles) or shortest-time (hours) tree from one origin.

    Parameters
    ----------
    net, origin_index
        As for ``tree``.
    objective
        ``distance`` or ``time``.

    Returns
    -------
    Tree

    Raises
    ------
    VpcroError
        For another objective (cost needs a vehicle), or an origin that is not a node index.
    """
    return tree(net, origin_index, objective)


def least_cost_tree(net: Network, origin_index: int, vehicle: Vehicle, *,
                    soc: float = DEFAULT_SOC, prices: Prices = Prices()) -> Tree:
    """The least-cost tree (US dollars) for a vehicle from one origin.

    Parameters
    ----------
    net, origin_index, vehicle, soc, prices
        As for ``tree``.

    Returns
    -------
    Tree

    Raises
    ------
    VpcroError
        For an invalid ``soc`` or an origin that is not a node index.
    """
    return tree(net, origin_index, "cost", vehicle=vehicle, soc=soc, prices=prices)


#: The bytes a ``TreeCache`` keeps by default. A tree holds a few numbers per node (about 0.6 MB
#: for a plug-in hybrid's cost tree on a 40,000-node network), so a bound by count alone would
#: let a service's memory grow with the network and with every distinct vehicle it is sent.
DEFAULT_CACHE_BYTES = 256 << 20
#: What one entry costs beyond its arrays (its key, the ``Tree`` and array objects, the dict's
#: link), counted so that many small trees are bounded as surely as a few large ones.
ENTRY_OVERHEAD_BYTES = 2048


class TreeCache:
    """A cache of one-origin trees bounded in bytes (and count), called as ``tree`` is, so
    queries that share an origin (a batch, a service's requests) search once.

    Trees are keyed by what they depend on, never by object identity: distance and time trees
    by origin alone; cost trees by the vehicle's conversion factors, the prices and, for a
    plug-in hybrid, the usable energy (other powertrains' trees do not depend on the charge).
    The least recently used trees go first. Several threads may call one cache.

    Parameters
    ----------
    size
        How many trees to keep at most (None: no bound by count); 0 keeps none.
    max_bytes
        How many bytes of trees to keep at most (``tree_nbytes`` each: the ``value``, ``pred``
        and ``electric`` arrays plus ``ENTRY_OVERHEAD_BYTES``). A tree larger than this
        alone is returned but not kept.
    """

    def __init__(self, size: int | None = 256, *, max_bytes: int = DEFAULT_CACHE_BYTES):
        self._trees: LRU[tuple, Tree] = LRU(size, max_bytes=max_bytes, nbytes=self.tree_nbytes)
        # The table is changed in several steps per call (look up, move, add, evict); a lock
        # keeps them whole when a service's threads share the cache. Searches run outside it.
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._trees)

    @property
    def nbytes(self) -> int:
        """The bytes the kept trees count for (at most ``max_bytes``)."""
        return self._trees.nbytes

    @property
    def max_bytes(self) -> int:
        """The bound on ``nbytes``."""
        return self._trees.max_bytes

    def __call__(self, net: Network, origin_index: int, objective: str, *,
                 vehicle: Vehicle | None = None, soc: float = DEFAULT_SOC,
                 prices: Prices = Prices()) -> Tree:
        """The tree ``tree`` gives for these arguments, searched at most once while it is kept.

        Parameters
        ----------
        net, origin_index, objective, vehicle, soc, prices
            As for ``tree``.

        Returns
        -------
        Tree
            Shared with every caller that asks for the same tree: not to be changed.
        """
        key = self._key(net, origin_index, objective, vehicle, soc, prices)
        hit = self._get(key)
        if hit is not None:
            return hit
        found = tree(net, origin_index, objective, vehicle=vehicle, soc=soc, prices=prices)
        self._keep(key, found)
        return found

    def get(self, net: Network, origin_index: int, objective: str, *,
            vehicle: Vehicle | None = None, soc: float = DEFAULT_SOC,
            prices: Prices = Prices()) -> Tree | None:
        """The kept tree for these arguments (as for ``tree``), or None: never searches."""
        return self._get(self._key(net, origin_index, objective, vehicle, soc, prices))

    @staticmethod
    def _key(net: Network, origin_index: int, objective: str, vehicle: Vehicle | None,
             soc: float, prices: Prices) -> tuple:
        # The key holds the network, so an id is never reused.
        key = (net, origin_index, objective)
        if objective == "cost" and vehicle is not None:
            key += (_vehicle_key(vehicle, soc), prices)
        return key

    def _get(self, key: tuple) -> Tree | None:
        with self._lock:
            return self._trees.get(key)

    @staticmethod
    def tree_nbytes(t: Tree) -> int:
        """What a tree counts for in the cache: the bytes its arrays keep alive (a row of a
        ``Trees`` keeps the whole block) and the entry's overhead.

        Parameters
        ----------
        t
            The tree.

        Returns
        -------
        int
        """
        arrays = (t.value, t.pred) if t.electric is None else (t.value, t.pred, t.electric)
        if t.labels is not None:
            arrays += tuple(t.labels)
        return ENTRY_OVERHEAD_BYTES + sum(
            int((a.base if isinstance(a.base, np.ndarray) else a).nbytes) for a in arrays)

    def _keep(self, key: tuple, found: Tree) -> None:
        if self._trees.max_items == 0 or self.tree_nbytes(found) > self._trees.max_bytes:
            return
        with self._lock:
            # Another thread may have searched the same tree meanwhile: this one replaces it.
            self._trees.put(key, found)


def _vehicle_key(v: Vehicle, soc: float) -> tuple:
    factors = tuple(None if a is None else a.tobytes() for a in (v.mi_per_gal, v.mi_per_kwh))
    usable = v.usable_energy_kwh(soc) if v.switches_to_gasoline else 0.0
    return (v.kind, factors, usable)
