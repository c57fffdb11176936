"""Test configuration.

XLA's CPU backend spends most of a test's time compiling; the tests run each program a few times
only, so they ask LLVM for less optimisation (about 2x faster compiles, measured on the element
kernels). Benchmarks and users keep XLA's defaults.
"""

import os

os.environ.setdefault("XLA_FLAGS",
                      "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true")

import beamjax  # noqa: E402,F401  (enables float64 before any test builds arrays)


# the longest tests first, so that the two xdist workers finish together (measured durations:
# each of these compiles a reverse-mode transient or runs long transients)
_FIRST = ("test_notebooks.py", "test_design_dynamic.py", "test_dynamics.py", "test_rotating.py")


def pytest_collection_modifyitems(items):
    def rank(item):
        name = item.nodeid.split("::")[0].rsplit("/", 1)[-1]
        return _FIRST.index(name) if name in _FIRST else len(_FIRST)

    items.sort(key=rank)
