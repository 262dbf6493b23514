"""Wire faults of the board emulator: garbage, dropped bytes, corrupt CRCs, silence and stalls.

Pure byte manipulation on the frames the emulated board sends (board → host), used only from
the emulator's own thread; device/emulator.py queues the requests that set them.
"""

from __future__ import annotations

import random

from device.framing import FLAG, FLAG_BYTE, OVERHEAD, stuff, unstuff_prefix

#: the wire byte a dropped-byte fault removes: inside the payload, after the header
DROP_INDEX = 5
GARBAGE_MAX = 4096  #: bytes of garbage one request may inject


def check_count(frames: int, every: int) -> None:
    """ValueError unless ``frames`` ≥ 0 and ``every`` ≥ 1 (both integers)."""
    if int(frames) != frames or frames < 0:
        raise ValueError(f"frames must be a whole number ≥ 0, got {frames}")
    if int(every) != every or every < 1:
        raise ValueError(f"every must be a whole number ≥ 1, got {every}")


def corrupt_crc(frame: bytes) -> bytes:
    """The same wire frame with the lowest bit of its CRC flipped (re-stuffed as needed)."""
    body, used = unstuff_prefix(frame[1:], frame[1] + OVERHEAD)
    if body is None or used <= 0:
        raise ValueError("not a complete wire frame")
    return FLAG_BYTE + stuff(body[:-1] + bytes([body[-1] ^ 0x01]))


def drop_byte(frame: bytes, index: int = DROP_INDEX) -> bytes:
    """The frame without its byte at ``index``: the receiver finds it cut short (length error)."""
    i = min(max(index, 1), len(frame) - 1)
    return frame[:i] + frame[i + 1 :]


class _Every:
    """``count`` hits, one in every ``every`` calls of hit()."""

    def __init__(self, count: int = 0, every: int = 1) -> None:
        self.left = count
        self.every = every
        self._k = 0

    def hit(self) -> bool:
        if self.left <= 0:
            return False
        k, self._k = self._k, self._k + 1
        if k % self.every:
            return False
        self.left -= 1
        return True


class WireFaults:
    """What happens to the next outgoing frames."""

    def __init__(self, rng: random.Random) -> None:
        self.rng = rng
        self.silent = False
        self._stall_until = 0.0
        self._garbage = bytearray()
        self._drop = _Every()
        self._corrupt = _Every()
        self.corrupted = 0  #: frames sent with a bad CRC
        self.dropped = 0  #: frames sent one byte short
        self.garbage_bytes = 0

    def add_garbage(self, data: bytes | int) -> None:
        """Queue ``data``, or that many random bytes that are never a flag (one garbage run)."""
        if isinstance(data, int):
            n = min(max(data, 0), GARBAGE_MAX)
            data = bytes(self.rng.choice([b for b in range(256) if b != FLAG]) for _ in range(n))
        self._garbage += data[:GARBAGE_MAX]

    def set_drop(self, frames: int, every: int = 1) -> None:
        """Drop a byte of each of the next ``frames`` SENSOR frames (one in ``every``)."""
        self._drop = _Every(frames, every)

    def set_corrupt(self, frames: int, every: int = 1) -> None:
        """Corrupt the CRC of the next ``frames`` SENSOR frames (one in ``every``)."""
        self._corrupt = _Every(frames, every)

    def set_stall(self, until_s: float) -> None:
        """Nothing in or out until ``until_s`` (time.monotonic())."""
        self._stall_until = until_s

    def stalled(self, now_s: float) -> bool:
        """True while a stall lasts."""
        return now_s < self._stall_until

    def outgoing(self, frame: bytes, *, sensor: bool, now_s: float) -> bytes | None:
        """The bytes to write for ``frame`` (garbage first), or None: nothing goes out."""
        if self.silent or self.stalled(now_s):
            return None
        if sensor and self._corrupt.hit():
            frame = corrupt_crc(frame)
            self.corrupted += 1
        if sensor and self._drop.hit():
            frame = drop_byte(frame)
            self.dropped += 1
        if self._garbage:
            frame = bytes(self._garbage) + frame
            self.garbage_bytes += len(self._garbage)
            self._garbage.clear()
        return frame
