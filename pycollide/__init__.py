"""pycollide: a deterministic 2-D disc collision simulator.

    >>> import pycollide as pc
    >>> scene = pc.Scene(positions=[[0.0, 0.0], [0.9, 0.0]], velocities=[[0, 0], [0, 0]],
    ...                  masses=[1, 1], radii=[0.5, 0.5], dt=1e-3, steps=10,
    ...                  contact=pc.Contact(1e3))
    >>> pc.find_pairs(scene.positions, scene.radii).tolist()
    [[0, 1]]

The heavy parts (the compiled kernels) are imported on first use, so that
``import pycollide`` and the command line start quickly.
"""
from ._version import __version__
from .scene import INTEGRATORS, Box, Contact, Friction, Scene, SceneError, Walls
from .io.scenefile import load_scene, write_scene

__all__ = [
    "__version__", "INTEGRATORS", "Box", "Contact", "Friction", "Scene", "SceneError", "Walls",
    "load_scene", "write_scene", "Simulation", "find_pairs", "build_info", "InstabilityError",
]

_LAZY = {
    "Simulation": ("simulation", "Simulation"),
    "find_pairs": ("core.neighbors", "find_pairs"),
    "build_info": ("simulation", "build_info"),
    "InstabilityError": ("simulation", "InstabilityError"),
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        mod, attr = _LAZY[name]
        try:
            module = importlib.import_module(f".{mod}", __name__)
        except ImportError as err:
            import os

            if not any(f.startswith("_integrate.") for f in os.listdir(os.path.join(os.path.dirname(__file__), "core"))):
                raise ImportError(
                    f"pycollide's compiled kernels are missing in {os.path.join(os.path.dirname(__file__), 'core')}: "
                    "this looks like the source tree, not an installed pycollide. Install it "
                    "(pip install .) and run from another directory, or build in place "
                    "(python setup.py build_ext --inplace).") from err
            raise
        value = getattr(module, attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'pycollide' has no attribute {name!r}")
