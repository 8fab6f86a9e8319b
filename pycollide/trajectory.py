"""Trajectory files: HDF5 following H5MD 1.1 (SPEC section 4).

Layout (float64, 2-D, frames along the first axis; frame 0 is the initial state)::

    /h5md                      version = [1, 1]; author, creator groups
    /particles/all/box         dimension = 2, boundary = periodic|none; edges (periodic)
    /particles/all/position/   value [frames, N, 2], step [frames], time [frames]
    /particles/all/velocity/   value [frames, N, 2], step, time (hard links to position's)
    /particles/all/mass        [N]      (time-independent)
    /particles/all/radius      [N]      (pycollide extension)
    /particles/all/fixed       [N] int8 (pycollide extension)
    /observables/{kinetic_energy, potential_energy, total_energy, contacts}/{value, step, time}
    /parameters/pycollide      attributes: dt, integrator, contact, walls, periodic, gravity

The file is opened in HDF5's single-writer/multiple-reader (SWMR) mode and
flushed after every frame, so a run that stops early -- Ctrl-C, SIGTERM, an
instability, even a hard kill -- leaves a readable file holding every frame
completed.
"""
from __future__ import annotations

import os
from typing import Optional

import h5py
import numpy as np

from ._version import __version__
from .frames import Frame
from .scene import Scene

OBSERVABLES = ("kinetic_energy", "potential_energy", "total_energy", "contacts")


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

    def __init__(self, path: str, scene: Scene, overwrite: bool = False):
        self.path = os.fspath(path)
        self.n = scene.n
        self.frames = 0
        self._file = h5py.File(self.path, "w" if overwrite else "x", libver="latest")
        try:
            self._create(scene)
            self._file.swmr_mode = True
        except BaseException:
            self._file.close()
            raise

    def _create(self, scene: Scene) -> None:
        f = self._file
        n = self.n
        h5md = f.create_group("h5md")
        h5md.attrs["version"] = np.array([1, 1], dtype=np.int32)
        h5md.create_group("author").attrs["name"] = os.environ.get("USER", "pycollide user")
        creator = h5md.create_group("creator")
        creator.attrs["name"] = "pycollide"
        creator.attrs["version"] = __version__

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
        part.create_dataset("radius", data=scene.radii)
        part.create_dataset("fixed", data=scene.fixed.astype(np.int8))

        # ~1 MiB chunks of whole frames
        frames_per_chunk = int(max(1, min(1024, (1 << 20) // max(16 * n, 1))))
        self._pos = self._time_series(part, "position", (n, 2), np.float64, frames_per_chunk)
        self._vel = self._time_series(part, "velocity", (n, 2), np.float64, frames_per_chunk,
                                      share=part["position"])
        obs = f.create_group("observables")
        self._obs = {}
        for name in OBSERVABLES:
            dtype = np.int64 if name == "contacts" else np.float64
            self._obs[name] = self._time_series(obs, name, (), dtype, 1024, share=part["position"])

        par = f.create_group("parameters/pycollide")
        par.attrs["dt"] = scene.dt
        par.attrs["integrator"] = scene.integrator
        par.attrs["steps"] = scene.steps
        for name in ("contact", "walls", "periodic", "gravity"):
            value = getattr(scene, name)
            if value is not None:
                par.attrs[name] = np.array(tuple(value), dtype=np.float64)

    @staticmethod
    def _time_series(parent, name, shape, dtype, frames_per_chunk, share=None):
        g = parent.create_group(name)
        g.create_dataset("value", shape=(0,) + shape, maxshape=(None,) + shape, dtype=dtype,
                         chunks=(frames_per_chunk,) + shape)
        if share is None:
            g.create_dataset("step", shape=(0,), maxshape=(None,), dtype=np.int64, chunks=(1024,))
            g.create_dataset("time", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(1024,))
        else:
            # H5MD allows step/time to be hard links to another element's
            g["step"] = share["step"]
            g["time"] = share["time"]
        return g

    def log_frame(self, frame: Frame) -> None:
        k = self.frames
        step_ds, time_ds = self._pos["step"], self._pos["time"]
        for grp, data in ((self._pos, frame.positions), (self._vel, frame.velocities)):
            ds = grp["value"]
            ds.resize(k + 1, axis=0)
            ds[k] = data
        values = {"kinetic_energy": frame.kinetic, "potential_energy": frame.potential,
                  "total_energy": frame.total, "contacts": frame.contacts}
        for name, value in values.items():
            ds = self._obs[name]["value"]
            ds.resize(k + 1, axis=0)
            ds[k] = value
        step_ds.resize(k + 1, axis=0)
        step_ds[k] = frame.step
        time_ds.resize(k + 1, axis=0)
        time_ds[k] = frame.time
        self.frames = k + 1
        self._file.flush()

    def close(self) -> None:
        if self._file is not None and self._file.id.valid:
            self._file.flush()
            self._file.close()
        self._file = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def read_trajectory(path: str) -> dict:
    """Read a pycollide H5MD file into numpy arrays.

    Returns dict with position, velocity ([frames, N, 2]), step, time ([frames]),
    mass, radius, fixed ([N]) and the observables ([frames]).  Frames are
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
        for name in OBSERVABLES:
            out[name] = f[f"observables/{name}/value"][:nframes]
        return out
