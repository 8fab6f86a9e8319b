#!/usr/bin/env python3
"""Render a pycollide recording at one step to a PNG, with no display.

    python tools/render_rrd.py out.rrd --step 100 --size 1024x768 --out pic.png

How: starts the viewer shipped with rerun-sdk headless
(``rerun --headless --bind 127.0.0.1 --port P --window-size WxH FILE``),
drives it with ``rerun.experimental.ViewerClient`` (waits for the recording to
load, sets the ``step`` timeline, takes a screenshot of the whole viewer, i.e.
the recording's default blueprint: the 2-D view beside the plots), then kills
the viewer's process group.  Every wait is bounded (``--timeout``).

Needs a Vulkan driver; on a machine without a GPU, Mesa's software one
(Debian/Ubuntu: ``apt-get install mesa-vulkan-drivers``).  Without a driver it
exits at once with status 3 (also when the viewer itself finds no usable adapter).  Other failures exit 1 with the viewer's log tail.

The viewer runs with a private, temporary ``XDG_CONFIG_HOME`` in which
``rerun analytics disable`` has been run: no usage analytics are sent and the
user's own Rerun settings are neither read nor changed.
"""
from __future__ import annotations

import argparse
import ctypes
import glob
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

EXIT_FAILED = 1
EXIT_NO_VULKAN = 3


class NoGraphics(RuntimeError):
    """The viewer found no usable graphics adapter."""

_ICD_DIRS = ("/usr/share/vulkan/icd.d", "/usr/local/share/vulkan/icd.d", "/etc/vulkan/icd.d",
             "/usr/local/nvidia/share/vulkan/icd.d")


def vulkan_available() -> tuple[bool, str]:
    """(True, "") when a Vulkan loader and at least one driver (ICD) are present, else (False, why)."""
    if sys.platform == "darwin" or sys.platform.startswith("win"):
        return True, ""  # Metal / the vendor driver
    try:
        ctypes.CDLL("libvulkan.so.1")
    except OSError:
        return False, "no Vulkan loader (libvulkan.so.1); install libvulkan1 and mesa-vulkan-drivers"
    files = []
    for var in ("VK_DRIVER_FILES", "VK_ICD_FILENAMES"):
        files += [f for f in os.environ.get(var, "").split(os.pathsep) if f]
    dirs = list(_ICD_DIRS)
    xdg = os.environ.get("XDG_DATA_DIRS", "")
    dirs += [os.path.join(d, "vulkan", "icd.d") for d in xdg.split(os.pathsep) if d]
    for d in dirs:
        files += glob.glob(os.path.join(d, "*.json"))
    if not any(os.path.isfile(f) for f in files):
        return False, "no Vulkan driver (no ICD .json in " + ", ".join(_ICD_DIRS) + \
            "); install mesa-vulkan-drivers for the software rasterizer"
    return True, ""


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must be WIDTHxHEIGHT, got {text!r}") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise argparse.ArgumentTypeError(f"size out of range: {text!r}")
    return w, h


def _find_rerun() -> str:
    here = Path(__file__).resolve().parent.parent
    sys.path.insert(0, str(here))
    try:
        from pycollide.io.viewer import find_rerun
    finally:
        sys.path.pop(0)
    exe = find_rerun()
    if exe is None:
        raise RuntimeError("no `rerun` executable found (pip install 'rerun-sdk>=0.41,<0.42')")
    return exe


def _kill(proc: subprocess.Popen) -> None:
    if proc.poll() is not None:
        return
    for sig, wait in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue


def render(rrd, out, step=None, size=(1024, 768), timeline="step", timeout=60.0,
           settle=0.5, log=None, verbose=False) -> None:
    """Render ``rrd`` at ``step`` (None: the last one) to the PNG ``out``.  Raises RuntimeError."""
    from rerun.experimental import ViewerClient

    rrd = Path(rrd).resolve()
    out = Path(out).resolve()
    if not rrd.is_file():
        raise FileNotFoundError(f"no such recording: {rrd}")
    exe = _find_rerun()
    deadline = time.monotonic() + timeout
    with tempfile.TemporaryDirectory(prefix="pycollide-render-") as tmp:
        runtime = os.path.join(tmp, "runtime")
        os.makedirs(runtime, mode=0o700)
        # RUST_LOG=error: the viewer turns its info/warning log lines (software rasterizer,
        # adapter, "headless viewer running") into toasts that would sit on the picture.
        env = dict(os.environ, XDG_CONFIG_HOME=os.path.join(tmp, "config"),
                   XDG_CACHE_HOME=os.path.join(tmp, "cache"), XDG_RUNTIME_DIR=runtime,
                   RERUN_APP_ONLY="true", RUST_LOG="info" if verbose else "error")
        env.pop("DISPLAY", None)
        env.pop("WAYLAND_DISPLAY", None)
        subprocess.run([exe, "analytics", "disable"], env=env, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, timeout=30, check=False)
        logpath = Path(log) if log else Path(tmp) / "viewer.log"
        port = _free_port()
        cmd = [exe, "--headless", "--bind", "127.0.0.1", "--port", str(port),
               "--window-size", f"{size[0]}x{size[1]}", "--hide-welcome-screen", str(rrd)]
        with open(logpath, "wb") as logf:
            proc = subprocess.Popen(cmd, env=env, stdout=logf, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, start_new_session=True)
        try:
            client = None
            state = None
            last_err = None
            while time.monotonic() < deadline:
                if proc.poll() is not None:
                    tail = _tail(logpath)
                    kind = NoGraphics if "graphics adapter" in tail.lower() else RuntimeError
                    raise kind(f"the viewer exited with status {proc.returncode}:\n" + tail)
                try:
                    if client is None:
                        client = ViewerClient(f"rerun+http://127.0.0.1:{port}/proxy")
                    state = client.get_state()
                    rec = [r for r in state.recordings if r.store_id.startswith("Recording:")]
                    if rec and not state.loading and any(t.name == timeline and t.end is not None
                                                         for t in rec[0].timelines):
                        break
                except Exception as err:  # not up yet
                    last_err = err
                time.sleep(0.2)
            else:
                raise RuntimeError(f"the viewer did not load {rrd} within {timeout:g} s "
                                   f"(last error: {last_err}):\n" + _tail(logpath))
            rec = [r for r in state.recordings if r.store_id.startswith("Recording:")][0]
            tl = next(t for t in rec.timelines if t.name == timeline)
            target = tl.end if step is None else int(step)
            client.set_time(timeline, sequence=target, play_state="paused")
            time.sleep(settle)
            if out.exists():
                out.unlink()
            client.save_screenshot(str(out))
            while not out.exists() and time.monotonic() < deadline:
                time.sleep(0.1)
            if not out.exists():
                raise RuntimeError("the viewer did not write the screenshot:\n" + _tail(logpath))
        finally:
            _kill(proc)


def _tail(path, n=20) -> str:
    try:
        lines = Path(path).read_text(errors="replace").splitlines()
    except OSError:
        return ""
    return "\n".join(lines[-n:])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rrd", help="recording (.rrd)")
    ap.add_argument("--step", type=int, default=None, help="step to show (default: the last)")
    ap.add_argument("--size", type=_parse_size, default=(1024, 768), help="WIDTHxHEIGHT (1024x768)")
    ap.add_argument("--out", required=True, help="PNG to write")
    ap.add_argument("--timeline", default="step", help="sequence timeline of --step (step)")
    ap.add_argument("--timeout", type=float, default=60.0, help="seconds for the whole render (60)")
    ap.add_argument("--log", default=None, help="keep the viewer's log in this file")
    ap.add_argument("--verbose", action="store_true",
                    help="let the viewer log (and show as toasts) info and warnings")
    args = ap.parse_args(argv)
    ok, why = vulkan_available()
    if not ok:
        print(f"render_rrd: {why}", file=sys.stderr)
        return EXIT_NO_VULKAN
    try:
        render(args.rrd, args.out, args.step, args.size, args.timeline, args.timeout,
               log=args.log, verbose=args.verbose)
    except NoGraphics as err:
        print(f"render_rrd: no usable Vulkan adapter: {err}", file=sys.stderr)
        return EXIT_NO_VULKAN
    except (RuntimeError, FileNotFoundError, OSError, subprocess.SubprocessError) as err:
        print(f"render_rrd: {err}", file=sys.stderr)
        return EXIT_FAILED
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
