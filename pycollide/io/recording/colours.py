"""How a recording looks: the speed colour scale and the fixed colours and line widths.

Colours are RGBA8 tuples (0-255) or, where an array is logged, packed uint32
``0xRRGGBBAA`` (Rerun's Color component).
"""
from __future__ import annotations

import math

import numpy as np

from ..box import scene_extent

# the speed scale, evenly spaced from speed 0 to v_ref: blue - sky - green - yellow - amber - red.
# Every stop is bright, so slow discs stay visible on the viewer's black background (the usual
# perceptual maps, viridis & co., start near black).
SPEED_STOPS = ("4060e0", "30a0f0", "30d0a0", "a0e040", "ffc020", "ff4020")
SPEED_LUT_SIZE = 256

WALL_COLOR = (230, 230, 230, 255)
PERIODIC_COLOR = (60, 190, 190, 255)
FIXED_COLOR = (140, 140, 140, 255)
CELL_COLOR = (90, 110, 140, 255)
ALIASED_CELL_COLOR = (255, 40, 40, 255)
CONTACT_COLOR = (255, 255, 255, 255)
ARROW_COLOR = (255, 96, 208, 255)
# the radius line that shows a disc's angle (friction): dark, over the disc's speed colour
SPOKE_COLOR = (16, 16, 24, 255)
# the tangential-force arrows (overlay tangential): amber, apart from the pink velocities
TANGENT_COLOR = (255, 200, 40, 255)
# the time series' lines, by the Frame field they plot
SERIES_COLORS = {"kinetic": (230, 80, 80, 255), "potential": (80, 140, 240, 255),
                 "total": (240, 240, 240, 255), "contacts": (240, 200, 60, 255),
                 "max_overlap": (240, 120, 200, 255), "wall_per_step": (120, 220, 120, 255),
                 "rotational": (250, 160, 60, 255), "tangential": (150, 110, 240, 255)}


def ui_points(points: float) -> float:
    """A line radius in UI points (Rerun: negative radii are UI points, positive world units)."""
    return -abs(float(points))


def rgba32(rgba) -> int:
    """``(r, g, b, a)``, each 0-255 -> packed ``0xRRGGBBAA``."""
    r, g, b, a = (int(c) for c in rgba)
    return (r << 24) | (g << 16) | (b << 8) | a


# uint32 (2,): a cell's colour indexed by its CellInfo.aliased flag (False: alone in its bucket)
CELL_RGBA = np.array([rgba32(CELL_COLOR), rgba32(ALIASED_CELL_COLOR)], np.uint32)


def speed_lut(n: int = SPEED_LUT_SIZE) -> np.ndarray:
    """The speed colour scale as ``n`` packed RGBA uint32 (index 0: speed 0, n-1: v_ref)."""
    stops = np.array([[int(h[i:i + 2], 16) for i in (0, 2, 4)] for h in SPEED_STOPS], float)
    x = np.linspace(0.0, 1.0, len(stops))
    t = np.linspace(0.0, 1.0, n)
    rgb = np.stack([np.interp(t, x, stops[:, c]) for c in range(3)], axis=1)
    rgb = np.rint(rgb).astype(np.uint32)
    return (rgb[:, 0] << 24) | (rgb[:, 1] << 16) | (rgb[:, 2] << 8) | np.uint32(255)


def reference_speed(scene) -> float:
    """``v_ref`` of the colour scale, world units per second (see :mod:`pycollide.io.recording`).

    ``max(2 * v_rms(0), sqrt(2 * |g| * h))`` from the scene's initial state; 1 when both are 0.
    """
    moving = ~scene.fixed
    v_rms = 0.0
    if moving.any():
        v2 = np.einsum("ij,ij->i", scene.velocities[moving], scene.velocities[moving])
        v_rms = float(np.sqrt(v2.mean()))
    v_fall = 0.0
    if scene.gravity is not None:
        g = np.asarray(scene.gravity, float)
        gn = float(np.hypot(*g))
        if gn > 0:
            lo, hi = scene_extent(scene)
            ext = np.asarray(hi) - np.asarray(lo)
            h = float(abs(g[0]) / gn * ext[0] + abs(g[1]) / gn * ext[1])
            v_fall = math.sqrt(2.0 * gn * h)
    v_ref = max(2.0 * v_rms, v_fall)
    return v_ref if np.isfinite(v_ref) and v_ref > 0 else 1.0


class SpeedColours:
    """The fixed speed scale of one recording: velocities -> packed RGBA.

    v_ref   speed (world units per second) that gets the last colour; faster is clamped to it
    """

    def __init__(self, v_ref: float):
        self.v_ref = float(v_ref)
        self._lut = speed_lut()
        self._scale = (SPEED_LUT_SIZE - 1) / self.v_ref

    def __call__(self, v: np.ndarray) -> np.ndarray:
        """float64 (n, 2) velocities -> uint32 (n,): lut[min(255, floor(|v| * 255 / v_ref))]."""
        x, y = v[:, 0], v[:, 1]
        s = x * x
        s += y * y
        np.sqrt(s, out=s)
        s *= self._scale
        np.fmin(s, SPEED_LUT_SIZE - 1.0, out=s)          # NaN -> the last colour as well
        return self._lut.take(s.astype(np.int32))
