"""Open a recording in the Rerun viewer (``pycollide view OUT.rrd``).

The viewer is the ``rerun`` executable that ships with the ``rerun-sdk`` wheel
(found in its ``rerun_cli`` package, next to ``sys.executable``, or on PATH).
It always gets ``--bind 127.0.0.1``: the executable's own default is 0.0.0.0,
which would expose its gRPC server to the network.

Exit codes of :func:`view`: the viewer's own exit status once its window is
closed (0 normally), 2 when the file does not exist or no ``rerun`` executable
is found, 3 when there is no display to open a window on (Linux/BSD without
``DISPLAY`` or ``WAYLAND_DISPLAY``), 130 on Ctrl-C.  Without a display, render a
picture instead: ``python tools/render_rrd.py OUT.rrd --step N --out pic.png``.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Optional

EXIT_NO_FILE = 2
EXIT_NO_DISPLAY = 3


def find_rerun() -> Optional[str]:
    """Path of the ``rerun`` executable, or None.

    Prefers the native binary inside the wheel's ``rerun_cli`` package (the
    ``bin/rerun`` next to ``sys.executable`` is a Python shim that starts it as
    a child process, which a signal to the shim can orphan), then the one next
    to ``sys.executable``, then PATH.  ``RERUN_CLI_PATH`` overrides all three.
    """
    if os.environ.get("RERUN_CLI_PATH"):
        return os.environ["RERUN_CLI_PATH"]
    exe = "rerun.exe" if sys.platform.startswith("win") else "rerun"
    candidates = []
    try:
        import rerun_cli  # the wheel's package holding the native binary

        candidates.append(Path(rerun_cli.__file__).parent / exe)
    except ImportError:
        pass
    candidates.append(Path(sys.executable).parent / exe)
    for c in candidates:
        if c.is_file() and os.access(c, os.X_OK):
            return str(c)
    return shutil.which("rerun")


def spawn_allowed() -> bool:
    """True when a viewer window can be opened here.

    On Linux and other X11/Wayland systems that needs ``DISPLAY`` or
    ``WAYLAND_DISPLAY``; macOS and Windows always have a desktop session.
    ``PYCOLLIDE_NO_VIEWER=1`` forbids it everywhere (for CI and tests).
    """
    if os.environ.get("PYCOLLIDE_NO_VIEWER", "") not in ("", "0"):
        return False
    if sys.platform == "darwin" or sys.platform.startswith("win"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def no_display_message(path) -> str:
    return (f"pycollide view: cannot open a viewer window: no display "
            f"(neither DISPLAY nor WAYLAND_DISPLAY is set). Copy {path} to a machine with a "
            f"display and run `rerun {path}` there, or render a picture here: "
            f"python tools/render_rrd.py {path} --step N --out pic.png "
            "(tools/ is in the source repository)")


def view(path, bind: str = "127.0.0.1", port: Optional[int] = None) -> int:
    """Open ``path`` in the Rerun viewer and wait until its window is closed.

    Returns the exit code (see the module docstring); messages go to stderr.
    ``port`` None lets the viewer use its default (9876; a viewer already
    running there is reused by Rerun).
    """
    p = Path(path)
    if not p.is_file():
        print(f"pycollide view: no such file: {path}", file=sys.stderr)
        return EXIT_NO_FILE
    if not spawn_allowed():
        print(no_display_message(path), file=sys.stderr)
        return EXIT_NO_DISPLAY
    exe = find_rerun()
    if exe is None:
        print("pycollide view: no `rerun` executable found (pip install 'rerun-sdk>=0.41,<0.42')",
              file=sys.stderr)
        return EXIT_NO_FILE
    if bind in ("0.0.0.0", "::", ""):
        print(f"pycollide view: warning: the viewer's server will listen on all interfaces ({bind!r})",
              file=sys.stderr)
    cmd = [exe, "--bind", bind]
    if port is not None:
        cmd += ["--port", str(int(port))]
    cmd.append(str(p))
    proc = subprocess.Popen(cmd)
    try:
        return proc.wait()
    except KeyboardInterrupt:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        return 130
