"""``Idempotency-Key`` for commands: the bed controller may retry a command safely.

The first request with a key (per caller) runs and its answer is kept for ``ttl_s``; a retry with
the same key and the same body gets that answer again (header ``Idempotent-Replayed: true``)
and is not carried out twice. The same key with another body → 422; while the first is still
running → 409. An answer of 503 (the loop did not take the command: nothing was done) is not
kept, so a retry is carried out. In memory, bounded; a restart forgets the keys.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

from backend.api.problems import Problem

TTL_S = 24 * 3600.0
MAX_ENTRIES = 10_000
MAX_KEY_LEN = 200


@dataclass
class _Entry:
    fingerprint: str
    created: float
    status: int | None = None  #: None while in flight
    body: Any = None


class IdempotencyCache:
    """(caller, key) → the answer; thread-safe."""

    def __init__(self, ttl_s: float = TTL_S, max_entries: int = MAX_ENTRIES) -> None:
        self.ttl_s = ttl_s
        self.max_entries = max_entries
        self._entries: OrderedDict[tuple[str, str], _Entry] = OrderedDict()
        self._lock = threading.Lock()

    @staticmethod
    def check_key(key: str) -> str:
        """The key if it is acceptable, else a 400 problem."""
        if not 1 <= len(key) <= MAX_KEY_LEN or not key.isprintable():
            raise Problem(400, f"Idempotency-Key must be 1–{MAX_KEY_LEN} printable characters")
        return key

    def begin(self, caller: str, key: str, fingerprint: str) -> tuple[int, Any] | None:
        """None: go ahead (then ``finish`` or ``abandon``); else the kept (status, body)."""
        now = time.monotonic()
        with self._lock:
            self._expire(now)
            entry = self._entries.get((caller, key))
            if entry is None:
                self._entries[caller, key] = _Entry(fingerprint, now)
                while len(self._entries) > self.max_entries:
                    self._entries.popitem(last=False)
                return None
            if entry.fingerprint != fingerprint:
                raise Problem(422, "this Idempotency-Key was already used for another request; "
                              "use a new key for a new command")
            if entry.status is None:
                raise Problem(409, "a request with this Idempotency-Key is still in progress")
            return entry.status, entry.body

    def finish(self, caller: str, key: str, status: int, body: Any) -> None:
        """Keep the answer for retries."""
        with self._lock:
            entry = self._entries.get((caller, key))
            if entry is not None:
                entry.status, entry.body = status, body

    def abandon(self, caller: str, key: str) -> None:
        """Forget the key (nothing was done): a retry runs again."""
        with self._lock:
            self._entries.pop((caller, key), None)

    def _expire(self, now: float) -> None:
        while self._entries:
            k, e = next(iter(self._entries.items()))
            if now - e.created <= self.ttl_s:
                break
            del self._entries[k]
