"""Sums along every path of one-to-all trees, one breadth-first level at a time.

``Trees`` hold ``k`` trees over ``n`` nodes as predecessor segments. ``Levels`` puts their
reached nodes, origins aside, in breadth-first order: the origins' children first, then theirs,
and so on, so that every node comes after its parent. A sum along every path (miles, hours,
kWh, ... from the origin to each node) is then one vectorised step per level: a level's sums
are its parents' sums plus its own segments' values. That is O(nodes x values) work in compiled
numpy code with one Python step per level (the trees' depth: a few hundred on a metropolitan
network), where pointer jumping did O(nodes x values x log depth) work.

Values are position-major, ``(positions, layers)`` in C order, so that each step gathers whole
rows of parent sums; ``to_grid`` puts them back on the ``(origins, nodes)`` grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Up to this many layers are summed column by column (measured: 2 layers took 4x one).
_NARROW = 3


@dataclass(frozen=True, eq=False)
class Levels:
    """The reached non-origin nodes of some trees, in breadth-first order.

    Attributes
    ----------
    flat : numpy.ndarray
        ``row * n + node`` of each one, by position (level by level).
    seg : numpy.ndarray
        The segment by which each is reached.
    parent : numpy.ndarray
        The position of each one's parent, or ``len(flat)`` where the parent is the origin.
    bounds : numpy.ndarray
        Level ``i`` (depth ``i + 1``) is positions ``bounds[i]:bounds[i + 1]``.
    shape : tuple of int
        ``(k, n)``: the trees' grid.
    origins : numpy.ndarray
        Each row's origin node.
    shown : numpy.ndarray or None
        Where a node is reached by several positions (``of_labels``: a route that is no
        node's least-cost route passes it), which position is the node's own route; None when
        each node has one position.
    """

    flat: np.ndarray
    seg: np.ndarray
    parent: np.ndarray
    bounds: np.ndarray
    shape: tuple[int, int]
    origins: np.ndarray
    shown: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.flat)

    @property
    def depth(self) -> int:
        """The number of levels: the most segments on any path."""
        return len(self.bounds) - 1

    def sums(self, values: np.ndarray) -> np.ndarray:
        """Sums along every path.

        Parameters
        ----------
        values : numpy.ndarray
            ``(positions,)`` or ``(positions, layers)``: the value of the segment by which each
            node is reached (its own, not the path's).

        Returns
        -------
        numpy.ndarray
            Shaped as ``values`` (float): each layer's sum over the path from the origin to
            each node.
        """
        values = np.asarray(values, dtype=float)
        if values.ndim == 2 and values.shape[1] <= _NARROW:
            # numpy gathers a few 8-byte values faster one column at a time than as rows.
            return np.column_stack([self.sums(values[:, j]) for j in range(values.shape[1])]
                                   ).reshape(values.shape)
        flat_input = values.ndim == 1
        p = len(self.flat)
        out = np.empty((p + 1,) if flat_input else (p + 1, values.shape[1]))
        out[:p] = values
        return self._accumulate(out)

    def _accumulate(self, out: np.ndarray) -> np.ndarray:
        """Sum ``out``'s rows (one per position, then a spare row) along the paths, in place;
        returns the positions' rows."""
        p = len(self.flat)
        out[p] = 0.0  # the origin's row: what its children add to
        parent = self.parent
        bounds = self.bounds.tolist()
        for a, b in zip(bounds[:-1], bounds[1:]):
            # Parents sit on earlier levels, whose sums are final.
            out[a:b] += out[parent[a:b]]
        return out[:p]

    def segment_sums(self, per_segment: np.ndarray) -> np.ndarray:
        """Sums along every path of values given per segment of the network.

        Parameters
        ----------
        per_segment : numpy.ndarray
            ``(segments,)`` or ``(segments, layers)``.

        Returns
        -------
        numpy.ndarray
            ``(positions,)`` or ``(positions, layers)``, as ``sums``.
        """
        per_segment = np.asarray(per_segment, dtype=float)
        if per_segment.ndim == 2 and per_segment.shape[1] <= _NARROW:
            return self.sums(np.take(per_segment, self.seg, axis=0))
        p = len(self.flat)
        out = np.empty((p + 1, *per_segment.shape[1:]))
        np.take(per_segment, self.seg, axis=0, out=out[:p])  # gathered where it is summed
        return self._accumulate(out)

    def to_grid(self, values: np.ndarray, *, origin: float = 0.0,
                unreached: float = np.nan) -> np.ndarray:
        """Values by position put on the trees' ``(k, n)`` grid.

        Parameters
        ----------
        values : numpy.ndarray
            ``(positions,)`` or ``(positions, layers)``.
        origin, unreached : float
            What the origins' and the unreached nodes' cells hold.

        Returns
        -------
        numpy.ndarray
            ``(k, n)``, or ``(layers, k, n)`` for layered values.
        """
        k, n = self.shape
        values = np.asarray(values)
        layered = values.ndim == 2
        grid = np.full((k * n, values.shape[1]) if layered else k * n, unreached,
                       dtype=np.result_type(values.dtype, type(unreached)))
        roots = np.arange(k) * n + self.origins
        grid[roots] = origin
        if self.shown is None:
            grid[self.flat] = values
        else:
            grid[self.flat[self.shown]] = values[self.shown]
        if layered:
            return np.ascontiguousarray(grid.T).reshape(values.shape[1], k, n)
        return grid.reshape(k, n)

    @classmethod
    def of(cls, pred: np.ndarray, tail: np.ndarray, origins: np.ndarray) -> Levels:
        """The levels of trees given by their predecessor segments.

        Parameters
        ----------
        pred : numpy.ndarray
            ``(k, n)``: the segment reaching each node (negative at the origin and where
            unreached).
        tail : numpy.ndarray
            Each segment's tail node.
        origins : numpy.ndarray
            Each row's origin node.

        Returns
        -------
        Levels
        """
        k, n = pred.shape
        flat_pred = pred.reshape(-1)
        has = flat_pred >= 0
        child = np.flatnonzero(has)
        parent_flat = (child // n) * n + tail[flat_pred[child]]
        roots = np.arange(k, dtype=np.int64) * n + np.asarray(origins, dtype=np.int64)
        # Each node's depth by pointer jumping on one small integer array (O(log depth)
        # steps); the sums, on many float layers, then take one step per level.
        up = np.arange(k * n, dtype=np.int64)
        up[child] = parent_flat
        depth = has.astype(np.int32)
        while True:
            above = up[up]
            if np.array_equal(above, up):
                break
            depth += depth[up]
            up = above
        # Once every pointer is at a root, each depth counts the segments to that root.
        d = depth[child]
        small = np.int16 if d.size == 0 or int(d.max()) < 2 ** 15 else np.int64
        order = np.argsort(d.astype(small), kind="stable")  # a radix sort for 16 bits
        flat = child[order]
        p = len(flat)
        position = np.full(k * n, p, dtype=np.int64)  # the origins (and unreached): row p
        position[flat] = np.arange(p)
        parent = position[parent_flat[order]]
        bounds = np.concatenate(([0], np.cumsum(np.bincount(d, minlength=1)[1:])))
        return cls(flat, flat_pred[flat], parent, np.asarray(bounds, dtype=np.int64), (k, n),
                   roots - np.arange(k, dtype=np.int64) * n)

    @classmethod
    def of_labels(cls, labels: tuple, head: np.ndarray, origins: np.ndarray, n: int) -> Levels:
        """The levels of routes given by labels (``search.Tree.labels``, one per row): every
        label on a node's route is a position, in breadth-first order, and ``shown`` marks
        each node's own.

        Parameters
        ----------
        labels : tuple
            Per row, ``(segment, parent, best)`` arrays: each label's segment (-1 at the origin)
            and parent label, and each node's label (-1 where unreached).
        head : numpy.ndarray
            Each segment's head node.
        origins : numpy.ndarray
            Each row's origin node.
        n : int
            The number of nodes.

        Returns
        -------
        Levels
        """
        k = len(labels)
        flats, segs, depths, shown, keys, parent_keys = [], [], [], [], [], []
        offset = 0
        for r, (seg, parent, best) in enumerate(labels):
            used = np.zeros(len(seg), dtype=bool)
            front = best[best >= 0]
            while len(front):  # every label on a node's route, back to the origin's
                used[front] = True
                front = parent[front]
                front = front[front >= 0]
                front = front[~used[front]]
            used[seg < 0] = False  # the origin's label is no position
            lab = np.flatnonzero(used)
            depth = np.zeros(len(seg), dtype=np.int64)
            for label, up in zip(lab.tolist(), parent[lab].tolist()):
                depth[label] = depth[up] + 1  # a parent label is made before its children
            node = head[seg[lab]]
            flats.append(r * n + node)
            segs.append(seg[lab])
            depths.append(depth[lab])
            shown.append(best[node] == lab)
            keys.append(offset + lab)
            up = parent[lab]
            parent_keys.append(np.where(seg[up] < 0, -1, offset + up))
            offset += len(seg)
        flat, seg, depth, shown_a, key, parent_key = (np.concatenate(x) if x else
                                                      np.zeros(0, dtype=np.int64)
                                                      for x in (flats, segs, depths, shown, keys,
                                                                parent_keys))
        order = np.argsort(depth, kind="stable")
        p = len(order)
        position = np.full(offset + 1, p, dtype=np.int64)  # -1, the origins: row p
        position[key[order]] = np.arange(p)
        parent_pos = position[parent_key[order]]
        bounds = np.concatenate(([0], np.cumsum(np.bincount(depth, minlength=1)[1:])))
        return cls(flat[order], seg[order], parent_pos, np.asarray(bounds, dtype=np.int64),
                   (k, n), np.asarray(origins, dtype=np.int64), shown_a[order].astype(bool))
