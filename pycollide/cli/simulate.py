"""``pycollide simulate SCENE``: the main job.

The steps, each a function: load the scene and apply the overrides; refuse
bad output paths and overlays; the pre-flight ``check`` (refusing an unsafe
scene unless ``--force``); open the writers; run with the run-time guard
under SIGINT/SIGTERM handlers; close the writers; one summary line.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys

from ..analysis.check import RunGuard, check_scene
from ..io.recording import DEFAULT_CONNECT_URL, Recorder, ViewerNotListening, parse_overlays
from ..io.trajectory import TrajectoryWriter
from ..scene import INTEGRATORS, SceneError
from ..simulation import InstabilityError, Simulation
from .args import nonneg_int, positive_float, positive_int, scene_from_args
from .errors import (EXIT_INT, EXIT_OK, EXIT_TERM, EXIT_UNSAFE, CliError, Terminated,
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
                   help="recording overlays, comma separated: cells,contacts,velocities")
    s.add_argument("--overwrite", action="store_true", help="replace existing output files")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--force", action="store_true", help="run even when the stability check fails")
    s.add_argument("--cg-tol", type=positive_float, default=1e-10, metavar="TOL",
                   help="implicit-euler: relative residual of the CG solve (default %(default)g)")
    s.add_argument("--cg-maxiter", type=positive_int, default=1000, metavar="N",
                   help="implicit-euler: CG iteration cap per step (default %(default)d)")
    s.add_argument("--skin", type=float, default=None, help=argparse.SUPPRESS)


def check_output_path(path: str, overwrite: bool, what: str) -> None:
    """Refuse before the run: an existing file without --overwrite, a path we cannot write."""
    if os.path.isdir(path):
        raise CliError(f"{what} {path!r} is a directory")
    if os.path.exists(path) and not overwrite:
        raise CliError(f"{what} {path!r} already exists (use --overwrite to replace it)")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise CliError(f"{what} {path!r}: directory {parent!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK) or (os.path.exists(path) and not os.access(path, os.W_OK)):
        raise CliError(f"{what} {path!r} is not writable")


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
    """Refuse bad output paths and overlays (CliError); the overlays asked for."""
    if args.out and args.rrd and os.path.abspath(args.out) == os.path.abspath(args.rrd):
        raise CliError("--out and --rrd name the same file")
    for path, what in ((args.out, "trajectory"), (args.rrd, "recording")):
        if path:
            check_output_path(path, args.overwrite, what)
    if args.out:
        trajectory_writer(args.out)          # an unknown extension: refused before the run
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


@contextlib.contextmanager
def _signals():
    """SIGTERM raises Terminated; SIGINT raises KeyboardInterrupt (a parent shell may have
    started us with SIGINT ignored, as a background job: Ctrl-C must still stop the run
    cleanly).  The previous handlers come back on exit."""
    def on_term(signum, frame):
        raise Terminated()

    old_term = signal.signal(signal.SIGTERM, on_term)
    old_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old_term)
        signal.signal(signal.SIGINT, old_int)


def open_writers(args, scene, overlays) -> list:
    """The recording first (a --connect to nowhere fails fast, before any file
    exists), then the trajectory.  On any failure, whatever was opened is
    closed and the files this call created are removed: nothing half-written."""
    writers, created = [], []
    try:
        if args.rrd or args.connect:
            # created before the constructor runs: one cut short (a signal,
            # an error) may have made the file already
            if args.rrd and not os.path.exists(args.rrd):
                created.append(args.rrd)
            writers.append(Recorder(scene, path=args.rrd, overlays=overlays, connect=args.connect))
        if args.out:
            existed = os.path.exists(args.out)
            if not existed:
                created.append(args.out)
            writers.append(trajectory_writer(args.out)(args.out, scene, overwrite=args.overwrite))
            if existed:
                created.append(args.out)     # overwritten: ours now (never before it was)
        return writers
    except BaseException as err:
        for w in writers:
            try:
                w.close()
            except Exception:  # noqa: BLE001 - already failing
                pass
        for path in created:
            try:
                os.remove(path)
            except OSError:
                pass
        if isinstance(err, ViewerNotListening):
            raise CliError(f"--connect: {err}") from None
        if isinstance(err, OSError):
            raise CliError(f"cannot create output: {err}") from None
        raise


def _close_writers(writers) -> None:
    for w in writers:
        try:
            w.close()
        except Exception as e:  # noqa: BLE001 - report, keep closing the others
            print_error(f"closing {type(w).__name__}: {e}")


def _progress_bar(args, scene):
    """A tqdm bar on a terminal (None with --quiet or off a terminal)."""
    if args.quiet or not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    return tqdm(total=scene.steps, unit="step", dynamic_ncols=True, file=sys.stderr,
                desc=os.path.basename(args.scene))


def _run(args, scene, sim, writers, overlays, guard) -> int:
    """Step the scene to its end; the exit status, with the one line that explains it."""
    bar = None
    try:
        bar = _progress_bar(args, scene)
        progress = None if bar is None else (lambda done, wall: bar.update(done - bar.n))
        # with nothing written, the guard looks every 100 steps (NaN/inf is
        # caught by the kernels at the step it appears, whatever the cadence)
        stats = sim.run(scene.steps, every=args.every, writers=writers,
                        pairs="contacts" in overlays, cells="cells" in overlays,
                        progress=progress, guard=guard.check_frame,
                        guard_every=max(args.every, 100))
        if bar is not None:
            bar.close()
            bar = None
        print(stats.summary())
        if scene.integrator == "implicit-euler" and stats.steps:
            cg = sim.cg_stats()
            capped = f", {cg['unconverged']} steps hit the cap" if cg["unconverged"] else ""
            print(f"implicit-euler: CG iterations per step mean {cg['total'] / stats.steps:.1f}, "
                  f"max {cg['max']}{capped} (tolerance {args.cg_tol:g})")
        return EXIT_OK
    except KeyboardInterrupt:
        print_error(f"interrupted at step {sim.timestep}")
        return EXIT_INT
    except Terminated:
        print_error(f"terminated at step {sim.timestep}")
        return EXIT_TERM
    except InstabilityError as e:
        print_error(f"{args.scene}: {e}; stopped (every completed frame was kept)")
        return EXIT_UNSAFE
    finally:
        if bar is not None:
            bar.close()
        _close_writers(writers)


def run(args) -> int:
    scene = scene_from_args(args)
    overlays = _outputs_and_overlays(args)
    if not _preflight(args, scene):
        return EXIT_UNSAFE
    guard = RunGuard(scene)
    try:
        sim = Simulation(scene, threads=args.threads, skin=args.skin, cg_tol=args.cg_tol,
                         cg_maxiter=args.cg_maxiter)
    except SceneError as e:
        raise CliError(f"{args.scene}: {e.message}") from None
    with _signals():
        try:
            # (open_writers removes what it created if this is cut short)
            writers = open_writers(args, scene, overlays)
        except (KeyboardInterrupt, Terminated) as e:
            # a signal while the outputs were being opened: no step was run,
            # nothing is kept, and the message is the usual one, not a traceback
            interrupted = isinstance(e, KeyboardInterrupt)
            print_error(f"{'interrupted' if interrupted else 'terminated'} before the first step; "
                        "no output was written")
            return EXIT_INT if interrupted else EXIT_TERM
        status = _run(args, scene, sim, writers, overlays, guard)
    if status != EXIT_OK:
        written = [p for p in (args.out, args.rrd) if p]
        if written:
            print(f"pycollide: kept the frames completed so far in {', '.join(written)}",
                  file=sys.stderr)
    return status
