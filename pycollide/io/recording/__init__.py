"""Rerun recording of a run (docs/format.md section 4, "Recording").

A :class:`Recorder` turns the :class:`~pycollide.frames.Frame` objects the
stepping loop writes into a Rerun recording: an ``.rrd`` file, a live stream to
a running viewer (``connect``), or both.

Modules: ``recorder`` (the :class:`Recorder`: open, ``log_frame``, close),
``batching`` (a frame's logged arrays; buffered ``send_columns`` or one
``rr.log`` per frame), ``arrow`` (numpy -> Arrow component arrays),
``overlays`` (cells, contacts, velocity arrows; the spin's radius lines), ``colours`` (the speed scale,
``v_ref``, the fixed colours), ``box`` (the view's extent, the box outline),
``blueprint`` (the default layout), ``connect`` (the live viewer's URL).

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
``world/cells``       overlay ``cells``: every occupied cell of the spatial hash
                      of the frame's positions (``Simulation.frame_cells``: every
                      disc centre lies in one) as an outline box (lower-left corner ``CellInfo.corners()``, i.e.
                      ``origin + cell * size`` of the cell's radius class);
                      slate (#5a6e8c) for a cell alone in its hash bucket,
                      red (#ff2828) for an *aliased* cell, one sharing its
                      bucket with another occupied cell (the hash collisions the
                      neighbour search filters out).
``world/contacts``    overlay ``contacts``: one white segment per touching pair
                      ``i < j`` from ``x_i`` to ``x_i + d_ij`` (``d_ij`` the
                      minimum image in a periodic box); a pair across the
                      periodic seam is cut at the box edge and its rest drawn
                      from the partner's side (appended after the pair
                      segments), so every segment stays in the box.
``world/velocities``  overlay ``velocities``: a pink arrow ``v * tau`` from every
                      moving disc, ``tau = 2 * median(radius) / v_ref`` fixed at
                      the start: a disc moving at ``v_ref`` gets an arrow one
                      (median) diameter long.
``world/tangential``  overlay ``tangential`` (``friction`` only): an amber arrow
                      ``F_t * sigma`` at the contact point of every touching pair
                      ``i < j``, ``F_t`` the tangential force on disc ``i``, then
                      one at each contact of a disc with a box wall or a segment
                      (``F_t`` on the disc, at ``x_i - r_i n``),
                      ``sigma = r_med / (MU K r_med / 10)`` metres per newton.
``world/angles``      scenes with ``friction`` only: every moving disc's angle, a dark
                      radius line from x to x + r (cos theta, sin theta) (one
                      ``LineStrips2D`` strip per disc and frame) that turns with it.
``plots/energy/{kinetic,potential,total}``, ``plots/contacts``,
``plots/max_overlap``, ``plots/wall_per_step``
                      time series (``Scalars``).  ``wall_per_step`` is the mean
                      wall-clock seconds per step since the previous written
                      frame; it is not logged for frame 0.
``plots/energy/{rotational,tangential}``
                      ``friction`` only: the spin's part of the kinetic energy and the
                      tangential springs' part of the potential.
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
binds 0.0.0.0 by default; :mod:`pycollide.io.viewer` and ``tools/render_rrd.py``
always pass ``--bind 127.0.0.1``.)  Rerun's usage analytics are a per-user
setting (``rerun analytics disable``); the tests and tools switch them off.
"""
from .colours import SPEED_STOPS, reference_speed, speed_lut
from .connect import DEFAULT_CONNECT_URL, ViewerNotListening, connect_url, parse_viewer_url
from .overlays import OVERLAYS, parse_overlays
from .recorder import Recorder

__all__ = ["DEFAULT_CONNECT_URL", "OVERLAYS", "SPEED_STOPS", "Recorder", "ViewerNotListening",
           "connect_url", "parse_viewer_url",
           "parse_overlays", "reference_speed", "speed_lut"]
