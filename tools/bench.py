#!/usr/bin/env python3
"""Benchmark: pycollide against a numpy + scipy cKDTree reference and peer codes.

    python tools/bench.py [--n 1e4,1e5,1e6] [--threads 1,2] [--steps S]
                          [--peers all|none|lammps,numba,taichi,warp,jax-md]
                          [--profile] [--check-n N] [--check-steps 100] [--repeat R]
                          [--repeat-under S]
                          [--json OUT.json]

The scene (the same for everybody): ``pycollide.generate.gas(N, seed=--seed,
overlaps=True)``, i.e. N discs of radius 0.5 and mass 1 placed uniformly at
random in a periodic square box at area fraction 0.5 (deep overlaps), unit
normal velocities; penalty contact K = 1e3 (C = H = 0); velocity Verlet,
dt = 1e-3; no output.  The initial state is generated ONCE per N and the same
arrays go to every implementation (through an .npz file).

Implementations: ``pycollide`` (``Simulation(scene, threads=T)``: its
automatic skin, which starts at 0.45 and climbs on a modelled cost per
step -- ``--pycollide-skin 0.3`` fixes it to the peers' 0.3; one ``step(S)``
call), ``cKDTree`` (``tools/peers/ckdtree.py``: plain numpy +
scipy, single-threaded, run once per N) and, with ``--peers``, every peer of
``tools/peers/`` that is installed (``pip install .[peers]``; a missing one is
listed as such and skipped).  Each peer module says what its timed part holds;
in short: S steps from the initial state including the first neighbour build
and force evaluation; imports, allocation, copying in/out and JIT compilation
(warm-up on a throw-away copy) are outside it.

Every measurement runs in a fresh subprocess (``--worker``) with
OMP_NUM_THREADS = NUMBA_NUM_THREADS = T in its environment besides the peer's
own thread knob.  Memory: ``ru_maxrss`` of that subprocess (getrusage
RUSAGE_SELF), reported twice: ``peak`` (the whole process) and ``+run``
(peak minus the high-water mark read after the interpreter, numpy, pycollide,
the peer's library and its runtime start-up were loaded and the initial state
was read, i.e. what the simulation itself needed, JIT compilation included).

Steps: ``--steps`` or, by default, per N enough for about ``--target`` seconds
(4) of pycollide at the smallest thread count (from two short calibration
runs of ~1e6 and ~4e6 particle-steps: their difference is the cost of a
step after the first, whose one-off work would otherwise shorten the runs),
at least 10; every implementation runs the same S at a given N.

Agreement check (skip with ``--check-n 0``): at N = ``--check-n`` (default:
the smallest N) every implementation and thread count runs ``--check-steps``
(100) steps from the same state; its own total energy must agree with
pycollide's to ``--tol`` (1e-6) relative; the energy recomputed from its final
state by one common function (``peers.energy``) is printed as well.  The scene
is chaotic: positions drift apart over longer runs, the energy stays put.

``--profile`` prints pycollide's ``Simulation.timers()`` for each run: every
key it returns (seconds, with their share of the wall time, and counters),
plus "other" = wall - the sum of the seconds (Python overhead and whatever the
engine does outside its timers).

Repeats: ``--repeat R`` keeps the fastest of R runs of every measurement
(memory: the largest peak of them); ``--repeat-under S`` repeats only while
a run takes under S seconds.  This host's load comes in bursts of seconds
that a long run averages over itself; a short run is at their mercy, and
best-of-R is what evens that out.  The "runs" column says how many were made.

Friction (``--scenes gas,friction`` or ``--scenes friction``; the default
``gas`` is the benchmark gas alone, as above): two more scenes per N, each
pycollide at every thread count against LAMMPS ``pair_style granular``
(``tools/peers/lammps_granular.py``, the law of docs/format.md section 7:
``hooke K C tangential linear_history KT CT/C MU damping velocity``, ``fix
nve/sphere disc``; one thread: ``granular`` has no ``/omp`` variant, and
``gran/hooke/history/omp`` is another law) in the same run:

* ``friction-gas``: the benchmark gas (the same x0, v0) with ``friction 0.5``
  (KT = 2K/7; CT = C/2 = 0);
* ``friction-pile``: ``friction_pile(N)``: discs of radius 0.5 x [0.9, 1.1]
  (mass ~ r^2) on a hexagonal lattice of spacing 2 r_max in a walled box
  about 2 sqrt(N) columns wide and N / cols rows high, at rest, falling
  under gravity 9.81 into contact from the start (K = 1e5 for pairs and
  walls, C for restitution 0.5, CT = C/2, ``friction 0.5``, dt = 2e-4).

Steps per N: calibrated on pycollide's frictional gas (``--target``); the
frictionless gas is run again with the same steps, and ``friction / plain``
is pycollide's cost per step of the frictional gas over the frictionless one
at the same N and T (issue 20's target: at most 1.6).  Agreement (at
``--check-n``): the largest position difference (minimum image) between
pycollide and LAMMPS after ``--check-steps`` steps, which must stay under
``--friction-tol`` (1e-6: the pile agrees to rounding, the gas is chaotic).
pycollide's agreement runs take LAMMPS's lever arms in the pair contact
velocity (``Engine.use_lammps_lever_arms``; the law's own arms differ by
order delta / r, docs/format.md section 7); its timed runs take the law's.

Exit status: 0; 1 when an agreement check failed or a run failed.  Ratios are
an implementation's particle-steps per second divided by pycollide's at the
same N and thread count (< 1: slower than pycollide).  Run it on a quiet
machine: the 1-minute load average at the start of each run is recorded.
"""
from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
TOOLS = ROOT / "tools"
if str(TOOLS) not in sys.path:
    sys.path.insert(0, str(TOOLS))
# the checkout comes last: an installed pycollide wins over an unbuilt source tree
if str(ROOT) not in sys.path:
    sys.path.append(str(ROOT))

import peers  # noqa: E402  (tools/peers: the scene constants and the common energy)

# name -> (module in tools/peers, None for pycollide itself)
IMPLS = {
    "pycollide": None,
    "cKDTree": "ckdtree",
    "lammps": "lammps_gas",
    "numba": "numba_cells",
    "taichi": "taichi_cells",
    "warp": "warp_cells",
    "jax-md": "jaxmd_gas",
    "lammps-granular": "lammps_granular",     # the friction scenes' peer
}
PEERS = ["lammps", "numba", "taichi", "warp", "jax-md"]
ALIASES = {"warp-lang": "warp", "jaxmd": "jax-md", "jax_md": "jax-md", "ckdtree": "cKDTree",
           "scipy": "cKDTree"}
INSTALL = {"lammps": "lammps[mpi]", "lammps-granular": "lammps[mpi]", "numba": "numba", "taichi": "taichi", "warp": "warp-lang",
           "jax-md": "jax-md", "cKDTree": "scipy"}


# --------------------------------------------------------------------------- worker side

def _maxrss_kib() -> int:
    """ru_maxrss of this process in KiB (Linux).  Note: across fork + exec Linux
    carries the parent's RSS at the fork into the child's ru_maxrss, so the
    driver keeps itself small (no pycollide, no state arrays: those are made
    in workers) and every worker also records VmHWM (the high-water RSS of its
    own address space, /proc/self/status) to show that the two agree."""
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)


def _vmhwm_kib() -> int:
    try:
        with open("/proc/self/status") as f:
            for ln in f:
                if ln.startswith("VmHWM:"):
                    return int(ln.split()[1])
    except OSError:
        pass
    return -1


# the timers() entries that are seconds spent (the others are counts, or the skin)
SECONDS_KEYS = ("list", "force", "integrate")
# timers() entries that are seconds (shown with their share of the wall time);
# the rest are counts or the skin
TIME_KEYS = ("list", "force", "integrate", "hash", "search", "check", "reorder")
# "auto" (pycollide's default) or a fixed skin; set by --pycollide-skin, passed to workers
PYCOLLIDE_SKIN = os.environ.get("PYCOLLIDE_BENCH_SKIN", "auto")


def run_pycollide(x0, v0, L, steps, threads, profile=None):
    """pycollide on the benchmark scene: (final_x, final_v, total_energy, seconds).
    Timed: the one ``sim.step(steps)`` call (the first call builds the hash and
    the list and gathers the forces); building the Simulation is outside, and so
    is a warm-up (2 steps of the first 4096 discs, in the same box, with the same
    threads: starts the OpenMP thread pool)."""
    import pycollide as pc

    def scene_of(x, v):
        m = len(x)
        return pc.Scene(positions=x, velocities=v, masses=np.full(m, peers.MASS),
                        radii=np.full(m, peers.RADIUS), dt=peers.DT, steps=int(steps),
                        integrator="velocity-verlet", contact=pc.Contact(peers.K),
                        periodic=pc.Box(0.0, 0.0, float(L), float(L)))

    skin = None if PYCOLLIDE_SKIN == "auto" else float(PYCOLLIDE_SKIN)
    warm = pc.Simulation(scene_of(x0[:4096], v0[:4096]), threads=int(threads), skin=skin)
    warm.step(2)
    del warm
    sim = pc.Simulation(scene_of(x0, v0), threads=int(threads), skin=skin)
    t0 = time.perf_counter()
    sim.step(int(steps))
    seconds = time.perf_counter() - t0
    if profile is not None:
        profile.update({k: (float(v) if isinstance(v, float) else v)
                        for k, v in sim.timers().items()})
        profile["neighbour_builds"] = sim.neighbour_builds
    return sim.positions.copy(), sim.velocities.copy(), sim.energy().total, seconds


def _load_impl(name):
    """(run function, module or None).  ImportError when not installed."""
    mod_name = IMPLS[name]
    if mod_name is None:
        import pycollide  # noqa: F401
        from pycollide.core import _integrate  # noqa: F401  (the built kernels)

        return run_pycollide, None
    mod = importlib.import_module(f"peers.{mod_name}")
    return mod.run, mod


def _impl_version(name, mod) -> str:
    if mod is None:
        import pycollide as pc

        info = pc.build_info()
        return f"pycollide {info['version']} (OpenMP {'on' if info['openmp'] else 'off'})"
    return mod.version() if hasattr(mod, "version") else ""


def worker(args) -> int:
    if args.worker == "make-state":
        if args.scene == "gas":
            make_state(args.n[0], args.seed, Path(args.state))
        else:
            make_friction_state(args.scene, args.n[0], args.seed, Path(args.state))
        return 0
    out = {"impl": args.worker, "threads": args.threads, "steps": args.steps,
           "load_avg": os.getloadavg()[0]}
    try:
        run, mod = _load_impl(args.worker)
        if mod is not None and hasattr(mod, "init"):
            mod.init(args.threads)
        out["version"] = _impl_version(args.worker, mod)
        out["threads_knob"] = bool(getattr(mod, "THREADS_KNOB", True))
    except Exception as e:  # noqa: BLE001  (ImportError, OSError of a missing .so, ...)
        out.update(status="missing", error=f"{type(e).__name__}: {e}")
        Path(args.result).write_text(json.dumps(out))
        return 0
    if args.probe:
        out["status"] = "ok"
        Path(args.result).write_text(json.dumps(out))
        return 0
    if args.scene != "gas":
        return friction_worker(args, out, run, mod)
    st = np.load(args.state)
    x0, v0, L = st["x0"], st["v0"], float(st["L"])
    out["n"] = len(x0)
    base, base_hwm = _maxrss_kib(), _vmhwm_kib()
    try:
        if mod is None:
            prof = {} if args.profile else None
            x, v, e, seconds = run_pycollide(x0, v0, L, args.steps, args.threads, prof)
            if prof is not None:
                out["timers"] = prof
        else:
            x, v, e, seconds = run(x0, v0, L, args.steps, args.threads)
    except Exception as e:  # noqa: BLE001
        return _worker_failed(out, args, e)
    peak, peak_hwm = _maxrss_kib(), _vmhwm_kib()
    _worker_ok(out, args, seconds, len(x0), base, peak, base_hwm, peak_hwm)
    out["energy"] = float(e)
    if args.check:
        x = np.asarray(x, dtype=np.float64)
        out["energy_from_state"] = peers.energy(x, v, L)
        out["in_box"] = bool(np.all((x >= 0.0) & (x < L)))
    Path(args.result).write_text(json.dumps(out))
    return 0


def _worker_failed(out: dict, args, e: BaseException) -> int:
    """A worker's run raised: its error and traceback go to the result file."""
    import traceback

    out.update(status="error", error=f"{type(e).__name__}: {e}", traceback=traceback.format_exc())
    Path(args.result).write_text(json.dumps(out))
    return 0


def _worker_ok(out: dict, args, seconds: float, n: int, base, peak, base_hwm, peak_hwm) -> None:
    """A worker's run of n discs for args.steps steps took seconds: its time,
    rate and memory (the caller adds its own keys and writes the file)."""
    out.update(status="ok", seconds=seconds, rss_base_kib=base, rss_peak_kib=peak,
               hwm_base_kib=base_hwm, hwm_peak_kib=peak_hwm,
               rate=n * args.steps / seconds if seconds > 0 else math.inf)


# --------------------------------------------------------------------------- driver side

def _env(threads: int) -> dict:
    env = dict(os.environ)
    t = str(int(threads))
    env.update(OMP_NUM_THREADS=t, NUMBA_NUM_THREADS=t, OPENBLAS_NUM_THREADS=t, MKL_NUM_THREADS=t,
               PYTHONDONTWRITEBYTECODE="1")
    env.setdefault("NUMBA_CACHE_DIR", str(Path.home() / ".cache" / "pycollide-bench" / "numba"))
    if int(threads) == 1:
        flags = env.get("XLA_FLAGS", "")
        env["XLA_FLAGS"] = (flags + " --xla_cpu_multi_thread_eigen=false "
                            "intra_op_parallelism_threads=1").strip()
    lib = os.path.join(sys.prefix, "lib")      # the mpich wheel's libmpi.so.12 (lammps[mpi])
    env["LD_LIBRARY_PATH"] = lib + (":" + env["LD_LIBRARY_PATH"] if env.get("LD_LIBRARY_PATH") else "")
    return env


def call_worker(impl, threads, tmp, state=None, steps=0, probe=False, check=False, profile=False,
                timeout=1800.0, scene="gas") -> dict:
    result = Path(tempfile.mkstemp(prefix="result-", suffix=".json", dir=tmp)[1])
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", impl,
           "--threads", str(threads), "--steps", str(steps), "--result", str(result)]
    if scene != "gas":
        cmd += ["--scene", scene]
    if state is not None:
        cmd += ["--state", str(state)]
    if probe:
        cmd.append("--probe")
    if check:
        cmd.append("--check")
    if profile:
        cmd.append("--profile")
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, env=_env(threads), stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, timeout=timeout, text=True)
    except subprocess.TimeoutExpired:
        return {"impl": impl, "threads": threads, "status": "error",
                "error": f"timed out after {timeout:g} s"}
    out = {}
    if result.stat().st_size:
        out = json.loads(result.read_text())
    result.unlink()
    if not out:
        tail = "\n".join(proc.stdout.strip().splitlines()[-15:])
        out = {"impl": impl, "threads": threads, "status": "error",
               "error": f"worker exited {proc.returncode} without a result:\n{tail}"}
    elif out.get("status") == "error":
        out["output"] = proc.stdout[-4000:]
    out["wall_total"] = time.perf_counter() - t0
    return out


def make_state(n: int, seed: int, path: Path) -> None:
    """The benchmark's initial state for N, written to ``path`` (x0, v0, L).
    Runs in a worker process, so that the driver stays small (see _maxrss_kib)."""
    from pycollide import generate

    scene = generate.gas(n, seed=seed, overlaps=True)
    # the peers hard-code the scene: make sure the generator still makes that scene
    assert scene.periodic is not None and scene.contact is not None
    assert np.all(scene.masses == peers.MASS) and np.all(scene.radii == peers.RADIUS)
    assert scene.contact.stiffness == peers.K and scene.contact.damping == 0.0
    assert scene.contact.thickness == 0.0 and scene.dt == peers.DT
    assert scene.integrator == "velocity-verlet" and scene.gravity is None
    b = scene.periodic
    assert b.xmin == 0.0 and b.ymin == 0.0 and b.xmax == b.ymax
    np.savez(path, x0=scene.positions, v0=scene.velocities, L=b.xmax)


def new_state(n: int, seed: int, tmp: Path, timeout: float, scene: str = "gas") -> Path:
    path = tmp / f"{scene}-{n}.npz"
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "make-state", "--n", str(n),
           "--seed", str(seed), "--state", str(path)]
    if scene != "gas":
        cmd += ["--scene", scene]
    proc = subprocess.run(cmd, env=_env(1), capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0 or not path.exists():
        raise RuntimeError(f"could not make the N = {n} state:\n{proc.stdout}{proc.stderr}")
    return path


def calibrate_steps(n: int, state: Path, threads: int, target: float, tmp: Path,
                    timeout: float, scene: str = "gas") -> int:
    """Steps for ~target seconds of pycollide at this N, from the marginal cost
    per step of two short runs (k and 4k steps, each in a worker).

    One short run is not enough: its time is mostly the first step (first
    hash and list build from the random initial order, the first sort, the
    first touch of every buffer: about 0.5 s at N = 1e6, against 0.05 s for
    a later step), so at 1e6 a 3-step calibration gave 29 steps, 1.6 s
    instead of the target.  The difference of the two runs cancels the first
    step; the first step is still inside every timed run."""
    k = max(3, int(math.ceil(1e6 / n)))
    secs = []
    for steps in (k, 4 * k):
        r = call_worker("pycollide", threads, tmp, state=state, steps=steps, timeout=timeout,
                        scene=scene)
        if r.get("status") != "ok":
            raise RuntimeError(f"calibration run failed: {r.get('error')}")
        secs.append(r["seconds"])
    per_step = (secs[1] - secs[0]) / (3 * k)
    if not per_step > 0.0:          # noise: fall back to the longer run's average
        per_step = secs[1] / (4 * k)
    return max(10, int(round(target / per_step)))


def parse_ns(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        part = part.strip()
        if part:
            v = float(part)
            if v < 1 or v != int(v):
                raise argparse.ArgumentTypeError(f"bad N {part!r}")
            out.append(int(v))
    if not out:
        raise argparse.ArgumentTypeError("no N given")
    return out


def parse_threads(text: str) -> list[int]:
    out = [int(t) for t in text.split(",") if t.strip()]
    if not out or min(out) < 1:
        raise argparse.ArgumentTypeError(f"bad thread list {text!r}")
    return out


def parse_peers(text: str) -> list[str]:
    text = text.strip()
    if text in ("all", ""):
        return list(PEERS)
    if text == "none":
        return []
    out = []
    for p in text.split(","):
        p = ALIASES.get(p.strip(), p.strip())
        if p not in PEERS:
            raise argparse.ArgumentTypeError(f"unknown peer {p!r} (known: {', '.join(PEERS)})")
        out.append(p)
    return out


SCENES = ("gas", "friction")
FRICTION_SCENES = ("friction-gas", "friction-pile")
FRICTION_MU = 0.5


def parse_scenes(text: str) -> list[str]:
    out = [p.strip() for p in text.split(",") if p.strip()]
    if text.strip() == "all":
        out = list(SCENES)
    bad = [p for p in out if p not in SCENES]
    if not out or bad:
        raise argparse.ArgumentTypeError(f"bad scene list {text!r} (known: {', '.join(SCENES)})")
    return out


# --------------------------------------------------------------------------- friction scenes

def friction_pile(n: int, seed: int):
    """The frictional pile of N discs (see the module docstring): a pycollide
    Scene, at rest on a hexagonal lattice in a walled box, under gravity."""
    import pycollide as pc
    from pycollide.core import laws

    rng = np.random.default_rng(seed)
    radii = 0.5 * (1.0 + 0.1 * rng.uniform(-1.0, 1.0, size=n))
    masses = (radii / 0.5) ** 2
    a = 2.0 * 0.55 * (1.0 + 1e-9)          # 2 r_max: no two discs touch at the start
    cols = max(1, int(math.ceil(2.0 * math.sqrt(n))))
    k = np.arange(n)
    row, col = k // cols, k % cols
    x = (col + 0.5 + 0.5 * (row % 2)) * a
    y = 0.55 * (1.0 + 1e-9) + row * (a * math.sqrt(3.0) / 2.0)
    K = 1e5
    C = laws.LinearSpringDashpot.damping_for_restitution(0.5, 0.5, K)
    top = float(y.max()) + 2.0 * a
    return pc.Scene(positions=np.stack([x, y], axis=1), velocities=np.zeros((n, 2)),
                    masses=masses, radii=radii, dt=2e-4, steps=0, integrator="velocity-verlet",
                    contact=pc.Contact(K, C), walls=pc.Walls(0.0, 0.0, (cols + 0.5) * a, top, K),
                    gravity=(0.0, -9.81), friction=pc.Friction(FRICTION_MU),
                    angular_velocities=np.zeros(n))


def make_friction_state(scene: str, n: int, seed: int, path: Path) -> None:
    """A friction scene's initial state and constants, written to ``path``
    (what both pycollide's and LAMMPS's workers read)."""
    import pycollide as pc
    from pycollide import generate

    if scene == "friction-gas":
        sc = generate.gas(n, seed=seed, overlaps=True).replace(friction=pc.Friction(FRICTION_MU))
    elif scene == "friction-pile":
        sc = friction_pile(n, seed)
    else:
        raise ValueError(f"unknown friction scene {scene!r}")
    wk = sc.walls.stiffness if sc.walls is not None else None
    mu, kt, ct, wkt = sc.friction.resolved(sc.contact, wk)
    d = dict(x=sc.positions, v=sc.velocities, omega=np.zeros(n), mass=sc.masses,
             radius=sc.radii, K=sc.contact.stiffness, C=sc.contact.damping, MU=mu, KT=kt, CT=ct,
             dt=sc.dt, gravity=np.array(sc.gravity if sc.gravity is not None else (0.0, 0.0)))
    if sc.walls is not None:
        w = sc.walls
        d.update(walls=np.array([w.xmin, w.ymin, w.xmax, w.ymax, w.stiffness]), KTW=wkt)
    if sc.periodic is not None:
        b = sc.periodic
        d.update(periodic=np.array([b.xmin, b.ymin, b.xmax, b.ymax]))
    np.savez(path, **d)


def friction_scene(d):
    """pycollide's Scene of a friction state (make_friction_state's keys)."""
    import pycollide as pc

    walls = pc.Walls(*(float(c) for c in d["walls"])) if "walls" in d else None
    box = pc.Box(*(float(c) for c in d["periodic"])) if "periodic" in d else None
    g = tuple(float(c) for c in d["gravity"])
    scene = pc.Scene(positions=d["x"], velocities=d["v"], masses=d["mass"], radii=d["radius"],
                     dt=float(d["dt"]), steps=0, integrator="velocity-verlet",
                     contact=pc.Contact(float(d["K"]), float(d["C"])), walls=walls,
                     periodic=box, gravity=g if any(g) else None,
                     friction=pc.Friction(float(d["MU"]), None, float(d["CT"])),
                     angular_velocities=d["omega"])
    mu, kt, ct, wkt = scene.friction.resolved(scene.contact, walls.stiffness if walls else None)
    # the defaults give the constants LAMMPS is given
    assert (mu, kt, ct) == (float(d["MU"]), float(d["KT"]), float(d["CT"]))
    assert walls is None or wkt == float(d["KTW"])
    return scene


def run_pycollide_friction(d, steps, threads, profile=None, lammps_arms=False):
    """pycollide on a friction scene: (x, v, omega, seconds).  Timed: the one
    ``sim.step(steps)`` call; a warm-up (2 steps of a 4096-disc frictional
    gas, same threads) is outside.  ``lammps_arms``: a pair's contact
    velocity with the full radii, as LAMMPS (``Engine.use_lammps_lever_arms``;
    the agreement check), else the law's torque arms (the timings)."""
    import pycollide as pc
    from pycollide import generate

    warm = pc.Simulation(generate.gas(4096, seed=1, overlaps=True).replace(
        friction=pc.Friction(FRICTION_MU)), threads=int(threads))
    warm.step(2)
    del warm
    sim = pc.Simulation(friction_scene(d), threads=int(threads))
    if lammps_arms:
        sim._engine.use_lammps_lever_arms()
    t0 = time.perf_counter()
    sim.step(int(steps))
    seconds = time.perf_counter() - t0
    if profile is not None:
        profile.update({k: (float(v) if isinstance(v, float) else v)
                        for k, v in sim.timers().items()})
        profile["neighbour_builds"] = sim.neighbour_builds
    return sim.positions.copy(), sim.velocities.copy(), sim.angular_velocities.copy(), seconds


def friction_worker(args, out, run, mod) -> int:
    """One friction measurement in this process (the --scene worker)."""
    d = dict(np.load(args.state))
    out["n"] = len(d["x"])
    out["scene"] = args.scene
    base, base_hwm = _maxrss_kib(), _vmhwm_kib()
    try:
        if mod is None:
            prof = {} if args.profile else None
            x, v, w, seconds = run_pycollide_friction(d, args.steps, args.threads, prof,
                                                      lammps_arms=bool(args.check))
            if prof is not None:
                out["timers"] = prof
        else:
            r = run(d["x"], d["v"], d["omega"], d["mass"], d["radius"], K=float(d["K"]),
                    C=float(d["C"]), MU=float(d["MU"]), KT=float(d["KT"]), CT=float(d["CT"]),
                    dt=float(d["dt"]), steps=args.steps,
                    walls=tuple(float(c) for c in d["walls"]) if "walls" in d else None,
                    KTW=float(d["KTW"]) if "KTW" in d else None,
                    periodic=tuple(float(c) for c in d["periodic"]) if "periodic" in d else None,
                    gravity=tuple(float(c) for c in d["gravity"]), threads=args.threads)
            x, v, w, seconds = r["x"], r["v"], r["omega"], r["seconds"]
    except Exception as e:  # noqa: BLE001
        return _worker_failed(out, args, e)
    peak, peak_hwm = _maxrss_kib(), _vmhwm_kib()
    _worker_ok(out, args, seconds, len(d["x"]), base, peak, base_hwm, peak_hwm)
    if args.check:
        np.savez(args.result + ".state.npz", x=x, v=v, omega=w)
        out["state"] = args.result + ".state.npz"
    Path(args.result).write_text(json.dumps(out))
    return 0


def friction_main(args, say) -> int:
    """The friction scenes (--scenes friction): agreement at --check-n, then
    timings per N; prints their tables.  Returns 1 when a run or check failed."""
    failed = False
    results, checks = [], []
    print()
    print("Friction scenes (friction-gas, friction-pile) against LAMMPS pair_style granular:")
    with tempfile.TemporaryDirectory(prefix="pycollide-bench-friction-") as tmpdir:
        tmp = Path(tmpdir)
        available, versions = [], {}
        for name in ("pycollide", "lammps-granular"):
            r = call_worker(name, 1, tmp, probe=True, timeout=args.timeout)
            if r.get("status") == "ok":
                available.append(name)
                versions[name] = r.get("version", "")
                print(f"  {name:16s} {versions[name]}"
                      + ("" if r.get("threads_knob", True) else "  [one thread only]"))
            else:
                err = r.get("error", "?").strip().splitlines()
                print(f"  {name:16s} not available (pip install {INSTALL.get(name, name)}): "
                      f"{err[-1] if err else '?'}")
                if name == "pycollide":
                    return 1
        states = {}

        def state_for(scene, n):
            if (scene, n) not in states:
                states[(scene, n)] = new_state(n, args.seed, tmp, args.timeout, scene=scene)
            return states[(scene, n)]

        def threads_of(name):
            return args.threads if name == "pycollide" else [1]

        def measure(name, scene, n, threads, steps, check=False):
            best, runs = None, 0
            for i in range(max(1, args.repeat)):
                st = state_for("gas" if scene == "gas" else scene, n)
                r = call_worker(name, threads, tmp, state=st, steps=steps, check=check,
                                timeout=args.timeout, scene=scene)
                r.update(n=n, threads=threads, steps=steps, scene=scene)
                if r.get("status") != "ok":
                    return r
                runs += 1
                if best is None or r["seconds"] < best["seconds"]:
                    best = r
                if r["seconds"] >= args.repeat_under:
                    break
            best["repeats"] = runs
            return best

        # ---- agreement: pycollide (every T) and LAMMPS from the same state
        check_n = min(args.n) if args.check_n is None else int(args.check_n)
        if check_n > 0:
            for scene in FRICTION_SCENES:
                say(f"friction agreement: {scene}, N = {check_n}, {args.check_steps} steps ...")
                got = {}
                for name in available:
                    for t in threads_of(name):
                        r = measure(name, scene, check_n, t, args.check_steps, check=True)
                        if r.get("status") == "ok":
                            got[(name, t)] = dict(np.load(r["state"]))
                        else:
                            failed = True
                            checks.append([scene, name, t, "FAILED: " + r.get("error", "?")
                                           .strip().splitlines()[-1][:60], "-", "-"])
                ref = got.get(("pycollide", min(args.threads)))
                if ref is None:
                    continue
                d = dict(np.load(state_for(scene, check_n)))
                for (name, t), st in got.items():
                    dx = st["x"] - ref["x"]
                    if "periodic" in d:
                        L = np.array([d["periodic"][2] - d["periodic"][0],
                                      d["periodic"][3] - d["periodic"][1]])
                        dx -= L * np.rint(dx / L)
                    ex = float(np.abs(dx).max())
                    ev = float(np.abs(st["v"] - ref["v"]).max())
                    ok = ex <= args.friction_tol
                    failed |= not ok
                    checks.append([scene, name, t, f"{ex:.1e}", f"{ev:.1e}",
                                   "ok" if ok else f"FAILED (tol {args.friction_tol:g})"])
        # ---- timings
        for n in args.n:
            if args.steps is not None:
                steps = int(args.steps)
            else:
                say(f"friction N = {n}: calibrating steps ...")
                steps = calibrate_steps(n, state_for("friction-gas", n), min(args.threads),
                                        args.target, tmp, args.timeout, scene="friction-gas")
            for scene in ("gas",) + FRICTION_SCENES:
                for name in (["pycollide"] if scene == "gas" else available):
                    for t in threads_of(name):
                        say(f"friction N = {n}, {steps} steps: {scene} {name} T={t} ...")
                        r = measure(name, scene, n, t, steps)
                        results.append(r)
                        if r.get("status") != "ok":
                            failed = True
                            say(f"    FAILED: {r.get('error')}")
            for key in [k for k in states if k[1] == n]:
                states.pop(key)

    if checks:
        print()
        print(f"Friction agreement after {args.check_steps} steps, N = {check_n}: largest "
              f"|x - x_pycollide| (minimum image) and |v - v_pycollide| against pycollide at "
              f"T = {min(args.threads)}")
        print(_fmt_table(["scene", "impl", "T", "max |dx|", "max |dv|", "check"], checks))
    by = {(r["scene"], r["impl"], r["n"], r["threads"]): r for r in results
          if r.get("status") == "ok"}
    rows = []
    for r in results:
        if r["scene"] == "gas":
            continue
        if r.get("status") != "ok":
            rows.append([r["scene"], r["impl"], r["n"], r["threads"], r["steps"], "-", "-", "-",
                         "FAILED: " + r.get("error", "?").strip().splitlines()[-1][:60]])
            continue
        per = r["seconds"] / r["steps"]
        p = by.get((r["scene"], "pycollide", r["n"], r["threads"]))
        if r["impl"] != "pycollide" and p is None:
            p = by.get((r["scene"], "pycollide", r["n"], 1))
        plain = by.get(("gas", "pycollide", r["n"], r["threads"]))
        ratio = (f"{r['rate'] / p['rate']:.2f}" if p and r["impl"] != "pycollide" else "-")
        fric = (f"{per / (plain['seconds'] / plain['steps']):.2f}"
                if plain and r["impl"] == "pycollide" and r["scene"] == "friction-gas" else "-")
        rows.append([r["scene"], r["impl"], r["n"], r["threads"], r["steps"],
                     f"{per * 1e3:.3f}", f"{r['rate'] / 1e6:.3f}", ratio, fric])
    print()
    print("Friction timings (ms/step; Mps/s = million particle-steps per second; ratio = rate / "
          "pycollide's at the same N and T (LAMMPS: one thread); friction/plain = pycollide's "
          "frictional gas per step / the frictionless gas per step, same N, T and steps)")
    print(_fmt_table(["scene", "impl", "N", "T", "steps", "ms/step", "Mps/s", "ratio",
                      "friction/plain"], rows))
    plain_rows = [[r["n"], r["threads"], r["steps"], f"{r['seconds'] / r['steps'] * 1e3:.3f}",
                   f"{r['rate'] / 1e6:.3f}"] for r in results
                  if r["scene"] == "gas" and r.get("status") == "ok"]
    print("frictionless gas, the same steps (pycollide):")
    print(_fmt_table(["N", "T", "steps", "ms/step", "Mps/s"], plain_rows))
    if args.json:
        path = Path(args.json)
        if "gas" in args.scenes:
            path = path.with_name(path.stem + "-friction" + path.suffix)
        path.write_text(json.dumps({"machine": machine_line(), "versions": versions,
                                    "checks": checks, "results": results}, indent=1))
    return 1 if failed else 0


def _mib(kib) -> str:
    return f"{kib / 1024:.0f}"


def _fmt_table(header, rows) -> str:
    cols = list(zip(*([header] + rows))) if rows else [[h] for h in header]
    w = [max(len(str(c)) for c in col) for col in cols]
    line = lambda r: "  ".join(str(c).rjust(wi) if i else str(c).ljust(wi)  # noqa: E731
                               for i, (c, wi) in enumerate(zip(r, w)))
    return "\n".join([line(header), line(["-" * x for x in w])] + [line(r) for r in rows])


def machine_line() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for ln in f:
                if ln.startswith("model name"):
                    cpu = ln.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        ncpu = len(os.sched_getaffinity(0))
    except AttributeError:
        ncpu = os.cpu_count()
    wait = os.environ.get("OMP_WAIT_POLICY", "unset")
    return (f"{cpu}, {ncpu} cores usable, Python {platform.python_version()}, "
            f"numpy {np.__version__}, OMP_WAIT_POLICY {wait}, "
            f"load average {os.getloadavg()[0]:.2f} at start")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=parse_ns, default=parse_ns("1e4,1e5,1e6"),
                    help="particle counts, comma-separated (default 1e4,1e5,1e6)")
    ap.add_argument("--threads", type=parse_threads, default=[1, 2],
                    help="thread counts, comma-separated (default 1,2)")
    ap.add_argument("--steps", type=int, default=None,
                    help="steps per run (default: ~--target s of pycollide per N, >= 10)")
    ap.add_argument("--target", type=float, default=4.0,
                    help="seconds of pycollide per run when --steps is not given (default 4)")
    ap.add_argument("--peers", type=parse_peers, default=list(PEERS),
                    help="all (default: every installed peer), none, or a list: " + ",".join(PEERS))
    ap.add_argument("--no-ckdtree", action="store_true", help="skip the cKDTree reference")
    ap.add_argument("--profile", action="store_true", help="print pycollide's timers()")
    ap.add_argument("--pycollide-skin", default="auto",
                    help="pycollide's skin: auto (its default) or a number (the peers use 0.3)")
    ap.add_argument("--check-n", type=float, default=None,
                    help="N of the agreement check (default: the smallest --n; 0: no check)")
    ap.add_argument("--check-steps", type=int, default=100)
    ap.add_argument("--tol", type=float, default=1e-6, help="relative energy tolerance (1e-6)")
    ap.add_argument("--repeat", type=int, default=1, help="runs per measurement, best kept (1)")
    ap.add_argument("--repeat-under", type=float, default=math.inf, metavar="S",
                    help="repeat a measurement only while its runs take under S seconds "
                         "(default: always)")
    ap.add_argument("--seed", type=int, default=2024, help="seed of the initial state (2024)")
    ap.add_argument("--timeout", type=float, default=1800.0, help="seconds per run (1800)")
    ap.add_argument("--json", default=None, metavar="FILE", help="also write every result here")
    ap.add_argument("--scenes", type=parse_scenes, default=["gas"],
                    help="gas (the benchmark gas, default), friction (the frictional gas and "
                         "pile against LAMMPS granular), or gas,friction")
    ap.add_argument("--friction-tol", type=float, default=1e-6,
                    help="friction scenes: largest position difference to LAMMPS at the check")
    # internal: one measurement in this (fresh) process
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--state", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--result", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--probe", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--check", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--scene", default="gas", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker is None:
        # the driver hands the choice to its workers through the environment
        global PYCOLLIDE_SKIN
        if args.pycollide_skin != "auto":
            float(args.pycollide_skin)
        PYCOLLIDE_SKIN = os.environ["PYCOLLIDE_BENCH_SKIN"] = args.pycollide_skin
    if args.worker is not None:
        args.threads = args.threads[0]
        args.steps = int(args.steps or 0)
        return worker(args)

    def say(*a):
        print(*a, file=sys.stderr, flush=True)

    sys.stdout.reconfigure(line_buffering=True)
    print(f"machine: {machine_line()}")
    if "gas" not in args.scenes:
        status = friction_main(args, say)
        print(f"\nload average at the end: {os.getloadavg()[0]:.2f}")
        return status
    impls = ["pycollide"] + ([] if args.no_ckdtree else ["cKDTree"]) + args.peers
    failed = False
    with tempfile.TemporaryDirectory(prefix="pycollide-bench-") as tmpdir:
        tmp = Path(tmpdir)
        # ---- which implementations are there
        available, knob, versions = [], {}, {}
        for name in impls:
            r = call_worker(name, 1, tmp, probe=True, timeout=args.timeout)
            if r.get("status") == "ok":
                available.append(name)
                knob[name] = r.get("threads_knob", True)
                versions[name] = r.get("version", "")
                print(f"  {name:10s} {versions[name]}"
                      + ("" if knob[name] else "  [one thread only]"))
            else:
                err = r.get("error", "?").strip().splitlines()
                print(f"  {name:10s} not available (pip install {INSTALL.get(name, name)}): "
                      f"{err[-1] if err else '?'}")
                if name == "pycollide":
                    print("pycollide itself cannot run: build it first "
                          "(pip install -e . or python setup.py build_ext --inplace)")
                    return 1
        states = {}
        results, checks = [], []

        def state_for(n):
            if n not in states:
                states[n] = new_state(n, args.seed, tmp, args.timeout)
            return states[n]

        def measure(name, n, threads, steps, check=False):
            """The fastest of --repeat runs (memory: the largest peak of them);
            with --repeat-under, no further run once one took S seconds or more
            (a long run averages the host's bursts of load over itself; a
            short one is at their mercy, and best-of-R is what evens it out)."""
            best, peak, runs = None, 0, 0
            for i in range(max(1, args.repeat)):
                r = call_worker(name, threads, tmp, state=state_for(n), steps=steps, check=check,
                                profile=args.profile and name == "pycollide",
                                timeout=args.timeout)
                r.update(n=n, threads=threads, steps=steps, repeats=i + 1)
                if r.get("status") != "ok":
                    return r
                peak = max(peak, r["rss_peak_kib"])
                runs += 1
                if best is None or r["seconds"] < best["seconds"]:
                    best = r
                if r["seconds"] >= args.repeat_under:
                    break
            best["rss_peak_kib"] = peak
            best["repeats"] = runs
            return best

        def runs_of(name):
            return args.threads if knob[name] else [1]

        # ---- agreement check
        check_n = min(args.n) if args.check_n is None else int(args.check_n)
        if check_n > 0:
            say(f"agreement check: N = {check_n}, {args.check_steps} steps ...")
            for name in available:
                for t in runs_of(name):
                    r = measure(name, check_n, t, args.check_steps, check=True)
                    checks.append(r)
                    say(f"  {name} T={t}: {r.get('status')}")
            ref = next((c for c in checks if c["impl"] == "pycollide" and c.get("status") == "ok"),
                       None)
            rows = []
            for c in checks:
                if c.get("status") != "ok" or ref is None:
                    rows.append([c["impl"], c["threads"], "-", "-", "-", "FAILED: "
                                 + c.get("error", "?").strip().splitlines()[-1]])
                    failed = True
                    continue
                rel = abs(c["energy"] - ref["energy"]) / abs(ref["energy"])
                rel_s = abs(c["energy_from_state"] - ref["energy"]) / abs(ref["energy"])
                ok = rel <= args.tol and rel_s <= args.tol and c.get("in_box", True)
                failed |= not ok
                c["rel_energy"], c["rel_energy_from_state"], c["check_ok"] = rel, rel_s, ok
                rows.append([c["impl"], c["threads"], f"{c['energy']:.12e}", f"{rel:.1e}",
                             f"{rel_s:.1e}", "ok" if ok else f"FAILED (tol {args.tol:g})"])
            print()
            print(f"Agreement after {args.check_steps} steps, N = {check_n} (seed {args.seed}); "
                  f"reference: pycollide's energy {ref['energy'] if ref else float('nan'):.12e}")
            print(_fmt_table(["impl", "T", "E total (own)", "rel diff", "rel diff (E of state)",
                              "check"], rows))

        # ---- timings
        for n in args.n:
            if args.steps is not None:
                steps = int(args.steps)
            else:
                say(f"N = {n}: calibrating steps ...")
                steps = calibrate_steps(n, state_for(n), min(args.threads), args.target, tmp,
                                        args.timeout)
            for name in available:
                for t in runs_of(name):
                    say(f"N = {n}, {steps} steps: {name} T={t} ...")
                    r = measure(name, n, t, steps)
                    results.append(r)
                    if r.get("status") == "ok":
                        say(f"    {r['rate'] / 1e6:.3f} M particle-steps/s, {r['seconds']:.2f} s")
                    else:
                        failed = True
                        say(f"    FAILED: {r.get('error')}")
            states.pop(n, None)

    # ---- tables
    by = {(r["impl"], r["n"], r["threads"]): r for r in results if r.get("status") == "ok"}

    def ref_rate(n, t):
        p = by.get(("pycollide", n, t))
        return p["rate"] if p else None

    rows = []
    for r in results:
        if r.get("status") != "ok":
            rows.append([r["impl"], r["n"], r["threads"], r["steps"], "-", "-", "-", "-", "-",
                         "FAILED: " + r.get("error", "?").strip().splitlines()[-1][:60], "-"])
            continue
        p = ref_rate(r["n"], r["threads"])
        rows.append([r["impl"], r["n"], r["threads"], r["steps"], f"{r['seconds']:.2f}",
                     f"{r['rate'] / 1e6:.3f}", _mib(r["rss_peak_kib"]),
                     _mib(r["rss_peak_kib"] - r["rss_base_kib"]),
                     f"{r['rate'] / p:.2f}" if p else "-", f"{r['load_avg']:.1f}",
                     r.get("repeats", 1)])
    print()
    print("Timings (Mps/s = million particle-steps per second; ratio = rate / pycollide's "
          "at the same N and T; peak / +run MiB: ru_maxrss of the run's process, and its "
          "rise during the run; runs: the best of how many)")
    print(_fmt_table(["impl", "N", "T", "steps", "s", "Mps/s", "peak MiB", "+run MiB",
                      "ratio", "load", "runs"], rows))
    off = [r for r in results if r.get("status") == "ok" and r.get("hwm_peak_kib", -1) > 0
           and abs(r["rss_peak_kib"] - r["hwm_peak_kib"]) > max(10240, 0.05 * r["hwm_peak_kib"])]
    for r in off:
        print(f"note: {r['impl']} N={r['n']} T={r['threads']}: ru_maxrss {_mib(r['rss_peak_kib'])}"
              f" MiB but VmHWM {_mib(r['hwm_peak_kib'])} MiB")

    # wide summary: one row per (N, T)
    names = [nm for nm in ["pycollide", "cKDTree"] + PEERS if any(k[0] == nm for k in by)]
    if names:
        wide, starred = [], False
        for n in args.n:
            for t in args.threads:
                p = ref_rate(n, t)
                row = [n, t]
                for nm in names:
                    r = by.get((nm, n, t))
                    star = ""
                    if r is None and t != 1 and not knob.get(nm, True):
                        r, star, starred = by.get((nm, n, 1)), "*", True
                    if r is None:
                        row.append("-")
                    elif nm == "pycollide":
                        row.append(f"{r['rate'] / 1e6:.3f}")
                    else:
                        row.append(f"{r['rate'] / 1e6:.3f}{star} ({r['rate'] / p:.2f}x)" if p
                                   else f"{r['rate'] / 1e6:.3f}{star}")
                wide.append(row)
        print()
        print("Summary: M particle-steps/s (ratio to pycollide)")
        print(_fmt_table(["N", "T"] + names, wide))
        if starred:
            print("* one thread (no thread knob on the CPU); ratio against pycollide at this T")

    if args.profile:
        prof_rows, keys = [], []
        for r in results:
            if r["impl"] == "pycollide" and r.get("status") == "ok" and "timers" in r:
                for k in r["timers"]:
                    if k not in keys:
                        keys.append(k)
        for r in results:
            if r["impl"] != "pycollide" or r.get("status") != "ok" or "timers" not in r:
                continue
            tm, wall = r["timers"], r["seconds"]
            secs = sum(tm[k] for k in SECONDS_KEYS if isinstance(tm.get(k), float))
            row = [r["n"], r["threads"], r["steps"], f"{wall:.3f}"]
            for k in keys:
                v = tm.get(k)
                if isinstance(v, float) and k in TIME_KEYS:
                    row.append(f"{v:.3f} ({100 * v / wall:.0f}%)")
                elif isinstance(v, float):
                    row.append(f"{v:.3f}")
                else:
                    row.append("-" if v is None else str(v))
            row.append(f"{wall - secs:.3f} ({100 * (wall - secs) / wall:.0f}%)")
            prof_rows.append(row)
        print()
        print("pycollide profile: Simulation.timers() after the timed run (seconds: share of "
              f"wall); other = wall - ({' + '.join(SECONDS_KEYS)}); skin: the skin at the end")
        print(_fmt_table(["N", "T", "steps", "wall s"] + keys + ["other"], prof_rows))

    if args.json:
        Path(args.json).write_text(json.dumps({"machine": machine_line(), "versions": versions,
                                               "checks": checks, "results": results}, indent=1))
    if "friction" in args.scenes:
        failed |= friction_main(args, say) != 0
    print(f"\nload average at the end: {os.getloadavg()[0]:.2f}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
