"""The login rate limit: at most N failed logins per (name, client) in a sliding window.

Thread-safe, and bounded: at most ``max_keys`` (name, client) pairs are remembered, the least
recently failed forgotten first. A success clears the pair's failures.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Callable

Key = tuple[str, str]


class LoginLimiter:
    """``attempts`` failures per key per ``window_s``; then refused until the oldest ages out."""

    def __init__(
        self,
        attempts: int,
        window_s: float,
        *,
        max_keys: int = 10_000,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if attempts < 1 or not window_s > 0 or max_keys < 1:
            raise ValueError("attempts and max_keys must be ≥ 1 and window_s > 0")
        self.attempts = attempts
        self.window_s = window_s
        self.max_keys = max_keys
        self._clock = clock
        self._lock = threading.Lock()
        self._failures: OrderedDict[Key, deque[float]] = OrderedDict()

    @staticmethod
    def key(name: str, client: str) -> Key:
        return (name.strip().lower(), client)

    def _live(self, key: Key, now: float) -> deque[float] | None:
        times = self._failures.get(key)
        if times is None:
            return None
        while times and times[0] <= now - self.window_s:
            times.popleft()
        if not times:
            del self._failures[key]
            return None
        return times

    def retry_after(self, key: Key) -> int | None:
        """None if ``key`` may try now, else whole seconds until it may (≥ 1)."""
        with self._lock:
            now = self._clock()
            times = self._live(key, now)
            if times is None or len(times) < self.attempts:
                return None
            return max(1, math.ceil(times[0] + self.window_s - now))

    def failure(self, key: Key) -> None:
        """Count one failed login for ``key``."""
        with self._lock:
            now = self._clock()
            times = self._live(key, now)
            if times is None:
                times = self._failures[key] = deque(maxlen=self.attempts)
            times.append(now)
            self._failures.move_to_end(key)
            while len(self._failures) > self.max_keys:
                self._failures.popitem(last=False)

    def reset(self, key: Key) -> None:
        """Forget ``key``'s failures (after a successful login)."""
        with self._lock:
            self._failures.pop(key, None)

    def __len__(self) -> int:
        with self._lock:
            return len(self._failures)
