"""The rings the loop publishes into: readers' cursors and losses, and the sample ring's
plain-tuple storage, which keeps ~20 s of samples out of the garbage collector's lists."""

from __future__ import annotations

import gc
import math

import pytest

from backend.service.loop import SAMPLE_RING, Sample, pack_sample, unpack_sample
from backend.service.ring import Ring, TupleRing


def _sample(n: int) -> Sample:
    return Sample(n, n * 0.005, (*(float(i) + n for i in range(6)), math.nan),
                  (1.0, 2.0, 3.0, 4.0), (0.5, 0.6, 0.7, 0.8), 6.0, "fitting", 2, 0x40, 0x2, 7)


def test_a_reader_gets_every_item_in_order_then_nothing_new() -> None:
    ring: Ring[int] = Ring(8)
    for i in range(5):
        ring.push(i)
    items, cursor, lost = ring.read(0)
    assert (items, cursor, lost) == ([0, 1, 2, 3, 4], 5, 0)
    assert ring.read(cursor) == ([], 5, 0)
    assert ring.latest() == 4 and ring.head == 5


def test_a_reader_that_fell_behind_is_told_how_many_it_lost() -> None:
    ring: Ring[int] = Ring(8)
    for i in range(20):
        ring.push(i)
    items, cursor, lost = ring.read(3)
    # one slot of slack (the writer may be mid-push): the oldest readable is head − capacity + 1
    assert items == list(range(13, 20)) and cursor == 20 and lost == 10
    assert ring.read(15, limit=2) == ([15, 16], 17, 0)


def test_capacity_must_be_positive() -> None:
    with pytest.raises(ValueError, match="at least 1"):
        Ring(0)


def test_samples_come_back_equal_nan_included() -> None:
    ring = TupleRing(SAMPLE_RING, pack_sample, unpack_sample)
    assert ring.latest() is None
    sent = [_sample(i) for i in range(10)]
    for s in sent:
        ring.push(s)
    got, cursor, lost = ring.read(0)
    assert cursor == 10 and lost == 0
    for a, b in zip(got, sent, strict=True):
        assert isinstance(a, Sample)
        assert a[:2] == b[:2] and a[3:] == b[3:]
        assert a.force_n[:6] == b.force_n[:6] and math.isnan(a.force_n[6])
    assert ring.latest() == got[-1]


def test_stored_samples_leave_the_collectors_lists() -> None:
    """The point of TupleRing: after one young collection the stored items are untracked, so
    no later collection (the old generations' included) has to walk them."""
    ring = TupleRing(16, pack_sample, unpack_sample)
    for i in range(16):
        ring.push(_sample(i))
    gc.collect(0)
    stored = ring._ring._slots
    assert all(x is not None and not gc.is_tracked(x) for x in stored)
    # a named tuple is never untracked: what a plain Ring of samples would have kept
    plain: Ring[Sample] = Ring(4)
    plain.push(_sample(0))
    gc.collect(0)
    assert gc.is_tracked(plain.latest())


def test_a_sample_of_the_wrong_shape_is_refused() -> None:
    bad = _sample(0)._replace(angle_deg=(1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match="7 forces and 4 angles"):
        pack_sample(bad)
