"""Compiled loops of the money-against-time searches (``pareto``): the bounds to a destination
(a reverse Dijkstra, or read off a contraction hierarchy's customized metrics) and the label
searches, over a network's CSR arrays; and a plug-in hybrid point query's battery reach
(``point.PointEngine.reach``).

They are numba's ``@njit`` functions, compiled on first use and cached on disk
(``cache=True``), so a process pays the compilation once per machine and the loading of the
cached code (a fraction of a second) once per process. They do in the same order the same float
operations as the rules ``pareto``'s docstring states, so their sums are the ones
``pricing.price_routes`` gives the same routes, to the bit.

A label search's labels are numbered in the order they are made (0: the origin's), each with
its parent label and its segment; the heap pops them in lexicographic order of (key bound, time
bound, money, time, energy, node, label), a total order, so which labels a search settles does
not depend on how the heap is laid out.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_INF = np.inf
#: What landmark bounds are scaled by, so that rounding cannot make one exceed a route's weight.
SHRINK = 1.0 - 1e-9


# --- the heap: label numbers, ordered by their rows of F (five floats), node and number --------

@njit(cache=True, inline="always")
def _before(F, node, a, b):
    """Whether label ``a`` comes before label ``b``: the tuples (F[a], node[a], a) compared."""
    for j in range(5):
        x, y = F[a, j], F[b, j]
        if x != y:
            return x < y
    if node[a] != node[b]:
        return node[a] < node[b]
    return a < b


@njit(cache=True, inline="always")
def _push(heap, key, size, F, node, lab):
    """Add ``lab`` to the heap of ``size`` entries (``heap`` and ``key``, each entry's first
    float beside it so that most comparisons read only ``key``, have room); the new size."""
    k = size
    x = F[lab, 0]
    while k > 0:
        up = (k - 1) >> 1
        y = key[up]
        if x < y or x == y and _before(F, node, lab, heap[up]):
            heap[k] = heap[up]
            key[k] = y
            k = up
        else:
            break
    heap[k] = lab
    key[k] = x
    return size + 1


@njit(cache=True, inline="always")
def _pop(heap, key, size, F, node):
    """Remove the first label of a heap of ``size >= 1`` entries; it, and the new size."""
    top = heap[0]
    size -= 1
    if size > 0:
        last = heap[size]
        x = key[size]
        k = 0
        while True:
            c = 2 * k + 1
            if c >= size:
                break
            if c + 1 < size:
                y0, y1 = key[c], key[c + 1]
                if y1 < y0 or y1 == y0 and _before(F, node, heap[c + 1], heap[c]):
                    c += 1
            y = key[c]
            if y < x or y == x and _before(F, node, heap[c], last):
                heap[k] = heap[c]
                key[k] = y
                k = c
            else:
                break
        heap[k] = last
        key[k] = x
    return top, size


@njit(cache=True)
def _grow_f(a, n):
    out = np.empty((n, a.shape[1]), dtype=a.dtype)
    out[:a.shape[0]] = a
    return out


@njit(cache=True)
def _grow_i(a, n):
    out = np.empty(n, dtype=a.dtype)
    out[:a.shape[0]] = a
    return out


@njit(cache=True, inline="always")
def _labels_from(origin, f0, f1):
    """A label search's store (its labels' floats, nodes, parents, segments, and its heap)
    holding the origin's label (0), of bounds ``f0``, ``f1`` and nothing spent; and the
    arrays of its destination points (``_add_point``)."""
    room = 1024
    store = (np.empty((room, 5)), np.empty(room, dtype=np.int64),
             np.empty(room, dtype=np.int64), np.empty(room, dtype=np.int64),
             np.empty(room, dtype=np.int64), np.empty(room))
    F, node, par, seg, heap, hkey = store
    F[0, 0], F[0, 1], F[0, 2], F[0, 3], F[0, 4] = f0, f1, 0.0, 0.0, 0.0
    node[0], par[0], seg[0] = origin, -1, -1
    _push(heap, hkey, 0, F, node, 0)
    return store, np.empty((16, 2)), np.empty(16, dtype=np.int64)


@njit(cache=True, inline="always")
def _next_label(store, size):
    """Pop the first label: it, the heap's new size, its five floats and its node."""
    F, node, _, _, heap, hkey = store
    lab, size = _pop(heap, hkey, size, F, node)
    return lab, size, F[lab, 0], F[lab, 1], F[lab, 2], F[lab, 3], F[lab, 4], node[lab]


@njit(cache=True, inline="always")
def _add_label(store, labels, size, f0, f1, f2, f3, f4, v, lab, s):
    """Make label number ``labels`` (at node ``v``, from ``lab`` by segment ``s``) and push it;
    the store (its arrays grown where full) and the heap's new size."""
    F, node, par, seg, heap, hkey = store
    if labels == F.shape[0]:
        room = 2 * labels
        F, node, par = _grow_f(F, room), _grow_i(node, room), _grow_i(par, room)
        seg, heap, hkey = _grow_i(seg, room), _grow_i(heap, room), _grow_i(hkey, room)
    F[labels, 0], F[labels, 1], F[labels, 2], F[labels, 3], F[labels, 4] = f0, f1, f2, f3, f4
    node[labels], par[labels], seg[labels] = v, lab, s
    size = _push(heap, hkey, size, F, node, labels)
    return (F, node, par, seg, heap, hkey), size


@njit(cache=True, inline="always")
def _add_point(pts, labs, found, money, time, lab):
    """Record a destination label; the arrays (grown where full) and the new count."""
    if found == labs.shape[0]:
        pts, labs = _grow_f(pts, 2 * found), _grow_i(labs, 2 * found)
    pts[found, 0], pts[found, 1], labs[found] = money, time, lab
    return pts, labs, found + 1


@njit(cache=True, inline="always")
def _answer(store, labels, pts, labs, found, truncated, settled):
    """A search's answer, as ``fixed_search`` returns it."""
    return store[2][:labels], store[3][:labels], pts[:found], labs[:found], truncated, settled


# --- bounds ------------------------------------------------------------------------------------

class Bound:
    """A reverse Dijkstra to one destination that can be run further: ``run`` settles nodes
    until a given node is settled or the next is beyond a limit, ``finish`` gives the
    distances (inf beyond the last limit) and each node's first segment towards the
    destination.

    ``rev_indptr``, ``rev_tail``, ``rev_seg``: the reverse CSR (for each node, the tails of the
    segments into it and those segments' numbers, in the order of their numbers);
    ``rev_weight``: each of those segments' weight, in the same order (so that the loop reads
    the weights in sequence, not scattered by segment number).

    The distances are those of any exact Dijkstra (each the least over a node's segments of
    its head's distance plus the weight, in floats: the same float additions whichever order
    the nodes are settled in), so they are scipy's to the bit; of a node's segments that give
    its distance, the first relaxed is its next (of parallel segments, the first). The queue is
    a four-ary heap of the nodes reached, each once (its key lowered in place), so a run does
    at most one push and one pop a node.

    **Guided** (``guide``: the landmark table of the same weights, as ``landmark_table``
    makes it, ``M`` its largest finite entry, and an ``origin``): where the distances are read only at nodes a route from ``origin`` passes
    within the limit, the run is an A* towards ``origin``: nodes are popped in the order of
    their distance plus ``p(u)``, the landmarks' lower bound on the weight from ``origin`` to
    ``u`` (times ``1 - 1e-9``), a node whose distance falls after it was popped is put back,
    and ``run``'s limit is on that key. ``finish(limit=L)`` gives a node's distance where it
    is within ``L`` and its key within ``L + 1e-13 M`` (inf elsewhere), and these are the plain
    run's to the bit: the run goes on to the key ``L' = L (1 + 1e-8) + 1e-12 M``; along the
    least route from such a node ``x`` to the destination the keys are at most ``x``'s (``p``
    is consistent: the landmarks' bound changes along a segment by at most its weight) plus
    the rounding of the bounds (a few units in the last place of ``M``), so within ``L'``:
    every node of that route was popped after its distance was last lowered, so relaxed the
    next with its least distance, and ``x``'s distance is the least (the same float sums as
    any exact run). A node that a route from ``origin`` of weight at most ``L`` passes has a
    key within ``L + 1e-13 M`` (``p`` is a lower bound, but for rounding), so is given its
    distance; a node given one is given the plain run's, within ``L``. ``run(stop=u)`` goes
    on past ``u`` to the key ``dist[u]`` so adjusted, which makes ``u``'s distance and next
    segments the least.
    """

    def __init__(self, rev_indptr, rev_tail, rev_seg, rev_weight, destination, guide=None):
        self.graph = (rev_indptr, rev_tail, rev_seg, rev_weight)
        n = rev_indptr.shape[0] - 1
        if guide is None:
            self.guide, self.scale = (_NO_TABLE, _NO_ROW, -1), 0.0
        else:
            table, scale, origin = guide
            first = table[int(origin)].copy()
            self.guide, self.scale = (table, first, int(origin)), float(scale)
        self.dist, self.nxt, self.pos, self.pot, self.heap = _dijkstra_start(
            n, int(destination), self.guide[2] >= 0)

    def _outer(self, limit: float) -> float:
        """The key a guided run goes on to for distances within ``limit`` (``limit``
        unguided)."""
        if self.guide[2] < 0:
            return limit
        return limit * (1.0 + 1e-8) + 1e-12 * self.scale

    def _run(self, stop: int, limit: float) -> None:
        self.heap = _dijkstra_run(*self.graph, self.dist, self.nxt, self.pos, self.pot,
                                  *self.guide, self.heap, int(stop), float(limit))

    def run(self, *, stop: int = -1, limit: float = _INF) -> None:
        """Settle nodes until ``stop`` is settled or the next is beyond ``limit``."""
        self._run(stop, self._outer(limit))
        if stop >= 0 and self.guide[2] >= 0 and self.pos[stop] == _SETTLED:
            self._run(-1, self._outer(float(self.dist[stop])))

    def finish(self, *, limit: float = _INF) -> tuple[np.ndarray, np.ndarray]:
        """Run to ``limit``; the distances (inf where beyond it or unreachable) and next
        segments (-1 there and at the destination)."""
        self._run(-1, self._outer(limit))
        _beyond_to_inf(self.dist, self.nxt, self.pos, self.pot, self.heap[3], self.heap[4],
                       float(limit), 1e-13 * self.scale)
        return self.dist, self.nxt


def reverse_dijkstra(rev_indptr, rev_tail, rev_seg, rev_weight, destination, limit=_INF):
    """``Bound``'s distances and next segments, run to ``limit`` at once."""
    return Bound(rev_indptr, rev_tail, rev_seg, rev_weight, destination).finish(limit=limit)


_SETTLED = -2  # ``Bound.pos`` of a settled node (-1: not reached; else its place in the heap)
_NO_TABLE = np.empty((0, 0))
_NO_ROW = np.empty(0)


def landmark_table(to: np.ndarray, frm: np.ndarray) -> np.ndarray:
    """Landmark distances (``to[k]``: every node's distance to landmark ``k``, ``frm[k]``: from
    it) as one row a node, ``to`` then ``frm``: what a guided ``Bound`` reads of a node at
    once."""
    return np.ascontiguousarray(np.concatenate([to, frm]).T)


@njit(cache=True, inline="always")
def _landmark_lower(table, first, x):
    """The landmarks' lower bound on the weight from the node of row ``first`` of ``table``
    (``landmark_table``) to ``x``, as ``_landmark_bound`` gives it, but inf where a landmark
    reaches the origin and not ``x`` (nor then can the origin): so the bound stays consistent
    where some terms are not finite (a term passed over at ``x`` is then passed over at every
    node ``x`` leads to, or ``x`` is out of reach)."""
    m = first.shape[0] // 2
    best = 0.0
    for k in range(m):
        a = first[k] - table[x, k]
        if a > best and a < _INF:
            best = a
        b = table[x, m + k] - first[m + k]
        if b > best:
            if b < _INF:
                best = b
            elif first[m + k] < _INF:
                return _INF
    return best


@njit(cache=True)
def _dijkstra_start(n, destination, guided):
    """A reverse Dijkstra's arrays: distances, next segments, each node's place in the heap,
    each node's lower bound from the origin (NaN until read; zeros unguided), and the heap
    (keys, nodes, size, and the nodes reached and their count) holding the destination."""
    dist = np.full(n, _INF)
    nxt = np.full(n, -1, dtype=np.int64)
    pos = np.full(n, -1, dtype=np.int64)
    pot = np.full(n, np.nan) if guided else np.zeros(n)
    pot[destination] = 0.0  # popped first, at its distance
    hd = np.empty(n)
    hn = np.empty(n, dtype=np.int64)
    dist[destination] = 0.0
    seen = np.empty(n, dtype=np.int64)
    hd[0], hn[0], pos[destination], seen[0] = 0.0, destination, 0, destination
    return dist, nxt, pos, pot, (hd, hn, 1, seen, 1)


@njit(cache=True)
def _beyond_to_inf(dist, nxt, pos, pot, seen, n_seen, limit, slack):
    """Nodes not settled, or settled beyond ``limit`` (by an earlier ``run``), or (guided)
    whose key is beyond ``limit + slack``: inf, as scipy gives them (``seen``: the nodes
    reached, the others inf already)."""
    for k in range(n_seen):
        u = seen[k]
        if pos[u] != _SETTLED or dist[u] > limit or dist[u] + pot[u] > limit + slack:
            dist[u] = _INF
            nxt[u] = -1


@njit(cache=True)
def _dijkstra_run(rev_indptr, rev_tail, rev_seg, rev_weight, dist, nxt, pos, pot, table,
                  first, origin, heap, stop, limit):
    """``Bound.run`` on a four-ary heap (``heap``: keys, nodes, size, the nodes reached and
    their count; ``pos``: each node's place in it) of keys ``dist + pot``; ``origin >= 0``:
    guided, ``pot`` made where first read from the landmark ``table`` (``first``: the
    origin's row), and a settled node whose distance falls is put back. Returns the heap."""
    guided = origin >= 0
    hd, hn, size, seen, n_seen = heap
    while size > 0:
        if hd[0] > limit:
            break
        u = hn[0]
        du = dist[u]
        pos[u] = _SETTLED
        size -= 1
        if size > 0:
            # The last entry sifted down from the root.
            ld, ln = hd[size], hn[size]
            k = 0
            while True:
                c = 4 * k + 1
                if c >= size:
                    break
                best, bd = c, hd[c]
                end = c + 4 if c + 4 < size else size
                for i in range(c + 1, end):
                    if hd[i] < bd:
                        best, bd = i, hd[i]
                if bd < ld:
                    hd[k], hn[k] = bd, hn[best]
                    pos[hn[best]] = k
                    k = best
                else:
                    break
            hd[k], hn[k] = ld, ln
            pos[ln] = k
        for j in range(rev_indptr[u], rev_indptr[u + 1]):
            x = rev_tail[j]
            p = pos[x]
            if p == _SETTLED and not guided:
                continue
            dx = du + rev_weight[j]
            if dx < dist[x]:
                dist[x] = dx
                nxt[x] = rev_seg[j]
                if p < 0:  # not in the heap (never, or popped before): a new last entry
                    if p == -1:
                        seen[n_seen] = x
                        n_seen += 1
                    p = size
                    size += 1
                if guided and pot[x] != pot[x]:
                    pot[x] = _landmark_lower(table, first, x) * SHRINK
                key = dx + pot[x]
                while p > 0:  # sifted up
                    up = (p - 1) >> 2
                    if key < hd[up]:
                        hd[p], hn[p] = hd[up], hn[up]
                        pos[hn[p]] = p
                        p = up
                    else:
                        break
                hd[p], hn[p] = key, x
                pos[x] = p
        if u == stop:
            break
    return hd, hn, size, seen, n_seen


@njit(cache=True)
def follow(nxt, head, origin, destination):
    """The segments from ``origin`` along ``nxt`` (``reverse_dijkstra``'s) to ``destination``
    (empty when ``origin`` has none)."""
    count = 0
    u = origin
    while u != destination and nxt[u] >= 0 and count <= nxt.shape[0]:
        u = head[nxt[u]]
        count += 1
    out = np.empty(count, dtype=np.int64)
    u = origin
    for k in range(count):
        out[k] = nxt[u]
        u = head[nxt[u]]
    return out


# --- a plug-in hybrid's battery reach (``point``) ------------------------------------------------

@njit(cache=True)
def reach(indptr, head, weight, origin, target, limit, dist, pred, pos, touched, n_touched,
          hd, hn):
    """A forward Dijkstra from ``origin`` limited to ``limit`` (a node farther than that is
    never reached), stopped once ``target`` is settled, on workspace arrays kept from one call
    to the next, so that a call costs the nodes it reaches, not the network's size.

    ``dist`` (inf) and ``pred`` (-1) hold, per node, the distance and the segment that gives it,
    ``pos`` (-1) its place in the heap; ``touched[:n_touched]`` the nodes the previous call
    reached, whose ``dist`` and ``pred`` are reset first; ``hd``, ``hn`` the heap's distances
    and nodes, room for every node. The heap is 4-ary and indexed (a node's distance falls in
    place), which was measured 1.5x quicker than a binary heap with stale entries on Porto's
    battery reaches. Returns how many nodes this call reached (``touched[:returned]``, in the
    order reached): each within ``limit``, and all of them settled unless ``target`` stopped
    the search. The distances are scipy's to the bit (each the least over a node's segments of
    its tail's distance plus the weight, the same float additions in any settling order).
    """
    for i in range(n_touched):
        u = touched[i]
        dist[u] = _INF
        pred[u] = -1
    dist[origin] = 0.0
    touched[0] = origin
    n = 1
    hd[0], hn[0], pos[origin] = 0.0, origin, 0
    size = 1
    while size > 0:
        du, u = hd[0], hn[0]
        pos[u] = -1
        size -= 1
        if size > 0:
            ld, ln = hd[size], hn[size]
            k = 0
            while True:
                c = 4 * k + 1
                if c >= size:
                    break
                best, bd = c, hd[c]
                for j in range(c + 1, min(c + 4, size)):
                    if hd[j] < bd:
                        best, bd = j, hd[j]
                if bd < ld:
                    hd[k], hn[k] = bd, hn[best]
                    pos[hn[best]] = k
                    k = best
                else:
                    break
            hd[k], hn[k] = ld, ln
            pos[ln] = k
        if u == target:
            break
        for s in range(indptr[u], indptr[u + 1]):
            x = head[s]
            dx = du + weight[s]
            if dx <= limit and dx < dist[x]:
                if dist[x] == _INF:
                    touched[n] = x
                    n += 1
                    k = size
                    size += 1
                else:
                    k = pos[x]  # in the heap: a settled node's distance cannot fall
                dist[x] = dx
                pred[x] = s
                while k > 0:
                    up = (k - 1) >> 2
                    if dx < hd[up]:
                        hd[k], hn[k] = hd[up], hn[up]
                        pos[hn[up]] = k
                        k = up
                    else:
                        break
                hd[k], hn[k] = dx, x
                pos[x] = k
    for i in range(n):
        pos[touched[i]] = -1  # those left in the heap by a stop at ``target``
    return n


@njit(cache=True)
def reach_crossing(indptr, head, dist, touched, n, limit, out):
    """The segments leaving the nodes ``touched[:n]`` (``reach``'s, all settled) for nodes
    beyond ``limit``, ascending; ``out`` has room for them (one per segment)."""
    count = 0
    for i in range(n):
        u = touched[i]
        for s in range(indptr[u], indptr[u + 1]):
            if dist[head[s]] > limit:
                out[count] = s
                count += 1
    return np.sort(out[:count])


@njit(cache=True)
def reach_path(pred, tail, origin, node):
    """The segments from ``origin`` to ``node`` along ``reach``'s ``pred``."""
    count = 0
    u = node
    while u != origin:
        u = tail[pred[u]]
        count += 1
    out = np.empty(count, dtype=np.int64)
    u = node
    for k in range(count - 1, -1, -1):
        out[k] = pred[u]
        u = tail[pred[u]]
    return out


# --- the label searches -------------------------------------------------------------------------

@njit(cache=True, inline="always")
def _settle3(kept, nxt, first, n_kept, u, x0, x1, x2):
    """Add (``x0``, ``x1``, ``x2``) to the list of node ``u`` (``first[u]``: its latest entry
    in ``kept``, each linked to the one before by ``nxt``); the arrays (grown where full) and
    the new count."""
    if n_kept == kept.shape[0]:
        kept = _grow_f(kept, 2 * n_kept)
        nxt = _grow_i(nxt, 2 * n_kept)
    kept[n_kept, 0], kept[n_kept, 1], kept[n_kept, 2] = x0, x1, x2
    nxt[n_kept] = first[u]
    first[u] = n_kept
    return kept, nxt, n_kept + 1


@njit(cache=True, inline="always")
def _covered(first, nxt, kept, u, c, t, k):
    """Whether a label (money ``c``, time ``t``, kWh ``k``) at ``u`` is no better in any of
    the three than one settled there (``first[u]``: its list in ``kept``, linked by ``nxt``)."""
    j = first[u]
    while j >= 0:
        if kept[j, 0] <= c and kept[j, 1] <= t and kept[j, 2] <= k:
            return True
        j = nxt[j]
    return False


@njit(cache=True)
def fixed_search(indptr, head, time, money, kwh, hc, ht, hk, o, d, budget, c_f, t_f,
                 time_limit, first_only, cap, three, price):
    """Bi-objective A* over (money, time) for a vehicle of one cost per segment
    (``pareto._fixed_search`` states the rules); ``kwh``/``hk`` are read only when ``budget``
    is finite. With ``three`` (a battery electric vehicle where tolls cost something) the labels
    settled at a node are kept as (money, time, kWh), and a label is dropped at a node only
    when one of them is no worse in all three; a label with so much charge left that every
    continuation cheaper than the fastest route (``c_f``) is within it is kept with a kWh of
    -inf (``price``: the electricity's $/kWh, which bounds a continuation's kWh by its money).

    Returns
    -------
    par, seg : int64 arrays
        Each label's parent label and segment (label 0: the origin's, -1 and -1).
    points : float64 array (k, 2), labs : int64 array (k,)
        The destination labels settled, as (money, time) and label, in the order found.
    truncated : bool
    settled : int
    """
    n = indptr.shape[0] - 1
    energy = budget < _INF
    tmin = np.full(n, _INF)
    count = np.zeros(n, dtype=np.int64)
    # The labels settled at each node as (money, time, kWh), linked lists (``three`` only).
    first = np.full(n if three else 0, -1, dtype=np.int64)
    kept = np.empty((1024 if three else 0, 3))
    nxt = np.empty(kept.shape[0], dtype=np.int64)
    n_kept = 0
    store, pts, labs = _labels_from(o, hc[o], ht[o])  # floats: fc, ft, gc, gt, gk
    labels, size, found, settled, truncated, tmin_d = 1, 1, 0, 0, False, _INF
    while size > 0:
        lab, size, fc, ft, gc, gt, gk, u = _next_label(store, size)
        if fc >= c_f:
            break  # every label left is beaten by the fastest route (its time bound >= t_f)
        if ft >= tmin_d:
            continue
        if three:
            # ``tmin[u]`` is the least time settled at ``u``: a label faster is not covered.
            if gt >= tmin[u] and _covered(first, nxt, kept, u, gc, gt, gk):
                continue
        elif gt >= tmin[u]:
            continue
        if count[u] >= cap:
            truncated = True
            continue
        count[u] += 1
        if three:
            ek = gk
            if price > 0.0 and gk + (c_f - gc) * (1.0 + 1e-8) / price < budget * (1.0 - 1e-12):
                ek = -_INF  # the charge cannot bind on any continuation that counts
            kept, nxt, n_kept = _settle3(kept, nxt, first, n_kept, u, gc, gt, ek)
            if gt < tmin[u]:
                tmin[u] = gt
        else:
            tmin[u] = gt
        settled += 1
        if u == d:
            if energy and gk > budget:
                continue
            pts, labs, found = _add_point(pts, labs, found, gc, gt, lab)
            tmin_d = gt
            if first_only:
                break
            continue
        for s in range(indptr[u], indptr[u + 1]):
            v = head[s]
            gt2 = gt + time[s]
            if gt2 >= tmin[v] and not three:
                continue
            ft2 = gt2 + ht[v]
            if ft2 >= tmin_d or ft2 > time_limit:
                continue
            gc2 = gc + money[s]
            fc2 = gc2 + hc[v]
            if fc2 >= c_f and ft2 >= t_f:
                continue
            gk2 = 0.0
            if energy:
                gk2 = gk + kwh[s]
                if gk2 + hk[v] > budget:
                    continue
            if three and gt2 >= tmin[v] and _covered(first, nxt, kept, v, gc2, gt2, gk2):
                continue
            store, size = _add_label(store, labels, size, fc2, ft2, gc2, gt2, gk2, v, lab, s)
            labels += 1
    return _answer(store, labels, pts, labs, found, truncated, settled)


@njit(cache=True)
def split_money(length_mi, mi_per_kwh, mi_per_gal, energy_left, p_e, p_g):
    """A plug-in hybrid's money (before tolls) on a segment entered with ``0 < energy_left <
    e`` kWh: ``costs.split_segment``'s rule on one segment, priced as ``pricing.price_routes``
    prices it (``p_e`` $/kWh, ``p_g`` $/gal)."""
    gas_miles = length_mi - mi_per_kwh * energy_left
    gal = (gas_miles if gas_miles > 0.0 else 0.0) / mi_per_gal
    return p_e * energy_left + p_g * gal


@njit(cache=True)
def plug_in_search(indptr, head, time, electric, gas, need, length, mu_cd, mu_cs, toll,
                   p_e, p_g, s_up, s_down, usable, h_charged, h_depleted, ht, o, d, pareto,
                   vt, c_f, t_f, time_limit, first_only, cap, marks, shrink, tree):
    """Labels (money, time, energy left) of a plug-in hybrid under model.md's dominance rule
    (``pareto._plug_in_search`` states the rules); returns as ``fixed_search``.

    With ``marks`` (``_landmark_fill``'s six tables; empty ones else) the bounds
    ``h_charged``, ``h_depleted`` are given as NaN and made where the search first reads them,
    by ``_landmark_fill``'s rule (with ``vt`` and ``shrink``); with ``tree``
    (``hierarchy_bounds``'s, empty arrays else) likewise, by ``_hierarchy_fill``'s rule.
    """
    n = indptr.shape[0] - 1
    exact = tree[0].shape[0] > 0
    lazy = marks[0].shape[0] > 0
    # The labels settled at each node, as linked lists: with charge left (key, time, kWh left)
    # and without (key, time).
    ch_first = np.full(n, -1, dtype=np.int64)
    dp_first = np.full(n, -1, dtype=np.int64)
    t_charged = np.full(n, _INF)
    t_depleted = np.full(n, _INF)
    count = np.zeros(n, dtype=np.int64)
    kept = 1024
    ch = np.empty((kept, 3))
    ch_next = np.empty(kept, dtype=np.int64)
    dp = np.empty((kept, 2))
    dp_next = np.empty(kept, dtype=np.int64)
    n_ch = 0
    n_dp = 0
    if exact:
        _hierarchy_fill(tree, h_charged, h_depleted, o, shrink)
    elif lazy:
        _landmark_fill(marks, h_charged, h_depleted, o, d, vt, shrink)
    h0a = h_charged[o]
    h0b = h_depleted[o] - s_down * usable
    # Floats: fk, ft, gc, gt, used; Python's max keeps its first on a tie.
    store, pts, labs = _labels_from(o, h0a if h0a >= h0b else h0b, ht[o])
    labels, size, found, settled, truncated, tmin_d = 1, 1, 0, 0, False, _INF
    while size > 0:
        lab, size, fk, ft, gc, gt, used, u = _next_label(store, size)
        if fk >= c_f:
            break  # beaten by the fastest route
        if pareto and ft >= tmin_d:
            continue
        left = usable - used
        key = gc + vt * gt
        beaten = False
        if left > 0.0:
            if ch_first[u] >= 0 and (not pareto or gt >= t_charged[u]):
                j = ch_first[u]
                while j >= 0:
                    k1, t1, e1 = ch[j, 0], ch[j, 1], ch[j, 2]
                    if (not pareto or t1 <= gt) and k1 + (
                            s_up * (e1 - left) if e1 > left else s_down * (left - e1)) <= key:
                        beaten = True
                        break
                    j = ch_next[j]
            if not beaten and dp_first[u] >= 0 and (not pareto or gt >= t_depleted[u]):
                j = dp_first[u]
                while j >= 0:
                    if (not pareto or dp[j, 1] <= gt) and dp[j, 0] + s_down * left <= key:
                        beaten = True
                        break
                    j = dp_next[j]
        else:
            left = 0.0
            if dp_first[u] >= 0 and (not pareto or gt >= t_depleted[u]):
                beaten = True
            elif ch_first[u] >= 0 and (not pareto or gt >= t_charged[u]):
                j = ch_first[u]
                while j >= 0:
                    if (not pareto or ch[j, 1] <= gt) and ch[j, 0] + s_up * ch[j, 2] <= key:
                        beaten = True
                        break
                    j = ch_next[j]
        if beaten:
            continue
        if count[u] >= cap:
            truncated = True
            continue
        count[u] += 1
        settled += 1
        if left > 0.0:
            ch, ch_next, n_ch = _settle3(ch, ch_next, ch_first, n_ch, u, key, gt, left)
            if gt < t_charged[u]:
                t_charged[u] = gt
        else:
            if n_dp == dp.shape[0]:
                dp = _grow_f(dp, 2 * n_dp)
                dp_next = _grow_i(dp_next, 2 * n_dp)
            dp[n_dp, 0], dp[n_dp, 1] = key, gt
            dp_next[n_dp] = dp_first[u]
            dp_first[u] = n_dp
            n_dp += 1
            if gt < t_depleted[u]:
                t_depleted[u] = gt
        if u == d:
            pts, labs, found = _add_point(pts, labs, found, gc, gt, lab)
            tmin_d = gt
            if first_only:
                break
            continue
        for s in range(indptr[u], indptr[u + 1]):
            nd = need[s]
            if left >= nd:
                m = electric[s]
            elif left <= 0.0:
                m = gas[s]
            else:
                m = split_money(length[s], mu_cd[s], mu_cs[s], left, p_e, p_g) + toll[s]
            v = head[s]
            gt2 = gt + time[s]
            ft2 = gt2 + ht[v]
            if pareto and (ft2 >= tmin_d or ft2 > time_limit):
                continue
            used2 = used + nd
            gc2 = gc + m
            left2 = usable - used2
            if exact:
                _hierarchy_fill(tree, h_charged, h_depleted, v, shrink)
            elif lazy:
                _landmark_fill(marks, h_charged, h_depleted, v, d, vt, shrink)
            if left2 > 0.0:
                h = h_depleted[v] - s_down * left2
                fk2 = gc2 + vt * gt2 + (h if h > h_charged[v] else h_charged[v])
            else:
                if dp_first[v] >= 0 and (not pareto or gt2 >= t_depleted[v]):
                    continue  # an earlier label without charge has a lower key
                fk2 = gc2 + vt * gt2 + h_depleted[v]
            if fk2 >= c_f and (not pareto or ft2 >= t_f):
                continue
            store, size = _add_label(store, labels, size, fk2, ft2, gc2, gt2, used2, v, lab, s)
            labels += 1
    return _answer(store, labels, pts, labs, found, truncated, settled)


@njit(cache=True)
def label_path(par, seg, label):
    """The segments of a label search's ``label``, from the origin (``par``, ``seg``: each
    label's parent label and segment; label 0 is the origin's)."""
    count = 0
    k = label
    while k > 0:
        count += 1
        k = par[k]
    out = np.empty(count, dtype=np.int64)
    k = label
    for i in range(count - 1, -1, -1):
        out[i] = seg[k]
        k = par[k]
    return out


@njit(cache=True, inline="always")
def _landmark_bound(to, frm, u, d):
    """The landmarks' lower bound on a metric from ``u`` to ``d`` (``to[k]``: every node's
    distance to landmark ``k``, ``frm[k]``: from it): by the triangle inequality each of
    ``to[k, u] - to[k, d]`` and ``frm[k, d] - frm[k, u]`` is at most the distance; terms that
    are not finite are passed over."""
    best = 0.0
    for k in range(to.shape[0]):
        x = to[k, u] - to[k, d]
        if x > best and x < _INF:
            best = x
        y = frm[k, d] - frm[k, u]
        if y > best and y < _INF:
            best = y
    return best


@njit(cache=True, inline="always")
def _landmark_fill(marks, a, b, u, destination, scale, shrink):
    """``u``'s lower bounds to ``destination`` on the metrics ``ma + scale * t`` and ``mb +
    scale * t`` into ``a[u]``, ``b[u]`` where not made yet (NaN): each the sum of the
    landmarks' bounds on its two parts (``_landmark_bound``; ``marks``: to and from the
    landmarks on ``t``, ``ma`` and ``mb``), times ``shrink`` (just under 1, so that rounding
    cannot make them exceed a route's weight). Each is consistent, as the landmarks' bound on
    one metric is."""
    if a[u] == a[u]:
        return
    to_t, from_t, to_a, from_a, to_b, from_b = marks
    ht = scale * _landmark_bound(to_t, from_t, u, destination)
    a[u] = (_landmark_bound(to_a, from_a, u, destination) + ht) * shrink
    b[u] = (_landmark_bound(to_b, from_b, u, destination) + ht) * shrink


# --- exact bounds on a contraction hierarchy ---------------------------------------------------

@njit(cache=True)
def hierarchy_bounds(first, head, parent, rank, up_a, down_a, up_b, down_b, destination):
    """What ``_hierarchy_fill`` reads to give every node's least weight to ``destination`` on
    two metrics customized on one hierarchy (``cch``: ``first``, ``head``, ``parent`` in rank
    space, ``rank`` each node's; ``up_*``, ``down_*`` each metric's arc weights): per metric
    its distances down the hierarchy to the destination (``_down_to``), its memo of distances
    (NaN until made, by rank), and one stack for both.

    Returns
    -------
    tuple
        ``(first, head, parent, rank, up_a, below_a, memo_a, up_b, below_b, memo_b, stack)``.
    """
    n = first.shape[0] - 1
    t = rank[destination]
    return (first, head, parent, rank, up_a, _down_to(first, head, parent, down_a, t),
            np.full(n, np.nan), up_b, _down_to(first, head, parent, down_b, t),
            np.full(n, np.nan), np.empty(n, dtype=np.int64))


@njit(cache=True)
def _down_to(first, head, parent, down, t):
    """Each rank's least weight to rank ``t`` by arcs driven down the hierarchy (``down[a]``:
    from ``head[a]`` to the arc's lower node), inf but on ``t``'s ancestors in the
    elimination tree: the backward half of a point query (``cch_kernels.query``), unpruned.
    Every upper neighbour of a node is its ancestor, so going up the tree from ``t`` relaxes
    each ancestor's arcs after the ancestor's own distance is final."""
    below = np.full(first.shape[0] - 1, _INF)
    below[t] = 0.0
    x = t
    while x >= 0:
        bx = below[x]
        if bx < _INF:
            for a in range(first[x], first[x + 1]):
                y = head[a]
                c = bx + down[a]
                if c < below[y]:
                    below[y] = c
        x = parent[x]
    return below


@njit(cache=True, inline="always")
def _hierarchy_fill(tree, a, b, u, shrink):
    """Node ``u``'s least weight to the destination on ``tree``'s two metrics
    (``hierarchy_bounds``) into ``a[u]``, ``b[u]`` where not made yet (NaN), times ``shrink``
    (so that rounding cannot make them exceed a route's weight as a search sums it).

    In rank space, a node's least weight is the least of ``below`` (a path driven down the
    hierarchy only) and, over its arcs up, the arc's weight plus its upper node's: a path of
    the hierarchy goes up, then down, and gives every shortest distance. A node's upper
    neighbours are its ancestors in the elimination tree, so the ancestors of ``u``'s rank not
    yet made (a node made has its ancestors made) are made first, from the highest down, both
    metrics at once (each memo is made at the same nodes)."""
    if a[u] == a[u]:
        return
    first, head, parent, rank, up_a, below_a, memo_a, up_b, below_b, memo_b, stack = tree
    x = rank[u]
    k = 0
    y = x
    while y >= 0 and memo_a[y] != memo_a[y]:
        stack[k] = y
        k += 1
        y = parent[y]
    for i in range(k - 1, -1, -1):
        y = stack[i]
        best_a, best_b = below_a[y], below_b[y]
        for j in range(first[y], first[y + 1]):
            z = head[j]
            c = up_a[j] + memo_a[z]
            if c < best_a:
                best_a = c
            c = up_b[j] + memo_b[z]
            if c < best_b:
                best_b = c
        memo_a[y], memo_b[y] = best_a, best_b
    a[u] = memo_a[x] * shrink
    b[u] = memo_b[x] * shrink
