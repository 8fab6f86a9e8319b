#!/usr/bin/env python3
"""Writes lammps_granular_pile_200x200.npz (see lammps_reference_README.md).

    cd <checkout> && PYTHONPATH=. python tests/data/make_lammps_granular_pile.py \
        --lammps-python /work/venv-lmp/bin/python

The scene is tools/compare_lammps_granular.py's ``pile`` (generate.pile(200,
seed=0, closed_top=True) with friction 0.5, settled by pycollide for 10000
steps); LAMMPS (pair_style granular, fix wall/gran, fix nve/sphere disc)
advances it 200 steps.  The initial state is stored with the result, so the
test does not depend on the settling run's bits.
"""
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent.parent / "tools"))

import compare_lammps_granular  # noqa: E402

if __name__ == "__main__":
    sys.exit(compare_lammps_granular.main(
        ["--write-reference", str(HERE / "lammps_granular_pile_200x200.npz")] + sys.argv[1:]))
