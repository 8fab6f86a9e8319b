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
    size      (sx, sy)       cell side lengths of radius class 0 (world units)
    level     int64 (C,)     radius class of each cell (discs are hashed per class, cells
                             sized for the class); None means all cells are class 0
    level_sizes float64 (L, 2)  cell sides of each class
    A cell's lower-left corner is origin + cells * level_sizes[level] (all classes share
    the origin); see :meth:`corners`.
    """

    cells: np.ndarray
    aliased: np.ndarray
    buckets: np.ndarray
    origin: tuple[float, float]
    size: tuple[float, float]
    level: Optional[np.ndarray] = None
    level_sizes: Optional[np.ndarray] = None

    def sizes(self) -> np.ndarray:
        """float64 (C, 2): the side lengths of every cell."""
        if self.level is None or self.level_sizes is None:
            return np.broadcast_to(np.asarray(self.size, dtype=np.float64), (len(self.cells), 2))
        return self.level_sizes[self.level]

    def corners(self) -> np.ndarray:
        """float64 (C, 2): lower-left corner of every cell."""
        return np.asarray(self.origin) + self.cells * self.sizes()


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
    images      int64 (N, 2) periodic box lengths crossed (unwrapped x = x + images * L);
                None outside a periodic box
    angles      float64 (N,) disc angles [rad] (scenes with ``friction``, else None)
    angular_velocities  float64 (N,) [rad/s, counter-clockwise] (``friction``, else None)
    rotational  sum I w^2 / 2, the part of ``kinetic`` that is spin (``friction``, else None)
    tangential  sum KT |xi|^2 / 2, the part of ``potential`` in the tangential springs
                (``friction``, else None)
    tangential_forces  (points float64 (P + Q, 2) [m], forces float64 (P + Q, 2) [N]):
                the contact point and the tangential force on the first disc of each of
                ``pairs``' P pairs, then on the disc of each of the Q contacts with a
                box wall or a segment (Simulation.static_tangential_forces) (only when
                asked for, ``friction`` only, else None)
    With friction, kinetic includes sum I w^2 / 2 and potential the tangential
    springs' sum KT |xi|^2 / 2 (docs/format.md section 7).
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
    images: Optional[np.ndarray] = None
    angles: Optional[np.ndarray] = None
    angular_velocities: Optional[np.ndarray] = None
    rotational: Optional[float] = None
    tangential: Optional[float] = None
    tangential_forces: Optional[tuple] = None
