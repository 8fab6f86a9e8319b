"""Sending frames: what one frame holds, and how it reaches the recording stream.

:class:`FrameRecord` is one frame reduced to the arrays that are logged.
:class:`ColumnBatcher` buffers records and sends them with ``send_columns``,
one call per entity and batch; :class:`FrameLogger` logs each at once with
``rr.log`` (one call per entity and frame, kept for ``tools/bench_recording.py``).
Both take records with :meth:`add` and send what they hold with :meth:`flush`.
"""
from __future__ import annotations

import collections
import time
from dataclasses import dataclass
from typing import Optional

import numpy as np

# The time series, in the order of FrameRecord.scalars: (Frame field, entity path, line name).
SERIES = (
    ("kinetic", "plots/energy/kinetic", "kinetic"),
    ("potential", "plots/energy/potential", "potential"),
    ("total", "plots/energy/total", "total"),
    ("contacts", "plots/contacts", "touching pairs"),
    ("max_overlap", "plots/max_overlap", "max overlap"),
    ("wall_per_step", "plots/wall_per_step", "wall s/step"),
)
# frame 0 has no wall time per step (nothing ran before it): its series skips step 0
WALL = [field for field, _, _ in SERIES].index("wall_per_step")
# with friction: the spin's and the tangential springs' shares of the energy, in the
# order of FrameRecord.spin (parts of kinetic and potential, in the same energy plot)
SPIN_SERIES = (
    ("rotational", "plots/energy/rotational", "rotational (in kinetic)"),
    ("tangential", "plots/energy/tangential", "tangential springs (in potential)"),
)


@dataclass
class FrameRecord:
    """One written frame as logged; n moving discs, world units.

    step     the ``step`` timeline
    ns       the ``sim_time`` timeline, int nanoseconds
    pos      float32 (n, 2) positions of the moving discs
    col      uint32 (n,) their packed RGBA speed colours
    scalars  the values of :data:`SERIES`, in its order (floats)
    fixed    float32 (F, 2) fixed-disc positions, once one of them has moved, else None
    vec      float32 (n, 2) velocity arrows (overlay ``velocities``), else None
    strips   float32 (P, 2, 2) contact segments (overlay ``contacts``), else None
    cells    (centers float32 (C, 2), half sizes float32 (C, 2), colours uint32 (C,))
             (overlay ``cells``), else None
    spokes   float32 (n, 2, 2) the moving discs' radius lines at their angles
             (``friction``), else None
    spin     the values of :data:`SPIN_SERIES` (``friction``), else None
    tpos     float32 (P + Q, 2) contact points and
    tvec     float32 (P + Q, 2) tangential-force arrows (overlay ``tangential``: the P
             pairs', then the Q wall and segment contacts'), else None
    """

    step: int
    ns: int
    pos: np.ndarray
    col: np.ndarray
    scalars: tuple
    fixed: Optional[np.ndarray] = None
    vec: Optional[np.ndarray] = None
    strips: Optional[np.ndarray] = None
    cells: Optional[tuple] = None
    spokes: Optional[np.ndarray] = None
    spin: Optional[tuple] = None
    tpos: Optional[np.ndarray] = None
    tvec: Optional[np.ndarray] = None

    def nbytes(self) -> int:
        """Bytes of its arrays (what a batch's size limit counts)."""
        n = self.pos.nbytes + self.col.nbytes
        for a in (self.fixed, self.vec, self.strips, self.spokes, self.tpos, self.tvec):
            if a is not None:
                n += a.nbytes
        if self.cells is not None:
            n += sum(a.nbytes for a in self.cells)
        return n


def _offsets(lengths) -> np.ndarray:
    """int32 (rows + 1,): where each row's list starts in the concatenated values."""
    return np.concatenate(([0], np.cumsum(lengths))).astype(np.int32)


class ColumnBatcher:
    """Buffer :class:`FrameRecord` objects and send them in batches with ``send_columns``.

    A batch goes out when it holds ``flush_every`` records or ``flush_bytes``
    bytes, when the oldest unsent one is ``flush_seconds`` old, and at once for
    a record that came ``flush_seconds / 4`` or more after the one before.

    rr, stream   the ``rerun`` module and the ``RecordingStream``
    arrow        the :class:`~.arrow.ArrowComponents` of the recording
    n_moving     moving discs per frame (0: no ``world/particles`` is sent)
    """

    def __init__(self, rr, stream, arrow, n_moving: int, *, flush_every: int,
                 flush_bytes: int, flush_seconds: float):
        self._rr = rr
        self._stream = stream
        self._arrow = arrow
        self._n_moving = n_moving
        self.flush_every = max(1, int(flush_every))
        self.flush_bytes = int(flush_bytes)
        self.flush_seconds = float(flush_seconds)
        self._buf: list = []
        self._buf_bytes = 0
        self._pending: collections.deque = collections.deque()
        self._last_flush = self._last_frame = time.monotonic()

    def add(self, record: FrameRecord) -> None:
        """Buffer one record; send the batch if it is due."""
        self._buf.append(record)
        self._buf_bytes += record.nbytes()
        now = time.monotonic()
        # frames slower than flush_seconds/4 apart gain nothing from batching: send each at
        # once, so that a slow run's frames never sit in the buffer until the next one
        slow = now - self._last_frame >= 0.25 * self.flush_seconds
        self._last_frame = now
        if (slow or len(self._buf) >= self.flush_every or self._buf_bytes >= self.flush_bytes
                or now - self._last_flush >= self.flush_seconds):
            self.flush()

    def flush(self) -> None:
        """Send the buffered records now (``send_columns``, one call per entity).

        Interruption-safe: the batches are built first (an exception there keeps
        the records buffered) and queued; a batch leaves the queue only once sent,
        so an exception between two sends (a signal handler raising) leaves the
        rest for the next flush.  At worst one batch is sent twice, none is lost.
        """
        if self._buf:
            sends = self._build(self._buf)
            self._pending.extend(sends)
            self._buf = []
            self._buf_bytes = 0
            self._last_flush = time.monotonic()
        while self._pending:
            entity, idx, cols = self._pending[0]
            self._stream.send_columns(entity, idx, cols)
            self._pending.popleft()

    def _build(self, buf) -> list:
        """The (entity, time columns, component columns) of one batch of records."""
        rr, ar = self._rr, self._arrow
        sends = []

        def index(records):
            steps = np.array([b.step for b in records], np.int64)
            ns = np.array([b.ns for b in records], np.int64)
            return [rr.TimeColumn("step", sequence=steps),
                    rr.TimeColumn("sim_time", duration=ns.astype("timedelta64[ns]"))]

        def cat(arrays, row_shape):
            # concatenate, and give an empty batch its row shape
            return np.concatenate(arrays).reshape((-1,) + row_shape)

        idx = index(buf)
        first = buf[0]
        if self._n_moving:
            off = _offsets([len(b.pos) for b in buf])
            sends.append(("world/particles", idx, [
                ar.column("pos", ar.vec2(cat([b.pos for b in buf], (2,))), off),
                ar.column("col", ar.u32(np.concatenate([b.col for b in buf])), off)]))
        moved = [b for b in buf if b.fixed is not None]
        if moved:
            off = _offsets([len(b.fixed) for b in moved])
            sends.append(("world/fixed", index(moved), [
                ar.column("pos", ar.vec2(np.concatenate([b.fixed for b in moved])), off)]))
        if first.vec is not None:
            off = _offsets([len(b.vec) for b in buf])
            sends.append(("world/velocities", idx, [
                ar.column("origins", ar.vec2(cat([b.pos for b in buf], (2,))), off),
                ar.column("vectors", ar.vec2(cat([b.vec for b in buf], (2,))), off)]))
        if first.strips is not None:
            off = _offsets([len(b.strips) for b in buf])
            sends.append(("world/contacts", idx, [
                ar.column("strips", ar.strips(cat([b.strips for b in buf], (2, 2))), off)]))
        if first.tvec is not None:
            off = _offsets([len(b.tvec) for b in buf])
            sends.append(("world/tangential", idx, [
                ar.column("origins", ar.vec2(cat([b.tpos for b in buf], (2,))), off),
                ar.column("vectors", ar.vec2(cat([b.tvec for b in buf], (2,))), off)]))
        if first.spokes is not None:
            off = _offsets([len(b.spokes) for b in buf])
            sends.append(("world/angles", idx, [
                ar.column("strips", ar.strips(cat([b.spokes for b in buf], (2, 2))), off)]))
        if first.cells is not None:
            off = _offsets([len(b.cells[0]) for b in buf])
            sends.append(("world/cells", idx, [
                ar.column("centers", ar.vec2(cat([b.cells[0] for b in buf], (2,))), off),
                ar.column("half", ar.vec2(cat([b.cells[1] for b in buf], (2,))), off),
                ar.column("bcol", ar.u32(np.concatenate([b.cells[2] for b in buf])), off)]))
        nframes = len(buf)
        S = np.array([b.scalars for b in buf], np.float64).reshape(nframes, len(SERIES))
        unit = np.arange(nframes + 1, dtype=np.int32)
        for k, (_, path, _) in enumerate(SERIES):
            if k == WALL and first.step == 0:
                if nframes > 1:
                    sends.append((path, index(buf[1:]),
                                  [ar.column("scalar", ar.f64(S[1:, k]), unit[:-1])]))
                continue
            sends.append((path, idx, [ar.column("scalar", ar.f64(S[:, k]), unit)]))
        if first.spin is not None:
            W = np.array([b.spin for b in buf], np.float64).reshape(nframes, len(SPIN_SERIES))
            for k, (_, path, _) in enumerate(SPIN_SERIES):
                sends.append((path, idx, [ar.column("scalar", ar.f64(W[:, k]), unit)]))
        return sends


class FrameLogger:
    """Log each :class:`FrameRecord` at once, one ``rr.log`` per entity (no buffering).

    Same arguments as :class:`ColumnBatcher`, less ``rr`` and the flush limits.
    """

    def __init__(self, stream, arrow, n_moving: int):
        self._stream = stream
        self._arrow = arrow
        self._n_moving = n_moving

    def add(self, it: FrameRecord) -> None:
        stream, ar = self._stream, self._arrow
        stream.set_time("step", sequence=it.step)
        stream.set_time("sim_time", duration=np.timedelta64(it.ns, "ns"))
        if self._n_moving:
            stream.log("world/particles", [ar.batch("pos", ar.vec2(it.pos)),
                                           ar.batch("col", ar.u32(it.col))])
        if it.fixed is not None:
            stream.log("world/fixed", [ar.batch("pos", ar.vec2(it.fixed))])
        if it.vec is not None:
            stream.log("world/velocities", [ar.batch("origins", ar.vec2(it.pos)),
                                            ar.batch("vectors", ar.vec2(it.vec))])
        if it.strips is not None:
            stream.log("world/contacts", [ar.batch("strips", ar.strips(it.strips))])
        if it.tvec is not None:
            stream.log("world/tangential", [ar.batch("origins", ar.vec2(it.tpos)),
                                            ar.batch("vectors", ar.vec2(it.tvec))])
        if it.spokes is not None:
            stream.log("world/angles", [ar.batch("strips", ar.strips(it.spokes))])
        if it.cells is not None:
            c, h, col = it.cells
            stream.log("world/cells", [ar.batch("centers", ar.vec2(c)),
                                       ar.batch("half", ar.vec2(h)),
                                       ar.batch("bcol", ar.u32(col))])
        for k, ((_, path, _), value) in enumerate(zip(SERIES, it.scalars)):
            if k == WALL and it.step == 0:
                continue
            stream.log(path, [ar.batch("scalar", ar.f64([value]))])
        if it.spin is not None:
            for (_, path, _), value in zip(SPIN_SERIES, it.spin):
                stream.log(path, [ar.batch("scalar", ar.f64([value]))])

    def flush(self) -> None:
        """Nothing is held: every record was logged by :meth:`add`."""
