"""Numpy arrays as Arrow arrays of Rerun's components, handed over without conversion.

Rerun accepts any object with ``as_arrow_array()`` as a component batch; giving
it ready Arrow arrays (zero-copy views of contiguous numpy data) skips its own
per-call conversion and checks, which dominate the cost of small frames.
"""
from __future__ import annotations

import numpy as np


class Raw:
    """A ready Arrow array posing as a Rerun component batch (no conversion, no copy)."""

    __slots__ = ("array",)

    def __init__(self, array):
        self.array = array

    def as_arrow_array(self):
        return self.array


class ArrowComponents:
    """Builders of the Arrow arrays the recording logs, and their component descriptors.

    ``descr[key]`` is the descriptor of: ``pos``/``col``/``rad`` Points2D positions,
    colours, radii; ``centers``/``half``/``bcol`` Boxes2D centers, half sizes,
    colours; ``strips`` LineStrips2D strips; ``origins``/``vectors`` Arrows2D;
    ``scalar`` Scalars.
    """

    def __init__(self, rr):
        import pyarrow as pa

        self._rr = rr
        self._pa = pa
        f32 = pa.field("item", pa.float32(), nullable=False)
        self._vec2_type = pa.list_(f32, 2)
        self._strip_type = pa.list_(pa.field("item", self._vec2_type, nullable=False))
        self.descr = {
            "pos": rr.Points2D.descriptor_positions(),
            "col": rr.Points2D.descriptor_colors(),
            "rad": rr.Points2D.descriptor_radii(),
            "centers": rr.Boxes2D.descriptor_centers(),
            "half": rr.Boxes2D.descriptor_half_sizes(),
            "bcol": rr.Boxes2D.descriptor_colors(),
            "strips": rr.LineStrips2D.descriptor_strips(),
            "origins": rr.Arrows2D.descriptor_origins(),
            "vectors": rr.Arrows2D.descriptor_vectors(),
            "scalar": rr.Scalars.descriptor_scalars(),
        }

    def vec2(self, a: np.ndarray):
        """(n, 2) -> FixedSizeList<float32, 2> of length n."""
        pa = self._pa
        flat = np.ascontiguousarray(a, np.float32).reshape(-1)
        return pa.FixedSizeListArray.from_arrays(pa.array(flat), type=self._vec2_type)

    def f32(self, a):
        """(n,) -> float32 array."""
        return self._pa.array(np.ascontiguousarray(a, np.float32))

    def u32(self, a):
        """(n,) -> uint32 array (packed RGBA colours)."""
        return self._pa.array(np.ascontiguousarray(a, np.uint32))

    def f64(self, a):
        """(n,) -> float64 array."""
        return self._pa.array(np.ascontiguousarray(a, np.float64))

    def strips(self, segs: np.ndarray):
        """(P, 2, 2) segments -> List<FixedSizeList<float32, 2>>: one 2-point strip each."""
        pa = self._pa
        pts = self.vec2(segs.reshape(-1, 2))
        offs = pa.array(np.arange(0, 2 * len(segs) + 1, 2, dtype=np.int32))
        return pa.ListArray.from_arrays(offs, pts, type=self._strip_type)

    def batch(self, key: str, array):
        """An Arrow array as the component batch of ``descr[key]`` (for ``rr.log``)."""
        return self._rr.DescribedComponentBatch(Raw(array), self.descr[key])

    def column(self, key: str, array, offsets: np.ndarray):
        """An Arrow array as the component column of ``descr[key]`` (for ``send_columns``);
        ``offsets`` int32 (rows + 1,) cut it into one list per row."""
        return self._rr.ComponentColumn(self.descr[key], Raw(array), offsets=offsets)
