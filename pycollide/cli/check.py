"""``pycollide check SCENE``: the stability and extreme-case report."""
from __future__ import annotations

import json

from ..analysis.check import check_scene
from ..scene import INTEGRATORS
from .args import nonneg_int, positive_float, scene_from_args
from .errors import EXIT_OK, EXIT_UNSAFE

HELP = "stability and extreme-case report (exit 1 when unsafe)"


def add_arguments(parser) -> None:
    parser.description = ("Stability and extreme-case report for a scene: stiffness and stable dt "
                          "per integrator, steps per contact, tunnelling, initial overlaps, hash "
                          "crowding, float64 precision.  Exit 0 when safe, 1 when unsafe, 2 on a "
                          "bad scene.")
    parser.add_argument("scene", help="scene file (pycollide 1 format)")
    parser.add_argument("--integrator", choices=INTEGRATORS, help="override the scene's integrator")
    parser.add_argument("--dt", type=positive_float, metavar="H", help="override the scene's dt")
    parser.add_argument("--steps", type=nonneg_int, metavar="N", help="override the scene's steps")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")


def run(args) -> int:
    rep = check_scene(scene_from_args(args))
    if getattr(args, "json", False):
        print(json.dumps(rep.to_dict(), indent=1))
    else:
        print(rep.format())
    return EXIT_OK if rep.safe else EXIT_UNSAFE
