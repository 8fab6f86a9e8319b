"""The output files' guarantees (pycollide.io.output; docs/format.md section 4,
"Output files"): what is refused, the lock, the temporary and its rename,
signals at any moment, write errors, SIGKILL."""
import errno
import glob
import os
import random
import shutil
import signal
import stat
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

import pycollide as pc
from pycollide import cli
from pycollide.io.output import Output, OutputError, rename_noreplace

from _reference import gas_scene, temporary_of

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# conftest.py points PYTHONPATH at the pycollide this session imports (the installed
# one in CI): the source tree, which has no compiled kernels there, must not come first
ENV = dict(os.environ)


@pytest.fixture
def scene_file(tmp_path):
    path = tmp_path / "gas.txt"
    pc.write_scene(gas_scene(100, seed=1, overlaps=False, steps=20), str(path))
    return str(path)


def leftovers(d):
    """Temporaries and lock files pycollide left in d."""
    return sorted(glob.glob(os.path.join(glob.escape(str(d)), ".*.pycollide*")))


def main(capsys, *argv):
    status = cli.main(list(argv))
    out, err = capsys.readouterr()
    return status, err


# ------------------------------------------------------------ refused outputs
def _make(kind, path, tmp_path):
    if kind == "dangling symlink":
        os.symlink(str(tmp_path / "nowhere"), path)
    elif kind == "symlink to a file":
        (tmp_path / "target").write_bytes(b"precious")
        os.symlink(str(tmp_path / "target"), path)
    elif kind == "FIFO":
        os.mkfifo(path)
    elif kind == "directory":
        os.mkdir(path)
    elif kind == "char device":
        if os.geteuid() != 0:
            pytest.skip("creating a device node needs root")
        dev = os.stat("/dev/null").st_rdev
        try:
            os.mknod(path, stat.S_IFCHR | 0o666, dev)
        except PermissionError:
            pytest.skip("mknod not permitted here")


KINDS = ["dangling symlink", "symlink to a file", "FIFO", "directory", "char device"]


@pytest.mark.parametrize("flag", ["--out", "--rrd"])
@pytest.mark.parametrize("kind", KINDS)
def test_non_regular_outputs_are_refused_untouched(scene_file, tmp_path, capsys, kind, flag):
    path = str(tmp_path / ("x.h5" if flag == "--out" else "x.rrd"))
    _make(kind, path, tmp_path)
    before = os.lstat(path)
    status, err = main(capsys, "simulate", scene_file, flag, path, "--overwrite", "--quiet")
    assert status == 2
    assert err.count("\n") == 1 and err.startswith("pycollide: error: ") and "Traceback" not in err
    after = os.lstat(path)        # still there, the same thing
    assert (after.st_ino, after.st_mode, after.st_rdev) == (before.st_ino, before.st_mode,
                                                             before.st_rdev)
    if kind == "symlink to a file":
        assert (tmp_path / "target").read_bytes() == b"precious"
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("how", ["hard link", "symlink", "same path, two spellings"])
def test_out_and_rrd_that_are_one_file_are_refused(scene_file, tmp_path, capsys, how):
    a = tmp_path / "a.h5"
    b = tmp_path / "b.rrd"
    if how == "hard link":
        a.write_bytes(b"precious")
        os.link(a, b)
    elif how == "symlink":
        a.write_bytes(b"precious")
        os.symlink(a, b)
    else:
        (tmp_path / "sub").mkdir()
        b = tmp_path / "sub" / ".." / "a.h5"
    status, err = main(capsys, "simulate", scene_file, "--out", str(a), "--rrd", str(b),
                       "--overwrite", "--quiet")
    assert status == 2 and err.count("\n") == 1, err
    assert "same file" in err or "symbolic link" in err
    if how != "same path, two spellings":
        assert a.read_bytes() == b"precious"
    else:
        assert not a.exists()
    assert leftovers(tmp_path) == []


def test_command_line_edges(scene_file, tmp_path, capsys):
    for argv in (["--out", ""], ["--rrd", ""], ["--connect", "rerun+http://host:port/proxy"],
                 ["--connect", "http://example.org"]):
        status, err = main(capsys, "simulate", scene_file, *argv, "--quiet")
        assert status == 2 and err.count("\n") == 1 and err.startswith("pycollide: error:"), argv
    f = tmp_path / "afile"
    f.write_text("x")
    status, err = main(capsys, "study", scene_file, "--out", str(f), "--quiet")
    assert status == 2 and "not a directory" in err and err.count("\n") == 1
    # one code for "the output exists", in every command
    status, err = main(capsys, "generate", "two-body", "--out", str(f))
    assert status == 2 and "already exists" in err and f.read_text() == "x"
    status, err = main(capsys, "simulate", scene_file, "--out", str(f), "--quiet")
    assert status == 2 and "already exists" in err and f.read_text() == "x"
    from pycollide.cli.errors import EXIT_CODES, EXIT_USAGE
    assert "exists" in EXIT_CODES[EXIT_USAGE]


def test_scene_from_a_pipe_reads_like_a_file(tmp_path):
    bad = tmp_path / "bad.txt"
    bad.write_text("pycollide 1\ndt 1e-3\nsteps 5\nparticles 2\n0 0 0 0 1 0.5\n")
    from_file = subprocess.run([sys.executable, "-m", "pycollide", "simulate", str(bad)],
                               capture_output=True, text=True, env=ENV)
    with open(bad) as f:
        from_pipe = subprocess.run([sys.executable, "-m", "pycollide", "simulate", "/dev/stdin"],
                                   stdin=f, capture_output=True, text=True, env=ENV)
    assert from_file.returncode == from_pipe.returncode == 2
    assert from_pipe.stderr == from_file.stderr.replace(str(bad), "/dev/stdin")
    assert ":5:" in from_pipe.stderr      # the line number, not a re-read's


# --------------------------------------------------------- the Output itself
def test_output_lifecycle_lock_and_noreplace(tmp_path):
    final = tmp_path / "a.txt"
    out = Output(str(final), "test file")
    tmp = out.open()
    assert os.path.basename(tmp).startswith(".a.txt.pycollide-") and tmp.endswith(".tmp")
    assert os.path.exists(out.lock_path) and not final.exists()
    # a second writer is refused while the first holds the lock
    with pytest.raises(OutputError, match="another pycollide process"):
        Output(str(final), "test file", overwrite=True).open()
    # a file that appeared meanwhile is not clobbered without overwrite
    final.write_text("theirs")
    with pytest.raises(OutputError, match="appeared during the run"):
        out.commit()
    assert final.read_text() == "theirs" and os.path.exists(tmp)
    assert not os.path.exists(out.lock_path)
    os.unlink(tmp)
    # with overwrite the old file is replaced by the complete new one, at commit only
    out = Output(str(final), "test file", overwrite=True)
    tmp = out.open()
    with open(tmp, "w") as f:
        f.write("new")
    assert final.read_text() == "theirs"
    out.commit()
    assert final.read_text() == "new" and leftovers(tmp_path) == []
    # abandon removes only the temporary
    out = Output(str(final), "test file", overwrite=True)
    out.open()
    out.abandon()
    assert final.read_text() == "new" and leftovers(tmp_path) == []
    # a lock file left by a killed owner (not locked) is taken over
    (tmp_path / ".b.txt.pycollide.lock").write_text("")
    out = Output(str(tmp_path / "b.txt"), "test file")
    out.open()
    out.commit()
    assert (tmp_path / "b.txt").exists() and leftovers(tmp_path) == []


def test_rename_noreplace(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.write_text("a")
    b.write_text("b")
    with pytest.raises(FileExistsError):
        rename_noreplace(str(a), str(b))
    assert a.read_text() == "a" and b.read_text() == "b"
    b.unlink()
    rename_noreplace(str(a), str(b))
    assert b.read_text() == "a" and not a.exists()


# ---------------------------------------------------------------- long runs
def long_scene(tmp_path, n=2000, steps=10_000_000):
    path = str(tmp_path / "long.txt")
    pc.write_scene(gas_scene(n, seed=2, overlaps=False, steps=steps), path)
    return path


def start(scene, *argv):
    """A simulate run in a subprocess, once it has opened its outputs."""
    p = subprocess.Popen([sys.executable, "-m", "pycollide", "simulate", scene, *argv],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    first = p.stderr.readline()
    assert "pycollide: writing" in first, first + p.communicate()[1]
    return p, first


def read_plain(path):
    """Frames of a trajectory opened with plain h5py (no SWMR, no locking flag)."""
    with h5py.File(path, "r") as f:
        steps = f["particles/all/position/step"][()]
        x = f["particles/all/position/value"][:len(steps)]
        assert np.isfinite(x).all()
    return steps


def test_overwrite_replaces_only_at_the_end(tmp_path):
    scene = long_scene(tmp_path)
    out = tmp_path / "t.h5"
    out.write_bytes(b"old")
    p, _ = start(scene, "--out", str(out), "--every", "10", "--overwrite")
    try:
        deadline = time.time() + 60
        while time.time() < deadline:
            tmp = temporary_of(out)
            if tmp and len(read_plain(tmp)) >= 2:
                break
            time.sleep(0.2)
        assert out.read_bytes() == b"old"          # the user's file until the run ends
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 143 and "Traceback" not in err, err
    steps = read_plain(str(out))
    assert len(steps) >= 2 and (steps == np.arange(len(steps)) * 10).all()
    assert leftovers(tmp_path) == []


def test_two_writers_one_output(tmp_path):
    scene = long_scene(tmp_path)
    h5, rrd = tmp_path / "t.h5", tmp_path / "t.rrd"
    p, _ = start(scene, "--out", str(h5), "--rrd", str(rrd), "--every", "20")
    try:
        for extra in ([], ["--overwrite"]):
            for flag, path in (("--out", h5), ("--rrd", rrd)):
                r = subprocess.run([sys.executable, "-m", "pycollide", "simulate", scene, flag,
                                    str(path), "--quiet", "--steps", "10", *extra],
                                   capture_output=True, text=True, env=ENV, timeout=120)
                assert r.returncode == 2 and "another pycollide process" in r.stderr, r.stderr
                assert r.stderr.count("\n") == 1
        assert p.poll() is None
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 130 and "Traceback" not in err, err
    assert len(read_plain(str(h5))) >= 1
    if shutil.which("rerun"):
        assert subprocess.run(["rerun", "rrd", "verify", str(rrd)],
                              capture_output=True).returncode == 0
    assert leftovers(tmp_path) == []


# ------------------------------------------------------------------ signals
def _signal_trials(tmp_path, trials, seed):
    """SIGINT/SIGTERM at random moments of a short run that writes every step
    (the final flush and close included), sometimes a second signal 0-50 ms later."""
    rng = random.Random(seed)
    scene = long_scene(tmp_path, n=6000, steps=30)
    out = tmp_path / "t.h5"
    # how long the run takes once its outputs are open: the signals fall in there
    t0 = time.monotonic()
    p, _ = start(scene, "--out", str(out), "--every", "1")
    t_open = time.monotonic()
    _, err = p.communicate(timeout=120)
    span = time.monotonic() - t_open
    assert p.returncode == 0, err
    out.unlink()
    late = 0
    for trial in range(trials):
        sig = rng.choice([signal.SIGINT, signal.SIGTERM])
        second = rng.random() < 0.5
        p, _ = start(scene, "--out", str(out), "--every", "1")
        try:
            time.sleep(rng.uniform(0, span * 1.1))
            if p.poll() is not None:        # ended before the signal: nothing to see
                p.communicate()
                out.unlink()
                continue
            p.send_signal(sig)
            if second:
                time.sleep(rng.uniform(0, 0.05))
                if p.poll() is None:
                    p.send_signal(rng.choice([signal.SIGINT, signal.SIGTERM]))
            _, err = p.communicate(timeout=120)
        finally:
            p.kill()
        what = f"trial {trial}: {sig!r}, second={second}: rc {p.returncode}\n{err}"
        assert "Traceback" not in err and "Exception ignored" not in err, what
        # never swallowed: the first signal's status.  (0 only for a signal that
        # reached a process already exiting, its status fixed and everything
        # written: the kernel drops it; the run must then be complete.)
        assert p.returncode in ({signal.SIGINT: 130, signal.SIGTERM: 143}[sig], 0), what
        if p.returncode == 0:
            assert len(read_plain(str(out))) == 31, what
            late += 1
        if "before the first step" in err:
            assert not out.exists(), what
        else:
            steps = read_plain(str(out))
            assert len(steps) >= 1 and (steps == np.arange(len(steps))).all(), what
            out.unlink()
        assert leftovers(tmp_path) == [], what
    del t0
    assert late <= trials // 4 + 1      # the signals fall inside the run, mostly


def test_signals_at_random_moments(tmp_path):
    _signal_trials(tmp_path, 5, seed=1)


@pytest.mark.slow
def test_signals_at_random_moments_many(tmp_path):
    _signal_trials(tmp_path, 25, seed=2)


# ----------------------------------------------------------------- SIGKILL
def _kill_trials(tmp_path, trials, seed):
    rng = random.Random(seed)
    scene = long_scene(tmp_path, n=3000)
    out = tmp_path / "t.h5"
    kept = []
    for trial in range(trials):
        p, _ = start(scene, "--out", str(out), "--every", "1")
        time.sleep(rng.uniform(0, 2.5))
        p.kill()
        p.communicate()
        tmp = temporary_of(out)
        assert tmp is not None and not out.exists()
        steps = read_plain(tmp)          # plain h5py.File(path, "r"): no SWMR, no h5clear
        assert (steps == np.arange(len(steps))).all(), f"trial {trial}"
        kept.append(len(steps))
        os.unlink(tmp)
    # the lock file of a killed run stays, unlocked: the next run takes it over
    r = subprocess.run([sys.executable, "-m", "pycollide", "simulate", scene, "--out", str(out),
                        "--steps", "5", "--quiet"], capture_output=True, text=True, env=ENV)
    assert r.returncode == 0, r.stderr
    assert leftovers(tmp_path) == []
    return kept


def test_sigkill_leaves_a_plain_readable_trajectory(tmp_path):
    _kill_trials(tmp_path, 5, seed=3)


@pytest.mark.slow
def test_sigkill_leaves_a_plain_readable_trajectory_many(tmp_path):
    kept = _kill_trials(tmp_path, 20, seed=4)
    assert max(kept) > 0


@pytest.mark.skipif(shutil.which("rerun") is None, reason="the rerun executable is not installed")
def test_sigkill_recording_is_readable(tmp_path):
    scene = long_scene(tmp_path, n=500)
    rrd = tmp_path / "t.rrd"
    p, _ = start(scene, "--rrd", str(rrd), "--every", "5")
    time.sleep(2.0)
    p.kill()
    p.communicate()
    tmp = temporary_of(rrd)
    assert tmp is not None and os.path.getsize(tmp) > 0
    # the frames flushed so far decode; `rerun rrd migrate` adds the missing footer
    assert subprocess.run(["rerun", "rrd", "print", tmp], capture_output=True).returncode == 0
    fixed = tmp_path / "fixed.rrd"
    shutil.copy(tmp, fixed)
    assert subprocess.run(["rerun", "rrd", "migrate", str(fixed)],
                          capture_output=True).returncode == 0
    assert subprocess.run(["rerun", "rrd", "verify", str(fixed)],
                          capture_output=True).returncode == 0


# ------------------------------------------------------------- write errors
def _big_scene(tmp_path):
    path = str(tmp_path / "big.txt")
    pc.write_scene(gas_scene(3000, seed=1, overlaps=False, steps=300), path)
    return path


def test_injected_trajectory_write_error(tmp_path, capsys, monkeypatch):
    from pycollide.io import trajectory

    real = trajectory.TrajectoryWriter._write_frames
    calls = []

    def failing(self, frames):
        calls.append(len(frames))
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, "injected")
        return real(self, frames)

    monkeypatch.setattr(trajectory.TrajectoryWriter, "_write_frames", failing)
    out = tmp_path / "t.h5"
    status, err = main(capsys, "simulate", _big_scene(tmp_path), "--out", str(out), "--quiet")
    for entry in trajectory.BROKEN:        # in this process: close what the writer left
        entry[1].close()
    trajectory.BROKEN.clear()
    assert status == 1, err
    lines = [l for l in err.splitlines() if "error" in l]
    assert len(lines) == 1 and "'" + str(out) + "'" in lines[0]
    assert "No space left on device" in lines[0] and "Traceback" not in err
    steps = read_plain(str(out))
    assert len(steps) == sum(calls[:2]) and (steps == np.arange(len(steps))).all()
    assert leftovers(tmp_path) == []


def test_injected_recording_write_error(tmp_path, capsys, monkeypatch):
    from pycollide.io.recording import Recorder

    real = Recorder._check_space
    calls = []

    def failing(self):
        calls.append(1)
        if len(calls) == 50:
            raise self._fail("injected: no space left on device")
        return real(self)

    monkeypatch.setattr(Recorder, "_check_space", failing)
    rrd = tmp_path / "t.rrd"
    status, err = main(capsys, "simulate", _big_scene(tmp_path), "--rrd", str(rrd), "--quiet")
    assert status == 1, err
    assert "incomplete" in err and "Traceback" not in err
    assert not rrd.exists()             # never reported, or renamed, as a finished recording
    for tmp in glob.glob(str(tmp_path / ".t.rrd.pycollide-*.tmp")):
        os.unlink(tmp)
    assert leftovers(tmp_path) == []


@pytest.fixture
def small_disk(tmp_path, request):
    d = tmp_path / "small"
    d.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a small tmpfs needs root and mount(8)")
    size = "6M" if request.node.callspec.params["flag"] == "--out" else "1M"
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(d)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield d
    finally:
        subprocess.run(["umount", str(d)], capture_output=True)


@pytest.mark.parametrize("flag", ["--out", "--rrd"])
def test_full_disk(small_disk, flag):
    scene = os.path.join(ROOT, "examples", "gas.txt")
    path = small_disk / ("g.h5" if flag == "--out" else "g.rrd")
    r = subprocess.run([sys.executable, "-m", "pycollide", "simulate", scene, flag, str(path),
                        "--quiet"], capture_output=True, text=True, env=ENV, timeout=300)
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr and "Exception ignored" not in r.stderr, r.stderr
    errors = [l for l in r.stderr.splitlines() if l.startswith("pycollide: error:")]
    assert "No space left" in errors[0] or "no space left" in errors[0], r.stderr
    assert repr(str(path)) in errors[0]
    if flag == "--out":
        assert len(errors) == 1
        steps = read_plain(str(path))
        assert len(steps) > 0 and (steps == np.arange(len(steps))).all()
    else:
        assert not path.exists()            # an incomplete recording is not passed off as one
