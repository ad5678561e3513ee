"""The networkx reference for the plug-in hybrid, shared by the benchmarks that compare with it."""

from __future__ import annotations

import heapq
from typing import Any


def phev_label_setting(g, origin: Any, vehicle, soc: float, p_ele: float,
                       p_gas: float) -> tuple[dict, dict]:
    """Least-cost tree of a plug-in hybrid on a networkx (Multi)DiGraph whose edges carry
    ``length_mi`` and ``traffic`` (class code): a heapq label-setting search with one label
    (cost, energy left) per node, as docs/model.md prices it (electricity first, the segment where
    the battery runs out split, gasoline after). Of two labels the cheaper wins (on a tie, the one
    with more energy left), which is exact for this model.

    Returns ``(cost, pred)``: the cost of each reached node and the edge attribute dict by which
    it is entered (None at the origin).
    """
    mu_cd, mu_cs = vehicle.mi_per_kwh.tolist(), vehicle.mi_per_gal.tolist()
    e_ini = vehicle.battery_kwh * max(0.0, soc - vehicle.target_soc)
    multi = g.is_multigraph()
    succ = g._succ  # the raw adjacency dict, as networkx's own Dijkstra reads it
    cost, energy, pred, done = {origin: 0.0}, {origin: e_ini}, {origin: None}, set()
    heap = [(0.0, -e_ini, origin)]
    while heap:
        c, neg_r, u = heapq.heappop(heap)
        if u in done:
            continue
        done.add(u)
        r = -neg_r
        for w, data in succ[u].items():
            if w in done:
                continue
            for attr in (data.values() if multi else (data,)):
                d, k = attr["length_mi"], attr["traffic"]
                e = d / mu_cd[k]
                if r >= e:
                    c_w, r_w = c + p_ele * e, r - e
                elif r > 0.0:
                    c_w, r_w = c + p_ele * r + p_gas * (d - mu_cd[k] * r) / mu_cs[k], 0.0
                else:
                    c_w, r_w = c + p_gas * d / mu_cs[k], 0.0
                old = cost.get(w)
                if old is None or c_w < old or (c_w == old and r_w > energy[w]):
                    cost[w], energy[w], pred[w] = c_w, r_w, attr
                    heapq.heappush(heap, (c_w, -r_w, w))
    return cost, pred
