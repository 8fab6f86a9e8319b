"""``pycollide info`` and ``--version``: version, OpenMP, SIMD loops and threads of this build."""
from __future__ import annotations

from ..simulation import build_info

HELP = "version, OpenMP and thread count"


def version_line() -> str:
    info = build_info()
    omp = "OpenMP on" if info["openmp"] else "OpenMP OFF (serial build)"
    simd = "SIMD on" if info["simd"] else "SIMD off (scalar loops)"
    return (f"pycollide {info['version']} ({omp}, {simd}, {info['threads']} threads, "
            f"{info['cores']} cores)")


def add_arguments(parser) -> None:
    pass


def run(args) -> int:
    print(version_line())
    return 0
