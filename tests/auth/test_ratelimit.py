"""The login limiter: sliding window, per (name, client), bounded, thread-safe."""

from __future__ import annotations

import threading

import pytest

from backend.auth.ratelimit import LoginLimiter


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def test_refuses_after_n_failures_until_the_oldest_ages_out() -> None:
    clock = Clock()
    lim = LoginLimiter(3, 60.0, clock=clock)
    key = lim.key("Alice", "10.0.0.1")
    for _ in range(3):
        assert lim.retry_after(key) is None
        lim.failure(key)
        clock.t += 10
    assert lim.retry_after(key) == 30  # the first failure (t=1000) leaves the window at 1060
    clock.t = 1059.5
    assert lim.retry_after(key) == 1
    clock.t = 1060.0
    assert lim.retry_after(key) is None  # sliding: one slot free again
    lim.failure(key)
    assert lim.retry_after(key) == 10


def test_keys_are_separate_and_names_ignore_case() -> None:
    lim = LoginLimiter(1, 60.0, clock=Clock())
    lim.failure(lim.key("alice", "a"))
    assert lim.retry_after(lim.key("ALICE", "a")) is not None
    assert lim.retry_after(lim.key("alice", "b")) is None
    assert lim.retry_after(lim.key("bob", "a")) is None


def test_success_resets() -> None:
    lim = LoginLimiter(2, 60.0, clock=Clock())
    key = lim.key("alice", "a")
    lim.failure(key)
    lim.failure(key)
    assert lim.retry_after(key) is not None
    lim.reset(key)
    assert lim.retry_after(key) is None


def test_memory_is_bounded() -> None:
    clock = Clock()
    lim = LoginLimiter(5, 60.0, max_keys=100, clock=clock)
    for i in range(1000):
        lim.failure(lim.key(f"user{i}", "a"))
    assert len(lim) == 100
    clock.t += 61
    lim.failure(lim.key("x", "a"))
    assert lim.retry_after(lim.key("user999", "a")) is None


def test_thread_safe() -> None:
    lim = LoginLimiter(10_000, 60.0, clock=Clock())
    key = lim.key("alice", "a")

    def hammer() -> None:
        for _ in range(500):
            lim.failure(key)
            lim.retry_after(key)

    threads = [threading.Thread(target=hammer) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert lim.retry_after(lim.key("alice", "a")) is None  # 4000 < 10000
    for _ in range(6000):
        lim.failure(key)
    assert lim.retry_after(key) is not None


def test_bad_arguments() -> None:
    with pytest.raises(ValueError):
        LoginLimiter(0, 60.0)
    with pytest.raises(ValueError):
        LoginLimiter(1, 0.0)
