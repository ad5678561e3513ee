"""A small least-recently-used table, bounded by entries and/or bytes: every cache of vpcro
keeps its entries in one, so that one eviction rule holds for all of them."""

from __future__ import annotations

from collections import OrderedDict
from typing import Callable, Generic, Hashable, Iterator, TypeVar

K = TypeVar("K", bound=Hashable)
V = TypeVar("V")


class LRU(Generic[K, V]):
    """Entries by key, least recently used first; what goes past a bound is dropped oldest
    first.

    Not locked: a cache that threads share holds its own lock around each call.

    Parameters
    ----------
    max_items
        The most entries kept (None: no bound by count). 0 keeps none.
    max_bytes
        The most bytes kept, as ``nbytes`` counts each value (None: no bound by bytes). The
        entry put last is always kept, however large: a caller that must not keep an entry
        larger than the bound checks it before ``put``.
    nbytes
        What a value counts for against ``max_bytes``.
    """

    def __init__(self, max_items: int | None = None, *, max_bytes: int | None = None,
                 nbytes: Callable[[V], int] | None = None):
        if max_bytes is not None and nbytes is None:
            raise ValueError("an LRU bounded by bytes needs nbytes")
        self.max_items = max_items
        self.max_bytes = max_bytes
        self._nbytes = nbytes
        self._entries: OrderedDict[K, tuple[V, int]] = OrderedDict()
        self._bytes = 0

    def __len__(self) -> int:
        return len(self._entries)

    def __contains__(self, key: object) -> bool:
        return key in self._entries

    def __iter__(self) -> Iterator[K]:
        """The keys, least recently used first."""
        return iter(self._entries)

    def __getitem__(self, key: K) -> V:
        """The value under ``key``, leaving the order as it is (``peek``).

        Raises
        ------
        KeyError
            When there is none.
        """
        return self._entries[key][0]

    def values(self) -> list[V]:
        """The values, least recently used first."""
        return [v for v, _ in self._entries.values()]

    def items(self) -> list[tuple[K, V]]:
        """The entries, least recently used first."""
        return [(k, v) for k, (v, _) in self._entries.items()]

    @property
    def nbytes(self) -> int:
        """The bytes the entries count for (0 without ``nbytes``)."""
        return self._bytes

    def get(self, key: K, default: V | None = None) -> V | None:
        """The value under ``key``, which becomes the most recently used, or ``default``."""
        found = self._entries.get(key)
        if found is None:
            return default
        self._entries.move_to_end(key)
        return found[0]

    def peek(self, key: K, default: V | None = None) -> V | None:
        """The value under ``key``, or ``default``, leaving the order as it is."""
        found = self._entries.get(key)
        return default if found is None else found[0]

    def put(self, key: K, value: V) -> None:
        """Keep ``value`` under ``key`` as the most recently used, then drop the least recently
        used entries until the bounds hold."""
        self.pop(key)
        size = self._nbytes(value) if self._nbytes is not None else 0
        self._entries[key] = (value, size)
        self._bytes += size
        while self._entries and (
                (self.max_items is not None and len(self._entries) > self.max_items)
                or (self.max_bytes is not None and len(self._entries) > 1
                    and self._bytes > self.max_bytes)):
            self.pop_oldest()

    def pop(self, key: K, default: V | None = None) -> V | None:
        """Remove and return the value under ``key``, or ``default``."""
        found = self._entries.pop(key, None)
        if found is None:
            return default
        self._bytes -= found[1]
        return found[0]

    def pop_oldest(self) -> tuple[K, V]:
        """Remove and return the least recently used entry.

        Raises
        ------
        KeyError
            When there is none.
        """
        key, (value, size) = self._entries.popitem(last=False)
        self._bytes -= size
        return key, value
