"""The engine's implementations, for running one test on each of them.

An engine variant picks the kernels (the fast paths -- uniform radius,
uniform mass, row-major table specialisations, the flat force gather -- or
the general row-by-row kernels, Engine.use_general_paths), the thread count
(1 or 3) and whether particles are reordered in memory (the default
reorder_every=8, or 0: never).  All eight must give the same bits; the tests
of physics, pairs and implicit-euler run on each through the
``engine_variant`` fixture (tests/conftest.py).
"""
from __future__ import annotations

import dataclasses
import itertools

import pycollide as pc


@dataclasses.dataclass(frozen=True)
class EngineVariant:
    general: bool
    threads: int
    reorder: bool

    @property
    def id(self) -> str:
        return (f"{'general' if self.general else 'fast'}-{self.threads}t-"
                f"{'reorder' if self.reorder else 'noreorder'}")

    def simulation(self, scene, threads=None, **kw) -> pc.Simulation:
        """pc.Simulation(scene, **kw) on this variant.  threads= overrides the
        variant's thread count (for tests that loop over thread counts);
        reorder_every= may not be given (the variant sets it)."""
        if "reorder_every" in kw:
            raise TypeError("the engine variant sets reorder_every")
        if not self.reorder:
            kw["reorder_every"] = 0
        sim = pc.Simulation(scene, threads=self.threads if threads is None else threads, **kw)
        if self.general:
            sim._engine.use_general_paths()
        return sim


ENGINE_VARIANTS = [EngineVariant(general, threads, reorder)
                   for general, threads, reorder in itertools.product((False, True), (1, 3),
                                                                      (True, False))]

# what a test marked ``variant_subset`` runs on in the default suite (all
# eight under -m slow): the default build's path, and the one furthest from it
REPRESENTATIVE = [EngineVariant(False, 1, True), EngineVariant(True, 3, False)]
