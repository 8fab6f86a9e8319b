"""The build under test is the one CI meant to build (.ci/run sets the
PYCOLLIDE_EXPECT_* variables): a build that silently came out serial, or
with SIMD where it should have none, fails here instead of passing the
kernel tests for the wrong reason."""
import os

import pytest

import pycollide as pc

pytestmark = pytest.mark.kernels


def _expected(name):
    value = os.environ.get(name)
    if value is None:
        pytest.skip(f"{name} not set (.ci/run sets it)")
    if value not in ("0", "1"):
        raise ValueError(f"{name} must be 0 or 1, got {value!r}")
    return value == "1"


def test_openmp_is_what_the_build_asked_for():
    assert pc.build_info()["openmp"] == _expected("PYCOLLIDE_EXPECT_OPENMP")


def test_simd_is_what_the_build_asked_for():
    expected = _expected("PYCOLLIDE_EXPECT_SIMD")
    info = pc.build_info()
    if "simd" not in info:
        pytest.skip("build_info() does not report SIMD in this version")
    assert bool(info["simd"]) == expected
