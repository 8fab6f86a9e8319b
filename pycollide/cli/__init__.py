"""The ``pycollide`` command line: one module per command, each with ``HELP``,
``add_arguments(parser)`` and ``run(args) -> exit status``.

Exit codes are :data:`pycollide.cli.errors.EXIT_CODES`; a user error is a
:class:`~pycollide.cli.errors.CliError`, printed as one line by
:func:`~pycollide.cli.errors.print_error`, exit 2.  A run that stops early
keeps every frame it completed.
"""
from __future__ import annotations

import argparse
import os
import sys
from typing import Optional

from . import check, generate, info, simulate, study, view
from .errors import EXIT_INT, EXIT_USAGE, CliError, Terminated, print_error

__all__ = ["main", "build_parser", "COMMANDS", "CliError", "Terminated"]

#: name -> module, in the order ``pycollide --help`` lists them
COMMANDS = {"simulate": simulate, "info": info, "generate": generate, "view": view,
            "check": check, "study": study}


class _VersionAction(argparse.Action):
    def __init__(self, option_strings, dest, **kw):
        super().__init__(option_strings, dest, nargs=0, help="show version, OpenMP and threads")

    def __call__(self, parser, namespace, values, option_string=None):
        print(info.version_line())
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="pycollide", description="Deterministic 2-D disc collisions.")
    p.add_argument("--version", action=_VersionAction)
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, module in COMMANDS.items():
        c = sub.add_parser(name, help=module.HELP)
        module.add_arguments(c)
        c.set_defaults(func=module.run)
    return p


def main(argv: Optional[list] = None) -> int:
    status = _main(argv)
    if argv is None:
        # run as the program: a trajectory HDF5 failed to write (a disk filled
        # by someone else) must not crash the interpreter's exit (h5py would
        # try the writes again and can segfault): the outputs are settled, end here
        trajectory = sys.modules.get("pycollide.io.trajectory")
        if trajectory is not None and trajectory.BROKEN:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(status)
    return status


def _main(argv: Optional[list]) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except CliError as e:
        print_error(str(e))
        return EXIT_USAGE
    except KeyboardInterrupt:
        return EXIT_INT


if __name__ == "__main__":
    sys.exit(main())
