"""Trajectory files in GSD, HOOMD-blue's format (``gsd.hoomd``; docs/format.md section 4b).

OVITO, freud, HOOMD-blue and MDAnalysis read these files.  One GSD frame per
written :class:`~pycollide.frames.Frame` (the same ``--every`` as H5MD; frame 0
is the initial state):

    configuration/step        the step
    configuration/dimensions  2
    configuration/box         [Lx, Ly, 1, 0, 0, 0]      (frame 0 only, see below)
    particles/N, types        N; ['mobile', 'fixed']    (frame 0 only)
    particles/typeid          0 mobile, 1 fixed          (frame 0 only)
    particles/mass, diameter  m, 2 r                     (frame 0 only)
    particles/position        float32 (N, 3): world position - origin, z = 0
    particles/velocity        float32 (N, 3), z = 0
    particles/image           int32 (N, 3), periodic box only: box lengths crossed
                              (unwrapped = position + image * L), z = 0
    particles/orientation     float32 (N, 4), ``friction`` only: the unit quaternion
                              (cos(theta/2), 0, 0, sin(theta/2)) of a turn theta about z
    particles/angmom          float32 (N, 4), ``friction`` only: HOOMD's angular momentum
                              quaternion P = 2 q x (0, S), S the body-frame angular momentum
                              (0, 0, I omega): P = (-2 I omega sin(theta/2), 0, 0,
                              2 I omega cos(theta/2))
    particles/moment_inertia  float32 (N, 3), ``friction`` only: (0, 0, m r^2 / 2), the
                              principal moments; only z, as a 2-D disc turns about z only
                              (frame 0 only)
    log/pycollide/origin      float64 (2,): the world position of the box centre
                              (frame 0 only; readers fall back to frame 0)
    log/pycollide/dt          float64 (1,) (frame 0 only)
    log/pycollide/periodic    int8 (1,): 1 in a periodic box (frame 0 only)
    log/pycollide/time        float64 (1,) per frame: step * dt
    log/pycollide/kinetic_energy, potential_energy, total_energy  float64 (1,) per frame
    log/pycollide/contacts    int64 (1,) per frame
    log/pycollide/rotational_energy, tangential_energy  float64 (1,) per frame
                              (``friction`` only): the parts of kinetic and potential energy
                              in the spin and in the tangential springs
    log/pycollide/angle       float64 (N,) per frame (``friction`` only): the unwrapped
                              angle theta [rad] (the orientation's float32 quaternion
                              holds theta only modulo 2 pi, and coarsely)

GSD boxes are centred on the origin, so positions are written relative to
the box centre ``log/pycollide/origin``: world = position[:, :2] + origin.
The box: the periodic box; with walls, the walled box, each open (infinite)
side taken from the open-space rule; in open space the bounding box of the
initial discs (centres +- radii) grown by half its larger side on every side
(a box for the viewers only: nothing is wrapped, discs may leave it).
Fields that equal frame 0's are not repeated (gsd.hoomd's own rule), so the
time-independent ones are stored once.  Positions and velocities are single
precision (the HOOMD schema's float32); H5MD keeps float64.

Frames are flushed to disk at least every second and on :meth:`close`.
"""
from __future__ import annotations

import time
from typing import Optional

import numpy as np

from ..frames import Frame
from ..scene import Scene
from .box import clamp_to_walls
from .output import OutputError, TrajectoryFile

TYPES = ["mobile", "fixed"]
LOG = "pycollide/"


def gsd_box(scene: Scene):
    """``(origin, (Lx, Ly))``: the centre (world units) and sides of the box written.

    See the module docstring: the periodic box, the walled box (open sides from
    the open rule), or the bounding box of the initial discs and the segment
    walls' ends, grown by half its larger side.
    """
    if scene.periodic is not None:
        b = scene.periodic
        lo, hi = np.array([b.xmin, b.ymin], float), np.array([b.xmax, b.ymax], float)
    else:
        if scene.n:
            r = scene.radii[:, None]
            lo = (scene.positions - r).min(axis=0).astype(float)
            hi = (scene.positions + r).max(axis=0).astype(float)
        else:
            lo, hi = np.zeros(2), np.ones(2)
        if scene.segments is not None:
            ends = scene.segments[:, :4].reshape(-1, 2)
            lo = np.minimum(lo, ends.min(axis=0)) if scene.n else ends.min(axis=0)
            hi = np.maximum(hi, ends.max(axis=0)) if scene.n else ends.max(axis=0)
        m = 0.5 * max(float((hi - lo).max()), 1.0 if scene.n == 0 else 1e-12)
        lo, hi = (np.array(v) for v in clamp_to_walls(lo - m, hi + m, scene.walls))
    origin = 0.5 * (lo + hi)
    return origin, hi - lo


class GSDWriter(TrajectoryFile):
    """Appends :class:`~pycollide.frames.Frame` s to a GSD (HOOMD schema) file.

    The same interface as :class:`~pycollide.io.trajectory.TrajectoryWriter`:
    ``GSDWriter(path, scene, overwrite=False)``, :meth:`log_frame`, :meth:`close`.

    >>> import pycollide as pc, tempfile, os, gsd.hoomd
    >>> scene = pc.Scene(positions=[[0, 0]], velocities=[[1, 0]], masses=[1], radii=[0.5],
    ...                  dt=0.1, steps=3)
    >>> path = os.path.join(tempfile.mkdtemp(), "t.gsd")
    >>> with GSDWriter(path, scene) as w:
    ...     _ = pc.Simulation(scene, threads=1).run(3, writers=[w])
    >>> with gsd.hoomd.open(path) as t:
    ...     len(t), int(t[3].configuration.step)
    (4, 3)
    """

    def __init__(self, path: str, scene: Scene, overwrite: bool = False,
                 name: Optional[str] = None):
        import gsd.hoomd

        super().__init__(path, name)
        self.n = scene.n
        self.origin, self.lengths = gsd_box(scene)
        self._periodic = scene.periodic is not None
        self._spin = scene.friction is not None
        # HOOMD's principal moments of a disc spinning about z: (0, 0, m r^2 / 2)
        self._inertia = 0.5 * scene.masses * scene.radii ** 2
        self._scene = scene
        self._last_flush = time.monotonic()
        self._file = gsd.hoomd.open(self.path, "w" if overwrite else "x")

    def _fail_on(self, err: BaseException) -> OutputError:
        """The writer's one error (TrajectoryFile._fail) from what gsd raised."""
        return self._fail(getattr(err, "strerror", None) or str(err) or type(err).__name__)

    def _frame(self, fr: Frame):
        import gsd.hoomd

        n = self.n
        g = gsd.hoomd.Frame()
        g.configuration.step = int(fr.step)
        g.configuration.dimensions = 2
        # float32 as stored: gsd.hoomd skips what equals frame 0
        g.configuration.box = np.array([self.lengths[0], self.lengths[1], 1, 0, 0, 0], np.float32)
        p = g.particles
        p.N = n
        p.types = list(TYPES)
        p.typeid = self._scene.fixed.astype(np.uint32)
        p.mass = self._scene.masses.astype(np.float32)
        p.diameter = (2.0 * self._scene.radii).astype(np.float32)
        pos = np.zeros((n, 3), np.float64)
        pos[:, :2] = np.asarray(fr.positions) - self.origin
        p.position = pos.astype(np.float32)
        vel = np.zeros((n, 3), np.float32)
        vel[:, :2] = fr.velocities
        p.velocity = vel
        if self._periodic and fr.images is not None:
            img = np.zeros((n, 3), np.int32)
            img[:, :2] = fr.images
            p.image = img
        g.log[LOG + "time"] = np.array([fr.time], np.float64)
        g.log[LOG + "kinetic_energy"] = np.array([fr.kinetic], np.float64)
        g.log[LOG + "potential_energy"] = np.array([fr.potential], np.float64)
        g.log[LOG + "total_energy"] = np.array([fr.total], np.float64)
        g.log[LOG + "contacts"] = np.array([fr.contacts], np.int64)
        if self._spin:
            self._spin_fields(g, fr)
        if self.frames == 0:
            g.log[LOG + "origin"] = np.asarray(self.origin, np.float64)
            g.log[LOG + "dt"] = np.array([self._scene.dt], np.float64)
            g.log[LOG + "periodic"] = np.array([int(self._periodic)], np.int8)
        return g

    def _spin_fields(self, g, fr: Frame) -> None:
        """orientation, angmom, moment_inertia and the spin logs of a frame with friction."""
        if fr.angles is None or fr.angular_velocities is None or fr.rotational is None:
            raise ValueError(f"frame {fr.step}: the scene has friction, the frame lacks its "
                             "angles, angular velocities or spin energies")
        half = 0.5 * np.asarray(fr.angles, np.float64)
        c, s = np.cos(half), np.sin(half)
        q = np.zeros((self.n, 4), np.float64)
        q[:, 0], q[:, 3] = c, s
        g.particles.orientation = q.astype(np.float32)
        # P = 2 q x (0, 0, 0, L): q = (c, 0, 0, s) gives (-2 L s, 0, 0, 2 L c)
        L = self._inertia * np.asarray(fr.angular_velocities, np.float64)
        p = np.zeros((self.n, 4), np.float64)
        p[:, 0], p[:, 3] = -2.0 * L * s, 2.0 * L * c
        g.particles.angmom = p.astype(np.float32)
        inertia = np.zeros((self.n, 3), np.float32)
        inertia[:, 2] = self._inertia
        g.particles.moment_inertia = inertia
        g.log[LOG + "rotational_energy"] = np.array([fr.rotational], np.float64)
        g.log[LOG + "tangential_energy"] = np.array([fr.tangential], np.float64)
        g.log[LOG + "angle"] = np.asarray(fr.angles, np.float64).copy()

    def log_frame(self, frame: Frame) -> None:
        """Append one frame (flushed to disk at least every second)."""
        if self.error is not None:
            raise self.error
        if self._file is None:
            raise RuntimeError("GSDWriter.log_frame after close()")
        try:
            self._file.append(self._frame(frame))
        except (OSError, RuntimeError) as e:
            raise self._fail_on(e) from None
        self.frames += 1
        now = time.monotonic()
        if now - self._last_flush >= 1.0:
            self.flush()

    def flush(self) -> None:
        """Write the frames appended so far to disk (OutputError on a write error)."""
        if self._file is not None and self.error is None:
            try:
                self._file.flush()
            except (OSError, RuntimeError) as e:
                raise self._fail_on(e) from None
            self._last_flush = time.monotonic()

    def close(self) -> None:
        """Flush and close; safe to call twice.  Raises the writer's OutputError, if any,
        once the file is closed."""
        if self._file is not None:
            f, self._file = self._file, None
            try:
                f.close()
            except (OSError, RuntimeError) as e:
                if self.error is None:
                    self._fail_on(e)
        if self.error is not None:
            raise self.error


def read_gsd(path: str) -> dict:
    """Read a pycollide GSD file into numpy arrays in world coordinates.

    Returns the keys of :func:`~pycollide.io.trajectory.read_trajectory` that GSD
    holds: step, time, position (float64, origin added back), velocity
    ([frames, N, 2]), image (periodic), mass, radius, fixed and the four
    observables; plus origin and box ((Lx, Ly)).  A file of a scene with
    ``friction`` also gives angle (float64 [frames, N]: the unwrapped angle logged
    in float64), angular_velocity (float64 [frames, N]: omega = S_z / I from
    angmom, so float32's precision), rotational_energy and tangential_energy
    ([frames]).  A file without frames is a ValueError.
    """
    import gsd.hoomd

    with gsd.hoomd.open(path, "r") as t:
        frames = list(t)
    if not frames:
        raise ValueError(f"{path}: the GSD file holds no frames")
    f0 = frames[0]
    origin = np.asarray(f0.log[LOG + "origin"], np.float64)
    out = {
        "step": np.array([f.configuration.step for f in frames], np.int64),
        "time": np.array([f.log[LOG + "time"][0] for f in frames], np.float64),
        "position": np.stack([f.particles.position[:, :2].astype(np.float64) + origin
                              for f in frames]),
        "velocity": np.stack([f.particles.velocity[:, :2].astype(np.float64) for f in frames]),
        "mass": np.asarray(f0.particles.mass, np.float64),
        "radius": np.asarray(f0.particles.diameter, np.float64) / 2,
        "fixed": np.asarray(f0.particles.typeid) == 1,
        "origin": origin,
        "box": np.asarray(f0.configuration.box[:2], np.float64),
    }
    for name in ("kinetic_energy", "potential_energy", "total_energy", "contacts"):
        out[name] = np.array([f.log[LOG + name][0] for f in frames])
    if int(f0.log[LOG + "periodic"][0]):
        out["image"] = np.stack([f.particles.image[:, :2].astype(np.int64) for f in frames])
    if LOG + "angle" in f0.log:
        out["angle"] = np.stack([np.asarray(f.log[LOG + "angle"], np.float64) for f in frames])
        inertia = np.asarray(f0.particles.moment_inertia, np.float64)[:, 2]
        out["angular_velocity"] = np.stack([_omega(f.particles.orientation,
                                                   f.particles.angmom, inertia)
                                            for f in frames])
        for name in ("rotational_energy", "tangential_energy"):
            out[name] = np.array([f.log[LOG + name][0] for f in frames])
    return out


def _omega(q: np.ndarray, p: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """float64 (N,): omega = S_z / I from HOOMD's quaternions, S = im(q* x P) / 2
    (q, P float32 (N, 4); for a turn about z S_z = (q_w P_z - q_z P_w) / 2)."""
    q = np.asarray(q, np.float64)
    p = np.asarray(p, np.float64)
    s_z = 0.5 * (q[:, 0] * p[:, 3] - q[:, 3] * p[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(inertia > 0, s_z / np.where(inertia > 0, inertia, 1.0), 0.0)
