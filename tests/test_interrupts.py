"""Ctrl-C in the methods that keep state inside a step: implicit Euler's Newton
iterations (list rebuilds at its iterates) and friction's contact histories.

A stop injected at the k-th interrupt poll raises KeyboardInterrupt with
Simulation.timestep the steps completed and the state that of the last
completed step; stepping on to the same total gives the bits of a run that
was never interrupted.
"""
import numpy as np
import pytest

import pycollide as pc
from pycollide import generate
from pycollide.core import _hash

pytestmark = pytest.mark.kernels


def _deep_gas():
    # overlapping discs at K = 1e8: Newton moves discs past skin/2 at its
    # iterates, so the list is rebuilt (and polled) inside the step
    s = generate.gas(n=400, seed=3, area_fraction=0.8, stiffness=1e8, dt=2e-4, steps=0,
                     integrator="implicit-euler", overlaps=True)
    return s


def _friction_pile(integrator):
    s = generate.pile(n=300, seed=2, steps=0, integrator=integrator)
    return s.replace(friction=pc.Friction(0.5))


SCENES = {
    "implicit-euler": _deep_gas,
    "friction-vv": lambda: _friction_pile("velocity-verlet"),
    "friction-symplectic": lambda: _friction_pile("symplectic-euler"),
}


@pytest.mark.parametrize("name", list(SCENES))
def test_interrupt_keeps_the_last_completed_step(name):
    total = 30
    ref = pc.Simulation(SCENES[name](), threads=1)
    states = [(ref.positions.copy(), ref.velocities.copy())]
    for _ in range(total):
        ref.step(1)
        states.append((ref.positions.copy(), ref.velocities.copy()))
    stops = 0
    for k in (0, 1, 2, 3, 5, 8, 13, 21, 34, 55):
        sim = pc.Simulation(SCENES[name](), threads=1)
        _hash._interrupt_at_poll(k)
        try:
            sim.step(total)
        except KeyboardInterrupt:
            stops += 1
        finally:
            _hash._interrupt_at_poll(-1)
        done = sim.timestep
        assert 0 <= done <= total
        if name == "implicit-euler":
            # the interrupted Newton step is undone: the state is step `done`
            x, v = states[done]
            assert np.array_equal(sim.positions, x), (k, done)
            assert np.array_equal(sim.velocities, v), (k, done)
        sim.step(total - done)
        assert sim.timestep == total
        assert np.array_equal(sim.positions, ref.positions), (k, done)
        assert np.array_equal(sim.velocities, ref.velocities), (k, done)
        if sim.scene.friction is not None:
            assert np.array_equal(sim.angular_velocities, ref.angular_velocities), (k, done)
    assert stops >= 5, stops
