"""A single-writer ring buffer the control loop publishes into, read by any number of readers.

The loop never waits for a reader: :meth:`Ring.push` stores the item in a preallocated slot and
advances the head (two attribute stores; atomic under the GIL), no lock. Each reader keeps its
own cursor and calls :meth:`Ring.read` on its own schedule; a reader that fell more than
``capacity`` items behind gets the newest items it can still have and is told how many it lost.
So a slow reader only ever loses its own items: it can never slow the loop or another reader.
"""

from __future__ import annotations

from typing import Generic, TypeVar

T = TypeVar("T")


class Ring(Generic[T]):
    """The last ``capacity`` items pushed, each numbered from 0 in push order."""

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError("capacity must be at least 1")
        self.capacity = capacity
        self._slots: list[T | None] = [None] * capacity
        self._head = 0  #: number of items ever pushed (the next item's number)

    @property
    def head(self) -> int:
        """The number the next pushed item will get (= items pushed so far)."""
        return self._head

    def push(self, item: T) -> None:
        """Store ``item`` (writer thread only). O(1), never blocks."""
        h = self._head
        self._slots[h % self.capacity] = item
        self._head = h + 1  # published last: a reader never sees a slot before it is written

    def read(self, cursor: int, limit: int | None = None) -> tuple[list[T], int, int]:
        """Items numbered ``cursor`` … (at most ``limit``), the cursor to pass next, and how
        many items the reader lost because they were overwritten before it came back."""
        head = self._head
        lost = 0
        oldest = head - self.capacity + 1  # one slot of slack: the writer may be mid-push
        if cursor < oldest:
            lost = oldest - cursor
            cursor = oldest
        cursor = max(cursor, 0)
        end = head if limit is None else min(head, cursor + limit)
        cap = self.capacity
        slots = self._slots
        items = [slots[i % cap] for i in range(cursor, end)]
        return [x for x in items if x is not None], end, lost

    def latest(self) -> T | None:
        """The newest item, None before the first push."""
        h = self._head
        return self._slots[(h - 1) % self.capacity] if h else None
