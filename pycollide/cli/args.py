"""Argument types and the scene loader shared by the commands."""
from __future__ import annotations

import argparse

from ..io.scenefile import load_scene
from ..scene import SceneError
from .errors import CliError


#: the largest integer an option takes: the extension counts steps in int64
MAX_INT = 2**63 - 1


def int_at_least(minimum: int, wording: str, maximum: int = MAX_INT):
    """An argparse type: an integer in [minimum, maximum] (decimal digits; not
    ``1e30``), with one clear message otherwise (argparse: exit 2)."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            v = None
        if v is None or v < minimum:
            raise argparse.ArgumentTypeError(f"expected {wording}, got {text!r}")
        if v > maximum:
            raise argparse.ArgumentTypeError(f"expected {wording} <= {maximum}, got {text!r}")
        return v

    return parse


positive_int = int_at_least(1, "a positive integer")
nonneg_int = int_at_least(0, "an integer >= 0")


def positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (v > 0 and v != float("inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return v


def scene_from_args(args):
    """Load args.scene and apply the command line's --steps/--dt/--integrator
    (those present on args).  Any problem is a CliError with one line."""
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
            given = " ".join(f"--{k} {v}" for k, v in changes.items())
            raise CliError(f"{args.scene}: with {given}: {e.message}") from None
    return scene
