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


def test_x86_64_builds_have_the_simd_loops_unless_asked_not_to():
    import platform

    if platform.machine() not in ("x86_64", "AMD64"):
        pytest.skip("the SSE2 loops exist on x86-64 only")
    if os.environ.get("PYCOLLIDE_EXPECT_SIMD") == "0" or not pc.build_info()["simd"]:
        # a PYCOLLIDE_NO_SIMD=1 build: pycollide info must say so
        from pycollide.cli.info import version_line

        assert "SIMD off" in version_line()
    else:
        assert pc.build_info()["simd"]


def test_openmp_is_what_the_build_asked_for():
    assert pc.build_info()["openmp"] == _expected("PYCOLLIDE_EXPECT_OPENMP")


def test_simd_is_what_the_build_asked_for():
    from pycollide.core import _buildinfo

    expected = _expected("PYCOLLIDE_EXPECT_SIMD")
    assert pc.build_info()["simd"] == _buildinfo.simd_enabled() == expected
