"""What the stepping loop hands to its writers (trajectory, recording) per written frame."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np


@dataclass
class CellInfo:
    """The spatial hash the kernel used for the current neighbour structure.

    cells     int64 (C, 2)   integer cell coordinates (cx, cy) of every occupied cell
    aliased   bool  (C,)     True where the cell shares its hash bucket with another occupied cell
    buckets   int64 (C,)     the bucket index of each cell
    origin    (ox, oy)       world position of the corner of cell (0, 0)
    size      (sx, sy)       cell side lengths (world units); a cell's lower-left corner is
                             origin + cells * size
    """

    cells: np.ndarray
    aliased: np.ndarray
    buckets: np.ndarray
    origin: tuple[float, float]
    size: tuple[float, float]


@dataclass
class Frame:
    """One written frame: the state at the *end* of ``step`` (frame 0 is the initial state).

    positions   float64 (N, 2)   world units, wrapped into a periodic box when there is one
    velocities  float64 (N, 2)
    kinetic, potential, total   energies (sum m v^2/2, sum K delta^2/2 + walls, - sum m g.x)
    contacts    number of touching particle pairs (delta > 0)
    max_overlap largest delta over particle pairs and walls (0 when none)
    wall_per_step  mean wall-clock seconds per step since the previous frame (0 for frame 0)
    pairs       int64 (P, 2) touching pairs i < j (only when asked for, else None)
    cells       CellInfo (only when asked for, else None)
    """

    step: int
    time: float
    positions: np.ndarray
    velocities: np.ndarray
    kinetic: float
    potential: float
    total: float
    contacts: int
    max_overlap: float
    wall_per_step: float = 0.0
    pairs: Optional[np.ndarray] = None
    cells: Optional[CellInfo] = None
