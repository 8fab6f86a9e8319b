"""Scene data model (docs/format.md sections 1 and 2).

A :class:`Scene` is everything a run needs: the particles and the forces the
scene names.  Anything the scene does not name is ``None`` and none of its code
runs.  The text format (``pycollide 1``) is read by :func:`load_scene` and
written by :func:`write_scene` (``pycollide.io.scenefile``).

Units are whatever the user chose, consistently (SI in the examples).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple, Optional

import numpy as np

from .core import integrators

INTEGRATORS = integrators.NAMES
DEFAULT_INTEGRATOR = integrators.DEFAULT


class SceneError(ValueError):
    """A scene that cannot be simulated.

    ``str(err)`` is one line: ``"PATH:LINE: what was expected"`` when the
    problem comes from a file, or just the message for a scene built in Python.
    """

    def __init__(self, message: str, path: Optional[str] = None, line: Optional[int] = None):
        self.message = message
        self.path = path
        self.line = line
        where = ""
        if path is not None:
            where = f"{path}:{line}: " if line is not None else f"{path}: "
        super().__init__(where + message)


class Contact(NamedTuple):
    """Particle-particle penalty contact: stiffness K > 0, normal damping C >= 0, thickness H >= 0."""

    stiffness: float
    damping: float = 0.0
    thickness: float = 0.0


class Walls(NamedTuple):
    """Closed box of penalty walls.  A bound may be -inf/+inf: that side has no wall."""

    xmin: float
    ymin: float
    xmax: float
    ymax: float
    stiffness: float


class Friction(NamedTuple):
    """Tangential contact (docs/format.md section 7): Coulomb coefficient MU >= 0,
    tangential stiffness KT >= 0 and damping CT >= 0 for every contact.  KT and
    CT None take the defaults: KT = 2K/7 (a box wall or a segment: 2/7 of its own
    K), CT = C/2 (:meth:`resolved`, :meth:`segment_stiffnesses`).  An explicit
    KT is every contact's: disc pairs, box walls and segments alike."""

    mu: float
    tangential_stiffness: Optional[float] = None
    tangential_damping: Optional[float] = None

    def resolved(self, contact: "Contact", wall_stiffness: Optional[float] = None):
        """(MU, KT, CT, the walls' KT) as floats, the defaults filled in from
        ``contact`` (K, C) and the walls' K (None: no walls)."""
        kt = self.tangential_stiffness
        ct = self.tangential_damping
        wkt = kt
        if kt is None:
            kt = 2.0 * contact.stiffness / 7.0
            wkt = 2.0 * wall_stiffness / 7.0 if wall_stiffness is not None else 0.0
        if ct is None:
            ct = 0.5 * contact.damping
        return float(self.mu), float(kt), float(ct), float(wkt)

    def segment_stiffnesses(self, segments) -> np.ndarray:
        """float64 (M,) the tangential stiffness KT of each segment wall of
        ``segments`` (float64 (M, 5), rows x1 y1 x2 y2 K): the explicit KT
        for every one, else 2/7 of each segment's own K (as a box wall takes
        2/7 of the walls' K)."""
        seg = np.asarray(segments, dtype=np.float64).reshape(-1, 5)
        if self.tangential_stiffness is not None:
            return np.full(len(seg), float(self.tangential_stiffness))
        return 2.0 * seg[:, 4] / 7.0


class Box(NamedTuple):
    """Periodic box [xmin, xmax) x [ymin, ymax)."""

    xmin: float
    ymin: float
    xmax: float
    ymax: float

    @property
    def lengths(self) -> tuple[float, float]:
        return (self.xmax - self.xmin, self.ymax - self.ymin)


def _as_array(name: str, value, shape_tail: tuple, dtype) -> np.ndarray:
    """``value`` as a C-contiguous ``dtype`` array of shape (N, *shape_tail).

    Only real numbers are taken: a complex, string or other non-numeric
    ``value`` is a :class:`SceneError` naming ``name`` (converting it would
    drop the imaginary part or guess at the text)."""
    raw = np.asarray(value) if not isinstance(value, np.ndarray) else value
    if raw.dtype.kind not in "biufO" or (raw.dtype.kind == "O" and raw.size
                                          and any(isinstance(v, (complex, str, bytes))
                                                  for v in raw.flat)):
        raise SceneError(f"{name} must be real numbers, got {_kind_of(raw)}")
    try:
        arr = np.ascontiguousarray(raw, dtype=dtype)
    except (TypeError, ValueError) as e:
        raise SceneError(f"{name} must be real numbers ({e})") from None
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail:
        want = "(N, " + ", ".join(map(str, shape_tail)) + ")" if shape_tail else "(N,)"
        raise SceneError(f"{name} must have shape {want}, got {arr.shape}")
    return arr


def _kind_of(arr: np.ndarray) -> str:
    return {"c": "complex values", "U": "text", "S": "bytes"}.get(arr.dtype.kind, f"dtype {arr.dtype}")


def _as_fixed(value, n: int) -> np.ndarray:
    """``fixed`` as a bool (N,) array: booleans, or the integers 0 and 1 only.

    2, 0.5 or ``'no'`` are a :class:`SceneError`: there is no obvious flag
    they mean, and ``bool(2)`` or ``bool('no')`` would both fix the disc."""
    raw = np.asarray(value)
    if raw.size == 0:
        return _as_array("fixed", np.zeros(raw.shape, dtype=bool), (), bool)
    if raw.dtype.kind == "b":
        return _as_array("fixed", raw, (), bool)
    if raw.dtype.kind in "iu":
        if not np.isin(raw, (0, 1)).all():
            bad = raw[~np.isin(raw, (0, 1))].flat[0]
            raise SceneError(f"fixed must be booleans or 0/1, got {bad!r}")
        return _as_array("fixed", raw != 0, (), bool)
    raise SceneError(f"fixed must be booleans or 0/1 integers, got {_kind_of(raw)}")


def _real(name: str, value) -> float:
    """A real number as float; text, complex and bool are a SceneError naming ``name``."""
    if isinstance(value, (str, bytes, bool, np.bool_, complex, np.complexfloating)):
        raise SceneError(f"{name} must be a real number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise SceneError(f"{name} must be a real number, got {value!r}") from None


def _record(name: str, value, cls, fields: str):
    """``value`` as the NamedTuple ``cls`` of real numbers; else a SceneError naming ``name``."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise SceneError(f"{name} must be {cls.__name__}({fields}), got {value!r}")
    try:
        rec = value if isinstance(value, cls) else cls(*value)
    except TypeError:
        raise SceneError(f"{name} must be {cls.__name__}({fields}), got {value!r}") from None
    return cls(*(_real(f"{name} {f}", v) for f, v in zip(cls._fields, rec)))


@dataclass
class Scene:
    """A simulation scene.

    Arrays (N = number of particles):
      positions  float64 (N, 2)   disc centres
      velocities float64 (N, 2)
      masses     float64 (N,)     > 0
      radii      float64 (N,)     > 0
      fixed      bool    (N,)     immovable obstacles (never integrated, feel no force)
      segments   float64 (M, 5)   static segment walls, one row (x1, y1, x2, y2, K) each,
                                  in file order; None when the scene has none
      angular_velocities float64 (N,) or None   initial spin [rad/s], counter-clockwise
                                  (None: zeros; it changes only with ``friction``)

    Example:
        >>> import pycollide as pc
        >>> s = pc.Scene(positions=[[0, 0], [3, 0]], velocities=[[1, 0], [-1, 0]],
        ...              masses=[1, 1], radii=[0.5, 0.5], dt=1e-3, steps=10,
        ...              contact=pc.Contact(1e4))
        >>> s.n
        2
    """

    positions: np.ndarray
    velocities: np.ndarray
    masses: np.ndarray
    radii: np.ndarray
    dt: float
    steps: int
    fixed: Optional[np.ndarray] = None
    integrator: str = DEFAULT_INTEGRATOR
    gravity: Optional[tuple[float, float]] = None
    contact: Optional[Contact] = None
    walls: Optional[Walls] = None
    periodic: Optional[Box] = None
    segments: Optional[np.ndarray] = None
    source: Optional[str] = field(default=None, compare=False)
    friction: Optional[Friction] = None
    angular_velocities: Optional[np.ndarray] = None

    def __post_init__(self):
        self.positions = _as_array("positions", self.positions, (2,), np.float64)
        n = self.positions.shape[0]
        self.velocities = _as_array("velocities", self.velocities, (2,), np.float64)
        self.masses = _as_array("masses", self.masses, (), np.float64)
        self.radii = _as_array("radii", self.radii, (), np.float64)
        if self.fixed is None:
            self.fixed = np.zeros(n, dtype=bool)
        self.fixed = _as_fixed(self.fixed, n)
        for name in ("velocities", "masses", "radii", "fixed"):
            if getattr(self, name).shape[0] != n:
                raise SceneError(f"{name} has {getattr(self, name).shape[0]} rows, positions has {n}")
        if self.contact is not None:
            self.contact = _record("contact", self.contact, Contact, "stiffness, damping, thickness")
        if self.walls is not None:
            self.walls = _record("walls", self.walls, Walls, "xmin, ymin, xmax, ymax, stiffness")
        if self.periodic is not None:
            self.periodic = _record("periodic", self.periodic, Box, "xmin, ymin, xmax, ymax")
        if self.segments is not None:
            self.segments = _as_segments(self.segments)
        if self.friction is not None:
            self.friction = _friction_record(self.friction)
        if self.angular_velocities is not None:
            self.angular_velocities = _as_array("angular_velocities", self.angular_velocities, (),
                                                np.float64)
            if self.angular_velocities.shape[0] != n:
                raise SceneError(f"angular_velocities has {self.angular_velocities.shape[0]} "
                                 f"rows, positions has {n}")
        if self.gravity is not None:
            g = self.gravity
            if isinstance(g, (str, bytes)) or not hasattr(g, "__len__") or len(g) != 2:
                raise SceneError(f"gravity must have exactly 2 values (gx, gy), got {g!r}")
            self.gravity = (_real("gravity gx", g[0]), _real("gravity gy", g[1]))
        self.dt = _real("dt", self.dt)
        if isinstance(self.steps, (str, bytes, bool, np.bool_)):
            raise SceneError(f"steps must be an integer, got {self.steps!r}")
        if isinstance(self.steps, (float, np.floating)) and not float(self.steps).is_integer():
            raise SceneError(f"steps must be an integer, got {self.steps}")
        try:
            self.steps = int(self.steps)
        except (TypeError, ValueError, OverflowError):
            raise SceneError(f"steps must be an integer, got {self.steps!r}") from None
        if not isinstance(self.integrator, str):
            raise SceneError(f"integrator must be a name, got {self.integrator!r}")
        validate(self)

    @property
    def n(self) -> int:
        """Number of particles."""
        return int(self.positions.shape[0])

    @property
    def max_reach(self) -> float:
        """Largest contact reach 2*r_max + H (0 for an empty scene)."""
        if self.n == 0:
            return 0.0
        h = self.contact.thickness if self.contact is not None else 0.0
        return 2.0 * float(self.radii.max()) + h

    def replace(self, **changes) -> "Scene":
        """A copy with some fields changed (validated again)."""
        kw = {f: getattr(self, f) for f in self.__dataclass_fields__}
        kw.update(changes)
        return Scene(**kw)


def _as_segments(value) -> Optional[np.ndarray]:
    """``segments`` as a float64 (M, 5) array, or None for no segment at all
    (an empty array is the same scene as none, and stays None)."""
    raw = np.asarray(value) if not isinstance(value, np.ndarray) else value
    if raw.size == 0 and raw.ndim <= 2:
        return None
    return _as_array("segments", raw, (5,), np.float64)
def _friction_record(value) -> Friction:
    """``value`` as a :class:`Friction` of floats (KT, CT may be None); else a SceneError."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise SceneError(f"friction must be Friction(mu, tangential_stiffness, "
                         f"tangential_damping), got {value!r}")
    try:
        rec = value if isinstance(value, Friction) else Friction(*value)
    except TypeError:
        raise SceneError(f"friction must be Friction(mu, tangential_stiffness, "
                         f"tangential_damping), got {value!r}") from None
    return Friction(*(None if (v is None and f != "mu") else _real(f"friction {f}", v)
                      for f, v in zip(Friction._fields, rec)))


def _check_structure(scene: Scene) -> None:
    """The field types and shapes ``Scene.__post_init__`` establishes, checked
    again for a scene changed since (attribute assignment): O(1) per field."""
    n = scene.positions.shape[0] if isinstance(scene.positions, np.ndarray) else None
    for name, tail, dtype in (("positions", (2,), np.float64), ("velocities", (2,), np.float64),
                              ("masses", (), np.float64), ("radii", (), np.float64),
                              ("fixed", (), np.bool_)):
        arr = getattr(scene, name)
        if not isinstance(arr, np.ndarray) or arr.dtype != dtype:
            what = f"dtype {arr.dtype}" if isinstance(arr, np.ndarray) else type(arr).__name__
            raise SceneError(f"{name} must be a {np.dtype(dtype).name} array, got {what}")
        if arr.shape != (n,) + tail:
            raise SceneError(f"{name} must have shape {(n,) + tail} (N = {n} positions), "
                             f"got {arr.shape}")
    for name, cls in (("contact", Contact), ("walls", Walls), ("periodic", Box)):
        v = getattr(scene, name)
        if v is not None and not (isinstance(v, cls) and all(type(f) is float for f in v)):
            raise SceneError(f"{name} must be None or a {cls.__name__} of floats, got {v!r}")
    seg = scene.segments
    if seg is not None and not (isinstance(seg, np.ndarray) and seg.dtype == np.float64
                                and seg.ndim == 2 and seg.shape[1] == 5 and seg.shape[0] > 0):
        what = f"{seg.dtype} {seg.shape}" if isinstance(seg, np.ndarray) else type(seg).__name__
        raise SceneError(f"segments must be None or a float64 (M, 5) array with M >= 1, got {what}")
    fr = getattr(scene, "friction", None)
    if fr is not None and not (isinstance(fr, Friction) and type(fr.mu) is float
                               and all(f is None or type(f) is float for f in fr[1:])):
        raise SceneError(f"friction must be None or a Friction of floats, got {fr!r}")
    w = getattr(scene, "angular_velocities", None)
    if w is not None and not (isinstance(w, np.ndarray) and w.dtype == np.float64
                              and w.shape == (n,)):
        what = (f"{w.dtype} {w.shape}" if isinstance(w, np.ndarray) else type(w).__name__)
        raise SceneError(f"angular_velocities must be None or a float64 array of shape ({n},), "
                         f"got {what}")
    g = scene.gravity
    if g is not None and not (isinstance(g, tuple) and len(g) == 2
                              and all(type(f) is float for f in g)):
        raise SceneError(f"gravity must be None or a tuple of 2 floats, got {g!r}")
    if type(scene.dt) is not float:
        raise SceneError(f"dt must be a float, got {scene.dt!r}")
    if type(scene.steps) is not int:
        raise SceneError(f"steps must be an int, got {scene.steps!r}")
    if not isinstance(scene.integrator, str):
        raise SceneError(f"integrator must be a name, got {scene.integrator!r}")


def outside_walls(positions: np.ndarray, walls) -> np.ndarray:
    """bool (n,): which of positions float64 (n, 2) lie outside the walled box
    ``walls`` (on a wall is inside): what validate refuses, and what
    Simulation.translate refuses to move a disc to."""
    x, y = positions[:, 0], positions[:, 1]
    return (x < walls.xmin) | (x > walls.xmax) | (y < walls.ymin) | (y > walls.ymax)


def validate(scene: Scene, where=None) -> None:
    """Check a scene against docs/format.md section 1; raise :class:`SceneError`.

    Also checks the fields' types and shapes (float64 (N, 2) positions and
    velocities, float64 (N,) masses and radii, bool (N,) fixed, float records),
    so a scene changed after construction is caught; all of it is O(N).

    ``where(topic, index=None)`` maps a failing item to ``(path, line)`` so the
    file reader can point at the offending line; topics are ``"dt"``,
    ``"steps"``, ``"integrator"``, ``"gravity"``, ``"contact"``, ``"walls"``,
    ``"periodic"``, ``"friction"``, ``"segment"`` (with the segment index) and
    ``"particle"`` (with the particle index).
    """

    def fail(msg, topic, index=None):
        path, line = where(topic, index) if where is not None else (None, None)
        raise SceneError(msg, path, line)

    _check_structure(scene)
    if not np.isfinite(scene.dt) or scene.dt <= 0:
        fail(f"dt must be finite and > 0, got {scene.dt!r}", "dt")
    if scene.steps < 0:
        fail(f"steps must be >= 0, got {scene.steps}", "steps")
    if scene.integrator not in INTEGRATORS:
        fail(f"unknown integrator {scene.integrator!r}; expected one of {', '.join(INTEGRATORS)}",
             "integrator")
    if scene.gravity is not None and not all(np.isfinite(scene.gravity)):
        fail(f"gravity must be finite, got {scene.gravity}", "gravity")
    if scene.contact is not None:
        k, c, h = scene.contact
        if not (np.isfinite(k) and k > 0):
            fail(f"contact stiffness K must be finite and > 0, got {k!r}", "contact")
        if not (np.isfinite(c) and c >= 0):
            fail(f"contact damping C must be finite and >= 0, got {c!r}", "contact")
        if not (np.isfinite(h) and h >= 0):
            fail(f"contact thickness H must be finite and >= 0, got {h!r}", "contact")
    fr = getattr(scene, "friction", None)
    if fr is not None:
        for what, v in (("MU", fr.mu), ("KT", fr.tangential_stiffness),
                        ("CT", fr.tangential_damping)):
            if v is not None and not (np.isfinite(v) and v >= 0):
                fail(f"friction {what} must be finite and >= 0, got {v!r}", "friction")
        if scene.contact is None:
            fail("'friction' needs 'contact' (the normal force it is bounded by)", "friction")
        if scene.integrator in ("implicit-euler", "implicit-linear"):
            fail(f"'friction' is not available with {scene.integrator} (its linear system has "
                 "no tangential terms); use velocity-verlet, symplectic-euler or explicit-euler",
                 "friction")
    if scene.walls is not None and scene.periodic is not None:
        fail("'walls' and 'periodic' exclude each other", "periodic")
    if scene.walls is not None:
        w = scene.walls
        if any(np.isnan(v) for v in w) or w.xmin == np.inf or w.ymin == np.inf \
                or w.xmax == -np.inf or w.ymax == -np.inf:
            fail(f"walls bounds must be numbers (-inf/inf allowed for an open side), got {tuple(w[:4])}",
                 "walls")
        if not (w.xmin < w.xmax and w.ymin < w.ymax):
            fail(f"walls box must have XMIN < XMAX and YMIN < YMAX, got {tuple(w[:4])}", "walls")
        if not (np.isfinite(w.stiffness) and w.stiffness > 0):
            fail(f"wall stiffness K must be finite and > 0, got {w.stiffness!r}", "walls")
        for lo, hi, axis in ((w.xmin, w.xmax, "X"), (w.ymin, w.ymax, "Y")):
            if np.isfinite(lo) and np.isfinite(hi) and not np.isfinite(float(hi) - float(lo)):
                fail(f"walls box side {axis}MAX - {axis}MIN = {hi} - ({lo}) overflows float64 "
                     "(must be at most 1.8e308)", "walls")
    if scene.periodic is not None:
        b = scene.periodic
        if not all(np.isfinite(b)):
            fail(f"periodic box bounds must be finite, got {tuple(b)}", "periodic")
        if not (b.xmin < b.xmax and b.ymin < b.ymax):
            fail(f"periodic box must have XMIN < XMAX and YMIN < YMAX, got {tuple(b)}", "periodic")
        for lo, hi, axis in ((b.xmin, b.xmax, "X"), (b.ymin, b.ymax, "Y")):
            if not np.isfinite(float(hi) - float(lo)):
                fail(f"periodic box side {axis}MAX - {axis}MIN = {hi} - ({lo}) overflows float64 "
                     "(must be at most 1.8e308)", "periodic")

    if scene.segments is not None:
        _validate_segments(scene, fail)

    n = scene.n
    if n == 0:
        return
    spins = getattr(scene, "angular_velocities", None)
    for name, arr in (("position", scene.positions), ("velocity", scene.velocities),
                      ("mass", scene.masses), ("radius", scene.radii),
                      ("angular velocity", spins if spins is not None else scene.radii[:0])):
        bad = ~np.isfinite(arr)
        if bad.any():
            i = int(np.flatnonzero(bad.reshape(n, -1).any(axis=1))[0])
            fail(f"particle {i}: {name} must be finite, got {arr[i].tolist()}", "particle", i)
    for name, arr in (("mass", scene.masses), ("radius", scene.radii)):
        bad = arr <= 0
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            fail(f"particle {i}: {name} must be > 0, got {float(arr[i])!r}", "particle", i)
    x, y = scene.positions[:, 0], scene.positions[:, 1]
    if scene.walls is not None:
        w = scene.walls
        out = outside_walls(scene.positions, w)
        if out.any():
            i = int(np.flatnonzero(out)[0])
            fail(f"particle {i} at {scene.positions[i].tolist()} lies outside the walled box "
                 f"{tuple(w[:4])}", "particle", i)
    if scene.periodic is not None:
        b = scene.periodic
        out = (x < b.xmin) | (x >= b.xmax) | (y < b.ymin) | (y >= b.ymax)
        if out.any():
            i = int(np.flatnonzero(out)[0])
            fail(f"particle {i} at {scene.positions[i].tolist()} lies outside the periodic box "
                 f"[{b.xmin}, {b.xmax}) x [{b.ymin}, {b.ymax})", "particle", i)
        reach = scene.max_reach
        lx, ly = b.lengths
        if min(lx, ly) < 2.0 * reach:
            fail(f"periodic box {lx:g} x {ly:g} is narrower than twice the largest contact reach "
                 f"2*r_max + H = {reach:g} (need each side >= {2 * reach:g})", "periodic")


def _validate_segments(scene, fail) -> None:
    """The rules of the ``segment`` statement (docs/format.md section 1): five
    finite numbers, K > 0; not in a periodic box; not with implicit Euler.  A
    zero-length segment (both ends equal) is a legal rounded point."""
    seg = scene.segments
    bad = ~np.isfinite(seg).all(axis=1)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        fail(f"segment {k}: X1 Y1 X2 Y2 K must be finite, got {seg[k].tolist()}", "segment", k)
    bad = ~(seg[:, 4] > 0)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        fail(f"segment {k}: stiffness K must be finite and > 0, got {float(seg[k, 4])!r}",
             "segment", k)
    ends = seg[:, :4].reshape(-1, 2)
    with np.errstate(over="ignore"):
        span = ends.max(axis=0) - ends.min(axis=0)
        length2 = (seg[:, 2] - seg[:, 0]) ** 2 + (seg[:, 3] - seg[:, 1]) ** 2
    if not np.isfinite(length2).all():
        k = int(np.flatnonzero(~np.isfinite(length2))[0])
        fail(f"segment {k}: its squared length is beyond float64 (> 1.8e308), which the "
             f"closest-point test needs (keep its length below 1.3e154: |X2 - X1| and "
             f"|Y2 - Y1| below 9.4e153), got {seg[k, :4].tolist()}", "segment", k)
    if not np.isfinite(span).all():
        fail(f"segment walls span {span.tolist()}: more than float64 can measure (keep "
             "|coordinates| below 8e307)", "segment", 0)
    if scene.periodic is not None:
        # the segment grid and the closest-point test are not minimum-image aware
        fail("'segment' and 'periodic' exclude each other (segment walls need an open or "
             "walled scene)", "segment", 0)
    if scene.integrator in ("implicit-euler", "implicit-linear"):
        # the implicit solvers' Newton matrix has no segment term (yet): refuse
        # rather than integrate with a wrong, possibly unstable, linearisation
        fail(f"segment walls are not supported with integrator {scene.integrator}; use "
             "symplectic-euler or velocity-verlet", "segment", 0)
