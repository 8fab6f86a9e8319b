"""Rerun recording of a run (docs/format.md section 4, "Recording").

A :class:`Recorder` turns the :class:`~pycollide.frames.Frame` objects the
stepping loop writes into a Rerun recording: an ``.rrd`` file, a live stream to
a running viewer (``connect``), or both.

    rec = Recorder(scene, "out.rrd", overlays=parse_overlays("cells,contacts"))
    try:
        for frame in frames:
            rec.log_frame(frame)
    finally:
        rec.close()          # always: this writes the file's footer

What the recording holds
------------------------
Timelines: ``step`` (sequence: the step number) and ``sim_time`` (duration:
simulated seconds, ``step * dt``, rounded to the nanosecond).

Entities (all in world units; the 2-D view shows ``+y`` up, see below):

``world/box``         the walls (white) or the periodic box (teal), static.
                      An open wall side (``-inf``/``inf``) is not drawn.
``world/particles``   the moving discs: ``Points2D`` whose radii are the true
                      disc radii (logged once, static) and whose positions and
                      colours are logged every written frame.
``world/fixed``       the fixed discs, grey (#8c8c8c), logged once as static
                      data (they never move; should a frame show one moved, its
                      positions are logged from then on as well).
``world/cells``       overlay ``cells``: every occupied spatial-hash cell as an
                      outline box (lower-left corner ``CellInfo.corners()``, i.e.
                      ``origin + cell * size`` of the cell's radius class);
                      slate (#5a6e8c) for a cell alone in its hash bucket,
                      red (#ff2828) for an *aliased* cell, one sharing its
                      bucket with another occupied cell (the hash collisions the
                      neighbour search filters out).
``world/contacts``    overlay ``contacts``: one white segment per touching pair
                      ``i < j`` from ``x_i`` to ``x_i + d_ij`` (``d_ij`` the
                      minimum image in a periodic box, so a pair across the
                      boundary sticks out of the box instead of crossing it).
``world/velocities``  overlay ``velocities``: a pink arrow ``v * tau`` from every
                      moving disc, ``tau = 2 * median(radius) / v_ref`` fixed at
                      the start: a disc moving at ``v_ref`` gets an arrow one
                      (median) diameter long.
``plots/energy/{kinetic,potential,total}``, ``plots/contacts``,
``plots/max_overlap``, ``plots/wall_per_step``
                      time series (``Scalars``).  ``wall_per_step`` is the mean
                      wall-clock seconds per step since the previous written
                      frame; it is not logged for frame 0.
``legend``            a short text: this colour scale with its numbers.

Colour scale (fixed for the whole recording, never rescaled per frame)
---------------------------------------------------------------------
Moving discs are coloured by speed ``|v|``, linearly from 0 to ``v_ref``,
through the evenly spaced stops #4060e0 (blue, at rest), #30a0f0, #30d0a0,
#a0e040, #ffc020, #ff4020 (red, ``v_ref`` and faster: clamped), interpolated
linearly in sRGB into a 256-entry table.  (Not viridis: the perceptual maps
start near black and slow discs vanish on the viewer's black background.)
``v_ref`` is computed once, from the scene's initial state::

    v_ref = max(2 * v_rms(0), sqrt(2 * |g| * h))

where ``v_rms(0)`` is the root-mean-square initial speed of the moving discs and
``h`` the extent of the scene along gravity (the walled or periodic box, or the
bounding box of the initial discs in open space), so a gas is coloured over
twice its thermal speed and a pile that starts at rest over the speed of a free
fall through the box.  When both are 0, ``v_ref = 1``.  ``speed_scale=`` fixes
``v_ref`` explicitly.  Its value is written in the ``legend`` text.

Default blueprint
-----------------
Sent with the recording: the 2-D view (left, 3/5 of the width, bounded to the
box) beside a column of time-series plots (energies, contact count, largest
overlap, wall time per step) and the legend; the blueprint and selection
panels start collapsed and the time panel shows ``step``.  Rerun's 2-D view
draws ``+y`` downwards (image convention; ViewCoordinates are ignored in 2-D
views, rerun issue #1387), so ``world`` carries a static ``Transform3D`` with
scale ``(1, -1, 1)`` to show ``+y`` up.  The logged positions themselves are
the simulation's, unchanged.

Cost
----
Frames are buffered and sent with ``send_columns`` in batches of at most 4 MiB
or 256 frames, at least every 0.5 s, at once when frames come more than
0.125 s apart (so a live viewer lags by at most about 0.5 s), and at
:meth:`Recorder.close`; the arrays are handed to Rerun as zero-copy
Arrow arrays.  (Batches much larger than a few MiB made Rerun's writer
slower, not faster.)  ``tools/bench_recording.py`` measures it against one
``rr.log`` per frame.  A frame costs 12 bytes per moving disc (positions float32, colour
RGBA8) before the overlays.

Stopping early
--------------
:meth:`Recorder.close` sends the buffered frames and finishes the file (its
footer), so a run stopped by an exception (``KeyboardInterrupt``, an
instability, a ``SIGTERM`` handler that raises) leaves a file that
``rerun rrd verify`` accepts and that holds every frame given to
:meth:`Recorder.log_frame`; call it in a ``finally`` (or use the recorder as a
context manager).  An ``atexit`` hook closes a recorder left open at a normal
interpreter exit.  A *default* ``SIGTERM`` (or ``SIGKILL``) kills the process
without running either: the file then lacks its footer and the frames still
buffered; install a handler that raises (the CLI does).

Security and privacy
--------------------
The recorder never opens a listening socket: ``connect`` is a client
connection to a viewer the user started.  (Rerun's own ``rerun`` executable
binds 0.0.0.0 by default; :mod:`pycollide.viewer` and ``tools/render_rrd.py``
always pass ``--bind 127.0.0.1``.)  Rerun's usage analytics are a per-user
setting (``rerun analytics disable``); the tests and tools switch them off.
"""
from __future__ import annotations

import atexit
import collections
import math
import socket
import time
import urllib.parse
import uuid
from typing import Iterable, Optional, Union

import numpy as np

from ..frames import Frame

OVERLAYS = ("cells", "contacts", "velocities")

DEFAULT_CONNECT_URL = "rerun+http://127.0.0.1:9876/proxy"

# the speed scale, evenly spaced from speed 0 to v_ref: blue - sky - green - yellow - amber - red.
# Every stop is bright, so slow discs stay visible on the viewer's black background (the usual
# perceptual maps, viridis & co., start near black).
SPEED_STOPS = ("4060e0", "30a0f0", "30d0a0", "a0e040", "ffc020", "ff4020")

WALL_COLOR = (230, 230, 230, 255)
PERIODIC_COLOR = (60, 190, 190, 255)
FIXED_COLOR = (140, 140, 140, 255)
CELL_COLOR = (90, 110, 140, 255)
ALIASED_CELL_COLOR = (255, 40, 40, 255)
CONTACT_COLOR = (255, 255, 255, 255)
ARROW_COLOR = (255, 96, 208, 255)
ENERGY_COLORS = {"kinetic": (230, 80, 80, 255), "potential": (80, 140, 240, 255),
                 "total": (240, 240, 240, 255)}


def parse_overlays(text: Union[str, Iterable[str], None]) -> frozenset:
    """``"cells,contacts"`` -> ``frozenset({"cells", "contacts"})``.

    Accepts ``None`` or ``""`` (no overlay), ``"all"``, a comma-separated list
    (spaces ignored) or an iterable of names.  An unknown name raises
    :class:`ValueError` naming it and the valid ones.
    """
    if text is None:
        return frozenset()
    items = text.split(",") if isinstance(text, str) else list(text)
    names = [str(s).strip() for s in items]
    names = [s for s in names if s]
    if names == ["all"]:
        return frozenset(OVERLAYS)
    bad = [s for s in names if s not in OVERLAYS]
    if bad:
        raise ValueError(f"unknown overlay {bad[0]!r}; expected a comma-separated list of "
                         f"{', '.join(OVERLAYS)} (or 'all')")
    return frozenset(names)


class ViewerNotListening(ConnectionError):
    """``connect`` named an address where no viewer accepts connections."""


def _ui(points: float) -> float:
    """A line radius in UI points (Rerun: negative radii are UI points, positive world units)."""
    return -abs(float(points))


def _rgba32(rgba) -> int:
    r, g, b, a = (int(c) for c in rgba)
    return (r << 24) | (g << 16) | (b << 8) | a


def speed_lut(n: int = 256) -> np.ndarray:
    """The speed colour scale as ``n`` packed RGBA uint32 (index 0: speed 0, n-1: v_ref)."""
    stops = np.array([[int(h[i:i + 2], 16) for i in (0, 2, 4)] for h in SPEED_STOPS], float)
    x = np.linspace(0.0, 1.0, len(stops))
    t = np.linspace(0.0, 1.0, n)
    rgb = np.stack([np.interp(t, x, stops[:, c]) for c in range(3)], axis=1)
    rgb = np.rint(rgb).astype(np.uint32)
    return (rgb[:, 0] << 24) | (rgb[:, 1] << 16) | (rgb[:, 2] << 8) | np.uint32(255)


def reference_speed(scene) -> float:
    """``v_ref`` of the colour scale (see the module docstring)."""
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
            lo, hi = _scene_extent(scene)
            ext = np.asarray(hi) - np.asarray(lo)
            h = float(abs(g[0]) / gn * ext[0] + abs(g[1]) / gn * ext[1])
            v_fall = math.sqrt(2.0 * gn * h)
    v_ref = max(2.0 * v_rms, v_fall)
    return v_ref if np.isfinite(v_ref) and v_ref > 0 else 1.0


def _scene_extent(scene):
    """(lo, hi) corners of what the 2-D view should show."""
    if scene.n:
        r = scene.radii[:, None]
        plo = (scene.positions - r).min(axis=0)
        phi = (scene.positions + r).max(axis=0)
    else:
        plo, phi = np.zeros(2), np.ones(2)
    if scene.periodic is not None:
        b = scene.periodic
        return (b.xmin, b.ymin), (b.xmax, b.ymax)
    lo = [float(plo[0]), float(plo[1])]
    hi = [float(phi[0]), float(phi[1])]
    if scene.walls is not None:
        w = scene.walls
        for k, v in enumerate((w.xmin, w.ymin)):
            if np.isfinite(v):
                lo[k] = float(v)
        for k, v in enumerate((w.xmax, w.ymax)):
            if np.isfinite(v):
                hi[k] = float(v)
    return (lo[0], lo[1]), (hi[0], hi[1])


def _check_listening(url: str, timeout: float = 2.0) -> None:
    u = urllib.parse.urlparse(url)
    if u.scheme not in ("rerun", "rerun+http", "rerun+https") or u.path != "/proxy":
        raise ValueError(f"bad viewer URL {url!r}: expected rerun+http://HOST:PORT/proxy "
                         "(schemes rerun://, rerun+http://, rerun+https://; path /proxy)")
    host = u.hostname or "127.0.0.1"
    port = u.port or (443 if u.scheme in ("rerun", "rerun+https") else 9876)
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as err:
        raise ViewerNotListening(
            f"no Rerun viewer is listening at {url} ({err.strerror or err}); start one first "
            f"(e.g. `rerun --bind 127.0.0.1 --port {port}`), or record to a file with --rrd"
        ) from None


def _connect_url(connect) -> Optional[str]:
    if connect is None or connect is False:
        return None
    if connect is True or connect == "":
        return DEFAULT_CONNECT_URL
    if isinstance(connect, int) or (isinstance(connect, str) and connect.isdigit()):
        return f"rerun+http://127.0.0.1:{int(connect)}/proxy"
    return str(connect)


class _Raw:
    """A ready Arrow array posing as a Rerun component batch (no conversion, no copy)."""

    __slots__ = ("array",)

    def __init__(self, array):
        self.array = array

    def as_arrow_array(self):
        return self.array


class Recorder:
    """Write :class:`~pycollide.frames.Frame` objects to a Rerun recording.

    scene           the :class:`~pycollide.scene.Scene` being run (radii, fixed
                    discs, box and the colour scale are taken from it)
    path            ``.rrd`` file to write (overwritten), or None
    overlays        subset of :data:`OVERLAYS` (see :func:`parse_overlays`)
    connect         stream live to a running viewer: a ``rerun+http://HOST:PORT/proxy``
                    URL, a port number, or True for ``rerun+http://127.0.0.1:9876/proxy``.
                    Raises :class:`ViewerNotListening` at once if nothing listens there.
    application_id  the Rerun application id

    Keyword-only: ``speed_scale`` (fix ``v_ref``); ``flush_every`` (most frames
    per batch, 256), ``flush_bytes`` (most buffered bytes, 4 MiB) and
    ``flush_seconds`` (longest a batch is held, 0.5 s; frames arriving more
    than a quarter of it apart are sent at once); ``recording_id``; ``mode``
    (``"columns"``: batched ``send_columns``, the default; ``"log"``: one
    ``rr.log`` per entity and frame, kept for the benchmark).

    At least one of ``path`` and ``connect`` is required.  Always :meth:`close`
    it (a ``finally``, or ``with Recorder(...) as rec:``): a default SIGTERM
    does not finish the file, see the module docstring.
    """

    def __init__(self, scene, path=None, overlays=frozenset(), connect=None,
                 application_id="pycollide", *, speed_scale: Optional[float] = None,
                 flush_every: int = 256, flush_bytes: int = 4 << 20, flush_seconds: float = 0.5,
                 recording_id: Optional[str] = None, mode: str = "columns"):
        import rerun as rr
        import rerun.blueprint as rrb  # noqa: F401  (fail early if missing)

        self._rr = rr
        self._closed = True
        if mode not in ("columns", "log"):
            raise ValueError(f"mode must be 'columns' or 'log', got {mode!r}")
        self.overlays = parse_overlays(overlays)
        self.url = _connect_url(connect)
        self.path = None if path is None else str(path)
        if self.path is None and self.url is None:
            raise ValueError("Recorder needs a path to write or a viewer to connect to")
        if self.url is not None:
            _check_listening(self.url)

        self.scene = scene
        self.mode = mode
        self.flush_every = max(1, int(flush_every))
        self.flush_bytes = int(flush_bytes)
        self._buf_bytes = 0
        self.flush_seconds = float(flush_seconds)
        self._fixed = np.asarray(scene.fixed, bool).copy()
        self._moving = ~self._fixed
        self._all_moving = bool(self._moving.all())
        self._n_moving = int(self._moving.sum())
        self._fixed_pos0 = scene.positions[self._fixed].copy()
        self._fixed_temporal = False
        self.v_ref = float(speed_scale) if speed_scale else reference_speed(scene)
        if not (np.isfinite(self.v_ref) and self.v_ref > 0):
            raise ValueError(f"speed_scale must be finite and > 0, got {speed_scale!r}")
        self._lut = speed_lut(256)
        self._lut_scale = 255.0 / self.v_ref
        rmov = scene.radii[self._moving]
        self.arrow_tau = (2.0 * float(np.median(rmov)) / self.v_ref) if rmov.size else 0.0
        self._box = scene.periodic
        self._period = None if scene.periodic is None else np.asarray(scene.periodic.lengths, float)

        import pyarrow as pa

        self._pa = pa
        f32 = pa.field("item", pa.float32(), nullable=False)
        self._vec2_type = pa.list_(f32, 2)
        self._strip_type = pa.list_(pa.field("item", self._vec2_type, nullable=False))
        self._d = {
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
        self._aliased_rgba = np.array([_rgba32(CELL_COLOR), _rgba32(ALIASED_CELL_COLOR)], np.uint32)

        self._buf: list = []
        self._pending: collections.deque = collections.deque()
        self._last_flush = self._last_frame = time.monotonic()
        self.frames_logged = 0

        self._rec = rr.RecordingStream(application_id, recording_id=recording_id or uuid.uuid4().hex)
        sinks = []
        if self.path is not None:
            sinks.append(rr.FileSink(self.path))
        if self.url is not None:
            sinks.append(rr.GrpcSink(self.url))
        self._rec.set_sinks(*sinks, default_blueprint=self.blueprint())
        self._closed = False
        if scene.source:
            self._rec.send_recording_name(str(scene.source))
        atexit.register(self.close)
        self._log_static()

    # ------------------------------------------------------------------ setup
    def blueprint(self):
        """The default blueprint: the 2-D view beside the time-series plots."""
        import rerun as rr
        import rerun.blueprint as rrb

        (x0, y0), (x1, y1) = _scene_extent(self.scene)
        m = 0.03 * max(x1 - x0, y1 - y0, 1e-12)
        # view space is world with y flipped (see the module docstring)
        bounds = rrb.VisualBounds2D(x_range=[x0 - m, x1 + m], y_range=[-(y1 + m), -(y0 - m)])
        # the whole run on the x axis (the viewer's default is a window around the cursor)
        inf = rr.TimeRangeBoundary.infinite()

        def series(origin, name):
            return rrb.TimeSeriesView(origin=origin, name=name, axis_x=rrb.TimeAxis(
                view_range=rr.TimeRange(start=inf, end=inf)))

        plots = [
            series("/plots/energy", "energy"),
            series("/plots/contacts", "contacts"),
            series("/plots/max_overlap", "largest overlap"),
            series("/plots/wall_per_step", "wall s / step"),
            rrb.TextDocumentView(origin="/legend", name="legend"),
        ]
        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Spatial2DView(origin="/", contents="/world/**", name="discs",
                                  visual_bounds=bounds),
                rrb.Vertical(*plots, row_shares=[3, 2, 2, 2, 2]),
                column_shares=[3, 2],
            ),
            rrb.BlueprintPanel(state="collapsed"),
            rrb.SelectionPanel(state="collapsed"),
            rrb.TimePanel(timeline="step", state="collapsed"),
        )

    def _log_static(self):
        rr, rec, scene = self._rr, self._rec, self.scene
        rec.log("world", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
        self._log_box()
        if self._n_moving:
            rec.log("world/particles", [rr.DescribedComponentBatch(
                _Raw(self._pa.array(scene.radii[self._moving].astype(np.float32))), self._d["rad"])],
                static=True)
        if self._fixed.any():
            rec.log("world/fixed", rr.Points2D(self._fixed_pos0.astype(np.float32),
                                               radii=scene.radii[self._fixed].astype(np.float32),
                                               colors=[FIXED_COLOR], draw_order=29.0), static=True)
        if "cells" in self.overlays:
            rec.log("world/cells", rr.Boxes2D.from_fields(radii=_ui(0.5), draw_order=40.0), static=True)
        if "contacts" in self.overlays:
            rec.log("world/contacts", rr.LineStrips2D.from_fields(colors=[CONTACT_COLOR], radii=_ui(1.0),
                                                                 draw_order=50.0),
                    static=True)
        if "velocities" in self.overlays:
            rec.log("world/velocities", rr.Arrows2D.from_fields(colors=[ARROW_COLOR], draw_order=45.0),
                    static=True)
        for name, col in ENERGY_COLORS.items():
            rec.log(f"plots/energy/{name}", rr.SeriesLines(names=name, colors=[col]), static=True)
        rec.log("plots/contacts", rr.SeriesLines(names="touching pairs", colors=[(240, 200, 60, 255)]),
                static=True)
        rec.log("plots/max_overlap", rr.SeriesLines(names="max overlap", colors=[(240, 120, 200, 255)]),
                static=True)
        rec.log("plots/wall_per_step", rr.SeriesLines(names="wall s/step", colors=[(120, 220, 120, 255)]),
                static=True)
        rec.log("legend", rr.TextDocument(self._legend(), media_type=rr.MediaType.MARKDOWN), static=True)

    def _legend(self) -> str:
        s = self.scene
        ov = ", ".join(sorted(self.overlays)) or "none"
        lines = [
            f"**colour = speed**, from 0 (blue) through green and yellow to v_ref = {self.v_ref:.4g} "
            "(red), fixed for the whole run; faster discs are red too.",
            f"N = {s.n} ({int(self._fixed.sum())} fixed, grey), dt = {s.dt:g}, "
            f"integrator {s.integrator}.",
            f"overlays: {ov}.",
        ]
        if "cells" in self.overlays:
            lines.append("cells: slate outlines; aliased (shared hash bucket): red.")
        if "contacts" in self.overlays:
            lines.append("contacts: white segments between touching discs.")
        if "velocities" in self.overlays:
            lines.append(f"arrows (pink): v * {self.arrow_tau:.4g} s (a disc at v_ref gets one diameter).")
        return "\n\n".join(lines)

    def _log_box(self):
        rr, rec, scene = self._rr, self._rec, self.scene
        if scene.periodic is not None:
            b = scene.periodic
            rec.log("world/box", rr.LineStrips2D(
                [[(b.xmin, b.ymin), (b.xmax, b.ymin), (b.xmax, b.ymax), (b.xmin, b.ymax), (b.xmin, b.ymin)]],
                colors=[PERIODIC_COLOR], radii=_ui(1.5)), static=True)
        elif scene.walls is not None:
            w = scene.walls
            (x0, y0), (x1, y1) = _scene_extent(scene)
            m = 0.05 * max(x1 - x0, y1 - y0, 1e-12)
            xs = (w.xmin if np.isfinite(w.xmin) else x0 - m, w.xmax if np.isfinite(w.xmax) else x1 + m)
            ys = (w.ymin if np.isfinite(w.ymin) else y0 - m, w.ymax if np.isfinite(w.ymax) else y1 + m)
            strips = []
            if np.isfinite(w.xmin):
                strips.append([(w.xmin, ys[0]), (w.xmin, ys[1])])
            if np.isfinite(w.xmax):
                strips.append([(w.xmax, ys[0]), (w.xmax, ys[1])])
            if np.isfinite(w.ymin):
                strips.append([(xs[0], w.ymin), (xs[1], w.ymin)])
            if np.isfinite(w.ymax):
                strips.append([(xs[0], w.ymax), (xs[1], w.ymax)])
            rec.log("world/box", rr.LineStrips2D(strips, colors=[WALL_COLOR], radii=_ui(1.5)), static=True)

    # ---------------------------------------------------------------- per frame
    def log_frame(self, frame: Frame) -> None:
        """Record one written frame (buffered; sent every ``flush_every`` frames and at close)."""
        if self._closed:
            raise RuntimeError("Recorder.log_frame after close()")
        pos = np.asarray(frame.positions)
        vel = np.asarray(frame.velocities)
        if pos.shape != (self.scene.n, 2) or vel.shape != (self.scene.n, 2):
            raise ValueError(f"frame {frame.step}: positions/velocities must be ({self.scene.n}, 2), "
                             f"got {pos.shape} and {vel.shape}")
        if self._all_moving:
            p, v = pos, vel
        else:
            p, v = pos[self._moving], vel[self._moving]
        item = {
            "step": int(frame.step),
            "ns": int(round(float(frame.time) * 1e9)),
            "pos": p.astype(np.float32),
            "col": self._colors(v),
            "scalars": (float(frame.kinetic), float(frame.potential), float(frame.total),
                        float(frame.contacts), float(frame.max_overlap), float(frame.wall_per_step)),
        }
        if self._fixed.any() and not self._fixed_temporal:
            if not np.array_equal(pos[self._fixed], self._fixed_pos0):
                self._fixed_temporal = True
        if self._fixed_temporal:
            item["fixed"] = pos[self._fixed].astype(np.float32)
        if "velocities" in self.overlays:
            item["vec"] = (v * self.arrow_tau).astype(np.float32)
        if "contacts" in self.overlays:
            item["strips"] = self._segments(pos, frame.pairs)
        if "cells" in self.overlays:
            item["cells"] = self._cells(frame.cells)
        if self.mode == "log":
            self._log_now(item)
        else:
            self._buf.append(item)
            self._buf_bytes += self._nbytes(item)
            now = time.monotonic()
            # frames slower than flush_seconds/4 apart gain nothing from batching: send each at
            # once, so that a slow run's frames never sit in the buffer until the next one
            slow = now - self._last_frame >= 0.25 * self.flush_seconds
            self._last_frame = now
            if (slow or len(self._buf) >= self.flush_every or self._buf_bytes >= self.flush_bytes
                    or now - self._last_flush >= self.flush_seconds):
                self.flush()
        self.frames_logged += 1

    @staticmethod
    def _nbytes(item) -> int:
        n = 0
        for v in item.values():
            if isinstance(v, np.ndarray):
                n += v.nbytes
            elif isinstance(v, tuple) and v and isinstance(v[0], np.ndarray):
                n += sum(a.nbytes for a in v)
        return n

    def _colors(self, v: np.ndarray) -> np.ndarray:
        """Packed RGBA of the speed scale: lut[min(255, floor(sqrt(vx^2 + vy^2) * 255 / v_ref))]."""
        x, y = v[:, 0], v[:, 1]
        s = x * x
        s += y * y
        np.sqrt(s, out=s)
        s *= self._lut_scale
        np.fmin(s, 255.0, out=s)          # NaN -> 255 as well
        return self._lut.take(s.astype(np.int32))

    def _segments(self, pos, pairs) -> np.ndarray:
        """(P, 2, 2) float32 segment end points x_i -> x_i + d_ij for the touching pairs."""
        if pairs is None or len(pairs) == 0:
            return np.zeros((0, 2, 2), np.float32)
        pairs = np.asarray(pairs).reshape(-1, 2)
        a = pos.take(pairs[:, 0], axis=0)
        d = pos.take(pairs[:, 1], axis=0)
        d -= a
        if self._period is not None:
            d -= self._period * np.rint(d / self._period)
        seg = np.empty((len(pairs), 2, 2), np.float32)
        seg[:, 0] = a
        d += a
        seg[:, 1] = d
        return seg

    def _cells(self, info):
        """(centers, half sizes, colours) of the occupied cells, float32/uint32."""
        if info is None:
            z = np.zeros((0, 2), np.float32)
            return z, z, np.zeros(0, np.uint32)
        cells = np.asarray(info.cells, np.int64).reshape(-1, 2)
        if hasattr(info, "sizes"):        # per-cell sides (cells of several radius classes)
            sizes = np.asarray(info.sizes(), np.float64).reshape(-1, 2)
            corners = np.asarray(info.corners(), np.float64).reshape(-1, 2)
        else:
            sizes = np.broadcast_to(np.asarray(info.size, np.float64), cells.shape)
            corners = np.asarray(info.origin, np.float64) + cells * sizes
        half = 0.5 * sizes
        centers = (corners + half).astype(np.float32)
        colors = self._aliased_rgba[np.asarray(info.aliased, bool).astype(np.intp)]
        # Boxes2D draws as many boxes as it has half sizes: one per cell, not one splatted
        return centers, np.ascontiguousarray(half, np.float32), colors

    # ----------------------------------------------------------- arrow helpers
    def _vec2(self, a: np.ndarray):
        pa = self._pa
        flat = np.ascontiguousarray(a, np.float32).reshape(-1)
        return pa.FixedSizeListArray.from_arrays(pa.array(flat), type=self._vec2_type)

    def _u32(self, a):
        return self._pa.array(np.ascontiguousarray(a, np.uint32))

    def _f64(self, a):
        return self._pa.array(np.ascontiguousarray(a, np.float64))

    def _strips(self, segs: np.ndarray):
        """LineStrip2D array (one 2-point strip per segment) from (P, 2, 2)."""
        pa = self._pa
        pts = self._vec2(segs.reshape(-1, 2))
        offs = pa.array(np.arange(0, 2 * len(segs) + 1, 2, dtype=np.int32))
        return pa.ListArray.from_arrays(offs, pts, type=self._strip_type)

    # --------------------------------------------------------------- sending
    def _log_now(self, it) -> None:
        rr, rec, d = self._rr, self._rec, self._d
        B = rr.DescribedComponentBatch
        rec.set_time("step", sequence=it["step"])
        rec.set_time("sim_time", duration=np.timedelta64(it["ns"], "ns"))
        if self._n_moving:
            rec.log("world/particles", [B(_Raw(self._vec2(it["pos"])), d["pos"]),
                                        B(_Raw(self._u32(it["col"])), d["col"])])
        if "fixed" in it:
            rec.log("world/fixed", [B(_Raw(self._vec2(it["fixed"])), d["pos"])])
        if "vec" in it:
            rec.log("world/velocities", [B(_Raw(self._vec2(it["pos"])), d["origins"]),
                                         B(_Raw(self._vec2(it["vec"])), d["vectors"])])
        if "strips" in it:
            rec.log("world/contacts", [B(_Raw(self._strips(it["strips"])), d["strips"])])
        if "cells" in it:
            c, h, col = it["cells"]
            rec.log("world/cells", [B(_Raw(self._vec2(c)), d["centers"]),
                                    B(_Raw(self._vec2(h)), d["half"]),
                                    B(_Raw(self._u32(col)), d["bcol"])])
        for path, value in zip(self._scalar_paths(), it["scalars"]):
            if path.endswith("wall_per_step") and it["step"] == 0:
                continue
            rec.log(path, [B(_Raw(self._f64([value])), d["scalar"])])

    @staticmethod
    def _scalar_paths():
        return ("plots/energy/kinetic", "plots/energy/potential", "plots/energy/total",
                "plots/contacts", "plots/max_overlap", "plots/wall_per_step")

    def flush(self) -> None:
        """Send the buffered frames now (``send_columns``, one call per entity).

        Interruption-safe: the batches are built first (an exception there keeps
        the frames buffered) and queued; a batch leaves the queue only once sent,
        so an exception between two sends (a signal handler raising) leaves the
        rest for :meth:`close`.  At worst one batch is sent twice, none is lost.
        """
        if self._buf:
            sends = self._build(self._buf)
            self._pending.extend(sends)
            self._buf = []
            self._buf_bytes = 0
            self._last_flush = time.monotonic()
        while self._pending:
            entity, idx, cols = self._pending[0]
            self._rec.send_columns(entity, idx, cols)
            self._pending.popleft()

    def _build(self, buf) -> list:
        """The (entity, indexes, columns) of one batch of buffered frames."""
        rr, d = self._rr, self._d
        Col = rr.ComponentColumn
        sends = []

        def add(entity, idx, cols):
            sends.append((entity, idx, cols))

        def index(items):
            steps = np.array([b["step"] for b in items], np.int64)
            ns = np.array([b["ns"] for b in items], np.int64)
            return [rr.TimeColumn("step", sequence=steps),
                    rr.TimeColumn("sim_time", duration=ns.astype("timedelta64[ns]"))]

        def offsets(lengths):
            return np.concatenate(([0], np.cumsum(lengths))).astype(np.int32)

        def cat(key, empty_shape):
            arrs = [b[key] for b in buf]
            return np.concatenate(arrs) if arrs else np.zeros(empty_shape, np.float32)

        idx = index(buf)
        nframes = len(buf)
        if self._n_moving:
            off = offsets([len(b["pos"]) for b in buf])
            P = self._vec2(cat("pos", (0, 2)))
            C = self._u32(np.concatenate([b["col"] for b in buf]))
            add("world/particles", idx, [Col(d["pos"], _Raw(P), offsets=off),
                                         Col(d["col"], _Raw(C), offsets=off)])
        if any("fixed" in b for b in buf):
            sub = [b for b in buf if "fixed" in b]
            off = offsets([len(b["fixed"]) for b in sub])
            F = self._vec2(np.concatenate([b["fixed"] for b in sub]))
            add("world/fixed", index(sub), [Col(d["pos"], _Raw(F), offsets=off)])
        if "velocities" in self.overlays:
            off = offsets([len(b["vec"]) for b in buf])
            O = self._vec2(cat("pos", (0, 2)))
            V = self._vec2(cat("vec", (0, 2)))
            add("world/velocities", idx, [Col(d["origins"], _Raw(O), offsets=off),
                                          Col(d["vectors"], _Raw(V), offsets=off)])
        if "contacts" in self.overlays:
            off = offsets([len(b["strips"]) for b in buf])
            S = self._strips(np.concatenate([b["strips"] for b in buf]).reshape(-1, 2, 2))
            add("world/contacts", idx, [Col(d["strips"], _Raw(S), offsets=off)])
        if "cells" in self.overlays:
            off = offsets([len(b["cells"][0]) for b in buf])
            Cc = self._vec2(np.concatenate([b["cells"][0] for b in buf]).reshape(-1, 2))
            H = self._vec2(np.concatenate([b["cells"][1] for b in buf]).reshape(-1, 2))
            K = self._u32(np.concatenate([b["cells"][2] for b in buf]))
            add("world/cells", idx, [
                Col(d["centers"], _Raw(Cc), offsets=off),
                Col(d["half"], _Raw(H), offsets=off),
                Col(d["bcol"], _Raw(K), offsets=off)])
        S = np.array([b["scalars"] for b in buf], np.float64).reshape(nframes, 6)
        unit = np.arange(nframes + 1, dtype=np.int32)
        for k, path in enumerate(self._scalar_paths()):
            if k == 5 and buf[0]["step"] == 0:   # no wall time for frame 0
                if nframes == 1:
                    continue
                add(path, index(buf[1:]),
                    [Col(d["scalar"], _Raw(self._f64(S[1:, k])), offsets=unit[:-1])])
                continue
            add(path, idx, [Col(d["scalar"], _Raw(self._f64(S[:, k])), offsets=unit)])
        return sends

    # ---------------------------------------------------------------- closing
    def close(self, timeout: float = 10.0) -> None:
        """Send what is buffered, flush, and finish the file (write its footer).  Idempotent.

        Waits at most ``timeout`` seconds for the data to reach the file and the
        viewer (a viewer that went away does not hang it).
        """
        if self._closed:
            return
        self._closed = True
        try:
            atexit.unregister(self.close)
        except Exception:  # pragma: no cover
            pass
        try:
            self.flush()
        finally:
            try:
                self._rec.flush(timeout_sec=timeout)
            except Exception:
                pass
            finally:
                self._rr.bindings.disconnect(recording=self._rec.to_native())

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close()
        return False

    def __del__(self):
        try:
            self.close(timeout=1.0)
        except Exception:
            pass
