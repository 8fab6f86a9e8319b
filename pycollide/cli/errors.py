"""The command line's exit codes, its user-error exception and its one error printer.

Every command returns one of :data:`EXIT_CODES`; every failure a user can
cause is printed by :func:`print_error` as one line on stderr.
"""
from __future__ import annotations

import sys

EXIT_OK = 0        #: done; ``check``: the scene is safe
EXIT_UNSAFE = 1    #: ``check`` found the scene unsafe, or a run went unstable (frames kept)
EXIT_WRITE = 1     #: an output could not be written (a full disk, an I/O error); same code
EXIT_USAGE = 2     #: bad input (scene file, arguments, output paths): nothing was written
EXIT_NO_DISPLAY = 3  #: ``view``: no display to open the viewer on (io.viewer)
EXIT_INT = 130     #: interrupted (Ctrl-C); every completed frame kept
EXIT_TERM = 143    #: terminated (SIGTERM); every completed frame kept

EXIT_CODES = {
    EXIT_OK: "done (check: safe)",
    EXIT_UNSAFE: "unsafe scene, instability, or an output that could not be written "
                 "(a full disk: one line names the file; every frame written before is kept)",
    EXIT_USAGE: "bad input: scene file, arguments or output paths (an output that exists, "
                "is no regular file, or is being written by another run); nothing written",
    EXIT_NO_DISPLAY: "view: no display to open the rerun viewer on",
    EXIT_INT: "interrupted (Ctrl-C)",
    EXIT_TERM: "terminated (SIGTERM)",
}


class CliError(Exception):
    """A user error: printed as one line, exit 2, nothing written."""


class Terminated(BaseException):
    """Raised by the SIGTERM handler so that writers close cleanly."""


def print_error(msg: str) -> None:
    """The one error line: ``pycollide: error: MSG`` on stderr."""
    print(f"pycollide: error: {msg}", file=sys.stderr)


def print_warning(msg: str) -> None:
    print(f"pycollide: warning: {msg}", file=sys.stderr)
