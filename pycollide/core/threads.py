"""Thread count policy: --threads / threads= beats OMP_NUM_THREADS beats all cores."""
from __future__ import annotations

import os


def default_threads() -> int:
    """OMP_NUM_THREADS when set, else every core the process may use."""
    from ._buildinfo import max_threads, openmp_enabled

    if not openmp_enabled():
        return 1
    env = os.environ.get("OMP_NUM_THREADS", "").split(",")[0].strip()
    if env.isdigit() and int(env) > 0:
        return int(env)
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, max_threads())


def resolve_threads(threads) -> int:
    if threads is None:
        return default_threads()
    if isinstance(threads, bool) or int(threads) != threads or threads < 1:
        raise ValueError(f"threads must be a positive integer, got {threads!r}")
    return int(threads)
