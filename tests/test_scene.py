"""Scene file format (docs/format.md §1): every rejection, with its line number, and exact round trips.

Run: PYTHONPATH=. python -m pytest tests/test_scene.py -q
``BAD_SCENES`` is also used by test_cli_rejections.py.
"""
import io
import math
import os

import numpy as np
import pytest

import pycollide as pc
from pycollide.io import scenefile
from pycollide.scene import SceneError

# --------------------------------------------------------------------------- bad files

# Each case: (id, file text, expected line, words that must appear in the message).
# ``H`` is a valid header up to (excluding) the ``particles`` statement.
H = "pycollide 1\ndt 1e-3\nsteps 10\n"   # lines 1-3
P1 = "particles 1\n0 0 0 0 1 0.5\n"       # valid one-particle block
BOX = "periodic 0 0 10 10\n"

BAD_SCENES = [
    # format version / first statement / empty
    ("empty-file", "", 1, ["empty", "pycollide 1"]),
    ("only-comments", "# nothing\n\n# here\n", 3, ["empty", "pycollide 1"]),
    ("no-version", "dt 1e-3\nsteps 10\n" + P1, 1, ["first statement", "pycollide 1", "'dt'"]),
    ("wrong-version", "pycollide 2\ndt 1e-3\nsteps 10\n" + P1, 1, ["version 2", "pycollide 1"]),
    ("version-not-integer", "pycollide 1.0\ndt 1\nsteps 1\n" + P1, 1, ["integer", "'1.0'"]),
    ("version-arity", "pycollide\ndt 1\nsteps 1\n" + P1, 1, ["'pycollide' takes 1", "got 0"]),
    ("duplicate-version", H + "pycollide 1\n" + P1, 4, ["duplicate", "'pycollide'", "line 1"]),
    # unknown keywords
    ("unknown-keyword", H + "frobnicate 3\n" + P1, 4, ["unknown statement", "'frobnicate'"]),
    ("upper-case-keyword", "pycollide 1\nDT 1e-3\nsteps 10\n" + P1, 2, ["unknown", "'DT'", "lower case"]),
    ("data-before-particles", H + "0 0 0 0 1 0.5\n" + P1, 4, ["unknown", "particles N"]),
    # arity
    ("dt-arity", "pycollide 1\ndt\nsteps 10\n" + P1, 2, ["'dt' takes 1", "got 0"]),
    ("dt-arity-2", "pycollide 1\ndt 1 2\nsteps 10\n" + P1, 2, ["'dt' takes 1", "got 2"]),
    ("steps-arity", "pycollide 1\ndt 1\nsteps\n" + P1, 3, ["'steps' takes 1"]),
    ("gravity-arity", H + "gravity 0\n" + P1, 4, ["'gravity' takes 2", "GX GY", "got 1"]),
    ("contact-arity-0", H + "contact\n" + P1, 4, ["'contact' takes 1 to 3", "K [C [H]]"]),
    ("contact-arity-4", H + "contact 1 2 3 4\n" + P1, 4, ["'contact' takes 1 to 3", "got 4"]),
    ("walls-arity", H + "walls 0 0 10 10\n" + P1, 4, ["'walls' takes 5", "XMIN YMIN XMAX YMAX K"]),
    ("periodic-arity", H + "periodic 0 0 10\n" + P1, 4, ["'periodic' takes 4"]),
    ("integrator-arity", H + "integrator\n" + P1, 4, ["'integrator' takes 1"]),
    ("particles-arity", H + "particles\n", 4, ["'particles' takes 1"]),
    # bad numbers
    ("dt-not-number", "pycollide 1\ndt fast\nsteps 10\n" + P1, 2, ["'dt'", "number", "'fast'"]),
    ("gravity-not-number", H + "gravity 0 down\n" + P1, 4, ["'gravity'", "GY", "number", "'down'"]),
    ("steps-float", "pycollide 1\ndt 1\nsteps 10.0\n" + P1, 3, ["'steps'", "integer", "'10.0'"]),
    ("steps-exp", "pycollide 1\ndt 1\nsteps 1e3\n" + P1, 3, ["'steps'", "integer", "'1e3'"]),
    ("steps-negative", "pycollide 1\ndt 1\nsteps -5\n" + P1, 3, ["steps", ">= 0", "-5"]),
    ("particles-float", H + "particles 1.5\n0 0 0 0 1 1\n", 4, ["'particles'", "integer"]),
    ("particles-negative", H + "particles -1\n", 4, ["'particles'", ">= 0"]),
    ("data-not-number", H + "particles 2\n0 0 0 0 1 0.5\n3 0 0 zero 1 0.5\n", 6,
     ["data line 2 of 2", "'vy'", "number", "'zero'"]),
    ("data-comma", H + "particles 1\n0, 0, 0, 0, 1, 0.5\n", 5, ["'x'", "number", "'0,'"]),
    # NaN / inf / ranges
    ("dt-zero", "pycollide 1\ndt 0\nsteps 10\n" + P1, 2, ["dt", "> 0"]),
    ("dt-negative", "pycollide 1\ndt -1e-3\nsteps 10\n" + P1, 2, ["dt", "> 0"]),
    ("dt-nan", "pycollide 1\ndt nan\nsteps 10\n" + P1, 2, ["dt", "finite"]),
    ("dt-inf", "pycollide 1\ndt inf\nsteps 10\n" + P1, 2, ["dt", "finite"]),
    ("gravity-inf", H + "gravity 0 -inf\n" + P1, 4, ["gravity", "finite"]),
    ("contact-k-zero", H + "contact 0\n" + P1, 4, ["stiffness", "> 0"]),
    ("contact-k-nan", H + "contact nan\n" + P1, 4, ["stiffness", "finite"]),
    ("contact-c-negative", H + "contact 1e3 -1\n" + P1, 4, ["damping", ">= 0"]),
    ("contact-h-inf", H + "contact 1e3 0 inf\n" + P1, 4, ["thickness", "finite"]),
    ("walls-k-inf", H + "walls 0 0 10 10 inf\n" + P1, 4, ["wall stiffness", "finite"]),
    ("walls-k-zero", H + "walls 0 0 10 10 0\n" + P1, 4, ["wall stiffness", "> 0"]),
    ("walls-nan-bound", H + "walls nan 0 10 10 1e3\n" + P1, 4, ["walls bounds", "-inf/inf"]),
    ("walls-inward-inf", H + "walls inf 0 10 10 1e3\n" + P1, 4, ["walls bounds", "-inf/inf"]),
    ("periodic-inf", H + "periodic 0 0 inf 10\n" + P1, 4, ["periodic", "finite"]),
    ("duration-nan", "pycollide 1\ndt 1\nduration nan\n" + P1, 3, ["'duration'", "finite"]),
    ("duration-negative", "pycollide 1\ndt 1\nduration -1\n" + P1, 3, ["'duration'", ">= 0"]),
    ("duration-too-many-steps", "pycollide 1\ndt 1e-300\nduration 1e300\n" + P1, 3,
     ["'duration'", "too many"]),
    ("data-nan", H + "particles 2\n0 0 0 0 1 0.5\n3 0 nan 0 1 0.5\n", 6,
     ["particle 1", "velocity", "finite"]),
    ("data-inf", H + "particles 2\n0 0 0 0 1 0.5 # a\n\n3 inf 0 0 1 0.5\n", 7,
     ["particle 1", "position", "finite"]),
    ("data-overflow", H + "particles 1\n0 0 0 0 1e400 0.5\n", 5, ["particle 0", "mass", "finite"]),
    ("mass-zero", H + "particles 2\n0 0 0 0 1 0.5\n3 0 0 0 0 0.5\n", 6, ["particle 1: mass must be > 0, got 0.0"]),
    ("mass-negative", H + "particles 1\n0 0 0 0 -1 0.5\n", 5, ["particle 0", "mass", "> 0"]),
    ("radius-zero", H + "particles 1\n0 0 0 0 1 0\n", 5, ["particle 0", "radius", "> 0"]),
    ("fixed-two", H + "particles 2\n0 0 0 0 1 0.5 1\n3 0 0 0 1 0.5 2\n", 6,
     ["data line 2 of 2", "'fixed'", "0 or 1", "'2'"]),
    ("fixed-word", H + "particles 1\n0 0 0 0 1 0.5 yes\n", 5, ["'fixed'", "number", "'yes'"]),
    ("fixed-half", H + "particles 1\n0 0 0 0 1 0.5 0.5\n", 5, ["'fixed'", "0 or 1"]),
    ("fixed-nan", H + "particles 1\n0 0 0 0 1 0.5 nan\n", 5, ["'fixed'", "0 or 1"]),
    # statements: duplicates, exclusive, missing
    ("duplicate-dt", "pycollide 1\ndt 1e-3\nsteps 10\n# c\ndt 2e-3\n" + P1, 5,
     ["duplicate", "'dt'", "line 2"]),
    ("duplicate-gravity", H + "gravity 0 -1\ngravity 0 -2\n" + P1, 5, ["duplicate", "line 4"]),
    ("steps-and-duration", H + "duration 1\n" + P1, 4, ["both 'steps' and 'duration'", "line 3"]),
    ("duration-and-steps", "pycollide 1\ndt 1\nduration 1\nsteps 10\n" + P1, 4,
     ["both", "line 3", "exactly one"]),
    ("walls-and-periodic", H + "walls 0 0 10 10 1e3\nperiodic 0 0 10 10\n" + P1, 5,
     ["'walls' and 'periodic' exclude", "'walls' at line 4"]),
    ("periodic-and-walls", H + BOX + "walls 0 0 10 10 1e3\n" + P1, 5,
     ["exclude each other", "'periodic' at line 4"]),
    ("missing-dt", "pycollide 1\nsteps 10\n" + P1, 3, ["missing", "'dt H'"]),
    ("missing-steps", "pycollide 1\ndt 1\n# x\n" + P1, 4, ["missing", "'steps N' or 'duration T'"]),
    ("missing-particles", H + "gravity 0 -1\n\n", 5, ["missing", "'particles N'"]),
    ("missing-particles-no-newline", H + "gravity 0 -1", 4, ["missing", "'particles N'"]),
    ("missing-all-but-version", "pycollide 1\n", 1, ["missing", "'dt H'"]),
    ("unknown-integrator", H + "integrator rk4\n" + P1, 4, ["unknown integrator", "'rk4'",
                                                           "velocity-verlet"]),
    ("integrator-case", H + "integrator Velocity-Verlet\n" + P1, 4, ["unknown integrator"]),
    # data lines: count, arity, extras
    ("data-missing", H + "particles 3\n0 0 0 0 1 0.5\n# c\n2 0 0 0 1 0.5\n", 7,
     ["'particles 3' at line 4", "expects 3 data lines", "found 2"]),
    ("data-missing-all", H + "particles 2\n", 4, ["expects 2", "found 0"]),
    ("data-missing-huge-n", H + "particles 1000000000000\n0 0 0 0 1 0.5\n", 5,
     ["expects 1000000000000 data lines", "found 1"]),
    ("data-extra", H + "particles 1\n0 0 0 0 1 0.5\n\n2 0 0 0 1 0.5\n3 0 0 0 1 0.5\n", 7,
     ["extra data line", "'particles 1' at line 4", "declares 1 data line,"]),
    ("data-extra-n0", H + "particles 0\n# c\n0 0 0 0 1 0.5\n", 6, ["extra data line", "'particles 0'", "0 data lines"]),
    ("statement-after-particles", H + "particles 1\n0 0 0 0 1 0.5\ngravity 0 -1\n", 6,
     ["statement 'gravity' after the data", "last statement"]),
    ("statement-in-data", H + "particles 2\n0 0 0 0 1 0.5\ngravity 0 -1\n", 6,
     ["data line 2 of 2", "statement 'gravity'", "last statement"]),
    ("data-5-columns", H + "particles 2\n0 0 0 0 1 0.5\n3 0 0 0 1\n", 6,
     ["data line 2 of 2", "6, 7 or 8 columns", "got 5"]),
    ("data-9-columns", H + "particles 1\n0 0 0 0 1 0.5 0 9 1\n", 5, ["6, 7 or 8 columns", "got 9"]),
    # friction (docs/format.md section 7)
    ("friction-arity-0", H + "contact 1e3\nfriction\n" + P1, 5, ["'friction' takes 1 to 3",
                                                                 "MU [KT [CT]]"]),
    ("friction-arity-4", H + "contact 1e3\nfriction 1 2 3 4\n" + P1, 5, ["'friction'", "got 4"]),
    ("friction-not-number", H + "contact 1e3\nfriction lots\n" + P1, 5, ["'friction'", "MU",
                                                                         "'lots'"]),
    ("friction-mu-negative", H + "contact 1e3\nfriction -0.1\n" + P1, 5, ["friction MU", ">= 0"]),
    ("friction-kt-negative", H + "contact 1e3\nfriction 0.5 -1\n" + P1, 5, ["friction KT", ">= 0"]),
    ("friction-ct-inf", H + "contact 1e3\nfriction 0.5 1 inf\n" + P1, 5, ["friction CT", "finite"]),
    ("friction-without-contact", H + "friction 0.5\n" + P1, 4, ["'friction' needs 'contact'"]),
    ("friction-implicit", H + "integrator implicit-euler\ncontact 1e3\nfriction 0.5\n" + P1, 6,
     ["implicit-euler", "velocity-verlet"]),
    ("friction-duplicate", H + "contact 1e3\nfriction 0.5\nfriction 0.5\n" + P1, 6,
     ["duplicate", "'friction'"]),
    ("omega-not-number", H + "particles 1\n0 0 0 0 1 0.5 0 fast\n", 5, ["'omega'", "'fast'"]),
    ("omega-not-finite", H + "particles 2\n0 0 0 0 1 0.5\n3 0 0 0 1 0.5 0 nan\n", 6,
     ["particle 1", "angular velocity", "finite"]),
    # boxes
    ("walls-zero-width", H + "walls 0 0 0 10 1e3\n" + P1, 4, ["walls box", "XMIN < XMAX"]),
    ("walls-inverted", H + "walls 0 10 10 0 1e3\n" + P1, 4, ["walls box", "YMIN < YMAX"]),
    ("periodic-zero-size", H + "periodic 0 0 10 0\n" + P1, 4, ["periodic box", "YMIN < YMAX"]),
    ("outside-walls", H + "walls 0 0 10 10 1e3\nparticles 3\n1 1 0 0 1 0.5\n2 2 0 0 1 0.5\n"
     "11 2 0 0 1 0.5\n", 8, ["particle 2", "outside the walled box"]),
    ("outside-floor", H + "walls -inf 0 inf inf 1e3\nparticles 1\n0 -0.1 0 0 1 0.5\n", 6,
     ["particle 0", "outside the walled box"]),
    ("outside-periodic", H + BOX + "particles 2\n1 1 0 0 1 0.5\n# comment\n10 5 0 0 1 0.5\n", 8,
     ["particle 1", "outside the periodic box", "[0.0, 10.0)"]),
    ("outside-periodic-negative", H + BOX + "particles 1\n5 -1e-9 0 0 1 0.5\n", 6,
     ["particle 0", "outside the periodic box"]),
    ("periodic-too-narrow", H + "periodic 0 0 10 3.9\n" + "particles 1\n1 1 0 0 1 1\n", 4,
     ["narrower than twice", "2*r_max + H"]),
    ("periodic-too-narrow-thickness", H + "contact 1e3 0 0.5\nperiodic 0 0 10 8.9\n"
     "particles 1\n1 1 0 0 1 2\n", 5, ["narrower", "4.5"]),
]


def write_text(tmp_path, text, name="scene.txt"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


@pytest.mark.parametrize("text,line,words", [c[1:] for c in BAD_SCENES],
                         ids=[c[0] for c in BAD_SCENES])
def test_rejected_with_line(tmp_path, text, line, words):
    path = write_text(tmp_path, text)
    with pytest.raises(SceneError) as info:
        pc.load_scene(path)
    err = info.value
    msg = str(err)
    assert msg.startswith(f"{path}:{line}: "), msg
    assert (err.path, err.line) == (path, line)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_case_ids_unique():
    ids = [c[0] for c in BAD_SCENES]
    assert len(ids) == len(set(ids))


def test_missing_file(tmp_path):
    path = str(tmp_path / "nope.txt")
    with pytest.raises(SceneError) as info:
        pc.load_scene(path)
    assert str(info.value) == f"{path}: cannot read scene file: No such file or directory"
    assert info.value.line is None


def test_directory_is_unreadable(tmp_path):
    with pytest.raises(SceneError) as info:
        pc.load_scene(tmp_path)
    assert str(info.value).startswith(f"{tmp_path}: cannot read scene file")


@pytest.mark.parametrize("where", ["header", "data"])
def test_not_utf8_points_at_line(tmp_path, where):
    lines = [b"pycollide 1", b"dt 1", b"steps 1", b"particles 2", b"0 0 0 0 1 0.5",
             b"2 0 0 0 1 0.5"]
    bad = 2 if where == "header" else 6
    lines[bad - 1] += b" # caf\xe9"
    path = tmp_path / "latin1.txt"
    path.write_bytes(b"\n".join(lines) + b"\n")
    with pytest.raises(SceneError) as info:
        pc.load_scene(path)
    assert str(info.value).startswith(f"{path}:{bad}: not UTF-8")


def test_errors_in_file_order(tmp_path):
    # a bad dt (line 2) is reported before a bad data line (line 5)
    path = write_text(tmp_path, "pycollide 1\ndt -1\nsteps 1\nparticles 1\n0 0 0 0 x 1\n")
    with pytest.raises(SceneError, match=r":2: dt must be finite and > 0"):
        pc.load_scene(path)


def test_particle_error_line_on_large_file(tmp_path):
    # the fast path finds the bad radius; the line is found by scanning the file
    n = 2000
    rows = ["%d 0 0 0 1 0.25" % i for i in range(n)]
    rows[1234] = "1234 0 0 0 1 -0.25  # bad"
    text = "pycollide 1\ndt 1\nsteps 1\n# c\nparticles %d\n" % n + "\n# gap\n".join(rows) + "\n"
    path = write_text(tmp_path, text)
    with pytest.raises(SceneError) as info:
        pc.load_scene(path)
    assert info.value.line == 5 + 1 + 2 * 1234
    assert "particle 1234: radius must be > 0" in str(info.value)


# --------------------------------------------------------------------------- valid files

def test_full_example(tmp_path):
    text = """\ufeff# a scene
pycollide 1   # version
dt 1e-3
duration 0.5005        # -> round(500.5) = 500 (banker's) steps
integrator implicit-euler
gravity 0 -9.81
contact 1e4 2.5 0.01
walls -inf 0 inf 10 1_000
particles 4
# x y vx vy mass radius [fixed]
0 1 0.5 0 1 0.5
\t1.5\t1.0   -0.5 0 2 0.25 1     # tabs, a fixed disc, a trailing comment

3 1 0 0 1_0 0.5 0.0
-7e2 2 0 0 1 0.5 1e0
"""
    s = pc.load_scene(write_text(tmp_path, text))
    assert s.dt == 1e-3 and s.steps == round(0.5005 / 1e-3) == 500
    assert s.integrator == "implicit-euler"
    assert s.gravity == (0.0, -9.81)
    assert s.contact == pc.Contact(1e4, 2.5, 0.01)
    assert s.walls == pc.Walls(-math.inf, 0.0, math.inf, 10.0, 1000.0)
    assert s.periodic is None
    np.testing.assert_array_equal(s.positions, [[0, 1], [1.5, 1], [3, 1], [-700, 2]])
    np.testing.assert_array_equal(s.velocities, [[0.5, 0], [-0.5, 0], [0, 0], [0, 0]])
    np.testing.assert_array_equal(s.masses, [1, 2, 10, 1])
    np.testing.assert_array_equal(s.radii, [0.5, 0.25, 0.5, 0.5])
    assert s.fixed.tolist() == [False, True, False, True]
    assert s.source == str(tmp_path / "scene.txt")


def test_defaults(tmp_path):
    s = pc.load_scene(write_text(tmp_path, "pycollide 1\ndt 0.1\nsteps 0\nparticles 0\n"))
    assert (s.n, s.steps, s.integrator) == (0, 0, "symplectic-euler")
    assert s.gravity is s.contact is s.walls is s.periodic is None
    assert s.positions.shape == (0, 2) and s.fixed.dtype == bool


def test_crlf_and_no_final_newline(tmp_path):
    path = tmp_path / "crlf.txt"
    path.write_bytes(b"pycollide 1\r\ndt 0.5\r\nsteps 3\r\nparticles 2\r\n0 0 0 0 1 1\r\n3 0 0 0 1 1")
    s = pc.load_scene(path)
    assert s.n == 2 and s.positions[1, 0] == 3.0


def test_crlf_error_lines(tmp_path):
    path = tmp_path / "crlf.txt"
    path.write_bytes(b"pycollide 1\r\ndt 0.5\r\nsteps 3\r\nparticles 2\r\n0 0 0 0 1 1\r\n3 0 0 0 -1 1")
    with pytest.raises(SceneError, match=r"crlf.txt:6: particle 1: mass must be > 0"):
        pc.load_scene(path)


def test_duration_rounds(tmp_path):
    s = pc.load_scene(write_text(tmp_path, "pycollide 1\ndt 0.3\nduration 1\nparticles 0\n"))
    assert s.steps == 3


def test_big_step_count_literal(tmp_path):
    s = pc.load_scene(write_text(tmp_path, "pycollide 1\ndt 1\nsteps 1_000_000\nparticles 0\n"))
    assert s.steps == 10**6


# --------------------------------------------------------------------------- fast vs slow path

def slow_load(path, monkeypatch):
    """load_scene with the numpy fast path disabled (the per-line parser does everything)."""
    with monkeypatch.context() as m:
        m.setattr(scenefile, "_read_data_fast", lambda f, n: None)
        return pc.load_scene(path)


def assert_same_scene(a, b):
    for name in ("positions", "velocities", "masses", "radii", "fixed"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert x.tobytes() == y.tobytes(), name   # bitwise: -0.0, subnormals, ...
    assert repr(a.dt) == repr(b.dt) and a.steps == b.steps and a.integrator == b.integrator
    for name in ("gravity", "contact", "walls", "periodic", "friction"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            assert [repr(v) for v in x] == [repr(v) for v in y], name
    x, y = a.angular_velocities, b.angular_velocities
    assert (x is None) == (y is None)
    if x is not None:
        assert x.tobytes() == y.tobytes()


UNUSUAL = {
    "mixed-columns": "0 0 0 0 1 0.5\n1 0 0 0 1 0.5 1\n2 0 0 0 1 0.5\n",
    "underscores": "1_000 0 0 0 1 0.5\n0 0 0 0 1_0.5 0.5\n",
    "unicode-digits": "\u0661 0 0 0 1 0.5\n",
    "comments-and-blanks": "\n0 0 0 0 1 0.5 # one\n# two\n\n  1 0 0 0 1 0.5#three\n\n",
    "fixed-as-float": "0 0 0 0 1 0.5 1.0\n1 0 0 0 1 0.5 0e0\n",
    "omega-column-on-some-lines": "0 0 0 0 1 0.5 0 -2.5\n1 0 0 0 1 0.5\n2 0 0 0 1 0.5 1\n",
}


@pytest.mark.parametrize("name", list(UNUSUAL))
def test_slow_path_accepts_unusual_input(tmp_path, monkeypatch, name):
    block = UNUSUAL[name]
    n = sum(1 for ln in block.splitlines() if ln.split("#")[0].strip())
    path = write_text(tmp_path, f"pycollide 1\ndt 1\nsteps 1\nparticles {n}\n" + block)
    assert_same_scene(pc.load_scene(path), slow_load(path, monkeypatch))
    s = pc.load_scene(path)
    assert s.n == n
    if name == "underscores":
        assert s.positions[0, 0] == 1000.0 and s.masses[1] == 10.5


@pytest.mark.parametrize("seed", range(4))
def test_fast_and_slow_paths_agree(tmp_path, monkeypatch, seed):
    scene = random_scene(seed, ("plain", "fixed", "walls", "periodic")[seed])
    path = str(tmp_path / "s.txt")
    pc.write_scene(scene, path)
    # the written file takes the fast path ...
    hdr = scenefile._Header(path)
    with open(path) as f:
        scenefile._read_header(f, hdr)
        fast = scenefile._read_data_fast(f, scene.n)
    assert fast is not None
    slow = scenefile._read_data_slow(hdr, scene.n)
    assert fast.tobytes() == slow[:, :fast.shape[1]].tobytes()
    if fast.shape[1] == 6:
        assert not slow[:, 6].any()
    # ... and both give the same scene
    assert_same_scene(pc.load_scene(path), slow_load(path, monkeypatch))


@pytest.mark.parametrize("case", [c for c in BAD_SCENES if "particles" in c[1]], ids=lambda c: c[0])
def test_slow_path_gives_same_errors(tmp_path, monkeypatch, case):
    _, text, line, words = case
    path = write_text(tmp_path, text)
    with pytest.raises(SceneError) as fast:
        pc.load_scene(path)
    with pytest.raises(SceneError) as slow:
        slow_load(path, monkeypatch)
    assert str(fast.value) == str(slow.value)


# --------------------------------------------------------------------------- writing

def random_scene(seed, kind):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 300))

    def weird(shape):
        # every exponent, both signs, and the awkward values
        v = rng.normal(size=shape) * 10.0 ** rng.uniform(-300, 300, size=shape)
        flat = v.reshape(-1)
        flat[: min(4, flat.size)] = [-0.0, 5e-324, 0.1, 1 / 3][: min(4, flat.size)]
        return v

    def positive(shape):
        return np.abs(weird(shape)) + 5e-324

    kw = dict(dt=float(rng.uniform(1e-6, 1e-2)), steps=int(rng.integers(0, 10**9)),
              integrator=str(rng.choice(pc.INTEGRATORS)), masses=positive(n))
    if kind == "plain":
        kw.update(positions=weird((n, 2)), velocities=weird((n, 2)), radii=positive(n))
    else:
        kw.update(velocities=rng.normal(size=(n, 2)) / 3, radii=rng.uniform(0.01, 0.5, n),
                  gravity=(float(rng.normal()), -9.81), contact=pc.Contact(
                      float(rng.uniform(1, 1e6)), float(rng.uniform(0, 10)), float(rng.uniform(0, 0.1))))
    if kind == "fixed":
        kw.update(positions=rng.normal(size=(n, 2)) * 1e3, fixed=rng.random(n) < 0.3)
    if kind == "walls":
        kw.update(positions=rng.uniform(-5, 5, size=(n, 2)),
                  walls=pc.Walls(-math.inf, -5.0, math.inf, math.inf, float(rng.uniform(1, 1e5))),
                  fixed=np.arange(n) == 0)
    if kind == "periodic":
        lo = rng.uniform(-100, 0, 2)
        side = rng.uniform(3, 20, 2)
        kw.update(positions=lo + rng.random((n, 2)) * side,
                  periodic=pc.Box(float(lo[0]), float(lo[1]), float(lo[0] + side[0]),
                                  float(lo[1] + side[1])))
    return pc.Scene(**kw)


KINDS = ["plain", "fixed", "walls", "periodic"]


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("kind", KINDS)
def test_round_trip_bitwise(tmp_path, kind, seed):
    scene = random_scene(seed, kind)
    path = str(tmp_path / "rt.txt")
    pc.write_scene(scene, path, comment="round trip\nsecond line")
    back = pc.load_scene(path)
    assert_same_scene(scene, back)
    # writing the loaded scene gives the same text
    assert scenefile.format_scene(back, comment="round trip\nsecond line") == open(path).read()


def test_written_file_layout():
    s = pc.Scene(positions=[[0, 0], [2, 0]], velocities=[[1, 0], [-1, 0]], masses=[1, 1],
                 radii=[0.5, 0.5], dt=1e-3, steps=10)
    text = scenefile.format_scene(s, comment="hello")
    lines = text.splitlines()
    assert lines[:6] == ["# hello", "pycollide 1", "dt 0.001", "steps 10",
                         "integrator symplectic-euler", "particles 2"]
    assert lines[-2:] == ["0.0 0.0 1.0 0.0 1.0 0.5", "2.0 0.0 -1.0 0.0 1.0 0.5"]
    assert not any(w in text for w in ("gravity", "contact", "walls", "periodic", "duration"))
    fixed = scenefile.format_scene(s.replace(fixed=[False, True]))
    assert fixed.splitlines()[-2:] == ["0.0 0.0 1.0 0.0 1.0 0.5 0", "2.0 0.0 -1.0 0.0 1.0 0.5 1"]


def test_write_to_stream():
    s = pc.Scene(positions=[[0, 0]], velocities=[[0, 0]], masses=[1], radii=[1], dt=1, steps=1)
    buf = io.StringIO()
    pc.write_scene(s, buf)
    assert buf.getvalue() == scenefile.format_scene(s)


def test_failed_write_leaves_nothing(tmp_path, monkeypatch):
    s = random_scene(0, "plain")
    target = tmp_path / "out.txt"

    def boom(scene, f):
        f.write("1 2 3\n")
        raise RuntimeError("disk full")

    monkeypatch.setattr(scenefile, "_write_data", boom)
    with pytest.raises(RuntimeError):
        pc.write_scene(s, target)
    assert os.listdir(tmp_path) == []
    target.write_text("old")
    with pytest.raises(RuntimeError):
        pc.write_scene(s, target)
    assert os.listdir(tmp_path) == ["out.txt"] and target.read_text() == "old"


def test_write_replaces_existing(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    s = random_scene(1, "walls")
    pc.write_scene(s, target)
    assert_same_scene(s, pc.load_scene(target))
    assert os.listdir(tmp_path) == ["out.txt"]


def test_large_scene_round_trip(tmp_path):
    # 1e5 particles: correctness only (1e6 timings are in the scenefile docstring)
    rng = np.random.default_rng(7)
    n = 100_000
    s = pc.Scene(positions=rng.uniform(0, 1000, (n, 2)), velocities=rng.normal(size=(n, 2)),
                 masses=rng.uniform(0.5, 2, n), radii=rng.uniform(0.1, 0.5, n),
                 fixed=rng.random(n) < 0.01, dt=1e-3, steps=100, contact=pc.Contact(1e3),
                 periodic=pc.Box(0, 0, 1000, 1000))
    path = tmp_path / "big.txt"
    pc.write_scene(s, path)
    assert_same_scene(s, pc.load_scene(path))


def test_slow_path_on_many_lines(tmp_path, monkeypatch):
    # more lines than the slow parser's first block (it grows as lines arrive)
    rng = np.random.default_rng(3)
    n = 10_000
    s = pc.Scene(positions=rng.normal(size=(n, 2)), velocities=rng.normal(size=(n, 2)),
                 masses=rng.uniform(1, 2, n), radii=rng.uniform(0.1, 1, n), dt=1, steps=1,
                 fixed=rng.random(n) < 0.5)
    path = tmp_path / "many.txt"
    pc.write_scene(s, path)
    assert_same_scene(s, slow_load(path, monkeypatch))
