"""The docstring examples of the installed package run and give what they show."""
import doctest
import importlib
import pkgutil

import pytest

import pycollide

MODULES = ["pycollide"] + sorted(
    m.name for m in pkgutil.walk_packages(pycollide.__path__, "pycollide.")
    if not m.name.endswith("__main__"))


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"


@pytest.mark.parametrize("name", ["pycollide", "pycollide.core.laws", "pycollide.io.gsd",
                                  "pycollide.simulation", "pycollide.core.integrators"])
def test_the_examples_are_found(name):
    assert name in MODULES or name == "pycollide"
    assert doctest.testmod(importlib.import_module(name)).attempted > 0
