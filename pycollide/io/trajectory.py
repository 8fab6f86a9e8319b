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
    /particles/all/angle/      value [frames, N] (``friction`` only): the disc angle [rad],
                               counter-clockwise, unwrapped (continuous, not reduced
                               to [-pi, pi)), 0 at the start; step, time linked
    /particles/all/angular_velocity/  value [frames, N] (``friction`` only) [rad/s]
    /particles/all/mass        [N]      (time-independent)
    /particles/all/species     [N] int32: 0 mobile, 1 fixed (time-independent)
    /particles/all/radius      [N]      (pycollide extension)
    /particles/all/fixed       [N] int8 (pycollide extension)
    /observables/{kinetic_energy, potential_energy, total_energy, contacts}/{value, step, time}
    /observables/{rotational_energy, tangential_energy}/{value, step, time}  (``friction``
                               only): the spin's part of kinetic_energy, sum I w^2 / 2, and
                               the tangential springs' part of potential_energy
    /parameters/pycollide      attributes: dt, integrator, steps, contact, walls, periodic,
                               gravity, units = "scene" (no element has a unit attribute: the
                               numbers are in the scene's own consistent units); dataset
                               segments [M, 5] (x1 y1 x2 y2 K) when the scene has segments

The author is ``author=`` if given, else the environment variable
``PYCOLLIDE_AUTHOR``, else the login name (``getpass.getuser()``).

The file is written without SWMR, in HDF5's default (1.8-compatible)
format, with metadata evictions switched off: the file on disk changes its
metadata only at a flush.  Frames are written in blocks (at most ~1 s or
8 MiB apart) and the file is flushed after each block, so a plain
``h5py.File(path, "r")`` opens it at any moment, also after a SIGKILL, with
every frame of the last completed flush.  ``close()`` -- which the command
line runs on Ctrl-C, SIGTERM and instabilities -- writes the rest.

A write error (a full disk, an I/O error) is raised once as
:class:`~pycollide.io.output.OutputError` naming the file and the cause;
from then on h5py is not called again except to close the file, and the
file holds every frame of the blocks written before.  Before each block the
free space is checked, so a full disk is reported before HDF5 runs into it.
(The command line writes into a temporary beside the final name and renames
it at the end: :mod:`pycollide.io.output`.)
"""
from __future__ import annotations

import contextlib
import getpass
import io
import os
import re
import sys
import time
from typing import Optional

import h5py
import numpy as np

from .._version import __version__
from ..frames import Frame
from ..scene import Scene
from .output import OutputError, TrajectoryFile

OBSERVABLES = ("kinetic_energy", "potential_energy", "total_energy", "contacts")
#: written only for a scene with ``friction``: (observable, Frame field)
SPIN_OBSERVABLES = (("rotational_energy", "rotational"), ("tangential_energy", "tangential"))
#: the per-disc spin elements of ``friction``: (element, Frame field)
SPIN_ELEMENTS = (("angle", "angles"), ("angular_velocity", "angular_velocities"))

#: files whose h5py calls failed (a write error HDF5 itself ran into): they are
#: never closed through HDF5 again (closing them can crash the interpreter); the
#: command line ends with os._exit when this is not empty
BROKEN = []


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


class TrajectoryWriter(TrajectoryFile):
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
                 author: Optional[str] = None, name: Optional[str] = None):
        super().__init__(path, name)
        self.author = default_author() if author is None else str(author)
        self.n = scene.n
        self._spin = scene.friction is not None
        self._buf = []
        self._buf_bytes = 0
        self._last_flush = time.monotonic()
        self._file = None
        try:
            # locking=False: HDF5's own flock would stop readers between flushes;
            # one writer per output is pycollide.io.output's lock
            self._file = h5py.File(self.path, "w" if overwrite else "x", locking=False)
            self._no_evictions()
            self._create(scene)
            self._file.flush()
        except BaseException as err:
            # nothing half-written: a file we could not set up is closed (the
            # caller owns the path: it is a temporary the CLI removes)
            if self._file is not None:
                try:
                    self._file.close()
                except Exception:  # noqa: BLE001 - already failing
                    pass
            self._file = None
            if isinstance(err, OSError):
                raise OutputError(f"trajectory {self.name!r}: {_h5cause(err)}") from None
            raise

    def _no_evictions(self) -> None:
        """Keep dirty metadata in memory until a flush: the file on disk is then
        the one of the last flush (plus raw data in space no metadata points to)."""
        cfg = self._file.id.get_mdc_config()
        cfg.evictions_enabled = False
        cfg.incr_mode = 0          # H5C_incr__off
        cfg.flash_incr_mode = 0    # H5C_flash_incr__off
        cfg.decr_mode = 0          # H5C_decr__off
        cfg.max_size = max(cfg.max_size, 64 << 20)
        cfg.set_initial_size = True
        cfg.initial_size = 16 << 20
        self._file.id.set_mdc_config(cfg)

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
        self._fpc = frames_per_chunk
        self._pos = self._time_series(part, "position", (n, 2), np.float64, frames_per_chunk)
        self._vel = self._time_series(part, "velocity", (n, 2), np.float64, frames_per_chunk,
                                      share=part["position"])
        # H5MD's image: box lengths crossed, so unwrapped positions (and the
        # gravity energy) can be recomputed from the file
        self._img = (self._time_series(part, "image", (n, 2), np.int64, frames_per_chunk,
                                       share=part["position"])
                     if scene.periodic is not None else None)
        # friction: the spin, per disc (a frictionless file has no such element)
        self._spin_series = {}
        if self._spin:
            for name, attr in SPIN_ELEMENTS:
                self._spin_series[attr] = self._time_series(part, name, (n,), np.float64,
                                                            2 * frames_per_chunk,
                                                            share=part["position"])
        obs = f.create_group("observables")
        self._obs = {}
        for name in OBSERVABLES:
            dtype = np.int64 if name == "contacts" else np.float64
            self._obs[name] = self._time_series(obs, name, (), dtype, 1024, share=part["position"])
        if self._spin:
            for name, _ in SPIN_OBSERVABLES:
                self._obs[name] = self._time_series(obs, name, (), np.float64, 1024,
                                                    share=part["position"])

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
        if scene.segments is not None:
            # a dataset, not an attribute: 10,000 segments outgrow HDF5's 64 KiB attributes
            par.create_dataset("segments", data=scene.segments)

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
        if self.error is not None:
            raise self.error
        if self._spin and any(getattr(frame, attr) is None for _, attr in
                              SPIN_ELEMENTS + SPIN_OBSERVABLES):
            raise ValueError(f"frame {frame.step}: the scene has friction, the frame lacks "
                             "its angles, angular velocities or spin energies")
        self._buf.append(frame)
        self._buf_bytes += frame.positions.nbytes + frame.velocities.nbytes
        if self._spin:
            self._buf_bytes += 2 * 8 * self.n
        now = time.monotonic()
        if self._buf_bytes >= (8 << 20) or now - self._last_flush >= 1.0 or len(self._buf) >= 4096:
            self.flush()

    def _bytes_for(self, k: int, m: int) -> int:
        """Bytes of new chunks HDF5 allocates to grow the file from k to k + m frames."""
        def new_chunks(per_chunk):
            return -(-(k + m) // per_chunk) - -(-k // per_chunk)
        big = new_chunks(self._fpc) * self._fpc * max(1, 2 * self.n) * 8
        small = new_chunks(1024) * 1024 * 8
        # the spin elements: chunks of 2 * fpc frames of N float64, each as big as `big`'s
        spin = len(self._spin_series) * new_chunks(2 * self._fpc) * 2 * self._fpc * max(1, self.n) * 8
        return (2 + (self._img is not None)) * big + spin + (6 + 2 * self._spin) * small

    def _frames_that_fit(self, m: int) -> int:
        """How many of the m queued frames the file system has room for, whole
        chunks counted (keeping 256 KiB for HDF5's metadata and the close)."""
        try:
            st = os.statvfs(os.path.dirname(os.path.abspath(self.path)))
        except OSError:
            return m
        free = st.f_bavail * st.f_frsize - (256 << 10)
        k = self.frames
        if self._bytes_for(k, m) <= free:
            return m
        lo, hi = 0, m                   # the most frames that fit: bisect
        while lo < hi:
            mid = (lo + hi + 1) // 2
            if self._bytes_for(k, mid) <= free:
                lo = mid
            else:
                hi = mid - 1
        return lo

    def flush(self) -> None:
        """Write the queued frames and flush the file (raises OutputError on a write
        error; before a full disk, the frames that fit are written first)."""
        if self.error is not None:
            raise self.error
        if not self._buf or self._file is None:
            return
        frames = self._buf
        fit = self._frames_that_fit(len(frames))
        if fit:
            self._write(frames[:fit])
        if fit < len(frames):
            raise self._fail("no space left on device (checked before writing: "
                             f"{len(frames) - fit} frames did not fit)")
        self._buf, self._buf_bytes = [], 0
        self._last_flush = time.monotonic()

    def _write(self, frames) -> None:
        """Write frames after the last one on disk, then flush the file."""
        with _quiet_h5py_deallocs():
            try:
                self._write_frames(frames)
            except (OSError, RuntimeError, ValueError) as e:
                self._broken()
                raise self._fail(_h5cause(e)) from None

    def _write_frames(self, frames) -> None:
        # the queue is emptied only once the frames are on disk (the caller's job)
        k, m = self.frames, len(frames)
        series = [(self._pos, "positions"), (self._vel, "velocities")]
        if self._img is not None:
            series.append((self._img, "images"))
        series += [(grp, attr) for attr, grp in self._spin_series.items()]
        for grp, attr in series:
            ds = grp["value"]
            ds.resize(k + m, axis=0)
            ds[k:k + m] = np.stack([getattr(fr, attr) for fr in frames])
        scalars = (("kinetic_energy", "kinetic"), ("potential_energy", "potential"),
                   ("total_energy", "total"), ("contacts", "contacts"))
        if self._spin:
            scalars += SPIN_OBSERVABLES
        for name, attr in scalars:
            ds = self._obs[name]["value"]
            ds.resize(k + m, axis=0)
            ds[k:k + m] = [getattr(fr, attr) for fr in frames]
        # step and time last: a reader counts frames by the step dataset
        for name, attr in (("time", "time"), ("step", "step")):
            ds = self._pos[name]
            ds.resize(k + m, axis=0)
            ds[k:k + m] = [getattr(fr, attr) for fr in frames]
        self._file.flush()
        self.frames = k + m

    def _broken(self) -> None:
        """HDF5 failed a write: stop calling it; keep its objects alive (their
        deallocation would try to write again) until the process ends."""
        if self._file is not None:
            BROKEN.append((self.path, self._file, self._pos, self._vel, self._img, self._obs,
                           self._spin_series))
            self._file = None

    def close(self) -> None:
        """Write what is queued and close; safe to call twice.  Raises the
        OutputError of a write error (once more, after closing)."""
        if self._file is None:
            if self.error is not None:
                raise self.error
            return
        try:
            if self.error is None:
                self.flush()
        finally:
            f, self._file = self._file, None
            if f is not None:
                try:
                    if f.id.valid:
                        f.close()
                except Exception as e:  # noqa: BLE001
                    BROKEN.append((self.path, f))
                    if self.error is None:
                        self._fail(_h5cause(e))
        if self.error is not None:
            raise self.error


def read_trajectory(path: str) -> dict:
    """Read a pycollide H5MD file into numpy arrays.

    Returns dict with position, velocity ([frames, N, 2]), step, time ([frames]),
    mass, radius, fixed, species ([N]; species only in files that have it), the
    observables ([frames]) and image ([frames, N, 2], periodic box only).  Files of a
    scene with ``friction`` also give angle and angular_velocity (float64 [frames, N]:
    the unwrapped angle [rad] and omega [rad/s], counter-clockwise) and the
    observables rotational_energy and tangential_energy ([frames]).  Frames are
    counted by the step dataset, which is written last for each frame.

    >>> import pycollide as pc, tempfile, os
    >>> spin = pc.Scene(positions=[[0, 0]], velocities=[[0, 0]], masses=[1], radii=[0.5],
    ...                 dt=0.01, steps=100, contact=pc.Contact(1e3), friction=pc.Friction(0.5),
    ...                 angular_velocities=[2.0])
    >>> path = os.path.join(tempfile.mkdtemp(), "spin.h5")
    >>> with TrajectoryWriter(path, spin) as w:
    ...     _ = pc.Simulation(spin, threads=1).run(100, every=50, writers=[w])
    >>> t = read_trajectory(path)
    >>> t["angle"].round(12), t["angular_velocity"]      # theta = omega t, unwrapped
    (array([[0.], [1.], [2.]]), array([[2.], [2.], [2.]]))
    >>> t["rotational_energy"]                           # I w^2 / 2, I = m r^2 / 2
    array([0.25, 0.25, 0.25])
    """
    with h5py.File(path, "r", locking=False) as f:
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
        for name, _ in SPIN_ELEMENTS:
            if name in f["particles/all"]:
                out[name] = f[f"particles/all/{name}/value"][:nframes]
        for name, _ in SPIN_OBSERVABLES:
            if name in f["observables"]:
                out[name] = f[f"observables/{name}/value"][:nframes]
        return out


def _h5cause(err: BaseException) -> str:
    """The cause of an h5py error, in a few words (errno text when there is one)."""
    if isinstance(err, OSError) and err.errno:
        return os.strerror(err.errno)
    m = re.search(r"errno = (\d+)", str(err))
    if m:
        return os.strerror(int(m.group(1)))
    text = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
    return text[:200]


@contextlib.contextmanager
def _quiet_h5py_deallocs():
    """While HDF5 writes: an h5py object freed after a failed write prints its
    own traceback ("Exception ignored in ... ObjectID.__dealloc__"); the failure
    is reported once, in one line, by the writer instead.  What is printed in
    between is held back, and printed after a write that succeeded."""
    old_hook, old_err = sys.unraisablehook, sys.stderr
    held = io.StringIO()

    def hook(unraisable):
        if "h5py" not in repr(getattr(unraisable, "object", "")):
            old_hook(unraisable)

    sys.unraisablehook, sys.stderr = hook, held
    ok = False
    try:
        yield
        ok = True
    finally:
        sys.unraisablehook, sys.stderr = old_hook, old_err
        if ok and held.getvalue():
            old_err.write(held.getvalue())
