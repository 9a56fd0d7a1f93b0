"""The cycle ring buffer: bounded, overwrite-oldest with a drop counter, ordered reads."""

from __future__ import annotations

import time

import pytest
from hypothesis import given
from hypothesis import strategies as st

from sonard.acquisition.ring_buffer import RingBuffer


def test_empty() -> None:
    rb = RingBuffer[int](3)
    assert rb.latest() is None
    assert list(rb) == []
    assert len(rb) == 0
    with pytest.raises(IndexError):
        rb[0]


def test_overwrite_oldest_counts_drops() -> None:
    rb = RingBuffer[int](3)
    for i in range(7):
        rb.append(i)
    assert list(rb) == [4, 5, 6]
    assert rb.latest() == 6
    assert rb.dropped == 4
    assert rb.appended == 7
    assert rb.last(2) == [5, 6]
    assert rb.last(10) == [4, 5, 6]
    assert rb[0] == 4
    assert rb[-1] == 6


def test_capacity_must_be_positive() -> None:
    with pytest.raises(ValueError, match="capacity"):
        RingBuffer[int](0)


@given(st.integers(1, 20), st.lists(st.integers(), max_size=100))
def test_property_holds_the_newest_in_order(cap: int, items: list[int]) -> None:
    rb = RingBuffer[int](cap)
    for i in items:
        rb.append(i)
    assert list(rb) == items[-cap:] if items else list(rb) == []
    assert len(rb) == min(cap, len(items))
    assert rb.dropped == max(0, len(items) - cap)
    assert rb.latest() == (items[-1] if items else None)


def test_append_is_constant_time() -> None:
    def cost(cap: int) -> float:
        rb = RingBuffer[int](cap)
        t = time.perf_counter()
        for i in range(50_000):
            rb.append(i)
        return time.perf_counter() - t

    small, big = cost(8), cost(100_000)
    assert big < 5 * small + 0.05
