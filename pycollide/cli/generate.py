"""``pycollide generate KIND``: write a generated scene (:mod:`pycollide.generate`) as a file."""
from __future__ import annotations

import inspect
import os
import re
import sys

from ..generate import KINDS
from ..io.output import Output, OutputError
from ..io.scenefile import write_scene
from ..scene import INTEGRATORS, SceneError
from .errors import EXIT_USAGE, print_error

HELP = "write a scene file (gas, pile, two-body, rest, incline, hopper)"


#: option dest -> (flag, type, help); only options a kind's function accepts apply to it.
_OPTIONS = {
    "n": ("--n", int, "number of discs (gas, pile, incline, hopper)"),
    "seed": ("--seed", int, "random seed (gas, pile, hopper)"),
    "area_fraction": ("--area-fraction", float, "disc area / box area (gas)"),
    "radius": ("--radius", float, "disc radius [m]"),
    "mass": ("--mass", float, "disc mass [kg]"),
    "stiffness": ("--stiffness", float, "contact stiffness K [N/m] (gas, pile, two-body, "
                  "hopper; hopper's default: 1e5 per kg, raised as its fall needs)"),
    "wall_stiffness": ("--wall-stiffness", float, "wall or segment stiffness [N/m] (pile, rest, "
                       "incline, hopper)"),
    "angle": ("--angle", float, "slope angle (incline) or funnel wall angle (hopper) from the "
              "horizontal [degrees]"),
    "opening": ("--opening", float, "funnel opening D [m] (hopper)"),
    "length": ("--length", float, "slope length [m] (incline)"),
    "polydispersity": ("--polydispersity", float, "radius spread, radii in r [1 - p, 1 + p] "
                       "(pile, hopper)"),
    "damping": ("--damping", float, "contact damping C [N s/m]"),
    "restitution": ("--restitution", float, "restitution setting the damping (pile, incline, "
                    "hopper)"),
    "friction": ("--friction", float, "Coulomb coefficient MU: adds 'friction MU [KT [CT]]' "
                 "(pile, incline, hopper)"),
    "tangential_stiffness": ("--tangential-stiffness", float, "friction's KT [N/m] (pile, "
                             "hopper; default 2K/7)"),
    "tangential_damping": ("--tangential-damping", float, "friction's CT [N s/m] (pile, "
                           "hopper; default C/2; needs --tangential-stiffness)"),
    "v": ("--v", float, "approach speed of each disc [m/s] (two-body)"),
    "gap": ("--gap", float, "initial surface gap [m] (two-body)"),
    "amplitude": ("--amplitude", float, "release height above equilibrium, as a fraction "
                                       "of the equilibrium overlap, |a| < 1 (rest)"),
    "dt": ("--dt", float, "time step [s] (hopper's default: 2e-4, lowered as its K, "
           "lightest discs and fall need)"),
    "steps": ("--steps", int, "number of steps (hopper's default: a duration of 4 s x "
              "sqrt(radius / 0.5 m))"),
}


def add_arguments(parser) -> None:
    """Add ``pycollide generate`` arguments to an argparse (sub)parser."""
    parser.add_argument("kind", choices=list(KINDS), help="which scene to generate")
    for dest, (flag, typ, text) in _OPTIONS.items():
        parser.add_argument(flag, dest=dest, type=typ, default=None, help=text)
    parser.add_argument("--integrator", choices=INTEGRATORS, default=None,
                        help="time integrator (default: velocity-verlet)")
    parser.add_argument("--overlaps", action="store_true", default=None,
                        help="gas: uniform random positions, overlaps allowed")
    parser.add_argument("--closed-top", dest="closed_top", action="store_true", default=None,
                        help="pile: close the box above the discs")
    parser.add_argument("--out", default=None, metavar="FILE",
                        help="scene file to write (default: standard output)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace FILE if it exists")


def _command(kind: str, kwargs: dict) -> str:
    """The canonical command line that makes this scene (for the file's comment header)."""
    parts = ["pycollide", "generate", kind]
    for dest, value in kwargs.items():
        flag = _OPTIONS[dest][0] if dest in _OPTIONS else "--" + dest.replace("_", "-")
        parts.append(flag if value is True else f"{flag} {value}")
    return " ".join(parts)


def _with_flags(message: str) -> str:
    """A generator's message with its parameter names (``wall_stiffness``) written
    as the command line's options (``--wall-stiffness``); a name inside quotes
    (the scene statement 'friction MU ...'), between bars or joined to another
    word stays."""
    for dest, (flag, _, _) in _OPTIONS.items():
        message = re.sub(rf"(?<![\w'=|-]){dest}(?![\w'=|-])", flag, message)
    return message


def run(args) -> int:
    """Run ``pycollide generate``; returns the exit status (0 ok, 1 the file could not
    be written, 2 bad parameters or an output refused: it exists, it is no regular file).  Messages go to stderr as ``pycollide: error: ...``."""
    func = KINDS[args.kind]
    accepted = inspect.signature(func).parameters
    names = list(_OPTIONS) + ["integrator", "overlaps", "closed_top"]
    kwargs = {k: getattr(args, k) for k in names if getattr(args, k, None) is not None}
    unknown = [k for k in kwargs if k not in accepted]
    if unknown:
        flags = ", ".join(_OPTIONS[k][0] if k in _OPTIONS else "--" + k.replace("_", "-")
                          for k in unknown)
        return _error(f"{flags} does not apply to '{args.kind}'", 2)
    try:
        scene = func(**kwargs)
    except (ValueError, SceneError) as e:
        return _error(f"generate {args.kind}: {_with_flags(str(e))}", 2)
    comment = f"made by: {_command(args.kind, kwargs)}"
    if args.out is None:
        try:
            write_scene(scene, sys.stdout, comment=comment)
            sys.stdout.flush()
        except BrokenPipeError:
            # The reader went away (`| head`): silence the exit-time flush, as Python's
            # documentation recommends, and report failure quietly.
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            return 1
        return 0
    # the one writer layer: refused before anything is written (exists, a link, a
    # device...: exit 2), written to a temporary beside it, renamed into place
    out = Output(args.out, "scene file", args.overwrite)
    try:
        tmp = out.open()
    except OutputError as e:
        return _error(str(e), EXIT_USAGE)
    try:
        with open(tmp, "w", encoding="utf-8", newline="\n") as f:
            write_scene(scene, f, comment=comment)
            f.flush()
            os.fsync(f.fileno())
    except BaseException as e:
        out.abandon()
        if isinstance(e, OSError):
            return _error(f"cannot write {args.out}: {e.strerror or e}", 1)
        raise
    try:
        out.commit()
    except OutputError as e:
        return _error(str(e), 1)
    return 0


def _error(message: str, code: int) -> int:
    print_error(message)
    return code
