"""Brute-force references and small scene builders shared by the tests."""
from __future__ import annotations

import os
import platform

import numpy as np

import pycollide as pc


def brute_force_pairs(x, r, thickness=0.0, box=None):
    """O(N^2) reference for find_pairs, with the same arithmetic:
    dx = x_i - x_j (minimum image), d = sqrt(dx^2 + dy^2), touch iff d < (r_i + r_j) + H."""
    x = np.asarray(x, dtype=np.float64).reshape(-1, 2)
    r = np.asarray(r, dtype=np.float64)
    n = len(x)
    if n < 2:
        return np.zeros((0, 2), dtype=np.int64)
    out = []
    for i in range(n - 1):  # row by row keeps memory at O(N)
        d = x[i] - x[i + 1:]
        if box is not None:
            L = np.array([box[2] - box[0], box[3] - box[1]])
            d = d - L * np.rint(d / L)
        dist = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
        reach = (r[i] + r[i + 1:]) + thickness
        j = np.flatnonzero(dist < reach) + i + 1
        out.append(np.stack([np.full(len(j), i), j], axis=1))
    return np.concatenate(out).astype(np.int64)


def gas_scene(n, seed=0, area_fraction=0.5, radius=0.5, stiffness=1e3, damping=0.0, dt=1e-3,
              steps=100, integrator="velocity-verlet", overlaps=True):
    """Periodic gas; overlaps=False puts the discs on a jittered lattice."""
    rng = np.random.default_rng(seed)
    L = float(np.sqrt(n * np.pi * radius ** 2 / area_fraction))
    if overlaps:
        x = rng.uniform(0, L, (n, 2))
    else:
        m = int(np.ceil(np.sqrt(n)))
        a = L / m
        assert a > 2 * radius
        g = np.stack(np.meshgrid(np.arange(m), np.arange(m)), -1).reshape(-1, 2)[:n]
        jitter = rng.uniform(-1, 1, (n, 2)) * 0.49 * (a - 2 * radius)
        x = (g + 0.5) * a + jitter
    v = rng.normal(size=(n, 2))
    v -= v.mean(axis=0)
    return pc.Scene(positions=x, velocities=v, masses=np.ones(n), radii=np.full(n, radius),
                    dt=dt, steps=steps, integrator=integrator,
                    contact=pc.Contact(stiffness, damping), periodic=pc.Box(0, 0, L, L))


def mixed_scene(n=3000, seed=0, integrator="velocity-verlet", dt=2e-4, steps=200):
    """Contacts with damping and thickness, walls, gravity, some fixed discs, polydisperse."""
    rng = np.random.default_rng(seed)
    W = float(np.sqrt(n) * 1.1)
    x = rng.uniform(0.5, W - 0.5, (n, 2))
    r = rng.uniform(0.2, 0.5, n)
    v = rng.normal(size=(n, 2))
    fixed = np.zeros(n, dtype=bool)
    fixed[rng.choice(n, n // 50, replace=False)] = True
    return pc.Scene(positions=x, velocities=v, masses=np.pi * r ** 2, radii=r, fixed=fixed,
                    dt=dt, steps=steps, integrator=integrator, gravity=(0.0, -9.81),
                    contact=pc.Contact(2e3, 1.0, 0.01), walls=pc.Walls(0, 0, W, W, 5e3))


def two_body_scene(v=1.0, m=1.0, radius=0.5, stiffness=1e4, damping=0.0, dt=None,
                   integrator="velocity-verlet", gap=0.25):
    meff = m / 2
    tc = np.pi * np.sqrt(meff / stiffness)
    if dt is None:
        dt = tc / 2000
    x = [[-radius - gap / 2, 0.0], [radius + gap / 2, 0.0]]
    return pc.Scene(positions=x, velocities=[[v, 0.0], [-v, 0.0]], masses=[m, m],
                    radii=[radius, radius], dt=dt, steps=0, integrator=integrator,
                    contact=pc.Contact(stiffness, damping))


def collision(sim, max_steps=200000):
    """Step sim until its discs have touched and separated: (contact time [s], the
    velocities after, float64 (N, 2))."""
    t_in = t_out = None
    for _ in range(max_steps):
        sim.step(1)
        touching = sim.energy().contacts > 0
        if touching and t_in is None:
            t_in = sim.time
        if t_in is not None and not touching:
            t_out = sim.time
            break
    assert t_out is not None, "no separation"
    return t_out - t_in, sim.velocities.copy()


def interrupt_on_call(real, n):
    """A stand-in for the callable real that raises KeyboardInterrupt on its
    n-th call (as a signal handler would there) and calls real otherwise."""
    calls = {"n": 0}

    def wrapper(*args, **kw):
        calls["n"] += 1
        if calls["n"] == n:
            raise KeyboardInterrupt
        return real(*args, **kw)

    return wrapper


def temporary_of(path):
    """The temporary a running pycollide writes for the output ``path``
    (``.NAME.pycollide-PID.tmp`` beside it; pycollide.io.output), or None."""
    import glob
    import os

    d, name = os.path.split(os.path.abspath(os.fspath(path)))
    found = sorted(glob.glob(os.path.join(glob.escape(d), f".{glob.escape(name)}.pycollide-*.tmp")))
    return found[0] if found else None


def simd_built() -> bool:
    """Whether the SIMD loops should have run: PYCOLLIDE_EXPECT_SIMD when set
    (.ci/run sets it for each build), else an x86-64 build with SIMD on."""
    expected = os.environ.get("PYCOLLIDE_EXPECT_SIMD")
    if expected is not None:
        return expected == "1"
    return platform.machine() in ("x86_64", "AMD64") and pc.build_info()["simd"]
