"""The :class:`Recorder`: opens the recording, writes one frame at a time, closes it."""
from __future__ import annotations

import atexit
import os
import uuid
from typing import Optional

import numpy as np

from ...frames import Frame
from ..output import OutputError
from .arrow import ArrowComponents
from .batching import SERIES, SPIN_SERIES, ColumnBatcher, FrameLogger, FrameRecord
from .blueprint import default_blueprint
from ..box import box_outline, segment_strips
from .colours import (FIXED_COLOR, PERIODIC_COLOR, SERIES_COLORS, WALL_COLOR, SpeedColours,
                      reference_speed, ui_points)
from .connect import check_listening, connect_url
from .overlays import (angle_spokes, arrow_tau, cell_boxes, contact_segments, legend_lines,
                       tangential_arrows, tangential_sigma,
                       log_overlay_styles, log_spoke_style, parse_overlays, velocity_arrows)


class Recorder:
    """Write :class:`~pycollide.frames.Frame` objects to a Rerun recording.

    scene           the :class:`~pycollide.scene.Scene` being run (radii, fixed
                    discs, box and the colour scale are taken from it)
    path            ``.rrd`` file to write (overwritten), or None
    overlays        subset of :data:`OVERLAYS` (see :func:`parse_overlays`); ``tangential``
                    is left out for a scene without friction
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

    Attributes: ``v_ref`` (speed of the last colour, world units/s), ``arrow_tau``
    (seconds: an arrow is ``v * arrow_tau``), ``tangential_sigma`` (metres per newton
    of the tangential-force arrows), ``frames_logged``.

    At least one of ``path`` and ``connect`` is required.  Always :meth:`close`
    it (a ``finally``, or ``with Recorder(...) as rec:``): a default SIGTERM
    does not finish the file, see :mod:`pycollide.io.recording`.
    """

    def __init__(self, scene, path=None, overlays=frozenset(), connect=None,
                 application_id="pycollide", *, speed_scale: Optional[float] = None,
                 flush_every: int = 256, flush_bytes: int = 4 << 20, flush_seconds: float = 0.5,
                 recording_id: Optional[str] = None, mode: str = "columns",
                 name: Optional[str] = None):
        import rerun as rr
        import rerun.blueprint as rrb  # noqa: F401  (fail early if missing)

        self._rr = rr
        self._closed = True            # until the stream is open: close() and __del__ do nothing
        if mode not in ("columns", "log"):
            raise ValueError(f"mode must be 'columns' or 'log', got {mode!r}")
        self.overlays = parse_overlays(overlays)
        self.url = connect_url(connect)
        self.path = None if path is None else str(path)
        self.name = name or self.path      # in messages (the CLI writes to a temporary)
        if self.path is None and self.url is None:
            raise ValueError("Recorder needs a path to write or a viewer to connect to")
        if self.url is not None:
            check_listening(self.url)

        self.scene = scene
        self.mode = mode
        self._fixed = np.asarray(scene.fixed, bool).copy()
        self._moving = ~self._fixed
        self._all_moving = bool(self._moving.all())
        self._n_moving = int(self._moving.sum())
        self._fixed_pos0 = scene.positions[self._fixed].copy()
        self._fixed_temporal = False   # True from the first frame where a fixed disc moved
        # friction: every moving disc's angle as a radius line, and the spin energies
        self._spin = getattr(scene, "friction", None) is not None
        self._moving_radii = np.ascontiguousarray(scene.radii[self._moving], np.float64)
        self.v_ref = float(speed_scale) if speed_scale else reference_speed(scene)
        if not (np.isfinite(self.v_ref) and self.v_ref > 0):
            raise ValueError(f"speed_scale must be finite and > 0, got {speed_scale!r}")
        self._colours = SpeedColours(self.v_ref)
        self.arrow_tau = arrow_tau(scene.radii[self._moving], self.v_ref)
        if "tangential" in self.overlays and not self._spin:
            # (a scene without friction has no tangential forces: "all" means the others;
            # the command line refuses the overlay asked for by name)
            self.overlays = self.overlays - {"tangential"}
        self.tangential_sigma = tangential_sigma(scene)
        self._period = None if scene.periodic is None else np.asarray(scene.periodic.lengths, float)
        self._box_lo = (None if scene.periodic is None
                        else np.array([scene.periodic.xmin, scene.periodic.ymin], float))
        self._arrow = ArrowComponents(rr)
        self.frames_logged = 0
        self._ranges = {}              # plot origin -> [lo, hi] of the values logged
        self.error: Optional[OutputError] = None

        self._rec = rr.RecordingStream(application_id, recording_id=recording_id or uuid.uuid4().hex)
        if mode == "log":
            self._sender = FrameLogger(self._rec, self._arrow, self._n_moving)
        else:
            self._sender = ColumnBatcher(rr, self._rec, self._arrow, self._n_moving,
                                         flush_every=flush_every, flush_bytes=flush_bytes,
                                         flush_seconds=flush_seconds)
        sinks = []
        if self.path is not None:
            sinks.append(rr.FileSink(self.path))
        if self.url is not None:
            sinks.append(rr.GrpcSink(self.url))
        self._rec.set_sinks(*sinks, default_blueprint=default_blueprint(scene))
        self._closed = False
        if scene.source:
            self._rec.send_recording_name(str(scene.source))
        atexit.register(self._close_at_exit)
        self._log_static()

    # ------------------------------------------------------------------ setup
    def _log_static(self) -> None:
        """What never changes: the y flip, the box, the segment walls, radii, fixed discs,
        styles, legend."""
        rr, rec, scene = self._rr, self._rec, self.scene
        # Rerun's 2-D view draws +y down (ViewCoordinates are ignored in 2-D views): flip it
        rec.log("world", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
        outline = box_outline(scene)
        if outline is not None:
            strips, periodic = outline
            colour = PERIODIC_COLOR if periodic else WALL_COLOR
            rec.log("world/box", rr.LineStrips2D(strips, colors=[colour], radii=ui_points(1.5)),
                    static=True)
        segments = segment_strips(scene)
        if segments is not None:
            # static walls, logged once; a wall is a line (discs touch it at r + H)
            rec.log("world/segments", rr.LineStrips2D(segments, colors=[WALL_COLOR],
                                                      radii=ui_points(1.5)), static=True)
        if self._n_moving:
            radii = self._arrow.f32(scene.radii[self._moving])
            rec.log("world/particles", [self._arrow.batch("rad", radii)], static=True)
        if self._fixed.any():
            rec.log("world/fixed", rr.Points2D(self._fixed_pos0.astype(np.float32),
                                               radii=scene.radii[self._fixed].astype(np.float32),
                                               colors=[FIXED_COLOR], draw_order=29.0), static=True)
        log_overlay_styles(rr, rec, self.overlays)
        if self._spin:
            log_spoke_style(rr, rec)
        for field, path, name in SERIES + (SPIN_SERIES if self._spin else ()):
            rec.log(path, rr.SeriesLines(names=name, colors=[SERIES_COLORS[field]]), static=True)
        rec.log("legend", rr.TextDocument(self._legend(), media_type=rr.MediaType.MARKDOWN), static=True)

    def _legend(self) -> str:
        """The ``legend`` text (markdown): the colour scale with its numbers, the overlays."""
        s = self.scene
        ov = ", ".join(sorted(self.overlays)) or "none"
        lines = [
            f"**colour = speed**, from 0 (blue) through green and yellow to v_ref = {self.v_ref:.4g} "
            "(red), fixed for the whole run; faster discs are red too.",
            f"N = {s.n} ({int(self._fixed.sum())} fixed, grey), dt = {s.dt:g}, "
            f"integrator {s.integrator}.",
            f"overlays: {ov}.",
        ]
        if self._spin:
            lines.append("friction: a dark radius line on every moving disc turns with its angle; "
                         "the energy plot also shows the rotational part of the kinetic energy "
                         "and the tangential springs' part of the potential.")
        lines += legend_lines(self.overlays, self.arrow_tau, self.tangential_sigma)
        return "\n\n".join(lines)

    # ---------------------------------------------------------------- per frame
    def log_frame(self, frame: Frame) -> None:
        """Record one written frame (buffered; sent every ``flush_every`` frames and at close)."""
        if self._closed:
            raise RuntimeError("Recorder.log_frame after close()")
        if self.error is not None:
            raise self.error
        self._check_space()
        pos = np.asarray(frame.positions)
        vel = np.asarray(frame.velocities)
        if pos.shape != (self.scene.n, 2) or vel.shape != (self.scene.n, 2):
            raise ValueError(f"frame {frame.step}: positions/velocities must be ({self.scene.n}, 2), "
                             f"got {pos.shape} and {vel.shape}")
        if self._all_moving:
            p, v = pos, vel
        else:
            p, v = pos[self._moving], vel[self._moving]
        record = FrameRecord(step=int(frame.step), ns=int(round(float(frame.time) * 1e9)),
                             pos=p.astype(np.float32), col=self._colours(v),
                             scalars=tuple(float(getattr(frame, field)) for field, _, _ in SERIES))
        for (field, path, _), value in zip(SERIES, record.scalars):
            if field == "wall_per_step" and self.frames_logged == 0:
                continue                   # frame 0 has no wall time (not plotted)
            if np.isfinite(value):
                origin = "/" + path.rsplit("/", 1)[0] if path.startswith("plots/energy/") else "/" + path
                r = self._ranges.setdefault(origin, [value, value])
                r[0], r[1] = min(r[0], value), max(r[1], value)
        if self._fixed.any() and not self._fixed_temporal:
            if not np.array_equal(pos[self._fixed], self._fixed_pos0):
                self._fixed_temporal = True
        if self._fixed_temporal:
            record.fixed = pos[self._fixed].astype(np.float32)
        if self._spin:
            if frame.angles is None or frame.rotational is None:
                raise ValueError(f"frame {frame.step}: the scene has friction, the frame lacks "
                                 "its angles or spin energies")
            th = np.asarray(frame.angles, np.float64)
            record.spokes = angle_spokes(p, self._moving_radii,
                                         th if self._all_moving else th[self._moving])
            record.spin = (float(frame.rotational), float(frame.tangential))
            for (_, path, _), value in zip(SPIN_SERIES, record.spin):
                if np.isfinite(value):
                    r = self._ranges.setdefault("/plots/energy", [value, value])
                    r[0], r[1] = min(r[0], value), max(r[1], value)
        if "velocities" in self.overlays:
            record.vec = velocity_arrows(v, self.arrow_tau)
        if "contacts" in self.overlays:
            record.strips = contact_segments(pos, frame.pairs, self._period, self._box_lo)
        if "cells" in self.overlays:
            record.cells = cell_boxes(frame.cells)
        if "tangential" in self.overlays:
            if frame.tangential_forces is None:
                raise ValueError(f"frame {frame.step}: overlay 'tangential' needs the frame's "
                                 "tangential forces (Simulation.frame(tangential=True))")
            points, forces = frame.tangential_forces
            record.tpos = np.asarray(points, np.float32)
            record.tvec = tangential_arrows(forces, self.tangential_sigma)
        self._sender.add(record)
        self.frames_logged += 1

    def flush(self) -> None:
        """Send the buffered frames now (see :meth:`.batching.ColumnBatcher.flush`)."""
        self._sender.flush()

    # ------------------------------------------------------------ write errors
    #: the end of a finished .rrd (rerun 0.41): its footer's magic and version
    FOOTER_MAGIC = b"RRF2FOOT"

    def _fail(self, cause: str) -> OutputError:
        self.error = OutputError(f"recording {self.name!r}: {cause}; the recording is incomplete")
        return self.error

    def _check_space(self) -> None:
        """Rerun's file sink writes on its own thread and reports nothing to us:
        refuse to go on before the disk is full (OutputError)."""
        if self.path is None:
            return
        try:
            st = os.statvfs(os.path.dirname(os.path.abspath(self.path)))
        except OSError:
            return
        free = st.f_bavail * st.f_frsize
        per_disc = 12 + (20 if self._spin else 0)      # the angle lines: 2 points + an offset
        need = 2 * (getattr(self._sender, "_buf_bytes", 0) + per_disc * self.scene.n) + (256 << 10)
        if free < need:
            raise self._fail(f"no space left on device ({free / 2**20:.1f} MiB free, "
                             f"{need / 2**20:.1f} MiB needed to go on)")

    def _check_file(self) -> None:
        """After the stream is closed: the file must end with rerun's footer (a
        write error in rerun's sink leaves it short)."""
        if self.path is None or self.error is not None:
            return
        try:
            with open(self.path, "rb") as f:
                f.seek(0, os.SEEK_END)
                size = f.tell()
                f.seek(max(0, size - 12))
                tail = f.read()
        except OSError as e:
            raise self._fail(e.strerror or str(e)) from None
        if len(tail) < 12 or tail[:8] != self.FOOTER_MAGIC:
            raise self._fail("the file does not end with rerun's footer (a write error?)")

    # ---------------------------------------------------------------- closing
    def close(self, timeout: float = 10.0) -> None:
        """Send what is buffered, flush, and finish the file (write its footer).  Idempotent.

        Waits at most ``timeout`` seconds for the data to reach the file and the
        viewer (a viewer that went away does not hang it).  Raises
        :class:`~pycollide.io.output.OutputError` when the file could not be
        completed (a write error before or while closing).
        """
        if self._closed:
            return
        self._closed = True
        try:
            atexit.unregister(self._close_at_exit)
        except Exception:  # pragma: no cover
            pass
        try:
            if self.error is None:
                self._sender.flush()
                if self._ranges:
                    # the layout again, with each plot's y range: the whole run plus a margin
                    self._rec.send_blueprint(default_blueprint(self.scene, self._ranges),
                                             make_active=True, make_default=True)
        finally:
            try:
                self._rec.flush(timeout_sec=timeout)
            except Exception:
                pass
            finally:
                self._rr.bindings.disconnect(recording=self._rec.to_native())
        self._check_file()
        if self.error is not None:
            raise self.error

    def _close_at_exit(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - nothing to report to at exit
            pass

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
