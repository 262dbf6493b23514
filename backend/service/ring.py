"""A single-writer ring buffer the control loop publishes into, read by any number of readers.

The loop never waits for a reader: :meth:`Ring.push` stores the item in a preallocated slot and
advances the head (two attribute stores; atomic under the GIL), no lock. Each reader keeps its
own cursor and calls :meth:`Ring.read` on its own schedule; a reader that fell more than
``capacity`` items behind gets the newest items it can still have and is told how many it lost.
So a slow reader only ever loses its own items: it can never slow the loop or another reader.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Generic, Protocol, TypeVar

T = TypeVar("T")
NT = TypeVar("NT", bound=tuple[Any, ...])


class RingReader(Protocol[T]):
    """What a reader of a ring uses (:class:`Ring` and :class:`TupleRing` both are one)."""

    @property
    def head(self) -> int: ...

    def read(self, cursor: int, limit: int | None = None) -> tuple[list[T], int, int]: ...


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


class TupleRing(Generic[NT]):
    """A :class:`Ring` of named tuples that holds each as one flat tuple of plain values.

    Why: the garbage collector stops tracking a plain tuple of numbers and strings at the
    first collection it survives — but never a named tuple (a tuple *subclass*), and a tuple
    that holds other tuples only once those were untracked first, which within one collection
    is a matter of list order. The sample ring holds ~20 s of samples: 4096 objects (and their
    inner tuples) that every collection of the old generations would otherwise walk with the
    GIL held, stopping the control loop (docs/PERFORMANCE.md, the soak). ``pack`` flattens an
    item to numbers and strings; readers get the named tuples back (``unpack``), built as they
    read.
    """

    def __init__(self, capacity: int, pack: Callable[[NT], tuple[Any, ...]],
                 unpack: Callable[[tuple[Any, ...]], NT]) -> None:
        self._ring: Ring[tuple[Any, ...]] = Ring(capacity)
        self.capacity = capacity
        self._pack = pack
        self._unpack = unpack

    @property
    def head(self) -> int:
        """The number the next pushed item will get (= items pushed so far)."""
        return self._ring.head

    def push(self, item: NT) -> None:
        """Store ``item``, packed (writer thread only). O(1), never blocks."""
        self._ring.push(self._pack(item))

    def read(self, cursor: int, limit: int | None = None) -> tuple[list[NT], int, int]:
        """As :meth:`Ring.read`, the items unpacked."""
        items, cursor, lost = self._ring.read(cursor, limit)
        unpack = self._unpack
        return [unpack(x) for x in items], cursor, lost

    def latest(self) -> NT | None:
        """The newest item, None before the first push."""
        x = self._ring.latest()
        return None if x is None else self._unpack(x)
