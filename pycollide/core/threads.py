"""Thread count policy: --threads / threads= beats OMP_NUM_THREADS beats all cores.

Any request is capped at :func:`max_threads` (with one :class:`ThreadCapWarning`):
the OpenMP runtime cannot start an unbounded number of threads (tens of
thousands abort or crash it), and the count changes only the speed, never
the result, so a capped run gives the same bits as the one asked for.
"""
from __future__ import annotations

import operator
import os
import warnings

#: the hard ceiling of :func:`max_threads`, whatever the machine
THREAD_CEILING = 1024


class ThreadCapWarning(UserWarning):
    """A thread request beyond :func:`max_threads` was lowered to it."""


def _cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def max_threads() -> int:
    """The most threads a run uses: ``min(max(4 * cores, 64), 1024)``.

    ``cores`` are the cores this process may use.  Four threads a core (and
    64 on any machine) leave room for oversubscription experiments; 1024 keeps
    the OpenMP runtime far from the thread counts at which it fails."""
    return min(max(4 * _cores(), 64), THREAD_CEILING)


def _cap(n: int, what: str) -> int:
    cap = max_threads()
    if n > cap:
        warnings.warn(f"{what} asks for {n} threads; using {cap}, the most this machine runs "
                      f"(min(max(4 x cores, 64), {THREAD_CEILING}))", ThreadCapWarning, stacklevel=3)
        return cap
    return n


def default_threads() -> int:
    """OMP_NUM_THREADS when set (its first value, capped at :func:`max_threads`),
    else every core the process may use; 1 in a serial build."""
    from ._buildinfo import openmp_enabled

    if not openmp_enabled():
        return 1
    env = os.environ.get("OMP_NUM_THREADS", "").split(",")[0].strip()
    if env.isdigit() and int(env) > 0:
        return _cap(int(env), "OMP_NUM_THREADS")
    return min(_cores(), max_threads())


def resolve_threads(threads) -> int:
    """The thread count to run: ``threads`` (an integer >= 1), or
    :func:`default_threads` for None.

    A request above :func:`max_threads` (``min(max(4 * cores, 64), 1024)``)
    is lowered to it with a :class:`ThreadCapWarning`; results are bitwise
    the same for any count.  A bool or a non-integer (``2.5``, ``"4"``) is a
    TypeError, an integer < 1 a ValueError, each naming ``threads``."""
    if threads is None:
        return default_threads()
    if isinstance(threads, bool):
        raise TypeError(f"threads must be a positive integer, got {threads!r}")
    try:
        n = operator.index(threads)
    except TypeError:
        # an integer-valued float (4.0) is still a count; 2.5 or "4" is not
        if isinstance(threads, float) and threads.is_integer():
            n = int(threads)
        else:
            raise TypeError(f"threads must be a positive integer, got {threads!r}") from None
    if n < 1:
        raise ValueError(f"threads must be a positive integer, got {threads!r}")
    return _cap(n, "threads= / --threads")
