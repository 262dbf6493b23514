"""The sample stream's storage layout: a chunk of consecutive 200 Hz samples packed into bytes.

One ``sample_chunks`` row holds the samples of one recorder write (about 50, 0.25 s). Its
``data`` is zlib (level 1) over the columns one after the other, little-endian, each ``count``
long (layout 1):

=========  =======  ====  ===============================================
column     dtype    per   what
=========  =======  ====  ===============================================
n          int64    1     the loop's cycle number
t_s        float64  1     the loop's clock, s (float64: exact to 0.1 ms for days)
force_n    float32  7     the seven sensors, N (NaN where no valid reading)
angle_deg  float32  4     the measured joint angles, deg
cmd_deg    float32  4     the controller's references (commanded angles), deg
target_n   float32  1     the target contact force, N
state      uint8    1     index in :data:`STATE_CODES` (255: unknown)
joint      uint8    1     the joint being driven, 0 for none
faults     uint32   1     the board's fault bits
status     uint32   1     the board's status bits
=========  =======  ====  ===============================================

90 bytes a sample before compression. Column after column, so that zlib finds the runs (n and
t step evenly, state, joint, target, faults and status hardly change). float32 keeps a force to
~1 µN and an angle to ~10 µdeg, far below the sensors' resolution. Why chunks and not a row
per sample: docs/STORAGE.md.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

LAYOUT = 1
#: the stored state codes — append only, never reorder (rows on disk refer to the indices)
STATE_CODES = ("stowed", "raising", "raised", "fitting", "fitted", "retracting", "lowering",
               "fault", "estop")
UNKNOWN_STATE = 255
_STATE_INDEX = {s: i for i, s in enumerate(STATE_CODES)}
#: (name, dtype, values per sample), in the stored order
COLUMNS: tuple[tuple[str, str, int], ...] = (
    ("n", "<i8", 1), ("t_s", "<f8", 1), ("force_n", "<f4", 7), ("angle_deg", "<f4", 4),
    ("cmd_deg", "<f4", 4), ("target_n", "<f4", 1), ("state", "u1", 1), ("joint", "u1", 1),
    ("faults", "<u4", 1), ("status", "<u4", 1),
)
BYTES_PER_SAMPLE = sum(np.dtype(d).itemsize * k for _, d, k in COLUMNS)
ZLIB_LEVEL = 1


class SampleLike(Protocol):
    """What a sample must have (backend.service.loop.Sample)."""

    @property
    def n(self) -> int: ...
    @property
    def t_s(self) -> float: ...
    @property
    def force_n(self) -> tuple[float, ...]: ...
    @property
    def angle_deg(self) -> tuple[float, ...]: ...
    @property
    def cmd_deg(self) -> tuple[float, ...]: ...
    @property
    def target_n(self) -> float: ...
    @property
    def state(self) -> str: ...
    @property
    def joint(self) -> int: ...
    @property
    def faults(self) -> int: ...
    @property
    def status(self) -> int: ...


@dataclass(frozen=True, slots=True)
class SampleBlock:
    """Samples as columns (numpy arrays, one row per sample)."""

    n: npt.NDArray[np.int64]
    t_s: npt.NDArray[np.float64]
    force_n: npt.NDArray[np.float32]  #: (k, 7)
    angle_deg: npt.NDArray[np.float32]  #: (k, 4)
    cmd_deg: npt.NDArray[np.float32]  #: (k, 4)
    target_n: npt.NDArray[np.float32]
    state: npt.NDArray[np.uint8]
    joint: npt.NDArray[np.uint8]
    faults: npt.NDArray[np.uint32]
    status: npt.NDArray[np.uint32]

    def __len__(self) -> int:
        return int(self.n.shape[0])

    def take(self, index: Any) -> SampleBlock:
        """The rows ``index`` selects (a slice, a mask or indices)."""
        return SampleBlock(*(getattr(self, name)[index] for name, _, _ in COLUMNS))

    def state_names(self) -> list[str]:
        """The state of each row as text."""
        return [STATE_CODES[c] if c < len(STATE_CODES) else "?" for c in self.state.tolist()]


def encode(samples: Sequence[SampleLike]) -> bytes:
    """Pack ``samples`` (in order) into a chunk's ``data``."""
    k = len(samples)
    cols: list[npt.NDArray[Any]] = [
        np.fromiter((s.n for s in samples), "<i8", k),
        np.fromiter((s.t_s for s in samples), "<f8", k),
        np.array([s.force_n for s in samples], "<f4").reshape(k, 7),
        np.array([s.angle_deg for s in samples], "<f4").reshape(k, 4),
        np.array([s.cmd_deg for s in samples], "<f4").reshape(k, 4),
        np.fromiter((s.target_n for s in samples), "<f4", k),
        np.fromiter((_STATE_INDEX.get(s.state, UNKNOWN_STATE) for s in samples), "u1", k),
        np.fromiter((s.joint for s in samples), "u1", k),
        np.fromiter((s.faults for s in samples), "<u4", k),
        np.fromiter((s.status for s in samples), "<u4", k),
    ]
    return zlib.compress(b"".join(c.tobytes() for c in cols), ZLIB_LEVEL)


def decode(data: bytes, count: int, layout: int = LAYOUT) -> SampleBlock:
    """Unpack a chunk's ``data`` of ``count`` samples."""
    if layout != LAYOUT:
        raise ValueError(f"unknown sample layout {layout}")
    raw = zlib.decompress(data)
    if len(raw) != count * BYTES_PER_SAMPLE:
        raise ValueError(f"a chunk of {count} samples must be {count * BYTES_PER_SAMPLE} bytes, "
                         f"got {len(raw)}")
    out: list[npt.NDArray[Any]] = []
    offset = 0
    for _, dtype, per in COLUMNS:
        size = np.dtype(dtype).itemsize * per * count
        col = np.frombuffer(raw, dtype, per * count, offset)
        out.append(col.reshape(count, per) if per > 1 else col)
        offset += size
    return SampleBlock(*out)


def empty() -> SampleBlock:
    """A block of no samples."""
    return decode(zlib.compress(b""), 0)


def concat(blocks: Iterable[SampleBlock]) -> SampleBlock:
    """One block of ``blocks`` in order."""
    parts = list(blocks)
    if not parts:
        return empty()
    if len(parts) == 1:
        return parts[0]
    return SampleBlock(*(np.concatenate([getattr(b, name) for b in parts])
                         for name, _, _ in COLUMNS))


def stride_for(count: int, max_points: int | None) -> int:
    """Every how many samples to keep so that at most ``max_points`` of ``count`` remain."""
    if max_points is None or max_points <= 0 or count <= max_points:
        return 1
    return -(-count // max_points)


#: the columns of the samples as the API gives them (CSV header, JSON ``columns``)
HEADER = ("n", "t_s", *(f"f{i}" for i in range(1, 8)), *(f"a{i}" for i in range(1, 5)),
          *(f"r{i}" for i in range(1, 5)), "target_n", "state", "joint")


def _cells(values: npt.NDArray[Any], digits: int) -> list[list[float | None]]:
    """Rows of rounded floats, None where NaN."""
    rounded = np.round(values.astype(np.float64), digits)
    return [[None if x != x else x for x in row] for row in rounded.tolist()]


def rows(block: SampleBlock, loop_t0_s: float) -> list[list[Any]]:
    """The block as rows of :data:`HEADER`; ``t_s`` is seconds since the session started,
    forces N to 0.1 mN, angles deg to 0.001°, a force without a reading None."""
    if not len(block):
        return []
    n = block.n.tolist()
    t = np.round(block.t_s - loop_t0_s, 4).tolist()
    f = _cells(block.force_n, 4)
    a = _cells(block.angle_deg, 3)
    r = _cells(block.cmd_deg, 3)
    target = np.round(block.target_n.astype(np.float64), 3).tolist()
    states = block.state_names()
    joint = block.joint.tolist()
    return [[n[i], t[i], *f[i], *a[i], *r[i], target[i], states[i], joint[i]]
            for i in range(len(n))]
