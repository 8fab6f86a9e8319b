"""Trajectory files: HDF5 following H5MD 1.1 (docs/format.md section 4).

Layout (float64, 2-D, frames along the first axis; frame 0 is the initial state)::

    /h5md                      version = [1, 1]; author (name), creator (name, version):
                               fixed-length strings (ASCII, UTF-8 where needed)
    /particles/all/box         dimension = 2, boundary = periodic|none; edges (periodic);
                               pycollide_origin (periodic): the lower-left corner
    /particles/all/position/   value [frames, N, 2], step [frames], time [frames]
    /particles/all/velocity/   value [frames, N, 2], step, time (hard links to position's)
    /particles/all/image/      value [frames, N, 2] int64 (periodic box only): box lengths
                               crossed, unwrapped position = position + image * edges
    /particles/all/mass        [N]      (time-independent)
    /particles/all/species     [N] int32: 0 mobile, 1 fixed (time-independent)
    /particles/all/radius      [N]      (pycollide extension)
    /particles/all/fixed       [N] int8 (pycollide extension)
    /observables/{kinetic_energy, potential_energy, total_energy, contacts}/{value, step, time}
    /parameters/pycollide      attributes: dt, integrator, steps, contact, walls, periodic,
                               gravity, units = "scene" (no element has a unit attribute: the
                               numbers are in the scene's own consistent units)

The author is ``author=`` if given, else the environment variable
``PYCOLLIDE_AUTHOR``, else the login name (``getpass.getuser()``).

The file is opened in HDF5's single-writer/multiple-reader (SWMR) mode.
Frames are written in blocks (at most ~1 s or 8 MiB apart) and the file is
flushed after each block; ``close()`` -- which the command line runs on
Ctrl-C, SIGTERM and instabilities -- writes the rest, so a run that stops
early leaves a readable file holding every frame completed.  A hard kill
(SIGKILL, power loss) still leaves a readable file, missing at most the last
second of frames.
"""
from __future__ import annotations

import getpass
import os
import time

import h5py
import numpy as np

from .._version import __version__
from ..frames import Frame
from ..scene import Scene

OBSERVABLES = ("kinetic_energy", "potential_energy", "total_energy", "contacts")


def default_author() -> str:
    """``PYCOLLIDE_AUTHOR``, else the login name, else ``"pycollide user"``."""
    name = os.environ.get("PYCOLLIDE_AUTHOR", "").strip()
    if name:
        return name
    try:
        return getpass.getuser() or "pycollide user"
    except Exception:  # noqa: BLE001 - no login name (a container without passwd entry)
        return "pycollide user"


def fixed_string(text: str) -> np.ndarray:
    """A scalar fixed-length HDF5 string (H5MD 1.1): ASCII when it is, else UTF-8."""
    raw = str(text).encode("utf-8")
    try:
        raw.decode("ascii")
        return np.array(raw, dtype=f"S{max(1, len(raw))}")
    except UnicodeDecodeError:
        return np.array(raw, dtype=h5py.string_dtype("utf-8", max(1, len(raw))))


class TrajectoryWriter:
    """Appends :class:`~pycollide.frames.Frame` s to an H5MD file.

    >>> import pycollide as pc, tempfile, os
    >>> scene = pc.Scene(positions=[[0, 0]], velocities=[[1, 0]], masses=[1], radii=[0.5],
    ...                  dt=0.1, steps=3)
    >>> path = os.path.join(tempfile.mkdtemp(), "t.h5")
    >>> sim = pc.Simulation(scene, threads=1)
    >>> with TrajectoryWriter(path, scene) as w:
    ...     _ = sim.run(3, writers=[w])
    >>> read_trajectory(path)["position"].shape
    (4, 1, 2)
    """

    def __init__(self, path: str, scene: Scene, overwrite: bool = False,
                 author: "str | None" = None):
        self.author = default_author() if author is None else str(author)
        self.path = os.fspath(path)
        self.n = scene.n
        self.frames = 0
        self._buf = []
        self._buf_bytes = 0
        self._last_flush = time.monotonic()
        self._file = h5py.File(self.path, "w" if overwrite else "x", libver="latest")
        try:
            self._create(scene)
            self._file.swmr_mode = True
        except BaseException:
            # nothing half-written: a file we could not set up is removed
            self._file.close()
            self._file = None
            try:
                os.remove(self.path)
            except OSError:
                pass
            raise

    def _create(self, scene: Scene) -> None:
        f = self._file
        n = self.n
        h5md = f.create_group("h5md")
        h5md.attrs["version"] = np.array([1, 1], dtype=np.int32)
        h5md.create_group("author").attrs["name"] = fixed_string(self.author)
        creator = h5md.create_group("creator")
        creator.attrs["name"] = fixed_string("pycollide")
        creator.attrs["version"] = fixed_string(__version__)

        part = f.create_group("particles/all")
        box = part.create_group("box")
        box.attrs["dimension"] = np.int32(2)
        if scene.periodic is not None:
            box.attrs["boundary"] = np.array([b"periodic", b"periodic"])
            box.create_dataset("edges", data=np.array(scene.periodic.lengths, dtype=np.float64))
            box.attrs["pycollide_origin"] = np.array(scene.periodic[:2], dtype=np.float64)
        else:
            box.attrs["boundary"] = np.array([b"none", b"none"])
        part.create_dataset("mass", data=scene.masses)
        # H5MD's species (znh5md, ASE): 0 mobile, 1 fixed
        part.create_dataset("species", data=scene.fixed.astype(np.int32))
        part.create_dataset("radius", data=scene.radii)
        part.create_dataset("fixed", data=scene.fixed.astype(np.int8))

        # ~1 MiB chunks of whole frames
        frames_per_chunk = int(max(1, min(1024, (1 << 20) // max(16 * n, 1))))
        self._pos = self._time_series(part, "position", (n, 2), np.float64, frames_per_chunk)
        self._vel = self._time_series(part, "velocity", (n, 2), np.float64, frames_per_chunk,
                                      share=part["position"])
        # H5MD's image: box lengths crossed, so unwrapped positions (and the
        # gravity energy) can be recomputed from the file
        self._img = (self._time_series(part, "image", (n, 2), np.int64, frames_per_chunk,
                                       share=part["position"])
                     if scene.periodic is not None else None)
        obs = f.create_group("observables")
        self._obs = {}
        for name in OBSERVABLES:
            dtype = np.int64 if name == "contacts" else np.float64
            self._obs[name] = self._time_series(obs, name, (), dtype, 1024, share=part["position"])

        par = f.create_group("parameters/pycollide")
        par.attrs["dt"] = scene.dt
        par.attrs["integrator"] = scene.integrator
        # units: the scene's own (consistent) units; no element carries a unit attribute
        par.attrs["units"] = "scene"
        par.attrs["steps"] = scene.steps
        for name in ("contact", "walls", "periodic", "gravity"):
            value = getattr(scene, name)
            if value is not None:
                par.attrs[name] = np.array(tuple(value), dtype=np.float64)

    @staticmethod
    def _time_series(parent, name, shape, dtype, frames_per_chunk, share=None):
        g = parent.create_group(name)
        # HDF5 chunks must have every side >= 1 (a scene may have 0 particles)
        chunks = (frames_per_chunk,) + tuple(max(1, d) for d in shape)
        maxshape = (None,) + tuple(d if d > 0 else None for d in shape)
        g.create_dataset("value", shape=(0,) + shape, maxshape=maxshape, dtype=dtype,
                         chunks=chunks)
        if share is None:
            g.create_dataset("step", shape=(0,), maxshape=(None,), dtype=np.int64, chunks=(1024,))
            g.create_dataset("time", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(1024,))
        else:
            # H5MD allows step/time to be hard links to another element's
            g["step"] = share["step"]
            g["time"] = share["time"]
        return g

    def log_frame(self, frame: Frame) -> None:
        """Queue one frame; frames go to disk in blocks (<= ~1 s or 8 MiB apart)."""
        self._buf.append(frame)
        self._buf_bytes += frame.positions.nbytes + frame.velocities.nbytes
        now = time.monotonic()
        if self._buf_bytes >= (8 << 20) or now - self._last_flush >= 1.0 or len(self._buf) >= 4096:
            self.flush()

    def flush(self) -> None:
        """Write the queued frames and flush the file (readable by SWMR readers)."""
        if not self._buf:
            return
        k, m = self.frames, len(self._buf)
        # the queue is emptied only once the frames are on disk: a signal in the
        # middle of the writes leaves them queued, and close() writes them again
        # into the same slots
        frames = self._buf
        series = [(self._pos, "positions"), (self._vel, "velocities")]
        if self._img is not None:
            series.append((self._img, "images"))
        for grp, attr in series:
            ds = grp["value"]
            ds.resize(k + m, axis=0)
            ds[k:k + m] = np.stack([getattr(fr, attr) for fr in frames])
        for name, attr in (("kinetic_energy", "kinetic"), ("potential_energy", "potential"),
                           ("total_energy", "total"), ("contacts", "contacts")):
            ds = self._obs[name]["value"]
            ds.resize(k + m, axis=0)
            ds[k:k + m] = [getattr(fr, attr) for fr in frames]
        # step and time last: a reader counts frames by the step dataset
        for name, attr in (("time", "time"), ("step", "step")):
            ds = self._pos[name]
            ds.resize(k + m, axis=0)
            ds[k:k + m] = [getattr(fr, attr) for fr in frames]
        self.frames = k + m
        self._buf, self._buf_bytes = [], 0
        self._file.flush()
        self._last_flush = time.monotonic()

    def close(self) -> None:
        """Write what is queued and close; safe to call twice."""
        if self._file is not None and self._file.id.valid:
            try:
                self.flush()
            finally:
                self._file.close()
        self._file = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def read_trajectory(path: str) -> dict:
    """Read a pycollide H5MD file into numpy arrays.

    Returns dict with position, velocity ([frames, N, 2]), step, time ([frames]),
    mass, radius, fixed, species ([N]; species only in files that have it), the
    observables ([frames]) and image ([frames, N, 2], periodic box only).  Frames are
    counted by the step dataset, which is written last for each frame.
    """
    with h5py.File(path, "r", libver="latest", swmr=True) as f:
        pos = f["particles/all/position"]
        nframes = len(pos["step"])
        out = {
            "step": pos["step"][:nframes],
            "time": pos["time"][:nframes],
            "position": pos["value"][:nframes],
            "velocity": f["particles/all/velocity/value"][:nframes],
            "mass": f["particles/all/mass"][()],
            "radius": f["particles/all/radius"][()],
            "fixed": f["particles/all/fixed"][()].astype(bool),
        }
        if "species" in f["particles/all"]:
            out["species"] = f["particles/all/species"][()]
        for name in OBSERVABLES:
            out[name] = f[f"observables/{name}/value"][:nframes]
        if "image" in f["particles/all"]:
            out["image"] = f["particles/all/image/value"][:nframes]
        return out
