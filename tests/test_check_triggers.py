"""The scenes of issue 19 on which ``check`` used to raise a traceback (or call an
unusable scene SAFE): each one now gets its exit status and its problem code (or
validation's one line), and ``simulate`` stops on it with one line."""
import re

import pytest

from test_check_total import run_cli

BASE = dict(dt="1e-4", steps="100", integrator="velocity-verlet", gravity="0 -9.81",
            contact="1e4 0.5 0", walls="-10 -10 10 10 1e4", periodic=None,
            parts=("0 0 1 0 1 0.5", "2 0 -1 0 1 0.5", "0 3 0 0 1 0.5"))


def scene_text(**changes) -> str:
    """The base scene (3 discs, contact, walls, gravity) with some fields replaced."""
    d = dict(BASE, **changes)
    out = ["pycollide 1"]
    for key in ("dt", "steps", "integrator", "gravity", "contact", "walls", "periodic"):
        if d[key] is not None:
            out.append(f"{key} {d[key]}")
    out.append(f"particles {len(d['parts'])}")
    out += d["parts"]
    return "\n".join(out) + "\n"


def first_disc(**cols):
    """The base discs with disc 0's columns (x y vx vy m r) replaced."""
    names = ("x", "y", "vx", "vy", "m", "r")
    first = dict(zip(names, BASE["parts"][0].split()))
    first.update({k: str(v) for k, v in cols.items()})
    return (" ".join(first[n] for n in names),) + BASE["parts"][1:]


# name -> (scene changes, check's exit status, the problem code it must report)
TRIGGERS = {
    "contact K 5e-324": (dict(contact="5e-324 0 0"), 1, "tunnelling"),
    "wall K 5e-324": (dict(walls="-10 -10 10 10 5e-324"), 1, "tunnelling"),
    "mass 1.7e308": (dict(parts=first_disc(m="1.7e308")), 1, "overflow"),
    "damping 1e160": (dict(contact="1e4 1e160 0"), 1, "stiffness"),
    "mass 5e-324, others 1e308": (dict(parts=("0 0 1 0 5e-324 0.5", "2 0 -1 0 1e308 0.5",
                                              "0 3 0 0 1e308 0.5")), 1, "overflow"),
    "speed 1e160": (dict(parts=first_disc(vx="1e160")), 1, "overflow"),
    "speed 1.7e308": (dict(parts=first_disc(vx="1.7e308")), 1, "overflow"),
    "gravity 1.7e308": (dict(gravity="0 -1.7e308"), 1, "overflow"),
    "gravity 0 5e-324": (dict(gravity="0 5e-324"), 1, "precision"),
    "radius 1e-160": (dict(parts=first_disc(r="1e-160")), 1, "tunnelling"),
    "radius 1e-300": (dict(parts=first_disc(r="1e-300")), 1, "tunnelling"),
    "dt 5e-324": (dict(dt="5e-324"), 1, "clock"),
    "dt 1e300": (dict(dt="1e300"), 1, "overflow"),
    "dt 1e300, no contact": (dict(dt="1e300", contact=None, walls=None), 1, "overflow"),
    "positions +-1.7e308": (dict(walls=None, parts=("-1.7e308 0 1 0 1 0.5", "1.7e308 0 -1 0 1 0.5",
                                                    "0 1.7e308 0 0 1 0.5")), 1, "overflow"),
    # the hash's cells grow with the span: 2e300 apart is still a scene the run can start
    "positions 1e300 apart": (dict(walls=None, gravity=None,
                                   parts=("-1e300 0 0 0 1 0.5", "1e300 0 0 0 1 0.5")), 0, None),
    "steps 2^62": (dict(dt="1", steps=str(2 ** 62), contact=None, walls=None, gravity=None),
                   1, "clock"),
}

# name -> (scene changes, a piece of validation's message)
REFUSED = {
    "periodic box -1e308 .. 1e308": (dict(walls=None, gravity=None,
                                          periodic="-1e308 -1e308 1e308 1e308"),
                                     "periodic box side XMAX - XMIN = 1e+308 - (-1e+308) "
                                     "overflows float64"),
    "walls -1e308 .. 1e308": (dict(walls="-1e308 -10 1e308 10 1e4"),
                              "walls box side XMAX - XMIN = 1e+308 - (-1e+308) overflows float64"),
}

# the hash still takes (R/r)^2 time per large disc in a run (another issue): simulate
# --force is not run on these
WIDE_RADIUS_RATIO = {"radius 1e-160", "radius 1e-300"}


def _write(tmp_path, name, changes):
    path = tmp_path / (re.sub("[^a-z0-9]+", "-", name.lower()) + ".txt")
    path.write_text(scene_text(**changes))
    return path


@pytest.mark.parametrize("name", TRIGGERS)
def test_check_reports_the_trigger(tmp_path, name):
    changes, status, code = TRIGGERS[name]
    path = _write(tmp_path, name, changes)
    got, out, err = run_cli(["check", str(path)])
    print(out)
    assert (got, err) == (status, ""), (got, err)
    assert "Traceback" not in out
    if code is None:
        assert out.splitlines()[-1].startswith("result: SAFE"), out
        return
    assert f"problem [{code}]" in out, out
    assert out.splitlines()[-1].lstrip().startswith("fix: ")


@pytest.mark.parametrize("name", REFUSED)
def test_validation_refuses_what_float64_cannot_hold(tmp_path, name):
    changes, message = REFUSED[name]
    path = _write(tmp_path, name, changes)
    for command in ("check", "simulate"):
        got, out, err = run_cli([command, str(path)])
        assert got == 2 and out == "", (got, out)
        assert err.count("\n") == 1 and message in err, err


@pytest.mark.parametrize("name", TRIGGERS)
def test_simulate_stops_on_the_trigger_with_one_line(tmp_path, name):
    changes, status, code = TRIGGERS[name]
    path = _write(tmp_path, name, changes)
    if status == 0:
        got, out, err = run_cli(["simulate", str(path), "--quiet"])
        assert (got, err) == (0, ""), err
        return
    got, out, err = run_cli(["simulate", str(path), "--quiet"])
    assert got == 1 and "Traceback" not in err, err
    assert err.splitlines()[-1].startswith("pycollide: error: ") and "unsafe" in err
    if name in WIDE_RADIUS_RATIO or name == "steps 2^62":
        return                            # (a hash issue's; 2^62 steps never end)
    got, out, err = run_cli(["simulate", str(path), "--quiet", "--force"])
    lines = err.splitlines()
    assert got in (0, 1) and "Traceback" not in err, err
    assert lines[0] == "pycollide: warning: running an unsafe scene (--force)", err
    if got == 1:
        assert len(lines) == 2 and lines[1].startswith("pycollide: error: "), err
    else:
        assert len(lines) == 1, err
