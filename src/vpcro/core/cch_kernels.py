"""Compiled loops of the contraction hierarchy (``cch``): the contraction of a node order into
its chordal graph, the customization of a metric in double precision, and the point query on
the elimination tree with the unpacking of its shortcuts.

Everything is in rank space (node ``x`` is the ``x``-th contracted). The hierarchy's arcs join
each node to its upper neighbours, ``head[first[x]:first[x + 1]]``, in ascending order; the
lowest of them is the node's parent in the elimination tree. An arc ``a`` from ``x`` up to
``y`` has two weights, ``up[a]`` (driving from ``x`` to ``y``) and ``down[a]`` (from ``y`` to
``x``), and for each the node a shortcut passes through, or the lightest segment it is (the
first of equal ones), as ``-2 - segment`` (``-1``: none).

They are numba's ``@njit`` functions, compiled on first use and cached on disk
(``cache=True``); ``nogil``, so that a service's threads query at once.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_INF = np.inf


@njit(cache=True, nogil=True)
def contract(n, low, high):
    """The chordal graph of the edges ``low[i] < high[i]`` (ranks) eliminated in rank order:
    ``(first, head)``, each node's upper neighbours sorted. Eliminating ``x`` joins its upper
    neighbours into a clique; the lowest of them, its parent, takes the others as its own."""
    order = np.argsort(low * n + high)
    # The input's upper neighbours, sorted and without repeats.
    count = np.zeros(n + 1, dtype=np.int64)
    last_lo, last_hi = -1, -1
    keep = np.zeros(len(order), dtype=np.bool_)
    for k in range(len(order)):
        i = order[k]
        if low[i] != last_lo or high[i] != last_hi:
            keep[k] = True
            count[low[i] + 1] += 1
            last_lo, last_hi = low[i], high[i]
    start = np.cumsum(count)
    pending = []  # the neighbours each node has received from its children, as arrays
    for x in range(n):
        pending.append(np.empty(0, dtype=np.int32))
    base = np.empty(start[n], dtype=np.int32)
    j = 0
    for k in range(len(order)):
        if keep[k]:
            base[j] = high[order[k]]
            j += 1
    first = np.zeros(n + 1, dtype=np.int64)
    head = np.empty(max(2 * start[n], 16), dtype=np.int32)
    size = 0
    for x in range(n):
        own = base[start[x]:start[x + 1]]
        got = pending[x]
        merged = _merge(own, got)
        pending[x] = np.empty(0, dtype=np.int32)  # freed
        if size + len(merged) > len(head):
            grown = np.empty(2 * (size + len(merged)), dtype=np.int32)
            grown[:size] = head[:size]
            head = grown
        head[size:size + len(merged)] = merged
        size += len(merged)
        first[x + 1] = size
        if len(merged) > 1:
            p = merged[0]
            pending[p] = _merge(pending[p], merged[1:])
    return first, head[:size].copy()


@njit(cache=True, nogil=True, inline="always")
def _merge(a, b):
    """The sorted union of two sorted arrays without repeats."""
    if len(b) == 0:
        return a
    if len(a) == 0:
        return b.copy()
    out = np.empty(len(a) + len(b), dtype=np.int32)
    i = j = k = 0
    while i < len(a) and j < len(b):
        if a[i] < b[j]:
            out[k] = a[i]
            i += 1
        elif b[j] < a[i]:
            out[k] = b[j]
            j += 1
        else:
            out[k] = a[i]
            i += 1
            j += 1
        k += 1
    while i < len(a):
        out[k] = a[i]
        i += 1
        k += 1
    while j < len(b):
        out[k] = b[j]
        j += 1
        k += 1
    return out[:k].copy()


@njit(cache=True, nogil=True, inline="always")
def find(first, head, x, y):
    """The arc from ``x`` up to ``y`` (binary search among ``x``'s upper neighbours)."""
    lo, hi = first[x], first[x + 1]
    while lo < hi:
        mid = (lo + hi) >> 1
        if head[mid] < y:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True, nogil=True)
def arcs_of_segments(first, head, rank_tail, rank_head):
    """Each segment's arc (``-1`` for a loop) and whether it drives up the arc."""
    m = len(rank_tail)
    arc = np.empty(m, dtype=np.int64)
    upward = np.empty(m, dtype=np.bool_)
    for i in range(m):
        a, b = rank_tail[i], rank_head[i]
        if a == b:
            arc[i] = -1
            upward[i] = False
        elif a < b:
            arc[i] = find(first, head, a, b)
            upward[i] = True
        else:
            arc[i] = find(first, head, b, a)
            upward[i] = False
    return arc, upward


@njit(cache=True, nogil=True)
def customize(first, head, seg_arc, seg_up, weights):
    """The metric of one weight per segment: each arc's two weights and the nodes their
    shortcuts pass through (or their segments), by the lower triangles of each arc (nodes in
    rank order, so a triangle's two lower arcs are final when it is read). Of equal weights the
    first found stays."""
    m = len(head)
    up = np.empty(m)
    down = np.empty(m)
    up_via = np.empty(m, dtype=np.int32)
    down_via = np.empty(m, dtype=np.int32)
    customize_into(first, head, seg_arc, seg_up, weights, up, down, up_via, down_via)
    return up, down, up_via, down_via


@njit(cache=True, nogil=True)
def customize_into(first, head, seg_arc, seg_up, weights, up, down, up_via, down_via):
    """``customize`` into arrays given (one per arc each, their contents overwritten): a
    file's mapped pages, so that a metric is written where every process reads it, with no
    copy in memory first."""
    up[:] = _INF
    down[:] = _INF
    up_via[:] = -1
    down_via[:] = -1
    for i in range(len(seg_arc)):
        a = seg_arc[i]
        if a < 0:
            continue
        w = weights[i]
        if seg_up[i]:
            if w < up[a]:
                up[a] = w
                up_via[a] = -2 - i
        elif w < down[a]:
            down[a] = w
            down_via[a] = -2 - i
    n = len(first) - 1
    for x in range(n):
        end = first[x + 1]
        for i in range(first[x], end):
            u = head[i]
            # x's upper neighbours above u are u's upper neighbours: walk both lists together.
            k = first[u]
            for j in range(i + 1, end):
                w = head[j]
                while head[k] < w:
                    k += 1
                via_up = down[i] + up[j]  # u -> x -> w
                if via_up < up[k]:
                    up[k] = via_up
                    up_via[k] = x
                via_down = down[j] + up[i]  # w -> x -> u
                if via_down < down[k]:
                    down[k] = via_down
                    down_via[k] = x


@njit(cache=True, nogil=True)
def _ancestors(parent, seeds, mark, visited, offset):
    """The ancestors of ``seeds`` (themselves included) in rank order, gathered into
    ``visited[offset:]`` (``mark`` left as it was)."""
    count = offset
    for s in range(len(seeds)):
        x = seeds[s]
        while x >= 0 and not mark[x]:
            mark[x] = True
            visited[count] = x
            count += 1
            x = parent[x]
    nodes = visited[offset:count]
    for x in nodes:
        mark[x] = False
    if len(seeds) > 1:
        nodes.sort()
    return nodes


@njit(cache=True, nogil=True)
def query(first, head, tail, parent, up, down, up_via, down_via, sources, init, targets,
          target_init, state_f, pred_f, state_b, pred_b, mark, visited):
    """The lightest path from any of ``sources`` (each with its ``init`` distance) to any of
    ``targets``: its distance (``inf`` for none), its segments in driving order and the rank it
    starts from. The state arrays are read and written on the ancestors of ``sources`` and
    ``targets`` alone (``mark``: all ``False``, and left so).

    Both searches go up the elimination tree together, in rank order: a node's distance either
    way is final when it is reached (every lower node on the way relaxed), so the best meeting
    so far is known, and a node no nearer than it relaxes nothing (at the tree's top, where the
    separators' nodes have the most arcs)."""
    fwd = _ancestors(parent, sources, mark, visited, 0)
    bwd = _ancestors(parent, targets, mark, visited, len(fwd))
    for nodes in (fwd, bwd):
        for x in nodes:
            state_f[x] = _INF
            pred_f[x] = -1
            state_b[x] = _INF
            pred_b[x] = -1
    for s in range(len(sources)):
        if init[s] < state_f[sources[s]]:
            state_f[sources[s]] = init[s]
    for s in range(len(targets)):
        if target_init[s] < state_b[targets[s]]:
            state_b[targets[s]] = target_init[s]
    best, meet = _INF, -1
    i = j = 0
    while i < len(fwd) or j < len(bwd):
        if j == len(bwd) or i < len(fwd) and fwd[i] <= bwd[j]:
            x = fwd[i]
            i += 1
            if j < len(bwd) and bwd[j] == x:
                j += 1
        else:
            x = bwd[j]
            j += 1
        df, db = state_f[x], state_b[x]
        if df + db < best:
            best, meet = df + db, x
        if df < best:
            for a in range(first[x], first[x + 1]):
                y = head[a]
                nd = df + up[a]
                if nd < state_f[y]:
                    state_f[y] = nd
                    pred_f[y] = a
        if db < best:
            for a in range(first[x], first[x + 1]):
                y = head[a]
                nd = db + down[a]
                if nd < state_b[y]:
                    state_b[y] = nd
                    pred_b[y] = a
    segs = np.empty(0, dtype=np.int64)
    start = meet
    if meet >= 0:
        # The arcs up from a source to the meeting node (pushed last first, so that they pop
        # in driving order), then down from it to a target.
        stack = np.empty(16 + len(fwd) + len(bwd), dtype=np.int64)  # arc * 2 + driving up
        size = 0
        y = np.int64(meet)
        while pred_b[y] >= 0:
            y = np.int64(tail[pred_b[y]])
            size += 1
        k = size
        y = np.int64(meet)
        while pred_b[y] >= 0:
            a = pred_b[y]
            k -= 1
            stack[k] = 2 * a
            y = np.int64(tail[a])
        y = np.int64(meet)
        while pred_f[y] >= 0:
            a = pred_f[y]
            stack[size] = 2 * a + 1
            size += 1
            y = np.int64(tail[a])
        start = y
        segs = _unpack(first, head, tail, up_via, down_via, stack, size)
    return best, segs, start


@njit(cache=True, nogil=True)
def _unpack(first, head, tail, up_via, down_via, stack, size):
    """The segments of a stack of arcs (``arc * 2 + 1`` driven up, ``arc * 2`` down; the top
    driven first), each shortcut replaced by the two arcs it passes through, recursively."""
    out = np.empty(max(2 * size, 16), dtype=np.int64)
    count = 0
    while size:
        size -= 1
        a, driving_up = stack[size] >> 1, stack[size] & 1
        z = up_via[a] if driving_up else down_via[a]
        if z < 0:  # a segment: -2 - its index
            if count == len(out):
                grown = np.empty(2 * count, dtype=np.int64)
                grown[:count] = out
                out = grown
            out[count] = -2 - np.int64(z)
            count += 1
            continue
        if size + 2 > len(stack):
            grown = np.empty(2 * len(stack) + 2, dtype=np.int64)
            grown[:size] = stack[:size]
            stack = grown
        # Up: x -> z (down z's arc to x), z -> y (up z's arc to y); down: y -> z, z -> x.
        zx = find(first, head, z, tail[a])
        zy = find(first, head, z, head[a])
        if driving_up:
            stack[size] = 2 * zy + 1
            stack[size + 1] = 2 * zx
        else:
            stack[size] = 2 * zx + 1
            stack[size + 1] = 2 * zy
        size += 2
    return out[:count].copy()
