"""The compiled kernels (Cython + OpenMP) and their Python helpers.

When the compiled modules are missing -- Python imported the source tree (the
current directory comes first on ``sys.path``, e.g. the repository root after
``pip install .``) -- importing one raises an ImportError that says what to do.
"""
import os as _os

_COMPILED = ("_integrate", "_hash", "_forces", "_implicit", "_buildinfo")


def __getattr__(name):
    import sys

    full = f"{__name__}.{name}"
    if full in sys.modules:         # being imported (a cycle): as Python would give it
        return sys.modules[full]
    here = _os.path.dirname(_os.path.abspath(__file__))
    if name in _COMPILED and not any(f.startswith(name + ".") and f.endswith((".so", ".pyd"))
                                     for f in _os.listdir(here)):
        raise ImportError(
            f"pycollide's compiled kernels are missing in {here} (no {name} extension): Python "
            f"imported the source tree in {_os.path.dirname(_os.path.dirname(here))}, not an "
            "installed pycollide. Either run from another directory (cd elsewhere; the "
            "installed package is used), or build the kernels here: "
            "`python setup.py build_ext --inplace` (or install with `pip install -e .`).")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
