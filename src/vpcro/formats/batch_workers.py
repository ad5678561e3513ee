"""A big batch answered on this machine's worker processes, as text (``vpcro batch``).

The queries are cut into blocks; each worker answers whole blocks (``core.batch.run_batch``) and
writes their text (``batch_output``), which comes back in input order (``_processes``). Where
the platform allows, the workers are forked, sharing the loaded network and its prepared
hierarchy instead of copying them; a worker that dies is replaced and its blocks answered again.
"""

from __future__ import annotations

from typing import Any, Iterator, Mapping

import numpy as np

from .._checks import SNAP_DISTANCE_M
from .._errors import VpcroError
from .._io import paused_gc
from .._processes import ordered_map
from ..core import point
from ..core.batch import run_batch
from ..core.endpoints import DEFAULT_MAX_SNAP_M
from ..core.network import Network
from ..core.queries import Query
from ..core.vehicles import Prices, VehicleLibrary
from .batch_output import FORMATS, tradeoff_columns

#: Queries a worker process answers at a time, when several answer a batch: enough that
#: handing a block over costs little beside answering it, few enough that the workers finish
#: together.
BLOCK = 2_000


def batch_text(net: Network, rows: list[Query | Mapping[str, Any]], fmt: str, *,
               workers: int = 1, vehicles: VehicleLibrary | None = None,
               prices: Prices = Prices(), max_snap_m: float = DEFAULT_MAX_SNAP_M,
               value_of_time: float = 0.0, max_extra_minutes: float | None = None,
               values_of_time_given: bool = False) -> Iterator[str]:
    """A batch's result rows as text, in input order, answered by up to ``workers`` processes.

    The network's contraction hierarchy is built first when the batch is big enough to pay for it
    (``point.PointEngine.expect``). With more than one worker and more than one ``BLOCK`` of
    queries, each worker answers whole blocks and writes their text; where the platform allows
    (``_processes.start_method``) the workers are forked, sharing the loaded network and its
    prepared hierarchy instead of copying them. A worker that dies is replaced and its blocks
    answered again (``_processes.ordered_map``).

    Parameters
    ----------
    net, vehicles, prices, max_snap_m
        As for ``core.batch.run_queries``.
    value_of_time, max_extra_minutes
        As for ``core.batch.run_batch``.
    values_of_time_given
        Whether the rows have their own ``value_of_time`` (``core.batch.read_values_of_time``):
        a CSV then has the value-of-time columns whatever ``value_of_time`` is.
    rows
        The queries.
    fmt
        A key of ``FORMATS``.
    workers
        The most processes to answer in.

    Yields
    ------
    str
        Pieces of the text, to be written in order.

    Raises
    ------
    VpcroError
        As ``run_queries``, and when worker processes die again and again.
    """
    write = FORMATS[fmt]
    options = {"vehicles": vehicles, "prices": prices, "max_snap_m": max_snap_m,
               "value_of_time": value_of_time, "max_extra_minutes": max_extra_minutes}
    extra = tradeoff_columns(bool(value_of_time) or values_of_time_given,
                             max_extra_minutes is not None)
    SNAP_DISTANCE_M.check(max_snap_m, "max_snap_m")  # the batch's, before any query
    engine = point.engine(net)
    engine.expect(len(rows))
    blocks = [rows[i:i + BLOCK] for i in range(0, len(rows), BLOCK)]
    yield from write((), header=True, extra=extra)
    if workers <= 1 or len(blocks) <= 1:
        for block in blocks:
            yield _block_text(net, block, (fmt, extra), options)
        return
    hierarchy = engine.hierarchy
    state = (net, None if hierarchy is None else hierarchy.order, (fmt, extra), options)
    yield from ordered_map(_answer_block, blocks, min(workers, len(blocks)),
                           initializer=_start_worker, initargs=(state,),
                           what="a batch worker")


def _block_text(net: Network, block: list, layout: tuple[str, tuple[str, ...]],
                options: dict[str, Any]) -> str:
    """A block's result rows as text (no header), in the block's order.

    The block is answered in another order: the queries of one vehicle, state of charge and
    objective together, each group's by the contraction order of its origins, so that
    consecutive queries search overlapping parts of one metric (measured on Porto all-roads:
    about a quarter less time a query than in random order).
    """
    fmt, extra = layout
    hierarchy = point.engine(net).hierarchy
    rank = None if hierarchy is None else hierarchy.rank
    order = sorted(range(len(block)), key=lambda k: _locality(net, block[k], rank))
    rows: list[dict[str, Any] | None] = [None] * len(block)
    # A block's queries make a few dozen short-lived containers each and hardly a cycle: the
    # collector's young collections would take a quarter of the time (measured on Porto
    # all-roads). It runs again after the block, bounded by the block's size.
    with paused_gc():
        for k, row in zip(order, run_batch(net, [block[k] for k in order],
                                           nodes_text=fmt == "csv", **options)):
            rows[k] = row
        return "".join(FORMATS[fmt](rows, header=False, extra=extra))


def _locality(net: Network, item: Query | Mapping[str, Any], rank: np.ndarray | None
              ) -> tuple[str, str, str, int]:
    if isinstance(item, Query):
        vehicle, soc, objective, origin = item.vehicle, item.soc, item.objectives, item.origin
    else:
        vehicle, soc, objective, origin = (item.get(c) for c in
                                           ("vehicle", "soc", "objective", "origin"))
    where = -1
    if rank is not None:
        try:
            where = int(rank[net.node_index(origin)])
        except VpcroError:  # a position, or no node: placed when answered
            pass
    return repr(vehicle), repr(soc), repr(objective), where


_WORKER: tuple | None = None


def _start_worker(state: tuple) -> None:
    global _WORKER
    _WORKER = state
    net, order = state[0], state[1]
    if order is not None:  # forked, the hierarchy came along and this is a no-op
        point.prepare(net, order)


def _answer_block(block: list) -> str:
    net, _, layout, options = _WORKER
    return _block_text(net, block, layout, options)
