"""Scene text format, version 1 (docs/format.md section 1): :func:`load_scene`, :func:`write_scene`.

Example file::

    pycollide 1            # format version, must be the first statement
    dt 1e-3                # time step [s], finite, > 0
    steps 2000             # or: duration 2.0   (steps = round(duration / dt))
    integrator velocity-verlet
    gravity 0 -9.81        # [m/s^2]
    contact 1e4 2.0 0.0    # K [N/m], C [N s/m] (default 0), H [m] (default 0)
    walls -inf 0 inf inf 1e4
    particles 2
    # x y vx vy mass radius [fixed]
    0.0 0.5 1.0 0.0 1.0 0.5
    2.0 0.5 0.0 0.0 1.0 0.5 1

Rules, beyond the statement table (docs/format.md section 1):

* ``#`` starts a comment anywhere on a line; blank lines are ignored; one
  statement per line; keywords are lower case; tokens are separated by
  whitespace.
* Numbers use Python ``float()`` syntax (``1e-4``, ``-3.5``, ``1_000``).  Every
  number must be finite, except the four bounds of ``walls``: there
  ``-inf``/``inf`` means that side is open (no wall), e.g.
  ``walls -inf 0 inf inf K`` is a bare floor.  A bound may only be infinite
  outwards (``XMIN``/``YMIN`` = ``-inf``, ``XMAX``/``YMAX`` = ``inf``).
* ``steps N`` and ``particles N`` take integer literals (``1e3`` or ``10.0``
  are rejected); ``steps`` >= 0, ``particles`` >= 0.
* ``duration T`` (finite, >= 0) is converted to ``steps = round(T / dt)``;
  :func:`write_scene` always writes ``steps``.
* Each data line independently has 6, 7 or 8 columns; the 7th (``fixed``) is
  the number 0 or 1 (``1.0`` is accepted), the 8th the initial angular
  velocity omega [rad/s] (docs/format.md section 7).
* Every statement may appear at most once (``segment`` excepted: any number,
  in file order), ``particles`` last; then exactly N data lines.

Every violation raises :class:`pycollide.scene.SceneError` whose ``str`` is
one line ``PATH:LINE: what was expected`` (``PATH: ...`` when the file cannot
be read at all).  Range checks (dt > 0, K > 0, particles inside the box, box
sizes, ...) are those of :func:`pycollide.scene.validate`, pointed at the
line of the statement or of the particle's data line.

Speed: the data block is parsed by ``numpy.loadtxt``'s C reader; only when
that fails (or the row count or the ``fixed`` column is wrong) does a
per-line Python parser run, to find the offending line -- it also accepts
valid but unusual input (mixed 6/7-column lines, ``1_000``) and then returns
the same result.  Measured on the 2-core development container (numpy 2.4,
Python 3.11), 1,000,000 particles with random float64 values in every column
(a 114 MB file): ``load_scene`` 1.5 s, ``write_scene`` 4.1 s (2.4 s when mass
and radius are uniform, as in generated gases); the per-line fallback takes
about 2.4 s more.
"""
from __future__ import annotations

import io
import math
import os
import secrets
import warnings
from typing import Optional, TextIO, Union

import numpy as np

from ..scene import DEFAULT_INTEGRATOR, Box, Contact, Friction, Scene, SceneError, Walls, validate

FORMAT_VERSION = 1

#: statement -> (minimum, maximum number of arguments, argument names for messages)
_ARITY = {
    "pycollide": (1, 1, "VERSION"),
    "dt": (1, 1, "H"),
    "steps": (1, 1, "N"),
    "duration": (1, 1, "T"),
    "integrator": (1, 1, "NAME"),
    "gravity": (2, 2, "GX GY"),
    "contact": (1, 3, "K [C [H]]"),
    "walls": (5, 5, "XMIN YMIN XMAX YMAX K"),
    "periodic": (4, 4, "XMIN YMIN XMAX YMAX"),
    "segment": (5, 5, "X1 Y1 X2 Y2 K"),
    "friction": (1, 3, "MU [KT [CT]]"),
    "particles": (1, 1, "N"),
}
_COLUMNS = ("x", "y", "vx", "vy", "mass", "radius", "fixed", "omega")
_DATA_HINT = "'x y vx vy mass radius [fixed [omega]]'"
_MAX_STEPS = 2**63 - 1  # the kernels count steps in int64
#: statements that may be given any number of times (each one more item)
_REPEATABLE = ("segment",)

PathLike = Union[str, "os.PathLike[str]"]


# --------------------------------------------------------------------------- reading

class _Header:
    """What the statements before the data block said, with their line numbers."""

    def __init__(self, path: str):
        self.path = path
        self.values: dict = {}
        self.lines: dict[str, int] = {}   # statement -> line number (a repeatable one: the first)
        self.segments: list = []          # the 'segment' statements' values, in file order
        self.segment_lines: list = []     # ... and their line numbers
        self.nlines = 0                   # lines consumed so far
        self.text: Optional[str] = None   # the whole file, read once (a pipe cannot be reread)
        self.omega_column = False         # some data line has the 8th column (the slow parser)

    def fail(self, msg: str, line: Optional[int]) -> SceneError:
        return SceneError(msg, self.path, line)


def _strip(line: str) -> list[str]:
    """Tokens of one line, comment removed."""
    hash_at = line.find("#")
    if hash_at >= 0:
        line = line[:hash_at]
    return line.split()


def _number(hdr: _Header, key: str, tok: str, lineno: int, what: str) -> float:
    try:
        return float(tok)
    except ValueError:
        raise hdr.fail(f"'{key}': {what} must be a number, got {tok!r}", lineno) from None


def _integer(hdr: _Header, key: str, tok: str, lineno: int, what: str) -> int:
    try:
        return int(tok)
    except ValueError:
        raise hdr.fail(f"'{key}': {what} must be an integer literal, got {tok!r}", lineno) from None


def _statement(hdr: _Header, key: str, args: list[str], lineno: int) -> None:
    """Parse one header statement into ``hdr.values`` (syntax only: ranges are validate()'s)."""
    lo, hi, names = _ARITY[key]
    if not lo <= len(args) <= hi:
        want = str(lo) if lo == hi else f"{lo} to {hi}"
        raise hdr.fail(f"'{key}' takes {want} argument{'s' if hi > 1 else ''} ({key} {names}), "
                       f"got {len(args)}", lineno)
    if key == "pycollide":
        version = _integer(hdr, key, args[0], lineno, "the format version")
        if version != FORMAT_VERSION:
            raise hdr.fail(f"unsupported scene format version {version}; this pycollide reads "
                           f"'pycollide {FORMAT_VERSION}'", lineno)
        value = version
    elif key == "steps":
        value = _integer(hdr, key, args[0], lineno, "the number of steps N")
        if value > _MAX_STEPS:
            raise hdr.fail(f"'steps': N = {value} is too large (at most {_MAX_STEPS})", lineno)
    elif key == "particles":
        value = _integer(hdr, key, args[0], lineno, "the number of particles N")
        if value < 0:
            raise hdr.fail(f"'particles': N must be >= 0, got {value}", lineno)
    elif key == "integrator":
        value = args[0]   # validate() checks the name against INTEGRATORS
    else:
        # Finiteness and ranges (walls may be -inf/inf outwards) are validate()'s checks;
        # only 'duration' is not in a Scene, so it is checked here.
        what = names.replace("[", "").replace("]", "").split()
        value = [_number(hdr, key, tok, lineno, w) for tok, w in zip(args, what)]
        if key in ("dt", "duration"):
            value = value[0]
        if key == "duration" and not math.isfinite(value):
            raise hdr.fail(f"'duration': T must be finite, got {args[0]!r}", lineno)
    if key == "segment":
        # finiteness and K > 0 are validate()'s, pointed at this line by index
        hdr.segments.append(value)
        hdr.segment_lines.append(lineno)
        hdr.lines.setdefault(key, lineno)
        return
    hdr.values[key] = value
    hdr.lines[key] = lineno


def _read_header(f: TextIO, hdr: _Header) -> None:
    """Consume lines up to and including ``particles N`` (or to the end of file)."""
    first = True
    for raw in f:  # header lines only: the data block is left to numpy
        hdr.nlines += 1
        lineno = hdr.nlines
        toks = _strip(raw)
        if not toks:
            continue
        key, args = toks[0], toks[1:]
        if key not in _ARITY:
            hint = ""
            if key.lower() in _ARITY:
                hint = f" (keywords are lower case: '{key.lower()}')"
            elif _looks_numeric(key):
                hint = " (data lines must follow 'particles N')"
            raise hdr.fail(f"unknown statement {key!r}{hint}; expected one of "
                           f"{', '.join(_ARITY)}", lineno)
        if first and key != "pycollide":
            raise hdr.fail(f"the first statement must be 'pycollide {FORMAT_VERSION}', got {key!r}",
                           lineno)
        first = False
        if key in hdr.lines and key not in _REPEATABLE:
            raise hdr.fail(f"duplicate '{key}' statement (first given at line {hdr.lines[key]})",
                           lineno)
        other = {"steps": "duration", "duration": "steps"}.get(key)
        if other in hdr.lines:
            raise hdr.fail(f"both 'steps' and 'duration' given ('{other}' at line "
                           f"{hdr.lines[other]}); expected exactly one", lineno)
        other = {"walls": "periodic", "periodic": "walls"}.get(key)
        if other in hdr.lines:
            # validate() also refuses this, but cannot say where the other one was
            raise hdr.fail(f"'walls' and 'periodic' exclude each other ('{other}' at line "
                           f"{hdr.lines[other]})", lineno)
        other = {"segment": "periodic", "periodic": "segment"}.get(key)
        if other in hdr.lines:
            raise hdr.fail(f"'segment' and 'periodic' exclude each other ('{other}' at line "
                           f"{hdr.lines[other]}): segment walls need an open or walled scene",
                           lineno)
        _statement(hdr, key, args, lineno)
        if key == "particles":
            return


def _looks_numeric(tok: str) -> bool:
    try:
        float(tok)
        return True
    except ValueError:
        return False


class _Shell:
    """An unvalidated stand-in for :class:`Scene`, so that :func:`validate` can be run
    with a ``where`` (the Scene constructor validates without one)."""

    def __init__(self, kw):
        self.__dict__.update(kw)

    n = Scene.n
    max_reach = Scene.max_reach


def _header_kwargs(hdr: _Header) -> dict:
    """Scene keyword arguments from the header; a missing dt/steps becomes 1.0/0."""
    v = hdr.values
    return dict(
        dt=v.get("dt", 1.0), steps=v.get("steps", 0),
        integrator=v.get("integrator", DEFAULT_INTEGRATOR),
        gravity=tuple(v["gravity"]) if "gravity" in v else None,
        contact=Contact(*v["contact"]) if "contact" in v else None,
        walls=Walls(*v["walls"]) if "walls" in v else None,
        periodic=Box(*v["periodic"]) if "periodic" in v else None,
        segments=np.array(hdr.segments, dtype=np.float64) if hdr.segments else None,
        friction=Friction(*v["friction"]) if "friction" in v else None,
    )


def _empty_arrays() -> dict:
    return dict(positions=np.zeros((0, 2)), velocities=np.zeros((0, 2)), masses=np.zeros(0),
                radii=np.zeros(0), fixed=np.zeros(0, dtype=bool))


def _read_data_fast(f: TextIO, n: int) -> Optional[np.ndarray]:
    """The data block through numpy's C reader: float64 (n, 6) or (n, 7), or None when
    anything is off (the slow parser then says what and where)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "input contained no data" for n == 0
            data = np.loadtxt(f, dtype=np.float64, comments="#", ndmin=2)
    except (ValueError, UnicodeDecodeError):
        return None
    if data.size == 0:
        data = np.zeros((0, 6))
    if data.shape[0] != n or data.shape[1] not in (6, 7, 8):
        return None
    if data.shape[1] >= 7:
        col = data[:, 6]
        if not np.all((col == 0.0) | (col == 1.0)):
            return None
    return data


class _DataLines:
    """Iterate (line number, tokens) over the non-blank lines after the header;
    afterwards ``last`` is the number of the file's last line."""

    def __init__(self, hdr: _Header):
        self.hdr = hdr
        self.last = hdr.nlines

    def __iter__(self):
        text = self.hdr.text
        if text is None:                  # a header read by hand (the tests): read the file
            text = self.hdr.text = _read_text(self.hdr.path)
        with io.StringIO(text) as f:
            lineno = 0
            for raw in f:
                lineno += 1
                if lineno <= self.hdr.nlines:
                    continue
                self.last = lineno
                toks = _strip(raw)
                if toks:
                    yield lineno, toks


def _read_data_slow(hdr: _Header, n: int) -> np.ndarray:
    """Per-line parser of the data block: float64 (n, 8), or the exact SceneError."""
    pline = hdr.lines["particles"]
    # Grown as lines arrive, so that a wrong huge N costs nothing before it is reported.
    data = np.zeros((min(n, 4096), 8))
    count = 0
    lines = _DataLines(hdr)
    for lineno, toks in lines:
        if count == n:
            what = (f"statement {toks[0]!r} after the data ('particles N' must be the last "
                    "statement)" if toks[0] in _ARITY else "extra data line")
            raise hdr.fail(f"{what}: 'particles {n}' at line {pline} declares {_lines(n)}, "
                           "this is one more", lineno)
        if toks[0] in _ARITY:
            raise hdr.fail(f"expected data line {count + 1} of {n} {_DATA_HINT}, got statement "
                           f"{toks[0]!r}: 'particles N' must be the last statement", lineno)
        if len(toks) not in (6, 7, 8):
            raise hdr.fail(f"data line {count + 1} of {n}: expected 6, 7 or 8 columns {_DATA_HINT}, "
                           f"got {len(toks)}", lineno)
        if count == data.shape[0]:
            data = np.concatenate([data, np.zeros((min(count, n - count), 8))])
        row = data[count]
        for j, tok in enumerate(toks):
            try:
                row[j] = float(tok)
            except ValueError:
                raise hdr.fail(f"data line {count + 1} of {n}: column '{_COLUMNS[j]}' must be a "
                               f"number, got {tok!r}", lineno) from None
        if len(toks) == 8:
            hdr.omega_column = True
        if len(toks) >= 7 and row[6] not in (0.0, 1.0):
            raise hdr.fail(f"data line {count + 1} of {n}: column 'fixed' must be 0 or 1, "
                           f"got {toks[6]!r}", lineno)
        count += 1
    if count < n:
        raise hdr.fail(f"'particles {n}' at line {pline} expects {_lines(n)}, found {count}",
                       max(lines.last, 1))
    return data


def _lines(n: int) -> str:
    return f"{n} data line" + ("" if n == 1 else "s")


def _particle_line(hdr: _Header, index: int) -> Optional[int]:
    """Line number of the data line of particle ``index`` (error path only: scans the file)."""
    for k, (lineno, _) in enumerate(_DataLines(hdr)):
        if k == index:
            return lineno
    return None


def _decode_error(path: str, raw: bytes, e: UnicodeDecodeError) -> SceneError:
    line = raw.count(b"\n", 0, e.start) + 1
    return SceneError(f"not UTF-8 text: byte 0x{raw[e.start]:02x} cannot be decoded", path, line)


def _read_text(path: str) -> str:
    """The file's text, read once (so a pipe -- /dev/stdin, <(...) -- reads like a
    file): UTF-8, a BOM dropped, newlines universal as open() reads them."""
    with open(path, "rb") as f:
        raw = f.read()
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise _decode_error(path, raw, e) from None
    return text.replace("\r\n", "\n").replace("\r", "\n")


def load_scene(path: PathLike) -> Scene:
    """Read a scene file (format version 1, see the module docstring).

    Returns a validated :class:`Scene` (float64 arrays, ``fixed`` bool) whose
    ``source`` is ``str(path)``.  Raises :class:`SceneError` (``PATH:LINE:
    message``) for every violation, and for an unreadable file (no line).
    The file is read once, so a pipe gives the same messages as a file.
    """
    spath = os.fspath(path)
    hdr = _Header(str(spath))
    try:
        hdr.text = _read_text(spath)
    except OSError as e:
        raise SceneError(f"cannot read scene file: {e.strerror or e}", hdr.path) from None
    with io.StringIO(hdr.text) as f:
        _read_header(f, hdr)
        return _finish(f, hdr)


def _finish(f: TextIO, hdr: _Header) -> Scene:
    v, lines = hdr.values, hdr.lines
    eof = max(hdr.nlines, 1)
    if not lines:
        raise hdr.fail(f"empty scene file: expected 'pycollide {FORMAT_VERSION}' as the first "
                       "statement", eof)
    at = lines.get("particles", eof)  # where the header ended
    index_line: dict[int, Optional[int]] = {}

    def where(topic, index=None):
        if topic == "particle":
            if index not in index_line:
                index_line[index] = _particle_line(hdr, index)
            return hdr.path, index_line[index]
        if topic == "segment":
            return hdr.path, hdr.segment_lines[index] if index is not None else lines.get(topic, at)
        if topic == "steps" and "duration" in lines:
            topic = "duration"
        return hdr.path, lines.get(topic, at)

    # Header ranges first, so errors come in file order: validate() on a particle-less
    # stand-in, with harmless placeholders for what is missing (reported just below).
    head = _header_kwargs(hdr)
    validate(_Shell({**head, **_empty_arrays()}), where)
    if "dt" not in v:
        raise hdr.fail("missing 'dt H' statement (the time step, required before 'particles')", at)
    if "steps" not in v and "duration" not in v:
        raise hdr.fail("missing 'steps N' or 'duration T' statement (exactly one is required, "
                       "before 'particles')", at)
    if "particles" not in v:
        raise hdr.fail("missing 'particles N' statement (required, last, followed by N data "
                       "lines)", eof)
    n = v["particles"]
    if "duration" in v:
        t, dline = v["duration"], lines["duration"]
        if t < 0:
            raise hdr.fail(f"'duration': T must be >= 0, got {t!r}", dline)
        ratio = t / v["dt"]
        if not ratio <= _MAX_STEPS:
            raise hdr.fail(f"'duration': T / dt = {ratio:g} steps is too many (at most "
                           f"{_MAX_STEPS})", dline)
        head["steps"] = round(ratio)

    data = _read_data_fast(f, n)
    if data is not None:
        omega_column = data.shape[1] == 8
    else:
        # (its block has 8 columns whatever the lines had)
        data = _read_data_slow(hdr, n)
        omega_column = hdr.omega_column
    kw = dict(head, positions=data[:, 0:2], velocities=data[:, 2:4], masses=data[:, 4],
              radii=data[:, 5],
              fixed=data[:, 6] == 1.0 if data.shape[1] >= 7 else np.zeros(n, dtype=bool))
    if omega_column:
        kw["angular_velocities"] = np.ascontiguousarray(data[:, 7])
    try:
        return Scene(**kw, source=hdr.path)
    except SceneError as e:
        # Scene() validates without line numbers: redo it pointing at the lines.
        validate(_Shell(kw), where)
        raise SceneError(e.message, hdr.path) from None  # (not reached: same checks)


# --------------------------------------------------------------------------- writing

_CHUNK = 65536  # rows formatted per string operation: bounds memory, keeps speed


def _float_list(values) -> str:
    return " ".join(repr(float(x)) for x in values)


def _header_text(scene: Scene, comment: Optional[str]) -> str:
    out = []
    if comment:
        out += [("# " + c).rstrip() for c in comment.splitlines()]
    out.append(f"pycollide {FORMAT_VERSION}")
    out.append(f"dt {float(scene.dt)!r}")
    out.append(f"steps {int(scene.steps)}")
    out.append(f"integrator {scene.integrator}")
    if scene.gravity is not None:
        out.append(f"gravity {_float_list(scene.gravity)}")
    if scene.contact is not None:
        out.append(f"contact {_float_list(scene.contact)}")
    if scene.walls is not None:
        out.append(f"walls {_float_list(scene.walls)}")
    if scene.periodic is not None:
        out.append(f"periodic {_float_list(scene.periodic)}")
    if scene.friction is not None:
        out.append("friction " + _float_list(_friction_fields(scene)))
    if scene.segments is not None:
        out.extend(f"segment {_float_list(row)}" for row in scene.segments)
    out.append(f"particles {scene.n}")
    with_omega = scene.angular_velocities is not None
    with_fixed = with_omega or bool(np.any(scene.fixed))
    out.append("# x y vx vy mass radius" + (" fixed" if with_fixed else "")
               + (" omega" if with_omega else ""))
    return "\n".join(out) + "\n"


def _write_data(scene: Scene, f: TextIO) -> None:
    """Data lines, formatted a chunk of rows at a time by one ``%`` operation (C speed).

    ``%r`` is the shortest repr that reads back to the same double.  A column whose
    values are bitwise identical (typical for mass and radius) is formatted once and
    baked into the row template.
    """
    n = scene.n
    columns = [scene.positions[:, 0], scene.positions[:, 1], scene.velocities[:, 0],
               scene.velocities[:, 1], scene.masses, scene.radii]
    fmts = ["%r"] * 6
    if np.any(scene.fixed) or scene.angular_velocities is not None:
        columns.append(scene.fixed.astype(np.float64))
        fmts.append("%d")
    if scene.angular_velocities is not None:
        columns.append(scene.angular_velocities)
        fmts.append("%r")
    template, varying = [], []
    for col, fmt in zip(columns, fmts):
        bits = col.view(np.int64) if col.dtype == np.float64 else col
        if n and np.all(bits == bits[0]):
            template.append((repr(float(col[0])) if fmt == "%r" else "%d" % col[0]).replace("%", "%%"))
        else:
            template.append(fmt)
            varying.append(col)
    row = " ".join(template) + "\n"
    if not varying:
        f.write(row.replace("%%", "%") * n)
        return
    block = np.column_stack(varying)
    for start in range(0, n, _CHUNK):
        part = block[start:start + _CHUNK]
        f.write((row * part.shape[0]) % tuple(part.ravel().tolist()))


def _friction_fields(scene) -> list:
    """The numbers of the ``friction MU [KT [CT]]`` line of ``scene``.  A damping CT
    with the default KT (``Friction(mu, None, CT)``, which the API allows) has no line of
    its own: KT comes before CT.  It is written with KT = 2K/7 when that is every
    contact's default (no wall or segment of another K), else ValueError: an explicit KT
    would change the walls' or segments' tangential stiffness."""
    fr = scene.friction
    mu, kt, ct = fr
    if kt is None and ct is not None:
        # the defaults as the engine resolves them (Friction.resolved, segment_stiffnesses)
        walls = scene.walls
        _, kt, _, wall_kt = fr.resolved(scene.contact, None if walls is None else walls.stiffness)
        others = ([] if walls is None else [wall_kt]) + (
            [] if scene.segments is None else fr.segment_stiffnesses(scene.segments).tolist())
        if any(o != kt for o in others):
            raise ValueError(
                "write_scene: friction with a damping CT but the default KT (2/7 of each "
                "body's own K: pairs, walls and segments differ here) has no scene-file line; "
                "give Friction a tangential_stiffness")
    return [v for v in (mu, kt, ct) if v is not None]


def format_scene(scene: Scene, comment: Optional[str] = None) -> str:
    """The scene file text (what :func:`write_scene` writes), as one string."""
    buf = io.StringIO()
    write_scene(scene, buf, comment=comment)
    return buf.getvalue()


def write_scene(scene: Scene, path: Union[PathLike, TextIO], comment: Optional[str] = None) -> None:
    """Write ``scene`` so that :func:`load_scene` reads it back bitwise identical.

    ``path`` is a file name, or an open text stream (e.g. ``sys.stdout``).  To a
    file name the write is atomic: a temporary file in the same directory is
    written, flushed, fsync'ed and renamed over ``path`` (an existing file is
    replaced), so a failure leaves either the old file or nothing, never half a
    scene.  ``comment`` (may span lines) goes at the top as ``#`` lines.

    Floats are written with ``repr`` (shortest round-trip form), the step count as
    ``steps`` (never ``duration``); absent optional statements are omitted; the
    ``fixed`` column is written only when some particle is fixed.
    """
    if hasattr(path, "write"):
        path.write(_header_text(scene, comment))
        _write_data(scene, path)
        return
    target = os.fspath(path)
    d, name = os.path.split(os.path.abspath(target))
    tmp = os.path.join(d, f".{name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    # os.open with 0o666 lets the umask decide the final permissions, as for open().
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(_header_text(scene, comment))
            _write_data(scene, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
