"""Rerun recording (pycollide.io.recording), viewer launcher and the PNG renderer.

Recordings are read back with Rerun's own reader (``rerun.chunk.RrdReader``)
and checked with the wheel's ``rerun rrd verify``.  Frames are synthetic
(random discs, a tiny numpy hash and pair search below) so that these tests do
not depend on the simulator; the last tests drive ``pycollide.Simulation`` and
``pycollide simulate`` when they are importable.

Analytics: the session fixture ``_rerun_analytics_off`` runs
``rerun analytics disable`` (it writes the user's ~/.config/rerun/analytics.json;
there is no per-process switch) before anything here starts Rerun.
The render test needs a Vulkan driver (``apt-get install mesa-vulkan-drivers``)
and is skipped, saying so, without one.
"""
from __future__ import annotations

import dataclasses
import importlib.util
import os
import re
import signal
import socket
import subprocess
import sys
import textwrap
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

import pycollide as pc  # noqa: E402
from pycollide.frames import CellInfo, Frame  # noqa: E402
from pycollide.io.recording import (  # noqa: E402
    OVERLAYS, Recorder, ViewerNotListening, parse_overlays, reference_speed, speed_lut)
from pycollide.io.viewer import EXIT_NO_DISPLAY, EXIT_NO_FILE, find_rerun, view  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
# where the pycollide under test lives (installed or this checkout), for child processes
PKG_PARENT = str(Path(pc.__file__).resolve().parent.parent)
RERUN = find_rerun()


@pytest.fixture(scope="session", autouse=True)
def _rerun_analytics_off():
    """No usage analytics from anything these tests start (writes the user's rerun config)."""
    if RERUN is not None:
        subprocess.run([RERUN, "analytics", "disable"], stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, timeout=30, check=False)
    yield


# ----------------------------------------------------------------- synthetic data
L = 40.0


def make_scene(n=300, periodic=False, nfixed=15, seed=0, gravity=None):
    rng = np.random.default_rng(seed)
    pos = rng.random((n, 2)) * (L - 2) + 1
    vel = rng.normal(size=(n, 2))
    fixed = np.zeros(n, bool)
    fixed[rng.choice(n, min(nfixed, n // 2), replace=False)] = True
    vel[fixed] = 0
    kw = dict(periodic=(0, 0, L, L)) if periodic else dict(walls=(0, 0, L, L, 1e4))
    return pc.Scene(positions=pos, velocities=vel, masses=np.ones(n),
                    radii=rng.uniform(0.3, 0.6, n), fixed=fixed, dt=1e-3, steps=100,
                    contact=pc.Contact(1e4), gravity=gravity, **kw)


def cells_of(pos, size, nb=97):
    c = np.floor(pos / size).astype(np.int64)
    u = np.unique(c, axis=0)
    b = ((u[:, 0] * 73856093) ^ (u[:, 1] * 19349663)) % nb
    cnt = np.bincount(b, minlength=nb)
    return CellInfo(cells=u, aliased=cnt[b] > 1, buckets=b, origin=(0.0, 0.0), size=(size, size))


def min_image(d, box):
    if box is None:
        return d
    lengths = np.asarray(box)
    return d - lengths * np.rint(d / lengths)


def pairs_of(pos, radii, box=None):
    d = min_image(pos[:, None, :] - pos[None, :, :], box)
    dist = np.hypot(d[..., 0], d[..., 1])
    i, j = np.nonzero(np.triu(dist < radii[:, None] + radii[None, :], 1))
    return np.stack([i, j], 1).astype(np.int64)


def frames(scene, nframes=30, every=1, cells=False, pairs=False, seed=1):
    """Random-walk frames; positions stay inside the box (wrapped when periodic)."""
    rng = np.random.default_rng(seed)
    pos = scene.positions.copy()
    vel = scene.velocities.copy()
    mov = ~scene.fixed
    box = scene.periodic.lengths if scene.periodic is not None else None
    for k in range(nframes):
        if k:
            vel[mov] += rng.normal(scale=0.3, size=(mov.sum(), 2))
            pos[mov] += vel[mov] * 0.05
            if box is not None:
                pos[:] = np.mod(pos, L)
            else:
                np.clip(pos, 0.5, L - 0.5, out=pos)
        pr = pairs_of(pos, scene.radii, box) if pairs else None
        ke = 0.5 * float((vel ** 2).sum())
        yield Frame(step=k * every, time=k * every * scene.dt, positions=pos.copy(),
                    velocities=vel.copy(), kinetic=ke, potential=0.5 * k, total=ke + 0.5 * k,
                    contacts=0 if pr is None else len(pr), max_overlap=1e-3 * k,
                    wall_per_step=0.0 if k == 0 else 1e-4 * k, pairs=pr,
                    cells=cells_of(pos, 1.3) if cells else None)


# ------------------------------------------------------------------- reading back
def _np(value):
    """A list cell of a component column as a numpy array (points -> (n, 2))."""
    flat = value.values
    while hasattr(flat, "flatten") and hasattr(flat.type, "list_size"):
        flat = flat.flatten()
    arr = flat.to_numpy(zero_copy_only=False)
    t = value.values.type
    if hasattr(t, "list_size"):
        arr = arr.reshape(-1, t.list_size)
    return arr


def read_rrd(path):
    """{entity: {step: {"sim_time": ns, component: array}}}, {entity: {component: array}} (static)."""
    temporal = defaultdict(lambda: defaultdict(dict))
    static = defaultdict(dict)
    for ch in RrdReader(str(path)).stream():
        rb = ch.to_record_batch()
        names = rb.schema.names
        kinds = {f.name: (f.metadata or {}).get(b"rerun:kind", b"").decode() for f in rb.schema}
        data = [n for n in names if kinds[n] == "data"]
        for i in range(rb.num_rows):
            if ch.is_static:
                for c in data:
                    if rb.column(c)[i].is_valid:
                        static[ch.entity_path][c] = rb.column(c)[i]
                continue
            step = rb.column("step")[i].as_py()
            row = temporal[ch.entity_path][step]
            row["sim_time"] = rb.column("sim_time")[i].cast("int64").as_py()
            for c in data:
                if rb.column(c)[i].is_valid:
                    row[c] = rb.column(c)[i]
    return temporal, static


def check_contact_segments(pts, pos, pairs, box):
    """The contacts overlay of one frame (float32 (S, 2, 2)): row k < P is pair k's
    segment x_i -> x_i + d_ij (d_ij the minimum image) where that stays in the box;
    a pair that crosses the seam has row k from x_i along d_ij to the box edge, and
    its other pieces (after the P rows, in pair order) continue it, shifted by box
    lengths, to end at x_j.  Every end point lies in the box."""
    P = len(pairs)
    if P == 0:
        assert len(pts) == 0
        return 0
    assert len(pts) >= P
    a = pos[pairs[:, 0]]
    d = min_image(pos[pairs[:, 1]] - a, None if box is None else box.lengths)
    want = np.stack([a, a + d], 1).astype(np.float32)
    if box is None:
        assert len(pts) == P
        np.testing.assert_array_equal(pts, want)
        return
    lo, hi = np.array(box[:2]), np.array(box[2:])
    L = hi - lo
    tol = 1e-5 * L.max()
    assert np.all(pts >= lo - tol) and np.all(pts <= hi + tol), "a contact segment leaves the box"
    end = a + d
    seam = ((end < lo) | (end > hi)).any(axis=1)
    np.testing.assert_array_equal(pts[:P][~seam], want[~seam])
    rest = list(pts[P:])
    for k in np.flatnonzero(seam):
        first = pts[k]
        np.testing.assert_array_equal(first[0], a[k].astype(np.float32))
        # along d, ending on an edge of the box
        u = (first[1] - first[0]).astype(np.float64)
        assert abs(u[0] * d[k, 1] - u[1] * d[k, 0]) <= tol * np.abs(d[k]).sum()
        assert np.dot(u, d[k]) >= 0
        on_edge = np.isclose(first[1], lo, atol=tol) | np.isclose(first[1], hi, atol=tol)
        assert on_edge.any()
        length, last = np.hypot(*u), first
        while length < np.hypot(*d[k]) - tol:
            piece = rest.pop(0)
            # continues from the previous piece's end, less whole box lengths
            shift = (piece[0] - last[1]) / L
            np.testing.assert_allclose(shift, np.rint(shift), atol=1e-5)
            assert np.abs(np.rint(shift)).sum() >= 1
            length += np.hypot(*(piece[1] - piece[0]).astype(np.float64))
            last = piece
        assert length == pytest.approx(np.hypot(*d[k]), abs=4 * tol)
        np.testing.assert_allclose(last[1], pos[pairs[k, 1]], atol=tol)
    assert rest == []
    return int(seam.sum())


def rrd_verify(path, footers=True):
    cmd = [RERUN, "rrd", "verify", str(path)]
    if not footers:
        cmd[3:3] = ["--check-footers", "false"]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60)


def record(path, scene, frame_list, **kw):
    with Recorder(scene, path, **kw) as rec:
        for f in frame_list:
            rec.log_frame(f)
    return rec


# ------------------------------------------------------------------------ tests
def test_parse_overlays():
    assert parse_overlays("") == frozenset()
    assert parse_overlays(None) == frozenset()
    assert parse_overlays("cells, contacts") == {"cells", "contacts"}
    assert parse_overlays("all") == set(OVERLAYS)
    assert parse_overlays(["velocities"]) == {"velocities"}
    with pytest.raises(ValueError, match="'cels'"):
        parse_overlays("cells,cels")


@pytest.mark.parametrize("mode", ["columns", "log"])
def test_positions_timelines_scalars(tmp_path, mode):
    scene = make_scene()
    fl = list(frames(scene, 37, every=3))          # 37 frames: two flushes of 16 and a rest
    path = tmp_path / "run.rrd"
    rec = record(path, scene, fl, mode=mode)
    assert rrd_verify(path).returncode == 0
    temporal, static = read_rrd(path)
    mov = ~scene.fixed

    parts = temporal["/world/particles"]
    assert sorted(parts) == [f.step for f in fl]
    for f in fl[::6] + [fl[-1]]:
        row = parts[f.step]
        got = _np(row["Points2D:positions"])
        assert got.dtype == np.float32
        np.testing.assert_array_equal(got, f.positions[mov].astype(np.float32))
        assert row["sim_time"] == round(f.time * 1e9)
        # colour = fixed speed scale, never rescaled
        vx, vy = f.velocities[mov].T
        speed = np.sqrt(vx * vx + vy * vy)
        idx = np.minimum(speed * (255.0 / rec.v_ref), 255).astype(int)
        np.testing.assert_array_equal(_np(row["Points2D:colors"]), speed_lut()[idx])
    # constants are static, logged once
    np.testing.assert_array_equal(_np(static["/world/particles"]["Points2D:radii"]),
                                  scene.radii[mov].astype(np.float32))
    np.testing.assert_array_equal(_np(static["/world/fixed"]["Points2D:positions"]),
                                  scene.positions[scene.fixed].astype(np.float32))
    assert "/world/fixed" not in temporal
    assert "/world/box" in static and "/world/box" not in temporal
    assert "Points2D:radii" not in parts[fl[3].step]
    # time series
    tot = temporal["/plots/energy/total"]
    assert sorted(tot) == [f.step for f in fl]
    for f in fl[::5]:
        assert _np(tot[f.step]["Scalars:scalars"])[0] == f.total
        assert _np(temporal["/plots/contacts"][f.step]["Scalars:scalars"])[0] == f.contacts
    wall = temporal["/plots/wall_per_step"]
    assert 0 not in wall and sorted(wall) == [f.step for f in fl[1:]]
    assert _np(wall[fl[4].step]["Scalars:scalars"])[0] == fl[4].wall_per_step
    # no overlay unless asked for
    for ent in ("/world/cells", "/world/contacts", "/world/velocities"):
        assert ent not in temporal and ent not in static
    # the default blueprint travels with the recording
    assert RrdReader(str(path)).blueprints()


def test_overlays_equal_logged_data(tmp_path):
    scene = make_scene(periodic=True)
    fl = list(frames(scene, 20, every=2, cells=True, pairs=True))
    path = tmp_path / "ov.rrd"
    rec = record(path, scene, fl, overlays=parse_overlays("cells,contacts,velocities"))
    assert rrd_verify(path).returncode == 0
    temporal, _ = read_rrd(path)
    mov = ~scene.fixed
    for f in (fl[0], fl[7], fl[-1]):
        # cells: lower-left corner origin + cell * size, aliased cells in their own colour
        row = temporal["/world/cells"][f.step]
        centers = _np(row["Boxes2D:centers"])
        half = _np(row["Boxes2D:half_sizes"])
        size = np.asarray(f.cells.size)
        np.testing.assert_allclose(half * 2, np.broadcast_to(size, half.shape), rtol=1e-6)
        cells = np.rint((centers - half - np.asarray(f.cells.origin)) / size).astype(np.int64)
        np.testing.assert_array_equal(cells, f.cells.cells)
        colors = _np(row["Boxes2D:colors"])
        assert len(set(colors[f.cells.aliased])) == 1 and len(set(colors[~f.cells.aliased])) == 1
        assert f.cells.aliased.any() and (~f.cells.aliased).any()
        assert colors[f.cells.aliased][0] != colors[~f.cells.aliased][0]
        # contacts: one segment per pair, x_i -> x_i + minimum image; a pair across
        # the seam is cut at the box edge, the rest drawn from the partner's side
        strips = row = temporal["/world/contacts"][f.step]["LineStrips2D:strips"]
        pts = np.stack([_np(s) for s in strips.values]) if len(f.pairs) else np.zeros((0, 2, 2))
        check_contact_segments(pts, f.positions, f.pairs, scene.periodic)
        # velocities
        row = temporal["/world/velocities"][f.step]
        np.testing.assert_array_equal(_np(row["Arrows2D:origins"]), f.positions[mov].astype(np.float32))
        np.testing.assert_array_equal(_np(row["Arrows2D:vectors"]),
                                      (f.velocities[mov] * rec.arrow_tau).astype(np.float32))
    # every frame's contacts, and some of them across the seam
    seam = 0
    for f in fl:
        strips = temporal["/world/contacts"][f.step]["LineStrips2D:strips"]
        pts = np.stack([_np(s) for s in strips.values]) if len(f.pairs) else np.zeros((0, 2, 2))
        seam += check_contact_segments(pts, f.positions, f.pairs, scene.periodic)
    assert seam > 0


def test_contacts_across_the_seam_stay_in_the_box(tmp_path):
    """A pair across one edge: two pieces; across a corner: three; all inside the box."""
    from pycollide.io.recording.overlays import contact_segments

    box = pc.Box(0.0, 0.0, 10.0, 8.0)
    pos = np.array([[9.8, 4.0], [0.3, 4.1],       # across x = 10
                    [9.9, 7.9], [0.2, 0.15],      # across the corner (10, 8)
                    [5.0, 5.0], [5.6, 5.0]])      # inside
    pairs = np.array([[0, 1], [2, 3], [4, 5]])
    seg = contact_segments(pos, pairs, np.array(box.lengths), np.array(box[:2]))
    assert seg.shape == (3 + 1 + 2, 2, 2)
    assert check_contact_segments(seg, pos, pairs, box) == 2
    np.testing.assert_allclose(seg[0], [[9.8, 4.0], [10.0, 4.04]], atol=1e-6)
    np.testing.assert_allclose(seg[3], [[0.0, 4.04], [0.3, 4.1]], atol=1e-6)
    # without the box corner: the old segments, one per pair, sticking out
    old = contact_segments(pos, pairs, np.array(box.lengths))
    assert old.shape == (3, 2, 2) and old[0, 1, 0] > 10


@pytest.mark.skipif("level_sizes" not in {f.name for f in dataclasses.fields(CellInfo)},
                    reason="CellInfo has no radius classes (level / level_sizes)")
def test_cells_of_several_radius_classes(tmp_path):
    """Cells of each radius class are drawn with their own side, from CellInfo.corners()."""
    scene = make_scene(n=60)
    f = next(frames(scene, 1))
    cells = np.array([[0, 0], [3, 1], [1, 1], [-2, 5]], np.int64)
    info = CellInfo(cells=cells, aliased=np.array([False, True, False, False]),
                    buckets=np.arange(4), origin=(-1.0, 2.0), size=(1.0, 1.0),
                    level=np.array([0, 0, 1, 1]), level_sizes=np.array([[1.0, 1.0], [2.5, 2.5]]))
    f.cells = info
    path = tmp_path / "levels.rrd"
    record(path, scene, [f], overlays={"cells"})
    row = read_rrd(path)[0]["/world/cells"][0]
    centers, half = _np(row["Boxes2D:centers"]), _np(row["Boxes2D:half_sizes"])
    np.testing.assert_allclose(half * 2, info.sizes(), rtol=1e-6)
    np.testing.assert_allclose(centers - half, info.corners(), rtol=1e-6)


def test_only_the_overlays_asked_for(tmp_path):
    scene = make_scene(n=80)
    path = tmp_path / "c.rrd"
    record(path, scene, frames(scene, 5, cells=True, pairs=True), overlays={"contacts"})
    temporal, static = read_rrd(path)
    assert "/world/contacts" in temporal
    assert "/world/cells" not in temporal and "/world/velocities" not in temporal
    assert "/world/cells" not in static and "/world/velocities" not in static


def test_reference_speed_is_fixed_from_the_initial_state():
    gas = make_scene(n=200)
    mov = ~gas.fixed
    v_rms = np.sqrt((gas.velocities[mov] ** 2).sum(1).mean())
    assert reference_speed(gas) == pytest.approx(2 * v_rms)
    pile = make_scene(n=50, gravity=(0.0, -9.81)).replace(velocities=np.zeros((50, 2)))
    assert reference_speed(pile) == pytest.approx(np.sqrt(2 * 9.81 * L))
    still = pile.replace(gravity=None)
    assert reference_speed(still) == 1.0


def test_interrupted_run_leaves_a_verified_file(tmp_path):
    scene = make_scene(n=120)
    path = tmp_path / "int.rrd"
    logged = []
    with pytest.raises(KeyboardInterrupt):
        rec = Recorder(scene, path, overlays={"velocities"}, flush_every=8)
        try:
            for f in frames(scene, 100):
                if f.step == 21:                  # mid-buffer: 5 frames not yet sent
                    raise KeyboardInterrupt
                rec.log_frame(f)
                logged.append(f.step)
        finally:
            rec.close()
            rec.close()                           # idempotent
    assert rrd_verify(path).returncode == 0, rrd_verify(path).stderr
    temporal, _ = read_rrd(path)
    assert sorted(temporal["/world/particles"]) == logged == list(range(21))


def test_interrupt_inside_a_flush_loses_no_frame(tmp_path):
    """A signal handler that raises between two send_columns calls of one batch."""
    scene = make_scene(n=50)
    path = tmp_path / "flush.rrd"
    rec = Recorder(scene, path, flush_every=10)
    from _reference import interrupt_on_call

    rec._rec.send_columns = interrupt_on_call(rec._rec.send_columns, 3)
    fl = list(frames(scene, 25))
    with pytest.raises(KeyboardInterrupt):
        try:
            for f in fl:
                rec.log_frame(f)
        finally:
            rec.close()
    temporal, _ = read_rrd(path)
    assert rrd_verify(path).returncode == 0
    logged = [f.step for f in fl[:10]]      # the 10th frame started the flush that was interrupted
    for ent in ("/world/particles", "/plots/energy/kinetic", "/plots/energy/total", "/plots/contacts"):
        assert sorted(temporal[ent]) == logged, ent


_CHILD = textwrap.dedent("""
    import signal, sys, time
    sys.path[:0] = [{root!r}, {tests!r}]
    from test_recording import make_scene, frames
    from pycollide.io.recording import Recorder

    class Terminated(Exception):
        pass

    def on_term(signum, frame):
        raise Terminated()

    signal.signal(signal.SIGTERM, on_term)
    scene = make_scene(n=100)
    rec = Recorder(scene, {path!r}, flush_every=4)
    try:
        for f in frames(scene, 100000):
            rec.log_frame(f)
            print(f.step, flush=True)
            time.sleep(0.01)
    except Terminated:
        pass
    finally:
        rec.close()
""")


def test_sigterm_with_a_raising_handler_leaves_a_verified_file(tmp_path):
    path = tmp_path / "term.rrd"
    code = _CHILD.format(root=PKG_PARENT, tests=str(ROOT / "tests"), path=str(path))
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        for line in proc.stdout:
            if int(line) >= 30:
                break
        proc.send_signal(signal.SIGTERM)
        rest = proc.communicate(timeout=30)[0].split()
    finally:
        if proc.poll() is None:
            proc.kill()
    last = int(rest[-1]) if rest else 30
    assert proc.returncode == 0
    assert rrd_verify(path).returncode == 0
    temporal, _ = read_rrd(path)
    assert sorted(temporal["/world/particles"]) == list(range(last + 1))


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_connect_fails_fast_when_nothing_listens():
    url = f"rerun+http://127.0.0.1:{_free_port()}/proxy"
    t0 = time.monotonic()
    with pytest.raises(ViewerNotListening, match=re.escape("no Rerun viewer is listening at " + url)):
        Recorder(make_scene(n=10), None, connect=url)
    assert time.monotonic() - t0 < 5
    with pytest.raises(ValueError, match="path .* or a viewer"):
        Recorder(make_scene(n=10))


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_connect_streams_live_and_writes_the_file(tmp_path):
    """A gRPC receiver (``rerun --save``, bound to 127.0.0.1) gets the same frames as the file."""
    port = _free_port()
    live = tmp_path / "live.rrd"
    srv = subprocess.Popen([RERUN, "--bind", "127.0.0.1", "--port", str(port), "--save", str(live)],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 20
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
                break
            except OSError:
                assert time.monotonic() < deadline, "rerun --save did not start listening"
                time.sleep(0.1)
        scene = make_scene(n=60)
        fl = list(frames(scene, 12))
        record(tmp_path / "file.rrd", scene, fl, connect=port)
        time.sleep(0.5)
    finally:
        os.killpg(srv.pid, signal.SIGTERM)
        srv.wait(timeout=10)
    # the saver was killed, so its copy has no footer; the file sink's has one
    assert rrd_verify(tmp_path / "file.rrd").returncode == 0
    assert rrd_verify(live, footers=False).returncode == 0
    got, _ = read_rrd(live)
    assert sorted(got["/world/particles"]) == [f.step for f in fl]
    np.testing.assert_array_equal(_np(got["/world/particles"][11]["Points2D:positions"]),
                                  fl[11].positions[~scene.fixed].astype(np.float32))


def test_view_fails_fast_without_display(tmp_path, monkeypatch, capsys):
    path = tmp_path / "v.rrd"
    scene = make_scene(n=10)
    record(path, scene, frames(scene, 2))
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if sys.platform == "darwin" or sys.platform.startswith("win"):
        monkeypatch.setenv("PYCOLLIDE_NO_VIEWER", "1")
    t0 = time.monotonic()
    assert view(path) == EXIT_NO_DISPLAY
    assert time.monotonic() - t0 < 2
    assert "no display" in capsys.readouterr().err
    assert view(tmp_path / "missing.rrd") == EXIT_NO_FILE


def _render_module():
    spec = importlib.util.spec_from_file_location("render_rrd", ROOT / "tools" / "render_rrd.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_render_png(tmp_path):
    render_rrd = _render_module()
    ok, why = render_rrd.vulkan_available()
    if not ok:
        pytest.skip(f"render_rrd needs a Vulkan driver: {why}")
    scene = make_scene(n=200, gravity=(0.0, -9.81))
    rrd = tmp_path / "r.rrd"
    record(rrd, scene, frames(scene, 12, cells=True), overlays={"cells"})
    png = tmp_path / "pic.png"
    res = subprocess.run([sys.executable, str(ROOT / "tools" / "render_rrd.py"), str(rrd),
                          "--step", "6", "--size", "800x500", "--out", str(png), "--timeout", "40"],
                         capture_output=True, text=True, timeout=90)
    if res.returncode == render_rrd.EXIT_NO_VULKAN:
        pytest.skip(f"render_rrd found no usable Vulkan adapter: {res.stderr.strip()[-300:]}")
    assert res.returncode == 0, res.stderr
    from PIL import Image  # a dependency of rerun-sdk

    with Image.open(png) as im:
        assert im.format == "PNG" and im.size == (800, 500)
        px = np.asarray(im.convert("RGB")).astype(int)
    assert px.std() > 10
    # the discs: pixels of the speed scale (blue..red) in the left half, where the 2-D view is
    lut = speed_lut()
    rgb = np.stack([(lut >> 24) & 255, (lut >> 16) & 255, (lut >> 8) & 255], 1).astype(int)
    left = px[40:-40, : px.shape[1] // 2].reshape(-1, 3)
    near = np.abs(left[:, None, :] - rgb[None, ::16, :]).max(axis=2).min(axis=1) < 12
    assert near.sum() > 500


def _simulation_available():
    """The compiled kernels load (a checkout that was not built in place has none)."""
    try:
        two = pc.Scene(positions=[[0.0, 0.0], [3.0, 0.0]], velocities=[[0, 0], [0, 0]],
                       masses=[1, 1], radii=[0.5, 0.5], dt=1e-3, steps=1)
        pc.Simulation(two, threads=1).step(1)
        return True
    except Exception:
        return False


GAS = ROOT / "examples" / "gas.txt"


@pytest.mark.skipif(not _simulation_available() or not GAS.exists(),
                    reason="pycollide.Simulation (compiled kernels) or examples/gas.txt not available")
def test_with_the_simulator(tmp_path):
    scene = pc.load_scene(GAS)
    sim = pc.Simulation(scene, threads=1)
    path = tmp_path / "sim.rrd"
    with Recorder(scene, path, overlays=parse_overlays("all")) as rec:
        sim.run(40, every=10, writers=[rec], pairs=True, cells=True)
    assert rrd_verify(path).returncode == 0
    temporal, static = read_rrd(path)
    assert sorted(temporal["/world/particles"]) == [0, 10, 20, 30, 40]
    np.testing.assert_array_equal(_np(temporal["/world/particles"][40]["Points2D:positions"]),
                                  sim.positions.astype(np.float32))
    np.testing.assert_array_equal(_np(static["/world/particles"]["Points2D:radii"]),
                                  scene.radii.astype(np.float32))
    last = sim.frame(pairs=True, cells=True)
    row = temporal["/world/cells"][40]
    assert len(_np(row["Boxes2D:centers"])) == len(last.cells.cells)
    strips = temporal["/world/contacts"][40]["LineStrips2D:strips"]
    pts = np.stack([_np(s) for s in strips.values]) if len(strips.values) else np.zeros((0, 2, 2))
    check_contact_segments(pts, last.positions, last.pairs, scene.periodic)
    e = _np(temporal["/plots/energy/total"][40]["Scalars:scalars"])[0]
    assert e == last.total


@pytest.mark.skipif(not _simulation_available() or not GAS.exists(),
                    reason="pycollide CLI / compiled kernels or examples/gas.txt not available")
def test_cli_simulate_rrd(tmp_path):
    out = tmp_path / "cli.rrd"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([PKG_PARENT, os.environ.get("PYTHONPATH", "")]))
    res = subprocess.run([sys.executable, "-m", "pycollide", "simulate", str(GAS), "--rrd", str(out),
                          "--steps", "30", "--overlay", "cells,contacts", "--every", "10", "--quiet"],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path, env=env)
    assert res.returncode == 0, res.stderr
    assert rrd_verify(out).returncode == 0
    temporal, _ = read_rrd(out)
    assert sorted(temporal["/world/particles"]) == [0, 10, 20, 30]
    assert "/world/cells" in temporal and "/world/contacts" in temporal
    assert "/world/velocities" not in temporal


PILE = ROOT / "examples" / "pile.txt"


@pytest.mark.skipif(not _simulation_available() or not PILE.exists(),
                    reason="pycollide CLI / compiled kernels or examples/pile.txt not available")
def test_cli_sigterm_keeps_a_verified_recording(tmp_path):
    out = tmp_path / "term.rrd"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([PKG_PARENT, os.environ.get("PYTHONPATH", "")]))
    # Regression (flaky once the kernels got faster): the example's 20,000
    # steps took 0.5 s, so the run could end before the signal came; 10^7
    # steps cannot.
    proc = subprocess.Popen([sys.executable, "-m", "pycollide", "simulate", str(PILE), "--rrd", str(out),
                             "--every", "100", "--quiet", "--threads", "1", "--steps", "10000000"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                            env=env)
    try:
        deadline = time.monotonic() + 30
        # some frames are on disk: the static data alone is some 50 kB (a
        # threshold of 20 kB sent the signal while the recording was still
        # being opened -- flaky), the first batch of frames half a megabyte
        from _reference import temporary_of

        def size():
            tmp = temporary_of(out)       # the run writes there until it ends
            try:
                return os.path.getsize(tmp) if tmp else 0
            except OSError:
                return 0

        while not size() > 300000:
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, "no frames written within 30 s"
            time.sleep(0.1)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode != 0 and "terminated" in err, err
    assert rrd_verify(out).returncode == 0
    temporal, _ = read_rrd(out)
    steps = sorted(temporal["/world/particles"])
    assert len(steps) >= 2 and steps == list(range(0, 100 * len(steps), 100))


@pytest.mark.skipif(not _simulation_available() or not GAS.exists(),
                    reason="pycollide.Simulation (compiled kernels) or examples/gas.txt not available")
def test_cells_overlay_holds_every_disc_at_every_frame(tmp_path):
    """The cells drawn at a frame are the hash of that frame's positions: every disc
    centre lies inside a drawn cell (not only at the list rebuilds)."""
    scene = pc.load_scene(GAS)
    sim = pc.Simulation(scene, threads=1)
    path = tmp_path / "cells.rrd"
    stale = []

    class LastRebuild:            # what the overlay drew before: the hash of the last rebuild
        def log_frame(self, frame):
            info = sim.cells()
            lo, hi = info.corners(), info.corners() + info.sizes()
            x = frame.positions[:, None, :]
            inside = ((x >= lo) & (x < hi)).all(-1).any(-1)
            stale.append(int((~inside).sum()))

        def close(self):
            pass

    with Recorder(scene, path, overlays={"cells"}) as rec:
        sim.run(600, every=20, writers=[rec, LastRebuild()], cells=True)
    temporal, _ = read_rrd(path)
    steps = sorted(temporal["/world/cells"])
    assert steps == list(range(0, 601, 20))
    for step in steps:
        row = temporal["/world/cells"][step]
        centers = _np(row["Boxes2D:centers"]).astype(np.float64)
        half = _np(row["Boxes2D:half_sizes"]).astype(np.float64)
        x = _np(temporal["/world/particles"][step]["Points2D:positions"]).astype(np.float64)
        assert len(x) == scene.n
        eps = 1e-5 * max(scene.periodic.lengths)
        inside = (np.abs(x[:, None, :] - centers[None]) <= half[None] + eps).all(-1).any(-1)
        assert inside.all(), f"step {step}: {int((~inside).sum())} disc centres outside every cell"
    assert max(stale) > 0        # the last rebuild's hash would have missed some


def test_plots_get_a_y_range_with_margin(tmp_path):
    """At close the layout is sent again with each plot's y range: the run's values plus
    a margin, so the total energy (the top line) is not drawn on the frame's edge."""
    scene = make_scene(n=80)
    fl = list(frames(scene, 12))
    path = tmp_path / "plots.rrd"
    record(path, scene, fl)
    assert rrd_verify(path).returncode == 0
    reader = RrdReader(str(path))
    ranges = []
    for store in reader.blueprints():
        for ch in reader.stream(store=store):
            rb = ch.to_record_batch()
            for name in rb.schema.names:
                if name.endswith("ScalarAxis:range"):
                    ranges += [tuple(v[0]) for v in rb.column(name).to_pylist() if v]
    assert len(ranges) == 4          # energy, contacts, max_overlap, wall_per_step
    energies = np.array([[f.kinetic, f.potential, f.total] for f in fl])
    lo, hi = energies.min(), energies.max()
    (e_lo, e_hi), = [r for r in ranges if r[0] <= lo and r[1] >= hi and r[1] - r[0] < 2 * (hi - lo)]
    assert hi < e_hi - 0.05 * (hi - lo) and lo > e_lo + 0.05 * (hi - lo)
