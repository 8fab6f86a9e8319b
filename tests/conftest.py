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

import pytest  # noqa: E402

from _variants import ENGINE_VARIANTS, REPRESENTATIVE  # noqa: E402


def pytest_generate_tests(metafunc):
    if "engine_variant" not in metafunc.fixturenames:
        return
    subset = metafunc.definition.get_closest_marker("variant_subset") is not None
    params = [pytest.param(v, id=v.id,
                           marks=[pytest.mark.slow] if subset and v not in REPRESENTATIVE else [])
              for v in ENGINE_VARIANTS]
    metafunc.parametrize("engine_variant", params, indirect=True)


@pytest.fixture
def engine_variant(request):
    """One of the engine's eight implementations (tests/_variants.py):
    {fast paths, general paths} x {1, 3 threads} x {reordering (every 8
    steps, the default), none (reorder_every=0)}.  Build the test's
    simulations with ``engine_variant.simulation(scene, **kw)``; the test
    then runs once per variant.

    A test marked ``variant_subset`` (one too slow to run eight times in the
    default suite) runs on the representative pair _variants.REPRESENTATIVE
    -- fast paths, 1 thread, reordering, and general paths, 3 threads, no
    reordering -- and on the other six only under ``-m slow``."""
    return request.param
