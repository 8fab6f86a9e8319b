"""``pycollide simulate SCENE``: the main job.

The steps, each a function: load the scene and apply the overrides; refuse
bad output paths and overlays; the pre-flight ``check`` (refusing an unsafe
scene unless ``--force``); open the writers; run with the run-time guard
under SIGINT/SIGTERM handlers; close the writers; one summary line.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys

import numpy as np

from ..analysis.check import RunGuard, check_scene
from ..core._hash import set_stop_check
from ..io.output import Output, OutputError, check_target, same_target
from ..io.recording import (DEFAULT_CONNECT_URL, Recorder, ViewerNotListening, connect_url,
                             parse_overlays, parse_viewer_url)
from ..io.trajectory import TrajectoryWriter
from ..scene import INTEGRATORS, SceneError
from ..simulation import InstabilityError, Simulation
from .args import nonneg_int, positive_float, positive_int, scene_from_args
from .errors import (EXIT_INT, EXIT_OK, EXIT_TERM, EXIT_UNSAFE, EXIT_WRITE, CliError, Terminated,
                     print_error, print_warning)

HELP = "run a scene, write a trajectory and/or a recording"


def add_arguments(s) -> None:
    s.add_argument("scene", help="scene file (pycollide 1 format)")
    s.add_argument("--rrd", metavar="OUT.rrd", help="rerun recording to write")
    s.add_argument("--connect", nargs="?", const=DEFAULT_CONNECT_URL, metavar="URL",
                   help="stream live to a running rerun viewer (default %(const)s)")
    s.add_argument("--out", metavar="TRAJ",
                   help="trajectory to write, by extension: .h5/.hdf5/.h5md (H5MD) or .gsd (GSD)")
    s.add_argument("--every", type=positive_int, default=1, metavar="K",
                   help="write every K-th step (step 0 and the last step are always written)")
    s.add_argument("--threads", type=positive_int, metavar="T",
                   help="OpenMP threads (default: OMP_NUM_THREADS, else all cores)")
    s.add_argument("--steps", type=nonneg_int, metavar="N", help="override the scene's steps")
    s.add_argument("--dt", type=positive_float, metavar="H", help="override the scene's dt")
    s.add_argument("--integrator", choices=INTEGRATORS, help="override the scene's integrator")
    s.add_argument("--overlay", default="", metavar="LIST",
                   help="recording overlays, comma separated: cells,contacts,velocities,"
                        "tangential (friction only), or all")
    s.add_argument("--overwrite", action="store_true", help="replace existing output files")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--force", action="store_true", help="run even when the stability check fails")
    s.add_argument("--cg-tol", type=positive_float, default=1e-10, metavar="TOL",
                   help="implicit-euler, implicit-linear: relative residual of the CG solves "
                        "(default %(default)g)")
    s.add_argument("--cg-maxiter", type=positive_int, default=1000, metavar="N",
                   help="implicit-euler, implicit-linear: CG iteration cap per solve "
                        "(default %(default)d)")
    s.add_argument("--newton-tol", type=positive_float, default=1e-9, metavar="TOL",
                   help="implicit-euler: a step converges when the largest Newton step is at "
                        "most TOL x the smallest radius (default %(default)g)")
    s.add_argument("--newton-maxiter", type=positive_int, default=100, metavar="N",
                   help="implicit-euler: Newton iteration cap per step (default %(default)d)")
    s.add_argument("--skin", type=float, default=None, help=argparse.SUPPRESS)


def check_output_path(path: str, overwrite: bool, what: str) -> None:
    """Refuse before the run (CliError): see :func:`pycollide.io.output.check_target`."""
    try:
        check_target(path, what, overwrite)
    except OutputError as e:
        raise CliError(str(e)) from None


TRAJECTORY_FORMATS = {".h5": "h5md", ".hdf5": "h5md", ".h5md": "h5md", ".gsd": "gsd"}


def trajectory_writer(path: str):
    """The writer class for --out PATH, by its extension (CliError for any other)."""
    ext = os.path.splitext(path)[1].lower()
    fmt = TRAJECTORY_FORMATS.get(ext)
    if fmt is None:
        raise CliError(f"--out {path!r}: unknown trajectory extension {ext or '(none)'!r}; "
                       f"use {', '.join(TRAJECTORY_FORMATS)}")
    if fmt == "gsd":
        from ..io.gsd import GSDWriter

        return GSDWriter
    return TrajectoryWriter


def _outputs_and_overlays(args) -> frozenset:
    """Refuse bad output paths, a bad --connect URL and bad overlays (CliError);
    the overlays asked for."""
    if args.out is not None and args.rrd is not None and same_target(args.out, args.rrd):
        raise CliError(f"--out {args.out!r} and --rrd {args.rrd!r} are the same file")
    for path, what in ((args.out, "trajectory"), (args.rrd, "recording")):
        if path is not None:
            check_output_path(path, args.overwrite, what)
    if args.out:
        trajectory_writer(args.out)          # an unknown extension: refused before the run
    if args.connect is not None:
        try:
            parse_viewer_url(connect_url(args.connect))
        except ValueError as e:
            raise CliError(f"--connect: {e}") from None
    if not args.overlay:
        return frozenset()
    try:
        overlays = parse_overlays(args.overlay)
    except ValueError as e:
        raise CliError(f"--overlay: {e}") from None
    if not (args.rrd or args.connect):
        raise CliError("--overlay needs --rrd or --connect")
    return overlays


def _preflight(args, scene) -> bool:
    """``check`` before the run: False when the scene is unsafe and --force is absent."""
    report = check_scene(scene)
    if not report.safe:
        if not args.force:
            print(report.format(), file=sys.stderr)
            print_error(f"{args.scene}: the scene is unsafe for {scene.integrator} at "
                        f"dt={scene.dt:g} (see above); fix it or pass --force")
            return False
        print_warning("running an unsafe scene (--force)")
    elif report.warnings and not args.quiet:
        for p in report.warnings:
            print_warning(f"{p.message}; {p.fix}")
    return True


class _Signals:
    """SIGINT and SIGTERM for the whole command: the handler only records the
    first signal (and counts the others); it never raises, so no signal can be
    swallowed by an ``__del__`` or a weakref callback it happened to interrupt.
    :meth:`check`, called by the stepping loop at safe points, raises
    KeyboardInterrupt or Terminated for it; while the writers flush, close and
    rename, nothing raises and the exit status is the first signal's.  (A parent
    shell may have started us with SIGINT ignored, as a background job: Ctrl-C
    must still stop the run cleanly.)  The previous handlers come back on exit."""

    def __init__(self):
        self.first = None
        self.count = 0

    def _handler(self, signum, frame):
        self.count += 1
        if self.first is None:
            self.first = signum

    def check(self) -> None:
        if self.first is not None:
            raise KeyboardInterrupt() if self.first == signal.SIGINT else Terminated()

    @property
    def status(self):
        if self.first is None:
            return None
        return EXIT_INT if self.first == signal.SIGINT else EXIT_TERM

    @property
    def word(self) -> str:
        return "interrupted" if self.first == signal.SIGINT else "terminated"

    def __enter__(self):
        global LAST_SIGNALS
        self._old = {s: signal.signal(s, self._handler) for s in (signal.SIGTERM, signal.SIGINT)}
        LAST_SIGNALS = self
        # a long kernel call (a step, a list build) stops at its next
        # interrupt poll once a signal is recorded, rather than at its end
        set_stop_check(lambda: self.first is not None)
        return self

    #: give the previous handlers back at the end (cli.main, run as the program,
    #: keeps ours to the process's exit: a late second signal changes nothing)
    restore = True

    def __exit__(self, *exc):
        set_stop_check(None)
        if self.restore:
            for s, old in self._old.items():
                signal.signal(s, old)
        return False


#: the handlers of the last run (cli.main looks at them once more before the exit)
LAST_SIGNALS = None


def _signals():
    return _Signals()


def open_writers(args, scene, overlays) -> list:
    """The writers, each as ``(writer, Output or None)``: the recording first (a
    --connect to nowhere fails fast), then the trajectory, each writing into its
    Output's temporary.  On any failure, whatever was opened is closed and the
    temporaries are removed: nothing is left behind, no user file is touched."""
    pairs = []
    try:
        if args.rrd is not None or args.connect is not None:
            tmp = out = None
            if args.rrd is not None:
                out = Output(args.rrd, "recording", args.overwrite)
                tmp = out.open()
            try:
                rec = Recorder(scene, path=tmp, overlays=overlays, connect=args.connect,
                               name=args.rrd)
            except BaseException:
                if out is not None:
                    out.abandon()
                raise
            pairs.append((rec, out))
        if args.out is not None:
            out = Output(args.out, "trajectory", args.overwrite)
            tmp = out.open()
            try:
                traj = trajectory_writer(args.out)(tmp, scene, overwrite=True, name=args.out)
            except BaseException:
                out.abandon()
                raise
            pairs.append((traj, out))
        return pairs
    except BaseException as err:
        for w, o in pairs:
            try:
                w.close()
            except BaseException:  # noqa: BLE001 - already failing
                pass
            if o is not None:
                o.abandon()
        if isinstance(err, ViewerNotListening):
            raise CliError(f"--connect: {err}") from None
        if isinstance(err, OutputError):
            raise CliError(str(err)) from None
        if isinstance(err, OSError):
            raise CliError(f"cannot create output: {err.strerror or err}") from None
        raise


def _close_writers(pairs, reported) -> tuple:
    """Close every writer and put its file in place: (paths kept, failed?).
    A trajectory is renamed into place also after a write error (it holds the
    frames written before); an incomplete recording is left in its temporary
    and reported.  Every message is one line, each printed once."""
    kept, failed = [], False
    for w, o in pairs:
        err = None
        try:
            w.close()
        except OutputError as e:
            err = e
        except Exception as e:  # noqa: BLE001 - report, keep closing the others
            err = OutputError(f"closing the {type(w).__name__}: {e}")
        if err is not None:
            failed = True
            if str(err) not in reported:
                print_error(str(err))
                reported.add(str(err))
        if o is None:
            continue
        if err is not None and not getattr(w, "keeps_partial", False):
            o.keep()
            print_error(f"the incomplete {o.what} is left in {o.tmp!r}; {o.path!r} was not "
                        "written")
            continue
        try:
            o.commit()
            kept.append(o.path)
        except OutputError as e:
            failed = True
            print_error(str(e))
    return kept, failed


def _progress_bar(args, scene):
    """A tqdm bar on a terminal (None with --quiet or off a terminal)."""
    if args.quiet or not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    return tqdm(total=scene.steps, unit="step", dynamic_ncols=True, file=sys.stderr,
                desc=os.path.basename(args.scene))


def _run(args, scene, sim, writers, overlays, guard, sig, reported) -> int:
    """Step the scene to its end; the exit status, with the one line that explains it."""
    bar = None
    try:
        bar = _progress_bar(args, scene)
        progress = None if bar is None else (lambda done, wall: bar.update(done - bar.n))
        # with nothing written, the guard looks every 100 steps (NaN/inf is
        # caught by the kernels at the step it appears, whatever the cadence)
        stats = sim.run(scene.steps, every=args.every, writers=writers,
                        pairs="contacts" in overlays, cells="cells" in overlays,
                        tangential="tangential" in overlays,
                        progress=progress, guard=guard.check_frame,
                        guard_every=max(args.every, 100), check=sig.check)
        if bar is not None:
            bar.close()
            bar = None
        print(stats.summary())
        if scene.friction is not None:
            e = sim.energy()
            print(f"friction: at the end kinetic {e.kinetic:.6g} (rotational {e.rotational:.6g}), "
                  f"potential {e.potential:.6g} (tangential springs {e.tangential:.6g}), "
                  f"total {e.total:.6g}")
        if scene.integrator in ("implicit-euler", "implicit-linear") and stats.steps:
            cg = sim.cg_stats()
            steps = max(cg["steps"], 1)
            if scene.integrator == "implicit-euler":
                missed = (f", {cg['newton_unconverged']} steps stopped short of it"
                          if cg["newton_unconverged"] else "")
                print(f"implicit-euler: Newton iterations per step mean "
                      f"{cg['newton_total'] / steps:.2f}, max {cg['newton_max']} (converged at "
                      f"max |dx| <= {cg['newton_tol']:g}{missed})")
            capped = f", {cg['unconverged']} solves hit the cap" if cg["unconverged"] else ""
            print(f"{scene.integrator}: CG iterations per step mean {cg['total'] / steps:.1f}, "
                  f"max {cg['max_step']}; per solve max {cg['max']}{capped} "
                  f"(tolerance {args.cg_tol:g})")
        return EXIT_OK
    except (KeyboardInterrupt, Terminated) as e:
        if sig.first is None:   # raised by other code than our handlers (a writer, a test)
            sig.first = signal.SIGINT if isinstance(e, KeyboardInterrupt) else signal.SIGTERM
        return sig.status
    except InstabilityError as e:
        print_error(f"{args.scene}: {e}; stopped (every completed frame was kept)")
        return EXIT_UNSAFE
    except (FloatingPointError, MemoryError) as e:
        # a kernel's refusal mid-run (the hash's extent, a buffer that cannot grow)
        print_error(f"{args.scene}: {e} at step {sim.timestep}; stopped (every completed "
                    "frame was kept)")
        return EXIT_UNSAFE
    except OutputError as e:
        print_error(str(e))
        reported.add(str(e))
        return EXIT_WRITE
    finally:
        if bar is not None:
            bar.close()


def run(args) -> int:
    # float64 edge cases of a forced scene (an energy that overflows, a mass ratio past
    # the range) are caught by the guard and the kernels as values, one line each: no
    # RuntimeWarning on stderr
    with _signals() as sig, np.errstate(all="ignore"):
        return _simulate(args, sig)


def _simulate(args, sig) -> int:
    scene = scene_from_args(args)
    overlays = _outputs_and_overlays(args)
    if "tangential" in overlays and scene.friction is None:
        if args.overlay.strip() == "all":
            overlays = overlays - {"tangential"}      # (all: every overlay the scene has)
        else:
            raise CliError(f"--overlay tangential: {args.scene} has no friction statement")
    if not _preflight(args, scene):
        return EXIT_UNSAFE
    guard = RunGuard(scene)
    try:
        sim = Simulation(scene, threads=args.threads, skin=args.skin, cg_tol=args.cg_tol,
                         cg_maxiter=args.cg_maxiter, newton_tol=args.newton_tol,
                         newton_maxiter=args.newton_maxiter)
    except SceneError as e:
        raise CliError(f"{args.scene}: {e.message}") from None
    except (FloatingPointError, MemoryError) as e:
        # the hash cannot be built for these positions (check's 'extent'; only with --force)
        print_error(f"{args.scene}: the run cannot start: {e}")
        return EXIT_UNSAFE
    if sig.first is None:
        try:
            pairs = open_writers(args, scene, overlays)
        except (KeyboardInterrupt, Terminated) as e:
            # (only from a writer's own code: our handlers never raise)
            if sig.first is None:
                sig.first = signal.SIGINT if isinstance(e, KeyboardInterrupt) else signal.SIGTERM
            pairs = None
    else:
        pairs = None
    if sig.first is not None:
        # a signal before the first step: nothing is kept
        for w, o in pairs or ():
            try:
                w.close()
            except BaseException:  # noqa: BLE001
                pass
            if o is not None:
                o.abandon()
        print_error(f"{sig.word} before the first step; no output was written")
        return sig.status
    for _, o in pairs:
        for old in getattr(o, "stale", ()):
            print_warning(f"{old} is left from a run that was killed; it holds that run's "
                          "frames (docs/format.md section 4, 'Output files')")
    if not args.quiet:
        for _, o in pairs:
            if o is not None:
                print(f"pycollide: writing {o.path} as {os.path.basename(o.tmp)} until the run "
                      "ends", file=sys.stderr)
    reported = set()
    try:
        status = _run(args, scene, sim, [w for w, _ in pairs], overlays, guard, sig, reported)
    except BaseException:
        _close_writers(pairs, reported)     # an unforeseen error: the files still settle
        raise
    # from here on signals are only recorded: the files are closed and renamed whatever comes
    kept, failed = _close_writers(pairs, reported)
    if sig.first is not None:
        print_error(f"{sig.word} at step {sim.timestep}" + (f" ({sig.count} signals)"
                                                             if sig.count > 1 else ""))
        status = sig.status
    elif failed and status == EXIT_OK:
        status = EXIT_WRITE
    if status != EXIT_OK and kept:
        print(f"pycollide: kept the frames completed so far in {', '.join(kept)}",
              file=sys.stderr)
    return status
