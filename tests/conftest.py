import os
import sys

# The tests run 8 OpenMP threads on 2-core machines: let idle threads sleep
# instead of spinning (speed only; results are bitwise the same either way).
# Must be set before the extension loads libgomp.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
sys.path.insert(0, os.path.dirname(__file__))

# Subprocesses (`python -m pycollide ...`) must run the pycollide that this
# test session imports -- the installed one in CI -- not the source tree in
# the current directory, which has no compiled kernels after `pip install .`.
# (Python >= 3.11 honours PYTHONSAFEPATH: no current directory on sys.path.)
import pycollide  # noqa: E402

_site = os.path.dirname(os.path.dirname(os.path.abspath(pycollide.__file__)))
os.environ["PYTHONSAFEPATH"] = "1"
os.environ["PYTHONPATH"] = os.pathsep.join(
    p for p in (_site, os.environ.get("PYTHONPATH", "")) if p)
