"""Friction against LAMMPS (docs/format.md section 7): a 200-disc damped
frictional pile, 200 velocity-Verlet steps, against the state LAMMPS
2025.7.22's pair_style granular + fix wall/gran + fix nve/sphere disc left
(tests/data/lammps_granular_pile_200x200.npz, written by
tests/data/make_lammps_granular_pile.py; see data/lammps_reference_README.md).
pycollide with LAMMPS's lever arms in the contact velocity
(Engine.use_lammps_lever_arms) is LAMMPS to rounding; with section 7's own
(the law) the pile parts from LAMMPS by the arms' difference alone.

Run: PYTHONPATH=. python -m pytest tests/test_lammps_granular.py -q
"""
import os

import numpy as np
import pytest

import pycollide as pc

PATH = os.path.join(os.path.dirname(__file__), "data", "lammps_granular_pile_200x200.npz")

# what this build achieves is positions within 5.6e-17, velocities within
# 4.2e-15 and spins within 1.1e-14 (the tangential step runs along t, LAMMPS's
# vector form to rounding: laws/tangential.h); the tolerances leave room for a
# summation order that changes the last bits, and are 4 orders of magnitude
# below what a difference in the step order gives (6.3e-5 in x when each
# step opens with F(x, v), the frictionless damped engine's order)
TOL_X = 1e-12       # [m], absolute (the box is 17.3 m wide)
TOL_V = 1e-10       # [m/s]
TOL_W = 1e-10       # [rad/s]


def pile_scene(ref):
    xmin, ymin, xmax, ymax, kw = (float(c) for c in ref["walls"])
    scene = pc.Scene(positions=ref["x0"], velocities=ref["v0"], masses=ref["mass"],
                     radii=ref["radius"], dt=float(ref["dt"]), steps=int(ref["steps"]),
                     integrator="velocity-verlet",
                     contact=pc.Contact(float(ref["K"]), float(ref["C"])),
                     walls=pc.Walls(xmin, ymin, xmax, ymax, kw),
                     gravity=tuple(float(g) for g in ref["gravity"]),
                     friction=pc.Friction(float(ref["MU"]), None, float(ref["CT"])),
                     angular_velocities=ref["omega0"])
    # the defaults give the floats LAMMPS was given
    assert scene.friction.resolved(scene.contact, kw) == (
        float(ref["MU"]), float(ref["KT"]), float(ref["CT"]), float(ref["KTW"]))
    return scene


@pytest.mark.kernels
def test_damped_frictional_pile_is_lammps_granular(engine_variant):
    ref = np.load(PATH)
    scene = pile_scene(ref)
    assert scene.contact.damping > 0 and scene.friction.mu == 0.5
    sim = engine_variant.simulation(scene)
    sim._engine.use_lammps_lever_arms()
    # in contact from the start, and still moving
    assert sim.energy().contacts > 200 and np.abs(scene.velocities).max() > 1.0
    sim.step(scene.steps // 2)
    sim.step(scene.steps - scene.steps // 2)
    dx = np.abs(sim.positions - ref["x"]).max()
    dv = np.abs(sim.velocities - ref["v"]).max()
    dw = np.abs(sim.angular_velocities - ref["omega"]).max()
    print(f"{engine_variant.id}: max |dx| {dx:.2e}, |dv| {dv:.2e}, |dw| {dw:.2e}")
    assert dx < TOL_X and dv < TOL_V and dw < TOL_W
    e = sim.energy()
    assert e.tangential > 0 and e.rotational > 0


def test_section_7s_lever_arms_part_from_lammps_by_their_difference_alone():
    """The law's v_c with the torque arms a = r - delta/2 against LAMMPS's full
    radii: on the same pile the two part by 1.3e-5 m in x (2.6e-3 rad/s in
    omega) after 200 steps, a difference of order delta / r in every spinning
    contact (overlaps up to 3.3e-3 m, median 5.3e-4, on discs of 0.45 to
    0.55 m spinning at up to 3.3 rad/s), far above the rounding that is left
    with LAMMPS's arms; use_lammps_lever_arms(False) gives the law back bit
    for bit."""
    ref = np.load(PATH)
    scene = pile_scene(ref)
    law = pc.Simulation(scene, threads=1)
    law.step(scene.steps)
    back = pc.Simulation(scene, threads=1)
    back._engine.use_lammps_lever_arms()
    back._engine.use_lammps_lever_arms(False)
    back.step(scene.steps)
    assert np.array_equal(law.positions, back.positions)
    assert np.array_equal(law.angular_velocities, back.angular_velocities)
    dx = np.abs(law.positions - ref["x"]).max()
    dw = np.abs(law.angular_velocities - ref["omega"]).max()
    print(f"section 7's arms: max |dx| {dx:.2e}, |dw| {dw:.2e} against LAMMPS")
    assert 1e3 * TOL_X < dx < 1e-4
