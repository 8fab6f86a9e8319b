"""Build the pycollide Cython extensions.

OpenMP is detected at build time by compiling and linking a tiny program with
``-fopenmp``.  Without OpenMP the extensions still build (``prange`` then runs
serially) and the build says so; ``pycollide info`` reports which one you got.
``PYCOLLIDE_DISABLE_OPENMP=1`` forces the serial build; ``PYCOLLIDE_NO_SIMD=1``
builds every hand-written SSE2 loop from its scalar twin (the same bits).

Floating-point flags: ``-ffp-contract=off`` stops the compiler from fusing
multiply-adds, which could otherwise differ between a vectorised loop body and
its scalar tail -- and the tail moves with the thread split.  No ``-ffast-math``.
"""
import os
import shutil
import subprocess
import sys
import tempfile

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

MODULES = ["_hash", "_forces", "_implicit", "_integrate", "_buildinfo"]

OPENMP_TEST = r"""
#include <omp.h>
#include <stdio.h>
int main(void) {
    int n = 0;
    #pragma omp parallel reduction(+:n)
    n += 1;
    printf("%d\n", n);
    return omp_get_max_threads() > 0 ? 0 : 1;
}
"""


def _compiler_supports_openmp(compiler) -> bool:
    if os.environ.get("PYCOLLIDE_DISABLE_OPENMP"):
        return False
    tmp = tempfile.mkdtemp()
    try:
        src = os.path.join(tmp, "omp_test.c")
        with open(src, "w") as fh:
            fh.write(OPENMP_TEST)
        objs = compiler.compile([src], output_dir=tmp, extra_postargs=["-fopenmp"])
        exe = os.path.join(tmp, "omp_test")
        compiler.link_executable(objs, exe, extra_postargs=["-fopenmp"])
        subprocess.run([exe], check=True, capture_output=True, timeout=30)
        return True
    except Exception:  # noqa: BLE001 - any failure means "no usable OpenMP"
        return False
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


class BuildExt(build_ext):
    def build_extensions(self):
        openmp = _compiler_supports_openmp(self.compiler)
        no_simd = os.environ.get("PYCOLLIDE_NO_SIMD", "") in ("1", "yes", "true")
        if no_simd:
            print("pycollide: PYCOLLIDE_NO_SIMD: building the scalar loops only (no SSE2 intrinsics)")
        if openmp:
            print("pycollide: OpenMP found, building parallel kernels (-fopenmp)")
        else:
            print("pycollide: WARNING: OpenMP not available; building SERIAL kernels", file=sys.stderr)
        for ext in self.extensions:
            # -fno-math-errno: sqrt becomes one instruction (no errno branch);
            # it changes no result, only whether errno is set
            ext.extra_compile_args = ["-O3", "-ffp-contract=off", "-fno-fast-math",
                                      "-fno-math-errno", "-std=c11"]
            ext.define_macros = [("PYCOLLIDE_OPENMP", "1" if openmp else "0"),
                                 ("PYCOLLIDE_NO_SIMD", "1" if no_simd else "0"),
                                 ("NPY_NO_DEPRECATED_API", "NPY_1_7_API_VERSION")]
            if openmp:
                ext.extra_compile_args.append("-fopenmp")
                ext.extra_link_args = ["-fopenmp"]
        super().build_extensions()


def extensions():
    from Cython.Build import cythonize

    exts = [
        Extension(f"pycollide.core.{name}", [f"pycollide/core/{name}.pyx"], include_dirs=["pycollide/core"])
        for name in MODULES
    ]
    return cythonize(
        exts,
        language_level=3,
        compiler_directives={
            "boundscheck": False,
            "wraparound": False,
            "cdivision": True,
            "initializedcheck": False,
            "nonecheck": False,
        },
    )


setup(ext_modules=extensions(), cmdclass={"build_ext": BuildExt})
