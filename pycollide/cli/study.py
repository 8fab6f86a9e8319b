"""``pycollide study SCENE``: the work-precision report (:mod:`pycollide.analysis.study`)."""
from __future__ import annotations

import math
import os
import sys

import numpy as np

from ..analysis.study import DEFAULT_DTS, StudyError, parse_dts, study
from ..io.output import OutputError, check_directory
from .args import positive_int, scene_from_args
from .errors import EXIT_OK, CliError

HELP = "error against run time (work-precision) report"


def add_arguments(parser) -> None:
    """``pycollide study`` arguments."""
    parser.description = ("Work-precision study: runs the scene with each integrator at each dt, "
                          "measures the error against a reference solution and the run time, "
                          "writes a table (printed and CSV) and a log-log plot.")
    parser.add_argument("scene", help="scene file (pycollide 1 format)")
    parser.add_argument("--integrators", metavar="A,B,...",
                        help="integrators to compare (default: all in this build)")
    g = parser.add_mutually_exclusive_group()
    g.add_argument("--dts", metavar="LIST", help="time steps, comma separated")
    g.add_argument("--dt-range", nargs=3, metavar=("MIN", "MAX", "N"),
                   help="N log-spaced time steps from MIN to MAX "
                        f"(default: {DEFAULT_DTS} from scene dt / 10 to scene dt)")
    parser.add_argument("--horizon", type=float, metavar="T",
                        help="simulated seconds per run (default: the scene's steps x dt)")
    parser.add_argument("--out", metavar="DIR",
                        help="output and cache directory (default: SCENE-NAME.study)")
    parser.add_argument("--threads", type=positive_int, metavar="T",
                        help="threads in all (default: OMP_NUM_THREADS, else all cores); each "
                             "of the W parallel runs gets max(1, T // W)")
    parser.add_argument("--workers", type=positive_int, metavar="W",
                        help="parallel runs (processes; default: min(T, cores, runs))")
    parser.add_argument("--repeat", type=positive_int, default=3, metavar="N",
                        help="timed repetitions of each run, at least (default %(default)s)")
    parser.add_argument("--min-time", type=float, default=0.2, metavar="S",
                        help="repeat each timed run until S seconds in all (default %(default)s)")
    parser.add_argument("--diverge-at", type=float, default=0.01, metavar="F",
                        help="separation, as a fraction of the smallest radius, at which runs "
                             "count as diverged (numerical reference; default %(default)s)")
    parser.add_argument("--no-plot", action="store_true", help="do not write the PNG")
    parser.add_argument("--quiet", action="store_true", help="no progress lines on stderr")


def run(args) -> int:
    """Run ``pycollide study``: 0 done; a bad argument or scene is a CliError (exit 2)."""
    try:
        dts = None
        if args.dts:
            dts = parse_dts(args.dts)
        elif args.dt_range:
            try:
                lo, hi, n = float(args.dt_range[0]), float(args.dt_range[1]), int(args.dt_range[2])
            except ValueError:
                raise StudyError("--dt-range: expected MIN MAX N (two numbers and an integer)") \
                    from None
            if not (0 < lo < hi and math.isfinite(hi)) or n < 2:
                raise StudyError("--dt-range: need 0 < MIN < MAX and N >= 2")
            dts = list(np.geomspace(hi, lo, n))
        integrators = None
        if args.integrators:
            integrators = [s.strip() for s in args.integrators.split(",") if s.strip()]
        if args.threads is not None and args.threads < 1:
            raise StudyError("--threads must be >= 1")
        if args.workers is not None and args.workers < 1:
            raise StudyError("--workers must be >= 1")
        if args.repeat < 1 or not (args.min_time >= 0):
            raise StudyError("--repeat must be >= 1 and --min-time >= 0")
        out = args.out
        if out is None:
            out = os.path.splitext(os.path.basename(args.scene))[0] + ".study"
        check_directory(out, "--out")
        log = (lambda msg: None) if args.quiet else (lambda msg: print(msg, file=sys.stderr,
                                                                       flush=True))
        scene = scene_from_args(args)          # after the arguments: their errors come first
        res = study(scene, args.scene, integrators=integrators, dts=dts, horizon=args.horizon,
                    out=out, threads=args.threads, workers=args.workers,
                    repeat=args.repeat, min_time=args.min_time, diverge_at=args.diverge_at,
                    plot=not args.no_plot, log=log)
    except (StudyError, OutputError) as e:
        raise CliError(str(e)) from None
    except OSError as e:
        raise CliError(f"study output {e.filename or args.out!r}: {e.strerror or e}") from None
    print(res.report, end="")
    return EXIT_OK
