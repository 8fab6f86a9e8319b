"""One writer layer for every output file: checks, lock, temporary, rename.

Every file pycollide writes (the trajectory, the recording, ``generate``'s
scene file) goes through an :class:`Output`; docs/format.md section 4
("Output files") is the contract.  In short:

* **Refused before anything is written** (:func:`check_target`): an empty
  path, a symbolic link (dangling or not), a directory, a FIFO, a device or
  socket, a missing or unwritable parent directory, and an existing regular
  file without ``overwrite``.  Two outputs that are one file (same device and
  inode, or the same resolved path when they do not exist yet) are refused by
  :func:`same_target`.
* **One writer per output**: :meth:`Output.open` takes an exclusive
  ``fcntl.flock`` on ``.NAME.pycollide.lock`` beside the output (non-blocking:
  a second process is refused at once).  The owner removes it at the end; a
  killed owner's lock file stays, unlocked, and the next run takes it over.
* **The user's file is replaced only by a complete new one**: data goes to a
  temporary ``.NAME.pycollide-PID.tmp`` beside it (created with ``O_EXCL``),
  renamed into place by :meth:`Output.commit` -- ``os.replace`` with
  ``overwrite``, else a rename that never replaces (``renameat2`` with
  ``RENAME_NOREPLACE``, or ``link`` + ``unlink``), so a file that appeared
  meanwhile is not clobbered.
* Nothing that is not the regular file this run created is ever removed,
  truncated or written through.

This module imports nothing from the command line (layers: cli -> io).
"""
from __future__ import annotations

import ctypes
import ctypes.util
import errno
import fcntl
import os
import stat
from typing import Optional


class OutputError(Exception):
    """An output that cannot be used or written: one line naming the file and the cause."""


class TrajectoryFile:
    """What the trajectory writers (H5MD, GSD) share: the path, the name their
    messages use, the frame count, and their one error.  After a write error a
    trajectory still holds the frames written before, so the command line puts
    it in place (``keeps_partial``) rather than discarding it."""

    keeps_partial = True

    def __init__(self, path, name: Optional[str] = None):
        self.path = os.fspath(path)
        self.name = name or self.path      # in messages (the CLI writes to a temporary)
        self.frames = 0
        self.error: Optional[OutputError] = None

    def _fail(self, cause: str) -> OutputError:
        """The writer's one error, naming the file and the cause; from then on
        nothing more is written (close only closes)."""
        self.error = OutputError(f"trajectory {self.name!r}: {cause}; the file holds the "
                                 f"{self.frames} frames written before")
        return self.error

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _kind(mode: int) -> Optional[str]:
    """What a non-regular file is, in words (None for a regular file)."""
    if stat.S_ISREG(mode):
        return None
    for test, word in ((stat.S_ISLNK, "a symbolic link"), (stat.S_ISDIR, "a directory"),
                       (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return word
    return "not a regular file"


def _cause(err: OSError) -> str:
    return err.strerror or str(err)


def check_target(path, what: str, overwrite: bool) -> None:
    """Refuse (:class:`OutputError`) an output path before the run.

    Accepted: a path that does not exist in a writable directory, or, with
    ``overwrite``, an existing regular file (never through a symbolic link).
    """
    if path is None:
        return
    path = os.fspath(path)
    if path == "":
        raise OutputError(f"{what}: the output path is empty")
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        st = None
    except OSError as e:
        raise OutputError(f"{what} {path!r}: {_cause(e)}") from None
    if st is not None:
        kind = _kind(st.st_mode)
        if kind is not None:
            extra = ""
            if stat.S_ISLNK(st.st_mode):
                target = os.readlink(path)
                extra = (f" (to {target!r}, which does not exist)" if not os.path.exists(path)
                         else f" (to {target!r})")
            raise OutputError(f"{what} {path!r} is {kind}{extra}; pycollide writes only regular "
                              "files it creates: name a file path")
        if not overwrite:
            raise OutputError(f"{what} {path!r} already exists (use --overwrite to replace it)")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise OutputError(f"{what} {path!r}: directory {parent!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{what} {path!r}: directory {parent!r} is not writable")


def same_target(a, b) -> bool:
    """True when two output paths are one file: the same device and inode when
    both exist (links included), else the same resolved real path."""
    a, b = os.fspath(a), os.fspath(b)
    try:
        sa, sb = os.stat(a), os.stat(b)
        if (sa.st_dev, sa.st_ino) == (sb.st_dev, sb.st_ino):
            return True
    except OSError:
        pass
    return os.path.realpath(a) == os.path.realpath(b)


def check_directory(path, what: str) -> None:
    """Refuse an output directory that exists and is not a directory (a file,
    a symbolic link to a non-directory), or whose parent is missing."""
    path = os.fspath(path)
    if path == "":
        raise OutputError(f"{what}: the output path is empty")
    if os.path.lexists(path) and not os.path.isdir(path):
        try:
            kind = _kind(os.lstat(path).st_mode) or "a regular file"
        except OSError:
            kind = "not a directory"
        raise OutputError(f"{what} {path!r} is {kind}, not a directory: name a directory "
                          "(it is created if missing)")
    if not os.path.lexists(path):
        parent = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(parent):
            raise OutputError(f"{what} {path!r}: directory {parent!r} does not exist")


# ---------------------------------------------------------------- no-replace rename
_RENAME_NOREPLACE = 1
_AT_FDCWD = -100
_renameat2 = None


def _load_renameat2():
    global _renameat2
    if _renameat2 is None:
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            fn = libc.renameat2
            fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                           ctypes.c_uint]
            fn.restype = ctypes.c_int
            _renameat2 = fn
        except (OSError, AttributeError):
            _renameat2 = False
    return _renameat2


def rename_noreplace(src: str, dst: str) -> None:
    """Rename ``src`` to ``dst``, never replacing an existing ``dst``
    (FileExistsError then).  ``renameat2(RENAME_NOREPLACE)`` where the C
    library and the file system have it, else ``link`` + ``unlink``."""
    fn = _load_renameat2()
    if fn:
        if fn(_AT_FDCWD, os.fsencode(src), _AT_FDCWD, os.fsencode(dst), _RENAME_NOREPLACE) == 0:
            return
        e = ctypes.get_errno()
        if e not in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
            raise OSError(e, os.strerror(e), dst)
    os.link(src, dst)       # FileExistsError when dst appeared
    os.unlink(src)


# ------------------------------------------------------------------------ Output
class Output:
    """One output file of one run: its lock, its temporary, its final rename.

    >>> import tempfile, os
    >>> d = tempfile.mkdtemp()
    >>> out = Output(os.path.join(d, "a.txt"), "scene file")
    >>> tmp = out.open()
    >>> with open(tmp, "w") as f:
    ...     _ = f.write("hello")
    >>> out.commit()
    >>> sorted(os.listdir(d))
    ['a.txt']
    """

    def __init__(self, path, what: str, overwrite: bool = False):
        self.path = os.fspath(path)
        self.what = what
        self.overwrite = overwrite
        self.dir = os.path.dirname(os.path.abspath(self.path))
        self.name = os.path.basename(self.path)
        self.lock_path = os.path.join(self.dir, f".{self.name}.pycollide.lock")
        self.tmp: Optional[str] = None
        self._tmp_id = None
        self._lock_fd: Optional[int] = None
        self._lock_id = None
        self.stale: list = []   # temporaries of earlier runs that were killed (set by open)

    # -- lock
    def _lock(self) -> None:
        for _ in range(10):
            try:
                fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW
                             | os.O_CLOEXEC, 0o644)
            except OSError as e:
                raise OutputError(f"{self.what} {self.path!r}: cannot create the lock file "
                                  f"{self.lock_path!r}: {_cause(e)}") from None
            try:
                st = os.fstat(fd)
                if not stat.S_ISREG(st.st_mode):
                    raise OutputError(f"{self.what} {self.path!r}: the lock file "
                                      f"{self.lock_path!r} is {_kind(st.st_mode)}")
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    raise OutputError(
                        f"{self.what} {self.path!r} is being written by another pycollide process "
                        f"(lock {self.lock_path!r} is held); wait for it or choose another "
                        "name") from None
                # the previous owner may have removed the file between our open and
                # our flock: then we hold a lock on a deleted file; try again
                try:
                    now = os.stat(self.lock_path, follow_symlinks=False)
                except FileNotFoundError:
                    now = None
                if now is not None and (now.st_dev, now.st_ino) == (st.st_dev, st.st_ino):
                    self._lock_fd, self._lock_id = fd, (st.st_dev, st.st_ino)
                    return
            except BaseException:
                os.close(fd)
                raise
            os.close(fd)
        raise OutputError(f"{self.what} {self.path!r}: could not take the lock {self.lock_path!r}")

    def _unlock(self) -> None:
        if self._lock_fd is None:
            return
        try:
            st = os.stat(self.lock_path, follow_symlinks=False)
            if (st.st_dev, st.st_ino) == self._lock_id:
                os.unlink(self.lock_path)     # ours: still locked while we remove it
        except OSError:
            pass
        os.close(self._lock_fd)
        self._lock_fd = None

    # -- lifecycle
    def open(self) -> str:
        """Take the lock, check the target again under it, create the temporary;
        its path (write there).  :class:`OutputError` when refused."""
        self._lock()
        try:
            check_target(self.path, self.what, self.overwrite)
            self.stale = self._stale_temporaries()
            pid = os.getpid()
            for k in range(100):
                suffix = "" if k == 0 else f"-{k}"
                tmp = os.path.join(self.dir, f".{self.name}.pycollide-{pid}{suffix}.tmp")
                try:
                    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW
                                 | os.O_CLOEXEC, 0o666)
                except FileExistsError:
                    continue
                except OSError as e:
                    raise OutputError(f"{self.what} {self.path!r}: cannot create {tmp!r}: "
                                      f"{_cause(e)}") from None
                st = os.fstat(fd)
                os.close(fd)
                self.tmp, self._tmp_id = tmp, (st.st_dev, st.st_ino)
                return tmp
            raise OutputError(f"{self.what} {self.path!r}: no free temporary name")
        except BaseException:
            self._unlock()
            raise

    def _stale_temporaries(self) -> list:
        """Temporaries of this output left by runs that were killed (we hold the
        lock: no live run writes one; they are reported, never removed)."""
        import glob
        import re

        pattern = os.path.join(glob.escape(self.dir), f".{glob.escape(self.name)}.pycollide-*.tmp")
        return sorted(p for p in glob.glob(pattern)
                      if re.search(r"\.pycollide-\d+(-\d+)?\.tmp$", p))

    def _is_ours(self) -> bool:
        if self.tmp is None:
            return False
        try:
            st = os.stat(self.tmp, follow_symlinks=False)
        except OSError:
            return False
        return stat.S_ISREG(st.st_mode) and (st.st_dev, st.st_ino) == self._tmp_id

    def commit(self) -> None:
        """Rename the temporary into place and release the lock.  On failure
        (:class:`OutputError`) the temporary is kept, and the message says where."""
        try:
            if not self._is_ours():
                raise OutputError(f"{self.what} {self.path!r}: the temporary {self.tmp!r} "
                                  "is gone or was replaced; nothing was renamed")
            try:
                st = os.lstat(self.path)
            except FileNotFoundError:
                st = None
            if st is not None and _kind(st.st_mode) is not None:
                raise OutputError(f"{self.what} {self.path!r} became {_kind(st.st_mode)} during "
                                  f"the run; not replaced, the output is in {self.tmp!r}")
            try:
                if self.overwrite:
                    os.replace(self.tmp, self.path)
                else:
                    rename_noreplace(self.tmp, self.path)
            except FileExistsError:
                raise OutputError(f"{self.what} {self.path!r} appeared during the run and was "
                                  f"not replaced; the output is in {self.tmp!r}") from None
            except OSError as e:
                raise OutputError(f"{self.what} {self.path!r}: cannot rename {self.tmp!r} into "
                                  f"place: {_cause(e)}; the output is in {self.tmp!r}") from None
            self.tmp = None
        finally:
            self._unlock()

    def abandon(self) -> None:
        """Remove the temporary (only if it is still the file we created) and
        release the lock; the user's file is untouched."""
        try:
            if self._is_ours():
                try:
                    os.unlink(self.tmp)
                except OSError:
                    pass
            self.tmp = None
        finally:
            self._unlock()

    def keep(self) -> None:
        """Leave the temporary as it is (an incomplete output) and release the lock."""
        self._unlock()
