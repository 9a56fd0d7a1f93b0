"""A bounded ring buffer of recent cycles (any items): O(1) append that overwrites the oldest."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Generic, TypeVar

T = TypeVar("T")


class RingBuffer(Generic[T]):
    """Fixed-capacity buffer; when full, ``append`` overwrites the oldest item and counts it in
    ``dropped``. ``latest()`` is the newest item; iteration runs oldest → newest.

    >>> rb = RingBuffer[int](2)
    >>> for i in range(3): rb.append(i)
    >>> list(rb), rb.latest(), rb.dropped
    ([1, 2], 2, 1)
    """

    __slots__ = ("_items", "_next", "_len", "capacity", "appended", "dropped")

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"ring buffer capacity must be at least 1, got {capacity}")
        self.capacity = capacity
        self._items: list[T | None] = [None] * capacity
        self._next = 0  # slot the next item goes to
        self._len = 0
        self.appended = 0  # items ever appended
        self.dropped = 0  # items overwritten before anyone could take them from here

    def append(self, item: T) -> None:
        if self._len == self.capacity:
            self.dropped += 1
        else:
            self._len += 1
        self._items[self._next] = item
        self._next = (self._next + 1) % self.capacity
        self.appended += 1

    def latest(self) -> T | None:
        """The newest item, None when empty."""
        if not self._len:
            return None
        return self._items[(self._next - 1) % self.capacity]

    def last(self, n: int) -> list[T]:
        """The newest ``n`` items (fewer when not held), oldest first."""
        n = max(0, min(n, self._len))
        start = self._next - n
        return [self._items[(start + k) % self.capacity] for k in range(n)]  # type: ignore[misc]

    def clear(self) -> None:
        self._items = [None] * self.capacity
        self._next = 0
        self._len = 0

    def __len__(self) -> int:
        return self._len

    def __iter__(self) -> Iterator[T]:
        return iter(self.last(self._len))

    def __getitem__(self, k: int) -> T:
        """``rb[0]`` is the oldest held item, ``rb[-1]`` the newest."""
        if not -self._len <= k < self._len:
            raise IndexError("ring buffer index out of range")
        k %= self._len
        item = self._items[(self._next - self._len + k) % self.capacity]
        assert item is not None
        return item
