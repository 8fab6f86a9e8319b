"""The tangential forces of the contacts (Simulation.tangential_forces) and the
recording overlay that draws them (``--overlay tangential``)."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import pycollide as pc
from pycollide import generate
from pycollide.core import laws

rr = pytest.importorskip("rerun")
from test_recording import read_rrd  # noqa: E402


def _pile(n=150, steps=12000):
    scene = generate.pile(n, seed=3, friction=0.5)
    sim = pc.Simulation(scene, threads=2)
    sim.step(steps)
    return scene, sim


def test_tangential_forces_are_the_law_from_the_history():
    """Each pair's force is laws.LinearHistoryTangential's evaluation (not
    advanced) from the contact's stored xi, the current normal, the contact
    velocity v_i - v_j + (a_i w_i + a_j w_j) (n_y, -n_x) with the torque arms
    a = (r + H/2) - delta/2 and the total normal force; the contact point lies
    a_i from x_i along -n."""
    scene, sim = _pile()
    pairs, ft, pts = sim.tangential_forces()
    assert len(pairs) > 100 and np.array_equal(pairs, sim.contacts())
    start, pid, xi_all = sim._engine.pair_history()
    x, v, w, r = sim.positions, sim.velocities, sim.angular_velocities, scene.radii
    i, j = pairs[:, 0], pairs[:, 1]
    xi = np.array([xi_all[start[a]:start[a + 1]][pid[start[a]:start[a + 1]] == b][0]
                   for a, b in pairs])
    d = x[i] - x[j]
    dist = np.sqrt((d * d).sum(1))
    n = d * (1.0 / dist)[:, None]
    delta = r[i] + r[j] + scene.contact.thickness - dist
    mu, kt, ct, _ = scene.friction.resolved(scene.contact, scene.walls.stiffness)
    fn = scene.contact.stiffness * delta - scene.contact.damping * ((v[i] - v[j]) * n).sum(1)
    h = scene.contact.thickness
    ai, aj = (r[i] + 0.5 * h) - 0.5 * delta, (r[j] + 0.5 * h) - 0.5 * delta
    wsum = ai * w[i] + aj * w[j]
    vc = (v[i] - v[j]) + wsum[:, None] * np.stack([n[:, 1], -n[:, 0]], 1)
    _, want = laws.LinearHistoryTangential(mu, kt, ct).step(xi, n, vc, fn, scene.dt, update=False)
    np.testing.assert_allclose(ft, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    assert np.count_nonzero(np.abs(ft).sum(1)) > 0.8 * len(pairs)
    np.testing.assert_allclose(pts, x[i] - ai[:, None] * n, rtol=0, atol=1e-12)


def test_tangential_forces_need_friction():
    sim = pc.Simulation(generate.pile(30, seed=1), threads=1)
    with pytest.raises(pc.SceneError, match="no friction"):
        sim.tangential_forces()
    f = sim.frame(tangential=True)
    assert f.tangential_forces is None


def test_frame_carries_the_pairs_with_their_forces():
    """The frame's arrows: the pairs' forces, then the walls' and segments'."""
    scene, sim = _pile(80, 8000)
    f = sim.frame(tangential=True)
    pairs, ft, pts = sim.tangential_forces()
    discs, bodies, sft, spt = sim.static_tangential_forces()
    assert len(discs) > 5 and set(bodies.tolist()) <= {-1, -2, -3}     # the pile's box
    assert np.array_equal(f.pairs, pairs)
    assert np.array_equal(f.tangential_forces[0], np.concatenate([pts, spt]))
    assert np.array_equal(f.tangential_forces[1], np.concatenate([ft, sft]))


def _slope_scene(theta_deg, mu, n=3, segment=True):
    """n discs side by side on a slope of theta_deg: a segment through the
    origin (segment=True) or the floor wall of a box under tilted gravity,
    heavily damped normal contacts (they settle onto the slope at once)."""
    th = np.radians(theta_deg)
    K, C = 1e5, 400.0
    if segment:
        down = np.array([np.cos(th), -np.sin(th)])
        up_n = np.array([np.sin(th), np.cos(th)])
        segs = [[-60 * down[0], -60 * down[1], 60 * down[0], 60 * down[1], K]]
        x0 = np.array([2.5 * k * down + 0.499 * up_n for k in range(n)])
        return pc.Scene(positions=x0, velocities=np.zeros((n, 2)), masses=np.ones(n),
                        radii=np.full(n, 0.5), dt=1e-4, steps=1, contact=pc.Contact(K, C),
                        segments=segs, gravity=(0.0, -9.81), friction=pc.Friction(mu))
    g = 9.81 * np.array([np.sin(th), -np.cos(th)])
    x0 = np.array([[5.0 + 2.5 * k, 0.499] for k in range(n)])
    return pc.Scene(positions=x0, velocities=np.zeros((n, 2)), masses=np.ones(n),
                    radii=np.full(n, 0.5), dt=1e-4, steps=1, contact=pc.Contact(K, C),
                    walls=pc.Walls(0.0, 0.0, 200.0, 50.0, K), gravity=tuple(g),
                    friction=pc.Friction(mu))


@pytest.mark.parametrize("segment", [True, False], ids=["segment", "floor-wall"])
@pytest.mark.parametrize("theta,mu", [(40.0, 0.2), (20.0, 0.5)], ids=["sliding", "rolling"])
def test_static_tangential_forces_are_the_law_from_the_history(segment, theta, mu):
    """Each disc's one contact with the slope: the body (segment 0 or the
    bottom wall, -3), laws.LinearHistoryTangential's evaluation (not
    advanced) from the stored xi at the current state, the contact point
    r below the centre along -n; sliding (tan theta > 3 MU) it lies on the
    Coulomb cone, |F_t| = MU |F_n|, and points up the slope; rolling it
    holds the disc at (1/3) m g sin(theta) below the cone."""
    scene = _slope_scene(theta, mu, segment=segment)
    sim = pc.Simulation(scene, threads=2)
    sim.step(3000)
    discs, bodies, ft, pts = sim.static_tangential_forces()
    assert discs.tolist() == [0, 1, 2] and bodies.tolist() == ([0] * 3 if segment else [-3] * 3)
    th = np.radians(theta)
    if segment:
        n = np.tile([np.sin(th), np.cos(th)], (3, 1))
        xi = sim._engine.segment_history()[2]
        up = np.array([-np.cos(th), np.sin(th)])
    else:
        n = np.tile([0.0, 1.0], (3, 1))
        xi = sim._engine.wall_history()[:, 2]
        up = np.array([-1.0, 0.0])
    x, v, w = sim.positions, sim.velocities, sim.angular_velocities
    delta = 0.5 - (x * n).sum(1)
    fn = 1e5 * delta - 400.0 * (v * n).sum(1)
    mu_, kt, ct, wkt = scene.friction.resolved(scene.contact, 1e5)
    vc = v + (0.5 * w)[:, None] * np.stack([n[:, 1], -n[:, 0]], 1)
    _, want = laws.LinearHistoryTangential(mu_, kt if segment else wkt, ct).step(
        xi, n, vc, fn, scene.dt, update=False)
    np.testing.assert_allclose(ft, want, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(pts, x - 0.5 * n, rtol=0, atol=1e-12)
    mag = np.hypot(ft[:, 0], ft[:, 1])
    assert np.all(ft @ up > 0.99 * mag)
    if np.tan(th) > 3 * mu:
        np.testing.assert_allclose(mag, mu * np.abs(fn), rtol=1e-9)
    else:
        np.testing.assert_allclose(mag, 9.81 * np.sin(th) / 3.0, rtol=0.02)
        assert np.all(mag < 0.9 * mu * np.abs(fn))


def test_static_tangential_forces_leave_fixed_discs_out_and_need_friction():
    scene = _slope_scene(40.0, 0.2)
    sim = pc.Simulation(scene.replace(fixed=[False, True, False]), threads=1)
    sim.step(200)
    assert sim.static_tangential_forces()[0].tolist() == [0, 2]
    plain = pc.Simulation(scene.replace(friction=None), threads=1)
    with pytest.raises(pc.SceneError, match="no friction"):
        plain.static_tangential_forces()


def test_frame_draws_a_disc_on_a_segment():
    """A disc whose only contact is a segment: the frame has its arrow."""
    sim = pc.Simulation(_slope_scene(40.0, 0.2, n=1), threads=1)
    sim.step(2000)
    f = sim.frame(tangential=True)
    _, _, ft, pts = sim.static_tangential_forces()
    assert len(f.pairs) == 0 and len(ft) == 1
    assert np.array_equal(f.tangential_forces[0], pts) and np.array_equal(f.tangential_forces[1], ft)


@pytest.mark.parametrize("mode", ["columns", "log"])
def test_recording_draws_the_tangential_arrows(tmp_path, mode):
    from pycollide.io.recording import Recorder

    scene = generate.pile(80, seed=3, friction=0.5).replace(steps=300)
    sim = pc.Simulation(scene, threads=1)
    sim.step(8000)                                   # (the pile falls into contact first)
    path = tmp_path / "t.rrd"
    rec = Recorder(scene, path, overlays="tangential", mode=mode)
    want = {}

    class Keep:
        def log_frame(self, frame):
            want[frame.step] = frame.tangential_forces

    try:
        sim.run(300, every=100, writers=[rec, Keep()], tangential=True)
    finally:
        rec.close()
    temporal, static = read_rrd(path)
    got = temporal["/world/tangential"]
    assert sorted(got) == sorted(want) == [8000, 8100, 8200, 8300]
    sigma = rec.tangential_sigma
    assert sigma > 0
    for step, (pts, ft) in want.items():
        row = got[step]
        origins = np.asarray(row["Arrows2D:origins"].values.flatten().to_numpy()).reshape(-1, 2)
        vectors = np.asarray(row["Arrows2D:vectors"].values.flatten().to_numpy()).reshape(-1, 2)
        np.testing.assert_array_equal(origins, pts.astype(np.float32))
        np.testing.assert_array_equal(vectors, (ft * sigma).astype(np.float32))
    assert len(got[8300]["Arrows2D:vectors"].values) > 50


def test_recorder_leaves_the_overlay_out_without_friction(tmp_path):
    from pycollide.io.recording import Recorder, parse_overlays

    scene = generate.pile(20, seed=1).replace(steps=20)
    with Recorder(scene, tmp_path / "x.rrd", overlays=parse_overlays("all")) as rec:
        assert rec.overlays == parse_overlays("all") - {"tangential"}
        pc.Simulation(scene, threads=1).run(20, every=10, writers=[rec], pairs=True, cells=True)
    temporal, _ = read_rrd(tmp_path / "x.rrd")
    assert "/world/tangential" not in temporal and sorted(temporal["/world/contacts"]) == [0, 10, 20]


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "pycollide", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


def test_cli_overlay_tangential(tmp_path):
    frictionless = tmp_path / "pile.txt"
    frictional = tmp_path / "pile-mu.txt"
    pc.write_scene(generate.pile(40, seed=1).replace(steps=200), str(frictionless))
    pc.write_scene(generate.pile(40, seed=1, friction=0.5).replace(steps=200), str(frictional))
    bad = _cli("simulate", str(frictionless), "--rrd", "a.rrd", "--overlay", "tangential",
               "--quiet", cwd=tmp_path)
    assert bad.returncode == 2 and "no friction" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1 and not (tmp_path / "a.rrd").exists()
    ok = _cli("simulate", str(frictionless), "--rrd", "b.rrd", "--overlay", "all", "--quiet",
              cwd=tmp_path)
    assert ok.returncode == 0, ok.stderr
    ok = _cli("simulate", str(frictional), "--rrd", "c.rrd", "--overlay", "tangential",
              "--every", "50", "--quiet", cwd=tmp_path)
    assert ok.returncode == 0, ok.stderr
    temporal, _ = read_rrd(tmp_path / "c.rrd")
    assert sorted(temporal["/world/tangential"]) == [0, 50, 100, 150, 200]


def test_static_tangential_forces_on_a_reordered_pile():
    """A pile on a zigzag of segments in its walled box, reordered in memory:
    each wall and segment contact, found here from the geometry, has the law's
    value from its own history slot (by user id: the box walls' 4 slots, the
    segment slots in file order, none for a contact the last step did not
    see), the same on 1 and 2 threads; the calls advance nothing."""
    from pycollide.core.segments import segment_contacts

    base = generate.pile(300, seed=5, friction=0.5)
    W = base.walls
    xs = np.linspace(W.xmin, W.xmax, 9)
    segs = np.array([[a, 1.0 + 0.6 * (k % 2), b, 1.6 - 0.6 * (k % 2), 8e4]
                     for k, (a, b) in enumerate(zip(xs[:-1], xs[1:]))])
    scene = base.replace(segments=segs, steps=1)
    sims = []
    for threads in (1, 2):
        sim = pc.Simulation(scene, threads=threads)
        sim.step(6000)
        sims.append(sim)
    sim = sims[1]
    assert not np.array_equal(np.asarray(sim._engine.ids_arr)[:scene.n], np.arange(scene.n))
    discs, bodies, ft, pts = sim.static_tangential_forces()
    for a, b in zip(sims[0].static_tangential_forces(), (discs, bodies, ft, pts)):
        assert np.array_equal(a, b)
    x, v, w, r = sim.positions, sim.velocities, sim.angular_velocities, scene.radii
    H, C = scene.contact.thickness, scene.contact.damping
    mu, kt, ct, wkt = scene.friction.resolved(scene.contact, W.stiffness)
    skt = scene.friction.segment_stiffnesses(segs)
    wall_xi = sim._engine.wall_history()
    start, seg_of, seg_xi = sim._engine.segment_history()
    want = []                                   # (disc, body, n, fn, KT, xi)
    for q in range(scene.n):
        over = r[q] + H - np.array([x[q, 0] - W.xmin, W.xmax - x[q, 0],
                                    x[q, 1] - W.ymin, W.ymax - x[q, 1]])
        for k in np.flatnonzero(over > 0):
            sign = 1.0 if k % 2 == 0 else -1.0
            n = np.array([sign, 0.0]) if k < 2 else np.array([0.0, sign])
            want.append((q, -1 - k, n, W.stiffness * over[k] - C * (v[q] @ n), wkt,
                         wall_xi[q, k]))
    for q, k, delta, n in zip(*segment_contacts(x, r, H, segs)):
        held = seg_xi[start[q]:start[q + 1]][seg_of[start[q]:start[q + 1]] == k]
        want.append((q, k, n, segs[k, 4] * delta - C * (v[q] @ n), skt[k],
                     held[0] if len(held) else np.zeros(2)))
    want.sort(key=lambda e: (e[0], e[1] >= 0, abs(e[1])))
    assert [e[0] for e in want] == discs.tolist() and [e[1] for e in want] == bodies.tolist()
    assert np.sum(bodies < 0) >= 8 and np.sum(bodies >= 0) >= 8
    _, per_disc = np.unique(discs[bodies >= 0], return_counts=True)
    assert per_disc.max() >= 2                  # a disc in a corner of the zigzag
    for (q, k, n, fn, KT, xi), f, p in zip(want, ft, pts):
        vc = v[q] + r[q] * w[q] * np.array([n[1], -n[0]])
        _, f_law = laws.LinearHistoryTangential(mu, KT, ct).step(xi[None], n[None], vc[None],
                                                                np.array([fn]), scene.dt,
                                                                update=False)
        np.testing.assert_allclose(f, f_law[0], rtol=1e-9, atol=1e-9 * (1.0 + abs(fn)))
        np.testing.assert_allclose(p, x[q] - r[q] * n, rtol=0, atol=1e-12)
    assert np.count_nonzero(np.abs(ft).sum(1)) > 0.5 * len(ft)
    # evaluating advances nothing
    a, b = pc.Simulation(scene, threads=1), pc.Simulation(scene, threads=1)
    a.step(3000)
    b.step(3000)
    a.static_tangential_forces()
    a.frame(tangential=True)
    a.step(300)
    b.step(300)
    assert np.array_equal(a.positions, b.positions)
    assert np.array_equal(a.angular_velocities, b.angular_velocities)
