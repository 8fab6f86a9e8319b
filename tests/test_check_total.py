"""``check`` is total (issue 19): random legal scenes with extreme values, run in-process
through the command line's own ``main``; every one ends with exit 0, 1 or 2, one
error line at most and no traceback, in seconds.

The scenes come from a seeded generator (reproducible: a failing case prints its
seed and its file).  DEFAULT_CASES run in the default suite, SLOW_CASES under
``-m slow``.
"""
import contextlib
import faulthandler
import io
import json
import math
import time

import numpy as np
import pytest

from pycollide.cli import main

DEFAULT_CASES = 1000
SLOW_CASES = 5000
CASE_DEADLINE_S = 10.0           # a case that takes longer is a hang

#: the widest r_max / r_min a scene gets.  check finds the touching pairs of a small
#: scene (n <= DIRECT_PAIRS_N) with a wide size range without the hash, so the full
#: float64 range is cheap here; the hash itself is another issue's.
RADIUS_RATIO_RANGE = 1e308

# magnitudes a field is drawn from: subnormals, the edges of the normal range, the
# squares' overflow points, ordinary values
EXTREMES = (5e-324, 1e-320, 2.2250738585072014e-308, 1e-300, 1e-160, 1e-154, 1e-20, 1e-9,
            1e-4, 0.5, 1.0, 3.0, 1e3, 1e9, 1e20, 1e154, 1e160, 1e300, 1e307, 1.7e308,
            1.7976931348623157e308)
INTEGRATORS = ("explicit-euler", "symplectic-euler", "velocity-verlet", "implicit-euler")
STEPS = (0, 1, 10, 100, 1000, 10 ** 6, 2 ** 53 + 1, 2 ** 62, 2 ** 63 - 1)


def _magnitude(rng) -> float:
    """A positive float: an extreme value, or log-uniform over the whole range."""
    if rng.random() < 0.6:
        return float(rng.choice(EXTREMES))
    return float(10.0 ** rng.uniform(-323, 308))


def _signed(rng, zero=0.2) -> float:
    if rng.random() < zero:
        return 0.0
    return _magnitude(rng) * (1 if rng.random() < 0.5 else -1)


def _between(rng, lo: float, hi: float) -> float:
    """A float in [lo, hi] without forming hi - lo (which may overflow)."""
    u = rng.random()
    v = lo * (1.0 - u) + hi * u
    return min(max(v, lo), hi)


def random_scene(seed: int) -> str:
    """A scene file's text: 1 to 6 discs, extreme values in every field, sometimes
    with friction, segment walls and initial angular velocities (section 7)."""
    rng = np.random.default_rng(seed)
    lines = ["pycollide 1", f"dt {_magnitude(rng)!r}",
             f"steps {int(rng.choice(STEPS))}", f"integrator {rng.choice(INTEGRATORS)}"]
    if rng.random() < 0.5:
        lines.append(f"gravity {_signed(rng)!r} {_signed(rng)!r}")
    has_contact = rng.random() < 0.8
    if has_contact:
        lines.append(f"contact {_magnitude(rng)!r} "
                     f"{(0.0 if rng.random() < 0.4 else _magnitude(rng))!r} "
                     f"{(0.0 if rng.random() < 0.6 else _magnitude(rng))!r}")
    n = int(rng.integers(1, 7))
    r0 = _magnitude(rng)
    ratio = min(RADIUS_RATIO_RANGE, _magnitude(rng)) if rng.random() < 0.5 else 1.0
    radii = [min(r0 * ratio ** rng.random(), 1.7976931348623157e308) for _ in range(n)]
    space = rng.choice(("open", "walls", "periodic"))
    if space == "open":
        lo = [-_magnitude(rng), -_magnitude(rng)]
        hi = [_magnitude(rng), _magnitude(rng)]
        if rng.random() < 0.3:       # everything near one far point
            c = _signed(rng)
            lo, hi = [c, c], [c, c]
    elif space == "walls":
        b = [-_magnitude(rng), -_magnitude(rng), _magnitude(rng), _magnitude(rng)]
        for k in range(4):
            if rng.random() < 0.15:
                b[k] = -math.inf if k < 2 else math.inf
        lines.append(f"walls {b[0]!r} {b[1]!r} {b[2]!r} {b[3]!r} {_magnitude(rng)!r}")
        lo = [b[0] if math.isfinite(b[0]) else -_magnitude(rng),
              b[1] if math.isfinite(b[1]) else -_magnitude(rng)]
        hi = [b[2] if math.isfinite(b[2]) else _magnitude(rng),
              b[3] if math.isfinite(b[3]) else _magnitude(rng)]
    else:
        b = [-_magnitude(rng), -_magnitude(rng), _magnitude(rng), _magnitude(rng)]
        lines.append(f"periodic {b[0]!r} {b[1]!r} {b[2]!r} {b[3]!r}")
        lo, hi = b[:2], [np.nextafter(b[2], -np.inf), np.nextafter(b[3], -np.inf)]
    # section 7's statements from a stream of their own, so that the scenes above
    # stay what they were for the same seed
    extra = np.random.default_rng([seed, 7])
    if has_contact and extra.random() < 0.15:
        mu = [_magnitude(extra), _magnitude(extra), _magnitude(extra)]
        lines.append("friction " + " ".join(repr(v) for v in mu[:int(extra.integers(1, 4))]))
    if space != "periodic" and extra.random() < 0.15:
        for _ in range(int(extra.integers(1, 4))):
            a = [_between(extra, lo[0], hi[0]), _between(extra, lo[1], hi[1]),
                 _between(extra, lo[0], hi[0]), _between(extra, lo[1], hi[1])]
            lines.append("segment " + " ".join(repr(v) for v in a) + f" {_magnitude(extra)!r}")
    lines.append(f"particles {n}")
    for k in range(n):
        x = _between(rng, lo[0], hi[0])
        y = _between(rng, lo[1], hi[1])
        vx, vy = _signed(rng, 0.4), _signed(rng, 0.4)
        fixed = " 1" if rng.random() < 0.2 else ""
        if extra.random() < 0.2:         # the 8th column, initial angular velocity
            fixed = (fixed or " 0") + f" {_signed(extra)!r}"
        lines.append(f"{x!r} {y!r} {vx!r} {vy!r} {_magnitude(rng)!r} {radii[k]!r}{fixed}")
    return "\n".join(lines) + "\n"


def run_cli(argv):
    """main(argv) in-process: (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            status = main(argv)
        except SystemExit as e:          # argparse's own exits
            status = e.code
    return status, out.getvalue(), err.getvalue()


def assert_total(status, out, err, where):
    assert status in (0, 1, 2), (where, status, err[-2000:])
    assert "Traceback" not in out + err, (where, err[-2000:])
    if status == 2:
        assert out == "", (where, out)
        assert err.count("\n") == 1 and err.startswith("pycollide: error: "), (where, err)
    else:
        assert err == "", (where, err)


def assert_report(status, out, where, as_json):
    if as_json:
        rep = json.loads(out)
        assert rep["safe"] == (status == 0), (where, out[-2000:])
        for p in rep["problems"]:
            assert p["message"] and p["fix"] and "\n" not in p["message"] + p["fix"], where
        return
    lines = out.splitlines()
    result = [l for l in lines if l.startswith("result: ")]
    assert len(result) == 1, (where, out)
    assert result[0].startswith("result: SAFE" if status == 0 else "result: UNSAFE"), \
        (where, out)
    for k, line in enumerate(lines):
        if line.lstrip().startswith(("problem [", "warning [")):
            assert lines[k + 1].lstrip().startswith("fix: "), (where, out)
    # every number in the report is a number a person can read
    assert "nan" not in out.replace("nanoseconds", ""), (where, out)


def _run_cases(tmp_path, seeds):
    slowest = 0.0
    counts = {0: 0, 1: 0, 2: 0}
    for seed in seeds:
        path = tmp_path / f"scene-{seed}.txt"
        path.write_text(random_scene(seed))
        as_json = seed % 4 == 3
        argv = ["check", str(path)] + (["--json"] if as_json else [])
        where = f"seed {seed}: {path.read_text()}"
        faulthandler.dump_traceback_later(CASE_DEADLINE_S * 3, exit=True)  # a hard hang
        t0 = time.perf_counter()
        try:
            status, out, err = run_cli(argv)
        finally:
            faulthandler.cancel_dump_traceback_later()
        took = time.perf_counter() - t0
        slowest = max(slowest, took)
        assert took < CASE_DEADLINE_S, (where, took)
        assert_total(status, out, err, where)
        if status != 2:
            assert_report(status, out, where, as_json)
        counts[status] += 1
    print(f"{len(seeds)} scenes: exit 0 x {counts[0]}, 1 x {counts[1]}, 2 x {counts[2]}; "
          f"slowest {slowest:.3f} s")
    return counts


def test_check_is_total_on_random_extreme_scenes(tmp_path):
    counts = _run_cases(tmp_path, range(DEFAULT_CASES))
    # the generator makes mostly legal scenes, and check finds both kinds among them
    assert counts[0] + counts[1] >= DEFAULT_CASES // 2, counts
    assert counts[0] > 0 and counts[1] > 0, counts


@pytest.mark.slow
def test_check_is_total_on_more_random_extreme_scenes(tmp_path):
    _run_cases(tmp_path, range(DEFAULT_CASES, DEFAULT_CASES + SLOW_CASES))
