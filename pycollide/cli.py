"""The ``pycollide`` command line (SPEC section 3).

Exit codes: 0 success; 1 ``check`` found the scene unsafe / a run went
unstable; 2 bad input (scene file, arguments, output paths) -- nothing was
written; 130 interrupted (Ctrl-C); 143 terminated (SIGTERM).  A run that stops
early keeps every frame it completed.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
from typing import Optional

EXIT_OK, EXIT_UNSAFE, EXIT_USAGE, EXIT_INT, EXIT_TERM = 0, 1, 2, 130, 143


class CliError(Exception):
    """A user error: printed as one line, exit 2, nothing written."""


class Terminated(BaseException):
    """Raised by the SIGTERM handler so that writers close cleanly."""


def _err(msg: str) -> None:
    print(f"pycollide: error: {msg}", file=sys.stderr)


def _int_at_least(minimum: int, wording: str):
    """An argparse type: an integer >= minimum, with one clear message otherwise."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            v = None
        if v is None or v < minimum:
            raise argparse.ArgumentTypeError(f"expected {wording}, got {text!r}")
        return v

    return parse


_positive_int = _int_at_least(1, "a positive integer")
_nonneg_int = _int_at_least(0, "an integer >= 0")


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (v > 0 and v != float("inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return v


def _version_line() -> str:
    from .simulation import build_info

    info = build_info()
    omp = "OpenMP on" if info["openmp"] else "OpenMP OFF (serial build)"
    return f"pycollide {info['version']} ({omp}, {info['threads']} threads, {info['cores']} cores)"


class _VersionAction(argparse.Action):
    def __init__(self, option_strings, dest, **kw):
        super().__init__(option_strings, dest, nargs=0, help="show version, OpenMP and threads")

    def __call__(self, parser, namespace, values, option_string=None):
        print(_version_line())
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    from .scene import INTEGRATORS

    p = argparse.ArgumentParser(prog="pycollide", description="Deterministic 2-D disc collisions.")
    p.add_argument("--version", action=_VersionAction)
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    s = sub.add_parser("simulate", help="run a scene, write a trajectory and/or a recording")
    s.add_argument("scene", help="scene file (pycollide 1 format)")
    s.add_argument("--rrd", metavar="OUT.rrd", help="rerun recording to write")
    s.add_argument("--connect", nargs="?", const="rerun+http://127.0.0.1:9876/proxy", metavar="URL",
                   help="stream live to a running rerun viewer (default %(const)s)")
    s.add_argument("--out", metavar="TRAJ.h5", help="H5MD trajectory to write")
    s.add_argument("--every", type=_positive_int, default=1, metavar="K",
                   help="write every K-th step (step 0 and the last step are always written)")
    s.add_argument("--threads", type=_positive_int, metavar="T",
                   help="OpenMP threads (default: OMP_NUM_THREADS, else all cores)")
    s.add_argument("--steps", type=_nonneg_int, metavar="N", help="override the scene's steps")
    s.add_argument("--dt", type=_positive_float, metavar="H", help="override the scene's dt")
    s.add_argument("--integrator", choices=INTEGRATORS, help="override the scene's integrator")
    s.add_argument("--overlay", default="", metavar="LIST",
                   help="recording overlays, comma separated: cells,contacts,velocities")
    s.add_argument("--overwrite", action="store_true", help="replace existing output files")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--force", action="store_true", help="run even when the stability check fails")
    s.add_argument("--cg-tol", type=_positive_float, default=1e-10, metavar="TOL",
                   help="implicit-euler: relative residual of the CG solve (default %(default)g)")
    s.add_argument("--cg-maxiter", type=_positive_int, default=1000, metavar="N",
                   help="implicit-euler: CG iteration cap per step (default %(default)d)")
    s.add_argument("--skin", type=float, default=None, help=argparse.SUPPRESS)
    s.set_defaults(func=cmd_simulate)

    i = sub.add_parser("info", help="version, OpenMP and thread count")
    i.set_defaults(func=lambda args: print(_version_line()) or 0)

    from . import generate

    g = sub.add_parser("generate", help="write a scene file (gas, pile, two-body, rest)")
    generate.add_arguments(g)
    g.set_defaults(func=generate.run)

    v = sub.add_parser("view", help="open a recording in the rerun viewer")
    v.add_argument("rrd", help="recording file")
    v.add_argument("--bind", default="127.0.0.1", help="address the viewer binds (default %(default)s)")
    v.add_argument("--port", type=int, default=None)
    v.set_defaults(func=cmd_view)

    for name, help_ in (("check", "stability and extreme-case report (exit 1 when unsafe)"),
                        ("study", "error against run time (work-precision) report")):
        try:
            mod = __import__(f"pycollide.{name}", fromlist=["add_arguments"])
        except ImportError:
            continue
        c = sub.add_parser(name, help=help_)
        mod.add_arguments(c)
        c.set_defaults(func=mod.run)
    return p


def _check_output_path(path: str, overwrite: bool, what: str) -> None:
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


def scene_from_args(args):
    """Load args.scene and apply the command line's --steps/--dt/--integrator
    (those present on args).  Any problem is a CliError with one line."""
    from .scene import SceneError
    from .scenefile import load_scene

    try:
        scene = load_scene(args.scene)
    except SceneError as e:
        raise CliError(str(e)) from None
    changes = {k: getattr(args, k) for k in ("steps", "dt", "integrator")
               if getattr(args, k, None) is not None}
    if changes:
        try:
            scene = scene.replace(**changes)
        except SceneError as e:
            raise CliError(f"command line override: {e.message}") from None
    return scene


def cmd_simulate(args) -> int:
    from .scene import SceneError

    scene = scene_from_args(args)
    if args.out and args.rrd and os.path.abspath(args.out) == os.path.abspath(args.rrd):
        raise CliError("--out and --rrd name the same file")
    for path, what in ((args.out, "trajectory"), (args.rrd, "recording")):
        if path:
            _check_output_path(path, args.overwrite, what)
    overlays = frozenset()
    if args.overlay:
        from .recording import parse_overlays

        try:
            overlays = parse_overlays(args.overlay)
        except ValueError as e:
            raise CliError(f"--overlay: {e}") from None
        if not (args.rrd or args.connect):
            raise CliError("--overlay needs --rrd or --connect")

    guard = None
    try:
        from . import check as check_mod
    except ImportError:
        check_mod = None
    if check_mod is not None:
        report = check_mod.check_scene(scene)
        if not report.safe:
            if not args.force:
                print(report.format(), file=sys.stderr)
                _err(f"{args.scene}: the scene is unsafe for {scene.integrator} at dt={scene.dt:g} "
                     "(see above); fix it or pass --force")
                return EXIT_UNSAFE
            print("pycollide: warning: running an unsafe scene (--force)", file=sys.stderr)
        elif report.warnings and not args.quiet:
            for p in report.warnings:
                print(f"pycollide: warning: {p.message}; {p.fix}", file=sys.stderr)
        guard = check_mod.RunGuard(scene)

    from .simulation import InstabilityError, Simulation

    try:
        sim = Simulation(scene, threads=args.threads, skin=args.skin, cg_tol=args.cg_tol,
                         cg_maxiter=args.cg_maxiter)
    except SceneError as e:
        raise CliError(f"{args.scene}: {e.message}") from None
    writers = []
    status = EXIT_OK
    old_term = signal.getsignal(signal.SIGTERM)

    def on_term(signum, frame):
        raise Terminated()

    signal.signal(signal.SIGTERM, on_term)
    # a parent shell may have started us with SIGINT ignored (background job): Ctrl-C must stop
    # the run cleanly, so take it back
    old_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    bar = None
    try:
        # (_open_writers removes what it created if this is cut short)
        writers = _open_writers(args, scene, overlays)
    except BaseException as e:
        signal.signal(signal.SIGTERM, old_term)
        signal.signal(signal.SIGINT, old_int)
        if not isinstance(e, (KeyboardInterrupt, Terminated)):
            raise
        # a signal while the outputs were being opened: no step was run,
        # nothing is kept, and the message is the usual one, not a traceback
        interrupted = isinstance(e, KeyboardInterrupt)
        _err(f"{'interrupted' if interrupted else 'terminated'} before the first step; "
             "no output was written")
        return EXIT_INT if interrupted else EXIT_TERM
    try:
        progress = None
        if not args.quiet and sys.stderr.isatty():
            from tqdm import tqdm

            bar = tqdm(total=scene.steps, unit="step", dynamic_ncols=True, file=sys.stderr,
                       desc=os.path.basename(args.scene))

            def progress(done, wall):
                bar.update(done - bar.n)

        need_pairs = "contacts" in overlays
        need_cells = "cells" in overlays
        # with nothing written, the guard looks every 100 steps (NaN/inf is
        # caught by the kernels at the step it appears, whatever the cadence)
        stats = sim.run(scene.steps, every=args.every, writers=writers, pairs=need_pairs,
                        cells=need_cells, progress=progress,
                        guard=guard.check_frame if guard is not None else None,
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
    except KeyboardInterrupt:
        status = EXIT_INT
        _err(f"interrupted at step {sim.timestep}")
    except Terminated:
        status = EXIT_TERM
        _err(f"terminated at step {sim.timestep}")
    except InstabilityError as e:
        status = EXIT_UNSAFE
        _err(f"{args.scene}: {e}; stopped (every completed frame was kept)")
    finally:
        if bar is not None:
            bar.close()
        for w in writers:
            try:
                w.close()
            except Exception as e:  # noqa: BLE001 - report, keep closing the others
                _err(f"closing {type(w).__name__}: {e}")
        signal.signal(signal.SIGTERM, old_term)
        signal.signal(signal.SIGINT, old_int)
    if status != EXIT_OK:
        written = [p for p in (args.out, args.rrd) if p]
        if written:
            print(f"pycollide: kept the frames completed so far in {', '.join(written)}", file=sys.stderr)
    return status


def _open_writers(args, scene, overlays) -> list:
    """The recording first (a --connect to nowhere fails fast, before any file
    exists), then the trajectory.  On any failure, whatever was opened is
    closed and the files this call created are removed: nothing half-written."""
    from .recording import Recorder, ViewerNotListening
    from .trajectory import TrajectoryWriter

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
            writers.append(TrajectoryWriter(args.out, scene, overwrite=args.overwrite))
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


def cmd_view(args) -> int:
    from .viewer import view

    return view(args.rrd, bind=args.bind, port=args.port)


def main(argv: Optional[list] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except CliError as e:
        _err(str(e))
        return EXIT_USAGE
    except KeyboardInterrupt:
        return EXIT_INT


if __name__ == "__main__":
    sys.exit(main())
