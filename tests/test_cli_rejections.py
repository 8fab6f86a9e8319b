"""``pycollide simulate BAD --out OUT.h5`` refuses every bad scene of test_scene.BAD_SCENES.

docs/format.md section 1: rejected before any simulation or output starts, with one message naming
the file, the line and what was expected, a non-zero exit status, and nothing written.
The CLI prints ``pycollide: error: PATH:LINE: message`` on stderr and exits 2.
"""
import os
import subprocess
import sys

import pytest

from test_scene import BAD_SCENES



def simulate(tmp_path, scene_path):
    out = tmp_path / "out.h5"
    env = dict(os.environ)  # conftest points PYTHONPATH at the pycollide under test
    proc = subprocess.run(
        [sys.executable, "-m", "pycollide", "simulate", str(scene_path), "--out", str(out),
         "--quiet"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    return proc, out


def assert_refused(proc, out, prefix, words=()):
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert len(lines) == 1, proc.stderr          # one message, no traceback
    assert lines[0].startswith("pycollide: error: " + prefix), lines[0]
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert not out.exists()
    assert not [p for p in os.listdir(out.parent) if p.startswith("out.h5")]


@pytest.mark.parametrize("text,line,words", [c[1:] for c in BAD_SCENES],
                         ids=[c[0] for c in BAD_SCENES])
def test_simulate_refuses_bad_scene(tmp_path, text, line, words):
    bad = tmp_path / "bad.txt"
    bad.write_text(text, encoding="utf-8")
    proc, out = simulate(tmp_path, bad)
    assert_refused(proc, out, f"{bad}:{line}: ", words)


def test_simulate_refuses_missing_file(tmp_path):
    missing = tmp_path / "missing.txt"
    proc, out = simulate(tmp_path, missing)
    assert_refused(proc, out, f"{missing}: cannot read scene file")
