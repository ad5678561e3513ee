"""The one least-recently-used table (``vpcro._lru.LRU``) and the caches that keep their entries
in it: the tree cache, the kept per-segment arrays, a point engine's metrics and the service's
waiting connections."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

import vpcro
from vpcro import _lru
from vpcro._lru import LRU
from vpcro.core import costs, point
from vpcro.core.search import TreeCache


@pytest.fixture(scope="module")
def helsinki() -> vpcro.Network:
    return vpcro.load_network("helsinki")


def test_a_use_makes_an_entry_the_most_recent_and_the_oldest_goes_first():
    t = LRU(3)
    for k in "abc":
        t.put(k, k.upper())
    assert t.get("a") == "A"  # now the most recent
    assert t.peek("b") == "B"  # a peek leaves the order
    t.put("d", "D")
    assert list(t) == ["c", "a", "d"] and "b" not in t
    assert t.get("b") is None and t.get("b", 0) == 0 and t.peek("b", 1) == 1
    assert t.items() == [("c", "C"), ("a", "A"), ("d", "D")]
    t.put("c", "C2")  # put again: replaced, and the most recent
    assert list(t) == ["a", "d", "c"] and t["c"] == "C2"
    assert t.pop_oldest() == ("a", "A") and t.pop("d") == "D" and t.pop("d", 7) == 7
    assert len(t) == 1
    with pytest.raises(KeyError):
        t["zz"]
    none = LRU(0)
    none.put("x", 1)
    assert len(none) == 0


def test_a_table_bounded_by_bytes_counts_them_and_keeps_the_last_entry_put():
    t = LRU(max_bytes=10, nbytes=len)
    t.put("a", "xxxx")
    t.put("b", "yyyy")
    assert t.nbytes == 8 and list(t) == ["a", "b"]
    t.put("c", "zzzz")  # 12 > 10: the oldest goes
    assert list(t) == ["b", "c"] and t.nbytes == 8
    t.put("big", "w" * 50)  # larger than the bound alone: kept, everything else dropped
    assert list(t) == ["big"] and t.nbytes == 50
    t.pop("big")
    assert t.nbytes == 0
    with pytest.raises(ValueError, match="nbytes"):
        LRU(max_bytes=1)


def test_the_caches_keep_their_entries_in_the_one_table(helsinki, library):
    cache = TreeCache(2)
    for origin in range(3):
        cache(helsinki, origin, "distance")
    assert isinstance(cache._trees, LRU) and len(cache) == 2
    assert cache.nbytes == sum(TreeCache.tree_nbytes(t) for t in cache._trees.values())
    costs.network_energy(helsinki, library["CV"])
    assert isinstance(costs._KEPT[helsinki], LRU)
    eng = point.PointEngine(helsinki, max_metrics=3)
    assert isinstance(eng._metrics, LRU) and eng.max_metrics == 3
    eng.max_metrics = 1
    assert eng._metrics.max_items == 1


def test_no_other_module_keeps_its_own_ordered_table():
    root = Path(vpcro.__file__).parent
    own = []
    for path in sorted(root.rglob("*.py")):
        if path == Path(_lru.__file__):
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            name = node.attr if isinstance(node, ast.Attribute) else \
                node.id if isinstance(node, ast.Name) else None
            if name in ("OrderedDict", "move_to_end"):
                own.append(f"{path.relative_to(root)}:{node.lineno}: {name}")
    assert not own, own


def test_kept_arrays_follow_the_bound_as_it_is_now(helsinki, monkeypatch):
    monkeypatch.setattr(costs, "MAX_KEPT_BYTES", 1)
    made = [costs.kept(helsinki, ("test", k), lambda: (np.zeros(4),)) for k in range(3)]
    held = costs._KEPT[helsinki]
    assert len(held) == 1 and held[("test", 2)] is made[2]  # the last, whatever its size
