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
import warnings
from typing import Optional

from . import check, generate, info, simulate, study, view
from ..core.threads import ThreadCapWarning
from .errors import EXIT_INT, EXIT_USAGE, EXIT_WRITE, CliError, Terminated, print_error, print_warning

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


class _Parser(argparse.ArgumentParser):
    """argparse with the command line's one error line: ``pycollide: error: ...``
    and a pointer to ``--help`` instead of the usage block, exit 2."""

    def error(self, message):
        print_error(f"{message} (see {self.prog} --help)")
        self.exit(EXIT_USAGE)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="pycollide", description="Deterministic 2-D disc collisions.")
    p.add_argument("--version", action=_VersionAction)
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name, module in COMMANDS.items():
        c = sub.add_parser(name, help=module.HELP)
        module.add_arguments(c)
        c.set_defaults(func=module.run)
    return p


def main(argv: Optional[list] = None) -> int:
    """Run the command line; the exit status.  Run as the program (``argv`` None),
    ``simulate`` ends the process itself once its outputs are settled (see below)."""
    if argv is None:
        # the program: simulate keeps its recording-only handlers to the very end
        simulate._Signals.restore = False
    status = _main(argv)
    if argv is None and _ran[-1:] == ["simulate"]:
        # The outputs are settled and the status is known.  Python's teardown
        # gives SIGINT/SIGTERM their default action back, so a late second
        # signal would kill the process with another status; and a trajectory
        # HDF5 failed to write (a disk filled by someone else) could crash the
        # interpreter's exit (h5py would try the writes again).  End here; a
        # signal that came after the status was set still sets it.
        sig = simulate.LAST_SIGNALS
        if sig is not None and sig.first is not None and status == 0:
            print_error(f"{sig.word} as the run ended (its outputs are complete)")
            status = sig.status
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(status)
    return status


_ran: list = []


def _main(argv: Optional[list]) -> int:
    with warnings.catch_warnings():
        # a capped thread request is one line, once a run (the same cap may
        # be met by the version line and by the simulation both)
        warnings.simplefilter("once", ThreadCapWarning)
        shown = warnings.showwarning

        def show(message, category, *rest, **kw):
            if issubclass(category, ThreadCapWarning):
                print_warning(str(message))
            else:
                shown(message, category, *rest, **kw)

        warnings.showwarning = show
        parser = build_parser()
        args = parser.parse_args(argv)
        _ran.append(args.command)
        try:
            return int(args.func(args) or 0)
        except CliError as e:
            print_error(str(e))
            return EXIT_USAGE
        except KeyboardInterrupt:
            return EXIT_INT
        except BrokenPipeError:
            # The reader of stdout went away (`pycollide check s.txt | head`):
            # silence the exit-time flush, as Python's documentation recommends,
            # and report the unwritten output with its exit code.
            _stdout_to_devnull()
            return EXIT_WRITE


def _stdout_to_devnull() -> None:
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


if __name__ == "__main__":
    sys.exit(main())
