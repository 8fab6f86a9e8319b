"""The damped normal terms of the frictionless flat gather (_damped_terms.h:
an SSE2 loop) give their scalar twin's bits, and both give _pair_term's
definition, on blocks made of the awkward cases."""

import numpy as np
import pytest

import pycollide as pc
from pycollide.core import _forces

from _reference import simd_built

pytestmark = pytest.mark.kernels


def _block(seed: int, c: int = 301):
    """c screened pairs: in contact and in the skin, a pair exactly at its
    reach, -0.0 separations, coincident centres (s2 == 0: the caller's to
    redo), approaching and separating, huge, infinite and NaN relative
    velocities, per-pair reaches."""
    rng = np.random.default_rng(seed)
    reach = rng.uniform(0.8, 1.2, c)
    d = reach * rng.uniform(0.5, 1.5, c)
    d[::17] = reach[::17]                              # exactly at the reach
    ang = rng.uniform(0.0, 2.0 * np.pi, c)
    sx, sy = d * np.cos(ang), d * np.sin(ang)
    sx[5::23] = -0.0                                   # along y, with a -0.0 x
    sy[7::29] = 0.0
    sx[11::41] = 0.0                                   # coincident centres
    sy[11::41] = 0.0
    s2 = sx * sx + sy * sy
    dvx, dvy = rng.normal(size=c) * 3.0, rng.normal(size=c) * 3.0
    dvx[3::31] = 1e200
    dvy[9::37] = np.inf
    dvx[13::43] = np.nan
    dvx[15::47], dvy[15::47] = np.nan, -np.nan          # two NaNs of opposite signs
    dvx[19::53], dvy[19::53] = np.nan, -np.inf
    sy[19::53] = 0.0
    return sx, sy, s2, reach, dvx, dvy


def _pair_term(sx, sy, s2, reach, dvx, dvy, K, C):
    """_pair_term's definition with numpy (each elementwise operation rounds
    once, in _pair_term's order), for pairs with s2 > 0."""
    with np.errstate(all="ignore"):
        d = np.sqrt(s2)
        delta = reach - d
        delta = np.where(delta > 0.0, delta, 0.0)
        inv = 1.0 / d
        nx, ny = sx * inv, sy * inv
        fn = K * delta
        vn = dvx * nx + dvy * ny
        fn = (fn - C * vn) * (delta > 0.0).astype(np.float64)
        return fn * nx, fn * ny


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("uniform", [False, True], ids=["reaches", "uniform"])
@pytest.mark.parametrize("C", [5.0, 1e-300, 3e4])
def test_sse2_loop_gives_the_scalar_bits(seed, uniform, C):
    sx, sy, s2, reach, dvx, dvy = _block(seed)
    if uniform:
        reach = np.full_like(reach, 1.05)
    same, fx, fy, simd = _forces.damped_paths_agree(sx, sy, s2, reach, dvx, dvy, 1e3, C,
                                                    reach0=1.05, uniform=uniform)
    assert same
    assert simd == simd_built()
    # every finite result bitwise; a NaN (only from a non-finite velocity) as NaN
    ok = s2 > 0.0
    want_x, want_y = _pair_term(sx, sy, s2, reach, dvx, dvy, 1e3, C)
    for got, want in ((fx, want_x), (fy, want_y)):
        nan = np.isnan(want)
        assert np.array_equal(np.isnan(got[ok]), nan[ok])
        assert nan[ok].sum() >= 8
        np.testing.assert_array_equal(got[ok & ~nan].view(np.int64),
                                      want[ok & ~nan].view(np.int64))
    # out of reach: an exact zero, whatever the velocity (a NaN one gives NaN * 0)
    out = ok & (np.sqrt(s2) >= reach) & np.isfinite(dvx) & np.isfinite(dvy)
    assert out.sum() > 50 and np.all(fx[out] == 0.0) and np.all(fy[out] == 0.0)


def test_nan_results_differ_at_most_in_sign():
    """Two NaN products of opposite signs in v_n: the twins' NaN may differ in
    sign (operand order), which the comparison allows, and nothing else."""
    c = 64
    sx, sy = np.full(c, 0.6), np.zeros(c)
    s2 = sx * sx
    dvx, dvy = np.full(c, np.nan), np.full(c, -np.nan)
    same, fx, fy, _ = _forces.damped_paths_agree(sx, sy, s2, np.ones(c), dvx, dvy, 1e3, 5.0)
    assert same and np.all(np.isnan(fx)) and np.all(np.isnan(fy))


@pytest.mark.parametrize("c", [0, 1, 2, 3])
def test_short_blocks_and_the_odd_tail(c):
    sx, sy, s2, reach, dvx, dvy = (a[:c].copy() for a in _block(9, 8))
    s2 = np.where(s2 > 0.0, s2, 1.0)
    same, fx, fy, _ = _forces.damped_paths_agree(sx, sy, s2, reach, dvx, dvy, 1e3, 5.0)
    assert same and len(fx) == c
