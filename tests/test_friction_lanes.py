"""The frictional force pass's SIMD loops (_friction_terms.h: SSE2 and AVX
lanes; _screen.h: the frictional screen) give their scalar twins' bits on
blocks made of the awkward cases."""

import numpy as np
import pytest

import pycollide as pc
from pycollide.core import _forces

from _reference import simd_built

pytestmark = pytest.mark.kernels


def _cpu_has_avx() -> bool:
    try:
        with open("/proc/cpuinfo") as f:
            return " avx " in f.read().replace("\n", " ")
    except OSError:
        return False


H = 0.05   # the blocks' contact thickness: reach r_i + r_j + H, torque arm (r_i + H/2) - delta/2


def _block(seed: int, c: int = 203, uniform: bool = False):
    """c screened entries over 40 discs with every regime the law has:
    sticking and sliding, fresh and held histories, histories along the
    normal (the projection's threshold either side), -0.0 components, a
    pair exactly at its reach, pairs out of reach (ended histories),
    coincident centres (s2 == 0, redone by the caller), huge and NaN
    velocities, spinning discs.  ``uniform``: every radius 0.5 (the gather
    that reads no radius)."""
    rng = np.random.default_rng(seed)
    n = 40
    r = rng.uniform(0.4, 0.6, n)
    if uniform:
        r[:] = 0.5
    v = rng.normal(0, 1, 2 * n)
    w = rng.normal(0, 3, n)
    v[7] = 1e200
    v[9] = np.nan
    w[11] = -0.0
    ci = np.sort(rng.integers(0, n, c)).astype(np.int32)
    cj = ((ci + rng.integers(1, n, c)) % n).astype(np.int32)
    ck = rng.permutation(3 * c)[:c].astype(np.int64)
    reach = r[ci] + r[cj] + H
    d = reach * rng.uniform(0.6, 1.1, c)
    ang = rng.uniform(0, 2 * np.pi, c)
    sx, sy = d * np.cos(ang), d * np.sin(ang)
    sx[3], sy[3] = reach[3], 0.0                  # exactly at the reach
    sx[5], sy[5] = 0.0, 0.0                       # coincident centres
    sx[6], sy[6] = -0.0, reach[6] * 0.9
    s2 = sx * sx + sy * sy
    hxi = rng.normal(0, 1e-3, 2 * 3 * c)
    hxi[2 * ck[10:40]] = 0.0                      # fresh contacts
    hxi[2 * ck[10:40] + 1] = 0.0
    nx, ny = sx / np.sqrt(s2 + 1e-300), sy / np.sqrt(s2 + 1e-300)
    for t in range(40, 60):                       # along the normal: near the threshold
        hxi[2 * ck[t]], hxi[2 * ck[t] + 1] = 1e-4 * nx[t], 1e-4 * ny[t]
    for t in range(60, 70):
        hxi[2 * ck[t]], hxi[2 * ck[t] + 1] = 1e-18 * nx[t], -0.0
    hxi[2 * ck[70:90]] *= 1e3                     # far beyond the cone: sliding
    return ci, cj, ck, sx, sy, s2, reach, v, w, r, hxi


WIDTHS = [2, 4]


@pytest.mark.parametrize("width", WIDTHS)
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("C,CT", [(0.0, 0.0), (5.0, 2.5)])
@pytest.mark.parametrize("mu", [0.5, 0.0, -0.0])
@pytest.mark.parametrize("update", [1, 0])
@pytest.mark.parametrize("uniform", [False, True])
@pytest.mark.parametrize("lammps_arms", [0, 1])
def test_friction_lanes_give_the_scalar_bits(width, seed, C, CT, mu, update, uniform, lammps_arms):
    ci, cj, ck, sx, sy, s2, reach, v, w, r, hxi = _block(seed, uniform=uniform)
    same, terms, ran = _forces.friction_paths_agree(ci, cj, ck, sx, sy, s2, reach, v, w, r,
                                                    hxi, 1e3, C, mu, 2.0 / 7.0 * 1e3 * 3.5,
                                                    CT, 1e-3, update, width, H, lammps_arms)
    assert same
    expect = width if simd_built() and (width == 2 or _cpu_has_avx()) else 1
    assert ran == expect
    tx, ty, tq = terms[:3]
    ok = s2 != 0.0
    touching = ok & (np.sqrt(s2) < reach)
    # the block exercises what it says: contacts, non-contacts, sliding
    assert touching.sum() > 50 and (ok & ~touching).sum() > 20
    assert np.all(tx[ok & ~touching] == 0.0) and not np.any(np.signbit(tx[ok & ~touching]))
    if mu > 0:
        assert np.count_nonzero(tq[touching & np.isfinite(tq)]) > 50
    else:
        finite = touching & np.isfinite(tq)      # (NaN velocities give NaN torques)
        assert finite.sum() > 50 and np.all(tq[finite] == 0.0)


def test_friction_width_is_the_widest_the_machine_has():
    expect = (4 if _cpu_has_avx() else 2) if simd_built() else 1
    assert _forces.friction_width() == expect


@pytest.mark.parametrize("upd", [0, 1])
@pytest.mark.parametrize("periodic", [0, 1])
@pytest.mark.parametrize("uniform", [0, 1])
def test_friction_screen_gives_the_scalar_bits(upd, periodic, uniform):
    """_screen.h's frictional screen keeps what its scalar twin keeps: the
    contacts, and (reading the histories) the ended contacts that still
    hold one, -0.0 and NaN histories included."""
    rng = np.random.default_rng(5)
    Lx, Ly = 20.0, 12.0
    n = 64
    x = rng.uniform(0, 1, (n, 2)) * [Lx, Ly]
    x[3] = x[4] = [5.0, 6.0]
    x[6] = [Lx / 2, Ly / 2]
    x[5] = [0.0, 0.0]
    x[8] = [np.nan, 1.0]
    r = np.full(n, 0.5) if uniform else rng.uniform(0.4, 0.6, n)
    ti, idx = [], []
    for i in range(n):
        js = rng.choice(n, size=6, replace=False)
        for k, j in enumerate(js):
            ti.append(i if k == 0 else -1)
            idx.append(j)
    m = len(idx)
    hxi = np.where(rng.uniform(size=2 * m) < 0.3, rng.normal(0, 1e-3, 2 * m), 0.0)
    hxi[::17] = -0.0
    hxi[5] = np.nan
    same, c = _forces.screen_friction_paths_agree(np.array(ti, np.int32), np.array(idx, np.int32),
                                                  x.ravel().copy(), r, hxi, upd, periodic, Lx,
                                                  Ly, uniform, 1.05, 0.05)
    assert same
    assert 0 < c < m


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("C,CT", [(0.0, 0.0), (5.0, 2.5)])
@pytest.mark.parametrize("update", [1, 0])
@pytest.mark.parametrize("lammps_arms", [0, 1])
def test_friction_lanes_are_the_python_law_bitwise(seed, C, CT, update, lammps_arms):
    """The force pass's terms (the widest lanes) against numpy: the linear law's
    spring and dashpot, the contact velocity (with the torque arms, or LAMMPS's full
    radii) and laws.LinearHistoryTangential.step, the same bits for every
    touching entry with finite velocities -- histories
    turned by more than 90 degrees, below LAMMPS's threshold (the vector form),
    fresh and sliding ones included."""
    from pycollide.core import laws

    K, mu, KT, h = 1e3, 0.5, 2.0 / 7.0 * 1e3 * 3.5, 1e-3
    ci, cj, ck, sx, sy, s2, reach, v, w, r, hxi = _block(seed)
    same, terms, _ = _forces.friction_paths_agree(ci, cj, ck, sx, sy, s2, reach, v, w, r,
                                                  hxi, K, C, mu, KT, CT, h, update, 0, H,
                                                  lammps_arms)
    assert same
    tx, ty, tq, xa, xb = terms
    with np.errstate(all="ignore"):
        d = np.sqrt(s2)
        delta = np.maximum(reach - d, 0.0)
        inv = 1.0 / d
        nx, ny = sx * inv, sy * inv
        dvx = v[2 * ci] - v[2 * cj]
        dvy = v[2 * ci + 1] - v[2 * cj + 1]
        fn = K * delta
        if C != 0.0:
            fn = fn - C * (dvx * nx + dvy * ny)
        wsum = r[ci] * w[ci] + r[cj] * w[cj]
        if not lammps_arms:     # a_i w_i + a_j w_j, as the kernels form it
            wsum = wsum + (0.5 * H - 0.5 * delta) * (w[ci] + w[cj])
        vc = np.stack([dvx + wsum * ny, dvy - wsum * nx], axis=1)
        xi0 = np.stack([hxi[2 * ck], hxi[2 * ck + 1]], axis=1)
        xi, ft = laws.LinearHistoryTangential(mu, KT, CT).step(
            xi0, np.stack([nx, ny], axis=1), vc, fn, h, update=bool(update))
        fx = np.where((ft[:, 0] != 0) | (ft[:, 1] != 0), fn * nx + ft[:, 0], fn * nx)
        fy = np.where((ft[:, 0] != 0) | (ft[:, 1] != 0), fn * ny + ft[:, 1], fn * ny)
        torque = -((r[ci] + 0.5 * H) - 0.5 * delta) * (nx * ft[:, 1] - ny * ft[:, 0])
    fine = (s2 != 0) & (d < reach) & np.isfinite(vc).all(axis=1)
    assert fine.sum() > 50
    # the block holds turned (xi . t < 0 after the turn), below-threshold and fresh histories
    rsht = np.abs(xi0[:, 0] * nx + xi0[:, 1] * ny) * KT
    assert np.count_nonzero(fine & (rsht > 1e-10 * mu * np.abs(fn))) > 30
    assert np.count_nonzero(fine & (rsht <= 1e-10 * mu * np.abs(fn)) & (xi0 != 0).any(axis=1)) > 3
    for got, want in ((tx, fx), (ty, fy), (tq, torque)):
        assert np.array_equal(got[fine].view(np.int64), want[fine].view(np.int64))
    if update:
        assert np.array_equal(xa[fine].view(np.int64), xi[fine, 0].view(np.int64))
        assert np.array_equal(xb[fine].view(np.int64), xi[fine, 1].view(np.int64))
